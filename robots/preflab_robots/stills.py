"""Sample stills of each domain (PNG), rendered at high quality for the documentation."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from preflab_robots import domain as domain_file
from preflab_robots import robots
from preflab_robots.render import ClipRenderer, RenderSettings
from preflab_robots.trajectory import interpolate


def _pick(domain: domain_file.Domain) -> list[tuple[str, str, int, float]]:
    """(file stem, variant, trajectory id, time) of the two stills of a domain."""
    assert domain.trajectories is not None
    t = domain.trajectories
    if domain.name == "jaco-handover":
        # Mid-approach with the cup, and the handover itself with the marker.
        return [("jaco-approach", "cup", 0, 3.0), ("jaco-handover", "marker", 1, 8.5)]
    # The gestures with the largest head tilt and the largest base turn.
    tilt = np.abs(t[:, :, 1] - t[:, :, 2]) + np.abs(t[:, :, 2] - t[:, :, 3])
    a = int(np.argmax(tilt.max(axis=1)))
    a_time = float(np.argmax(tilt[a]) / (t.shape[1] - 1) * domain.metadata["duration_s"])
    turn = np.abs(t[:, :, 0]) + 0.5 * tilt
    b = int(np.argmax(turn.max(axis=1)))
    b_time = float(np.argmax(turn[b]) / (t.shape[1] - 1) * domain.metadata["duration_s"])
    return [("blossom-tilt", "sad", a, a_time), ("blossom-turn", "happy", b, b_time)]


def write_stills(name: str, domain: domain_file.Domain, folder: Path) -> list[Path]:
    import imageio.v3 as iio

    robot = robots.get(name)
    renderer = ClipRenderer()
    settings = RenderSettings(width=640, height=480, quality="high")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    assert domain.trajectories is not None
    try:
        for stem, variant, tid, at in _pick(domain):
            state = interpolate(
                domain.trajectories[tid],
                duration_s=robot.duration_s,
                times=np.array([at]),
                kind=robot.interpolation,
            )[0]
            path = folder / f"{stem}.png"
            iio.imwrite(path, renderer.still(robot, variant, state, settings))
            paths.append(path)
    finally:
        renderer.close()
    return paths
