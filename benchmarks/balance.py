"""How balanced completions stay when participants drop out, by assignment rule.

Simulates recruitment without a server: people arrive ``--at-once`` at a time, each
is assigned a condition order by the rule, and a share of them abandon (their place is
given back before the next arrivals, as the activity timeout does in a study). Prints,
per rule and arrivals at once, the share of runs whose completed participants are
balanced within 1 across the condition orders, and the mean spread.

    .venv/bin/python benchmarks/balance.py --runs 5000

Rules: "places" assigns the order with the fewest completed-or-active participants
(lowest index on ties); "PrefLab" is ``services.participants.choose_condition``: the
same, with ties going to the order with fewer completed.
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

from preflab.protocols import condition_orders, parse_protocol
from preflab.services.activity import Places
from preflab.services.participants import choose_condition

PROTOCOL = """
name: balance
title: Balance
consent: {title: C, text: c}
instructions: {title: I, text: i}
blocks:
  - {name: b, title: B, domain: synthetic-d4, algorithms: [cmaes-ig, cmaes, infogain],
     variants: [v1, v2, v3]}
"""


def places_only(protocol, places: Places):  # type: ignore[no-untyped-def]
    orders = condition_orders(protocol)
    return min(orders, key=lambda o: (places.held(o.key), o.index))


def preflab_rule(protocol, places: Places):  # type: ignore[no-untyped-def]
    return choose_condition(protocol, places, seed=0, participant_number=0)


def run(
    rule, protocol, rng: np.random.Generator, *, arrivals: int, share: float, at_once: int
) -> int:  # type: ignore[no-untyped-def]
    completed: Counter[str] = Counter()
    active: Counter[str] = Counter()
    abandons = rng.random(arrivals) < share
    for start in range(0, arrivals, at_once):
        wave = []
        for i in range(start, min(start + at_once, arrivals)):
            order = rule(protocol, Places(completed, active, Counter()))
            active[order.key] += 1
            wave.append((i, order.key))
        for i, key in wave:  # the wave ends: completed, or abandoned and timed out
            active[key] -= 1
            if not abandons[i]:
                completed[key] += 1
    counts = [completed[o.key] for o in condition_orders(protocol)]
    return max(counts) - min(counts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5000)
    parser.add_argument("--arrivals", type=int, default=50)
    parser.add_argument("--abandon", type=float, default=0.3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    protocol = parse_protocol(PROTOCOL, source="balance")
    n_orders = len(condition_orders(protocol))
    print(
        f"{args.arrivals} arrivals, {args.abandon:.0%} abandon, {n_orders} condition orders, "
        f"{args.runs} runs per row"
    )
    print()
    print("| rule | arrivals at once | balanced within 1 | mean spread (max - min) |")
    print("|---|---:|---:|---:|")
    for name, rule in (("places", places_only), ("PrefLab", preflab_rule)):
        for at_once in (1, 2, 3, 5):
            rng = np.random.default_rng([args.seed, at_once])
            spreads = [
                run(
                    rule, protocol, rng, arrivals=args.arrivals, share=args.abandon, at_once=at_once
                )
                for _ in range(args.runs)
            ]
            within = np.mean(np.array(spreads) <= 1)
            print(f"| {name} | {at_once} | {within:.4f} | {np.mean(spreads):.2f} |")


if __name__ == "__main__":
    main()
