"""Counterbalancing: which order of blocks and (algorithm, variant) trials a participant gets.

With ``method: balanced_latin_square`` a protocol defines a finite list of
*condition orders*, in which three things are balanced independently:

- the **block order**: row ``c % B`` of a balanced Latin square over the ``B``
  blocks;
- within every block the **algorithm order**: a row of a balanced Latin square
  over its ``n`` algorithms (Williams design: ``n`` rows for even ``n``, ``2n``
  for odd, so that each algorithm precedes each other equally often);
- the **variants**: with ``pairing: balanced`` a row of a cyclic Latin square
  puts variant ``(j + s) % n`` at trial position ``j``, so every variant comes
  at every position equally often and, crossed with the algorithm rows, every
  algorithm meets every variant equally often; with ``pairing: same_variant``
  all trials of the block use one variant, each variant in turn.

Each block runs through every (algorithm row, variant row) combination; the
list is as long as the least common multiple over blocks of those
combinations, times ``B``. For two algorithms and two variants in one block
that is 2 x 2 = 4 condition orders; for the paper's design (2 blocks of 3)
2 x 6 x 3 = 36.

``version: 1`` keeps the design of studies created before this one, in which
the variant of trial ``j`` was ``variants[(a_j + r) % n]`` for algorithm row
``r``: with two algorithms the first trial always had the first variant.

With ``method: explicit`` the protocol lists its condition orders itself; with
``method: random`` each participant gets an independent uniformly random
block order, algorithm order and pairing per block, drawn from the study seed
and the participant's number (so it is reproducible).

:func:`describe_design` counts, over the condition orders, what is balanced
against what, for the validation output.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from preflab.protocols.schema import Block, Protocol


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


def cyclic_latin_square(n: int) -> list[list[int]]:
    """Rows ``[(j + s) % n for j in range(n)]``: every element once per row and per column.

    >>> cyclic_latin_square(3)
    [[0, 1, 2], [1, 2, 0], [2, 0, 1]]
    """
    return [[(j + s) % n for j in range(n)] for s in range(n)]


def condition_orders(protocol: Protocol) -> list[ConditionOrder]:
    """The protocol's condition orders (see the module docstring)."""
    cb = protocol.counterbalancing
    if cb.method == "explicit":
        return _explicit_orders(protocol)
    if cb.version == 1:
        return _shifted_orders(protocol)
    block_rows = balanced_latin_square(len(protocol.blocks))
    combos = [_block_combinations(b) for b in protocol.blocks]
    period = math.lcm(*(len(c) for c in combos))
    orders = []
    for c in range(len(block_rows) * period):
        k = c // len(block_rows)
        blocks = []
        for b in block_rows[c % len(block_rows)]:
            block = protocol.blocks[b]
            algorithm_row, variant_of = combos[b][k % len(combos[b])]
            trials = tuple(
                PlannedTrial(
                    algorithm=block.algorithms[a], variant=block.variants[variant_of[j]].name
                )
                for j, a in enumerate(algorithm_row)
            )
            blocks.append(PlannedBlock(name=block.name, trials=trials))
        orders.append(ConditionOrder(index=c, blocks=tuple(blocks)))
    return orders


def _block_combinations(block: Block) -> list[tuple[list[int], list[int]]]:
    """(algorithm order, variant index per trial position) for every combination of an
    algorithm row and a variant row of the block."""
    n = block.n_trials
    algorithm_rows = balanced_latin_square(n)
    if block.pairing == "same_variant":
        variant_rows = [[v] * n for v in range(len(block.variants))]
    else:
        variant_rows = cyclic_latin_square(n)
    return [(a_row, v_row) for v_row in variant_rows for a_row in algorithm_rows]


def _shifted_orders(protocol: Protocol) -> list[ConditionOrder]:
    """Design version 1 (studies created before the independent variant rows)."""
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
                    variant=block.variants[(a + shift) % len(block.variants)].name,
                )
                for a in row
            )
            blocks.append(PlannedBlock(name=block.name, trials=trials))
        orders.append(ConditionOrder(index=c, blocks=tuple(blocks)))
    return orders


def _explicit_orders(protocol: Protocol) -> list[ConditionOrder]:
    orders = []
    for c, order in enumerate(protocol.counterbalancing.orders or []):
        blocks = []
        for name, trials in order.items():
            pairs = [t.split(":", 1) for t in trials]
            blocks.append(
                PlannedBlock(
                    name=name,
                    trials=tuple(PlannedTrial(algorithm=a, variant=v) for a, v in pairs),
                )
            )
        orders.append(ConditionOrder(index=c, blocks=tuple(blocks)))
    return orders


@dataclass(frozen=True)
class DesignSummary:
    """What a protocol's design balances, counted over its condition orders."""

    n_conditions: int | None  # None: drawn at random per participant
    balanced: tuple[str, ...]
    warnings: tuple[str, ...]

    def lines(self) -> list[str]:
        head = (
            "condition orders: drawn at random for each participant"
            if self.n_conditions is None
            else f"condition orders: {self.n_conditions} (a multiple of {self.n_conditions} "
            "participants completes every order equally often)"
        )
        return [head, *(f"balanced: {b}" for b in self.balanced),
                *(f"warning: {w}" for w in self.warnings)]  # fmt: skip


def describe_design(protocol: Protocol) -> DesignSummary:
    """Count over the condition orders what is balanced against what; warn where a factor
    is tied to (confounded with) a position."""
    if protocol.counterbalancing.method == "random":
        return DesignSummary(
            None,
            ("in expectation only: every participant's orders are drawn independently",),
            (),
        )
    orders = condition_orders(protocol)
    balanced: list[str] = []
    warnings: list[str] = []

    def even(counter: Counter[Any], cells: int) -> bool:
        return len(counter) == cells and len(set(counter.values())) == 1

    if len(protocol.blocks) > 1:
        first = Counter((o.blocks.index(b), b.name) for o in orders for b in o.blocks)
        if even(first, len(protocol.blocks) ** 2):
            balanced.append("block order (each block equally often at each place)")
        else:
            warnings.append("the block order is not balanced: a block is tied to a place")
    for block in protocol.blocks:
        planned = [next(b for b in o.blocks if b.name == block.name).trials for o in orders]
        n, names = block.n_trials, [v.name for v in block.variants]
        position = Counter((j, t.algorithm) for ts in planned for j, t in enumerate(ts))
        if even(position, n * n):
            balanced.append(
                f"block {block.name}: each algorithm equally often at each trial position"
            )
        else:
            warnings.append(
                f"block {block.name}: the algorithms are not balanced over trial positions"
            )
        if len(names) > 1:
            at = Counter((j, t.variant) for ts in planned for j, t in enumerate(ts))
            if block.pairing == "balanced" and not even(at, n * len(names)):
                places = {v: {j for (j, w) in at if w == v} for v in names}
                tied = [v for v in names if len(places[v]) == 1]
                warnings.append(
                    f"block {block.name}: the variants are not balanced over trial positions"
                    + (f" ({', '.join(tied)} always at the same position)" if tied else "")
                )
            elif block.pairing == "balanced":
                balanced.append(
                    f"block {block.name}: each variant equally often at each trial position"
                )
            pairs = Counter((t.algorithm, t.variant) for ts in planned for t in ts)
            if even(pairs, n * len(names)):
                balanced.append(
                    f"block {block.name}: each algorithm paired with each variant equally often"
                )
            else:
                warnings.append(
                    f"block {block.name}: algorithms and variants are not paired evenly"
                )
    return DesignSummary(len(orders), tuple(balanced), tuple(warnings))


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
            if block.pairing == "same_variant":
                variants = np.full(block.n_trials, rng.integers(len(block.variants)))
            else:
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
