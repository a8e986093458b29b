"""Render-quality settings shared by the robot scenes."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def set_visual(
    spec: Any,
    quality: str,
    *,
    slices: int,
    stacks: int,
    ambient: float,
    specular: float,
    haze: Sequence[float] | None = None,
) -> None:
    """Quality switch, headlight and offscreen buffer of a scene's MjSpec.

    ``quality="high"`` turns on 4x multisampling and shadow maps for pre-rendering.
    The default leaves them off: llvmpipe renders on the CPU, where they cost
    10-30x, and primitive tessellation (``slices`` x ``stacks``) dominates the
    time of a cylinder-rich scene.
    """
    q = spec.visual.quality
    if quality == "high":
        q.offsamples, q.shadowsize, q.numslices, q.numstacks = 4, 2048, 28, 16
    else:
        q.offsamples, q.shadowsize, q.numslices, q.numstacks = 0, 0, slices, stacks
    spec.visual.headlight.ambient = [ambient] * 3
    spec.visual.headlight.diffuse = [0.35, 0.35, 0.35]
    spec.visual.headlight.specular = [specular] * 3
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    if haze is not None:
        spec.visual.rgba.haze = list(haze)
