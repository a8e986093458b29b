"""One simulated participant's walk through a session, over the participant API.

:func:`drive` gives a participant the person of :mod:`preflab.pilot.persona`
and walks them through the whole protocol, step by step, as the participant app
would: clips watched and played at the person's pace, plays and the player's
viewing records sent in batches, 409 answers resynchronised to the session
document the server sends, and every ranking answered with 200 recorded on the
participant's :class:`~preflab.pilot.records.ParticipantRecord`.
"""

from __future__ import annotations

import asyncio
import random
import time
import uuid
from typing import TYPE_CHECKING, Any

import numpy as np

from preflab.pilot.http import Http, PilotError, Reply, Stopped
from preflab.pilot.persona import Persona
from preflab.pilot.records import AckedRanking, ParticipantRecord

if TYPE_CHECKING:
    from preflab.pilot.runner import PilotRun

SESSION = "/api/v1/session"
CLIP_ENDPOINT = "GET /clips/{domain}/{variant}/{trajectory_id}.{ext}"


def media_url(item: dict[str, Any]) -> str | None:
    """The signed media link of a candidate, favorite or predicted best (any stimulus kind)."""
    stimulus = item.get("stimulus") or {}
    url = stimulus.get("url") or item.get("clip_url")
    return str(url) if url else None


# How long a simulated person keeps asking for a clip that is still rendering
# (the front end's limit too) before the pilot counts it as an error.
CLIP_RENDER_WAIT_S = 180.0


def _retry_after(body: Any) -> float:
    """Seconds a 503 clip answer asks the client to wait (its ``retry_after``; else 2)."""
    value = body.get("retry_after") if isinstance(body, dict) else None
    if isinstance(value, int | float) and not isinstance(value, bool) and 0 <= value <= 60:
        return float(value)
    return 2.0


# A participant whose requests keep failing stops after this many errors.
MAX_ERRORS_PER_PARTICIPANT = 5

# The participant app's batch of plays and viewing records (frontend/src/lib/retry.ts,
# EventBatch): sent when this many are held, or this long after the first.
EVENT_BATCH_SIZE = 16
EVENT_BATCH_DELAY_S = 10.0


class _ParticipantFailed(Exception):
    pass


class _Abandoned(Exception):
    """The simulated person walks away (on purpose: the persona abandons)."""


def session_steps(protocol: dict[str, Any]) -> int:
    """State-changing steps of a session that runs every trial to max_iterations."""
    n_trials = sum(len(b["algorithms"]) for b in protocol["blocks"])
    steps = 2  # consent, instructions
    steps += 1 if protocol.get("device_check") else 0
    steps += 1 if protocol.get("comprehension") else 0
    steps += 1 if protocol.get("survey") else 0
    steps += n_trials * int(protocol["trials"]["max_iterations"])
    steps += n_trials if protocol.get("questionnaire") else 0
    if protocol["block_ranking"]["enabled"]:
        steps += sum(1 for b in protocol["blocks"] if len(b["algorithms"]) >= 2)
    return steps


async def drive(
    run: PilotRun,
    http: Http,
    rec: ParticipantRecord,
    domains: dict[str, np.ndarray],
    protocol: dict[str, Any],
) -> None:
    """Walk ``rec`` through the session; how the walk ended is recorded on ``rec``."""
    cfg = run.config
    chance = random.Random(f"{cfg.seed}/{rec.number}/online")
    persona = Persona(
        seed=cfg.seed,
        number=rec.number,
        noise=cfg.noise,
        rationality=cfg.rationality,
        finish=cfg.finish,
        satisfaction=cfg.satisfaction,
        careless=chance.random() < cfg.fail_checks,
    )
    stop_after = None
    if chance.random() < cfg.abandon:
        stop_after = chance.randrange(max(session_steps(protocol), 1))
    pace = random.Random(f"{cfg.seed}/{rec.number}/pace")
    person = _Person(run, http, rec, persona, domains, pace, protocol, stop_after)
    try:
        await person.walk()
    except Stopped:
        pass
    except _Abandoned:
        rec.abandoned = True
    except (PilotError, _ParticipantFailed) as exc:
        rec.errors.append(str(exc))


class _Person:
    """The request sequence of one simulated participant."""

    def __init__(
        self,
        run: PilotRun,
        http: Http,
        rec: ParticipantRecord,
        persona: Persona,
        domains: dict[str, np.ndarray],
        pace: random.Random,
        protocol: dict[str, Any],
        stop_after: int | None,
    ) -> None:
        self.cfg = run.config
        self.protocol = protocol
        self.stop_after = stop_after
        self.steps_taken = 0
        self.http = http
        self.rec = rec
        self.persona = persona
        self.domains = domains
        self.pace = pace
        self.headers = {"X-Participant-Token": rec.token}
        self.acknowledged = False  # whether the latest session call was answered with 200
        self.held: dict[str, list[dict[str, Any]]] = {"plays": [], "views": []}  # not sent yet
        self.held_since = 0.0  # when the first of them was held (time.monotonic())

    async def walk(self) -> None:
        doc = await self.session_call("GET", SESSION, mutating=False)
        while doc["step"] != "done":
            step = doc["step"]
            if step == "device_check":
                report = {
                    "viewport_width": 1440,
                    "viewport_height": 900,
                    "pointer": ["mouse"],
                    "can_play": True,
                    "clip_loaded": True,
                    "user_agent": "PrefLab pilot",
                }
                doc = await self.session_call("POST", f"{SESSION}/device-check", report)
            elif step == "comprehension":
                correct = {
                    q["id"]: q["correct"] for q in self.protocol["comprehension"]["questions"]
                }
                chosen = self.persona.comprehension(doc["comprehension"]["questions"], correct)
                doc = await self.session_call(
                    "POST", f"{SESSION}/comprehension", {"answers": chosen}
                )
            elif step == "survey":
                survey, declined = self.persona.survey(doc["survey"]["items"])
                doc = await self.session_call(
                    "POST", f"{SESSION}/survey", {"answers": survey, "prefer_not_to_say": declined}
                )
            elif step == "consent":
                doc = await self.session_call("POST", f"{SESSION}/consent", {"agree": True})
            elif step == "instructions":
                doc = await self.session_call("POST", f"{SESSION}/instructions/done")
            elif step == "ranking":
                doc = await self.ranking(doc)
            elif step == "questionnaire":
                q = doc["questionnaire"]
                mem = self.persona.trials.get(q["trial_id"])
                answers = self.persona.likert(mem, q["items"], q["scale"])
                instructed = {
                    i["id"]: i["attention_check"]
                    for i in self.protocol["questionnaire"]["items"]
                    if i.get("attention_check") is not None
                }
                answers = self.persona.attention(answers, q["items"], instructed, q["scale"])
                doc = await self.session_call(
                    "POST", f"{SESSION}/questionnaire", {"answers": answers}
                )
            elif step == "block_ranking":
                ids = [t["id"] for t in doc["block_ranking"]["trials"]]
                doc = await self.session_call(
                    "POST", f"{SESSION}/block-ranking", {"ranking": self.persona.rank_trials(ids)}
                )
            else:
                raise _ParticipantFailed(f"the server sent an unknown step {step!r}")

    async def ranking(self, doc: dict[str, Any]) -> dict[str, Any]:
        shown_at = time.monotonic()
        trial, query = doc["trial"], doc["query"]
        features = self.domains[trial["domain"]]
        cands = query["candidates"]
        shown = features[[int(c["trajectory_id"]) for c in cands]]
        mem = self.persona.memory(trial, features)
        if mem.favorite_reward is None and doc["favorite"] is not None:
            mem.favorite_reward = float(features[doc["favorite"]["trajectory_id"]] @ mem.omega)
        self.persona.observe(mem, shown, features)

        if trial["can_finish"] and self.persona.wants_to_finish(mem):
            self.rec.finished_trials += 1
            return await self.session_call("POST", f"{SESSION}/finish-trial")

        counts: dict[str, int] = {}
        for position in self.persona.plays(mem, shown):
            cid = cands[position]["id"]
            await self.play({"candidate_id": cid, "kind": "candidate"}, media_url(cands[position]))
            counts[cid] = counts.get(cid, 0) + 1
        if doc["favorite"] is not None and self.persona.replays_favorite():
            fav = doc["favorite"]
            await self.play(
                {"trajectory_id": fav["trajectory_id"], "kind": "favorite"}, media_url(fav)
            )
        if self.persona.views_predicted_best(trial["iteration"]):
            best = await self.call("GET", f"{SESSION}/predicted-best")
            self.rec.predicted_best_views += 1
            await self.play(
                {"trajectory_id": best["trajectory_id"], "kind": "predicted_best"},
                media_url(best),
            )

        order = self.persona.rank(mem, shown)
        favorite = self.persona.new_favorite(mem, shown, order)
        current = (doc["favorite"] or {}).get("candidate_id")
        if favorite is not None and cands[favorite]["id"] != current:
            doc = await self.session_call(
                "POST", f"{SESSION}/favorite", {"candidate_id": cands[favorite]["id"]}
            )
            self.rec.favorites += 1
            if doc["step"] != "ranking" or doc["query"]["id"] != query["id"]:
                return doc  # resynchronised to another state: decide afresh

        body = {
            "query_id": query["id"],
            "ranking": [cands[i]["id"] for i in order],
            "client_event_id": str(uuid.uuid4()),
            "plays": counts,
            "elapsed_ms": int((time.monotonic() - shown_at) * 1000),
        }
        new = await self.session_call("POST", f"{SESSION}/rankings", body)
        if not self.acknowledged:
            return new
        self.rec.acked.append(
            AckedRanking(
                client_event_id=body["client_event_id"],
                query_id=query["id"],
                trial_id=trial["id"],
                iteration=int(trial["iteration"]),
                ranking=list(body["ranking"]),
            )
        )
        return new

    async def play(self, body: dict[str, Any], clip_url: str | None) -> None:
        """Watch a clip (downloading it first with ``fetch_clips``), then log the play."""
        if self.cfg.fetch_clips and clip_url:
            await self.think()
            reply = await self.http.request(
                "GET", clip_url, headers=self.headers, endpoint=CLIP_ENDPOINT
            )
            waited = 0.0
            # A clip still rendering is 503 with retry_after: ask again, as a browser does.
            while reply.status == 503 and waited < CLIP_RENDER_WAIT_S:
                pause = _retry_after(reply.body)
                await asyncio.sleep(pause)
                waited += pause
                reply = await self.http.request(
                    "GET", clip_url, headers=self.headers, endpoint=CLIP_ENDPOINT
                )
            if reply.status != 200:
                self.fail("GET", clip_url, reply)
        await self.record("plays", {"client_event_id": str(uuid.uuid4()), **body})
        self.rec.plays += 1
        # The player's records of that viewing: it started, and it ran to the end.
        for kind, fraction in (("play", 0.0), ("ended", 1.0)):
            if kind == "ended" and self.cfg.watch_s > 0:
                await asyncio.sleep(self.cfg.watch_s * self.pace.uniform(0.8, 1.2))
            view: dict[str, Any] = {
                "client_event_id": str(uuid.uuid4()),
                "clip_kind": body["kind"],
                "kind": kind,
                "position_s": 0.0,
                "watched_fraction": fraction,
                **{k: body[k] for k in ("candidate_id", "trajectory_id") if k in body},
            }
            await self.record("views", view)

    async def record(self, kind: str, event: dict[str, Any]) -> None:
        """Send a play or viewing record as the participant app does: held in a batch, or
        (without ``batch_events``) alone. The person's pause comes before each either way,
        so both ways run at the same pace."""
        await self.think()
        if not self.cfg.batch_events:
            path = f"{SESSION}/{kind}"
            reply = await self.http.request("POST", path, headers=self.headers, json=event)
            if reply.status != 201:
                self.fail("POST", path, reply)
            return
        if not any(self.held.values()):
            self.held_since = time.monotonic()
        self.held[kind].append(event)
        full = sum(map(len, self.held.values())) >= EVENT_BATCH_SIZE
        if full or time.monotonic() - self.held_since >= EVENT_BATCH_DELAY_S:
            await self.send_events()

    async def send_events(self) -> None:
        """Send the held events as one request (the app sends them without a pause)."""
        if not any(self.held.values()):
            return
        batch, self.held = self.held, {"plays": [], "views": []}
        path = f"{SESSION}/events"
        reply = await self.http.request("POST", path, headers=self.headers, json=batch)
        if reply.status != 201:
            self.fail("POST", path, reply)

    async def think(self) -> None:
        """The person's pause before each action (exponential, mean ``think_ms``)."""
        if self.cfg.think_ms > 0:
            await asyncio.sleep(self.pace.expovariate(1000.0 / self.cfg.think_ms))

    # ------------------------------------------------------------ requests

    async def call(
        self, method: str, path: str, body: Any = None, *, expect: int = 200
    ) -> dict[str, Any]:
        """A request whose answer is not a session document (plays, predicted best)."""
        await self.think()
        reply = await self.http.request(method, path, headers=self.headers, json=body)
        if reply.status != expect:
            self.fail(method, path, reply)
        result: dict[str, Any] = reply.body
        return result

    async def session_call(
        self, method: str, path: str, body: Any = None, *, mutating: bool = True
    ) -> dict[str, Any]:
        """A request answered with the session document; 409s resynchronise to their document."""
        if mutating:
            if self.stop_after is not None and self.steps_taken >= self.stop_after:
                await self.send_events()  # the app sends what it holds as the page closes
                raise _Abandoned
            self.steps_taken += 1
            await self.think()
            await self.send_events()  # what the step moves on from goes first
            self.rec.in_flight = (path, body)
        self.acknowledged = False
        reply = await self.http.request(method, path, headers=self.headers, json=body)
        if reply.status == 200:
            self.acknowledged = True
            self.rec.in_flight = None
            self.rec.last_doc = reply.body
            return dict(reply.body)
        if reply.status == 409 and isinstance(reply.body, dict) and "step" in reply.body:
            # The server says the session is elsewhere and sends where it is.
            self.rec.in_flight = None
            doc = {k: v for k, v in reply.body.items() if k not in ("detail", "code")}
            self.rec.last_doc = doc
            if reply.retried:
                self.rec.resynced += 1  # an earlier attempt had landed: expected
            else:
                self.error(
                    f"{method} {path}: 409 {reply.body.get('code')}: {reply.body.get('detail')}"
                )
            return doc
        self.fail(method, path, reply)
        raise AssertionError("unreachable")

    def fail(self, method: str, path: str, reply: Reply) -> None:
        detail = reply.body.get("detail") if isinstance(reply.body, dict) else str(reply.body)
        raise _ParticipantFailed(f"{method} {path}: {reply.status}: {str(detail)[:300]}")

    def error(self, message: str) -> None:
        self.rec.errors.append(message)
        if len(self.rec.errors) >= MAX_ERRORS_PER_PARTICIPANT:
            raise _ParticipantFailed("too many errors; this participant stops")
