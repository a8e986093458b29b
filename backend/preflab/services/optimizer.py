"""Each trial's optimizer: one query generator plus one particle belief.

This module is the only place where the server touches ``preflab.algorithms``.
It builds a trial's optimizer from the trial seed, steps it with a ranking,
turns its state into storable parts and back, and replays a trial from its
seed and stored rankings (which must reproduce the stored state exactly).
"""

from __future__ import annotations

import json
import threading
import zlib
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from preflab.algorithms import ParticleBelief, make_generator
from preflab.algorithms.base import QueryGenerator
from preflab.protocols.schema import Optimizer

# State-dict entries whose JSON is larger than this are stored as parts of
# their own, so an unchanged big array (e.g. the particles between two
# resampling moves) is not rewritten.
_PART_THRESHOLD = 8 * 1024


def trial_seed(*, study_seed: int, participant_number: int, position: int) -> int:
    """The seed of a participant's trial, derived from the study seed (53 bits: JSON-safe)."""
    ss = np.random.SeedSequence([study_seed, participant_number, position])
    return int(ss.generate_state(1, dtype=np.uint64)[0]) >> 11


def component_seeds(seed: int) -> tuple[int, int]:
    """Independent seeds for the generator and the belief of a trial."""
    gen_seed, belief_seed = np.random.SeedSequence(seed).generate_state(2, dtype=np.uint32)
    return int(gen_seed), int(belief_seed)


@dataclass
class Step:
    """What one optimizer step produced."""

    belief_mean: list[float]
    predicted_best: int
    query_points: list[list[float]] | None = None  # the generator's query, before projection
    query_items: list[int] | None = None  # the k distinct dataset rows shown


class TrialOptimizer:
    """A trial's generator and belief, stepped together."""

    def __init__(self, generator: QueryGenerator, belief: ParticleBelief) -> None:
        self.generator = generator
        self.belief = belief

    @classmethod
    def fresh(cls, *, algorithm: str, dim: int, settings: Optimizer, seed: int) -> TrialOptimizer:
        gen_seed, belief_seed = component_seeds(seed)
        generator = make_generator(
            algorithm,
            dim=dim,
            k=settings.k,
            seed=gen_seed,
            **settings.generator_options(algorithm),
        )
        resampling = {
            name: getattr(settings, name)
            for name in ("ess_threshold", "mh_steps")
            if getattr(settings, name) is not None
        }
        belief = ParticleBelief(
            dim=dim,
            n_particles=settings.n_particles,
            rationality=settings.rationality,
            seed=belief_seed,
            **resampling,
        )
        return cls(generator, belief)

    @classmethod
    def from_parts(
        cls, *, algorithm: str, dim: int, k: int, parts: dict[str, bytes]
    ) -> TrialOptimizer:
        states = join_parts(parts)
        generator = make_generator(algorithm, dim=dim, k=k, seed=0)
        generator.load_state_dict(states["generator"])
        belief = ParticleBelief.from_state_dict(states["belief"])
        return cls(generator, belief)

    def ask(
        self, features: NDArray[np.float64], *, shown: Sequence[Sequence[int]] = ()
    ) -> tuple[list[list[float]], list[int]]:
        """The next query's points and the dataset items shown for them; ``shown`` holds the
        item sets of the trial's earlier queries (a generator may avoid repeating one)."""
        points = self.generator.ask(self.belief)
        items = self.generator.project(points, features, shown=shown)
        return points.tolist(), [int(i) for i in items]

    def tell(self, shown: NDArray[np.float64], ranking: Sequence[int]) -> None:
        """``ranking``: rows of ``shown``, most preferred first."""
        self.generator.tell(shown, list(ranking))
        self.belief.update(shown, list(ranking))

    def estimate(self, features: NDArray[np.float64]) -> tuple[list[float], int]:
        return self.belief.mean().tolist(), self.belief.predicted_best(features)

    def state_dicts(self) -> dict[str, dict[str, Any]]:
        return {"generator": self.generator.state_dict(), "belief": self.belief.state_dict()}


def _encode(value: Any) -> bytes:
    """Compact JSON of one state entry.

    A packed array (``{"dtype", "shape", "data": <base64>}``) is assembled
    directly: base64 text needs no JSON escaping, and scanning a large string
    for characters to escape is most of the cost of ``json.dumps`` here.
    """
    if (
        isinstance(value, dict)
        and value.keys() == {"dtype", "shape", "data"}
        and isinstance(value["data"], str)
        and len(value["data"]) > _PART_THRESHOLD
    ):
        data = value["data"].encode("ascii")  # base64 is ASCII; anything else fails loudly
        if b'"' in data or b"\\" in data:
            raise ValueError("packed array data is not base64")
        head = json.dumps({"dtype": value["dtype"], "shape": value["shape"]}, separators=(",", ":"))
        return head[:-1].encode() + b',"data":"' + data + b'"}'
    return json.dumps(value, separators=(",", ":")).encode()


def split_parts(states: dict[str, dict[str, Any]]) -> dict[str, bytes]:
    """State dicts -> named JSON parts: big entries on their own, the rest together."""
    parts: dict[str, bytes] = {}
    for owner, state in states.items():
        rest: dict[str, Any] = {}
        for key, value in state.items():
            encoded = _encode(value)
            if len(encoded) > _PART_THRESHOLD:
                parts[f"{owner}.{key}"] = encoded
            else:
                rest[key] = value
        parts[owner] = json.dumps(rest, separators=(",", ":")).encode()
    return parts


def join_parts(parts: dict[str, bytes]) -> dict[str, dict[str, Any]]:
    states: dict[str, dict[str, Any]] = {}
    for name in sorted(parts, key=lambda n: n.count(".")):  # owners before their entries
        owner, _, key = name.partition(".")
        value = json.loads(parts[name])
        if key:
            states.setdefault(owner, {})[key] = value
        else:
            states.setdefault(owner, {}).update(value)
    return states


def checksum(data: bytes) -> str:
    """A cheap integrity check of a stored part (CRC-32; change detection compares bytes)."""
    return f"crc32:{zlib.crc32(data):08x}"


@dataclass
class CachedOptimizer:
    version: int  # the trial's state_version this object is at
    optimizer: TrialOptimizer
    parts: dict[str, bytes] = field(default_factory=dict)  # as stored, to see what changes
    # The dataset items of each query of the trial so far (its pending one included),
    # so that a ranking need not read them back from the candidate rows.
    shown: list[list[int]] = field(default_factory=list)


class OptimizerCache:
    """Live optimizers of recent trials, so a submit need not decode the stored state.

    An entry is *taken* (removed) by the request that steps it and *put* back
    only after that request committed; a request that fails leaves no entry,
    and a stale version (another process moved the trial on) is ignored.
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self._entries: OrderedDict[str, CachedOptimizer] = OrderedDict()
        self._lock = threading.Lock()

    def take(self, trial_id: str, version: int) -> CachedOptimizer | None:
        with self._lock:
            entry = self._entries.pop(trial_id, None)
        return entry if entry is not None and entry.version == version else None

    def put(self, trial_id: str, entry: CachedOptimizer) -> None:
        if self.size == 0:
            return
        with self._lock:
            self._entries[trial_id] = entry
            self._entries.move_to_end(trial_id)
            while len(self._entries) > self.size:
                self._entries.popitem(last=False)

    def discard(self, trial_id: str) -> None:
        with self._lock:
            self._entries.pop(trial_id, None)

    def __len__(self) -> int:
        return len(self._entries)


@dataclass
class ReplayedTrial:
    optimizer: TrialOptimizer
    queries: list[list[int]]  # the dataset rows each replayed query showed
    points: list[list[list[float]]]


def replay(
    *,
    algorithm: str,
    dim: int,
    settings: Optimizer,
    seed: int,
    features: NDArray[np.float64],
    rankings: Sequence[Sequence[int]],
    n_queries: int,
) -> ReplayedTrial:
    """Rebuild a trial from its seed: ask, show, tell each stored ranking in order.

    ``rankings[i]`` holds the display positions of query ``i``'s candidates,
    most preferred first; ``n_queries`` counts all queries the trial made
    (the rankings plus a pending or abandoned last one).
    """
    optimizer = TrialOptimizer.fresh(algorithm=algorithm, dim=dim, settings=settings, seed=seed)
    queries: list[list[int]] = []
    points: list[list[list[float]]] = []
    for i in range(n_queries):
        q_points, items = optimizer.ask(features, shown=queries)
        queries.append(items)
        points.append(q_points)
        if i < len(rankings):
            optimizer.tell(features[items], rankings[i])
    return ReplayedTrial(optimizer=optimizer, queries=queries, points=points)
