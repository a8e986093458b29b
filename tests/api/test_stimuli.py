"""Stimulus kinds in the API: image, audio and live items, and how /clips serves media."""

from __future__ import annotations

import hashlib
import io
import json
import wave
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from factories import Researcher, app_client, make_settings, start_participant

N = 12


def _wav(seconds: float, freq: float) -> bytes:
    rate = 8000
    t = np.arange(int(rate * seconds)) / rate
    samples = (np.sin(2 * np.pi * freq * t) * 12000).astype("<i2")
    buffer = io.BytesIO()
    with wave.open(buffer, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(samples.tobytes())
    return buffer.getvalue()


def write_stimulus_domain(folder: Path, name: str, kind: str, *, extension: str = "") -> None:
    """A small domain of ``kind`` items written in the domain-file format by hand."""
    from preflab.domains import Domain, uniform_ball, write_domain_file

    features = uniform_ball(N, 3, np.random.default_rng(1))
    meta: dict[str, Any] = {
        "name": name, "dim": 3, "n_items": N, "variants": [], "synthetic": False,
        "has_clips": kind != "live", "description": f"{kind} test domain",
        "stimulus_kind": kind,
    }  # fmt: skip
    parameters = None
    if kind == "live":
        meta["live_renderer"] = "pylips-face"
        meta["live"] = {"parameter_names": ["eye_size", "iris_size"], "options": {"bg": "#fff"}}
        parameters = np.column_stack([np.linspace(50, 300, N), np.linspace(20, 200, N)])
    else:
        media = folder / f"{name}.files"
        media.mkdir()
        digest = hashlib.sha256()
        for i in range(N):
            data = _wav(0.2, 200 + 20 * i) if kind == "audio" else bytes([i]) * (100 + i)
            (media / f"{i}.{extension}").write_bytes(data)
            digest.update(data)
        meta["media"] = {
            "directory": media.name, "file_pattern": f"{{id}}.{extension}",
            "extension": extension, "count": N, "sha256": digest.hexdigest(),
        }  # fmt: skip
    write_domain_file(
        Domain(name=name, features=features, metadata=meta, source="", parameters=parameters),
        folder / f"{name}.npz",
    )


PROTOCOL = """\
name: stimuli
title: Stimuli
consent: {{title: C, text: C.}}
instructions: {{title: I, text: I.}}
optimizer: {{k: 3, n_particles: 300}}
trials: {{min_iterations: 1, max_iterations: 3}}
blocks:
  - {{name: b, title: B, domain: {domain}, algorithms: [random], variants: [any-task]}}
"""


@pytest.fixture
def stimuli_client(tmp_path: Path, sqlite_database_url: str):
    domains = tmp_path / "domains"
    domains.mkdir()
    write_stimulus_domain(domains, "toy-images", "image", extension="png")
    write_stimulus_domain(domains, "toy-voices", "audio", extension="wav")
    write_stimulus_domain(domains, "toy-faces", "live")
    settings = make_settings(sqlite_database_url, tmp_path)  # no clip renderer at all
    with app_client(settings) as client:
        yield client, domains


def _participant(client: Any, domain: str) -> Any:
    researcher = Researcher(client)
    study = researcher.create_study(PROTOCOL.format(domain=domain))
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    p.consent()
    p.instructions_done()
    return p


@pytest.mark.parametrize(
    ("domain", "extension", "mime"),
    [("toy-images", "png", "image/png"), ("toy-voices", "wav", "audio/wav")],
)
def test_media_items_get_signed_links_served_with_their_type(
    stimuli_client, domain: str, extension: str, mime: str
) -> None:
    client, folder = stimuli_client
    p = _participant(client, domain)
    for c in p.doc["query"]["candidates"]:
        s = c["stimulus"]
        assert s["kind"] == ("image" if extension == "png" else "audio")
        assert s["mime_type"] == mime and s["renderer"] is None and s["parameters"] is None
        assert s["url"].startswith(f"/clips/{domain}/any-task/{c['trajectory_id']}.{extension}?p=")
        assert c["clip_url"] is None  # clip_url stays the video link only
        reply = client.get(s["url"])
        assert reply.status_code == 200, reply.text
        assert reply.headers["content-type"].startswith(mime)
        expected = (folder / f"{domain}.files" / f"{c['trajectory_id']}.{extension}").read_bytes()
        assert reply.content == expected
        assert "last-modified" not in reply.headers
    # Range requests (audio players seek with them).
    url = p.doc["query"]["candidates"][0]["stimulus"]["url"]
    part = client.get(url, headers={"Range": "bytes=10-19"})
    assert part.status_code == 206 and len(part.content) == 10
    # The signature covers the extension: the same link with another one is refused.
    other = "mp4" if extension != "mp4" else "png"
    path, _, query = url.partition("?")
    assert client.get(f"{path.rsplit('.', 1)[0]}.{other}?{query}").status_code == 403
    assert client.get(path).status_code == 403  # unsigned
    p.favorite(1)
    assert p.doc["favorite"]["stimulus"]["url"].startswith(f"/clips/{domain}/any-task/")
    p.rank()
    best = p.view_predicted_best()
    assert best["stimulus"]["mime_type"] == mime
    assert client.get(best["stimulus"]["url"]).status_code == 200


def test_live_items_carry_their_renderer_and_parameters(stimuli_client) -> None:
    client, _ = stimuli_client
    p = _participant(client, "toy-faces")
    for c in p.doc["query"]["candidates"]:
        s = c["stimulus"]
        i = c["trajectory_id"]
        assert s["kind"] == "live" and s["url"] is None and s["mime_type"] is None
        assert s["renderer"] == "pylips-face"
        assert s["parameters"] == pytest.approx([50 + 250 * i / (N - 1), 20 + 180 * i / (N - 1)])
        assert s["parameter_names"] == ["eye_size", "iris_size"]
        assert s["renderer_options"] == {"bg": "#fff"}
        assert c["clip_url"] is None
    p.favorite(0)
    assert p.doc["favorite"]["stimulus"]["renderer"] == "pylips-face"
    p.rank()
    best = p.view_predicted_best()
    assert best["stimulus"]["parameters"] is not None


def test_synthetic_items_have_no_stimulus_and_the_listing_says_each_kind(stimuli_client) -> None:
    client, _ = stimuli_client
    researcher = Researcher(client)
    listed = {d["name"]: d for d in researcher.get("/api/v1/domains").json()}
    assert listed["toy-images"]["stimulus_kind"] == "image"
    assert listed["toy-voices"]["stimulus_kind"] == "audio"
    assert listed["toy-faces"]["stimulus_kind"] == "live"
    assert listed["toy-faces"]["live_renderer"] == "pylips-face"
    assert listed["synthetic-d4"]["stimulus_kind"] is None
    assert all(d["inspector_url"] is None for d in listed.values())  # none is a MuJoCo scene
    p = _participant(client, "synthetic-d4")
    assert all(c["stimulus"] is None for c in p.doc["query"]["candidates"])


def test_a_media_domain_missing_files_stops_the_server_naming_them(
    tmp_path: Path, sqlite_database_url: str
) -> None:
    from preflab.domains import DomainRegistry
    from preflab.errors import DomainError

    write_stimulus_domain(tmp_path, "toy-images", "image", extension="png")
    (tmp_path / "toy-images.files" / "3.png").unlink()
    with pytest.raises(DomainError, match=r"1 media file\(s\) missing .*3\.png"):
        DomainRegistry(tmp_path)
    meta_path = tmp_path / "toy-images.npz"
    assert json.loads(str(np.load(meta_path)["metadata"][()]))["media"]["count"] == N
