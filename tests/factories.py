"""Building blocks for tests of the study server (and of anything that needs one).

Databases are real: a SQLite file in a temporary folder, or a temporary
database on the PostgreSQL server at 127.0.0.1 (POSTGRES_PORT), created for the caller
and dropped afterwards. Apps are real (``create_app`` with migrations), driven
through FastAPI's TestClient or served by uvicorn on a free port.

Import from a test module with ``from factories import ...`` (``tests/`` is on
``sys.path`` because ``tests/conftest.py`` lives there).
"""

from __future__ import annotations

import functools
import os
import socket
import tempfile
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[1]
PROTOCOLS_DIR = REPO / "study_protocols"
# Random, as a real one must be outside --dev (services.auth.MIN_TOKEN_BITS).
ADMIN_TOKEN = "tests-9QxV2mK7rTfL3wZs8YbN4cHd6JpE1uGa5oRi0Xk"
# The PostgreSQL server the tests use: the machine's on 5432, or the throwaway one
# that scripts/with-test-postgres starts when none answers there.
POSTGRES_PORT = int(os.environ.get("PREFLAB_TEST_PG_PORT", "5432"))
POSTGRES_SERVER = f"postgresql+psycopg://postgres@127.0.0.1:{POSTGRES_PORT}"
POSTGRES_MAINTENANCE_DB = "test"
POSTGRES_DOWN = (
    f"PostgreSQL is not reachable on 127.0.0.1:{POSTGRES_PORT} (start it with `pg_ctlcluster "
    "--skip-systemctl-redirect $(ls /etc/postgresql) main start`, or run the tests through "
    "`make pytest`, which starts a throwaway server)"
)


# ------------------------------------------------------------------ databases


def sqlite_url(path: Path) -> str:
    return f"sqlite:///{path}"


# A fresh database costs about a second of migrations, and the suite makes dozens: each
# test process migrates one template per backend and copies it (a SQLite backup, a
# PostgreSQL CREATE DATABASE ... TEMPLATE), which takes milliseconds. Tests of the
# migrations themselves ask for an empty database instead.


def _migrations_digest() -> str:
    import hashlib

    digest = hashlib.sha256()
    for path in sorted((REPO / "migrations" / "versions").glob("*.py")):
        digest.update(path.name.encode() + path.read_bytes())
    return digest.hexdigest()[:12]


@functools.cache
def _sqlite_template() -> Path:
    from preflab.db.migrate import upgrade

    path = Path(tempfile.mkdtemp(prefix="preflab-template-")) / "template.db"
    upgrade(sqlite_url(path))
    return path


def migrated_sqlite(path: Path) -> str:
    """The URL of a new SQLite file at ``path`` that holds the migrated schema."""
    import sqlite3

    source, target = sqlite3.connect(_sqlite_template()), sqlite3.connect(path)
    try:
        source.backup(target)
    finally:
        source.close()
        target.close()
    return sqlite_url(path)


def postgres_available() -> bool:
    try:
        import psycopg

        with psycopg.connect(
            f"host=127.0.0.1 port={POSTGRES_PORT} user=postgres dbname={POSTGRES_MAINTENANCE_DB}",
            connect_timeout=3,
        ):
            return True
    except Exception:
        return False


_postgres_state: dict[str, bool] = {}


def require_postgres() -> None:
    """Skip the calling test when PostgreSQL is not reachable, or fail it under ``make test``.

    ``make test`` sets PREFLAB_TEST_REQUIRE_POSTGRES=1 after making sure a server
    runs, so the PostgreSQL half of the suite is never skipped silently there.
    """
    import pytest

    if "up" not in _postgres_state:
        _postgres_state["up"] = postgres_available()
    if _postgres_state["up"]:
        return
    if os.environ.get("PREFLAB_TEST_REQUIRE_POSTGRES") == "1":
        pytest.fail(POSTGRES_DOWN)
    pytest.skip(POSTGRES_DOWN)


_MAINTENANCE_DSN = (
    f"host=127.0.0.1 port={POSTGRES_PORT} user=postgres dbname={POSTGRES_MAINTENANCE_DB}"
)
# Any number: the advisory lock under which one test process builds the template.
_TEMPLATE_LOCK = 0x5052_4546_5445_5354


@functools.cache
def _postgres_template() -> str:
    """The name of a migrated database to copy, built once per set of migrations (by
    whichever test process gets there first) and kept on the server for later runs."""
    import psycopg

    from preflab.db.migrate import upgrade

    name = f"preflab_template_{_migrations_digest()}"
    with psycopg.connect(_MAINTENANCE_DSN, autocommit=True) as conn:
        conn.execute("SELECT pg_advisory_lock(%s)", (_TEMPLATE_LOCK,))
        try:
            found = conn.execute("SELECT 1 FROM pg_database WHERE datname = %s", (name,))
            if found.fetchone() is None:
                building = f"{name}_building"
                conn.execute(f'DROP DATABASE IF EXISTS "{building}" WITH (FORCE)')
                conn.execute(f'CREATE DATABASE "{building}"')
                upgrade(f"{POSTGRES_SERVER}/{building}")
                conn.execute(f'ALTER DATABASE "{building}" RENAME TO "{name}"')
                # Templates of older migrations are of no further use.
                stale = conn.execute(
                    "SELECT datname FROM pg_database WHERE datname LIKE 'preflab_template_%%' "
                    "AND datname <> %s",
                    (name,),
                ).fetchall()
                for (old,) in stale:
                    conn.execute(f'DROP DATABASE IF EXISTS "{old}" WITH (FORCE)')
        finally:
            conn.execute("SELECT pg_advisory_unlock(%s)", (_TEMPLATE_LOCK,))
    return name


@contextmanager
def temporary_postgres_database(
    prefix: str = "preflab_test", *, migrated: bool = True
) -> Iterator[str]:
    """A fresh database on the local PostgreSQL server (holding the migrated schema unless
    ``migrated`` is false), dropped (forcibly) on exit."""
    import psycopg

    name = f"{prefix}_{uuid.uuid4().hex[:12]}"
    template = f' TEMPLATE "{_postgres_template()}"' if migrated else ""
    dsn = _MAINTENANCE_DSN
    with psycopg.connect(dsn, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"{template}')
    try:
        yield f"{POSTGRES_SERVER}/{name}"
    finally:
        with psycopg.connect(dsn, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


# ------------------------------------------------------------------ apps


def make_settings(database_url: str, workdir: Path, **overrides: Any) -> Any:
    """Settings for a test server: everything under ``workdir``, clips off unless asked."""
    from preflab.settings import Settings

    values: dict[str, Any] = {
        "database_url": database_url,
        "admin_token": ADMIN_TOKEN,
        "protocols_dir": PROTOCOLS_DIR,
        "domains_dir": workdir / "domains",
        "frontend_dist": workdir / "dist",
        "clips_enabled": False,
        "clip_cache_dir": workdir / "clips",
        # Tests send many failed authentications on purpose, from one address; the
        # limit itself is tested with its own settings (tests/api/test_hardening.py).
        "auth_failure_limit": 1_000_000,
        # Likewise for enrolments through public links: the limits count per network in the
        # database, which a module's tests share.
        "join_limit": 1_000_000,
        # TestClient's requests name the host "testserver".
        "allowed_hosts": "testserver,127.0.0.1,localhost",
    }
    values.update(overrides)
    return Settings(**values)


@contextmanager
def app_client(settings: Any, **app_kwargs: Any) -> Iterator[Any]:
    """A TestClient on a fresh app; the app (its engine, its clip service) closes on exit."""
    from fastapi.testclient import TestClient

    from preflab.app import create_app

    app = create_app(settings, **app_kwargs)
    with TestClient(app) as client:
        yield client


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def serve_in_thread(settings: Any, **app_kwargs: Any) -> Iterator[str]:
    """The app served on a free port in this process, configured as ``preflab serve``
    configures uvicorn (the same limits and log filter); yields its base URL."""
    import uvicorn

    from preflab.app import create_app
    from preflab.http_server import server_config

    port = free_port()
    config = server_config(
        create_app(settings, **app_kwargs),
        settings,
        host="127.0.0.1",
        port=port,
        log_level="warning",
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.02)
    try:
        yield base
    finally:
        server.should_exit = True
        thread.join(timeout=30)


# ------------------------------------------------------------------ protocols


def protocol_yaml(
    *,
    name: str = "test-protocol",
    blocks: list[dict[str, Any]] | None = None,
    min_iterations: int = 1,
    max_iterations: int = 3,
    n_particles: int = 2000,
    k: int = 3,
    questionnaire: bool = True,
    block_ranking: bool = True,
    method: str = "balanced_latin_square",
    extra: str = "",
) -> str:
    """A small valid protocol as YAML text (one block of cmaes-ig and cmaes on synthetic-d4)."""
    blocks = blocks or [
        {
            "name": "b1",
            "domain": "synthetic-d4",
            "algorithms": ["cmaes-ig", "cmaes"],
            "variants": ["v1", "v2"],
        }
    ]
    lines = [
        f"name: {name}",
        "title: Test protocol",
        "consent: {title: Consent, text: Please agree.}",
        "instructions: {title: Instructions, text: Rank things.}",
        f"optimizer: {{k: {k}, n_particles: {n_particles}, rationality: 10.0}}",
        f"trials: {{min_iterations: {min_iterations}, max_iterations: {max_iterations}}}",
        f"counterbalancing: {{method: {method}}}",
        "blocks:",
    ]
    for b in blocks:
        lines += [
            f"  - name: {b['name']}",
            f"    title: Block {b['name']}",
            f"    domain: {b['domain']}",
            f"    algorithms: [{', '.join(b['algorithms'])}]",
            f"    variants: [{', '.join(b['variants'])}]",
        ]
    if questionnaire:
        lines += [
            "questionnaire:",
            "  scale: {min: 0, max: 8, labels: {0: disagree, 8: agree}}",
            "  items:",
            "    - {id: ba1, construct: BA, text: It adapted.}",
            "    - {id: eou1, construct: EOU, text: It was easy.}",
        ]
    lines.append(f"block_ranking: {{enabled: {str(block_ranking).lower()}}}")
    lines.append("completion: {message: Done., code: TEST-CODE}")
    return "\n".join(lines) + "\n" + extra


# ------------------------------------------------------------------ clients


class Researcher:
    """The researcher API through a TestClient (or any httpx-like client)."""

    def __init__(self, client: Any, token: str = ADMIN_TOKEN) -> None:
        self.client = client
        self.headers = {"Authorization": f"Bearer {token}"}

    def get(self, path: str, **kw: Any) -> Any:
        return self.client.get(path, headers=self.headers, **kw)

    def post(self, path: str, **kw: Any) -> Any:
        return self.client.post(path, headers=self.headers, **kw)

    def create_study(self, protocol: str, name: str | None = None) -> dict[str, Any]:
        r = self.post("/api/v1/studies", json={"protocol": protocol, "name": name})
        assert r.status_code == 201, r.text
        return dict(r.json())

    def add_participants(
        self, study_id: int, count: int | None = None, labels: list[str] | None = None
    ) -> list[dict[str, Any]]:
        body: dict[str, Any] = {}
        if count is not None:
            body["count"] = count
        if labels is not None:
            body["labels"] = labels
        r = self.post(f"/api/v1/studies/{study_id}/participants", json=body)
        assert r.status_code == 201, r.text
        return list(r.json())

    def export_rows(self, study_id: int, table: str) -> list[dict[str, str]]:
        import csv
        import io

        r = self.get(f"/api/v1/studies/{study_id}/export/{table}.csv")
        assert r.status_code == 200, r.text
        return list(csv.DictReader(io.StringIO(r.text)))


@dataclass
class SentRanking:
    query_id: str
    trial_id: str
    iteration: int
    candidates: list[dict[str, Any]]  # as shown: id, trajectory_id, clip_url
    ranking: list[str]
    plays: dict[str, int]
    elapsed_ms: int
    client_event_id: str


@dataclass
class Participant:
    """Drives one participant through the participant API and remembers what it sent."""

    client: Any
    token: str
    doc: dict[str, Any] = field(default_factory=dict)
    rankings: list[SentRanking] = field(default_factory=list)
    favorites: list[tuple[str, str, int]] = field(default_factory=list)  # trial, candidate, traj
    predicted_best: list[tuple[str, int, int]] = field(default_factory=list)  # trial, iter, traj
    plays: list[dict[str, Any]] = field(default_factory=list)
    questionnaires: dict[str, dict[str, int]] = field(default_factory=dict)
    block_rankings: list[list[str]] = field(default_factory=list)
    finished_early: list[str] = field(default_factory=list)

    @property
    def headers(self) -> dict[str, str]:
        return {"X-Participant-Token": self.token}

    def get(self, path: str = "/api/v1/session") -> Any:
        return self.client.get(path, headers=self.headers)

    def post(self, path: str, body: dict[str, Any] | None = None) -> Any:
        return self.client.post(path, json=body if body is not None else {}, headers=self.headers)

    def _ok(self, response: Any) -> dict[str, Any]:
        assert response.status_code == 200, response.text
        self.doc = dict(response.json())
        return self.doc

    def session(self) -> dict[str, Any]:
        return self._ok(self.get())

    def consent(self, agree: bool = True) -> dict[str, Any]:
        return self._ok(self.post("/api/v1/session/consent", {"agree": agree}))

    def instructions_done(self) -> dict[str, Any]:
        return self._ok(self.post("/api/v1/session/instructions/done"))

    def rank(
        self,
        order: list[int] | None = None,
        plays: dict[int, int] | None = None,
        elapsed_ms: int = 1500,
    ) -> dict[str, Any]:
        """Rank the pending query; ``order`` lists display positions, most preferred first."""
        query = self.doc["query"]
        cands = query["candidates"]
        order = order if order is not None else list(range(len(cands)))[::-1]
        ranking = [cands[i]["id"] for i in order]
        play_counts = {cands[i]["id"]: n for i, n in (plays or {}).items()}
        sent = SentRanking(
            query_id=query["id"],
            trial_id=self.doc["trial"]["id"],
            iteration=self.doc["trial"]["iteration"],
            candidates=cands,
            ranking=ranking,
            plays=play_counts,
            elapsed_ms=elapsed_ms,
            client_event_id=str(uuid.uuid4()),
        )
        doc = self._ok(
            self.post(
                "/api/v1/session/rankings",
                {
                    "query_id": sent.query_id,
                    "ranking": ranking,
                    "client_event_id": sent.client_event_id,
                    "plays": play_counts,
                    "elapsed_ms": elapsed_ms,
                },
            )
        )
        self.rankings.append(sent)
        return doc

    def favorite(self, position: int) -> dict[str, Any]:
        cand = self.doc["query"]["candidates"][position]
        before = (self.doc.get("favorite") or {}).get("trajectory_id")
        trial_id = self.doc["trial"]["id"]
        doc = self._ok(self.post("/api/v1/session/favorite", {"candidate_id": cand["id"]}))
        # Choosing the item that is already the favorite (a later query may show it again)
        # changes nothing, and the server logs nothing.
        if cand["trajectory_id"] != before:
            self.favorites.append((trial_id, cand["id"], cand["trajectory_id"]))
        return doc

    def view_predicted_best(self) -> dict[str, Any]:
        r = self.get("/api/v1/session/predicted-best")
        assert r.status_code == 200, r.text
        body = dict(r.json())
        self.predicted_best.append(
            (self.doc["trial"]["id"], self.doc["trial"]["iteration"], body["trajectory_id"])
        )
        return body

    def play(self, **body: Any) -> dict[str, Any]:
        r = self.post("/api/v1/session/plays", body)
        assert r.status_code == 201, r.text
        self.plays.append(
            {
                **body,
                "trial_id": self.doc["trial"]["id"],
                "iteration": self.doc["trial"]["iteration"],
                **r.json(),
            }
        )
        return dict(r.json())

    def finish_trial(self) -> dict[str, Any]:
        trial_id = self.doc["trial"]["id"]
        doc = self._ok(self.post("/api/v1/session/finish-trial"))
        self.finished_early.append(trial_id)
        return doc

    def answer_questionnaire(self, value: int | None = None) -> dict[str, Any]:
        q = self.doc["questionnaire"]
        scale = q["scale"]
        answers = {
            item["id"]: (
                value
                if value is not None
                else scale["min"]
                + (i * 3 + len(self.questionnaires)) % (scale["max"] - scale["min"] + 1)
            )
            for i, item in enumerate(q["items"])
        }
        doc = self._ok(self.post("/api/v1/session/questionnaire", {"answers": answers}))
        self.questionnaires[q["trial_id"]] = answers
        return doc

    def check_device(self, **report: Any) -> dict[str, Any]:
        """Report a device (a capable desktop unless overridden) to the device screen."""
        body = {
            "viewport_width": 1400,
            "viewport_height": 900,
            "pointer": ["mouse"],
            "can_play": True,
            "clip_loaded": True,
            "user_agent": "test",
            **report,
        }
        return self._ok(self.post("/api/v1/session/device-check", body))

    def answer_comprehension(self, answers: dict[str, str]) -> dict[str, Any]:
        return self._ok(self.post("/api/v1/session/comprehension", {"answers": answers}))

    def answer_survey(
        self, answers: dict[str, Any] | None = None, prefer_not_to_say: list[str] | None = None
    ) -> dict[str, Any]:
        """Answer the survey: ``answers`` (and ``prefer_not_to_say``) or else a valid answer
        to every item (its first option, its lowest number, a short text)."""
        if answers is None:
            answers = {}
            for item in self.doc["survey"]["items"]:
                if item["kind"] == "single":
                    answers[item["id"]] = item["options"][0]
                elif item["kind"] == "multiple":
                    answers[item["id"]] = item["options"][:1]
                elif item["kind"] == "number":
                    answers[item["id"]] = item["min"] if item["min"] is not None else 1
                else:
                    answers[item["id"]] = "a short answer"
        body = {"answers": answers, "prefer_not_to_say": prefer_not_to_say or []}
        return self._ok(self.post("/api/v1/session/survey", body))

    def rank_block(self, reverse: bool = False) -> dict[str, Any]:
        ids = [t["id"] for t in self.doc["block_ranking"]["trials"]]
        ranking = ids[::-1] if reverse else ids
        doc = self._ok(self.post("/api/v1/session/block-ranking", {"ranking": ranking}))
        self.block_rankings.append(ranking)
        return doc

    def complete(self, *, finish_early_after: int | None = None, extras: bool = True) -> None:
        """Walk through every remaining step, exercising favorites, views and plays."""
        if self.doc.get("step") is None:
            self.session()
        while self.doc["step"] != "done":
            step = self.doc["step"]
            if step == "device_check":
                self.check_device()
            elif step == "comprehension":
                raise AssertionError("complete() cannot answer a comprehension check")
            elif step == "survey":
                self.answer_survey()
            elif step == "consent":
                self.consent()
            elif step == "instructions":
                self.instructions_done()
            elif step == "ranking":
                trial = self.doc["trial"]
                if extras and trial["iteration"] == 0:
                    self.play(
                        candidate_id=self.doc["query"]["candidates"][0]["id"], kind="candidate"
                    )
                    self.favorite(1)
                    self.play(trajectory_id=self.doc["favorite"]["trajectory_id"], kind="favorite")
                if extras and trial["iteration"] == 1:
                    best = self.view_predicted_best()
                    self.play(trajectory_id=best["trajectory_id"], kind="predicted_best")
                    self.favorite(2)
                if finish_early_after is not None and trial["iteration"] >= max(
                    finish_early_after, trial["min_iterations"]
                ):
                    self.finish_trial()
                    continue
                n = len(self.doc["query"]["candidates"])
                order = [(i + len(self.rankings)) % n for i in range(n)]
                self.rank(order, plays={0: 1 + len(self.rankings) % 3})
            elif step == "questionnaire":
                self.answer_questionnaire()
            elif step == "block_ranking":
                self.rank_block(reverse=len(self.block_rankings) % 2 == 1)
            else:
                raise AssertionError(f"unexpected step {step}")


def age_participant(client: Any, token: str, minutes: float) -> None:
    """Make a participant's arrival and latest action ``minutes`` older, as if they went
    quiet then: an activity timeout tested without waiting for it."""
    from sqlalchemy import text

    ctx = client.app.state.context
    postgres = ctx.db.dialect == "postgresql"
    with ctx.db.write() as s:
        s.execute(
            text(
                "UPDATE participants SET created_at = created_at - make_interval(mins => :m), "
                "last_seen_at = last_seen_at - make_interval(mins => :m) WHERE token = :t"
                if postgres
                else "UPDATE participants SET created_at = datetime(created_at, :d), "
                "last_seen_at = datetime(last_seen_at, :d) WHERE token = :t"
            ),
            {"m": minutes, "t": token} if postgres else {"d": f"-{minutes} minutes", "t": token},
        )


def start_participant(client: Any, token: str) -> Participant:
    p = Participant(client=client, token=token)
    p.session()
    return p


def wait_for_http(url: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if httpx.get(url, timeout=1).status_code < 500:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"{url} did not answer within {timeout} s")


# ------------------------------------------------------------------ export checks


def check_export_matches(
    researcher: Researcher, study_id: int, p: Participant, created: dict[str, Any], *, k: int = 3
) -> None:
    """Every export table, row by row, against what participant ``p`` sent.

    ``created`` is the participant as returned when it was created (id, label,
    condition order). Raises AssertionError naming the first difference.
    """
    from preflab.services.export import TABLE_NAMES

    pid = str(created["id"])
    tables = {
        t: [r for r in researcher.export_rows(study_id, t) if r["participant_id"] == pid]
        for t in TABLE_NAMES
    }

    (row,) = tables["participants"]
    assert row["label"] == created["label"]
    assert row["condition_key"] == created["condition_key"]
    assert row["step"] == "done" and row["consent"] == "agreed"
    assert row["completed_at"] and row["consented_at"] and row["instructions_done_at"]

    planned = [
        (b["name"], t["algorithm"], t["variant"])
        for b in created["condition_order"]["blocks"]
        for t in b["trials"]
    ]
    trials = tables["trials"]
    assert [(t["block_name"], t["algorithm"], t["variant"]) for t in trials] == planned
    by_trial: dict[str, list[SentRanking]] = {}
    for sent in p.rankings:
        by_trial.setdefault(sent.trial_id, []).append(sent)
    last_favorite = {trial: traj for trial, _, traj in p.favorites}
    for position, t in enumerate(trials):
        assert int(t["position"]) == position
        assert t["status"] == "finished", t
        assert int(t["n_rankings"]) == len(by_trial[t["trial_id"]])
        expected_reason = "participant" if t["trial_id"] in p.finished_early else "max_iterations"
        assert t["finish_reason"] == expected_reason
        fav = last_favorite.get(t["trial_id"])
        assert t["favorite_trajectory_id"] == ("" if fav is None else str(fav))
        assert t["trial_label"] == f"Trial {int(t['trial_index']) + 1}"
    algorithm = {t["trial_id"]: t["algorithm"] for t in trials}

    queries = tables["queries"]
    answered = [q for q in queries if q["status"] == "answered"]
    assert len(answered) == k * len(p.rankings)
    closed = [q for q in queries if q["status"] == "closed"]
    assert len(closed) == k * len(p.finished_early)
    assert not [q for q in queries if q["status"] == "pending"]
    rows_by_query: dict[str, list[dict[str, str]]] = {}
    for q in queries:
        rows_by_query.setdefault(q["query_id"], []).append(q)
    for sent in p.rankings:
        rows = sorted(rows_by_query[sent.query_id], key=lambda r: int(r["display_position"]))
        assert [r["candidate_id"] for r in rows] == [c["id"] for c in sent.candidates]
        assert [int(r["trajectory_id"]) for r in rows] == [
            c["trajectory_id"] for c in sent.candidates
        ]
        assert {r["trial_id"] for r in rows} == {sent.trial_id}
        assert {int(r["iteration"]) for r in rows} == {sent.iteration}

    rankings = tables["rankings"]
    assert len(rankings) == k * len(p.rankings)
    by_response: dict[str, list[dict[str, str]]] = {}
    for r in rankings:
        by_response.setdefault(r["query_id"], []).append(r)
    traj = {c["id"]: c["trajectory_id"] for s in p.rankings for c in s.candidates}
    for sent in p.rankings:
        rows = sorted(by_response[sent.query_id], key=lambda r: int(r["rank"]))
        assert [r["candidate_id"] for r in rows] == sent.ranking
        assert [int(r["rank"]) for r in rows] == list(range(1, k + 1))
        assert [int(r["trajectory_id"]) for r in rows] == [traj[c] for c in sent.ranking]
        assert [int(r["plays"]) for r in rows] == [sent.plays.get(c, 0) for c in sent.ranking]
        assert {r["client_event_id"] for r in rows} == {sent.client_event_id}
        assert {int(r["elapsed_ms"]) for r in rows} == {sent.elapsed_ms}
        assert {int(r["iteration"]) for r in rows} == {sent.iteration}
        assert {r["trial_id"] for r in rows} == {sent.trial_id}

    plays = tables["plays"]
    assert len(plays) == len(p.plays)
    for got, sent_play in zip(plays, p.plays, strict=True):
        assert got["kind"] == sent_play["kind"]
        assert got["trial_id"] == sent_play["trial_id"]
        assert int(got["iteration"]) == sent_play["iteration"]
        assert int(got["trajectory_id"]) == sent_play["trajectory_id"]
        if "candidate_id" in sent_play and sent_play["kind"] == "candidate":
            assert got["candidate_id"] == sent_play["candidate_id"]

    favorites = tables["favorites"]
    assert [(f["trial_id"], f["candidate_id"], int(f["trajectory_id"])) for f in favorites] == [
        (t, c, j) for t, c, j in p.favorites
    ]

    views = tables["predicted_best"]
    assert [(v["trial_id"], int(v["iteration"]), int(v["trajectory_id"])) for v in views] == (
        p.predicted_best
    )

    answers = tables["questionnaire"]
    expected = sorted(
        (trial, item, value)
        for trial, items in p.questionnaires.items()
        for item, value in items.items()
    )
    assert sorted((a["trial_id"], a["item_id"], int(a["value"])) for a in answers) == expected
    for a in answers:
        assert a["algorithm"] == algorithm[a["trial_id"]]

    blocks = tables["block_rankings"]
    got_blocks: dict[str, list[dict[str, str]]] = {}
    for b in blocks:
        got_blocks.setdefault(b["block_position"], []).append(b)
    assert len(got_blocks) == len(p.block_rankings)
    for (_, rows), sent_order in zip(sorted(got_blocks.items()), p.block_rankings, strict=True):
        rows.sort(key=lambda r: int(r["rank"]))
        n = len(sent_order)
        assert [r["trial_id"] for r in rows] == sent_order
        assert [int(r["paper_rank"]) for r in rows] == list(range(n - 1, -1, -1))
        assert [r["algorithm"] for r in rows] == [algorithm[t] for t in sent_order]
