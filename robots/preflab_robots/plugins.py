"""PrefLab's own domain plug-ins, registered through the ``preflab.domains`` entry points.

They are found exactly like a lab's plug-in (see :mod:`preflab.domains.plugins`
and docs/own-robot.md): the clip service asks the plug-in a domain file names
for its clip source, so nothing chooses a renderer by a robot's name.
"""

from __future__ import annotations

from preflab.domains.plugins import DomainPlugin

JACO_HANDOVER = DomainPlugin(
    name="jaco-handover",
    description="Kinova JACO handing over an object (MuJoCo); build with `preflab robots build`",
    clip_renderer="preflab_robots.sources:robot_clips",
    inspector="viser",
)

BLOSSOM_GESTURE = DomainPlugin(
    name="blossom-gesture",
    description="Blossom's emotional gestures (MuJoCo); build with `preflab robots build`",
    clip_renderer="preflab_robots.sources:robot_clips",
    inspector="viser",
)

MUJOCO_MODEL = DomainPlugin(
    name="mujoco-model",
    description="a lab's own MuJoCo model posed along imported joint trajectories "
    "(`preflab domains import NAME --trajectories ... --mjcf ...`)",
    clip_renderer="preflab_robots.sources:mjcf_clips",
    inspector="viser",
)

LUNAR_LANDER = DomainPlugin(
    name="lunar-lander",
    description="RQ2 Lunar Lander landings replayed in gymnasium (`preflab domains build`)",
    clip_renderer="preflab_robots.rq2.clips:lander_clips",
    clip_arrays=("actions", "lengths", "trajectories"),
)

DRIVING = DomainPlugin(
    name="driving",
    description="RQ2 highway driving drawn top-down (`preflab domains build`)",
    clip_renderer="preflab_robots.rq2.clips:driving_clips",
)
