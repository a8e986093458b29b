"""A PrefLab domain plug-in: colour swatches, one PNG per item, features = their colour.

The package ships ``images/<id>.png`` and ``features.npy`` (one row per
item, already in the unit ball); PrefLab finds it through the entry point in
pyproject.toml and registers the domain ``colour-swatches``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from preflab.domains.plugins import DomainPlugin, media_domain

HERE = Path(__file__).parent


def load():
    return media_domain(
        "colour-swatches",
        features=np.load(HERE / "features.npy"),
        kind="image",
        media_dir=HERE / "images",
        file_pattern="{id}.png",
        description="Colour swatches: which colour would you paint the robot?",
    )


PLUGIN = DomainPlugin(name="colour-swatches", description="colour swatches (PNG)", load=load)
