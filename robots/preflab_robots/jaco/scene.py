"""The JACO handover scene: a Kinova JACO arm on a table, a seated person across it.

The arm and its 3-finger hand are the Kinova models that ship in the
``dm_control`` wheel (BSD-3, see THIRD_PARTY_NOTICES.md), loaded from the
installed package and assembled with :class:`mujoco.MjSpec`: the hand is
attached at the arm's ``wristsite``. Everything else (table, chair, the person
proxy, the held objects) is built here from primitive geoms.

World frame: metres, z up, the arm's base at the origin of the table top,
the person seated on the +x side facing the robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from preflab_robots.assets import kinova_dir
from preflab_robots.gl import headless_mujoco
from preflab_robots.meshes import StaticBatch, add_shape
from preflab_robots.visual import set_visual

if TYPE_CHECKING:  # pragma: no cover - typing only
    import mujoco

VARIANTS: tuple[str, ...] = ("marker", "cup", "spoon")
ARM_JOINTS: tuple[str, ...] = tuple(f"joint_{i}" for i in range(1, 7))
FINGER_JOINTS: tuple[str, ...] = ("hand_finger_1", "hand_finger_2", "hand_finger_3")
#: Names of the attached arm's elements in the compiled scene carry this prefix.
PREFIX = "jaco_"

TABLE_TOP_Z = 0.72  # a standard 72 cm table
TABLE_CENTER = (0.32, 0.0)
TABLE_HALF = (0.58, 0.45)  # 1.16 m deep, 0.90 m wide
#: The person's open right hand, palm up: the handover target (world frame).
PERSON_HAND = np.array([0.62, -0.10, 0.86])

SKIN = (0.87, 0.70, 0.58, 1.0)
SHIRT = (0.20, 0.42, 0.68, 1.0)
TROUSERS = (0.18, 0.20, 0.26, 1.0)
WOOD = (0.62, 0.46, 0.32, 1.0)
CHAIR = (0.35, 0.30, 0.28, 1.0)

#: Finger closure (radians, the hand's range is 0.15-1.35) that wraps each object.
FINGER_CLOSURE = {"marker": 1.05, "cup": 0.55, "spoon": 1.12}


@dataclass(frozen=True)
class CameraView:
    """A fixed free camera: what it looks at, from how far, from which direction."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float


#: From the robot's left, slightly behind it, so the arm, the object and the
#: person's hand are all in view during the whole motion.
CAMERA = CameraView(lookat=(0.55, 0.0, 1.0), distance=1.62, azimuth=74.0, elevation=-13.0)


def _geom(body: Any, spec: Any, kind: str, **kwargs: Any) -> Any:
    """A part on ``body``: a StaticBatch (scenery) or an MjSpec body (moving parts)."""
    if isinstance(body, StaticBatch):
        return body.add(kind, **kwargs)
    return add_shape(spec, body, kind, **kwargs)


def _add_environment(spec: Any) -> None:
    world = room = StaticBatch(spec, spec.worldbody, "room")
    # Floor and walls are thin boxes: MuJoCo draws planes as fine grids, slow on a CPU.
    _geom(
        world,
        spec,
        "box",
        name="floor",
        size=[3, 3, 0.01],
        pos=[0.5, 0, -0.01],
        rgba=[0.72, 0.72, 0.70, 1],
    )
    # Walls close the room behind the scene; a clear black background reads as a void.
    walls = StaticBatch(spec, spec.worldbody, "wall")
    _geom(
        walls,
        spec,
        "box",
        name="back_wall",
        size=[3, 0.01, 1.6],
        pos=[0.5, 1.6, 1.6],
        rgba=[0.86, 0.85, 0.82, 1],
    )
    _geom(
        walls,
        spec,
        "box",
        name="side_wall",
        size=[0.01, 1.6, 1.6],
        pos=[2.2, 0, 1.6],
        rgba=[0.80, 0.82, 0.84, 1],
    )
    # Table: top and four legs. Contacts are checked against the top.
    table_body = spec.worldbody.add_body(name="table", pos=[*TABLE_CENTER, TABLE_TOP_Z])
    table = StaticBatch(spec, table_body, "table")
    _geom(
        table, spec, "box", name="table_top", size=[*TABLE_HALF, 0.02], pos=[0, 0, -0.02], rgba=WOOD
    )
    for sx in (-1, 1):
        for sy in (-1, 1):
            _geom(
                table,
                spec,
                "box",
                name=f"table_leg_{sx}_{sy}".replace("-", "m"),
                size=[0.03, 0.03, (TABLE_TOP_Z - 0.04) / 2],
                pos=[
                    sx * (TABLE_HALF[0] - 0.06),
                    sy * (TABLE_HALF[1] - 0.06),
                    -0.04 - (TABLE_TOP_Z - 0.04) / 2,
                ],
                rgba=WOOD,
            )
    # A light mounting plate under the arm's base, so it reads as bolted on.
    _geom(
        table,
        spec,
        "cylinder",
        name="mount_plate",
        size=[0.09, 0.006],
        pos=[-TABLE_CENTER[0], 0, 0.006 - 0.0005],
        rgba=[0.55, 0.55, 0.58, 1],
    )
    room.finish()
    walls.finish()
    table.finish()


def _add_person(spec: Any) -> None:
    """A seated adult (proportions of a ~1.7 m person) reaching out an open right hand."""
    person = StaticBatch(spec, spec.worldbody.add_body(name="person", pos=[0, 0, 0]), "person")
    seat_x, seat_z = 1.18, 0.46
    # Chair.
    _geom(
        person,
        spec,
        "box",
        name="chair_seat",
        size=[0.22, 0.23, 0.025],
        pos=[seat_x, 0, seat_z - 0.025],
        rgba=CHAIR,
    )
    _geom(
        person,
        spec,
        "box",
        name="chair_back",
        size=[0.025, 0.23, 0.26],
        pos=[seat_x + 0.23, 0, seat_z + 0.26],
        rgba=CHAIR,
    )
    for sx in (-1, 1):
        for sy in (-1, 1):
            _geom(
                person,
                spec,
                "box",
                name=f"chair_leg_{sx}_{sy}".replace("-", "m"),
                size=[0.018, 0.018, (seat_z - 0.05) / 2],
                pos=[seat_x + sx * 0.19, sy * 0.2, (seat_z - 0.05) / 2],
                rgba=CHAIR,
            )
    # Body.
    _geom(
        person,
        spec,
        "ellipsoid",
        name="pelvis",
        size=[0.13, 0.17, 0.09],
        pos=[seat_x + 0.05, 0, seat_z + 0.08],
        rgba=TROUSERS,
    )
    _geom(
        person,
        spec,
        "ellipsoid",
        name="torso",
        size=[0.12, 0.19, 0.27],
        pos=[seat_x + 0.07, 0, seat_z + 0.36],
        rgba=SHIRT,
    )
    _geom(
        person,
        spec,
        "capsule",
        name="neck",
        size=[0.045, 0.04],
        pos=[seat_x + 0.07, 0, seat_z + 0.64],
        rgba=SKIN,
    )
    _geom(
        person,
        spec,
        "ellipsoid",
        name="head",
        size=[0.085, 0.075, 0.105],
        pos=[seat_x + 0.06, 0, seat_z + 0.78],
        rgba=SKIN,
    )
    _geom(
        person,
        spec,
        "ellipsoid",
        name="hair",
        size=[0.09, 0.08, 0.07],
        pos=[seat_x + 0.08, 0, seat_z + 0.83],
        rgba=[0.25, 0.17, 0.12, 1],
    )
    # Legs under the table.
    for side, y in (("right", -0.09), ("left", 0.09)):
        _geom(
            person,
            spec,
            "capsule",
            name=f"{side}_thigh",
            size=[0.065, 0],
            fromto=[seat_x + 0.02, y, seat_z + 0.06, seat_x - 0.40, y, seat_z + 0.07],
            rgba=TROUSERS,
        )
        _geom(
            person,
            spec,
            "capsule",
            name=f"{side}_shin",
            size=[0.05, 0],
            fromto=[seat_x - 0.42, y, seat_z + 0.05, seat_x - 0.44, y, 0.06],
            rgba=TROUSERS,
        )
        _geom(
            person,
            spec,
            "box",
            name=f"{side}_shoe",
            size=[0.12, 0.045, 0.03],
            pos=[seat_x - 0.50, y, 0.03],
            rgba=[0.1, 0.1, 0.1, 1],
        )
    # Left arm resting on the table edge.
    shoulder_l = np.array([seat_x + 0.07, 0.2, seat_z + 0.52])
    elbow_l = np.array([seat_x - 0.12, 0.24, TABLE_TOP_Z + 0.05])
    wrist_l = np.array([seat_x - 0.36, 0.16, TABLE_TOP_Z + 0.03])
    _geom(
        person,
        spec,
        "capsule",
        name="left_upper_arm",
        size=[0.045, 0],
        fromto=[*shoulder_l, *elbow_l],
        rgba=SHIRT,
    )
    _geom(
        person,
        spec,
        "capsule",
        name="left_forearm",
        size=[0.037, 0],
        fromto=[*elbow_l, *wrist_l],
        rgba=SKIN,
    )
    _geom(
        person,
        spec,
        "ellipsoid",
        name="left_hand",
        size=[0.08, 0.045, 0.02],
        pos=wrist_l + np.array([-0.07, -0.01, -0.005]),
        rgba=SKIN,
    )
    # Right arm reaching toward the robot, the open hand palm up.
    shoulder_r = np.array([seat_x + 0.07, -0.2, seat_z + 0.52])
    elbow_r = np.array([seat_x - 0.2, -0.2, TABLE_TOP_Z + 0.07])
    wrist_r = PERSON_HAND + np.array([0.085, -0.01, 0.0])
    _geom(
        person,
        spec,
        "capsule",
        name="right_upper_arm",
        size=[0.045, 0],
        fromto=[*shoulder_r, *elbow_r],
        rgba=SHIRT,
    )
    _geom(
        person,
        spec,
        "capsule",
        name="right_forearm",
        size=[0.037, 0],
        fromto=[*elbow_r, *wrist_r],
        rgba=SKIN,
    )
    # Palm and four fingers, flat; the thumb points outward (toward -y for a right hand).
    _geom(
        person,
        spec,
        "box",
        name="right_palm",
        size=[0.048, 0.043, 0.012],
        pos=PERSON_HAND,
        rgba=SKIN,
    )
    for i, dy in enumerate((-0.032, -0.011, 0.011, 0.032)):
        length = 0.038 if i in (1, 2) else 0.032
        start = PERSON_HAND + np.array([-0.048, dy, 0.004])
        _geom(
            person,
            spec,
            "capsule",
            name=f"right_finger_{i + 1}",
            size=[0.0095, 0],
            fromto=[*start, *(start + np.array([-length, 0, 0.008]))],
            rgba=SKIN,
        )
    thumb = PERSON_HAND + np.array([-0.01, -0.05, 0.004])
    _geom(
        person,
        spec,
        "capsule",
        name="right_thumb",
        size=[0.011, 0],
        fromto=[*thumb, *(thumb + np.array([-0.03, -0.025, 0.008]))],
        rgba=SKIN,
    )
    person.finish()


def _add_object(spec: Any, hand_body: Any, variant: str) -> None:
    """The held object, rigidly fixed between the fingers at the grip site.

    The grip site's frame (from the hand model) has x along the approach
    direction of the fingers; objects are held crosswise to it.
    """
    grip = hand_body.add_body(name="held_object", pos=[0, -0.0001, -0.159])
    if variant == "marker":
        _geom(
            grip,
            spec,
            "cylinder",
            name="object_main",
            size=[0.0095, 0.065],
            quat=[0.7071068, 0, 0.7071068, 0],
            rgba=[0.95, 0.95, 0.92, 1],
        )
        _geom(
            grip,
            spec,
            "cylinder",
            name="object_cap",
            size=[0.0105, 0.02],
            pos=[0.075, 0, 0],
            quat=[0.7071068, 0, 0.7071068, 0],
            rgba=[0.85, 0.12, 0.1, 1],
        )
    elif variant == "cup":
        _geom(
            grip,
            spec,
            "cylinder",
            name="object_main",
            size=[0.036, 0.047],
            pos=[0, 0, 0.0],
            quat=[0.7071068, 0, 0.7071068, 0],
            rgba=[0.93, 0.93, 0.9, 1],
        )
        _geom(
            grip,
            spec,
            "cylinder",
            name="object_coffee",
            size=[0.031, 0.002],
            pos=[0.046, 0, 0],
            quat=[0.7071068, 0, 0.7071068, 0],
            rgba=[0.3, 0.18, 0.1, 1],
        )
        _geom(
            grip,
            spec,
            "box",
            name="object_handle",
            size=[0.006, 0.006, 0.026],
            pos=[0, 0.0, 0.05],
            rgba=[0.93, 0.93, 0.9, 1],
        )
    elif variant == "spoon":
        _geom(
            grip,
            spec,
            "capsule",
            name="object_main",
            size=[0.006, 0.07],
            pos=[-0.02, 0, 0],
            quat=[0.7071068, 0, 0.7071068, 0],
            rgba=[0.78, 0.8, 0.84, 1],
        )
        _geom(
            grip,
            spec,
            "ellipsoid",
            name="object_bowl",
            size=[0.032, 0.022, 0.008],
            pos=[0.075, 0, 0],
            rgba=[0.8, 0.82, 0.86, 1],
        )
    else:  # pragma: no cover - callers validate first
        raise ValueError(f"unknown JACO variant {variant!r}")


def build_spec(variant: str, *, quality: str = "default") -> mujoco.MjSpec:
    """The MjSpec of the handover scene holding ``variant`` (marker, cup or spoon)."""
    mujoco = headless_mujoco()

    if variant not in VARIANTS:
        raise ValueError(f"unknown JACO variant {variant!r}; choose one of {', '.join(VARIANTS)}")
    folder = kinova_dir()
    spec = mujoco.MjSpec()
    spec.modelname = f"jaco_handover_{variant}"
    set_visual(
        spec,
        quality,
        slices=14,
        stacks=7,
        ambient=0.32,
        specular=0.05,
        haze=(0.95, 0.95, 0.96, 1),
    )
    spec.worldbody.add_light(
        name="key",
        pos=[0.4, -1.6, 2.6],
        dir=[0.0, 0.55, -0.85],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.62, 0.62, 0.6],
        specular=[0.15, 0.15, 0.15],
        castshadow=quality == "high",
    )
    spec.worldbody.add_light(
        name="fill",
        pos=[1.5, 1.5, 2.5],
        dir=[-0.4, -0.4, -0.8],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.3, 0.3, 0.32],
        specular=[0, 0, 0],
        castshadow=False,
    )
    _add_environment(spec)
    _add_person(spec)

    arm = mujoco.MjSpec.from_file(str(folder / "jaco_arm.xml"))
    hand = mujoco.MjSpec.from_file(str(folder / "jaco_hand.xml"))
    _rings_as_meshes(arm)
    arm.site("wristsite").attach_body(hand.body("hand"), "hand_", "")
    _add_object(arm, arm.body("hand_hand"), variant)
    mount = spec.worldbody.add_frame(pos=[0, 0, TABLE_TOP_Z])
    mount.attach_body(arm.body("b_base"), PREFIX, "")
    return spec


def _rings_as_meshes(arm: Any) -> None:
    """Swap the arm's analytic ring cylinders for mesh cylinders of the same size.

    The six grey rings cost as much to draw on a CPU renderer as the rest of
    the arm; the shape (and its contacts, as a convex hull) stays the same.
    """
    mujoco = headless_mujoco()

    from preflab_robots.meshes import cylinder

    for geom in arm.geoms:
        if geom.type != mujoco.mjtGeom.mjGEOM_CYLINDER:
            continue
        vertices, faces = cylinder(float(geom.size[0]), float(geom.size[1]), segments=20)
        mesh_name = f"mesh_{geom.name}"
        arm.add_mesh(
            name=mesh_name, uservert=vertices.ravel().tolist(), userface=faces.ravel().tolist()
        )
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = mesh_name


@dataclass
class JacoModel:
    """A compiled handover scene with the indices the generator and renderer use."""

    model: Any
    data: Any
    variant: str
    arm_qpos: np.ndarray  # qpos addresses of joint_1..joint_6
    arm_dof: np.ndarray  # dof addresses of joint_1..joint_6
    finger_qpos: np.ndarray
    grip_site: int
    limited: np.ndarray  # bool per arm joint
    ranges: np.ndarray  # (6, 2)

    def set_arm(self, q: np.ndarray) -> None:
        """Put the arm at joint angles ``q`` (radians) with the hand closed on the object."""
        mujoco = headless_mujoco()

        self.data.qpos[self.arm_qpos] = q
        self.data.qpos[self.finger_qpos] = FINGER_CLOSURE[self.variant]
        mujoco.mj_kinematics(self.model, self.data)


def load(variant: str, *, quality: str = "default") -> JacoModel:
    """Compile the scene for ``variant`` and index its arm joints."""
    mujoco = headless_mujoco()

    model = build_spec(variant, quality=quality).compile()
    data = mujoco.MjData(model)
    joints = [model.joint(PREFIX + name) for name in ARM_JOINTS]
    fingers = [model.joint(PREFIX + name) for name in FINGER_JOINTS]
    jaco = JacoModel(
        model=model,
        data=data,
        variant=variant,
        arm_qpos=np.array([int(j.qposadr[0]) for j in joints]),
        arm_dof=np.array([int(j.dofadr[0]) for j in joints]),
        finger_qpos=np.array([int(j.qposadr[0]) for j in fingers]),
        grip_site=int(model.site(PREFIX + "hand_gripsite").id),
        limited=np.array([bool(model.jnt_limited[j.id]) for j in joints]),
        ranges=np.array([model.jnt_range[j.id] for j in joints], dtype=float),
    )
    return jaco
