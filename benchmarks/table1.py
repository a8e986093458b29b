"""The full-size RQ1 run behind the README's Table 1.

Runs the paper's parameter-estimation protocol (100 users, d in {4, 8, 16, 32},
30 queries of k = 4, 5,000 particles, beta 10, sigma 0.5, deterministic users)
twice: once with the belief as the paper's reference code ran it (plain
importance sampling, ``--ess-threshold 0``) and once with PrefLab's default
resample-move belief. Outputs go to benchmarks/results/table1/ and
benchmarks/results/table1-resample-move/.

    python benchmarks/table1.py [--jobs 2] [--users 100]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from preflab.cli import main as preflab

RESULTS = Path(__file__).resolve().parent / "results"
VARIANTS = {"table1": "0", "table1-resample-move": "0.5"}


def run() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--users", type=int, default=100)
    parser.add_argument("--only", choices=sorted(VARIANTS), help="run one variant")
    args = parser.parse_args()
    for name, ess in VARIANTS.items():
        if args.only and name != args.only:
            continue
        code = preflab(
            [
                "simulate",
                "--dims", "4", "8", "16", "32",
                "--users", str(args.users),
                "--iterations", "30",
                "--k", "4",
                "--algorithms", "cmaes-ig", "cmaes", "infogain",
                "--seed", "0",
                "--ess-threshold", ess,
                "--jobs", str(args.jobs),
                "--out", str(RESULTS / name),
            ]
        )  # fmt: skip
        if code:
            return code
    return 0


if __name__ == "__main__":
    sys.exit(run())
