"""Top-two Thompson slots: two of CMA-ES-IG's query items chosen from the belief.

The paper's CMA-ES-IG never reads the belief: its queries are k-means
centroids of the search distribution, which stays near CMA-ES's mean. Regret,
though, depends only on the belief, and what stays uncertain late in a trial
is the order of a few top items, which CMA-ES-IG rarely shows together. A
belief slot shows them: the *recommendation* x̂ = argmax_x μ·x (μ the
posterior mean, the item "View Predicted Best" shows) and a *challenger*
x̃ = argmax_x ω̃·x for ω̃ one particle drawn by its weight, redrawn (at most
``CHALLENGER_DRAWS`` times) until x̃ differs from x̂: the "top-two" variant of
Thompson sampling for identifying the best arm (Russo 2016, "Simple Bayesian
algorithms for best arm identification"). Each replaces the CMA-ES-IG item
nearest to it (Euclidean in feature space; x̂ first, x̃ then among the others),
so the rest of the query keeps CMA-ES-IG's spread.

The argmaxes run over a *candidate set*: a dataset's items when the query is
projected onto one, else the CMA-ES samples the query's centroids were made
from. The probability that x̂ is the best item (the adaptive start of
``belief_slots``) is estimated on the same set: the weight share of the
particles whose own argmax is x̂.

These are pure functions; ``generators.CMAESIGGenerator`` decides when they
apply, and tells CMA-ES the slots as injected solutions (see
``cma.CMAES.clip_injected``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._validation import FloatArray
from .belief import ParticleBelief

# Particles drawn for the challenger, at once: the first whose argmax differs from the
# recommendation is taken. All of them pick it with probability p^32 for a belief that
# is p sure of it (one time in two at p = 0.98); the challenger's slot then keeps
# CMA-ES-IG's item.
CHALLENGER_DRAWS = 32
# Particles scored per block in probability_best (bounds memory: block x candidates).
_BLOCK = 512


@dataclass(frozen=True)
class SlotChoice:
    """The belief slots of one query (diagnostics; not part of the generator's state).

    ``recommendation`` and ``challenger`` are rows of the candidate set
    (``challenger`` None when every draw picked the recommendation);
    ``replaced`` are the query positions they took, in that order;
    ``probability`` is the belief's probability that the recommendation is the
    best candidate, when the adaptive start computed it.
    """

    round: int
    candidates: str  # "samples" or "dataset"
    recommendation: int
    challenger: int | None
    replaced: tuple[int, ...]
    probability: float | None = None


def recommendation(belief: ParticleBelief, candidates: FloatArray) -> int:
    """Row of ``candidates`` with the highest reward under the posterior mean."""
    return int(np.argmax(candidates @ belief.mean()))


def challenger(
    belief: ParticleBelief,
    candidates: FloatArray,
    best: int,
    rng: np.random.Generator,
    draws: int = CHALLENGER_DRAWS,
) -> int | None:
    """A Thompson draw's best candidate that differs from row ``best``, or None.

    ``draws`` particles are drawn by weight from ``rng`` at once (so a call
    always uses the same amount of the stream); the first whose argmax is
    not (a copy of) ``candidates[best]`` gives the challenger.
    """
    cumulative = np.cumsum(belief.weights())
    cumulative[-1] = 1.0
    idx = np.searchsorted(cumulative, rng.random(draws), side="right")
    idx = np.minimum(idx, belief.n_particles - 1)
    picks = np.argmax(belief.particles[idx] @ candidates.T, axis=1)
    for j in picks:
        if np.any(candidates[j] != candidates[best]):
            return int(j)
    return None


def probability_best(belief: ParticleBelief, candidates: FloatArray, best: int) -> float:
    """The belief's probability that ``candidates[best]`` is the best candidate.

    The weight share of the particles whose argmax over ``candidates`` is that
    item (or an identical copy of it).
    """
    weights = belief.weights()
    target = candidates[best]
    total = 0.0
    for start in range(0, belief.n_particles, _BLOCK):
        block = belief.particles[start : start + _BLOCK]
        top = candidates[np.argmax(block @ candidates.T, axis=1)]
        wins = np.all(top == target, axis=1)
        total += float(np.sum(weights[start : start + _BLOCK][wins]))
    return total


def nearest_positions(
    items: FloatArray,
    slots: Sequence[FloatArray],
    *,
    item_ids: Sequence[int] | None = None,
    slot_ids: Sequence[int] | None = None,
) -> list[int]:
    """For each slot in order, the position of the nearest item no earlier slot took.

    With ids (e.g. dataset rows), an item that *is* the slot is taken first, so
    that items with equal features cannot leave a slot's item shown twice.

    >>> import numpy as np
    >>> items = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    >>> nearest_positions(items, [np.array([0.9, 0.1]), np.array([1.0, 0.2])])  # 1 is taken
    [1, 0]
    """
    taken: list[int] = []
    for j, slot in enumerate(slots):
        d2 = np.sum((items - slot) ** 2, axis=1)
        if item_ids is not None and slot_ids is not None:
            d2[np.asarray(item_ids) == slot_ids[j]] = -1.0
        d2[taken] = np.inf
        taken.append(int(np.argmin(d2)))
    return taken
