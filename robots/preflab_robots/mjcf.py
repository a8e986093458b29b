"""A lab's own MuJoCo model as a clip scene: joints posed along imported trajectories.

``preflab domains import NAME --trajectories FILE --mjcf MODEL.xml --joints ...``
copies the model's folder (the XML and the meshes and textures it names)
beside the domain file and records in the metadata::

    "mjcf": {"directory": "<name>.files", "model": "model/<file>.xml", "joints": [...],
             "camera": {...} | null, "camera_name": "..." | null,
             "sha256": "<digest of the copied folder>"}

Clips are drawn by PrefLab's renderer (:mod:`preflab_robots.render`) from a
free camera given on the command line, or from a camera of the model itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from preflab_robots.gl import headless_mujoco
from preflab_robots.jaco.scene import CameraView
from preflab_robots.render import ModelCamera
from preflab_robots.robots import Scene

#: Joint types a trajectory column can drive: one qpos value each (hinge: rad, slide: m).
SCALAR_JOINTS = {"hinge": 3, "slide": 2}  # mjtJoint values
# Room for the largest clip size the renderer allows (RenderSettings' bounds).
MAX_OFFSCREEN = (1920, 1080)


class MjcfError(ValueError):
    """The model cannot be loaded or does not have what the import asks of it."""


@dataclass(frozen=True)
class ModelFacts:
    """What an import checks of a model: its joints' addresses and ranges, its cameras."""

    qpos: np.ndarray  # qpos address per named joint
    ranges: list[tuple[float, float] | None]  # None for an unlimited joint
    cameras: list[str]


def load_model(path: Path) -> Any:
    mujoco = headless_mujoco()
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:  # MuJoCo raises ValueError with the parser's message
        raise MjcfError(f"{path}: MuJoCo cannot load this model: {exc}") from None
    # Clips can be larger than the model's default 640x480 off-screen buffer.
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), MAX_OFFSCREEN[0])
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), MAX_OFFSCREEN[1])
    return model


def model_facts(model: Any, joints: list[str], where: str) -> ModelFacts:
    """The named joints' qpos addresses; MjcfError naming every joint that cannot be driven."""
    mujoco = headless_mujoco()
    problems = []
    qpos, ranges = [], []
    for name in joints:
        joint_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if joint_id < 0:
            problems.append(f"no joint {name!r}")
            continue
        kind = int(model.jnt_type[joint_id])
        if kind not in SCALAR_JOINTS.values():
            problems.append(f"joint {name!r} is not a hinge or slide joint (free and ball joints "
                            "take several values)")  # fmt: skip
            continue
        qpos.append(int(model.jnt_qposadr[joint_id]))
        limited = bool(model.jnt_limited[joint_id])
        lo, hi = (float(v) for v in model.jnt_range[joint_id])
        ranges.append((lo, hi) if limited else None)
    if problems:
        known = [model.joint(i).name for i in range(model.njnt)]
        raise MjcfError(f"{where}: {'; '.join(problems)} (the model's joints: {known})")
    cameras = [model.camera(i).name for i in range(model.ncam)]
    return ModelFacts(np.array(qpos, dtype=int), ranges, cameras)


@dataclass(frozen=True)
class MjcfScene:
    """An imported model as the clip renderer's scene domain (see ``sources.SceneClips``)."""

    name: str
    model_path: Path
    joints: tuple[str, ...]
    duration_s: float
    interpolation: str
    camera: CameraView | None
    camera_name: str | None

    @classmethod
    def from_metadata(cls, metadata: dict[str, Any], folder: Path) -> MjcfScene:
        mjcf = metadata["mjcf"]
        media = Path(folder) / str(mjcf["directory"])
        camera = mjcf.get("camera")
        return cls(
            name=str(metadata["name"]),
            model_path=media / str(mjcf["model"]),
            joints=tuple(mjcf["joints"]),
            duration_s=float(metadata["duration_s"]),
            interpolation=str(metadata["interpolation"]),
            camera=CameraView(
                lookat=tuple(camera["lookat"]),
                distance=float(camera["distance"]),
                azimuth=float(camera["azimuth"]),
                elevation=float(camera["elevation"]),
            )
            if camera
            else None,
            camera_name=mjcf.get("camera_name"),
        )

    def load_scene(self, variant: str, *, quality: str = "default") -> Scene:
        del variant, quality  # one scene: an imported model has no variants of its own
        mujoco = headless_mujoco()
        model = load_model(self.model_path)
        facts = model_facts(model, list(self.joints), str(self.model_path))
        data = mujoco.MjData(model)
        view: Any
        if self.camera is not None:
            view = self.camera
        else:
            camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera_name)
            if camera_id < 0:
                raise MjcfError(f"{self.model_path}: no camera {self.camera_name!r}")
            view = ModelCamera(int(camera_id))

        def show(state: np.ndarray) -> None:
            data.qpos[facts.qpos] = state
            mujoco.mj_forward(model, data)

        return Scene(model, data, view, None, show)
