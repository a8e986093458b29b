"""The paper's study on the real robot domains: registered, shown with clips.

Small builds of both robot domains (the same code path as the full build) go
into the server's domain folder; the server registers them on start, a
participant of ``dennler2025-handover-gesture`` is shown candidates whose
clips are rendered by the robots' clip service and served with ranges.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest
from factories import Researcher, app_client, make_settings, sqlite_url, start_participant

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def robot_domains(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from preflab_robots.build import build_domain

    folder = tmp_path_factory.mktemp("robot-domains")
    build_domain("jaco-handover", seed=3, out_dir=folder, n=24)
    build_domain("blossom-gesture", seed=3, out_dir=folder, n=40)
    return folder


def test_the_papers_study_runs_on_the_robot_domains_with_clips(
    robot_domains: Path, tmp_path: Path
) -> None:
    settings = make_settings(
        sqlite_url(tmp_path / "preflab.db"),
        tmp_path,
        domains_dir=robot_domains,
        clips_enabled=True,
        clip_cache_dir=tmp_path / "clips",
    )
    with app_client(settings) as client:
        researcher = Researcher(client)
        listed = {d["name"] for d in researcher.get("/api/v1/domains").json()}
        assert {"jaco-handover", "blossom-gesture"} <= listed

        study = researcher.create_study("dennler2025-handover-gesture")
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(client, created["token"])
        p.consent()
        doc = p.instructions_done()
        assert doc["step"] == "ranking"
        trial = doc["trial"]
        assert trial["domain"] in {"jaco-handover", "blossom-gesture"}
        candidates = doc["query"]["candidates"]
        assert len(candidates) == 3
        for c in candidates:
            assert c["clip_url"] is not None
            match = re.fullmatch(
                r"/clips/([\w-]+)/(\w+)/(\d+)\.mp4\?p=[\w-]{43}&exp=\d+&sig=[\w-]{22}",
                c["clip_url"],
            )
            assert match is not None, c["clip_url"]
            assert match.group(1) == trial["domain"]
            assert match.group(2) == trial["variant"]
            assert int(match.group(3)) == c["trajectory_id"]

        # A clip still rendering answers 503 with Retry-After (as a busy machine may have
        # it); the participant's browser asks again, and so does this test.
        deadline = time.monotonic() + 180
        while True:
            clip = client.get(candidates[0]["clip_url"], headers={"Range": "bytes=0-1023"})
            if clip.status_code != 503 or time.monotonic() > deadline:
                break
            assert "retry-after" in clip.headers
            time.sleep(min(float(clip.headers["retry-after"]), 5.0))
        assert clip.status_code == 206
        assert clip.headers["content-type"] == "video/mp4"
        assert len(clip.content) == 1024
        assert clip.content[4:8] == b"ftyp"  # an MP4 file, not an error page

        p.rank()
        assert p.doc["trial"]["iteration"] == trial["iteration"] + 1

        # The export traces every item shown back to its behaviour.
        import csv
        import io
        import json
        import zipfile

        r = researcher.get(f"/api/v1/studies/{study['id']}/export.zip")
        with zipfile.ZipFile(io.BytesIO(r.content)) as zf:
            name = next(n for n in zf.namelist() if n.endswith(f"items-{trial['domain']}.csv"))
            items = list(csv.DictReader(io.StringIO(zf.read(name).decode())))
        shown = {c["trajectory_id"] for c in candidates}
        by_id = {int(i["trajectory_id"]): i for i in items}
        for t in shown:
            row = by_id[t]
            assert row["shown"] == "true"
            assert json.loads(row["parameters"])  # the generator's named parameters
            states = json.loads(row["trajectory"])
            assert len(states) == 50 and len(states[0]) in (4, 6)  # Blossom motors / JACO joints
        unshown = next(i for i in items if i["shown"] == "false")
        assert unshown["trajectory"] == "" and json.loads(unshown["features"])


def test_the_demo_is_a_robot_study_whose_first_clips_render_during_consent(
    robot_domains: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from preflab.cli.serve import DEMO_ROBOTS_NAME, ensure_demo

    settings = make_settings(
        sqlite_url(tmp_path / "preflab.db"),
        tmp_path,
        domains_dir=robot_domains,
        clips_enabled=True,
        clip_cache_dir=tmp_path / "clips",
    )
    with app_client(settings) as client:
        ctx = client.app.state.context
        ensure_demo(ctx, "http://127.0.0.1:8000")
        out = capsys.readouterr().out
        assert "Created demo study 1 (robot-demo with clips)" in out
        (study,) = Researcher(client).get("/api/v1/studies").json()
        assert study["name"] == DEMO_ROBOTS_NAME
        token = re.search(r"demo-1: \S+/p/(\S+)", out).group(1)
        p = start_participant(client, token)
        assert p.doc["step"] == "consent"
        # The first query's clips render while the participant is on the consent page.
        ctx.background_done()
        assert ctx.clips.stats.renders_submitted == 3
        p.consent()
        doc = p.instructions_done()
        assert doc["trial"]["domain"] in {"jaco-handover", "blossom-gesture"}
        # They were the trial's first query: its start asked for nothing new.
        assert ctx.clips.stats.renders_submitted == 3
        paths = [
            ctx.clips._job(doc["trial"]["domain"], doc["trial"]["variant"], c["trajectory_id"])[0]
            for c in doc["query"]["candidates"]
        ]
        deadline = time.monotonic() + 180
        while not all(path.is_file() for path in paths) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert all(path.is_file() for path in paths)
        # Behind them, the study's clips pre-render at idle priority.
        assert ctx.clips.stats.prerenders_started >= 1
