"""PrefLab's generators beside BoTorch's preference BO, on the same simulated users.

The peer is what a lab would pick off the shelf for preference learning over
a dataset: BoTorch's PairwiseGP (Chu & Ghahramani's preference GP, Laplace
approximation) with the qEUBO acquisition (Astudillo et al. 2023, expected
utility of the best option), maximised over the dataset's items by BoTorch's
sequential greedy ``optimize_acqf_discrete``. Each ranking of k items is
given to it as its k (k - 1) / 2 pairwise comparisons; its first query is k
random items. Its recommendation (for regret) is the item with the highest
posterior mean.

PrefLab's generators run exactly as ``preflab simulate --domain`` runs them
(PrefLab's defaults, and CMA-ES-IG also as the paper ran it), on the same
users: omega* uniform in the unit ball, noise-free rankings, items uniform
in the unit ball.

Printed per algorithm: AUC of quality (mean true reward, and mean cosine as
the paper's code measured it), AUC of regret over rounds 1..T, regret at the
last round, the share of users at zero regret then, distinct items shown
(all rounds, and the second half), queries that repeat an item set already
shown, and the median milliseconds per round (proposing the query plus
learning from its ranking).

Needs the ``peers`` extra (torch, botorch):

    python benchmarks/peers.py [--dims 4 8] [--users 20] [--rounds 20] [--items 1000]
        [--out benchmarks/results/peers.md]
"""

from __future__ import annotations

import argparse
import itertools
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from preflab._runtime import tune_process
from preflab.domains.synthetic import synthetic_domain
from preflab.simulation.experiment import (
    PAPER_GENERATOR_OPTIONS,
    ExperimentConfig,
    ItemSet,
    UserRun,
    generator_seed,
    participant,
    run_experiment,
)
from preflab.simulation.metrics import auc, quality, regret

ITEM_SEED = 20250  # the dataset's seed (items uniform in the unit ball)
QEUBO = "qeubo"
# PrefLab's rows: (label, algorithm, generator options).
PREFLAB_ROWS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("CMA-ES-IG (PrefLab)", "cmaes-ig", {}),
    ("CMA-ES-IG (paper)", "cmaes-ig", PAPER_GENERATOR_OPTIONS["cmaes-ig"]),
    ("CMA-ES (PrefLab)", "cmaes", {}),
    ("Infogain (PrefLab)", "infogain", {}),
)


def ranking_to_comparisons(items: Sequence[int], ranking: Sequence[int]) -> list[tuple[int, int]]:
    """(winner, loser) item pairs implied by ``ranking`` (rows of ``items``, best first)."""
    ordered = [int(items[r]) for r in ranking]
    return [(ordered[i], ordered[j]) for i, j in itertools.combinations(range(len(ordered)), 2)]


def qeubo_user(config: ExperimentConfig, dim: int, user: int) -> UserRun:
    """One simulated user taught by PairwiseGP + qEUBO over the domain's items."""
    import torch
    from botorch.acquisition.preference import qExpectedUtilityOfBestOption
    from botorch.fit import fit_gpytorch_mll
    from botorch.models.pairwise_gp import PairwiseGP, PairwiseLaplaceMarginalLogLikelihood
    from botorch.optim import optimize_acqf_discrete
    from botorch.sampling import SobolQMCNormalSampler

    assert config.domain is not None
    features = config.domain.features
    who = participant(config, dim, user)
    seed = generator_seed(config, dim, user)
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    choices = torch.tensor(features, dtype=torch.float64)
    n, k = config.iterations, config.k

    seen: list[int] = []  # dataset rows with comparisons, in first-seen order
    comparisons: list[tuple[int, int]] = []
    reg = np.zeros(n + 1)
    qual_cos, qual_reward = np.zeros(n), np.zeros(n)
    ask_s, tell_s = np.zeros(n), np.zeros(n)
    shown: list[np.ndarray] = []
    model: Any = None
    reg[0] = regret(np.zeros(dim), who.omega_star, features)  # no data: the first item
    for t in range(n):
        start = time.perf_counter()
        if model is None:
            rows = rng.choice(features.shape[0], size=k, replace=False)
        else:
            acq = qExpectedUtilityOfBestOption(
                pref_model=model, sampler=SobolQMCNormalSampler(torch.Size([256]), seed=seed + t)
            )
            picked, _ = optimize_acqf_discrete(acq, q=k, choices=choices, unique=True)
            rows = np.array(
                [int(torch.argmin(torch.cdist(p[None], choices)).item()) for p in picked]
            )
        ask_s[t] = time.perf_counter() - start
        shown.append(rows)
        query = features[rows]
        ranking = who.user.rank(query)
        start = time.perf_counter()
        for row in rows:
            if int(row) not in seen:
                seen.append(int(row))
        index = {row: i for i, row in enumerate(seen)}
        comparisons += [(index[w], index[lo]) for w, lo in ranking_to_comparisons(rows, ranking)]
        model = PairwiseGP(
            torch.tensor(features[seen], dtype=torch.float64),
            torch.tensor(comparisons, dtype=torch.long),
        )
        fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
        with torch.no_grad():
            utility = model.posterior(choices).mean.squeeze(-1).numpy()
        tell_s[t] = time.perf_counter() - start
        best = int(np.argmax(utility))
        true = features @ who.omega_star
        reg[t + 1] = float(true.max() - true[best])
        qual_cos[t] = quality(query, who.omega_star, "cosine")
        qual_reward[t] = quality(query, who.omega_star, "reward")
    nan = np.full(n + 1, np.nan)
    curves = {
        "alignment_mean_cosine": nan,
        "alignment_expected_cosine": nan,
        "regret": reg,
        "quality_cosine": qual_cos,
        "quality_reward": qual_reward,
        "step_size": nan,
    }
    return UserRun(QEUBO, dim, user, curves, ask_s, tell_s, shown=np.stack(shown))


def describe_runs(runs: Sequence[UserRun], rounds: int) -> dict[str, float]:
    half = rounds // 2
    regrets = np.stack([r.curves["regret"] for r in runs])
    repeats, distinct, distinct_late = [], [], []
    for r in runs:
        assert r.shown is not None
        sets = [frozenset(s.tolist()) for s in r.shown]
        repeats.append(sum(1 for i, s in enumerate(sets) if s in sets[:i]))
        distinct.append(len(set(r.shown.ravel().tolist())))
        distinct_late.append(len(set(r.shown[half:].ravel().tolist())))
    per_round = np.concatenate([r.ask_seconds + r.tell_seconds for r in runs]) * 1000.0
    return {
        "quality_reward": float(np.mean([auc(r.curves["quality_reward"], rounds) for r in runs])),
        "quality_cosine": float(np.mean([auc(r.curves["quality_cosine"], rounds) for r in runs])),
        "regret_auc": float(np.mean([auc(r.curves["regret"][1:], rounds) for r in runs])),
        "regret_last": float(regrets[:, -1].mean()),
        "regret_mid": float(regrets[:, half].mean()),
        "zero_last": float(np.mean(regrets[:, -1] == 0.0)),
        "zero_mid": float(np.mean(regrets[:, half] == 0.0)),
        "distinct": float(np.mean(distinct)),
        "distinct_late": float(np.mean(distinct_late)),
        "repeats": float(np.mean(repeats)),
        "ms_per_round": float(np.median(per_round)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dims", type=int, nargs="+", default=[4, 8])
    parser.add_argument("--users", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=20)
    parser.add_argument("--items", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--skip", nargs="*", default=[], help="row labels to leave out")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    tune_process()
    import torch

    torch.set_num_threads(1)

    half = args.rounds // 2
    lines = [
        "# PrefLab's generators beside BoTorch's PairwiseGP + qEUBO",
        "",
        f"{args.users} simulated users per d, {args.rounds} noise-free rankings of 4, "
        f"{args.items} items uniform in the unit ball (seed {ITEM_SEED}), omega* uniform in the "
        "unit ball. Quality AUC: mean true reward (PrefLab's definition) and mean cosine (the "
        f"paper's code's); regret AUC over rounds 1..{args.rounds}; 'zero' is the share of users "
        f"whose recommended item is their best; distinct items over all rounds / rounds "
        f"{half + 1}..{args.rounds}; repeats: queries showing an item set already shown; ms per "
        "round: proposing the query plus learning from its ranking (median).",
        "",
    ]
    for dim in args.dims:
        domain = synthetic_domain(dim, n_items=args.items, seed=ITEM_SEED)
        base = ExperimentConfig(
            dims=(dim,),
            algorithms=("cmaes-ig",),
            users=args.users,
            iterations=args.rounds,
            domain=ItemSet(domain.name, domain.features, domain.fingerprint),
        )
        rows: list[tuple[str, dict[str, float]]] = []
        per_user: dict[str, dict[str, np.ndarray]] = {}
        for label, algorithm, options in PREFLAB_ROWS:
            if label in args.skip:
                continue
            config = replace(base, algorithms=(algorithm,), generator_options={algorithm: options})
            runs = sorted(run_experiment(config, jobs=args.jobs), key=lambda r: r.user)
            rows.append((label, describe_runs(runs, args.rounds)))
            per_user[label] = {
                kind: np.array([auc(r.curves[f"quality_{kind}"], args.rounds) for r in runs])
                for kind in ("reward", "cosine")
            }
            print(dim, label, rows[-1], flush=True)
        if "BoTorch qEUBO" not in args.skip:
            runs = [qeubo_user(base, dim, u) for u in range(args.users)]
            rows.append(("BoTorch PairwiseGP + qEUBO", describe_runs(runs, args.rounds)))
            print(dim, "qEUBO", rows[-1], flush=True)
        lines += [
            f"## d = {dim}",
            "",
            "| algorithm | quality AUC (reward / cosine) | regret AUC | regret at round "
            f"{half} / {args.rounds} | zero regret at round {half} / {args.rounds} | distinct "
            "items (all / late) | repeated queries | ms per round |",
            "|---|---|---:|---|---|---|---:|---:|",
        ]
        for label, m in rows:
            lines.append(
                f"| {label} | {m['quality_reward']:.3f} / {m['quality_cosine']:.3f} | "
                f"{m['regret_auc']:.4f} | {m['regret_mid']:.4f} / {m['regret_last']:.4f} | "
                f"{100 * m['zero_mid']:.0f} % / {100 * m['zero_last']:.0f} % | "
                f"{m['distinct']:.1f} / {m['distinct_late']:.1f} | {m['repeats']:.1f} | "
                f"{m['ms_per_round']:.1f} |"
            )
        ours, theirs = "CMA-ES-IG (PrefLab)", "CMA-ES-IG (paper)"
        if ours in per_user and theirs in per_user:
            diffs = []
            for kind in ("reward", "cosine"):
                d = per_user[ours][kind] - per_user[theirs][kind]
                se = d.std(ddof=1) / np.sqrt(len(d))
                diffs.append(f"{d.mean():+.4f} ± {se:.4f} ({kind})")
            lines += ["", f"Quality AUC, {ours} − {theirs}, paired over users (mean ± SE): "
                      + ", ".join(diffs)]  # fmt: skip
        lines.append("")
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
