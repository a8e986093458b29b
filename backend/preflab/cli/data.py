"""``preflab export`` and ``preflab verify``: a study's data out, and its replay check."""

from __future__ import annotations

import argparse
from pathlib import Path

from preflab.cli import common


def register(subparsers: common.Subparsers) -> None:
    export = subparsers.add_parser(
        "export",
        help="write a study's CSV tables and dictionary",
        description="Write a study's data, derived from the stored events, into --out: one "
        "UTF-8 CSV per table (participants, trials, queries, rankings, questionnaire, ...), "
        "items-<domain>.csv of the items shown, data_dictionary.md describing every column, "
        "the protocol's YAML and study.json; with --zip, all of it as one study-<id>.zip "
        "instead. Preview participants are left out; existing files are overwritten. "
        "The database is PREFLAB_DATABASE_URL's.",
    )
    export.add_argument("study_id", type=int, help="the study's id (preflab study list)")
    export.add_argument("--out", type=Path, required=True, help="folder to write into")
    export.add_argument("--zip", action="store_true", help="write one zip file into --out")
    export.set_defaults(handler=_export)

    verify = subparsers.add_parser(
        "verify",
        help="replay every trial of a study from its seed and compare with the stored state",
        description="Rebuild each started trial's generator and belief from its seed, tell "
        "them the stored rankings in order, and check that this reproduces every stored query "
        "and, bit for bit, the stored latest state. Prints one line per trial; the exit "
        "status is 1 if any trial does not reproduce.",
    )
    verify.add_argument("study_id", type=int, help="the study's id (preflab study list)")
    verify.set_defaults(handler=_verify)


@common.guard
def _export(args: argparse.Namespace) -> int:
    from preflab.services import export

    ctx = common.context(common.settings())
    try:
        if args.zip:
            args.out.mkdir(parents=True, exist_ok=True)
            path = args.out / f"study-{args.study_id}.zip"
            path.write_bytes(export.export_zip(ctx=ctx, study_id=args.study_id))
            print(path)
        else:
            for path in export.export_to_dir(ctx=ctx, study_id=args.study_id, out=args.out):
                print(path)
    finally:
        ctx.db.dispose()
    return 0


@common.guard
def _verify(args: argparse.Namespace) -> int:
    from preflab.services.replay import verify_study

    ctx = common.context(common.settings())
    try:
        reports = verify_study(ctx=ctx, study_id=args.study_id)
    finally:
        ctx.db.dispose()
    bad = [r for r in reports if not r["match"]]
    for r in reports:
        status = "ok" if r["match"] else "MISMATCH"
        print(f"{r['trial_id']}  {r['algorithm']:<9} rankings={r['n_rankings']:<3} {status}")
        for problem in r["problems"]:
            print(f"    {problem}")
    print(f"{len(reports) - len(bad)} of {len(reports)} trials reproduce their stored state")
    return 1 if bad else 0
