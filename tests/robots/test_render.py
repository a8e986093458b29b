"""Rendered clips: real MuJoCo frames, H.264 in MP4, the right length, not blank."""

from __future__ import annotations

from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest

from preflab_robots import domain as domain_file
from preflab_robots import robots
from preflab_robots.render import ClipRenderer, RenderSettings


@pytest.fixture(scope="module")
def renderer() -> ClipRenderer:
    r = ClipRenderer()
    yield r
    r.close()


def decode(path: Path) -> tuple[dict, np.ndarray]:
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    frames = np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader])
    return meta, frames


@pytest.mark.parametrize(
    ("name", "variant", "frames", "duration"),
    [("jaco-handover", "spoon", 270, 9.0), ("blossom-gesture", "angry", 150, 5.0)],
)
def test_clip_decodes_to_the_right_frames_and_duration(
    domains_dir: Path,
    tmp_path: Path,
    renderer: ClipRenderer,
    name: str,
    variant: str,
    frames: int,
    duration: float,
) -> None:
    loaded = domain_file.read(domains_dir / f"{name}.npz")
    robot = robots.get(name)
    # The trajectory that moves most, so the motion check below is meaningful.
    tid = int(np.argmax(np.ptp(loaded.trajectories, axis=1).sum(axis=1)))
    path = tmp_path / "clip.mp4"
    timing = renderer.render_clip(robot, variant, loaded.trajectories[tid], path, RenderSettings())
    assert timing.frames == frames
    meta, decoded = decode(path)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["size"] == (320, 240) and meta["fps"] == 30
    assert meta["duration"] == pytest.approx(duration, abs=0.05)
    assert len(decoded) == frames
    # Not blank: every frame has structure, and the robot visibly moves.
    assert decoded.reshape(frames, -1).std(axis=1).min() > 20
    assert np.abs(decoded[0].astype(int) - decoded[frames // 2].astype(int)).mean() > 0.5
    # faststart: the index (moov) precedes the media data (mdat).
    head = path.read_bytes()
    assert 0 < head.find(b"moov") < head.find(b"mdat")


def test_variants_change_what_the_clip_shows(domains_dir: Path, renderer: ClipRenderer) -> None:
    loaded = domain_file.read(domains_dir / "jaco-handover.npz")
    robot = robots.get("jaco-handover")
    state = loaded.trajectories[0, -1]
    settings = RenderSettings()
    cup = renderer.still(robot, "cup", state, settings)
    marker = renderer.still(robot, "marker", state, settings)
    assert np.abs(cup.astype(int) - marker.astype(int)).max() > 60  # a different object
    blossom = robots.get("blossom-gesture")
    rest = np.array([0.0, 50, 50, 50])
    happy = renderer.still(blossom, "happy", rest, settings)
    sad = renderer.still(blossom, "sad", rest, settings)
    changed = np.abs(happy.astype(int) - sad.astype(int)).max(axis=2) > 60
    assert 0.002 < changed.mean() < 0.15  # the ring light and the label, not the robot


def test_high_quality_and_larger_clips_render(
    domains_dir: Path, tmp_path: Path, renderer: ClipRenderer
) -> None:
    loaded = domain_file.read(domains_dir / "blossom-gesture.npz")
    settings = RenderSettings(width=640, height=480, quality="high")
    path = tmp_path / "high.mp4"
    renderer.render_clip(
        robots.get("blossom-gesture"), "happy", loaded.trajectories[1], path, settings
    )
    meta, decoded = decode(path)
    assert meta["size"] == (640, 480) and len(decoded) == 150


def test_settings_refuse_what_the_encoder_cannot_do() -> None:
    with pytest.raises(ValueError, match="even"):
        RenderSettings(width=321)
    with pytest.raises(ValueError, match="quality"):
        RenderSettings(quality="ultra")
    with pytest.raises(ValueError, match="fps"):
        RenderSettings(fps=0)


def test_encoder_threads_must_be_a_number(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from preflab_robots.render import ENCODER_THREADS, RenderTiming, encode_mp4

    frames = iter([np.zeros((16, 16, 3), np.uint8)] * 4)
    settings = RenderSettings(width=16, height=16)
    out = tmp_path / "clip.mp4"
    monkeypatch.setenv(ENCODER_THREADS, "two")
    with pytest.raises(ValueError, match=f"{ENCODER_THREADS} must be a whole number"):
        encode_mp4(frames, out, settings=settings, timing=RenderTiming())
    assert not out.exists()
    monkeypatch.setenv(ENCODER_THREADS, "1")
    encode_mp4(frames, out, settings=settings, timing=RenderTiming())
    assert out.stat().st_size > 0


def test_rendering_works_whatever_imported_mujoco_first(tmp_path: Path) -> None:
    """Without MUJOCO_GL, compiling a scene first must not bind MuJoCo to a window back end."""
    import os
    import subprocess
    import sys

    script = """
import numpy as np
from preflab_robots import robots
from preflab_robots.jaco import scene
from preflab_robots.render import ClipRenderer, RenderSettings
scene.load("marker")  # imports MuJoCo before any renderer exists
image = ClipRenderer().still(robots.get("jaco-handover"), "cup", np.full(6, 3.0), RenderSettings())
assert image.std() > 20, image.std()
print("ok")
"""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "ok"
