"""Headless rendering of trajectories into H.264 MP4 clips.

Frames are drawn off-screen by MuJoCo (EGL with Mesa's llvmpipe on a machine
without a GPU, OSMesa as the fallback) and piped as raw RGB into ffmpeg
(the binary that ships in the ``imageio-ffmpeg`` wheel), which encodes in its
own process while the next frames are drawn. Clips are H.264, yuv420p, with
the index at the front of the file (``+faststart``), so browsers start playing
and seeking before the whole file has arrived.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from preflab_robots.gl import headless_mujoco

QUALITIES = ("default", "high")
# The environment variable giving x264's thread count (see encode_mp4).
ENCODER_THREADS = "PREFLAB_ENCODER_THREADS"


@dataclass(frozen=True)
class RenderSettings:
    """How a clip is drawn; every field is part of the clip cache's key."""

    width: int = 320
    height: int = 240
    fps: int = 30
    quality: str = "default"  # "high": shadows, 4x multisampling, finer tessellation
    crf: int = 23  # x264 constant rate factor (lower is better and bigger)

    def __post_init__(self) -> None:
        if self.quality not in QUALITIES:
            raise ValueError(f"quality must be one of {QUALITIES}, not {self.quality!r}")
        if not (16 <= self.width <= 1920 and 16 <= self.height <= 1080):
            raise ValueError(f"clip size {self.width}x{self.height} is outside 16x16..1920x1080")
        if self.width % 2 or self.height % 2:
            raise ValueError("clip width and height must be even (yuv420p chroma subsampling)")
        if not 1 <= self.fps <= 120:
            raise ValueError(f"fps must be within 1..120, not {self.fps}")
        if not 0 <= self.crf <= 51:
            raise ValueError(f"crf must be within 0..51, not {self.crf}")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class ModelCamera:
    """A camera the MuJoCo model defines itself (``<camera>``), by its index in the model."""

    camera_id: int


@dataclass
class RenderTiming:
    """Wall-clock seconds spent drawing frames and waiting for the encoder."""

    frames: int = 0
    render_s: float = 0.0
    encode_s: float = 0.0
    setup_s: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)

    @property
    def total_s(self) -> float:
        return self.render_s + self.encode_s


class FrameRenderer:
    """Draws RGB frames of one compiled MuJoCo model from a fixed free camera.

    Owns its OpenGL context (so that text can be overlaid before the pixels
    are read back, which :class:`mujoco.Renderer` does not allow). Must be
    created in a process where MuJoCo's GL back end was chosen before import
    (see :func:`preflab_robots.gl.configure_headless_gl`).
    """

    def __init__(self, model: Any, *, width: int, height: int, camera: Any, quality: str) -> None:
        mujoco = headless_mujoco()

        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(
                f"{width}x{height} exceeds the model's off-screen buffer "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}"
            )
        self._mj = mujoco
        self.model = model
        self.width, self.height = width, height
        self._gl = mujoco.GLContext(width, height)
        self._gl.make_current()
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        high = quality == "high"
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = high
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        self._scene.flags[mujoco.mjtRndFlag.mjRND_HAZE] = False
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._camera = mujoco.MjvCamera()
        if isinstance(camera, ModelCamera):
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self._camera.fixedcamid = camera.camera_id
        else:
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            self._camera.lookat[:] = camera.lookat
            self._camera.distance = camera.distance
            self._camera.azimuth = camera.azimuth
            self._camera.elevation = camera.elevation
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._buffer = np.empty((height, width, 3), dtype=np.uint8)

    def render(self, data: Any, *, label: str | None = None) -> np.ndarray:
        """The frame for the current state of ``data`` (kinematics already computed)."""
        mj = self._mj
        self._gl.make_current()
        mj.mjv_updateScene(
            self.model,
            data,
            self._option,
            self._perturb,
            self._camera,
            mj.mjtCatBit.mjCAT_ALL,
            self._scene,
        )
        mj.mjr_render(self._rect, self._scene, self._context)
        if label:
            mj.mjr_overlay(
                mj.mjtFont.mjFONT_NORMAL,
                mj.mjtGridPos.mjGRID_TOPLEFT,
                self._rect,
                label,
                "",
                self._context,
            )
        mj.mjr_readPixels(self._buffer, None, self._rect, self._context)
        return np.flipud(self._buffer).copy()

    def close(self) -> None:
        if self._gl is not None:
            self._context.free()
            self._gl.free()
            self._gl = None

    def __del__(self) -> None:  # contexts are process resources; free them eagerly
        with contextlib.suppress(Exception):
            self.close()


def ffmpeg_exe() -> str:
    """The ffmpeg binary: ``$PREFLAB_FFMPEG``, else the one in the imageio-ffmpeg wheel."""
    explicit = os.environ.get("PREFLAB_FFMPEG")
    if explicit:
        return explicit
    import imageio_ffmpeg

    return str(imageio_ffmpeg.get_ffmpeg_exe())


def encode_mp4(
    frames: Iterator[np.ndarray], path: Path, *, settings: RenderSettings, timing: RenderTiming
) -> None:
    """Encode RGB frames to ``path`` (H.264 Main, yuv420p, faststart), atomically.

    The file appears under its final name only once complete, so a reader never
    sees half a clip. Time spent producing frames counts as ``render_s``; the
    wait for ffmpeg to finish after the last frame as ``encode_s``.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial.mp4")
    preset = "medium" if settings.quality == "high" else "veryfast"
    # x264's threads ("0": its own choice, about 1.5 per core). A clip-service worker
    # sets one when the pool already keeps every core busy with a clip each (see
    # ``preflab_robots.clips.worker_threads``). The clip cache's key leaves it out: it
    # changes how the encoder splits its work, not what is drawn.
    threads = os.environ.get(ENCODER_THREADS, "0")
    if not threads.isdigit():
        raise ValueError(f"{ENCODER_THREADS} must be a whole number of threads, not {threads!r}")
    command = [
        ffmpeg_exe(), "-y", "-nostdin", "-loglevel", "error",
        "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{settings.width}x{settings.height}",
        "-r", str(settings.fps), "-i", "-",
        "-c:v", "libx264", "-preset", preset, "-crf", str(settings.crf), "-threads", threads,
        # Main profile, level 3.1: plays on every browser and phone (iOS Safari included);
        # the index goes first so that playback starts before the file is complete.
        "-profile:v", "main", "-level", "3.1",
        "-pix_fmt", "yuv420p", "-movflags", "+faststart", "-an", str(partial),
    ]  # fmt: skip
    process = subprocess.Popen(command, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    assert process.stdin is not None
    try:
        started = time.perf_counter()
        for frame in frames:
            process.stdin.write(np.ascontiguousarray(frame).tobytes())
            timing.frames += 1
        timing.render_s += time.perf_counter() - started
        waited = time.perf_counter()
        process.stdin.close()
        stderr = process.stderr.read() if process.stderr else b""
        code = process.wait()
        timing.encode_s += time.perf_counter() - waited
        if code != 0:
            raise RuntimeError(f"ffmpeg failed ({code}): {stderr.decode(errors='replace')}")
        os.replace(partial, path)
    except BaseException:
        process.kill()
        process.wait()
        partial.unlink(missing_ok=True)
        raise


class ClipRenderer:
    """Renders clips of any domain, keeping compiled scenes and GL contexts for reuse.

    Compiling a scene and creating its GL context takes ~0.5-1 s; a renderer
    kept per (domain, variant, size, quality) makes every later clip pay only
    for its frames. One instance per process (GL contexts are per process).
    """

    def __init__(self) -> None:
        from preflab_robots.gl import configure_headless_gl

        self.backend = configure_headless_gl()
        self._cache: dict[tuple[str, str, int, int, str], tuple[Any, FrameRenderer]] = {}

    def _scene(
        self, robot: Any, variant: str, settings: RenderSettings
    ) -> tuple[Any, FrameRenderer]:
        key = (robot.name, variant, settings.width, settings.height, settings.quality)
        if key not in self._cache:
            scene = robot.load_scene(variant, quality=settings.quality)
            renderer = FrameRenderer(
                scene.model,
                width=settings.width,
                height=settings.height,
                camera=scene.camera,
                quality=settings.quality,
            )
            self._cache[key] = (scene, renderer)
        return self._cache[key]

    def frames(
        self, robot: Any, variant: str, trajectory: np.ndarray, settings: RenderSettings
    ) -> Iterator[np.ndarray]:
        """The clip's frames, drawn lazily (so encoding overlaps drawing)."""
        from preflab_robots.trajectory import frame_times, interpolate

        scene, renderer = self._scene(robot, variant, settings)
        states = interpolate(
            trajectory,
            duration_s=robot.duration_s,
            times=frame_times(robot.duration_s, settings.fps),
            kind=robot.interpolation,
        )
        for state in states:
            scene.show(state)
            yield renderer.render(scene.data, label=scene.label)

    def render_clip(
        self,
        robot: Any,
        variant: str,
        trajectory: np.ndarray,
        path: Path,
        settings: RenderSettings,
    ) -> RenderTiming:
        """Render ``trajectory`` of ``robot`` holding/showing ``variant`` into ``path``."""
        timing = RenderTiming()
        started = time.perf_counter()
        self._scene(robot, variant, settings)
        timing.setup_s = time.perf_counter() - started
        encode_mp4(
            self.frames(robot, variant, trajectory, settings),
            Path(path),
            settings=settings,
            timing=timing,
        )
        return timing

    def still(
        self, robot: Any, variant: str, state: np.ndarray, settings: RenderSettings
    ) -> np.ndarray:
        """One frame of the robot in ``state``."""
        scene, renderer = self._scene(robot, variant, settings)
        scene.show(np.asarray(state, dtype=float))
        return renderer.render(scene.data, label=scene.label)

    def close(self) -> None:
        for _, renderer in self._cache.values():
            renderer.close()
        self._cache.clear()
