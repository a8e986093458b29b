"""``preflab study``: create, list and validate studies and protocols, add participants."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from preflab.cli import common

if TYPE_CHECKING:
    from preflab.schemas.researcher import ProtocolProblem


def register(subparsers: common.Subparsers) -> None:
    study = subparsers.add_parser("study", help="create and list studies, add participants")
    study_sub = study.add_subparsers(dest="study_command", metavar="ACTION", required=True)
    screate = study_sub.add_parser(
        "create",
        help="create a study from a protocol",
        description="Validate a protocol against the registered domains, dry-run its design "
        "and store it as a new study in the database (PREFLAB_DATABASE_URL); prints the "
        "study's id. A name another study has is refused unless --allow-duplicate-name. "
        "Participants and their links come next: preflab study add-participants.",
    )
    screate.add_argument("protocol", help="file name in study_protocols/ or a path to YAML")
    screate.add_argument("--name", help="the study's name (default: the protocol's title)")
    screate.add_argument(
        "--allow-duplicate-name",
        action="store_true",
        help="create it even if another study already has this name",
    )
    screate.set_defaults(handler=_study_create)
    study_sub.add_parser("list", help="list studies").set_defaults(handler=_study_list)
    svalidate = study_sub.add_parser(
        "validate", help="check a protocol file: every problem, or how its design balances"
    )
    svalidate.add_argument("protocol", help="file name in the protocols folder or a path")
    svalidate.set_defaults(handler=_study_validate)
    sref = study_sub.add_parser(
        "reference", help="write the protocol reference (every key) generated from the schema"
    )
    sref.add_argument("--out", type=Path, default=None, help="file to write (default: print)")
    sref.set_defaults(handler=_study_reference)
    _register_add_participants(study_sub)


def _register_add_participants(study_sub: common.Subparsers) -> None:
    padd = study_sub.add_parser(
        "add-participants",
        help="create participants, print links",
        description="Create participants of a study, each given the condition order with "
        "the fewest completed or active participants at that moment, and print each one's "
        "label, personal link and condition order. Give --count (labelled P001, P002, ...), "
        "--labels, or both (then they must agree); a label the study already has prints that "
        "participant again. At most 1000 at a time.",
    )
    padd.add_argument("study_id", type=int, help="the study's id (preflab study list)")
    padd.add_argument(
        "--count", type=int, help="how many participants, labelled by the next free P<number>"
    )
    padd.add_argument("--labels", nargs="+", help="the participants' own labels, one each")
    padd.add_argument(
        "--base-url",
        default=None,
        help="where participants reach the server, for their links (default: "
        "PREFLAB_PUBLIC_URL; one of the two is needed)",
    )
    padd.add_argument(
        "--tsv",
        action="store_true",
        help="print label, link and condition order tab-separated, without a header (scripts)",
    )
    padd.set_defaults(handler=_add_participants)


@common.guard
def _study_create(args: argparse.Namespace) -> int:
    from preflab.services import studies

    spec = args.protocol
    path = Path(spec)
    source_name = None
    if path.suffix in {".yaml", ".yml"} and path.is_file() and path.parent != Path("."):
        spec, source_name = path.read_text(encoding="utf-8"), str(path)
    ctx = common.context(common.settings())
    try:
        study = studies.create_study(
            ctx=ctx,
            protocol=spec,
            name=args.name,
            source_name=source_name,
            allow_duplicate_name=args.allow_duplicate_name,  # people are asked first
        )
    finally:
        ctx.db.dispose()
    print(f"created study {study.id}: {study.name} (protocol {study.protocol_name})")
    return 0


@common.guard
def _study_list(args: argparse.Namespace) -> int:
    from preflab.services import studies

    ctx = common.context(common.settings())
    try:
        rows = [
            (
                str(st.id),
                st.name,
                st.protocol_name,
                str(st.n_participants),
                "archived" if st.archived_at else "",
            )
            for st in studies.list_studies(ctx=ctx)
        ]
        if not rows:
            print("no studies yet: create one with `preflab study create PROTOCOL`")
            return 0
        _print_table(rows)
    finally:
        ctx.db.dispose()
    return 0


def _print_table(rows: list[tuple[str, str, str, str, str]]) -> None:
    """The studies' table: id, name, protocol, participants and whether archived."""
    header = ("id", "name", "protocol", "participants", "")
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    for row in [header, *rows]:
        cells = [
            row[0].rjust(widths[0]),
            *(row[i].ljust(widths[i]) for i in (1, 2)),
            row[3].rjust(widths[3]),
            row[4],
        ]
        print("  ".join(cells).rstrip())


def _study_reference(args: argparse.Namespace) -> int:
    from preflab.protocols.reference import reference_markdown

    text = reference_markdown(common.settings().protocols_dir)
    if args.out is None:
        print(text, end="")
    else:
        args.out.write_text(text, encoding="utf-8")
        print(f"wrote {args.out}")
    return 0


@common.guard
def _study_validate(args: argparse.Namespace) -> int:
    from preflab.services import studies

    spec = args.protocol
    path = Path(spec)
    text = path.read_text(encoding="utf-8") if path.is_file() else spec
    ctx = common.context(common.settings())
    try:
        result = studies.validate_protocol(
            ctx=ctx, protocol=text, source_name=str(path) if path.is_file() else None
        )
    finally:
        ctx.db.dispose()
    source = result.source
    if not result.ok:
        _print_problems(source, result.problems)
        return 1
    print(f"{source}: valid")
    for line in result.design:
        print(f"  {line}")
    return 0


def _print_problems(source: str, problems: list[ProtocolProblem]) -> None:
    n = len(problems)
    print(f"{source}: {n} problem{'s' if n != 1 else ''}:", file=sys.stderr)
    for pr in problems:
        where = f"line {pr.line}" if pr.line else ""
        if pr.line and pr.column:
            where += f", column {pr.column}"
        field = pr.field or ""
        place = ": ".join(x for x in (where, field) if x)
        print(f"  {place + ': ' if place else ''}{pr.message}", file=sys.stderr)


@common.guard
def _add_participants(args: argparse.Namespace) -> int:
    from preflab.services import participants

    settings = common.settings()
    base_url = args.base_url or settings.public_url
    if not base_url:
        return common.fail(
            "the participants' links need the address they reach the server at: pass "
            "--base-url https://study.example.org (or set PREFLAB_PUBLIC_URL)"
        )
    if args.count is None and not args.labels:
        return common.fail("say how many participants (--count N) or give their --labels")
    ctx = common.context(settings)
    try:
        people = participants.create_participants(
            ctx=ctx,
            study_id=args.study_id,
            count=args.count,
            labels=args.labels,
            base_url=base_url,
        )
    finally:
        ctx.db.dispose()
    if args.tsv:
        for p in people:
            print(f"{p.label}\t{p.url}\t{p.condition_key}")
        return 0
    width = max((len(p.label) for p in people), default=5)
    print(f"{'label':<{width}}  link  (condition order)")
    for p in people:
        print(f"{p.label:<{width}}  {p.url}  ({p.condition_key})")
    return 0
