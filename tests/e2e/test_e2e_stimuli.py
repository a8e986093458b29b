"""Every stimulus kind in one study: image, audio, video and live candidates, ranked in a browser.

Four small domains are generated here (PNG images, WAV recordings, ffmpeg test
videos, and live robot faces drawn by PyLips' own canvas code from their
parameters) and one protocol runs a trial on each, with every candidate to be
watched to the end before Submit. The participant plays each candidate (the
audio trial by keyboard only), ranks, submits, then on the next query makes a
favorite, plays it and views the predicted best, for every kind. The export
then holds a viewing record that ended for every candidate shown.
"""

from __future__ import annotations

import csv
import hashlib
import io
import subprocess
import wave
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from e2e_env import Server, screenshot, serve
from e2e_helpers import (
    STEP_TIMEOUT_MS,
    consent_and_instructions_by_mouse,
    current_query,
    finish_trial_by_keyboard,
    finish_trial_by_mouse,
    rank_by_keyboard,
    rank_by_mouse,
    tab_to,
    wait_new_query,
    wait_step,
)
from playwright.sync_api import Frame, Page, expect

pytestmark = pytest.mark.e2e

N = 6  # items per domain
KINDS = ("image", "audio", "video", "live")
FACE_PARAMETERS = ["eye_size", "iris_size", "eye_separation", "mouth_width"]


def _png(i: int) -> bytes:
    from PIL import Image

    image = Image.new("RGB", (64, 48), (40 * i % 256, 200 - 30 * i, 90))
    out = io.BytesIO()
    image.save(out, format="PNG")
    return out.getvalue()


def _wav(i: int) -> bytes:
    rate = 8000
    t = np.arange(int(rate * 0.6)) / rate
    samples = (np.sin(2 * np.pi * (220 + 40 * i) * t) * 9000).astype("<i2")
    out = io.BytesIO()
    with wave.open(out, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(samples.tobytes())
    return out.getvalue()


def _mp4(i: int, folder: Path) -> bytes:
    import imageio_ffmpeg

    out = folder / f"tmp-{i}.mp4"
    subprocess.run(
        [
            imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-y",
            "-f", "lavfi", "-i", f"testsrc=size=160x90:rate=10:duration=0.8,hue=h={40 * i}",
            "-c:v", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart", "-an", str(out),
        ],
        check=True,
    )  # fmt: skip
    data = out.read_bytes()
    out.unlink()
    return data


def _write_domain(folder: Path, kind: str) -> None:
    """A small domain of ``kind`` items in the domain-file format (media beside it)."""
    from preflab.domains import Domain, uniform_ball, write_domain_file

    name = f"e2e-{kind}"
    meta: dict[str, Any] = {
        "name": name, "dim": 3, "n_items": N, "variants": [], "synthetic": False,
        "has_clips": kind != "live", "description": f"{kind} items (end-to-end test)",
        "stimulus_kind": kind,
    }  # fmt: skip
    parameters = None
    if kind == "live":
        from preflab_robots.rq2.face import appearance_bounds, default_face

        bounds = appearance_bounds()
        lo = np.array([bounds[n][0] for n in FACE_PARAMETERS])
        hi = np.array([bounds[n][1] for n in FACE_PARAMETERS])
        parameters = lo + np.linspace(0.1, 0.9, N)[:, None] * (hi - lo)
        meta["live_renderer"] = "pylips-face"
        meta["live"] = {
            "parameter_names": FACE_PARAMETERS,
            "options": {"fixed_parameters": default_face()},
        }
    else:
        extension = {"image": "png", "audio": "wav", "video": "mp4"}[kind]
        media = folder / f"{name}.files"
        media.mkdir()
        digest = hashlib.sha256()
        for i in range(N):
            if kind == "image":
                data = _png(i)
            elif kind == "audio":
                data = _wav(i)
            else:
                data = _mp4(i, folder)
            (media / f"{i}.{extension}").write_bytes(data)
            digest.update(data)
        meta["media"] = {
            "directory": media.name, "file_pattern": f"{{id}}.{extension}",
            "extension": extension, "count": N, "sha256": digest.hexdigest(),
        }  # fmt: skip
    features = uniform_ball(N, 3, np.random.default_rng(len(kind)))
    write_domain_file(
        Domain(name=name, features=features, metadata=meta, source="", parameters=parameters),
        folder / f"{name}.npz",
    )


PROTOCOL = """\
name: every-stimulus
title: Every stimulus kind
consent: {title: Consent, text: A test of every stimulus kind.}
instructions: {title: What to do, text: Play every candidate and rank them.}
optimizer: {k: 3, n_particles: 500}
trials: {min_iterations: 1, max_iterations: 2}
viewing: {require_full_view: true}
blocks:
""" + "".join(
    f"  - {{name: {kind}, title: {kind.capitalize()} block, domain: e2e-{kind}, "
    f"algorithms: [cmaes-ig], variants: [rate]}}\n"
    for kind in KINDS
)


@pytest.fixture(scope="module")
def stimuli_server(
    tmp_path_factory: pytest.TempPathFactory, frontend_dist: Path
) -> Iterator[Server]:
    domains = tmp_path_factory.mktemp("stimulus-domains")
    for kind in KINDS:
        _write_domain(domains, kind)
    root = tmp_path_factory.mktemp("stimulus-server")
    with serve(
        root, frontend_dist=frontend_dist, domains_dir=domains, log_name="server-stimuli.log"
    ) as running:
        yield running


def _box(page: Page, cid: str):  # type: ignore[no-untyped-def]
    return page.locator(f'[data-testid="candidate"][data-candidate-id="{cid}"]')


def _by_label(page: Page, ids: list[str]) -> list[str]:
    return sorted(ids, key=lambda c: _box(page, c).locator(".box-label").inner_text())


def _face_frame(page: Page) -> Frame:
    for frame in page.frames:
        if frame.url.endswith("/pylips-face.html"):
            return frame
    raise AssertionError(f"no PyLips face frame among {[f.url for f in page.frames]}")


def _expect_shown(page: Page, kind: str, what: str, trajectory_id: int | None = None) -> None:
    """The viewer shows an item of ``kind`` as ``what`` (candidate, favorite, predicted_best)."""
    viewer = page.get_by_test_id("viewer")
    expect(viewer).to_have_attribute("data-kind", what, timeout=STEP_TIMEOUT_MS)
    expect(viewer).to_have_attribute("data-stimulus", kind)
    if trajectory_id is not None:
        expect(viewer).to_have_attribute("data-trajectory-id", str(trajectory_id))
    if kind == "image":
        expect(viewer).to_have_attribute("data-shown", "true")
        assert viewer.locator("img").evaluate("i => i.complete && i.naturalWidth") == 64
    elif kind in ("audio", "video"):
        media = viewer.locator(kind) if kind == "audio" else viewer
        # It plays: it has advanced (or already ended) since it was chosen.
        page.wait_for_function(
            "m => m.currentTime > 0 || m.ended", arg=media.element_handle(), timeout=10_000
        )
        assert media.evaluate("m => m.duration") == pytest.approx(
            0.6 if kind == "audio" else 0.8, abs=0.1
        )
        assert media.evaluate("m => m.muted") is (kind == "video")
    else:
        expect(viewer.locator(".live-face")).to_have_attribute("data-ready", "true")
        frame = _face_frame(page)
        tid = int(viewer.get_attribute("data-trajectory-id") or "-1")
        drawn = frame.evaluate(f"() => {FACE_PARAMETERS}.map(n => params[n])")
        lo_hi = _face_bounds()
        expected = [lo + (0.1 + 0.8 * tid / (N - 1)) * (hi - lo) for lo, hi in lo_hi]
        assert drawn == pytest.approx(expected, rel=1e-9)
        # PyLips drew it: the left eye's white is where its parameters put it. The face is
        # painted on an animation frame after it is ready, so the pixel is waited for.
        left_eye = """() => {
                const c = document.querySelector('canvas');
                const x = c.width / 2 - params.eye_separation / 2;
                const y = c.height / 2 - params.eye_height;
                return Array.from(c.getContext('2d').getImageData(x - params.iris_size / 2 - 4,
                    y, 1, 1).data);
            }"""
        background = [0xD7, 0xE4, 0xF5]
        frame.wait_for_function(
            f"() => ({left_eye})().slice(0, 3).join() !== {background!r}.join()", timeout=10_000
        )
        assert frame.evaluate(left_eye)[:3] != background  # not the background


def _face_bounds() -> list[tuple[float, float]]:
    from preflab_robots.rq2.face import appearance_bounds

    bounds = appearance_bounds()
    return [bounds[n] for n in FACE_PARAMETERS]


def _watch_all(page: Page, kind: str, ids: list[str], *, keyboard: bool) -> None:
    """Play (or show) every candidate until each is watched to the end; Submit waits till then."""
    for n, cid in enumerate(_by_label(page, ids)):
        box = _box(page, cid)
        expect(box).to_have_attribute("data-rankable", "true", timeout=STEP_TIMEOUT_MS)
        if keyboard:
            tab_to(page, f'[data-box-main="{cid}"]')
            page.keyboard.press("Space" if n % 2 == 0 else "Enter")
        else:
            box.locator(".box-main").click()
        tid = int(box.get_attribute("data-trajectory-id") or "-1")
        _expect_shown(page, kind, "candidate", tid)
        expect(box.get_by_test_id("clip-watched")).to_be_visible(timeout=STEP_TIMEOUT_MS)
        if kind == "audio":
            progress = page.get_by_test_id("audio-progress")
            expect(progress).to_have_js_property("value", 1)
        if n < len(ids) - 1:
            # Until every candidate is watched, Submit says which ones are missing.
            assert "to submit" in page.get_by_test_id("submit-hint").inner_text().lower()


def _favorite_and_predicted_best(page: Page, kind: str, *, keyboard: bool) -> None:
    _, ids = current_query(page)
    first = _by_label(page, ids)[0]
    tid = int(_box(page, first).get_attribute("data-trajectory-id") or "-1")
    tab_to(page, f'[data-box-main="{first}"]')
    page.keyboard.press("f")
    expect(page.get_by_test_id("favorite-item")).to_have_attribute("data-trajectory-id", str(tid))
    if keyboard:
        tab_to(page, '[data-testid="play-favorite"]')
        page.keyboard.press("Enter")
    else:
        page.get_by_test_id("play-favorite").click()
    _expect_shown(page, kind, "favorite", tid)
    if keyboard:
        tab_to(page, '[data-testid="predicted-best"]')
        page.keyboard.press("Enter")
    else:
        page.get_by_test_id("predicted-best").click()
    _expect_shown(page, kind, "predicted_best")


def test_image_audio_video_and_live_candidates_in_one_study(
    stimuli_server: Server, page: Page
) -> None:
    with stimuli_server.admin() as admin:
        r = admin.post("/api/v1/studies", json={"protocol": PROTOCOL})
        assert r.status_code == 201, r.text
        study_id = r.json()["id"]
        r = admin.post(f"/api/v1/studies/{study_id}/participants", json={"count": 1})
        assert r.status_code == 201, r.text
        (participant,) = r.json()

    page.goto(participant["url"])
    consent_and_instructions_by_mouse(page)
    seen: list[str] = []
    watched: dict[str, list[str]] = {}
    for _ in KINDS:
        wait_step(page, "ranking")
        query_id, ids = current_query(page)
        first = _by_label(page, ids)[0]
        _box(page, first).locator(".box-main").click()
        kind = page.get_by_test_id("viewer").get_attribute("data-stimulus") or ""
        assert kind in KINDS and kind not in seen, kind
        seen.append(kind)
        keyboard = kind == "audio"  # the audio trial by keyboard only
        _watch_all(page, kind, ids, keyboard=keyboard)
        # Everything watched: only the ranking is missing.
        expect(page.get_by_test_id("submit-hint")).to_have_text(
            "Fill every rank to submit (0 of 3 filled)."
        )
        screenshot(page, f"stimulus-{kind}")
        order = _by_label(page, ids)
        if keyboard:
            rank_by_keyboard(page, order)
        else:
            rank_by_mouse(page, order)
        watched[query_id] = ids
        wait_step(page, "ranking")
        _favorite_and_predicted_best(page, kind, keyboard=keyboard)
        second, _ = current_query(page)
        if keyboard:
            finish_trial_by_keyboard(page)
        else:
            finish_trial_by_mouse(page)
        wait_new_query(page, second)
    wait_step(page, "done")
    assert sorted(seen) == sorted(KINDS)

    with stimuli_server.admin() as admin:
        r = admin.get(f"/api/v1/studies/{study_id}/export/views.csv")
        assert r.status_code == 200, r.text
    views = list(csv.DictReader(io.StringIO(r.text)))
    ended = {
        (v["query_id"], v["candidate_id"]): float(v["watched_fraction"])
        for v in views
        if v["kind"] == "ended" and v["clip_kind"] == "candidate"
    }
    for qid, ids in watched.items():
        for cid in ids:
            assert ended.get((qid, cid), 0.0) >= 0.9, (qid, cid, ended)
    kinds = {(v["clip_kind"], v["kind"]) for v in views}
    assert {("favorite", "play"), ("predicted_best", "play")} <= kinds
