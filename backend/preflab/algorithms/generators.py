"""CMA-ES, CMA-ES-IG (the paper's Algorithm 1) and a random baseline."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike

from ._validation import FloatArray, IntArray, check_features, check_positive
from .base import Projection, QueryGenerator
from .belief import ParticleBelief
from .cma import CMAES
from .dataset import renew_shown_set
from .kmeans import kmeans
from .options import (
    BELIEF_SLOTS,
    BELIEF_SLOTS_START,
    BELIEF_SLOTS_THRESHOLD,
    BOUNDS,
    N_SAMPLES,
    PROJECTION,
    SIGMA,
    SIGMA_FLOOR,
    Option,
)
from .slots import SlotChoice, challenger, nearest_positions, probability_best, recommendation

SigmaFloor = Literal["shown-items", "none"]
BeliefSlots = Literal["none", "fixed", "adaptive"]


def _spread(points: FloatArray, mean: FloatArray) -> float:
    """Mean Euclidean distance of the points from the search mean."""
    return float(np.mean(np.linalg.norm(points - mean, axis=1)))


class CMAESGenerator(QueryGenerator):
    """Plain CMA-ES: the query is k draws from N(m, sigma^2 C), clipped to the box.

    The population is k, the items of one query, as in the paper.

    ``sigma_floor="shown-items"`` keeps the search distribution from becoming
    narrower than what a dataset can show: when the items shown (after
    projection) lie farther from the mean than the points proposed, sigma is
    scaled by that ratio before the update. Without it, sigma keeps shrinking
    once the distribution is narrower than the gaps between items, every
    query lands on the same few items, and the ranking teaches nothing new
    (measured in ``benchmarks/late_rounds.py``). Shown points equal to the
    proposed ones (no dataset) leave sigma as it is. ``"none"`` is CMA-ES's
    own step size, as in the paper.

    >>> gen = CMAESGenerator(dim=4, k=3, seed=0)
    >>> Q = gen.ask()
    >>> Q.shape
    (3, 4)
    >>> gen.tell(Q, [1, 0, 2])
    """

    name: ClassVar[str] = "cmaes"
    options: ClassVar[tuple[Option, ...]] = (SIGMA, SIGMA_FLOOR, PROJECTION, BOUNDS)

    def __init__(
        self,
        dim: int,
        k: int,
        seed: int | None = None,
        *,
        sigma: float = 0.5,
        mean: ArrayLike | None = None,
        bounds: tuple[float, float] = (-1.0, 1.0),
        projection: Projection = "novel",
        sigma_floor: SigmaFloor = "shown-items",
    ) -> None:
        super().__init__(dim, k, seed, bounds, projection=projection)
        m = np.zeros(self.dim) if mean is None else np.asarray(mean, dtype=np.float64)
        if m.shape != (self.dim,):
            raise ValueError(f"mean must have shape ({self.dim},), got {m.shape}")
        if sigma_floor not in SIGMA_FLOOR.choices:
            raise ValueError(
                f"sigma_floor must be one of {', '.join(SIGMA_FLOOR.choices)}, got {sigma_floor!r}"
            )
        self.sigma_floor: SigmaFloor = sigma_floor
        self.es = CMAES(mean=m, sigma=check_positive("sigma", sigma), population_size=self.k)
        # Spread of the last proposed query around the mean (for sigma_floor).
        self.proposed_spread: float | None = None

    def _propose(self) -> FloatArray:
        return self.clip(self.es.sample(self.rng, self.k))

    def ask(self, belief: ParticleBelief | None = None) -> FloatArray:
        query = self._propose()
        if self.sigma_floor != "none":
            self.proposed_spread = _spread(query, self.es.mean)
        return query

    def tell(self, query: ArrayLike, ranking: ArrayLike) -> None:
        q, r = self.check_told(query, ranking)
        self._update(q, r)

    def _update(self, q: FloatArray, r: IntArray, injected: Sequence[int] = ()) -> None:
        """CMA-ES's update from the shown items; ``injected`` rows were not proposed by it.

        The step-size floor compares the proposed and shown spread of the other
        rows only (an injected item has no proposal it was projected from).
        """
        if self.sigma_floor == "shown-items" and self.proposed_spread:
            own = np.delete(q, list(injected), axis=0) if injected else q
            shown = _spread(own, self.es.mean)
            if shown > self.proposed_spread:
                self.es.sigma *= shown / self.proposed_spread
        self.proposed_spread = None
        if injected:
            self.es.tell(q, r, injected=injected)
        else:
            self.es.tell(q, r)  # the paper's update, called as before the option existed

    def _extra_state(self) -> dict[str, Any]:
        state: dict[str, Any] = {"cma": self.es.state_dict()}
        # Stored only when on, so states stored before the setting existed replay equal.
        if self.sigma_floor != "none":
            state["sigma_floor"] = self.sigma_floor
            state["proposed_spread"] = self.proposed_spread
        return state

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        self.es.load_state_dict(state["cma"])
        self.sigma_floor = state.get("sigma_floor", "none")
        self.proposed_spread = state.get("proposed_spread")


@dataclass(frozen=True)
class _Pending:
    """What ``tell`` needs from the query it is told (stored in the state between them)."""

    active: bool  # the belief slots were on for this query
    injected: tuple[FloatArray, ...]  # the slot items that replaced a different item


@dataclass(frozen=True)
class _Context:
    """What ``project`` needs from the ``ask`` before it (this process only)."""

    belief: ParticleBelief
    centroids: FloatArray  # CMA-ES-IG's own query
    query: FloatArray  # what ask returned


def _rows_of(q: FloatArray, items: Iterable[FloatArray]) -> list[int]:
    """The distinct rows of ``q`` equal (to 1e-9 relative) to each of ``items``, when present."""
    rows: list[int] = []
    for item in items:
        gap = np.max(np.abs(q - item), axis=1)
        gap[rows] = np.inf
        i = int(np.argmin(gap))
        if gap[i] <= 1e-9 * max(1.0, float(np.max(np.abs(item)))):
            rows.append(i)
    return rows


class CMAESIGGenerator(CMAESGenerator):
    """CMA-ES-IG (Algorithm 1): cluster many CMA-ES samples, show the k centroids.

    D = ``n_samples`` draws from N(m, sigma^2 C) are clipped to the box and
    quantised by k-means into k clusters; the centroids are the query, so the
    items are spread over the search distribution (easy to tell apart) while
    the distribution itself still moves towards what the user ranks highly.
    The user's ranking of the centroids is told to CMA-ES as its population.

    **Belief slots** (``belief_slots``; ``"none"`` by default, the paper's
    algorithm). The paper's queries never read the belief, and stay near
    CMA-ES's mean; regret depends only on the belief, and what stays uncertain
    late is the order of a few top items, which are rarely shown together
    (simulation, noise-free users: 55 % (d = 4) / 70 % (d = 8) of users at
    zero regret after 20 rankings, BoTorch's qEUBO 100 %). With the option on,
    two of the k items are *top-two Thompson* slots (see ``slots.py``): the
    belief's recommendation x̂ = argmax μ·x and a challenger x̃ = argmax ω̃·x
    for ω̃ a particle drawn by weight (redrawn until x̃ differs from x̂, else
    that slot stays CMA-ES-IG's), each replacing the CMA-ES-IG item nearest to
    it; the other k - 2 items stay CMA-ES-IG's. The argmaxes run over the dataset's
    items when the query is projected (``project``), else over the D samples
    of this query. In a prototype (simulation, noise-free users, d = 4, from
    round 6) the users at zero regret after 20 rankings rose from 55 % to
    90 % and the final regret fell from 0.0080 to 0.0005; with this code
    (simulation, noise-free users, d = 4, k = 4, 2,000 N(0, I) items, 2,000
    particles, PrefLab's defaults otherwise, 100 users, ``"fixed"`` from 6):
    78 % -> 97 % at zero regret after 20 rankings, mean final regret
    0.0176 -> 0.0005 (``tests/algorithms/test_belief_slots.py`` checks 10).

    ``"fixed"`` uses the slots from ranking ``belief_slots_start`` on (counted
    from 1); ``"adaptive"`` from the first query at which the belief's
    probability that x̂ is the best candidate (the weight share of particles
    whose argmax is x̂) reaches ``belief_slots_threshold``, and from then on
    for the rest of the trial (recorded in the state). Two slots and at least
    one CMA-ES-IG item need k >= 3; with k = 2 the option is refused (both
    items would be the belief's and CMA-ES-IG would show nothing of its own).

    CMA-ES is told every shown item: the ranked population it learns from is
    what was shown. The slot items were not sampled by it, so they are told as
    injected solutions, their steps clipped in Mahalanobis norm as Hansen
    (2011, "Injecting external solutions into CMA-ES", arXiv:1110.4181)
    prescribes (``CMAES.clip_injected``); CMA-ES-IG's own items are told as
    before (the centroids are not samples either, but that is the paper's
    algorithm, kept bit for bit). With ``"none"`` every query and state is
    bit-identical to the paper's path; ``"fixed"`` and ``"adaptive"`` keep the
    queries and the rest of the state so until they start.

    In a dataset domain ``ask`` places the slots over its samples (what a
    continuous domain shows) and ``project``, which must follow it in the same
    process as the server and the simulation do, places them again over the
    dataset's items; a state saved between the two loses that link.
    ``last_slots`` describes the last placement (diagnostics, not state).

    >>> gen = CMAESIGGenerator(dim=4, k=4, seed=0, n_samples=200)
    >>> Q = gen.ask()
    >>> Q.shape
    (4, 4)
    >>> slots = CMAESIGGenerator(dim=4, k=4, seed=0, belief_slots="fixed", belief_slots_start=1)
    >>> Q = slots.ask(ParticleBelief(dim=4, n_particles=500, seed=0))
    >>> slots.last_slots.replaced  # positions of the recommendation and the challenger
    (1, 0)
    """

    name: ClassVar[str] = "cmaes-ig"
    options: ClassVar[tuple[Option, ...]] = (
        SIGMA,
        N_SAMPLES,
        SIGMA_FLOOR,
        PROJECTION,
        BOUNDS,
        BELIEF_SLOTS,
        BELIEF_SLOTS_START,
        BELIEF_SLOTS_THRESHOLD,
    )

    def __init__(
        self,
        dim: int,
        k: int,
        seed: int | None = None,
        *,
        sigma: float = 0.5,
        n_samples: int = 200,
        mean: ArrayLike | None = None,
        bounds: tuple[float, float] = (-1.0, 1.0),
        projection: Projection = "novel",
        sigma_floor: SigmaFloor = "shown-items",
        belief_slots: BeliefSlots = "none",
        belief_slots_start: int = 6,
        belief_slots_threshold: float = 0.5,
    ) -> None:
        super().__init__(
            dim,
            k,
            seed,
            sigma=sigma,
            mean=mean,
            bounds=bounds,
            projection=projection,
            sigma_floor=sigma_floor,
        )
        if not isinstance(n_samples, int | np.integer) or n_samples < self.k:
            raise ValueError(f"n_samples must be an integer >= k={self.k}, got {n_samples!r}")
        self.n_samples = int(n_samples)
        self._set_belief_slots(belief_slots, belief_slots_start, belief_slots_threshold)
        # Adaptive mode: whether the slots have started (they then stay on).
        self.slots_started = False
        self.last_slots: SlotChoice | None = None
        self._pending: _Pending | None = None
        self._context: _Context | None = None

    def _set_belief_slots(self, mode: BeliefSlots, start: int, threshold: float) -> None:
        if mode not in BELIEF_SLOTS.choices:
            raise ValueError(
                f"belief_slots must be one of {', '.join(BELIEF_SLOTS.choices)}, got {mode!r}"
            )
        lo, hi = BELIEF_SLOTS_START.ge, BELIEF_SLOTS_START.le
        assert lo is not None and hi is not None, "the option declares its range"
        if (
            not isinstance(start, int | np.integer)
            or isinstance(start, bool)
            or not lo <= start <= hi
        ):
            raise ValueError(
                f"belief_slots_start (the first ranking, counted from 1, whose query has "
                f"belief slots) must be an integer from {lo:g} to {hi:g}, got {start!r}"
            )
        if (
            isinstance(threshold, bool)
            or not isinstance(threshold, int | float | np.integer | np.floating)
            or not 0.0 < float(threshold) <= 1.0
        ):
            raise ValueError(
                f"belief_slots_threshold (the probability that the belief's recommendation "
                f"is the best item) must be above 0 and at most 1, got {threshold!r}"
            )
        if mode != "none" and self.k < 3:
            raise ValueError(
                f"belief_slots {mode!r} needs k >= 3 items per query (two belief slots and at "
                f"least one CMA-ES-IG item), got k={self.k}; with k=2 use belief_slots 'none'"
            )
        self.belief_slots: BeliefSlots = mode
        self.belief_slots_start = int(start)
        self.belief_slots_threshold = float(threshold)

    def _draw(self) -> tuple[FloatArray, FloatArray]:
        samples = self.clip(self.es.sample(self.rng, self.n_samples))  # S ~ N(mu, C)
        return samples, kmeans(samples, self.k, self.rng).centroids  # Q <- KMeans(S, K)

    def _propose(self) -> FloatArray:
        return self._draw()[1]

    # ------------------------------------------------------------ belief slots
    def ask(self, belief: ParticleBelief | None = None) -> FloatArray:
        if self.belief_slots == "none":
            return super().ask(belief)
        if belief is None:
            raise ValueError("belief_slots needs the current belief: call ask(belief)")
        samples, centroids = self._draw()
        choice = self._choose(belief, samples, centroids, "samples")
        query = centroids.copy()
        injected: list[int] = []
        for pos, row in self._slot_rows(choice):
            if np.any(samples[row] != centroids[pos]):
                injected.append(pos)
            query[pos] = samples[row]
        self._remember(choice, centroids, [query[pos] for pos in injected], injected)
        self._context = _Context(belief, centroids, query)
        return query

    def project(
        self, points: ArrayLike, features: ArrayLike, *, shown: Sequence[Iterable[int]] = ()
    ) -> IntArray:
        """The dataset rows to show; with belief slots, placed over the dataset's items.

        CMA-ES-IG's centroids are projected as without the option; then the
        recommendation and the challenger (argmaxes over all items) replace the
        projected items nearest to them, and with ``projection="novel"`` a set
        already shown is renewed by a substitution outside the slots.
        """
        ctx, self._context = self._context, None
        if ctx is None or not np.array_equal(np.asarray(points, dtype=np.float64), ctx.query):
            return super().project(points, features, shown=shown)
        f = check_features(features, self.dim)
        rows = super().project(ctx.centroids, f, shown=shown)
        choice = self._choose(ctx.belief, f, f[rows], "dataset", rows=rows)
        slot_rows = self._slot_rows(choice)
        if not slot_rows:
            self._remember(None, ctx.centroids, [], [])
            return rows
        rows = rows.copy()
        injected = [pos for pos, row in slot_rows if np.any(f[row] != f[rows[pos]])]
        for pos, row in slot_rows:
            rows[pos] = row
        if self.projection == "novel":
            keep = [pos for pos, _ in slot_rows]
            rows = renew_shown_set(ctx.centroids, f, rows, avoid=shown, keep=keep)
        self._remember(choice, ctx.centroids, [f[rows[pos]] for pos in injected], injected)
        return rows

    def _choose(
        self,
        belief: ParticleBelief,
        candidates: FloatArray,
        items: FloatArray,
        kind: str,
        rows: IntArray | None = None,
    ) -> SlotChoice | None:
        """This query's belief slots over ``candidates``, or None when they are not on yet.

        ``items`` are CMA-ES-IG's items the slots replace; ``rows``, their rows
        of ``candidates`` when these are a dataset.
        """
        round_ = self.es.generation + 1  # the ranking this query will get, from 1
        if self.belief_slots == "fixed" and round_ < self.belief_slots_start:
            return None
        best = recommendation(belief, candidates)
        probability = None
        if self.belief_slots == "adaptive" and not self.slots_started:
            probability = probability_best(belief, candidates, best)
            if probability < self.belief_slots_threshold:
                return None
        rival = challenger(belief, candidates, best, self.rng)
        slots = [best] if rival is None else [best, rival]
        replaced = nearest_positions(
            items,
            [candidates[i] for i in slots],
            item_ids=None if rows is None else rows.tolist(),
            slot_ids=None if rows is None else slots,
        )
        return SlotChoice(round_, kind, best, rival, tuple(replaced), probability)

    @staticmethod
    def _slot_rows(choice: SlotChoice | None) -> list[tuple[int, int]]:
        """(query position, candidate row) of each slot of ``choice``."""
        if choice is None:
            return []
        rows = [choice.recommendation] + ([] if choice.challenger is None else [choice.challenger])
        return list(zip(choice.replaced, rows, strict=True))

    def _remember(
        self,
        choice: SlotChoice | None,
        centroids: FloatArray,
        injected_items: list[FloatArray],
        injected_positions: list[int],
    ) -> None:
        """Record the placement for ``tell``: the slot items, the proposed spread of the rest."""
        self.last_slots = choice
        self._pending = _Pending(choice is not None, tuple(x.copy() for x in injected_items))
        if self.sigma_floor != "none":
            own = (
                np.delete(centroids, injected_positions, axis=0)
                if injected_positions
                else centroids
            )
            self.proposed_spread = _spread(own, self.es.mean)

    def tell(self, query: ArrayLike, ranking: ArrayLike) -> None:
        if self.belief_slots == "none":
            super().tell(query, ranking)
            return
        q, r = self.check_told(query, ranking)
        pending, self._pending, self._context = self._pending, None, None
        injected = [] if pending is None else _rows_of(q, pending.injected)
        if pending is not None and pending.active and self.belief_slots == "adaptive":
            self.slots_started = True
        self._update(q, r, injected)

    # ------------------------------------------------------------------ state
    def _extra_state(self) -> dict[str, Any]:
        state = {**super()._extra_state(), "n_samples": self.n_samples}
        # Stored only when on, so states stored before the option existed replay equal.
        if self.belief_slots != "none":
            pending = self._pending
            state["belief_slots"] = {
                "mode": self.belief_slots,
                "start_round": self.belief_slots_start,
                "threshold": self.belief_slots_threshold,
                "started": self.slots_started,
                "pending": None
                if pending is None
                else {"active": pending.active, "injected": [x.tolist() for x in pending.injected]},
            }
        return state

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        super()._load_extra_state(state)
        self.n_samples = int(state["n_samples"])
        slots = state.get("belief_slots")
        if slots is None:
            self._set_belief_slots("none", self.belief_slots_start, self.belief_slots_threshold)
            self.slots_started = False
            self._pending = None
        else:
            self._set_belief_slots(slots["mode"], int(slots["start_round"]), slots["threshold"])
            self.slots_started = bool(slots["started"])
            pending = slots["pending"]
            self._pending = (
                None
                if pending is None
                else _Pending(
                    bool(pending["active"]),
                    tuple(np.asarray(x, dtype=np.float64) for x in pending["injected"]),
                )
            )
        self._context = None
        self.last_slots = None


class RandomGenerator(QueryGenerator):
    """k points uniform in the box: a sanity baseline that learns nothing."""

    name: ClassVar[str] = "random"

    def ask(self, belief: ParticleBelief | None = None) -> FloatArray:
        low, high = self.bounds
        return self.rng.uniform(low, high, size=(self.k, self.dim))
