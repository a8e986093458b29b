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


def protocol(n_blocks: int, n_trials: int, method: str = "balanced_latin_square", version: int = 2):
    algos = ["cmaes-ig", "cmaes", "infogain", "random"][:n_trials]
    blocks = "\n".join(
        f"  - {{name: b{i}, title: B, domain: synthetic-d4, algorithms: [{', '.join(algos)}], "
        f"variants: [{', '.join(f'v{i}{j}' for j in range(n_trials))}]}}"
        for i in range(n_blocks)
    )
    return parse_protocol(
        "name: p\ntitle: P\nconsent: {title: C, text: C}\ninstructions: {title: I, text: I}\n"
        f"counterbalancing: {{method: {method}, version: {version}}}\nblocks:\n{blocks}\n",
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
    ("n_blocks", "n_trials", "expected"),
    [(1, 2, 4), (2, 3, 36), (1, 3, 18), (2, 4, 32), (3, 2, 24), (1, 2, 2), (2, 3, 12)],
    ids=["1x2", "2x3", "1x3", "2x4", "3x2", "1x2-version1", "2x3-version1"],
)
def test_condition_orders_balance_positions_pairings_and_blocks(
    request: pytest.FixtureRequest, n_blocks: int, n_trials: int, expected: int
) -> None:
    version = 1 if "version1" in request.node.callspec.id else 2
    p = protocol(n_blocks, n_trials, version=version)
    orders = condition_orders(p)
    assert len(orders) == expected
    assert len({o.key for o in orders}) == expected
    block_first = Counter(o.blocks[0].name for o in orders)
    assert len(set(block_first.values())) == 1 and len(block_first) == n_blocks
    for b in range(n_blocks):
        trials = [next(x for x in o.blocks if x.name == f"b{b}").trials for o in orders]
        position = Counter((t.algorithm, j) for ts in trials for j, t in enumerate(ts))
        pairing = Counter((t.algorithm, t.variant) for ts in trials for t in ts)
        variant_at = Counter((t.variant, j) for ts in trials for j, t in enumerate(ts))
        assert len(position) == n_trials**2 and len(set(position.values())) == 1
        assert len(pairing) == n_trials**2 and len(set(pairing.values())) == 1
        balanced_variants = len(variant_at) == n_trials**2 and len(set(variant_at.values())) == 1
        # Version 1 tied a variant to a position whenever the algorithm rows could not
        # move it (two algorithms); version 2 balances the variants' positions always.
        assert balanced_variants or (version == 1 and n_trials == 2)


def test_least_filled_first() -> None:
    p = protocol(2, 3)
    orders = condition_orders(p)
    counts: dict[str, int] = {}
    picked = []
    for number in range(30):
        order = assign_condition(p, counts=counts, seed=1, participant_number=number)
        counts[order.key] = counts.get(order.key, 0) + 1
        picked.append(order.index)
    assert picked == [i % 36 for i in range(30)]
    # A gap (e.g. a participant excluded by hand) is filled first.
    counts[orders[5].key] -= 1
    assert assign_condition(p, counts=counts, seed=1, participant_number=30).index == 5


def _design(text: str):  # type: ignore[no-untyped-def]
    return parse_protocol(
        "name: p\ntitle: P\nconsent: {title: C, text: C}\ninstructions: {title: I, text: I}\n"
        + text,
        source="test",
    )


TWO_BY_TWO = """blocks:
  - {name: handover, title: B, domain: synthetic-d4, algorithms: [cmaes-ig, cmaes],
     variants: [marker, cup]}
"""


def test_two_algorithms_two_variants_balance_order_and_pairing_separately() -> None:
    from preflab.protocols.counterbalance import describe_design

    p = _design(TWO_BY_TWO)
    keys = [o.key for o in condition_orders(p)]
    assert keys == [
        "handover[cmaes-ig:marker,cmaes:cup]",
        "handover[cmaes:marker,cmaes-ig:cup]",
        "handover[cmaes-ig:cup,cmaes:marker]",
        "handover[cmaes:cup,cmaes-ig:marker]",
    ]
    lines = describe_design(p).lines()
    assert lines[0].startswith("condition orders: 4")
    assert "balanced: block handover: each variant equally often at each trial position" in lines
    assert not [line for line in lines if line.startswith("warning")]
    old = _design(TWO_BY_TWO.replace("blocks:", "counterbalancing: {version: 1}\nblocks:"))
    assert [o.key for o in condition_orders(old)] == keys[:2]
    assert any(
        "marker, cup always at the same position" in line for line in describe_design(old).lines()
    )


def test_the_papers_three_by_three_design() -> None:
    from preflab.protocols.counterbalance import describe_design

    p = protocol(2, 3)
    summary = describe_design(p)
    assert summary.n_conditions == 36 and not summary.warnings
    assert len(summary.balanced) == 1 + 2 * 3  # block order, and per block three claims


def test_all_algorithms_on_the_same_variant() -> None:
    from preflab.protocols.counterbalance import describe_design

    p = _design(
        TWO_BY_TWO.replace(
            "variants: [marker, cup]}", "variants: [marker, cup],\n     pairing: same_variant}"
        )
    )
    orders = condition_orders(p)
    for o in orders:
        assert len({t.variant for t in o.blocks[0].trials}) == 1
    assert Counter(o.blocks[0].trials[0].variant for o in orders) == {"marker": 2, "cup": 2}
    one = _design(
        TWO_BY_TWO.replace(
            "variants: [marker, cup]}", "variants: [marker],\n     pairing: same_variant}"
        )
    )
    assert [o.key for o in condition_orders(one)] == [
        "handover[cmaes-ig:marker,cmaes:marker]",
        "handover[cmaes:marker,cmaes-ig:marker]",
    ]
    assert not describe_design(one).warnings


def test_explicit_orders_are_checked_and_their_imbalance_is_named() -> None:
    from preflab.errors import ProtocolError
    from preflab.protocols.counterbalance import describe_design

    explicit = (
        TWO_BY_TWO
        + """counterbalancing:
  method: explicit
  orders:
    - {handover: ["cmaes-ig:marker", "cmaes:cup"]}
    - {handover: ["cmaes:marker", "cmaes-ig:cup"]}
"""
    )
    p = _design(explicit)
    assert [o.index for o in condition_orders(p)] == [0, 1]
    assert any("marker, cup always at the same position" in w for w in describe_design(p).warnings)
    with pytest.raises(ProtocolError, match=r"counterbalancing.orders.1: block handover: unknown"):
        _design(explicit.replace('"cmaes-ig:cup"', '"cmaes-ig:spoon"'))
    with pytest.raises(ProtocolError, match=r"must run each of \['cmaes-ig', 'cmaes'\] once"):
        _design(explicit.replace('"cmaes:cup"', '"cmaes-ig:cup"'))
    with pytest.raises(ProtocolError, match="method explicit needs `orders`"):
        _design(TWO_BY_TWO + "counterbalancing: {method: explicit}\n")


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
