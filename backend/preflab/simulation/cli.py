"""``preflab simulate``: the paper's RQ1 experiment from the command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="run the paper's parameter-estimation simulation (RQ1)",
        description="Simulated users teach a linear reward; writes AUC tables, curves and plots.",
    )
    p.add_argument("--dims", type=int, nargs="+", default=[4, 8, 16, 32])
    p.add_argument("--users", type=int, default=100)
    p.add_argument("--iterations", type=int, default=30)
    p.add_argument("--k", type=int, default=4, help="items per query")
    p.add_argument("--algorithms", nargs="+", default=["cmaes-ig", "cmaes", "infogain"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sigma", type=float, default=0.5, help="initial CMA-ES step size")
    p.add_argument("--n-samples", type=int, default=200, help="CMA-ES-IG samples per query")
    p.add_argument("--particles", type=int, default=5000)
    p.add_argument("--rationality", type=float, default=10.0, help="the belief's beta")
    p.add_argument(
        "--ess-threshold",
        type=float,
        default=0.5,
        help="resample-move when ESS < this fraction of particles (0: plain importance sampling)",
    )
    p.add_argument("--regret-points", type=int, default=5000)
    p.add_argument(
        "--user-noise", choices=["deterministic", "plackett-luce"], default="deterministic"
    )
    p.add_argument("--user-rationality", type=float, default=10.0)
    p.add_argument("--infogain-objective", choices=["paper", "mutual-information"], default="paper")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (parallel over users)")
    p.add_argument("--out", type=Path, default=Path("var/simulate"))
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from preflab.algorithms.registry import algorithm_names

    from .experiment import ExperimentConfig, run_experiment
    from .report import write_report

    unknown = [a for a in args.algorithms if a not in algorithm_names()]
    if unknown:
        print(
            f"error: unknown algorithm(s) {', '.join(unknown)}; "
            f"choose from {', '.join(algorithm_names())}",
            file=sys.stderr,
        )
        return 2
    for name in ("users", "iterations", "particles", "regret_points", "jobs"):
        if getattr(args, name) < 1:
            print(f"error: --{name.replace('_', '-')} must be at least 1", file=sys.stderr)
            return 2
    config = ExperimentConfig(
        dims=tuple(args.dims),
        algorithms=tuple(args.algorithms),
        users=args.users,
        iterations=args.iterations,
        k=args.k,
        seed=args.seed,
        sigma=args.sigma,
        n_samples=args.n_samples,
        particles=args.particles,
        rationality=args.rationality,
        ess_threshold=args.ess_threshold,
        regret_points=args.regret_points,
        user_noise=args.user_noise,
        user_rationality=args.user_rationality,
        generator_options={"infogain": {"objective": args.infogain_objective}},
    )

    def progress(it: Any, total: int) -> Any:
        return tqdm(it, total=total, desc="simulated users", unit="run", file=sys.stderr)

    try:
        runs = run_experiment(config, jobs=args.jobs, progress=progress)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    write_report(runs, config, args.out)
    print((args.out / "table1.md").read_text())
    print(
        f"wrote {args.out}/: summary.csv, curves.csv, runtime.csv, table1.md, "
        "quality.png, alignment.png"
    )
    return 0
