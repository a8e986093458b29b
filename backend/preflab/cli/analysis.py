"""``preflab analyze`` and ``preflab plan``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from preflab.cli import common
from preflab.enums import Correction, ZeroMethod, values

if TYPE_CHECKING:
    from preflab.analysis.data import StudyExport
    from preflab.analysis.plan import PlanResult
    from preflab.protocols import Protocol

CORRECTIONS = values(Correction)


def register(subparsers: common.Subparsers) -> None:
    register_analyze(subparsers)
    register_plan(subparsers)


def register_analyze(subparsers: common.Subparsers) -> None:
    a = subparsers.add_parser(
        "analyze",
        help="the paper's RQ3 statistics of a study: analysis.json, report, figures",
        description=(
            "Analyse a study from the database (STUDY_ID) or from an export folder or zip: "
            "Cronbach's alpha per questionnaire scale, Friedman and pairwise Wilcoxon "
            "signed-rank tests across algorithms with Hedges' g, per block and pooled, and the "
            "same for the end-of-block ranks. Writes analysis.json, report.md, report.html and "
            "figures into --out. Defaults for exclusions and tests come from the protocol's "
            "`analysis` section (simulated and incomplete participants left out, Holm "
            "correction). See docs/analysis.md."
        ),
    )
    a.add_argument("source", help="a study id, or an export folder or zip (preflab export)")
    a.add_argument("--out", type=Path, required=True, help="folder to write into")
    _add_exclusion_options(a)
    a.add_argument("--correction", choices=CORRECTIONS, default=None, help="[protocol: holm]")
    a.add_argument("--alpha", type=float, default=None, help="significance level [protocol: 0.05]")
    a.add_argument(
        "--zero-method",
        choices=values(ZeroMethod),
        default=None,
        help="zero differences in the signed-rank test [protocol: wilcox]",
    )
    a.set_defaults(handler=run_analyze)


def _add_exclusion_options(a: argparse.ArgumentParser) -> None:
    """Who is analysed: the protocol's exclusions, overridden."""
    a.add_argument(
        "--include-simulated",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="analyse simulated participants (preflab pilot) too [protocol: no]",
    )
    a.add_argument(
        "--include-incomplete",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="analyse participants who have not finished, with the data they have [protocol: no]",
    )
    a.add_argument(
        "--exclude-flag",
        action="append",
        default=None,
        metavar="FLAG",
        help="leave out participants with this data-quality flag (repeatable) [protocol's list]",
    )
    a.add_argument(
        "--exclude",
        action="append",
        default=[],
        metavar="ID[:REASON]",
        help="leave out a participant (by participant_id), with the reason to report",
    )


def _exclusions(specs: list[str]) -> dict[int, str]:
    out = {}
    for spec in specs:
        ident, _, reason = spec.partition(":")
        if not ident.strip().isdigit():
            raise ValueError(f"--exclude {spec!r}: expected a participant id, e.g. 12:fell asleep")
        out[int(ident)] = reason.strip() or "no reason given"
    return out


def _load(source: str) -> StudyExport:
    """A study's export: from a folder or zip, or (a study id) from the database."""
    from preflab.analysis.data import StudyExport

    path = Path(source)
    if path.exists() or not source.isdigit():
        return StudyExport.from_path(path)
    from preflab.services import export

    ctx = common.context(common.settings())
    try:
        files = export.export_files(ctx=ctx, study_id=int(source))
    finally:
        ctx.db.dispose()
    return StudyExport.from_files(files, source=f"study {source}")


def run_analyze(args: argparse.Namespace) -> int:
    from preflab.analysis.analyze import Options
    from preflab.analysis.outputs import write_analysis
    from preflab.errors import PrefLabError

    try:
        options = Options(
            include_simulated=args.include_simulated,
            include_incomplete=args.include_incomplete,
            exclude_flags=tuple(args.exclude_flag) if args.exclude_flag is not None else None,
            exclude_participants=_exclusions(args.exclude),
            correction=args.correction,
            alpha=args.alpha,
            zero_method=args.zero_method,
        )
        data = _load(args.source)
        analysis, paths = write_analysis(data, out=args.out, options=options)
    except PrefLabError as exc:
        return common.fail(exc.message)
    except ValueError as exc:
        return common.fail(str(exc))
    n = analysis["n"]
    print(
        f"study {analysis['study']['id']} ({analysis['study']['protocol_name']}): "
        f"{n['analysed']} of {n['enrolled']} participants analysed, {len(n['excluded'])} excluded"
    )
    for note in analysis["notes"]:
        print(f"note: {note}")
    for path in paths:
        print(path)
    return 0


def register_plan(subparsers: common.Subparsers) -> None:
    p = subparsers.add_parser(
        "plan",
        help="power of a protocol's planned comparisons by simulated participants",
        description=(
            "Estimate, for each sample size, the probability that each comparison `preflab "
            "analyze` will run comes out significant: simulated participants go through the "
            "protocol's design (its counterbalanced orders, blocks, questionnaire items and "
            "block rankings) and answer by a documented response model whose effect sizes come "
            "from the paper (--effect paper) or from a YAML file. Writes power.md, power.csv, "
            "power.json, power_curve.png/.svg and the effect model used (effect.yaml). See "
            "docs/analysis.md."
        ),
    )
    p.add_argument("protocol", help="a protocol file, or a file name in the protocols folder")
    p.add_argument(
        "--participants",
        required=True,
        help="comma-separated sample sizes, e.g. 10,20,30,40",
    )
    p.add_argument("--effect", required=True, help="'paper' or an effect-model YAML file")
    p.add_argument("--sims", type=int, default=1000, help="simulated studies per size [1000]")
    p.add_argument("--seed", type=int, default=0, help="seeds every simulated study [0]")
    p.add_argument("--jobs", type=int, default=1, help="worker processes [1]")
    p.add_argument("--out", type=Path, required=True, help="folder to write into")
    p.add_argument("--correction", choices=CORRECTIONS, default=None, help="[protocol: holm]")
    p.add_argument("--alpha", type=float, default=None, help="significance level [protocol: 0.05]")
    p.set_defaults(handler=run_plan)


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ValueError(f"--participants {text!r}: expected sizes like 10,20,30") from None
    if not sizes or min(sizes) < 2:
        raise ValueError(f"--participants {text!r}: each size must be at least 2")
    return sorted(set(sizes))


def run_plan(args: argparse.Namespace) -> int:
    from preflab.analysis.analyze import Options
    from preflab.analysis.effects import EffectModel, paper_effects
    from preflab.analysis.plan import run_plan as simulate
    from preflab.analysis.plan import write_plan
    from preflab.errors import PrefLabError

    try:
        sizes = _sizes(args.participants)
        protocol = _protocol(args.protocol)
        model = paper_effects() if args.effect == "paper" else EffectModel.load(Path(args.effect))
        result = simulate(
            protocol,
            model,
            sizes=sizes,
            sims=args.sims,
            seed=args.seed,
            options=Options(correction=args.correction, alpha=args.alpha),
            jobs=args.jobs,
        )
        paths = write_plan(result, args.out)
    except PrefLabError as exc:
        return common.fail(exc.message)
    except ValueError as exc:
        return common.fail(str(exc))
    _print_power(result)
    for p in paths:
        print(p)
    return 0


def _protocol(spec: str) -> Protocol:
    """A protocol file, or a file name in the protocols folder."""
    from preflab.protocols import load_protocol_file, resolve_protocol

    path = Path(spec)
    if path.is_file():
        return load_protocol_file(path).protocol
    return resolve_protocol(spec, protocols_dir=common.settings().protocols_dir).protocol


def _print_power(result: PlanResult) -> None:
    from preflab.analysis.plan import power_table

    header, rows = power_table(result)
    print(
        f"protocol {result.protocol}, effect model {result.model.source}: {result.sims} "
        f"simulated studies per size, {result.seconds:.1f} s"
    )
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row) + " |")
