"""Analysis of a study's data: the paper's RQ3 statistics, reports, and power by simulation.

``preflab analyze`` (:mod:`preflab.cli.analysis`) reads a study's export (from
the database or an export folder or zip), follows the protocol stored with it
(scales = questionnaire constructs, algorithms = trial conditions, blocks =
protocol blocks) and writes ``analysis.json``, a report and figures.
``preflab plan`` estimates, by simulated participants whose answers follow a
documented response model, the power of each planned comparison at several
sample sizes. docs/analysis.md describes both.
"""
