"""The tables of a study's export, by name, declared once, below the schemas and services.

The researcher API lists them in its OpenAPI document (``schemas.researcher.ExportTable``)
and ``services.export``, which builds the tables, checks when it is imported that it
builds exactly these, in this order.
"""

from __future__ import annotations

TABLE_NAMES: tuple[str, ...] = (
    "participants",
    "trials",
    "queries",
    "rankings",
    "plays",
    "favorites",
    "predicted_best",
    "client_events",
    "questionnaire",
    "block_rankings",
    "arrivals",
    "views",
    "device_checks",
    "comprehension",
    "survey",
    "quality_flags",
    "withdrawals",
)
