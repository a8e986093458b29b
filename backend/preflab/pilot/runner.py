"""Driving simulated participants through a study over HTTP.

:func:`run_pilot` creates (or finds again) N simulated participants through the
researcher API and walks each through the whole protocol with the participant
API, at most C at a time, as the person of :mod:`preflab.pilot.persona` would.
Everything the server acknowledged is recorded per participant, so a caller
can check the study's export (and the server's state after a crash) against
what the server said it stored.

Participants are labelled ``pilot-s<seed>-<n>``: running the same pilot again
(same seed) finds the same participants and carries unfinished ones on, and
each keeps the same hidden reward vectors.
"""

from __future__ import annotations

import asyncio
import csv
import dataclasses
import io
import random
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from preflab.pilot.http import Http, LatencyLog, PilotError, Reply, Stopped
from preflab.pilot.persona import FinishPolicy, Noise, Persona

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


# Participants created per researcher request (the API accepts up to 1000).
CREATE_CHUNK = 200
# A participant whose requests keep failing stops after this many errors.
MAX_ERRORS_PER_PARTICIPANT = 5

# The participant app's batch of plays and viewing records (frontend/src/lib/retry.ts,
# EventBatch): sent when this many are held, or this long after the first.
EVENT_BATCH_SIZE = 16
EVENT_BATCH_DELAY_S = 10.0


@dataclass(frozen=True)
class PilotConfig:
    url: str
    study_id: int
    researcher_token: str
    participants: int
    concurrency: int = 10
    noise: Noise = "deterministic"
    rationality: float = 10.0
    seed: int = 0
    finish: FinishPolicy = "satisfied"
    satisfaction: float = 0.98
    think_ms: float = 0.0
    # Seconds a person watches each clip, between the player's "play" and "ended"
    # records (0: at once); with think_ms this sets the pace of a ranking.
    watch_s: float = 0.0
    # People start spread evenly over this many seconds instead of all at once, as
    # they arrive in a running study (0: everyone at the start).
    arrival_s: float = 0.0
    retry_for: float = 0.0
    timeout: float = 120.0
    fetch_clips: bool = False  # download each clip before "watching" it, as a browser does
    # Send plays and the player's viewing records in batches, as the participant app does
    # (held up to EVENT_BATCH_DELAY_S, EVENT_BATCH_SIZE at most, and always before a step
    # moves on); False sends each event alone, as the app did before batches.
    batch_events: bool = True
    # Arrive as a panel's people do, through the public-link path (the enrol endpoint with
    # an external id per person), each when their walk starts, instead of pre-made links.
    public_link: bool = False
    abandon: float = 0.0  # share of people who stop at a random point of their session
    fail_checks: float = 0.0  # share of careless people (comprehension, attention checks)
    # Pilot the study itself (its simulated participants join the real ones'); by default
    # a copy of the study is made from its protocol and piloted, leaving it untouched.
    into_study: bool = False
    copied_from: int | None = None  # set by the run: the study the piloted copy came from

    def __post_init__(self) -> None:
        if self.participants < 1:
            raise PilotError(f"--participants must be at least 1, got {self.participants}")
        if self.concurrency < 1:
            raise PilotError(f"--concurrency must be at least 1, got {self.concurrency}")
        if self.think_ms < 0 or self.retry_for < 0 or self.timeout <= 0:
            raise PilotError("think time and retry time must be >= 0, the timeout > 0")
        if self.watch_s < 0 or self.arrival_s < 0:
            raise PilotError("watching and arrival times must be >= 0")
        if not self.rationality > 0:
            raise PilotError(f"--rationality must be positive, got {self.rationality}")
        if not 0 < self.satisfaction <= 1:
            raise PilotError(f"--satisfaction must be in (0, 1], got {self.satisfaction}")
        for name in ("abandon", "fail_checks"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise PilotError(f"--{name.replace('_', '-')} must be in [0, 1]")

    def label(self, number: int) -> str:
        return f"pilot-s{self.seed}-{number + 1:04d}"


@dataclass
class AckedRanking:
    """A ranking the server answered with 200: it must be stored exactly once."""

    client_event_id: str
    query_id: str
    trial_id: str
    iteration: int
    ranking: list[str]


@dataclass
class ParticipantRecord:
    id: int
    label: str
    token: str
    number: int
    condition_key: str
    acked: list[AckedRanking] = field(default_factory=list)
    last_doc: dict[str, Any] | None = None  # the latest session document the server sent
    # A state-changing request sent but not answered when the run stopped:
    # (path, body); the server may or may not have applied it.
    in_flight: tuple[str, dict[str, Any] | None] | None = None
    errors: list[str] = field(default_factory=list)
    resynced: int = 0  # 409 answers after a retried request (the first attempt had landed)
    finished_trials: int = 0
    favorites: int = 0
    predicted_best_views: int = 0
    plays: int = 0
    abandoned: bool = False  # stopped on purpose (the persona abandons)
    turned_away: bool = False  # the public link had no place for them

    @property
    def done(self) -> bool:
        return self.last_doc is not None and self.last_doc["step"] == "done"


@dataclass
class PilotResult:
    config: PilotConfig
    study: dict[str, Any]
    domains: dict[str, np.ndarray]
    participants: list[ParticipantRecord]
    latencies: LatencyLog
    wall_s: float
    stopped: bool

    @property
    def errors(self) -> list[str]:
        return [f"{p.label}: {e}" for p in self.participants for e in p.errors]

    @property
    def n_acked(self) -> int:
        return sum(len(p.acked) for p in self.participants)


class _ParticipantFailed(Exception):
    pass


class _Abandoned(Exception):
    """The simulated person walks away (on purpose: the persona abandons)."""


def _unenrolled(cfg: PilotConfig) -> list[ParticipantRecord]:
    """The people of a public-link pilot, before each arrives and is enrolled."""
    return [
        ParticipantRecord(id=0, label=cfg.label(n), token="", number=n, condition_key="")
        for n in range(cfg.participants)
    ]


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


class PilotRun:
    """One pilot run; :meth:`run` blocks, :meth:`stop` (from any thread) ends it early."""

    def __init__(self, config: PilotConfig, *, latencies: LatencyLog | None = None) -> None:
        self.config = config
        self.latencies = latencies or LatencyLog()
        self._stop = threading.Event()
        self.records: list[ParticipantRecord] = []

    def stop(self) -> None:
        self._stop.set()

    @property
    def n_acked(self) -> int:
        return sum(len(p.acked) for p in self.records)

    def run(self) -> PilotResult:
        """Run in an event loop of its own thread, so callers may already have a loop running."""
        outcome: list[PilotResult | BaseException] = []

        def main() -> None:
            try:
                outcome.append(asyncio.run(self._main()))
            except BaseException as exc:  # handed back to the caller's thread
                outcome.append(exc)

        thread = threading.Thread(target=main, name="preflab-pilot")
        thread.start()
        thread.join()
        (result,) = outcome
        if isinstance(result, BaseException):
            raise result
        return result

    # ---------------------------------------------------------------- set-up

    async def _main(self) -> PilotResult:
        cfg = self.config
        http = Http(
            cfg.url,
            concurrency=cfg.concurrency,
            timeout=cfg.timeout,
            retry_for=cfg.retry_for,
            stop=self._stop,
            latencies=self.latencies,
        )
        started = time.perf_counter()
        try:
            if not cfg.into_study and cfg.copied_from is None:
                cfg = self.config = await self._copy_study(http)
            study = await self._researcher(http, "GET", f"/api/v1/studies/{cfg.study_id}")
            domains = {}
            for name in sorted({b["domain"] for b in study["blocks"]}):
                d = await self._researcher(http, "GET", f"/api/v1/domains/{name}")
                domains[name] = np.asarray(d["features"], dtype=np.float64)
            protocol = (
                await self._researcher(http, "GET", f"/api/v1/studies/{cfg.study_id}/protocol")
            )["protocol"]
            self.records = _unenrolled(cfg) if cfg.public_link else await self._participants(http)
            gate = asyncio.Semaphore(cfg.concurrency)

            spacing = cfg.arrival_s / len(self.records) if self.records else 0.0

            async def one(rec: ParticipantRecord) -> None:
                if spacing:
                    await asyncio.sleep(rec.number * spacing)
                async with gate:
                    if cfg.public_link and not await self._enrol(http, rec):
                        return
                    await self._drive(http, rec, domains, protocol)

            await asyncio.gather(*(one(rec) for rec in self.records))
        finally:
            await http.close()
        return PilotResult(
            config=self.config,
            study=study,
            domains=domains,
            participants=self.records,
            latencies=self.latencies,
            wall_s=time.perf_counter() - started,
            stopped=self._stop.is_set(),
        )

    async def _researcher(
        self, http: Http, method: str, path: str, json: Any = None, *, expect: int = 200
    ) -> Any:
        headers = {"Authorization": f"Bearer {self.config.researcher_token}"}
        reply = await http.request(method, path, headers=headers, json=json)
        if reply.status == 401:
            raise PilotError("the researcher token was rejected (401); pass a valid --token")
        if reply.status != expect:
            detail = reply.body.get("detail") if isinstance(reply.body, dict) else reply.body
            raise PilotError(f"{method} {path} answered {reply.status}: {detail}")
        return reply.body

    async def _copy_study(self, http: Http) -> PilotConfig:
        """A new study from the piloted study's protocol (its file as stored), to pilot."""
        cfg = self.config
        original = await self._researcher(http, "GET", f"/api/v1/studies/{cfg.study_id}")
        protocol = await self._researcher(http, "GET", f"/api/v1/studies/{cfg.study_id}/protocol")
        copy = await self._researcher(
            http,
            "POST",
            "/api/v1/studies",
            {"protocol": protocol["yaml"], "name": f"{original['name']} (pilot copy)"[:200]},
            expect=201,
        )
        return dataclasses.replace(cfg, study_id=int(copy["id"]), copied_from=cfg.study_id)

    async def _enrol(self, http: Http, rec: ParticipantRecord) -> bool:
        """Enrol ``rec`` through the public-link path; False when there was no place."""
        cfg = self.config
        headers = {"Authorization": f"Bearer {cfg.researcher_token}"}
        body = {
            "external_id": rec.label,
            "parameters": {"STUDY_ID": f"pilot-s{cfg.seed}", "SESSION_ID": f"{rec.label}-1"},
            "simulated": True,
        }
        reply = await http.request(
            "POST", f"/api/v1/studies/{cfg.study_id}/enrol", headers=headers, json=body
        )
        if reply.status == 409 and isinstance(reply.body, dict):
            rec.turned_away = True
            return False
        if reply.status != 201:
            detail = reply.body.get("detail") if isinstance(reply.body, dict) else reply.body
            rec.errors.append(f"POST enrol: {reply.status}: {detail}")
            return False
        rec.id, rec.token = int(reply.body["participant_id"]), reply.body["token"]
        return True

    async def _participants(self, http: Http) -> list[ParticipantRecord]:
        cfg = self.config
        records: list[ParticipantRecord] = []
        for start in range(0, cfg.participants, CREATE_CHUNK):
            numbers = range(start, min(start + CREATE_CHUNK, cfg.participants))
            created = await self._researcher(
                http,
                "POST",
                f"/api/v1/studies/{cfg.study_id}/participants",
                {"labels": [cfg.label(n) for n in numbers], "simulated": True},
                expect=201,
            )
            for n, p in zip(numbers, created, strict=True):
                records.append(
                    ParticipantRecord(
                        id=int(p["id"]),
                        label=p["label"],
                        token=p["token"],
                        number=n,
                        condition_key=p["condition_key"],
                    )
                )
        return records

    # ---------------------------------------------------------------- one person

    async def _drive(
        self,
        http: Http,
        rec: ParticipantRecord,
        domains: dict[str, np.ndarray],
        protocol: dict[str, Any],
    ) -> None:
        cfg = self.config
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
        person = _Person(self, http, rec, persona, domains, pace, protocol, stop_after)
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


def run_pilot(config: PilotConfig) -> PilotResult:
    """Run a pilot to the end (see :class:`PilotRun` to stop one early)."""
    return PilotRun(config).run()


def export_rows(url: str, token: str, study_id: int, table: str) -> list[dict[str, str]]:
    """One export table of the study as CSV rows (researcher API)."""
    import httpx

    r = httpx.get(
        f"{url.rstrip('/')}/api/v1/studies/{study_id}/export/{table}.csv",
        headers={"Authorization": f"Bearer {token}"},
        timeout=300,
    )
    if r.status_code != 200:
        raise PilotError(f"export of {table} answered {r.status_code}: {r.text[:300]}")
    return list(csv.DictReader(io.StringIO(r.text)))
