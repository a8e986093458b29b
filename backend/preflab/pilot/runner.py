"""Driving simulated participants through a study over HTTP.

:func:`run_pilot` creates (or finds again) N simulated participants through the
researcher API and walks each through the whole protocol with the participant
API (:mod:`preflab.pilot.walk`), at most C at a time and spread over the arrival
time, as the person of :mod:`preflab.pilot.persona` would, in an event loop of
its own thread. Everything the server acknowledged is recorded per participant
(:mod:`preflab.pilot.records`), so a caller can check the study's export (with
:func:`export_rows`; and the server's state after a crash) against what the
server said it stored.

Participants are labelled ``pilot-s<seed>-<n>``: running the same pilot again
(same seed) finds the same participants and carries unfinished ones on, and
each keeps the same hidden reward vectors.
"""

from __future__ import annotations

import asyncio
import csv
import dataclasses
import io
import threading
import time
from typing import Any

import numpy as np

from preflab.pilot.http import Http, LatencyLog, PilotError
from preflab.pilot.records import ParticipantRecord, PilotConfig, PilotResult
from preflab.pilot.walk import drive

# Participants created per researcher request (the API accepts up to 1000).
CREATE_CHUNK = 200


def _unenrolled(cfg: PilotConfig) -> list[ParticipantRecord]:
    """The people of a public-link pilot, before each arrives and is enrolled."""
    return [
        ParticipantRecord(id=0, label=cfg.label(n), token="", number=n, condition_key="")
        for n in range(cfg.participants)
    ]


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
                    await drive(self, http, rec, domains, protocol)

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
