"""The RQ1 runs behind the README's Table 1, in both modes.

The paper's parameter-estimation protocol (d in {4, 8, 16, 32}, 30 queries of
k = 4, 5,000 particles, beta 10, sigma 0.5, noise-free users, seed 0), run
twice:

- ``paper``: ``preflab simulate --paper``, the reference code's choices (the
  belief learns from each ranking's top choice by plain importance sampling,
  alignment cos(E[w], w*), quality mean cosine, regret from the first query,
  Infogain searching from one start), to compare with the paper's numbers;
- ``preflab``: PrefLab's defaults (full-ranking belief with resample-move,
  alignment E_w[cos(w, w*)], quality mean true reward, regret from the prior,
  Infogain's calibrated multi-start search).

Outputs go to benchmarks/results/table1/<mode>/.

    python benchmarks/table1.py [--jobs 2] [--users 100] [--only paper|preflab]
        [--cluster tcp://HOST:8786]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from preflab.cli import main as preflab

RESULTS = Path(__file__).resolve().parent / "results" / "table1"
MODES = {"paper": ["--paper"], "preflab": []}


def run() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--users", type=int, default=100)
    parser.add_argument("--only", choices=sorted(MODES), help="run one mode")
    parser.add_argument("--cluster", help="a Dask scheduler address (instead of --jobs)")
    args = parser.parse_args()
    where = ["--cluster", args.cluster] if args.cluster else ["--jobs", str(args.jobs)]
    for name, switches in MODES.items():
        if args.only and name != args.only:
            continue
        code = preflab(
            [
                "simulate",
                *switches,
                "--dims", "4", "8", "16", "32",
                "--users", str(args.users),
                "--iterations", "30",
                "--k", "4",
                "--algorithms", "cmaes-ig", "cmaes", "infogain",
                "--seed", "0",
                *where,
                "--out", str(RESULTS / name),
            ]
        )  # fmt: skip
        if code:
            return code
    return 0


if __name__ == "__main__":
    sys.exit(run())
