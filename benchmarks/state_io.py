"""State I/O per ranking: bytes a ranking writes, and the cost of encoding and decoding a state.

Runs one trial's optimizer in-process (no server) on the synthetic 6-D domain
for ``--rankings`` rankings of a noise-free simulated user and, after every
ranking, turns its state into the server's stored parts (``split_parts``)
exactly as a ranking submit does. Prints per belief setting and checkpoint
interval: the bytes of the parts that changed (what a ranking writes), the
time to encode the state, and the time to decode the stored state into a live
optimizer (what a ranking on a cache miss pays), at the 10th and last ranking.

``--checkpoint-every 1`` stores the particle arrays after every ranking, as
PrefLab did before checkpoints; the default compares 1 with the belief's
``CHECKPOINT_EVERY``.

    .venv/bin/python benchmarks/state_io.py
    .venv/bin/python benchmarks/state_io.py --rankings 30 --out benchmarks/results/state_io.md
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from preflab.algorithms import ParticleBelief
from preflab.domains import synthetic_domain
from preflab.protocols.schema import Optimizer
from preflab.services.optimizer import TrialOptimizer, split_parts

BELIEFS = {
    "shipped: 2,000 particles, resample-move (ESS 0.5, 3 MH steps)": {
        "n_particles": 2000,
        "ess_threshold": 0.5,
        "mh_steps": 3,
    },
    "paper's study code: 10,000 particles, importance weights": {
        "n_particles": 10_000,
        "ess_threshold": 0.0,
    },
}


def run(settings: Optimizer, rankings: int, every: int, algorithm: str) -> dict[str, float]:
    ParticleBelief.CHECKPOINT_EVERY = every
    features = synthetic_domain(6).features
    rng = np.random.default_rng(0)
    omega = rng.standard_normal(6)
    opt = TrialOptimizer.fresh(algorithm=algorithm, dim=6, settings=settings, seed=1)
    _, items = opt.ask(features)
    old = split_parts(opt.state_dicts())
    written, encode, decode = [], [], {}
    for t in range(1, rankings + 1):
        shown = features[items]
        opt.tell(shown, [int(i) for i in np.argsort(-(shown @ omega))])
        _, items = opt.ask(features)
        began = time.perf_counter()
        parts = split_parts(opt.state_dicts())
        encode.append(time.perf_counter() - began)
        written.append(sum(len(v) for k, v in parts.items() if old.get(k) != v))
        old = parts
        if t in (10, rankings):
            times = []
            for _ in range(5):
                began = time.perf_counter()
                TrialOptimizer.from_parts(algorithm=algorithm, dim=6, k=settings.k, parts=parts)
                times.append(time.perf_counter() - began)
            decode[t] = statistics.median(times)
    return {
        "written_mean_kb": statistics.mean(written) / 1024,
        "written_max_kb": max(written) / 1024,
        "state_kb": sum(len(v) for v in old.values()) / 1024,
        "encode_ms": statistics.median(encode) * 1000,
        "decode_10_ms": decode[10] * 1000,
        "decode_last_ms": decode[rankings] * 1000,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rankings", type=int, default=30)
    parser.add_argument("--algorithm", default="cmaes-ig")
    parser.add_argument("--checkpoint-every", type=int, nargs="+")
    parser.add_argument("--out", type=Path, help="append the table to this markdown file")
    args = parser.parse_args()
    if args.rankings < 10:
        parser.error("--rankings must be at least 10")
    default_every = ParticleBelief.CHECKPOINT_EVERY
    intervals = args.checkpoint_every or [1, default_every]
    lines = [
        f"State I/O of one {args.algorithm} trial (synthetic-d6, k = 3, {args.rankings} "
        "rankings of a noise-free user; medians of encode, median of 5 decodes):",
        "",
        "| belief | arrays stored every | written per ranking, mean / max kB | whole state kB "
        f"| encode ms | decode ms at ranking 10 / {args.rankings} |",
        "|---|---|---|---|---|---|",
    ]
    for label, belief in BELIEFS.items():
        settings = Optimizer(k=3, **belief)
        for every in intervals:
            r = run(settings, args.rankings, every, args.algorithm)
            when = "ranking" if every == 1 else f"{every} rankings or move"
            lines.append(
                f"| {label} | {when} | {r['written_mean_kb']:.1f} / {r['written_max_kb']:.1f} | "
                f"{r['state_kb']:.0f} | {r['encode_ms']:.2f} | "
                f"{r['decode_10_ms']:.2f} / {r['decode_last_ms']:.2f} |"
            )
    ParticleBelief.CHECKPOINT_EVERY = default_every
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("a", encoding="utf-8") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
