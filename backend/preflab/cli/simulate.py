"""``preflab simulate``: the paper's simulated evaluation (RQ1, RQ2) from the command line."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from preflab.cli import common
from preflab.resources import data_home

if TYPE_CHECKING:
    from collections.abc import Sequence

    from preflab.simulation.experiment import ExperimentConfig, ItemSet, UserRun

# Switches whose default depends on the preset (PrefLab's or --paper's), with their
# ExperimentConfig field. None on the command line means "the preset's value".
_PRESET_SWITCHES = {
    "belief_update": "belief_update",
    "alignment": "alignment",
    "quality": "quality",
    "regret_curve": "regret_from_prior",
    "ess_threshold": "ess_threshold",
}


def _default_jobs() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def register(subparsers: common.Subparsers) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="run the paper's simulated evaluation (RQ1 parameter estimation, RQ2 domains)",
        description=(
            "Simulated users teach a linear reward; writes AUC tables, curves and plots. "
            "Defaults are PrefLab's choices; --paper selects the paper's reference code's "
            "(docs/simulation.md explains each switch)."
        ),
    )
    p.add_argument(
        "--paper",
        action="store_true",
        help="the reference code's choices: top-choice belief update, plain importance "
        "sampling, alignment cos(E[w], w*), quality mean cosine, regret curve without t = 0, "
        "Infogain's one-start search; switches given as well override single choices",
    )
    _add_run_options(p)
    _add_belief_and_measure_options(p)
    _add_user_and_infogain_options(p)
    _add_domain_and_worker_options(p)
    p.set_defaults(handler=run)


def _add_run_options(p: argparse.ArgumentParser) -> None:
    """The sizes of the experiment and the generators' settings."""
    p.add_argument("--dims", type=int, nargs="+", default=None, help="default 4 8 16 32")
    p.add_argument(
        "--users",
        type=int,
        default=100,
        help="simulated users per dimension (per domain with --rq2), each met by every "
        "algorithm (default %(default)s)",
    )
    p.add_argument(
        "--iterations", type=int, default=30, help="queries per user (default %(default)s)"
    )
    p.add_argument("--k", type=int, default=4, help="items per query")
    p.add_argument(
        "--algorithms",
        nargs="+",
        default=["cmaes-ig", "cmaes", "infogain"],
        help="query generators to compare, by registered name, e.g. also random "
        "(default cmaes-ig cmaes infogain)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seeds every random stream: each user's w*, regret points and ranking noise, "
        "the belief's particles and the generator (default %(default)s)",
    )
    p.add_argument("--sigma", type=float, default=0.5, help="initial CMA-ES step size")
    p.add_argument("--n-samples", type=int, default=200, help="CMA-ES-IG samples per query")
    p.add_argument(
        "--particles",
        type=int,
        default=5000,
        help="particles of each user's belief (default %(default)s)",
    )
    p.add_argument("--rationality", type=float, default=10.0, help="the belief's beta")


def _add_belief_and_measure_options(p: argparse.ArgumentParser) -> None:
    """How the belief learns and what is measured (the switches --paper presets)."""
    p.add_argument(
        "--ess-threshold",
        type=float,
        default=None,
        help="resample-move when ESS < this fraction of particles; 0: plain importance "
        "sampling (default 0.5, --paper 0)",
    )
    p.add_argument(
        "--mh-steps",
        type=int,
        default=5,
        help="Metropolis-Hastings steps of each resample-move (default 5)",
    )
    p.add_argument(
        "--belief-update",
        choices=["full", "top-choice"],
        default=None,
        help="learn from the whole ranking (default) or its top choice only (--paper)",
    )
    p.add_argument(
        "--alignment",
        choices=["expected-cosine", "mean-cosine"],
        default=None,
        help="E_w[cos(w, w*)], the paper's eq. 6 (default), or cos(E[w], w*) (--paper)",
    )
    p.add_argument(
        "--quality",
        choices=["reward", "cosine"],
        default=None,
        help="mean true reward of the shown items, the paper's eq. 8 (default), or mean "
        "cosine to w* (--paper)",
    )
    p.add_argument(
        "--regret-curve",
        choices=["from-prior", "from-first-query"],
        default=None,
        help="regret AUC over t = 0..T, the prior included (default), or t = 1..T (--paper)",
    )
    p.add_argument(
        "--regret-points",
        type=int,
        default=5000,
        help="N(0, I) points each user's regret is measured over; with --domain (or --rq2) "
        "its items instead (default %(default)s)",
    )


def _add_user_and_infogain_options(p: argparse.ArgumentParser) -> None:
    """The simulated users' answers and Infogain's query search."""
    p.add_argument(
        "--user-noise",
        choices=["deterministic", "plackett-luce"],
        default="deterministic",
        help="simulated users rank by true reward (default, as behind the paper's Table 1) "
        "or sample the ranking from Plackett-Luce with --user-rationality",
    )
    p.add_argument(
        "--user-rationality",
        type=float,
        default=10.0,
        help="the simulated users' beta under --user-noise plackett-luce (default %(default)s)",
    )
    p.add_argument(
        "--infogain-objective",
        choices=["paper", "mutual-information"],
        default=None,
        help="Infogain's eq. 5 as the paper writes it (default, also --paper), or with the "
        "posterior-predictive entropy as first term: the exact mutual information",
    )
    p.add_argument(
        "--infogain-omega-hat",
        choices=["mean", "map"],
        default=None,
        help="Infogain's estimate in eq. 5: posterior mean (default, and the reference "
        "code's) or the MAP particle (the paper's text)",
    )
    p.add_argument(
        "--infogain-search",
        choices=["lbfgs", "reference", "adam"],
        default=None,
        help="multi-start L-BFGS-B to convergence (default), one start (--paper), or the "
        "uncalibrated 4 x 60 Adam steps",
    )


def _add_domain_and_worker_options(p: argparse.ArgumentParser) -> None:
    """Where queries come from (RQ2's domains), where the runs run, where results go."""
    p.add_argument(
        "--domain",
        metavar="NAME",
        help="project queries onto a domain's items (a name in --domains-dir or a .npz path); "
        "regret is measured over its items (the paper's RQ2 protocol)",
    )
    p.add_argument(
        "--rq2",
        action="store_true",
        help="run the paper's RQ2 on --rq2-domains and write its tables beside the paper's",
    )
    p.add_argument(
        "--rq2-domains",
        nargs="+",
        metavar="NAME",
        default=None,
        help="domains for --rq2 (default: lunar-lander driving robot-face robot-voice)",
    )
    # The server's domains folder (var/domains in a checkout; preflab.resources.data_home).
    p.add_argument(
        "--domains-dir",
        type=Path,
        default=data_home() / "domains",
        help="folder the names of --domain and --rq2-domains are looked up in "
        "(default %(default)s)",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=_default_jobs(),
        help="local worker processes (default: this machine's cores; 1: in this process)",
    )
    p.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="run on the Dask cluster whose scheduler is at ADDRESS (e.g. tcp://10.0.0.5:8786) "
        "instead of local processes; results are identical",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("var/simulate"),
        help="folder to write the tables, curves and plots into (default %(default)s)",
    )


def build_config(args: argparse.Namespace, **extra: Any) -> ExperimentConfig:
    """The ExperimentConfig the arguments describe (raises ValueError on bad values)."""
    from preflab.simulation.experiment import PAPER, PAPER_GENERATOR_OPTIONS, ExperimentConfig

    base: dict[str, Any] = dict(PAPER) if args.paper else {}
    options: dict[str, dict[str, Any]] = (
        {a: dict(o) for a, o in PAPER_GENERATOR_OPTIONS.items()} if args.paper else {}
    )
    for switch, name in _PRESET_SWITCHES.items():
        value = getattr(args, switch)
        if value is not None:
            base[name] = value == "from-prior" if switch == "regret_curve" else value
    for option in ("objective", "omega_hat", "search"):
        value = getattr(args, f"infogain_{option}")
        if value is not None:
            options.setdefault("infogain", {})[option] = value
    settings: dict[str, Any] = {
        **base,
        "dims": tuple(args.dims) if args.dims else (4, 8, 16, 32),
        "algorithms": tuple(args.algorithms),
        "users": args.users,
        "iterations": args.iterations,
        "k": args.k,
        "seed": args.seed,
        "sigma": args.sigma,
        "n_samples": args.n_samples,
        "particles": args.particles,
        "mh_steps": args.mh_steps,
        "rationality": args.rationality,
        "regret_points": args.regret_points,
        "user_noise": args.user_noise,
        "user_rationality": args.user_rationality,
        "generator_options": options,
    }
    return ExperimentConfig(**{**settings, **extra})


def load_items(name: str, domains_dir: Path) -> ItemSet:
    """A domain's items, by name (a file in ``domains_dir`` or built-in) or .npz path."""
    from preflab.domains.files import read_domain_file
    from preflab.domains.registry import DomainRegistry
    from preflab.errors import DomainError, NotFound
    from preflab.simulation.experiment import ItemSet

    path = Path(name)
    try:
        if path.suffix == ".npz":
            domain = read_domain_file(path)
        else:
            domain = DomainRegistry(domains_dir).get(name)
    except (DomainError, NotFound) as exc:
        raise ValueError(str(exc)) from None
    return ItemSet(domain.name, domain.features, domain.fingerprint)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from preflab.simulation.experiment import run_experiment

    problem = _problem(args)
    if problem:
        return common.fail(problem)

    def progress(it: Any, total: int) -> Any:
        return tqdm(it, total=total, desc="simulated users", unit="run", file=sys.stderr)

    try:
        if args.rq2:
            return _run_rq2(args, progress)
        config = _experiment_config(args)
        runs = run_experiment(config, jobs=args.jobs, cluster=args.cluster, progress=progress)
    except ValueError as exc:
        return common.fail(str(exc))
    _report(runs, config, args.out)
    return 0


def _problem(args: argparse.Namespace) -> str | None:
    """What is wrong with the arguments, if anything."""
    from preflab.algorithms.registry import algorithm_names

    unknown = [a for a in args.algorithms if a not in algorithm_names()]
    if unknown:
        return (
            f"unknown algorithm(s) {', '.join(unknown)}; choose from {', '.join(algorithm_names())}"
        )
    for name in ("users", "iterations", "particles", "regret_points", "jobs"):
        if getattr(args, name) < 1:
            return f"--{name.replace('_', '-')} must be at least 1"
    if args.rq2 and args.domain:
        return "--rq2 runs its own domains (--rq2-domains); drop --domain"
    return None


def _run_rq2(args: argparse.Namespace, progress: Any) -> int:
    from preflab.simulation.rq2 import RQ2_DOMAINS, run_rq2

    names = args.rq2_domains or list(RQ2_DOMAINS)
    items = [load_items(n, args.domains_dir) for n in names]
    configs = [build_config(args, dims=(i.dim,), domain=i) for i in items]
    run_rq2(configs, args.out, jobs=args.jobs, cluster=args.cluster, progress=progress)
    print((args.out / "rq2.md").read_text())
    print(f"wrote {args.out}/: rq2.md, summary.csv, tests.csv, curves.csv, quality.png")
    return 0


def _experiment_config(args: argparse.Namespace) -> ExperimentConfig:
    """RQ1's ExperimentConfig, on --domain's items if given (ValueError on bad values)."""
    extra: dict[str, Any] = {}
    if args.domain:
        domain = load_items(args.domain, args.domains_dir)
        if args.dims and tuple(args.dims) != (domain.dim,):
            raise ValueError(
                f"domain {domain.name!r} is {domain.dim}-dimensional; drop --dims or give "
                f"--dims {domain.dim}"
            )
        extra = {"domain": domain, "dims": (domain.dim,)}
    return build_config(args, **extra)


def _report(runs: Sequence[UserRun], config: ExperimentConfig, out: Path) -> None:
    from preflab.simulation.report import write_report

    write_report(runs, config, out)
    print((out / "table1.md").read_text())
    print(
        f"wrote {out}/: summary.csv, curves.csv, runtime.csv, table1.md, config.json, "
        "quality.png, alignment.png"
    )
