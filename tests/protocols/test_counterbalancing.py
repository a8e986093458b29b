"""Counterbalancing: balanced Latin squares and the condition orders built from them."""

from __future__ import annotations

from collections import Counter
from itertools import pairwise

import pytest

from preflab.protocols import (
    assign_condition,
    balanced_latin_square,
    condition_orders,
    parse_protocol,
)


def protocol(n_blocks: int, n_trials: int, method: str = "balanced_latin_square"):
    algos = ["cmaes-ig", "cmaes", "infogain", "random"][:n_trials]
    blocks = "\n".join(
        f"  - {{name: b{i}, title: B, domain: synthetic-d4, algorithms: [{', '.join(algos)}], "
        f"variants: [{', '.join(f'v{i}{j}' for j in range(n_trials))}]}}"
        for i in range(n_blocks)
    )
    return parse_protocol(
        "name: p\ntitle: P\nconsent: {title: C, text: C}\ninstructions: {title: I, text: I}\n"
        f"counterbalancing: {{method: {method}}}\nblocks:\n{blocks}\n",
        source="test",
    )


@pytest.mark.parametrize("n", range(1, 9))
def test_balanced_latin_square(n: int) -> None:
    rows = balanced_latin_square(n)
    assert len(rows) == (2 * n if n % 2 and n > 1 else n)
    for row in rows:
        assert sorted(row) == list(range(n))
    for column in zip(*rows, strict=True):
        # Each element equally often in each position.
        assert set(Counter(column).values()) == {len(rows) // n}
    if n > 1:
        neighbours = Counter(pair for row in rows for pair in pairwise(row))
        assert len(neighbours) == n * (n - 1)
        assert len(set(neighbours.values())) == 1  # every ordered pair equally often


@pytest.mark.parametrize(
    ("n_blocks", "n_trials", "expected"), [(1, 2, 2), (2, 3, 12), (1, 3, 6), (2, 4, 8), (3, 2, 12)]
)
def test_condition_orders_balance_positions_pairings_and_blocks(
    n_blocks, n_trials, expected
) -> None:
    p = protocol(n_blocks, n_trials)
    orders = condition_orders(p)
    assert len(orders) == expected
    assert len({o.key for o in orders}) == expected
    block_first = Counter(o.blocks[0].name for o in orders)
    assert len(set(block_first.values())) == 1 and len(block_first) == n_blocks
    for b in range(n_blocks):
        trials = [next(x for x in o.blocks if x.name == f"b{b}").trials for o in orders]
        position = Counter((t.algorithm, j) for ts in trials for j, t in enumerate(ts))
        pairing = Counter((t.algorithm, t.variant) for ts in trials for t in ts)
        assert len(position) == n_trials**2 and len(set(position.values())) == 1
        assert len(pairing) == n_trials**2 and len(set(pairing.values())) == 1


def test_least_filled_first() -> None:
    p = protocol(2, 3)
    orders = condition_orders(p)
    counts: dict[str, int] = {}
    picked = []
    for number in range(30):
        order = assign_condition(p, counts=counts, seed=1, participant_number=number)
        counts[order.key] = counts.get(order.key, 0) + 1
        picked.append(order.index)
    assert picked == [i % 12 for i in range(30)]
    # A gap (e.g. a participant excluded by hand) is filled first.
    counts[orders[5].key] -= 1
    assert assign_condition(p, counts=counts, seed=1, participant_number=30).index == 5


def test_random_orders_are_reproducible_and_vary() -> None:
    p = protocol(2, 3, method="random")
    draw = [assign_condition(p, counts={}, seed=9, participant_number=n).key for n in range(20)]
    again = [assign_condition(p, counts={}, seed=9, participant_number=n).key for n in range(20)]
    other = [assign_condition(p, counts={}, seed=10, participant_number=n).key for n in range(20)]
    assert draw == again and draw != other and len(set(draw)) > 5
    order = assign_condition(p, counts={}, seed=9, participant_number=0)
    assert order.index is None
    for block in order.blocks:
        assert sorted(t.algorithm for t in block.trials) == ["cmaes", "cmaes-ig", "infogain"]
