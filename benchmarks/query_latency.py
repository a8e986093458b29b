"""Time query generation per algorithm and dimension.

For each algorithm and d, a 5,000-particle belief (beta 10) is first updated
with 10 rankings from a simulated user, then ``ask`` is timed over --calls
calls after --warmup untimed ones (median and 90th percentile, milliseconds).
Infogain is timed with each of its searches: the default (256 scored, the
best 8 refined by L-BFGS-B to convergence), the reference code's (one
start) and PrefLab's search before its calibration (4 x 60 Adam steps);
--infogain-calls sets how many calls each gets.
The rows marked "reference path" time what the paper's public code did, for
comparison: 200 single ``ask()`` calls of the ``cmaes`` package plus
scikit-learn's KMeans for CMA-ES-IG, and (with --reference-infogain, slow)
SciPy L-BFGS-B with numerical gradients over the whole k x d query.

    python benchmarks/query_latency.py [--calls 100] [--dims 4 8 16 32] [--k 4]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from preflab._runtime import tune_process
from preflab.algorithms import ParticleBelief, make_generator
from preflab.algorithms.infogain import infogain_objective
from preflab.algorithms.likelihood import outcome_set


def _time(fn: Callable[[], object], calls: int, warmup: int) -> tuple[float, float]:
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(calls):
        start = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(samples), float(np.percentile(samples, 90))


def _belief(dim: int, particles: int) -> ParticleBelief:
    rng = np.random.default_rng(dim)
    truth = rng.standard_normal(dim)
    belief = ParticleBelief(dim=dim, n_particles=particles, rationality=10.0, seed=1)
    for _ in range(10):
        q = rng.uniform(-1, 1, (4, dim))
        belief.update(q, np.argsort(-(q @ truth)))
    return belief


def _reference_cmaes_ig(dim: int, k: int) -> Callable[[], object]:
    import cmaes
    from sklearn.cluster import KMeans

    opt = cmaes.CMA(mean=np.zeros(dim), sigma=0.5, population_size=k, seed=0)

    def ask() -> object:
        samples = np.clip(np.array([opt.ask() for _ in range(200)]), -1, 1)
        return KMeans(k, n_init="auto").fit(samples).cluster_centers_

    return ask


def _reference_infogain(belief: ParticleBelief, k: int) -> Callable[[], object]:
    from scipy.optimize import minimize

    outcomes = outcome_set(k)
    w = belief.weights()
    rng = np.random.default_rng(0)
    d = belief.dim

    def negative(flat: np.ndarray) -> float:
        v, _ = infogain_objective(flat.reshape(1, k, d), belief.particles, w, 10.0, outcomes)
        return -float(v[0])

    def ask() -> object:
        x0 = rng.uniform(-1, 1, k * d)
        return minimize(negative, x0, method="L-BFGS-B", bounds=[(-1, 1)] * (k * d)).x

    return ask


def main() -> None:
    parser = argparse.ArgumentParser(description="Time query generation.")
    parser.add_argument("--dims", type=int, nargs="+", default=[4, 8, 16, 32])
    parser.add_argument("--k", type=int, default=4)
    parser.add_argument("--calls", type=int, default=100)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--particles", type=int, default=5000)
    parser.add_argument("--infogain-calls", type=int, default=20)
    parser.add_argument("--reference-infogain", action="store_true")
    args = parser.parse_args()
    tune_process()

    rows = []
    for dim in args.dims:
        belief = _belief(dim, args.particles)
        for name in ("cmaes-ig", "cmaes", "random"):
            gen = make_generator(name, dim=dim, k=args.k, seed=0)
            med, p90 = _time(lambda g=gen, b=belief: g.ask(b), args.calls, args.warmup)
            rows.append((name, dim, med, p90))
        for search in ("lbfgs", "reference", "adam"):
            gen = make_generator("infogain", dim=dim, k=args.k, seed=0, search=search)
            med, p90 = _time(lambda g=gen, b=belief: g.ask(b), args.infogain_calls, 1)
            label = "infogain" if search == "lbfgs" else f"infogain ({search} search)"
            rows.append((label, dim, med, p90))
        med, p90 = _time(_reference_cmaes_ig(dim, args.k), args.calls, args.warmup)
        rows.append(("cmaes-ig (reference path)", dim, med, p90))
        if args.reference_infogain:
            med, p90 = _time(_reference_infogain(belief, args.k), 3, 0)
            rows.append(("infogain (reference path)", dim, med, p90))

    print(f"query generation, k = {args.k}, {args.particles} particles, {args.calls} calls")
    print(f"| {'algorithm':<27} | {'d':>3} | {'median ms':>10} | {'p90 ms':>10} |")
    print(f"|{'-' * 29}|{'-' * 5}|{'-' * 12}|{'-' * 12}|")
    for name, dim, med, p90 in rows:
        print(f"| {name:<27} | {dim:>3} | {med:>10.2f} | {p90:>10.2f} |")


if __name__ == "__main__":
    main()
