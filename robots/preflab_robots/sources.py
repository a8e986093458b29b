"""Clip sources: what draws the frames of one domain's clips, found through its plug-in.

The clip service never decides by a domain's name how to draw it: the domain
file names its renderer plug-in (``metadata["clip_renderer"]``, see
:mod:`preflab.domains.plugins`), whose factory, called with the file's
metadata and folder, returns a :class:`ClipSource`. The service encodes what
the source draws (H.264, see :mod:`preflab_robots.render`).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from preflab_robots.render import ClipRenderer, RenderSettings


class ClipSource(Protocol):
    def frames(
        self, variant: str, item: dict[str, np.ndarray], settings: RenderSettings
    ) -> Iterator[np.ndarray]:
        """The clip's RGB frames (height, width, 3) uint8, at ``settings.fps``.

        ``item`` holds the item's rows of the domain file's per-item arrays
        that its plug-in declares (``clip_arrays``), e.g. ``trajectories``.
        """
        ...

    def close(self) -> None: ...


class SceneClips:
    """Clips of a MuJoCo scene posed along an item's joint trajectory.

    ``scene_domain`` is anything with ``name``, ``duration_s``,
    ``interpolation`` and ``load_scene(variant, quality=...)``: the JACO and
    Blossom robots (:class:`preflab_robots.robots.RobotDomain`) and imported
    MuJoCo models (:class:`preflab_robots.mjcf.MjcfScene`).
    """

    def __init__(self, scene_domain: Any) -> None:
        self.scene_domain = scene_domain
        self._renderer = ClipRenderer()

    def frames(
        self, variant: str, item: dict[str, np.ndarray], settings: RenderSettings
    ) -> Iterator[np.ndarray]:
        return self._renderer.frames(self.scene_domain, variant, item["trajectories"], settings)

    def close(self) -> None:
        self._renderer.close()


def robot_clips(metadata: dict[str, Any], folder: Path) -> SceneClips:
    """The clip source of a JACO or Blossom domain file (its plug-in's factory)."""
    del folder
    from preflab_robots import robots

    return SceneClips(robots.get(str(metadata.get("clip_renderer") or metadata["name"])))


def mjcf_clips(metadata: dict[str, Any], folder: Path) -> SceneClips:
    """The clip source of a domain imported from a lab's own MuJoCo model."""
    from preflab_robots.mjcf import MjcfScene

    return SceneClips(MjcfScene.from_metadata(metadata, folder))
