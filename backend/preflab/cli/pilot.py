"""``preflab pilot``: simulated participants through a running study server."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

from preflab.cli import common

if TYPE_CHECKING:
    from preflab.pilot import PilotConfig


def register(subparsers: common.Subparsers) -> None:
    p = subparsers.add_parser(
        "pilot",
        help="drive simulated participants through a study over HTTP (pilots, load tests)",
        description=(
            "Create N simulated participants in a study through the researcher API and walk "
            "each through the whole protocol over the participant API: a hidden reward per "
            "variant, rankings from it, plays, favorites, predicted-best views, questionnaire "
            "and block-ranking answers. Prints what each algorithm learnt, latencies per "
            "endpoint and a check of the export. Participants are labelled pilot-s<seed>-<n> "
            "and exported as simulated; the same command again carries unfinished ones on."
        ),
    )
    p.add_argument("--url", required=True, help="the server, e.g. http://127.0.0.1:8000")
    p.add_argument("--study", type=int, required=True, help="study id")
    p.add_argument("--participants", type=int, required=True, help="how many (N)")
    p.add_argument("--concurrency", type=int, default=10, help="participants at a time (C)")
    p.add_argument(
        "--noise",
        choices=("deterministic", "plackett-luce"),
        default="deterministic",
        help="how rankings follow the hidden reward",
    )
    p.add_argument(
        "--rationality", type=float, default=10.0, help="Plackett-Luce rationality (beta)"
    )
    p.add_argument("--seed", type=int, default=0, help="seeds hidden rewards and choices")
    _add_participant_options(p)
    _add_traffic_options(p)
    _add_population_options(p)
    p.add_argument("--json", type=Path, default=None, help="also write the summary as JSON")
    p.set_defaults(handler=run)


def _add_participant_options(p: argparse.ArgumentParser) -> None:
    """Who does the pilot: the token, and when a simulated person is done."""
    p.add_argument(
        "--token",
        default=None,
        help="researcher token (default: the PREFLAB_ADMIN_TOKEN environment variable)",
    )
    p.add_argument(
        "--finish",
        choices=("satisfied", "never"),
        default="satisfied",
        help="press 'finish' once satisfied (default) or always run to max_iterations",
    )
    p.add_argument(
        "--satisfaction",
        type=float,
        default=0.98,
        help="reward percentile of the best candidate seen that satisfies a person",
    )


def _add_traffic_options(p: argparse.ArgumentParser) -> None:
    """How the simulated people talk to the server: pace, retries, clips and batches."""
    p.add_argument(
        "--think-ms",
        type=float,
        default=0.0,
        help="mean pause (exponential) before each action of a participant; 0 = as fast as "
        "the server answers",
    )
    p.add_argument(
        "--retry-for",
        type=float,
        default=0.0,
        help="seconds to keep resending a request while the server is unreachable",
    )
    p.add_argument("--timeout", type=float, default=120.0, help="per-request timeout (s)")
    p.add_argument(
        "--fetch-clips",
        action="store_true",
        help="download every clip before playing it, as a browser does (renders on demand)",
    )
    p.add_argument(
        "--events-one-by-one",
        action="store_true",
        help="send each play and viewing record alone instead of in batches as the "
        "participant app does",
    )


def _add_population_options(p: argparse.ArgumentParser) -> None:
    """How people arrive and leave, how careful they are, and which study they join."""
    p.add_argument(
        "--public-link",
        action="store_true",
        help="arrive as a panel's people do: enrol each person through the public-link path "
        "(the enrol endpoint, with an external id) when their session starts",
    )
    p.add_argument(
        "--abandon",
        type=float,
        default=0.0,
        help="share of people who stop at a random point of their session (0..1)",
    )
    p.add_argument(
        "--fail-checks",
        type=float,
        default=0.0,
        help="share of careless people: wrong comprehension answers, failed attention "
        "checks (0..1)",
    )
    p.add_argument(
        "--into-study",
        action="store_true",
        help="pilot the study itself (its simulated participants are exported with the real "
        "ones, flagged); by default a copy of the study is made and piloted",
    )


def run(args: argparse.Namespace) -> int:
    from preflab.pilot import PilotError, format_summary, run_pilot, summarise

    token = args.token or os.environ.get("PREFLAB_ADMIN_TOKEN")
    if not token:
        return common.fail("pass --token or set PREFLAB_ADMIN_TOKEN (a researcher token)")
    try:
        result = run_pilot(_config(args, token))
        summary = summarise(result)
    except PilotError as exc:
        return common.fail(str(exc))
    print(format_summary(summary))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return 0 if not summary["errors"] and summary["data_check"]["ok"] else 1


def _config(args: argparse.Namespace, token: str) -> PilotConfig:
    """The PilotConfig the arguments describe (PilotConfig raises PilotError on bad values)."""
    from preflab.pilot import PilotConfig

    return PilotConfig(
        url=args.url,
        study_id=args.study,
        researcher_token=token,
        participants=args.participants,
        concurrency=args.concurrency,
        noise=args.noise,
        rationality=args.rationality,
        seed=args.seed,
        finish=args.finish,
        satisfaction=args.satisfaction,
        think_ms=args.think_ms,
        retry_for=args.retry_for,
        timeout=args.timeout,
        fetch_clips=args.fetch_clips,
        batch_events=not args.events_one_by_one,
        public_link=args.public_link,
        abandon=args.abandon,
        fail_checks=args.fail_checks,
        into_study=args.into_study,
    )
