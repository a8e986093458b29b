"""The two robot domains: what each one is, how its scenes load and its states show.

A :class:`RobotDomain` ties together a robot's scene builder, its trajectory
generator, its representation size and the facts written into its domain
file. Loading scenes imports MuJoCo; describing a domain does not.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from preflab_robots.jaco.scene import CameraView


@dataclass
class Scene:
    """A compiled scene of one variant, posed by :meth:`show`."""

    model: Any
    data: Any
    camera: CameraView
    label: str | None
    show: Callable[[np.ndarray], None]  # puts the robot in one dataset state


@dataclass(frozen=True)
class Generated:
    """A robot's generated dataset: trajectories, sampled parameters, facts for the metadata."""

    trajectories: np.ndarray
    parameters: np.ndarray | None
    metadata: dict[str, Any]


@dataclass(frozen=True)
class RobotDomain:
    name: str
    robot: str
    description: str
    variants: tuple[str, ...]
    joint_names: tuple[str, ...]
    joint_units: str
    duration_s: float
    n_states: int
    interpolation: str  # how states are joined in clips: "cubic" or "linear"
    default_n: int
    latent_dim: int
    camera: CameraView
    # (variant, quality) -> the compiled scene; the robot's own module builds it.
    scene_loader: Callable[[str, str], Scene]
    # (n, seed, progress) -> the dataset; the robot's own generator.
    generator: Callable[[int, int, Callable[[int], None] | None], Generated]

    def load_scene(self, variant: str, *, quality: str = "default") -> Scene:
        if variant not in self.variants:
            raise KeyError(f"{self.name} has no variant {variant!r}")
        return self.scene_loader(variant, quality)

    def generate(
        self, n: int, *, seed: int, progress: Callable[[int], None] | None = None
    ) -> Generated:
        return self.generator(n, seed, progress)


def _jaco_scene(variant: str, quality: str) -> Scene:
    from preflab_robots.jaco import scene as jaco_scene

    jaco = jaco_scene.load(variant, quality=quality)
    return Scene(jaco.model, jaco.data, jaco_scene.CAMERA, None, jaco.set_arm)


def _jaco_generate(n: int, seed: int, progress: Callable[[int], None] | None) -> Generated:
    from preflab_robots.jaco import dataset as jaco_dataset
    from preflab_robots.jaco import scene

    jaco = jaco_dataset.generate(n, seed=seed, progress=progress)
    arm = scene.load(scene.VARIANTS[0])
    ranges = [
        [float(lo), float(hi)] if limited else [None, None]
        for (lo, hi), limited in zip(arm.ranges, arm.limited, strict=True)
    ]
    return Generated(
        jaco.trajectories,
        jaco.parameters,
        {
            "generation": jaco.report.as_dict(),
            "parameter_names": list(jaco_dataset.PARAMETER_NAMES),
            "parameter_ranges": {k: list(v) for k, v in jaco_dataset.PARAMETER_RANGES.items()},
            "home_pose": [float(q) for q in jaco.home],
            "joint_ranges": ranges,
        },
    )


def _blossom_scene(variant: str, quality: str) -> Scene:
    from preflab_robots.blossom import scene as blossom_scene

    blossom = blossom_scene.load(variant, quality=quality)
    return Scene(
        blossom.model,
        blossom.data,
        blossom_scene.CAMERA,
        blossom_scene.label(variant),
        blossom.set_motors,
    )


def _blossom_generate(n: int, seed: int, progress: Callable[[int], None] | None) -> Generated:
    from preflab_robots.blossom import dataset as blossom_dataset
    from preflab_robots.blossom import kinematics

    blossom = blossom_dataset.generate(n, seed=seed, progress=progress)
    return Generated(
        blossom.trajectories,
        blossom.parameters,
        {
            "generation": dict(blossom.report),
            "parameter_names": list(blossom_dataset.PARAMETER_NAMES),
            "named_poses": {k: list(v) for k, v in blossom_dataset.NAMED_POSES.items()},
            "rest_pose": [float(v) for v in kinematics.REST_MOTORS_DEG],
            "joint_ranges": kinematics.motor_ranges().tolist(),
        },
    )


def jaco() -> RobotDomain:
    from preflab_robots.jaco import scene

    return RobotDomain(
        name="jaco-handover",
        robot="Kinova JACO 6-DoF arm with 3-finger hand (dm_control model)",
        description=(
            "A table-mounted JACO arm hands a held object (marker, cup or spoon) to a seated "
            "person's open hand. Each trajectory: 50 states of the 6 arm joints over 9 s."
        ),
        variants=scene.VARIANTS,
        joint_names=scene.ARM_JOINTS,
        joint_units="rad",
        duration_s=9.0,
        n_states=50,
        interpolation="cubic",
        default_n=1000,
        latent_dim=4,
        camera=scene.CAMERA,
        scene_loader=_jaco_scene,
        generator=_jaco_generate,
    )


def blossom() -> RobotDomain:
    from preflab_robots.blossom import kinematics, scene

    return RobotDomain(
        name="blossom-gesture",
        robot="Blossom tabletop social robot (head on three string-driven towers, yawing base)",
        description=(
            "Blossom performs a head-and-base gesture meant to express the target emotion "
            "(happy, sad or angry). Each gesture: 50 states of the 4 motors (base, tower 1-3, "
            "degrees) over 5 s, starting and ending at rest."
        ),
        variants=scene.VARIANTS,
        joint_names=kinematics.MOTOR_NAMES,
        joint_units="deg",
        duration_s=5.0,
        n_states=50,
        interpolation="linear",
        default_n=1500,
        latent_dim=6,
        camera=scene.CAMERA,
        scene_loader=_blossom_scene,
        generator=_blossom_generate,
    )


_FACTORIES = {"jaco-handover": jaco, "blossom-gesture": blossom}
ALIASES = {"jaco": "jaco-handover", "blossom": "blossom-gesture"}


def get(name: str) -> RobotDomain:
    """The robot domain called ``name`` (or its short alias ``jaco`` / ``blossom``)."""
    name = ALIASES.get(name, name)
    try:
        return _FACTORIES[name]()
    except KeyError:
        raise KeyError(f"unknown robot domain {name!r}; known: {', '.join(_FACTORIES)}") from None


def names() -> tuple[str, ...]:
    return tuple(_FACTORIES)
