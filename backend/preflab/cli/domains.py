"""``preflab domains``: list domains, write synthetic ones; ``build`` and ``import`` are the
robots' (``preflab_robots.cli``), added to this group."""

from __future__ import annotations

import argparse
import importlib
import json
from pathlib import Path

from preflab.cli import common


def register(subparsers: common.Subparsers) -> None:
    domains = subparsers.add_parser(
        "domains", help="list domains, build, import or write domain files"
    )
    domains_sub = domains.add_subparsers(dest="domains_command", metavar="ACTION", required=True)
    domains_sub.add_parser("list", help="list registered domains").set_defaults(
        handler=_domains_list
    )
    synth = domains_sub.add_parser(
        "synthetic",
        help="write a synthetic domain file (seeded points in the unit ball)",
        description="Write <name>.npz: --n-items points drawn uniformly from the --dim-"
        "dimensional unit ball with --seed, a domain without robot or clips (for trying "
        "protocols and algorithms). Prints its path, name, dim, n_items and fingerprint "
        "as JSON.",
    )
    synth.add_argument("--dim", type=int, required=True, help="dimension of the items, 1 to 99")
    synth.add_argument(
        "--n-items", type=int, default=1500, help="how many items (default %(default)s)"
    )
    synth.add_argument(
        "--seed", type=int, default=0, help="seed of the items' points (default %(default)s)"
    )
    synth.add_argument("--name", help="default: synthetic-d<dim>-n<n>-s<seed>")
    synth.add_argument("--out", type=Path, help="folder (default: the domains folder)")
    synth.set_defaults(handler=_domains_synthetic)
    # The builders live with the robots (heavy, optional imports); looked up by name like
    # the other command modules in preflab.cli.
    robots_cli = importlib.import_module("preflab_robots.cli")
    robots_cli.add_domain_build(domains_sub)
    robots_cli.add_domain_import(domains_sub)


@common.guard
def _domains_list(args: argparse.Namespace) -> int:
    from preflab.domains import DomainRegistry

    registry = DomainRegistry(common.settings().domains_dir)
    for d in registry.all():
        kind = d.stimulus_kind or "no stimuli"
        print(f"{d.name:<24} {d.n_items:>6} x {d.dim:<3} {kind:<10} {d.source}")
    return 0


@common.guard
def _domains_synthetic(args: argparse.Namespace) -> int:
    from preflab.domains import synthetic_domain, write_domain_file

    name = args.name or f"synthetic-d{args.dim}-n{args.n_items}-s{args.seed}"
    if not name.startswith("synthetic-"):
        return common.fail("a synthetic domain's name must start with 'synthetic-'")
    try:
        domain = synthetic_domain(args.dim, n_items=args.n_items, seed=args.seed, name=name)
    except ValueError as exc:
        return common.fail(str(exc))
    out = args.out or common.settings().domains_dir
    path = write_domain_file(domain, out / f"{name}.npz")
    print(
        json.dumps(
            {
                "path": str(path),
                "name": name,
                "dim": domain.dim,
                "n_items": domain.n_items,
                "fingerprint": domain.fingerprint,
            }
        )
    )
    return 0
