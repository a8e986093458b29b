"""How far each Infogain search gets on eq. 5: the measurement behind its default.

Beliefs come from Infogain trials (PrefLab's default belief, 5,000
particles, a noise-free simulated user, omega* uniform in the unit ball; the
queries by the one-start search, which is cheap), taken after 1, 10, 20 and
29 rankings. On each belief every search proposes a query, and the query is
scored on eq. 5 under the whole posterior (all particles, their weights).
The best score any search found on a belief is the reference; a search's
shortfall is (best - score) / best. The "best S of 256" searches share one
seed, so they score the same 256 candidates and refine nested sets of them:
their rows show what each further start buys. The table gives the mean
shortfall, the share of beliefs where a search is within 1 % of the best,
and the median time per query.

    python benchmarks/infogain_convergence.py [--dims 4 8 16 32] [--users 3]
        [--out benchmarks/results/infogain_convergence.md]
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from preflab._runtime import tune_process
from preflab.algorithms import ParticleBelief, make_generator
from preflab.algorithms.belief import sample_unit_ball
from preflab.algorithms.infogain import infogain_objective
from preflab.algorithms.likelihood import outcome_set
from preflab.simulation.users import SimulatedUser

SNAPSHOTS = (1, 10, 20, 29)
# (label, generator options, generator seed); the last search is much larger
# and only serves to find the best query a belief admits.
SEARCHES: tuple[tuple[str, dict[str, Any], int], ...] = (
    ("adam, 4 starts x 60 steps (PrefLab before)", {"search": "adam"}, 1),
    ("adam, 4 starts x 200 steps", {"search": "adam", "n_steps": 200}, 1),
    ("reference: L-BFGS-B, 1 random start", {"search": "reference"}, 2),
    ("L-BFGS-B, 8 random starts", {"search": "lbfgs", "n_starts": 8, "n_candidates": 0}, 3),
    *(
        (f"L-BFGS-B, best {s} of 256 scored", {"search": "lbfgs", "n_starts": s}, 4)
        for s in (1, 2, 4, 8, 16)
    ),
    ("L-BFGS-B, best 8 of 256, ftol 1e-6", {"search": "lbfgs", "ftol": 1e-6}, 4),
    (
        "L-BFGS-B, best 32 of 1,024 scored",
        {"search": "lbfgs", "n_starts": 32, "n_candidates": 1024},
        5,
    ),
)


def beliefs(dim: int, user: int) -> dict[int, ParticleBelief]:
    rng = np.random.default_rng([2025, dim, user])
    simulated = SimulatedUser(sample_unit_ball(rng, 1, dim)[0], rng=rng)
    belief = ParticleBelief(dim=dim, n_particles=5000, rationality=10.0, seed=10_000 + user)
    gen = make_generator("infogain", dim=dim, k=4, seed=user, search="reference")
    snaps = {}
    for t in range(max(SNAPSHOTS) + 1):
        if t in SNAPSHOTS:
            snaps[t] = copy.deepcopy(belief)
        if t == max(SNAPSHOTS):
            break
        q = gen.ask(belief)
        belief.update(q, simulated.rank(q))
    return snaps


def score(q: np.ndarray, belief: ParticleBelief, omega_hat: np.ndarray) -> float:
    value, _ = infogain_objective(
        q[None], belief.particles, belief.weights(), belief.rationality, outcome_set(4),
        "paper", omega_hat,
    )  # fmt: skip
    return float(value[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dims", type=int, nargs="+", default=[4, 8, 16, 32])
    parser.add_argument("--users", type=int, default=3)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    tune_process()

    lines = [
        "# Infogain: how close each search gets to the best query (eq. 5)",
        "",
        f"{args.users} simulated users per d, beliefs after {', '.join(map(str, SNAPSHOTS))} "
        "rankings; shortfall = (best - score) / best, the best being the highest score any "
        "search found on that belief. Median milliseconds per query on this (shared, 2-core) "
        "machine.",
        "",
    ]
    for dim in args.dims:
        shortfall: dict[str, list[float]] = {label: [] for label, _, _ in SEARCHES}
        ms: dict[str, list[float]] = {label: [] for label, _, _ in SEARCHES}
        for user in range(args.users):
            for belief in beliefs(dim, user).values():
                omega_hat = belief.mean()
                scores = {}
                for label, options, seed in SEARCHES:
                    gen = make_generator("infogain", dim=dim, k=4, seed=seed, **options)
                    start = time.perf_counter()
                    q = gen.ask(belief)
                    ms[label].append((time.perf_counter() - start) * 1000.0)
                    scores[label] = score(q, belief, omega_hat)
                best = max(scores.values())
                for label, value in scores.items():
                    shortfall[label].append((best - value) / best if best > 0 else 0.0)
        lines += [
            f"## d = {dim}",
            "",
            "| search | mean shortfall | within 1 % of best | median ms per query |",
            "|---|---:|---:|---:|",
        ]
        for label, _, _ in SEARCHES:
            gaps = np.array(shortfall[label])
            lines.append(
                f"| {label} | {100 * gaps.mean():.1f} % | {100 * np.mean(gaps <= 0.01):.0f} % "
                f"| {statistics.median(ms[label]):.0f} |"
            )
        lines.append("")
        print("\n".join(lines[-len(SEARCHES) - 5 :]), flush=True)
    if args.out:
        args.out.write_text("\n".join(lines))


if __name__ == "__main__":
    main()
