"""Clips (URLs, prefetch, range requests) and the pages of the built front end."""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import threading
from concurrent.futures import Future
from pathlib import Path

import httpx
import numpy as np
import pytest
from factories import (
    REPO,
    Researcher,
    app_client,
    make_settings,
    serve_in_thread,
    start_participant,
)

CLIP_BYTES = 10_000


class FileClips:
    """A clip provider serving prepared files (the server only needs its three methods)."""

    def __init__(self, folder: Path, n_items: int, variants: tuple[str, ...]) -> None:
        self.folder = folder
        self.n_items = n_items
        self.variants = variants
        self.prefetched: list[tuple[str, str, list[int]]] = []
        self.prerendered: list[tuple[str, str, list[int]]] = []
        self.priorities: list[int] = []
        self.rendered: list[tuple[int, int]] = []  # (trajectory id, priority) asked to render
        self.closed = False

    def clip_path(self, domain: str, variant: str, trajectory_id: int) -> Path:
        if domain != "toy-clips" or variant not in self.variants or not 0 <= trajectory_id < 40:
            raise KeyError((domain, variant, trajectory_id))
        if trajectory_id == 39:
            raise KeyError("not renderable")  # the provider's own refusal must be a 404 too
        path = self.folder / f"{domain}-{variant}-{trajectory_id}.mp4"
        if not path.exists():
            rng = np.random.default_rng(trajectory_id)
            path.write_bytes(rng.integers(0, 256, CLIP_BYTES, dtype=np.uint8).tobytes())
        return path

    def render_clip(self, domain: str, variant: str, trajectory_id: int, *, priority: int):
        self.rendered.append((trajectory_id, priority))
        return self.clip_path(domain, variant, trajectory_id), None

    def prefetch(self, domain: str, variant: str, trajectory_ids, *, priority: int) -> None:
        # A query just shown (1): ahead of anything but awaited clips; the next trial's first
        # query forecast from a ranking screen (2) after the current trial's queries.
        assert priority in (1, 2)
        self.prefetched.append((domain, variant, list(trajectory_ids)))
        self.priorities.append(priority)

    def prerender(self, domain: str, variant: str, trajectory_ids) -> int:
        self.prerendered.append((domain, variant, list(trajectory_ids)))
        return len(self.prerendered[-1][2])

    def close(self) -> None:
        self.closed = True


def write_toy_domain(folder: Path) -> None:
    from preflab.domains import Domain, uniform_ball, write_domain_file

    features = uniform_ball(40, 3, np.random.default_rng(0))
    meta = {
        "name": "toy-clips",
        "dim": 3,
        "n_items": 40,
        "variants": ["red", "blue"],
        "synthetic": True,
        "has_clips": True,
        "robot": None,
        "description": "Synthetic: 40 points with prepared clips (tests).",
        "duration_s": 1.0,
        "frame_rate": 10,
        "joint_names": None,
        "seed": 0,
        "representation": {"kind": "synthetic-uniform-ball", "reconstruction_error": None},
    }
    write_domain_file(
        Domain(name="toy-clips", features=features, metadata=meta, source="test"),
        folder / "toy-clips.npz",
    )


TOY_PROTOCOL = """\
name: toy
title: Toy
consent: {title: C, text: C.}
instructions: {title: I, text: I.}
optimizer: {k: 3, n_particles: 500}
trials: {min_iterations: 1, max_iterations: 3}
blocks:
  - {name: b, title: B, domain: toy-clips, algorithms: [cmaes-ig, random], variants: [red, blue]}
"""


@pytest.fixture
def clips_client(tmp_path: Path, sqlite_database_url: str):
    (tmp_path / "domains").mkdir()
    write_toy_domain(tmp_path / "domains")
    provider = FileClips(tmp_path, 40, ("red", "blue"))
    settings = make_settings(sqlite_database_url, tmp_path)
    with app_client(settings, clip_provider=provider) as client:
        yield client, provider
    assert provider.closed  # the app closes its clip service on shutdown


def test_clip_urls_and_prefetch_follow_the_queries(clips_client) -> None:
    client, provider = clips_client
    ctx = client.app.state.context
    researcher = Researcher(client)
    study = researcher.create_study(TOY_PROTOCOL)
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    assert p.doc["prefetch_urls"] == []  # the forecast has only just started
    p.consent()
    # The first query's clips are queued while the participant reads the instructions,
    # and the browser is given their links to fetch ahead.
    ctx.background_done()
    assert len(provider.prefetched) == 1 and provider.priorities == [1]
    ahead = p.session()["prefetch_urls"]
    assert len(ahead) == 3
    # Fetched ahead, a clip renders behind those someone waits for; on the screen, first.
    # (The toy protocol sets no seed, so each run's study draws its own and shows other
    # items: the clip tried is any but 39, which the toy provider refuses.)
    ids = [int(url.split("?")[0].rsplit("/", 1)[1].split(".")[0]) for url in ahead]
    first, url = next((i, u) for i, u in zip(ids, ahead, strict=True) if i != 39)
    assert client.get(url + "&ahead=true").status_code == 200
    assert client.get(url).status_code == 200
    assert provider.rendered[-2:] == [(first, 1), (first, 0)]
    p.instructions_done()
    variant = p.doc["trial"]["variant"]
    for c in p.doc["query"]["candidates"]:
        assert c["clip_url"].startswith(f"/clips/toy-clips/{variant}/{c['trajectory_id']}.mp4?p=")
    assert [c["clip_url"] for c in p.doc["query"]["candidates"]] == ahead
    shown = [c["trajectory_id"] for c in p.doc["query"]["candidates"]]
    # Forecast before the trial started, then queued again (a no-op for a real service) by it.
    assert provider.prefetched[:2] == [("toy-clips", variant, shown)] * 2
    # With one ranking this trial may end: the next trial's first clips are queued behind.
    ctx.background_done()
    assert provider.priorities == [1, 1, 2]
    p.favorite(0)
    assert p.doc["favorite"]["clip_url"].startswith(f"/clips/toy-clips/{variant}/")
    nxt = p.session()["prefetch_urls"]
    assert len(nxt) == 3 and nxt != ahead
    p.rank()
    shown = [c["trajectory_id"] for c in p.doc["query"]["candidates"]]
    assert provider.prefetched[-1] == ("toy-clips", variant, shown)
    assert provider.priorities == [1, 1, 2, 1]
    best = p.view_predicted_best()
    assert best["clip_url"].startswith(f"/clips/toy-clips/{variant}/{best['trajectory_id']}.mp4?")


def test_a_new_study_prerenders_its_clips_from_the_centre_out(clips_client) -> None:
    client, provider = clips_client
    ctx = client.app.state.context
    ctx.background_done()
    assert provider.prerendered == []  # no study yet
    Researcher(client).create_study(TOY_PROTOCOL)
    ctx.background_done()
    features = ctx.domains.get("toy-clips").features
    order = [int(i) for i in np.argsort(np.linalg.norm(features, axis=1), kind="stable")]
    assert provider.prerendered == [("toy-clips", "red", order), ("toy-clips", "blue", order)]
    assert np.linalg.norm(features[order[0]]) <= np.linalg.norm(features[order[-1]])


def test_the_next_trials_first_clips_are_queued_during_its_questionnaire(clips_client) -> None:
    client, provider = clips_client
    researcher = Researcher(client)
    study = researcher.create_study(
        TOY_PROTOCOL.replace(
            "min_iterations: 1, max_iterations: 3", "min_iterations: 1, max_iterations: 1"
        )
        + "questionnaire: {title: Q, prompt: P, scale: {min: 0, max: 4}, "
        "items: [{id: q1, construct: EOU, text: Easy.}]}\n"
    )
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    p.consent()
    p.instructions_done()
    p.rank()  # the trial's only ranking: on to its questionnaire
    assert p.doc["step"] == "questionnaire"
    client.app.state.context.background_done()
    forecast = provider.prefetched[-1]
    assert provider.priorities[-1] == 1  # from the questionnaire on, a live render
    p.answer_questionnaire()
    assert p.doc["step"] == "ranking" and p.doc["trial"]["index"] == 1
    shown = [c["trajectory_id"] for c in p.doc["query"]["candidates"]]
    assert forecast == ("toy-clips", p.doc["trial"]["variant"], shown)


class SlowClips(FileClips):
    """Renders that finish only when the test says so (or fail, for id 13)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.renders: dict[int, Future] = {}
        self.lock = threading.Lock()

    def render_clip(self, domain: str, variant: str, trajectory_id: int, *, priority: int):
        path = self.folder / f"{domain}-{variant}-{trajectory_id}.mp4"
        with self.lock:
            future = self.renders.setdefault(trajectory_id, Future())
        return path, None if future.done() and future.exception() is None else future

    def finish(self, trajectory_id: int) -> None:
        self.clip_path("toy-clips", "red", trajectory_id)  # writes the file
        self.renders[trajectory_id].set_result({})


def test_clips_still_rendering_wait_off_thread_then_answer_503_retry_after(
    tmp_path: Path, sqlite_database_url: str
) -> None:
    # More clip requests waiting for renders than the server has worker threads
    # (40): the participant API must still answer, and each waiting request
    # ends in a 503 with Retry-After once clip_wait_s has passed.
    (tmp_path / "domains").mkdir()
    write_toy_domain(tmp_path / "domains")
    provider = SlowClips(tmp_path, 40, ("red", "blue"))
    settings = make_settings(sqlite_database_url, tmp_path, clip_wait_s=3.0)
    with serve_in_thread(settings, clip_provider=provider) as base:
        researcher = Researcher(httpx.Client(base_url=base, timeout=30))
        study = researcher.create_study(TOY_PROTOCOL)
        (created,) = researcher.add_participants(study["id"], count=1)
        headers = {"X-Participant-Token": created["token"]}
        auth = researcher.headers

        async def flood() -> tuple[list[httpx.Response], httpx.Response]:
            limits = httpx.Limits(max_connections=100)
            async with httpx.AsyncClient(base_url=base, timeout=30, limits=limits) as client:
                waiting = [
                    asyncio.create_task(
                        client.get(f"/clips/toy-clips/red/{i % 30}.mp4", headers=auth)
                    )
                    for i in range(60)
                ]
                await asyncio.sleep(0.5)  # every clip request is now waiting
                session = await client.get("/api/v1/session", headers=headers, timeout=2.5)
                return await asyncio.gather(*waiting), session

        clip_answers, session = asyncio.run(flood())
        assert session.status_code == 200 and session.json()["step"] == "consent"
        assert {r.status_code for r in clip_answers} == {503}
        body = clip_answers[0].json()
        assert body["code"] == "clip_not_ready" and body["retry_after"] == 2
        assert "still rendering" in body["detail"]
        assert clip_answers[0].headers["retry-after"] == "2"

        # A render that finishes while a request waits: that request gets the clip.
        async def finish_while_waiting() -> httpx.Response:
            async with httpx.AsyncClient(base_url=base, timeout=30) as client:
                request = asyncio.create_task(
                    client.get("/clips/toy-clips/red/7.mp4", headers=auth)
                )
                await asyncio.sleep(0.3)
                provider.finish(7)
                return await request

        done = asyncio.run(finish_while_waiting())
        assert done.status_code == 200
        assert done.content == provider.clip_path("toy-clips", "red", 7).read_bytes()

        # A render that fails: 500 naming the clip, not a hang.
        provider.renders[13].set_exception(RuntimeError("GL context lost"))
        failed = httpx.get(f"{base}/clips/toy-clips/red/13.mp4", headers=auth, timeout=10)
        assert failed.status_code == 500 and failed.json()["code"] == "clip_failed"
        assert "toy-clips/red/13" in failed.json()["detail"]


def test_clips_are_served_with_ranges_and_a_private_cache_life(clips_client) -> None:
    client, provider = clips_client
    auth = Researcher(client).headers
    whole = client.get("/clips/toy-clips/red/5.mp4", headers=auth)
    assert whole.status_code == 200
    data = provider.clip_path("toy-clips", "red", 5).read_bytes()
    assert whole.content == data and whole.headers["content-type"] == "video/mp4"
    assert whole.headers["accept-ranges"] == "bytes"
    assert whole.headers["cache-control"].startswith("private, max-age=")
    for header, start, end in [
        ("bytes=100-199", 100, 199),
        ("bytes=9990-", 9990, 9999),
        ("bytes=-50", 9950, 9999),
        ("bytes=0-0", 0, 0),
    ]:
        part = client.get("/clips/toy-clips/red/5.mp4", headers={**auth, "Range": header})
        assert part.status_code == 206, header
        assert part.headers["content-range"] == f"bytes {start}-{end}/{CLIP_BYTES}"
        assert part.content == data[start : end + 1]
    assert (
        client.get(
            "/clips/toy-clips/red/5.mp4", headers={**auth, "Range": "bytes=20000-"}
        ).status_code
        == 416
    )


@pytest.mark.parametrize(
    "path",
    [
        "/clips/toy-clips/red/40.mp4",  # beyond the domain
        "/clips/toy-clips/green/1.mp4",  # no such variant
        "/clips/nowhere/red/1.mp4",  # no such domain
        "/clips/synthetic-d6/red/1.mp4",  # a domain without clips
        "/clips/toy-clips/red/39.mp4",  # the provider refuses (KeyError)
        "/clips/toy-clips/red/abc.mp4",
    ],
)
def test_unknown_clips_are_404_to_a_researcher(clips_client, path: str) -> None:
    client, _ = clips_client
    auth = Researcher(client).headers
    assert client.get(path, headers=auth).status_code in (404, 422)
    if not path.endswith("abc.mp4"):
        answer = client.get(path, headers=auth)
        assert answer.status_code == 404
        assert "synthetic-d4" not in answer.text  # no list of the server's domains


def test_without_a_clip_service_clip_urls_are_null(tmp_path: Path, sqlite_database_url) -> None:
    (tmp_path / "domains").mkdir()
    write_toy_domain(tmp_path / "domains")
    with app_client(make_settings(sqlite_database_url, tmp_path)) as client:
        researcher = Researcher(client)
        study = researcher.create_study(TOY_PROTOCOL)
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(client, created["token"])
        p.consent()
        p.instructions_done()
        assert {c["clip_url"] for c in p.doc["query"]["candidates"]} == {None}
        p.rank()
        assert p.view_predicted_best()["clip_url"] is None
        auth = researcher.headers
        assert client.get("/clips/toy-clips/red/1.mp4", headers=auth).status_code == 404
        assert client.get("/api/v1/health").json()["clips"] == "off"


@pytest.mark.slow
def test_real_clip_service_renders_a_robot_clip(tmp_path: Path) -> None:
    """The robots package's ClipService behind the server, on a small real JACO domain.

    Runs in a fresh interpreter, which must not have imported MuJoCo when done
    (rendering happens in the clip service's worker processes).
    """
    pytest.importorskip("preflab_robots.clips")
    from preflab_robots.build import build_domain  # MuJoCo runs here, in the test process

    build_domain("jaco-handover", seed=3, out_dir=tmp_path / "domains", n=12)
    script = f"""
import json, sys
from pathlib import Path
sys.path.insert(0, {str(REPO / "tests")!r})
from factories import Researcher, app_client, make_settings, start_participant
work = Path({str(tmp_path)!r})
protocol = '''
name: jaco
title: Jaco
consent: {{title: C, text: C.}}
instructions: {{title: I, text: I.}}
optimizer: {{k: 3, n_particles: 500}}
trials: {{min_iterations: 1, max_iterations: 2}}
blocks:
  - {{name: b, title: B, domain: jaco-handover, algorithms: [cmaes-ig], variants: [marker]}}
'''
settings = make_settings("sqlite:///" + str(work / "db.sqlite"), work, clips_enabled=True,
                         clip_jobs=1)
with app_client(settings) as client:
    r = Researcher(client)
    study = r.create_study(protocol)
    (created,) = r.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    p.consent(); p.instructions_done()
    url = p.doc["query"]["candidates"][0]["clip_url"]
    whole = client.get(url)
    part = client.get(url, headers={{"Range": "bytes=0-99"}})
    out = {{"url": url, "status": whole.status_code, "type": whole.headers["content-type"],
           "size": len(whole.content), "box": whole.content[4:8].decode("latin-1"),
           "part": part.status_code, "part_len": len(part.content),
           "mujoco": "mujoco" in sys.modules}}
print(json.dumps(out))
"""
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    result = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=REPO,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert out["url"].startswith("/clips/jaco-handover/marker/")
    assert out["status"] == 200 and out["type"] == "video/mp4"
    assert out["box"] == "ftyp" and out["size"] > 1000
    assert out["part"] == 206 and out["part_len"] == 100
    assert out["mujoco"] is False


def test_pages_say_when_the_front_end_is_not_built(tmp_path: Path, sqlite_database_url) -> None:
    with app_client(make_settings(sqlite_database_url, tmp_path)) as client:
        for path in ["/p/some-token", "/admin", "/admin/studies/3"]:
            r = client.get(path)
            assert r.status_code == 503
            assert "front end has not been built" in r.text and "make serve" in r.text
        assert client.get("/assets/index.js").status_code == 404
        assert client.get("/", follow_redirects=False).headers["location"] == "/admin"


def test_pages_serve_the_built_front_end(tmp_path: Path, sqlite_database_url) -> None:
    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text("<!doctype html><div id=app></div>")
    (dist / "assets" / "index-abc123.js").write_text("console.log(1)")
    (dist / "favicon.svg").write_text("<svg/>")
    with app_client(make_settings(sqlite_database_url, tmp_path)) as client:
        for path in ["/p/tok", "/p/tok/anything", "/admin", "/admin/studies/1/participants/2"]:
            r = client.get(path)
            assert r.status_code == 200 and r.text == "<!doctype html><div id=app></div>"
            assert r.headers["cache-control"] == "no-cache"
        asset = client.get("/assets/index-abc123.js")
        assert asset.status_code == 200 and asset.text == "console.log(1)"
        assert "immutable" in asset.headers["cache-control"]
        assert client.get("/assets/missing.js").status_code == 404
        assert client.get("/favicon.svg").text == "<svg/>"
        assert client.get("/index.html").status_code == 404
        assert client.get("/.env").status_code == 404
        # API routes are not shadowed by the pages.
        assert client.get("/api/v1/health").status_code == 200
        assert client.get("/api/v1/studies").status_code == 401


# ------------------------------------------------------- who may have a clip


def _participant_at_ranking(client) -> tuple[Researcher, object, int]:
    researcher = Researcher(client)
    study = researcher.create_study(TOY_PROTOCOL)
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    p.consent()
    p.instructions_done()
    return researcher, p, study["id"]


def test_anonymous_clip_requests_are_refused_alike_and_start_no_render(clips_client) -> None:
    client, provider = clips_client
    _, p, _ = _participant_at_ranking(client)
    (shown, *_) = [c for c in p.doc["query"]["candidates"] if c["trajectory_id"] != 39]
    signed = client.get(shown["clip_url"])
    assert signed.status_code == 200  # rendered now
    provider.rendered.clear()
    path = shown["clip_url"].partition("?")[0]
    answers = [
        client.get(url)
        for url in [
            path,  # a clip that is rendered
            "/clips/toy-clips/red/17.mp4",  # one that is not (yet)
            "/clips/toy-clips/red/39.mp4",  # one the provider cannot render
            "/clips/nowhere/red/1.mp4",  # no such domain
            "/clips/synthetic-d4/red/1.mp4",  # a domain without clips
            f"{path}?p=x&exp=1&sig=y",  # a made-up signature
        ]
    ]
    assert {a.status_code for a in answers} == {403}
    assert len({a.text for a in answers}) == 1, [a.text for a in answers]
    assert answers[0].json()["code"] == "clip_link_invalid"
    assert "toy-clips" not in answers[0].text and "synthetic" not in answers[0].text
    assert provider.rendered == []  # nothing anonymous started a render


def test_a_signed_link_serves_its_clip_only_and_only_for_its_time(clips_client) -> None:
    from urllib.parse import parse_qs, urlsplit

    from preflab.services.clips import signed_clip_url

    client, provider = clips_client
    researcher, p, study_id = _participant_at_ranking(client)
    (other,) = researcher.add_participants(study_id, count=1)
    first, second = [c for c in p.doc["query"]["candidates"] if c["trajectory_id"] != 39][:2]
    answer = client.get(first["clip_url"])
    assert answer.status_code == 200
    assert provider.rendered[-1] == (first["trajectory_id"], 0)  # awaited: first in the queue
    assert "last-modified" not in answer.headers  # says nothing about when it was rendered
    assert answer.headers["etag"].strip('"') and answer.headers["cache-control"].startswith(
        "private"
    )
    url = urlsplit(first["clip_url"])
    query = {k: v[0] for k, v in parse_qs(url.query).items()}
    other_path = second["clip_url"].partition("?")[0]
    refused = [
        f"{other_path}?{url.query}",  # the signature of another clip
        f"{url.path}?p={query['p']}&exp={int(query['exp']) + 1}&sig={query['sig']}",
        f"{url.path}?p={query['p']}&exp={query['exp']}&sig={query['sig'][::-1]}",
    ]
    theirs = urlsplit(
        signed_clip_url("toy-clips", "red", 0, token=other["token"], now=0, ttl_s=3600)
    )
    their_key = parse_qs(theirs.query)["p"][0]
    refused.append(f"{url.path}?p={their_key}&exp={query['exp']}&sig={query['sig']}")
    for link in refused:
        assert client.get(link).status_code == 403, link
    variant = p.doc["trial"]["variant"]
    expired = signed_clip_url(
        "toy-clips", variant, first["trajectory_id"], token=p.token, now=1_000_000, ttl_s=3600
    )
    answer = client.get(expired)
    assert answer.status_code == 403 and answer.json()["code"] == "clip_link_expired"


def test_links_are_stable_within_their_window_and_work_for_favorites_and_predicted_best(
    clips_client,
) -> None:
    client, provider = clips_client
    _, p, _ = _participant_at_ranking(client)
    urls = [c["clip_url"] for c in p.doc["query"]["candidates"]]
    assert [c["clip_url"] for c in p.session()["query"]["candidates"]] == urls
    p.favorite(1)
    assert p.doc["favorite"]["clip_url"] == urls[1]
    p.rank()
    best = p.view_predicted_best()
    renderable = best["trajectory_id"] != 39  # the toy provider refuses 39
    assert client.get(best["clip_url"]).status_code == (200 if renderable else 404)
    assert provider.rendered[-1] == (best["trajectory_id"], 0)


def test_a_researcher_may_have_any_clip_behind_participants(clips_client) -> None:
    client, provider = clips_client
    auth = Researcher(client).headers
    assert client.get("/clips/toy-clips/blue/8.mp4", headers=auth).status_code == 200
    assert provider.rendered[-1] == (8, 2)  # after every clip a participant waits for
    wrong = {"Authorization": "Bearer not-a-researcher-token"}
    assert client.get("/clips/toy-clips/blue/8.mp4", headers=wrong).status_code == 401


def test_a_clip_failure_report_stores_the_clip_without_its_signature(clips_client) -> None:
    client, _ = clips_client
    researcher, p, study_id = _participant_at_ranking(client)
    link = p.doc["query"]["candidates"][0]["clip_url"]
    body = {"client_event_id": "e1", "kind": "clip_error", "message": "HTTP 500", "clip_url": link}
    assert p.post("/api/v1/session/client-events", body).status_code == 201
    assert p.post("/api/v1/session/client-events", body).status_code == 201  # a resend
    (row,) = researcher.export_rows(study_id, "client_events")
    assert row["clip_url"] == link.partition("?")[0]


def test_pylips_face_code_is_served_from_the_installed_package(clips_client) -> None:
    import importlib.util

    client, _ = clips_client
    spec = importlib.util.find_spec("pylips")
    assert spec is not None and spec.submodule_search_locations
    package = Path(next(iter(spec.submodule_search_locations)))
    r = client.get("/vendor/pylips/canvasFace.js")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/javascript")
    assert r.content == (package / "face" / "static" / "js" / "canvasFace.js").read_bytes()
    assert "function draw_face" in r.text
    licence = client.get("/vendor/pylips/LICENSE")
    assert licence.status_code == 200 and "MIT License" in licence.text
    # Only the named files: nothing else of the package, nothing outside it.
    for name in ("facecontrol.js", "..%2F__init__.py", "FacePresets.py"):
        assert client.get(f"/vendor/pylips/{name}").status_code == 404


class RenderedOnlySome(FileClips):
    """Clips 0-4 are in the cache already; any other would need a render (never finished)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        for i in range(5):
            super().clip_path("toy-clips", "red", i)  # writes the file

    def cached_clip(self, domain: str, variant: str, trajectory_id: int) -> Path | None:
        path = self.folder / f"{domain}-{variant}-{trajectory_id}.mp4"
        if domain != "toy-clips" or variant not in self.variants:
            raise KeyError((domain, variant, trajectory_id))
        return path if path.is_file() else None

    def render_clip(self, domain: str, variant: str, trajectory_id: int, *, priority: int):
        self.rendered.append((trajectory_id, priority))
        return self.folder / f"{domain}-{variant}-{trajectory_id}.mp4", Future()


def test_an_unwritable_clip_cache_is_reported_and_clips_it_lacks_are_503(
    tmp_path: Path, fresh_database_url: str, caplog: pytest.LogCaptureFixture
) -> None:
    """The cache folder is a path below a regular file, so making it (or anything in it)
    fails with ENOTDIR, which holds for root too (the tests run as root, and root ignores
    permission bits; that is also why the server probes by writing a file)."""
    (tmp_path / "domains").mkdir()
    write_toy_domain(tmp_path / "domains")
    (tmp_path / "a-file").write_text("not a folder")
    cache = tmp_path / "a-file" / "clips"
    provider = RenderedOnlySome(tmp_path, 40, ("red", "blue"))
    settings = make_settings(fresh_database_url, tmp_path, clip_cache_dir=cache)
    with (
        caplog.at_level("WARNING", logger="preflab"),
        app_client(settings, clip_provider=provider) as client,
    ):
        warned = [r.getMessage() for r in caplog.records if "clip cache" in r.getMessage()]
        assert len(warned) == 1, warned
        assert str(cache) in warned[0] and "Not a directory" in warned[0]
        assert client.get("/api/v1/health").json()["clips"] == "degraded"

        auth = Researcher(client).headers
        cached = client.get("/clips/toy-clips/red/3.mp4", headers=auth)
        assert cached.status_code == 200
        assert cached.content == (tmp_path / "toy-clips-red-3.mp4").read_bytes()
        for _ in range(2):  # the same clear answer every time, not a render that fails
            missing = client.get("/clips/toy-clips/red/7.mp4", headers=auth)
            assert missing.status_code == 503, missing.text
            assert missing.json()["code"] == "clip_cache_unwritable"
            assert "clip cache" in missing.json()["detail"]
            assert "retry-after" not in missing.headers  # asking again will not help
        assert client.get("/clips/toy-clips/red/40.mp4", headers=auth).status_code == 404

        # A study still runs (its clips' links are handed out), but nothing is queued
        # to render into a cache that cannot take it.
        researcher = Researcher(client)
        study = researcher.create_study(TOY_PROTOCOL)
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(client, created["token"])
        p.consent()
        p.instructions_done()
        client.app.state.context.background_done()
        assert all(c["clip_url"] for c in p.doc["query"]["candidates"])
        assert provider.prefetched == [] and provider.prerendered == []
        assert provider.rendered == []
    assert provider.closed


def test_health_says_whether_clips_are_served(clips_client) -> None:
    client, _ = clips_client
    assert client.get("/api/v1/health").json()["clips"] == "ok"
