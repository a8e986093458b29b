"""``preflab admin``: researcher tokens."""

from __future__ import annotations

import argparse

from preflab.cli import common


def register(subparsers: common.Subparsers) -> None:
    admin = subparsers.add_parser("admin", help="researcher tokens")
    admin_sub = admin.add_subparsers(dest="admin_command", metavar="ACTION", required=True)
    admin_sub.add_parser(
        "token",
        help="print a new random token for PREFLAB_ADMIN_TOKEN (256 bits; nothing is stored)",
    ).set_defaults(handler=_print_token)
    create = admin_sub.add_parser("create-token", help="create a researcher token (printed once)")
    create.add_argument("--name", default="researcher", help="who or what the token is for")
    create.set_defaults(handler=_create_token)
    admin_sub.add_parser("list-tokens", help="list researcher tokens").set_defaults(
        handler=_list_tokens
    )
    revoke = admin_sub.add_parser("revoke-token", help="revoke a researcher token by id")
    revoke.add_argument("token_id", type=int, help="the token's id (preflab admin list-tokens)")
    revoke.set_defaults(handler=_revoke_token)


def _print_token(args: argparse.Namespace) -> int:
    from preflab.services.auth import generated_admin_token

    print(generated_admin_token())
    return 0


@common.guard
def _create_token(args: argparse.Namespace) -> int:
    from preflab.services.auth import create_admin_token

    ctx = common.context(common.settings())
    try:
        token_id, token = create_admin_token(db=ctx.db, name=args.name)
    finally:
        ctx.db.dispose()
    print(f"Researcher token {token_id} ({args.name}); it is shown only now:")
    print(token)
    return 0


@common.guard
def _list_tokens(args: argparse.Namespace) -> int:
    from preflab.services.auth import list_admin_tokens

    ctx = common.context(common.settings())
    try:
        for t in list_admin_tokens(db=ctx.db):
            state = f"revoked {t['revoked_at']:%Y-%m-%d}" if t["revoked_at"] else "active"
            print(
                f"{t['id']:>4}  {t['name']:<24} created {t['created_at']:%Y-%m-%d %H:%M}  {state}"
            )
    finally:
        ctx.db.dispose()
    return 0


@common.guard
def _revoke_token(args: argparse.Namespace) -> int:
    from preflab.services.auth import revoke_admin_token

    ctx = common.context(common.settings())
    try:
        revoke_admin_token(db=ctx.db, token_id=args.token_id)
    finally:
        ctx.db.dispose()
    print(f"revoked researcher token {args.token_id}")
    return 0
