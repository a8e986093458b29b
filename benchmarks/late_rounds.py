"""Why CMA-ES-IG stalls in late rounds on a dataset, and what each remedy changes.

Simulated users (omega* uniform in the unit ball, noise-free rankings of 4)
teach CMA-ES-IG and CMA-ES over a dataset of items uniform in the unit ball;
every query is projected onto the items. The variants switch the two
remedies on and off: ``projection`` "novel" (a trial never shows an item set
twice) against "nearest", and ``sigma_floor`` "shown-items" (sigma never
narrower than the items shown) against "none". "paper" is both off.

Printed per variant: the median step size sigma after rounds 5, 10, 15 and
20 in units of the items' median nearest-neighbour distance (below about 1,
the search distribution no longer reaches more than the few items nearest its
mean), distinct items in the second half, queries repeating a shown set, mean
regret and the share of users at zero regret at the middle and the last
round, and the AUCs of quality (reward / cosine) and regret.

    python benchmarks/late_rounds.py [--dims 4 8] [--users 20] [--rounds 20] [--items 1000]
        [--out benchmarks/results/late_rounds.md]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from preflab._runtime import tune_process
from preflab.domains.synthetic import synthetic_domain
from preflab.simulation.experiment import ExperimentConfig, ItemSet, run_experiment
from preflab.simulation.metrics import auc

ITEM_SEED = 20250  # the same items as benchmarks/peers.py
VARIANTS: tuple[tuple[str, str, dict[str, str]], ...] = (
    ("CMA-ES-IG, paper (nearest, no floor)", "cmaes-ig",
     {"projection": "nearest", "sigma_floor": "none"}),
    ("CMA-ES-IG, novel projection only", "cmaes-ig",
     {"projection": "novel", "sigma_floor": "none"}),
    ("CMA-ES-IG, sigma floor only", "cmaes-ig",
     {"projection": "nearest", "sigma_floor": "shown-items"}),
    ("CMA-ES-IG, PrefLab (novel + floor)", "cmaes-ig",
     {"projection": "novel", "sigma_floor": "shown-items"}),
    ("CMA-ES, paper (nearest, no floor)", "cmaes",
     {"projection": "nearest", "sigma_floor": "none"}),
    ("CMA-ES, PrefLab (novel + floor)", "cmaes",
     {"projection": "novel", "sigma_floor": "shown-items"}),
)  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dims", type=int, nargs="+", default=[4, 8])
    parser.add_argument("--users", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=20)
    parser.add_argument("--items", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    tune_process()
    n, half = args.rounds, args.rounds // 2
    marks = [t for t in (5, 10, 15, 20) if t <= n]
    lines = [
        "# Late rounds on a dataset: CMA-ES-IG's stall and its remedies",
        "",
        f"{args.users} users per d, {n} noise-free rankings of 4, {args.items} items uniform in "
        f"the unit ball (seed {ITEM_SEED}), PrefLab's belief otherwise. sigma in units of the "
        "items' median nearest-neighbour distance (median over users).",
        "",
    ]
    for dim in args.dims:
        domain = synthetic_domain(dim, n_items=args.items, seed=ITEM_SEED)
        f = domain.features
        d2 = np.einsum("ij,ij->i", f, f)[:, None] - 2 * f @ f.T + np.einsum("ij,ij->i", f, f)
        np.fill_diagonal(d2, np.inf)
        spacing = float(np.median(np.sqrt(np.maximum(d2.min(axis=1), 0.0))))
        base = ExperimentConfig(
            dims=(dim,),
            users=args.users,
            iterations=n,
            domain=ItemSet(domain.name, f, domain.fingerprint),
        )
        lines += [
            f"## d = {dim} (median nearest-neighbour distance {spacing:.3f})",
            "",
            "| variant | sigma after rounds " + " / ".join(map(str, marks)) + " | distinct items, "
            f"rounds {half + 1}-{n} | repeated sets | regret at {half} / {n} | zero regret at "
            f"{half} / {n} | quality AUC (reward / cosine) | regret AUC |",
            "|---|---|---:|---:|---|---|---|---:|",
        ]
        for label, algorithm, options in VARIANTS:
            config = replace(base, algorithms=(algorithm,), generator_options={algorithm: options})
            runs = run_experiment(config, jobs=args.jobs)
            sigma = np.stack([r.curves["step_size"] for r in runs]) / spacing
            regret = np.stack([r.curves["regret"] for r in runs])
            repeats, late = [], []
            for r in runs:
                assert r.shown is not None
                sets = [frozenset(s.tolist()) for s in r.shown]
                repeats.append(sum(1 for i, s in enumerate(sets) if s in sets[:i]))
                late.append(len(set(r.shown[half:].ravel().tolist())))
            q_reward = np.mean([auc(r.curves["quality_reward"], n) for r in runs])
            q_cos = np.mean([auc(r.curves["quality_cosine"], n) for r in runs])
            r_auc = np.mean([auc(r.curves["regret"], n) for r in runs])
            lines.append(
                f"| {label} | "
                + " / ".join(f"{np.median(sigma[:, t]):.2f}" for t in marks)
                + f" | {np.mean(late):.1f} | {np.mean(repeats):.1f} | "
                f"{regret[:, half].mean():.4f} / {regret[:, n].mean():.4f} | "
                f"{100 * np.mean(regret[:, half] == 0):.0f} % / "
                f"{100 * np.mean(regret[:, n] == 0):.0f} % | {q_reward:.3f} / {q_cos:.3f} | "
                f"{r_auc:.4f} |"
            )
            print(lines[-1], flush=True)
        lines.append("")
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
