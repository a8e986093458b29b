"""Counterbalancing: which order of blocks and (algorithm, variant) trials a participant gets.

With ``method: balanced_latin_square`` a protocol defines a finite list of
*condition orders*: condition ``c`` takes its block order from row
``c % B`` of a balanced Latin square over the blocks (``B`` rows), and inside
every block the algorithm order from row ``r = (c // B) % R`` of a balanced
Latin square over that block's algorithms (``R`` = n rows for even n, 2n for
odd n, so that each algorithm precedes each other equally often). The variant
of trial ``j`` is ``variants[(a_j + r) % n]`` where ``a_j`` is the index of the
trial's algorithm: shifting the pairing by the row makes every algorithm meet
every variant equally often over the rows. For the paper's design (2 blocks of
3) that is 2 x 6 = 12 condition orders.

A new participant gets the least-filled condition order (ties: the lowest
index), so any multiple of the list's length is exactly balanced.

With ``method: random`` each participant gets an independent uniformly random
block order, algorithm order and pairing per block, drawn from the study seed
and the participant's number (so it is reproducible).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from preflab.protocols.schema import Protocol


@dataclass(frozen=True)
class PlannedTrial:
    algorithm: str
    variant: str


@dataclass(frozen=True)
class PlannedBlock:
    name: str
    trials: tuple[PlannedTrial, ...]


@dataclass(frozen=True)
class ConditionOrder:
    """The blocks in the order a participant does them, each with its trials in order."""

    index: int | None  # position in the protocol's list; None for a random draw
    blocks: tuple[PlannedBlock, ...]

    @property
    def key(self) -> str:
        """A readable identity, e.g. ``physical[cmaes-ig:marker,...]|social[...]``."""
        return "|".join(
            f"{b.name}[" + ",".join(f"{t.algorithm}:{t.variant}" for t in b.trials) + "]"
            for b in self.blocks
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "key": self.key,
            "blocks": [
                {
                    "name": b.name,
                    "trials": [{"algorithm": t.algorithm, "variant": t.variant} for t in b.trials],
                }
                for b in self.blocks
            ],
        }


def balanced_latin_square(n: int) -> list[list[int]]:
    """Rows of a balanced Latin square of order ``n`` (Williams design).

    Each element appears once per row and once per column; each ordered pair of
    neighbours appears equally often. For odd ``n`` that needs the n rows and
    their mirror images (2n rows).

    >>> balanced_latin_square(3)
    [[0, 1, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0], [0, 2, 1], [1, 0, 2]]
    """
    if n < 1:
        raise ValueError(f"order must be at least 1, got {n}")
    first = [0]
    low, high = 1, n - 1
    for j in range(1, n):
        if j % 2 == 1:
            first.append(low)
            low += 1
        else:
            first.append(high)
            high -= 1
    rows = [[(x + i) % n for x in first] for i in range(n)]
    if n % 2 == 1 and n > 1:
        rows += [list(reversed(row)) for row in rows]
    return rows


def condition_orders(protocol: Protocol) -> list[ConditionOrder]:
    """The protocol's counterbalanced condition orders (see the module docstring)."""
    block_rows = balanced_latin_square(len(protocol.blocks))
    row_counts = [len(balanced_latin_square(b.n_trials)) for b in protocol.blocks]
    period = math.lcm(*row_counts)
    orders = []
    for c in range(len(block_rows) * period):
        r = c // len(block_rows)
        blocks = []
        for b in block_rows[c % len(block_rows)]:
            block = protocol.blocks[b]
            rows = balanced_latin_square(block.n_trials)
            row = rows[r % len(rows)]
            shift = r % len(rows)
            trials = tuple(
                PlannedTrial(
                    algorithm=block.algorithms[a],
                    variant=block.variants[(a + shift) % block.n_trials].name,
                )
                for a in row
            )
            blocks.append(PlannedBlock(name=block.name, trials=trials))
        orders.append(ConditionOrder(index=c, blocks=tuple(blocks)))
    return orders


def assign_condition(
    protocol: Protocol, *, counts: Mapping[str, int], seed: int, participant_number: int
) -> ConditionOrder:
    """The condition order for the next participant.

    ``counts`` maps condition keys to how many participants already have them;
    ``participant_number`` (0-based, in creation order) seeds a random draw.
    """
    if protocol.counterbalancing.method == "random":
        rng = np.random.default_rng([seed, participant_number])
        blocks = []
        for b in rng.permutation(len(protocol.blocks)):
            block = protocol.blocks[int(b)]
            algorithms = rng.permutation(block.n_trials)
            variants = rng.permutation(block.n_trials)
            trials = tuple(
                PlannedTrial(
                    algorithm=block.algorithms[int(a)], variant=block.variants[int(v)].name
                )
                for a, v in zip(algorithms, variants, strict=True)
            )
            blocks.append(PlannedBlock(name=block.name, trials=trials))
        return ConditionOrder(index=None, blocks=tuple(blocks))
    orders = condition_orders(protocol)
    return min(orders, key=lambda o: (counts.get(o.key, 0), o.index))
