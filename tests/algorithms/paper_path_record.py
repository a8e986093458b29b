"""Record CMA-ES-IG's outputs on fixed seeds, to pin the paper's path bit for bit.

``record()`` runs a few configurations of the ``cmaes-ig`` generator (the
paper's settings and PrefLab's defaults, with and without a dataset to project
onto) through ask / project / tell and returns every query, every projected
item set and the final state dict, as JSON values (floats as their exact
``float.hex``). ``paper_path.json`` holds what the code produced *before* the
``belief_slots`` option existed (commit 4b40ad2, generated with
``python tests/algorithms/paper_path_record.py``), and the same for plain
CMA-ES, whose ``tell`` CMA-ES-IG shares; ``test_belief_slots.py`` checks that
today's code, with the option absent or ``"none"``, still produces exactly
that. Regenerate it only when a change of the paper's path is intended.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from preflab.algorithms import ParticleBelief, make_generator

FIXTURE = Path(__file__).with_name("paper_path.json")

PAPER = {"projection": "nearest", "sigma_floor": "none"}
# (name, algorithm, dim, k, seed, generator options, dataset size or None, rounds)
CONFIGS: list[tuple[str, str, int, int, int, dict[str, Any], int | None, int]] = [
    ("defaults-continuous", "cmaes-ig", 4, 4, 11, {}, None, 8),
    ("paper-continuous", "cmaes-ig", 4, 4, 12, PAPER, None, 8),
    ("defaults-dataset", "cmaes-ig", 4, 4, 13, {}, 300, 10),
    ("paper-study-dataset", "cmaes-ig", 6, 3, 14, PAPER, 200, 8),
    ("cmaes-defaults-dataset", "cmaes", 4, 4, 15, {}, 300, 8),
    ("cmaes-paper-continuous", "cmaes", 4, 3, 16, PAPER, None, 8),
]


def _hex(a: Any) -> Any:
    return [_hex(x) for x in a] if np.ndim(a) else float(a).hex()


def record(cmaes_ig_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Each configuration's queries, shown item sets and final state (JSON values).

    ``cmaes_ig_options`` are added to every ``cmaes-ig`` configuration's options.
    """
    out: dict[str, Any] = {}
    for name, algorithm, dim, k, seed, options, n_items, rounds in CONFIGS:
        extra = cmaes_ig_options if algorithm == "cmaes-ig" else None
        rng = np.random.default_rng(seed + 1000)
        omega = rng.standard_normal(dim)
        features = None if n_items is None else rng.standard_normal((n_items, dim))
        gen = make_generator(algorithm, dim=dim, k=k, seed=seed, **options, **(extra or {}))
        belief = ParticleBelief(dim=dim, n_particles=300, seed=seed)
        queries, items, shown_sets = [], [], []
        for _ in range(rounds):
            q = gen.ask(belief)
            queries.append(_hex(q))
            if features is not None:
                rows = gen.project(q, features, shown=shown_sets)
                shown_sets.append([int(i) for i in rows])
                items.append([int(i) for i in rows])
                q = features[rows]
            ranking = np.argsort(-(q @ omega), kind="stable")
            gen.tell(q, ranking)
            belief.update(q, ranking)
        out[name] = {
            "queries": queries,
            "items": items,
            "state": json.loads(json.dumps(gen.state_dict())),
        }
    return out


if __name__ == "__main__":
    FIXTURE.write_text(json.dumps(record(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {FIXTURE}")
