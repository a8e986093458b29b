"""``preflab domains import``: a lab's recordings (video, image, audio) and MuJoCo model.

Recordings are generated here: video from ffmpeg's test source, PNG images,
WAV audio. Every error case must leave the domains folder as it was.
"""

from __future__ import annotations

import io
import subprocess
import wave
from pathlib import Path

import numpy as np
import pytest
from factories import Researcher, app_client, make_settings, start_participant

N = 6


def ffmpeg() -> str:
    from preflab_robots.render import ffmpeg_exe

    return ffmpeg_exe()


def make_video(path: Path, i: int) -> None:
    pattern = ("testsrc", "smptebars", "rgbtestsrc")[i % 3]
    subprocess.run(
        [ffmpeg(), "-nostdin", "-v", "error", "-y", "-f", "lavfi",
         "-i", f"{pattern}=size=64x48:rate=10:duration=0.{i + 3}",
         "-pix_fmt", "yuv420p", "-c:v", "libx264", str(path)],
        check=True,
    )  # fmt: skip


def make_png(path: Path, i: int) -> None:
    from PIL import Image

    Image.new("RGB", (16, 16), (40 * i % 256, 80, 200 - 20 * i)).save(path)


def wav_bytes(i: int, seconds: float = 0.25) -> bytes:
    rate = 8000
    t = np.arange(int(rate * seconds)) / rate
    samples = (np.sin(2 * np.pi * (220 + 40 * i) * t) * 10000).astype("<i2")
    buffer = io.BytesIO()
    with wave.open(buffer, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(samples.tobytes())
    return buffer.getvalue()


def make_wav(path: Path, i: int) -> None:
    path.write_bytes(wav_bytes(i))


MAKERS = {"video": (make_video, "mp4"), "image": (make_png, "png"), "audio": (make_wav, "wav")}


def recordings(folder: Path, kind: str, n: int = N, ids: list[str] | None = None) -> Path:
    """``n`` media files named by ``ids`` (default take-0 ...) and 3-D features for them."""
    make, extension = MAKERS[kind]
    media = folder / "media"
    media.mkdir(parents=True)
    ids = ids or [f"take-{i}" for i in range(n)]
    for i, item_id in enumerate(ids):
        make(media / f"{item_id}.{extension}", i)
    rng = np.random.default_rng(3)
    np.save(folder / "features.npy", rng.uniform(-0.5, 0.5, (len(ids), 3)))
    (folder / "ids.txt").write_text("\n".join(ids) + "\n")
    return media


def run(*argv: str) -> tuple[int, str]:
    """``preflab domains import ...`` in this process; exit code and stderr."""
    import contextlib

    from preflab.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["domains", "import", *argv])
    return code, err.getvalue()


def args_for(folder: Path, name: str = "lab-takes", *extra: str) -> list[str]:
    return [
        name, "--features", str(folder / "features.npy"), "--media", str(folder / "media"),
        "--ids", str(folder / "ids.txt"), "--out", str(folder / "domains"), *extra,
    ]  # fmt: skip


@pytest.mark.parametrize("kind", ["video", "image", "audio"])
def test_imported_recordings_become_a_domain_a_study_serves(
    tmp_path: Path, sqlite_database_url: str, kind: str
) -> None:
    media = recordings(tmp_path, kind)
    code, err = run(*args_for(tmp_path))
    assert code == 0, err
    domains = tmp_path / "domains"
    extension = MAKERS[kind][1]
    copied = domains / "lab-takes.files"
    assert sorted(p.name for p in copied.iterdir()) == [f"{i}.{extension}" for i in range(N)]
    # Row i is the file named by the i-th id.
    assert (copied / f"2.{extension}").read_bytes() == (media / f"take-2.{extension}").read_bytes()

    settings = make_settings(sqlite_database_url, tmp_path)
    with app_client(settings) as client:
        researcher = Researcher(client)
        listed = {d["name"]: d for d in researcher.get("/api/v1/domains").json()}
        assert listed["lab-takes"]["stimulus_kind"] == kind
        detail = researcher.get("/api/v1/domains/lab-takes").json()
        assert detail["metadata"]["item_ids"] == [f"take-{i}" for i in range(N)]
        study = researcher.create_study(
            "name: takes\ntitle: T\nconsent: {title: C, text: C.}\n"
            "instructions: {title: I, text: I.}\noptimizer: {k: 3, n_particles: 200}\n"
            "trials: {min_iterations: 1, max_iterations: 2}\nblocks:\n"
            "  - {name: b, title: B, domain: lab-takes, algorithms: [random], variants: [v]}\n"
        )
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(client, created["token"])
        p.consent()
        p.instructions_done()
        for c in p.doc["query"]["candidates"]:
            reply = client.get(c["stimulus"]["url"])
            assert reply.status_code == 200
            assert reply.content == (copied / f"{c['trajectory_id']}.{extension}").read_bytes()
            assert (c["clip_url"] is not None) == (kind == "video")


def _nothing_registered(folder: Path) -> None:
    domains = folder / "domains"
    assert not domains.exists() or list(domains.iterdir()) == []


def _break(kind: str, folder: Path, case: str) -> str:
    """Damage a good set of recordings one way; the fragment the error must hold."""
    media = folder / "media"
    extension = MAKERS[kind][1]
    if case == "missing":
        (media / f"take-3.{extension}").unlink()
        return "missing media for 1 item(s): take-3"
    if case == "extra":
        MAKERS[kind][0](media / f"take-9.{extension}", 9)
        return f"extra media file(s) matching no item id: take-9.{extension}"
    if case == "rows":
        np.save(folder / "features.npy", np.zeros((N + 1, 3)))
        return f"wrong row count: features.npy has {N + 1} rows but there are {N} item ids"
    if case == "unreadable":
        (media / f"take-1.{extension}").write_bytes(b"this is not a media file at all" * 4)
        return f"unreadable {kind} file(s): take-1.{extension}"
    if case == "duplicate":
        ids = [f"take-{i}" for i in range(N)]
        ids[4] = "take-2"
        (folder / "ids.txt").write_text("\n".join(ids) + "\n")
        return "duplicate item ids: take-2"
    raise AssertionError(case)


@pytest.mark.parametrize("kind", ["video", "image", "audio"])
@pytest.mark.parametrize("case", ["missing", "extra", "rows", "unreadable", "duplicate"])
def test_each_bad_input_is_named_and_nothing_is_registered(
    tmp_path: Path, kind: str, case: str
) -> None:
    recordings(tmp_path, kind)
    fragment = _break(kind, tmp_path, case)
    code, err = run(*args_for(tmp_path))
    assert code == 2
    assert "nothing was registered" in err and fragment in err, err
    _nothing_registered(tmp_path)


def test_every_problem_is_listed_at_once(tmp_path: Path) -> None:
    recordings(tmp_path, "image")
    fragments = [_break("image", tmp_path, case) for case in ("missing", "extra", "unreadable")]
    code, err = run(*args_for(tmp_path))
    assert code == 2 and "(3 problems)" in err
    assert all(f in err for f in fragments), err
    _nothing_registered(tmp_path)


def test_a_failed_import_leaves_an_existing_domain_alone(tmp_path: Path) -> None:
    recordings(tmp_path, "image")
    assert run(*args_for(tmp_path))[0] == 0
    before = {p.name: p.read_bytes() for p in (tmp_path / "domains").rglob("*") if p.is_file()}
    code, err = run(*args_for(tmp_path))
    assert code == 2 and "already exists" in err and "--replace" in err
    _break("image", tmp_path, "missing")
    code, err = run(*args_for(tmp_path, "lab-takes", "--replace"))
    assert code == 2 and "missing media" in err
    after = {p.name: p.read_bytes() for p in (tmp_path / "domains").rglob("*") if p.is_file()}
    assert after == before


def test_raw_features_learn_a_representation(tmp_path: Path) -> None:
    from preflab.domains import read_domain_file

    recordings(tmp_path, "audio", n=30)
    rng = np.random.default_rng(0)
    latent = rng.normal(size=(30, 2))
    raw = latent @ rng.normal(size=(2, 40)) + 0.01 * rng.normal(size=(30, 40))
    np.save(tmp_path / "features.npy", raw)
    code, err = run(*args_for(tmp_path))
    assert code == 2 and "need --represent pca|autoencoder --dim D" in err
    code, err = run(*args_for(tmp_path, "lab-takes", "--represent", "pca", "--dim", "2"))
    assert code == 0, err
    domain = read_domain_file(tmp_path / "domains" / "lab-takes.npz")
    assert domain.dim == 2 and domain.metadata["representation"]["kind"] == "pca"
    assert sum(domain.metadata["representation"]["explained_variance_ratio"]) > 0.99
    assert np.linalg.norm(domain.features, axis=1).max() <= 1.0 + 1e-9


def test_csv_and_parquet_features_with_an_item_id_column(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from preflab.domains import read_domain_file

    recordings(tmp_path, "image")
    values = np.load(tmp_path / "features.npy")
    ids = [f"take-{i}" for i in range(N)][::-1]  # rows in another order than the files
    lines = ["item_id,a,b,c"] + [
        f"{i},{','.join(str(v) for v in row)}" for i, row in zip(ids, values, strict=True)
    ]
    (tmp_path / "features.csv").write_text("\n".join(lines) + "\n")
    pq.write_table(
        pa.table({"item_id": ids, **{k: values[:, j] for j, k in enumerate("abc")}}),
        tmp_path / "features.parquet",
    )
    for suffix in ("csv", "parquet"):
        code, err = run(
            f"lab-{suffix}", "--features", str(tmp_path / f"features.{suffix}"),
            "--media", str(tmp_path / "media"), "--out", str(tmp_path / "domains"),
        )  # fmt: skip
        assert code == 0, err
        domain = read_domain_file(tmp_path / "domains" / f"lab-{suffix}.npz")
        assert domain.metadata["item_ids"] == ids
        np.testing.assert_allclose(domain.features, values)
        first = (tmp_path / "domains" / f"lab-{suffix}.files" / "0.png").read_bytes()
        assert first == (tmp_path / "media" / f"{ids[0]}.png").read_bytes()


ARM_XML = """\
<mujoco model="two-link arm">
  <compiler angle="radian"/>
  <worldbody>
    <light pos="0 0 2"/>
    <geom type="plane" size="1 1 0.1" rgba="0.8 0.8 0.8 1"/>
    <camera name="side" pos="0 -1.2 0.4" xyaxes="1 0 0 0 0.3 1"/>
    <body name="upper" pos="0 0 0.1">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-1.5 1.5"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" rgba="0.9 0.4 0.1 1"/>
      <body name="lower" pos="0.3 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" range="-2 2"/>
        <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.025" rgba="0.1 0.4 0.9 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def arm(folder: Path, n: int = 12) -> tuple[Path, Path]:
    model = folder / "arm" / "arm.xml"
    model.parent.mkdir(parents=True)
    model.write_text(ARM_XML)
    rng = np.random.default_rng(5)
    t = np.linspace(0, 1, 20)[None, :, None]
    amplitude = rng.uniform(-1.0, 1.0, (n, 1, 2))
    trajectories = amplitude * np.sin(np.pi * t)  # start and end at rest
    path = folder / "trajectories.npy"
    np.save(path, trajectories)
    return model, path


def test_a_lab_mujoco_model_is_imported_and_rendered_by_prefLabs_renderer(
    tmp_path: Path,
) -> None:
    import os

    from preflab_robots.clips import ClipService
    from preflab_robots.render import RenderSettings

    os.environ.setdefault("MUJOCO_GL", "egl")
    model, trajectories = arm(tmp_path)
    base = [
        "lab-arm", "--trajectories", str(trajectories), "--mjcf", str(model),
        "--duration", "2", "--out", str(tmp_path / "domains"),
    ]  # fmt: skip
    code, err = run(*base, "--joints", "shoulder,wrist")
    assert code == 2 and "no joint 'wrist'" in err and "['shoulder', 'elbow']" in err
    _nothing_registered(tmp_path)
    code, err = run(*base, "--joints", "shoulder,elbow", "--dim", "2")
    assert code == 0, err
    domains = tmp_path / "domains"
    assert (domains / "lab-arm.files" / "model" / "arm.xml").read_text() == ARM_XML
    settings = RenderSettings(width=64, height=48, fps=10)
    with ClipService(cache_dir=tmp_path / "clips", domains_dir=domains, settings=settings) as s:
        first = s.clip_path("lab-arm", "any-task", 0)
        other = s.clip_path("lab-arm", "any-task", 1)
        # No variants: the same clip under every task label, rendered once.
        assert s.clip_path("lab-arm", "another-task", 0) == first
        assert s.stats.renders_finished == 2
    assert first.stat().st_size > 0 and first.read_bytes() != other.read_bytes()
    frames = subprocess.run(
        [ffmpeg(), "-v", "error", "-i", str(first), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
        capture_output=True, check=True,
    ).stdout  # fmt: skip
    assert len(frames) == 20 * 64 * 48 * 3  # 2 s at 10 fps, from the model's own camera

    # The dashboard links it to the 3-D inspector, which shows the imported model.
    from preflab.domains import DomainRegistry
    from preflab_robots import domain as domain_file
    from preflab_robots import inspector

    registry = DomainRegistry(domains)
    assert registry.inspector_of(registry.get("lab-arm")) == "viser"
    loaded = domain_file.read(domains / "lab-arm.npz")
    scene = inspector.scene_domain(loaded, domains).load_scene("")
    assert len(inspector.scene_meshes(scene.model)) >= 3
    assert inspector.layout_view(scene).distance > 0


def test_mujoco_import_checks_joint_ranges_and_the_camera(tmp_path: Path) -> None:
    model, trajectories = arm(tmp_path)
    states = np.load(trajectories)
    states[4, 10, 0] = 3.0  # the shoulder's range is -1.5..1.5
    np.save(trajectories, states)
    code, err = run(
        "lab-arm", "--trajectories", str(trajectories), "--mjcf", str(model),
        "--joints", "shoulder,elbow", "--duration", "2", "--camera-name", "top",
        "--out", str(tmp_path / "domains"),
    )  # fmt: skip
    assert code == 2
    assert "shoulder (range -1.5..1.5) in item(s) 4" in err and "no camera 'top'" in err, err
    _nothing_registered(tmp_path)
