"""The Blossom scene: a soft tabletop robot built from primitives.

Bodies: a round base on a table; above it a body that yaws (the base motor)
carrying the three towers; the head platform, hung from the tower tops by
three strings (spatial tendons, drawn as cords), carrying an ellipsoid head
with two ears and two small eyes. The eyes are our addition: they make the
direction Blossom faces (and so the base's yaw) legible in a small clip.

The platform's pose is set from the motor values by the explicit kinematic
model in :mod:`preflab_robots.blossom.kinematics` (three joints on the
platform: height, pitch, roll), never by simulation.

The variant (the target emotion the participant is asked to judge: happy,
sad or angry) does not change the robot. A ring light around the base glows in
a colour named for the emotion (happy yellow, sad blue, angry red) and the
clip carries the emotion's name as a small label in its corner, so the
participant always knows which emotion the motion is meant to show.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from preflab_robots.blossom import kinematics as kin
from preflab_robots.gl import headless_mujoco
from preflab_robots.jaco.scene import CameraView
from preflab_robots.meshes import add_shape
from preflab_robots.visual import set_visual

VARIANTS: tuple[str, ...] = ("happy", "sad", "angry")
EMOTION_COLOURS: dict[str, tuple[float, float, float]] = {
    "happy": (1.0, 0.78, 0.15),
    "sad": (0.22, 0.45, 1.0),
    "angry": (0.92, 0.12, 0.10),
}
MM = 0.001
BASE_TOP = 0.045  # the yawing body's floor, metres above the table
HEAD_OFFSET = 0.058  # head centre above the platform

KNIT = (0.93, 0.86, 0.78, 1.0)  # Blossom's soft cover
KNIT_DARK = (0.78, 0.62, 0.55, 1.0)
BASE_WOOD = (0.70, 0.56, 0.42, 1.0)

#: A three-quarter front view, a little above the head, framing the full yaw.
CAMERA = CameraView(lookat=(0.0, 0.0, 0.11), distance=0.5, azimuth=-150.0, elevation=-10.0)


def label(variant: str) -> str:
    return f"target emotion: {variant}"


def build_spec(variant: str, *, quality: str = "default") -> Any:
    """The MjSpec of Blossom on a table, its base ring lit for ``variant``."""
    mujoco = headless_mujoco()

    if variant not in VARIANTS:
        raise ValueError(
            f"unknown Blossom variant {variant!r}; choose one of {', '.join(VARIANTS)}"
        )
    spec = mujoco.MjSpec()
    spec.modelname = f"blossom_gesture_{variant}"
    set_visual(spec, quality, slices=12, stacks=6, ambient=0.35, specular=0.02)
    world = spec.worldbody
    world.add_light(
        name="key",
        pos=[0.5, -0.4, 1.0],
        dir=[-0.45, 0.35, -0.8],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.55, 0.55, 0.52],
        specular=[0.05, 0.05, 0.05],
        castshadow=quality == "high",
    )
    # Scenery: a table top and a wall behind the robot (boxes: cheap on a CPU renderer).
    add_shape(
        spec,
        world,
        "box",
        name="table",
        size=[0.6, 0.6, 0.01],
        pos=[0, 0, -0.01],
        rgba=[0.74, 0.60, 0.46, 1],
    )
    add_shape(
        spec,
        world,
        "box",
        name="wall",
        size=[0.01, 1.0, 0.6],
        pos=[-0.45, 0, 0.5],
        rgba=[0.85, 0.86, 0.88, 1],
    )
    add_shape(
        spec,
        world,
        "box",
        name="wall_side",
        size=[1.0, 0.01, 0.6],
        pos=[0, -0.45, 0.5],
        rgba=[0.80, 0.82, 0.85, 1],
    )

    # The static foot and its emotion ring light.
    glow = EMOTION_COLOURS[variant]
    add_shape(
        spec, world, "cylinder", name="foot", size=[0.078, 0.012], pos=[0, 0, 0.012], rgba=BASE_WOOD
    )
    spec.add_material(name="emotion_glow", rgba=[*glow, 1.0], emission=0.9, specular=0.0)
    add_shape(
        spec,
        world,
        "cylinder",
        name="emotion_light",
        size=[0.083, 0.004],
        pos=[0, 0, 0.02],
        rgba=[*glow, 1.0],
        material="emotion_glow",
    )

    base = world.add_body(name="base", pos=[0, 0, 0.0])
    base.add_joint(
        name="base_yaw",
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=[0, 0, 1],
        range=np.deg2rad(kin.BASE_RANGE_DEG).tolist(),
        limited=True,
    )
    add_shape(
        spec,
        base,
        "cylinder",
        name="turntable",
        size=[0.07, 0.012],
        pos=[0, 0, 0.033],
        rgba=KNIT_DARK,
    )
    add_shape(
        spec,
        base,
        "ellipsoid",
        name="body",
        size=[0.062, 0.062, 0.03],
        pos=[0, 0, BASE_TOP],
        rgba=KNIT,
    )
    tower_height = kin.TOWER_TOP_MM * MM
    for i, (x, y, _) in enumerate(kin.TOWER_TOPS * MM):
        add_shape(
            spec,
            base,
            "cylinder",
            name=f"tower_{i + 1}",
            size=[0.0042],
            fromto=[x, y, BASE_TOP, x, y, tower_height],
            rgba=[0.82, 0.8, 0.78, 1],
        )
        base.add_site(name=f"tower_top_{i + 1}", pos=[x, y, tower_height], size=[0.002])

    # The platform: height, pitch and roll set from the string lengths.
    platform = base.add_body(name="platform", pos=[0, 0, 0])
    platform.add_joint(name="head_height", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    platform.add_joint(name="head_pitch", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
    platform.add_joint(name="head_roll", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1, 0, 0])
    add_shape(
        spec,
        platform,
        "cylinder",
        name="platform_plate",
        size=[kin.ATTACH_RADIUS_MM * MM + 0.004, 0.002],
        rgba=[0.6, 0.6, 0.62, 1],
    )
    for i, (x, y, _) in enumerate(kin.PLATFORM_POINTS * MM):
        platform.add_site(name=f"platform_point_{i + 1}", pos=[x, y, 0], size=[0.002])
    add_shape(
        spec,
        platform,
        "cylinder",
        name="neck",
        size=[0.012, 0.012],
        pos=[0, 0, 0.012],
        rgba=KNIT_DARK,
    )
    add_shape(
        spec,
        platform,
        "ellipsoid",
        name="head",
        size=[0.066, 0.06, 0.054],
        pos=[0, 0, HEAD_OFFSET],
        rgba=KNIT,
    )
    for side, y in (("left", 1), ("right", -1)):
        # Ears: flattened ellipsoids leaning outward from the top of the head.
        tilt = np.deg2rad(28.0) * y
        ear_quat = [np.cos(-tilt / 2), np.sin(-tilt / 2), 0.0, 0.0]
        add_shape(
            spec,
            platform,
            "ellipsoid",
            name=f"{side}_ear",
            size=[0.014, 0.024, 0.036],
            pos=[-0.006, y * 0.037, HEAD_OFFSET + 0.06],
            quat=ear_quat,
            rgba=KNIT,
        )
        add_shape(
            spec,
            platform,
            "ellipsoid",
            name=f"{side}_ear_inner",
            size=[0.006, 0.015, 0.026],
            pos=[0.007, y * 0.037, HEAD_OFFSET + 0.058],
            quat=ear_quat,
            rgba=[0.95, 0.68, 0.70, 1],
        )
        add_shape(
            spec,
            platform,
            "ellipsoid",
            name=f"{side}_eye",
            size=[0.0045, 0.007, 0.009],
            pos=[0.062, y * 0.022, HEAD_OFFSET + 0.01],
            rgba=[0.12, 0.1, 0.1, 1],
        )
    for i in range(3):
        tendon = spec.add_tendon(name=f"string_{i + 1}", width=0.0012, rgba=[0.25, 0.25, 0.28, 1])
        tendon.wrap_site(f"tower_top_{i + 1}")
        tendon.wrap_site(f"platform_point_{i + 1}")
    return spec


@dataclass
class BlossomModel:
    """A compiled Blossom scene and the qpos addresses its motors drive."""

    model: Any
    data: Any
    variant: str
    qpos: np.ndarray  # addresses of base_yaw, head_height, head_pitch, head_roll

    def set_motors(self, motors_deg: np.ndarray) -> None:
        """Pose the robot for motor values (base, tower 1-3) in degrees."""
        mujoco = headless_mujoco()

        yaw, height_mm, pitch, roll = kin.motors_to_pose(motors_deg)
        self.data.qpos[self.qpos] = [yaw, height_mm * MM, pitch, roll]
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)  # the strings' paths need it
        mujoco.mj_tendon(self.model, self.data)


def load(variant: str, *, quality: str = "default") -> BlossomModel:
    mujoco = headless_mujoco()

    model = build_spec(variant, quality=quality).compile()
    data = mujoco.MjData(model)
    names = ("base_yaw", "head_height", "head_pitch", "head_roll")
    qpos = np.array([int(model.joint(n).qposadr[0]) for n in names])
    return BlossomModel(model=model, data=data, variant=variant, qpos=qpos)
