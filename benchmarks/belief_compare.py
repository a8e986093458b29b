"""The shipped belief against importance weighting: paired differences from two simulations.

Reads the ``curves.csv`` of two ``preflab simulate`` runs that differ only in
the belief (same seed, users, dimensions, k and algorithms, so user ``u`` of
one meets the same true reward and starts from the same generator seed as
user ``u`` of the other) and prints, per algorithm and dimension, each
metric's AUC under both beliefs and the mean paired difference with its
standard error (B - A; a positive alignment or quality difference and a
negative regret difference favour B). Also the final-round alignment.

    .venv/bin/preflab simulate --dims 4 6 --k 3 --particles 10000 --ess-threshold 0 --out A
    .venv/bin/preflab simulate --dims 4 6 --k 3 --particles 2000 --ess-threshold 0.5 \\
        --mh-steps 3 --out B
    .venv/bin/python benchmarks/belief_compare.py A B --out benchmarks/results/belief.md
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from preflab.simulation.metrics import auc

METRICS = (
    ("alignment", "alignment_expected_cosine", "↑"),
    ("regret", "regret", "↓"),
    ("quality", "quality_reward", "↑"),
)


def curves(folder: Path) -> dict[tuple[str, int, int], dict[str, list[float]]]:
    by_run: dict[tuple[str, int, int], dict[str, list[float]]] = defaultdict(
        lambda: defaultdict(list)
    )
    with (folder / "curves.csv").open(newline="") as f:
        for row in csv.DictReader(f):
            key = (row["algorithm"], int(row["dim"]), int(row["user"]))
            for _, column, _ in METRICS:
                value = row[column]
                if value != "":
                    by_run[key][column].append(float(value))
    return by_run


def belief_of(config: dict) -> str:
    if config["ess_threshold"] > 0:
        return (
            f"{config['particles']:,} particles, resample-move below ESS "
            f"{config['ess_threshold']:g} n, {config.get('mh_steps', 5)} MH steps"
        )
    return f"{config['particles']:,} particles, importance weights"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("a", type=Path, help="simulate output folder A (the reference)")
    parser.add_argument("b", type=Path, help="simulate output folder B (the candidate)")
    parser.add_argument("--out", type=Path, help="append the table to this markdown file")
    args = parser.parse_args()
    configs = [json.loads((d / "config.json").read_text()) for d in (args.a, args.b)]
    same = ("seed", "users", "iterations", "k", "dims", "regret_points", "user_noise")
    differ = [k for k in same if configs[0][k] != configs[1][k]]
    if differ:
        print(f"error: the runs differ in {differ}; pair only runs that differ in the belief")
        return 2
    a, b = curves(args.a), curves(args.b)
    n = configs[0]["iterations"]
    lines = [
        f"A: {belief_of(configs[0])}. B: {belief_of(configs[1])}. "
        f"{configs[0]['users']} users per cell (fewer where a run holds fewer), "
        f"{n} queries of k = {configs[0]['k']}, seed {configs[0]['seed']}; "
        "AUC mean per belief and the paired difference B - A (mean ± SE over users).",
        "",
        "| algorithm | d | users | metric | A | B | B - A | final alignment A / B |",
        "|---|---|---|---|---|---|---|---|",
    ]
    cells = sorted({(alg, d) for alg, d, _ in a} & {(alg, d) for alg, d, _ in b})
    for alg, d in cells:
        users = sorted(
            {u for x, y, u in a if (x, y) == (alg, d)} & {u for x, y, u in b if (x, y) == (alg, d)}
        )
        for name, column, arrow in METRICS:
            pa = np.array([auc(np.array(a[(alg, d, u)][column]), n) for u in users])
            pb = np.array([auc(np.array(b[(alg, d, u)][column]), n) for u in users])
            diff = pb - pa
            se = diff.std(ddof=1) / np.sqrt(len(diff)) if len(diff) > 1 else float("nan")
            final = ""
            if name == "alignment":
                fa = np.mean([a[(alg, d, u)][column][-1] for u in users])
                fb = np.mean([b[(alg, d, u)][column][-1] for u in users])
                final = f"{fa:.3f} / {fb:.3f}"
            lines.append(
                f"| {alg} | {d} | {len(users)} | {name} {arrow} | {pa.mean():.3f} | "
                f"{pb.mean():.3f} | {diff.mean():+.4f} ± {se:.4f} | {final} |"
            )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("a", encoding="utf-8") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
