"""The Plackett-Luce ranking model (the paper's eqs. 2-3).

A user shown a query Q of K items picks the best one with probability
softmax(beta * R)_i (Luce-Shepard), removes it, and repeats on the rest:

    P(ranking | Q, omega) = prod_i softmax(beta * Q[remaining_i] @ omega)[chosen_i]

Everything here is vectorised over many reward vectors (particles) at once.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ._validation import FloatArray, IntArray


def ranking_log_likelihood(rewards: FloatArray, ranking: IntArray) -> FloatArray:
    """Log Plackett-Luce probability of ``ranking`` for each row of ``rewards``.

    ``rewards`` has shape (..., K) (already multiplied by the rationality),
    ``ranking`` lists item indices, most preferred first.
    """
    return ranked_log_likelihood([rewards[..., int(j)] for j in ranking])


def ranked_log_likelihood(ranked: Sequence[FloatArray]) -> FloatArray:
    """Log Plackett-Luce probability of a ranking, given its items' rewards in rank order.

    ``ranked[i]`` holds the reward of the item ranked i-th (most preferred
    first), as arrays of one shape (e.g. particles x queries); the result has
    that shape. It is the sum over choices, each against the items still
    remaining,

        sum_i  ranked[i] - LSE_{j >= i} ranked[j],

    with the log-sum-exp grown one item at a time from the least preferred up
    (stable for any reward gap). Whole-array operations throughout: numpy runs
    them far faster than a reduction over a short last axis of length K, or
    than its own ``logaddexp``. The last choice has probability 1 and adds nothing.
    """
    if len(ranked) < 2:
        raise ValueError(f"a ranking needs at least 2 items, got {len(ranked)}")
    lse = ranked[-1]
    total = np.zeros(np.shape(lse))
    for r in reversed(ranked[:-1]):
        # log(e^a + e^b) = max(a, b) + log1p(e^-|a - b|)
        lse = np.maximum(lse, r) + np.log1p(np.exp(-np.abs(lse - r)))
        total += r - lse
    return total


def top_choice_log_likelihood(ranked: Sequence[FloatArray]) -> FloatArray:
    """Log probability of the ranking's first pick alone (eq. 2), items in rank order.

    ``ranked[0] - LSE_j ranked[j]``: the Luce-Shepard choice of the best item
    from the whole query, ignoring how the rest were ordered. The paper's
    reference code updated its belief this way; PrefLab's default uses the
    whole ranking (:func:`ranked_log_likelihood`).
    """
    if len(ranked) < 2:
        raise ValueError(f"a ranking needs at least 2 items, got {len(ranked)}")
    lse = ranked[-1]
    for r in reversed(ranked[:-1]):
        lse = np.maximum(lse, r) + np.log1p(np.exp(-np.abs(lse - r)))
    return np.asarray(ranked[0] - lse, dtype=np.float64)


def plackett_luce_log_likelihood(
    query: FloatArray, ranking: IntArray, omegas: FloatArray, rationality: float
) -> FloatArray:
    """log P(ranking | Q, omega) for every omega (row of ``omegas``)."""
    return ranking_log_likelihood(rationality * (omegas @ query.T), ranking)


@dataclass(frozen=True)
class OutcomeSet:
    """The outcomes a K-item query can produce, in a form that vectorises.

    Each outcome m has log-probability
        L_m = sum_j chosen[m, j] * R_j - sum_s uses[m, s] * LSE_{j in subsets[s]}(R_j),
    which covers both full rankings (all K! orderings) and top choice only.
    """

    chosen: NDArray[np.float64]  # (M, K): 1 where item j is picked at some step of outcome m
    subsets: NDArray[np.bool_]  # (S, K): the remaining sets a choice is made from
    uses: NDArray[np.float64]  # (M, S): 1 where outcome m chooses from subsets[s]
    orderings: tuple[tuple[int, ...], ...]  # for full rankings: the ordering of each outcome

    @property
    def subset_matrix(self) -> NDArray[np.float64]:
        """``subsets`` as 0/1 floats, for matrix products."""
        return self.subsets.astype(np.float64)

    @property
    def n_outcomes(self) -> int:
        return int(self.chosen.shape[0])


@lru_cache(maxsize=32)
def full_rankings(k: int) -> OutcomeSet:
    """All k! orderings; the last choice (a single remaining item) is certain."""
    orderings = tuple(itertools.permutations(range(k)))
    subsets: dict[frozenset[int], int] = {}
    chosen = np.zeros((len(orderings), k))
    uses_rows: list[list[int]] = []
    for m, order in enumerate(orderings):
        row: list[int] = []
        for i in range(k - 1):
            chosen[m, order[i]] = 1.0
            rest = frozenset(order[i:])
            row.append(subsets.setdefault(rest, len(subsets)))
        uses_rows.append(row)
    masks = np.zeros((len(subsets), k), dtype=bool)
    for subset, s in subsets.items():
        masks[s, list(subset)] = True
    uses = np.zeros((len(orderings), len(subsets)))
    for m, row in enumerate(uses_rows):
        uses[m, row] = 1.0
    return OutcomeSet(chosen=chosen, subsets=masks, uses=uses, orderings=orderings)


@lru_cache(maxsize=32)
def top_choice(k: int) -> OutcomeSet:
    """Only the first pick (used beyond k = 4, where k! orderings get too many)."""
    return OutcomeSet(
        chosen=np.eye(k),
        subsets=np.ones((1, k), dtype=bool),
        uses=np.ones((k, 1)),
        orderings=tuple((j,) for j in range(k)),
    )


def outcome_set(k: int, max_full_k: int = 4) -> OutcomeSet:
    return full_rankings(k) if k <= max_full_k else top_choice(k)


@dataclass(frozen=True)
class ChoiceTerms:
    """Intermediate terms of ``outcome_log_probs`` that the gradient reuses.

    ``subset_softmax[..., s, j]`` is the choice probability of item j within
    ``subsets[s]``; it is only materialised on the rare overflow-safe path, the
    common path keeps it factored as shifted_exp_j / subset_sums_s.
    """

    shifted_exp: FloatArray | None  # (..., K): exp(R - max R)
    subset_sums: FloatArray | None  # (..., S): sum of shifted_exp over each subset
    subset_softmax: FloatArray | None = None  # (..., S, K)


def outcome_log_probs(rewards: FloatArray, outcomes: OutcomeSet) -> tuple[FloatArray, ChoiceTerms]:
    """Log-probabilities (..., M) of every outcome for rewards (..., K).

    Each subset's log-sum-exp is taken relative to the largest reward of the
    query, which is exact unless a whole subset lies ~575 nats below it (far
    beyond the rationalities and feature scales of a study); that case is
    detected and computed subset by subset instead.
    """
    top = rewards.max(axis=-1, keepdims=True)
    shifted_exp = np.exp(rewards - top)
    sums = shifted_exp @ outcomes.subset_matrix.T
    if np.min(sums) > 1e-250:
        lse = top + np.log(sums)
        terms = ChoiceTerms(shifted_exp=shifted_exp, subset_sums=sums)
    else:
        masked = np.where(outcomes.subsets, rewards[..., None, :], -np.inf)
        sub_top = masked.max(axis=-1, keepdims=True)
        expd = np.exp(masked - sub_top)
        total = expd.sum(axis=-1, keepdims=True)
        lse = (sub_top + np.log(total))[..., 0]
        terms = ChoiceTerms(None, None, subset_softmax=expd / total)
    log_p = rewards @ outcomes.chosen.T - lse @ outcomes.uses.T
    return log_p, terms


def grad_rewards(coef: FloatArray, terms: ChoiceTerms, outcomes: OutcomeSet) -> FloatArray:
    """sum_m coef[..., m] * dL_m/dR for every leading index; shape (..., K).

    dL_m/dR_j = chosen[m, j] - sum_s uses[m, s] * softmax_{subsets[s]}(R)_j.
    """
    per_subset = coef @ outcomes.uses  # (..., S)
    if terms.subset_softmax is not None:
        softmax_part = np.einsum("...s,...sk->...k", per_subset, terms.subset_softmax)
    else:
        assert terms.shifted_exp is not None and terms.subset_sums is not None
        softmax_part = terms.shifted_exp * (
            (per_subset / terms.subset_sums) @ outcomes.subset_matrix
        )
    return np.asarray(coef @ outcomes.chosen - softmax_part, dtype=np.float64)
