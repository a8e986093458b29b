"""``preflab participant``: withdraw, exclude or include one participant of a study.

Participants are named by their label (as the dashboard and the export show
them). A withdrawal deletes every row of the participant from every table and
cannot be undone, so it asks for the label again unless ``--yes`` is given.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from preflab.cli import common

if TYPE_CHECKING:
    from preflab.services.context import ServerContext


def register(subparsers: common.Subparsers) -> None:
    p = subparsers.add_parser("participant", help="withdraw, exclude or include a participant")
    sub = p.add_subparsers(dest="participant_command", metavar="ACTION", required=True)
    withdraw = sub.add_parser(
        "withdraw",
        help="delete every row of a participant (their consent promises it); recorded",
        description="Delete every row of a participant from every table, in one transaction, "
        "and record the withdrawal (label, condition order, when, by whom, why and the rows "
        "deleted; none of the data). This cannot be undone, so the label is asked for again "
        "unless --yes is given.",
    )
    withdraw.add_argument("study_id", type=int, help="the study's id (preflab study list)")
    withdraw.add_argument("label", help="the participant's label")
    withdraw.add_argument("--reason", default=None, help="why (kept with the record)")
    withdraw.add_argument(
        "--yes", action="store_true", help="do not ask for the label again (for scripts)"
    )
    withdraw.set_defaults(handler=_withdraw)
    exclude = sub.add_parser(
        "exclude",
        help="leave a participant out of analyses (data kept)",
        description="Mark a participant excluded, with a reason: the export keeps their data "
        "and says when and why, and analyses leave them out and report the reason. "
        "`preflab participant include` takes it back.",
    )
    exclude.add_argument("study_id", type=int, help="the study's id (preflab study list)")
    exclude.add_argument("label", help="the participant's label")
    exclude.add_argument("--reason", required=True, help="why (shown in every analysis)")
    exclude.set_defaults(handler=_exclude, excluded=True)
    include = sub.add_parser("include", help="take an exclusion back")
    include.add_argument("study_id", type=int, help="the study's id (preflab study list)")
    include.add_argument("label", help="the participant's label")
    include.set_defaults(handler=_exclude, excluded=False, reason=None)


def _participant_id(ctx: ServerContext, study_id: int, label: str) -> int:
    from sqlalchemy import select

    from preflab.db.models import Participant
    from preflab.errors import NotFound
    from preflab.services.lookups import study_or_404

    with ctx.db.read() as s:
        study_or_404(s, study_id)
        pid = s.scalar(
            select(Participant.id).where(
                Participant.study_id == study_id, Participant.label == label
            )
        )
    if pid is None:
        raise NotFound(f"study {study_id} has no participant labelled {label!r}")
    return int(pid)


@common.guard
def _withdraw(args: argparse.Namespace) -> int:
    from preflab.services import withdrawal

    ctx = common.context(common.settings())
    pid = _participant_id(ctx, args.study_id, args.label)
    confirm = args.label
    if not args.yes:
        print(
            f"Withdrawing {args.label!r} deletes every row of theirs from every table of "
            f"study {args.study_id}; this cannot be undone."
        )
        confirm = input("Type the label again to confirm: ").strip()
    done = withdrawal.withdraw_participant(
        ctx=ctx,
        study_id=args.study_id,
        participant_id=pid,
        withdrawn_by="the command line (preflab participant withdraw)",
        confirm_label=confirm,
        reason=args.reason,
    )
    rows = ", ".join(f"{n} {table}" for table, n in done.rows_deleted.items())
    print(f"withdrew {done.participant_label!r} from study {args.study_id}: deleted {rows}")
    return 0


@common.guard
def _exclude(args: argparse.Namespace) -> int:
    from preflab.services import withdrawal

    ctx = common.context(common.settings())
    pid = _participant_id(ctx, args.study_id, args.label)
    done = withdrawal.exclude_participant(
        ctx=ctx,
        study_id=args.study_id,
        participant_id=pid,
        reason=args.reason,
        excluded=args.excluded,
    )
    if args.excluded:
        print(f"excluded {done.label!r} from analyses: {done.exclusion_reason}")
    else:
        print(f"{done.label!r} is analysed again")
    return 0
