"""PrefLab's robots: the JACO handover and Blossom gesture domains.

The package builds MuJoCo scenes of both robots, generates their trajectory
datasets, learns their representation spaces, writes domain files
(``<name>.npz``) and renders the video clips participants rank. The study
server reaches it only through the domain files and
:class:`preflab_robots.clips.ClipService`; nothing here imports the web layers.

Importing this package is cheap: MuJoCo, scikit-learn and viser are imported
inside the functions that need them.
"""

from __future__ import annotations

#: Bumped whenever a change alters the pixels of a rendered clip, so that the
#: content-addressed clip cache never serves a clip drawn by older code.
RENDERER_VERSION = "1"

DOMAIN_NAMES: tuple[str, ...] = ("jaco-handover", "blossom-gesture")
