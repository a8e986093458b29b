"""The items of the study's domains: what every trajectory_id in the export was.

One ``items-<domain>.csv`` per domain: each item's features and, where the
domain file holds them, the parameters its behaviour was generated from and,
for the items the study showed, its trajectory (the states the robot went
through), so an analysis can trace a ranking back to a behaviour.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from preflab.errors import PrefLabError
from preflab.services.export.model import StudyData

COLUMNS: tuple[tuple[str, str], ...] = (
    ("trajectory_id", "Row of the domain's feature matrix (as trajectory_id in every table)."),
    ("features", "The item's feature vector in the representation space (JSON)."),
    (
        "parameters",
        "The generator's parameters the behaviour came from, by name (JSON), when the domain "
        "file has them.",
    ),
    ("shown", "true when the study showed this item (as a candidate, favorite or best)."),
    (
        "trajectory",
        "For items the study showed: the trajectory's states (JSON list of states, each a "
        "list of joint or motor values, in the domain's joint_names order), when the domain "
        "file has trajectories.",
    ),
)


def shown_items(data: StudyData) -> dict[str, set[int]]:
    """Domain name -> the items the study showed."""
    from sqlalchemy import select

    from preflab.db.models import Candidate, PredictedBestView, Query

    shown: dict[str, set[int]] = {}
    for t in data.trials.values():
        shown.setdefault(t.domain, set())
    rows = data.s.execute(
        select(Query.trial_id, Candidate.trajectory_id)
        .join(Candidate, Candidate.query_id == Query.id)
        .where(Query.trial_id.in_(list(data.trials)))
    )
    for trial_id, item in rows:
        shown[data.trials[trial_id].domain].add(int(item))
    views = data.s.execute(
        select(PredictedBestView.trial_id, PredictedBestView.trajectory_id).where(
            PredictedBestView.trial_id.in_(list(data.trials))
        )
    )
    for trial_id, item in views:
        shown[data.trials[trial_id].domain].add(int(item))
    return shown


def items_rows(data: StudyData, domain_name: str, shown: set[int]) -> list[dict[str, Any]]:
    try:
        domain = data.ctx.domains.get(domain_name)
    except PrefLabError:
        return []  # the domain file is gone; the export says so in study.json
    parameters = trajectories = None
    names = domain.metadata.get("parameter_names")
    path = Path(domain.source)
    if path.is_file():
        with np.load(path, allow_pickle=False) as npz:
            if "parameters" in npz.files:
                parameters = np.asarray(npz["parameters"])
            if "trajectories" in npz.files and shown:
                trajectories = np.asarray(npz["trajectories"])
    rows = []
    for i, row in enumerate(domain.features):
        params = None
        if parameters is not None:
            values = [float(v) for v in parameters[i]]
            params = dict(zip(names, values, strict=True)) if names else values
        rows.append(
            {
                "trajectory_id": i,
                "features": [float(v) for v in row],
                "parameters": params,
                "shown": i in shown,
                "trajectory": trajectories[i].tolist()
                if trajectories is not None and i in shown
                else None,
            }
        )
    return rows


def dictionary_section() -> list[str]:
    lines = [
        "## items-<domain>.csv",
        "",
        "One file per domain of the study, one row per item (see above).",
        "",
        "| column | meaning |",
        "|---|---|",
    ]
    lines += [f"| `{c}` | {m} |" for c, m in COLUMNS]
    lines.append("")
    return lines
