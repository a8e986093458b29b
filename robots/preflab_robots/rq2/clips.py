"""Video clips of the RQ2 Lunar Lander and Driving domains (their plug-ins' clip sources).

* **Lunar Lander**: the item's recorded actions replayed in gymnasium's
  ``LunarLander-v3`` from the build's environment seed, drawn by the
  environment itself (``render_mode="rgb_array"``, 600 x 400 at 50 steps per
  second), resampled to the clip's frame rate and letterboxed into its size.
  The replay is checked against the stored states, so a gymnasium whose
  physics differ from the build's cannot show a different landing unnoticed.
* **Driving**: a top-down drawing of both cars on the three-lane road of the
  domain's ``metadata.scene``, the view following the robot car (orange; the
  other car blue), at the simulator's 30 Hz resampled to the clip's rate.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from preflab_robots.render import RenderSettings

# The replay may differ from the stored states by float rounding only.
REPLAY_TOLERANCE = 1e-4


def _frame_indices(n_states: int, rate_hz: float, fps: int) -> np.ndarray:
    """Which state each clip frame shows: the latest state at or before the frame's time."""
    duration = n_states / rate_hz
    times = np.arange(max(1, round(duration * fps))) / fps
    return np.minimum((times * rate_hz + 1e-9).astype(int), n_states - 1)


def _fit(frame: np.ndarray, width: int, height: int) -> np.ndarray:
    """``frame`` scaled to fit ``width`` x ``height``, centred on black (aspect kept)."""
    from PIL import Image

    h, w = frame.shape[:2]
    scale = min(width / w, height / h)
    size = (max(2, round(w * scale)), max(2, round(h * scale)))
    scaled = np.asarray(Image.fromarray(frame).resize(size, Image.Resampling.BILINEAR))
    out = np.zeros((height, width, 3), dtype=np.uint8)
    top, left = (height - size[1]) // 2, (width - size[0]) // 2
    out[top : top + size[1], left : left + size[0]] = scaled[:, :, :3]
    return out


class LanderClips:
    """Replays of Lunar Lander items (``clip_arrays``: actions, lengths, trajectories)."""

    def __init__(self, metadata: dict[str, Any]) -> None:
        self.env_seed = int(metadata["generation"]["env_seed"])
        self.env_id = str(metadata["generation"]["env_id"])
        self.rate_hz = float(metadata["state_rate_hz"])
        self._env: Any = None

    def _environment(self) -> Any:
        if self._env is None:
            import gymnasium as gym

            self._env = gym.make(self.env_id, render_mode="rgb_array", max_episode_steps=10_000)
        return self._env

    def frames(
        self, variant: str, item: dict[str, np.ndarray], settings: RenderSettings
    ) -> Iterator[np.ndarray]:
        del variant  # one landing per item, whatever the task
        env = self._environment()
        actions = np.asarray(item["actions"])
        length = int(item["lengths"])
        states = np.asarray(item["trajectories"])
        observation, _ = env.reset(seed=self.env_seed)
        drawn = [env.render()]
        for t in range(length):
            if np.max(np.abs(observation - states[t])) > REPLAY_TOLERANCE:
                raise RuntimeError(
                    f"the replay left the recorded landing at step {t}: this gymnasium's "
                    "Lunar Lander differs from the one the domain was built with"
                )
            observation, *_ = env.step(int(actions[t]))
            drawn.append(env.render())
        for index in _frame_indices(len(drawn), self.rate_hz, settings.fps):
            yield _fit(np.asarray(drawn[index]), settings.width, settings.height)

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None


ROAD = (90, 90, 96)
GRASS = (86, 140, 76)
MARKING = (235, 235, 235)
ROBOT_CAR = (240, 140, 30)
OTHER_CAR = (60, 110, 220)
VIEW_AHEAD_M = 45.0  # metres of road in view across the clip's width


class DrivingClips:
    """Top-down drawings of Driving items (``clip_arrays``: trajectories)."""

    def __init__(self, metadata: dict[str, Any]) -> None:
        scene = metadata["scene"]
        self.lanes = [float(y) for y in scene["lane_centres_m"]]
        self.half_width = float(scene["road_half_width_m"])
        self.car_length, self.car_width = (float(v) for v in scene["car_size_m"])
        self.rate_hz = float(metadata["state_rate_hz"])

    def frames(
        self, variant: str, item: dict[str, np.ndarray], settings: RenderSettings
    ) -> Iterator[np.ndarray]:
        del variant
        states = np.asarray(item["trajectories"], dtype=float)
        for index in _frame_indices(len(states), self.rate_hz, settings.fps):
            yield self.draw(states[index], settings.width, settings.height)

    def draw(self, state: np.ndarray, width: int, height: int) -> np.ndarray:
        from PIL import Image, ImageDraw

        scale = width / VIEW_AHEAD_M  # pixels per metre
        centre_x = float(state[0]) + VIEW_AHEAD_M * 0.2  # the robot a little left of centre

        def to_px(x: float, y: float) -> tuple[float, float]:
            return (width / 2 + (x - centre_x) * scale, height / 2 - y * scale)

        image = Image.new("RGB", (width, height), GRASS)
        pen = ImageDraw.Draw(image)
        top, bottom = to_px(0, self.half_width)[1], to_px(0, -self.half_width)[1]
        pen.rectangle((0, top, width, bottom), fill=ROAD)
        dash = 3.0  # metres of paint, then as much gap
        first = np.floor((centre_x - VIEW_AHEAD_M) / (2 * dash)) * 2 * dash
        for boundary in np.convolve(self.lanes, [0.5, 0.5], mode="valid"):
            x = first
            while x < centre_x + VIEW_AHEAD_M:
                (x0, y0), (x1, _) = to_px(x, boundary), to_px(x + dash, boundary)
                pen.line((x0, y0, x1, y0), fill=MARKING, width=max(1, round(0.15 * scale)))
                x += 2 * dash
        for y in (self.half_width, -self.half_width):
            (_, yy) = to_px(0, y)
            pen.line((0, yy, width, yy), fill=MARKING, width=max(1, round(0.2 * scale)))
        for offset, colour in ((4, OTHER_CAR), (0, ROBOT_CAR)):
            x, y, heading = (float(v) for v in state[offset : offset + 3])
            c, s = np.cos(heading), np.sin(heading)
            corners = [
                to_px(x + c * dx - s * dy, y + s * dx + c * dy)
                for dx, dy in (
                    (self.car_length / 2, self.car_width / 2),
                    (self.car_length / 2, -self.car_width / 2),
                    (-self.car_length / 2, -self.car_width / 2),
                    (-self.car_length / 2, self.car_width / 2),
                )
            ]
            pen.polygon(corners, fill=colour, outline=(20, 20, 20))
        return np.asarray(image, dtype=np.uint8)

    def close(self) -> None:
        pass


def lander_clips(metadata: dict[str, Any], folder: Path) -> LanderClips:
    del folder
    return LanderClips(metadata)


def driving_clips(metadata: dict[str, Any], folder: Path) -> DrivingClips:
    del folder
    return DrivingClips(metadata)
