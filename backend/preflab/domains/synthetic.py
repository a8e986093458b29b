"""Synthetic domains: seeded points uniform in the d-dimensional unit ball.

They stand in for robot domains in tests and demos. They have no trajectories
and no clips, and they say so: their names start with ``synthetic-`` and their
metadata has ``"synthetic": true``.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
from numpy.typing import NDArray

from preflab.domains.model import Domain

DEFAULT_N_ITEMS = 1500
BUILTIN_DIMS = (4, 6)  # the paper's JACO (4-D) and Blossom (6-D) representation sizes
_BUILTIN = re.compile(r"^synthetic-d([1-9][0-9]?)$")


def uniform_ball(n: int, dim: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """``n`` points uniform in the unit ball: a uniform direction times radius ``u ** (1/d)``."""
    directions = rng.standard_normal((n, dim))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = rng.random(n) ** (1.0 / dim)
    points: NDArray[np.float64] = directions * radii[:, None]
    return points


def synthetic_domain(
    dim: int, *, n_items: int = DEFAULT_N_ITEMS, seed: int | None = None, name: str | None = None
) -> Domain:
    """A synthetic domain; without ``seed`` the seed is ``dim`` (the built-in domains)."""
    if not 1 <= dim <= 99:
        raise ValueError(f"dim must be in 1..99, got {dim}")
    if n_items < 2:
        raise ValueError(f"n_items must be at least 2, got {n_items}")
    seed = dim if seed is None else seed
    name = name or f"synthetic-d{dim}"
    features = uniform_ball(n_items, dim, np.random.default_rng(seed))
    metadata: dict[str, Any] = {
        "name": name,
        "dim": dim,
        "n_items": n_items,
        "variants": [],
        "synthetic": True,
        "has_clips": False,
        "robot": None,
        "description": (
            f"Synthetic: {n_items} seeded points uniform in the {dim}-D unit ball "
            f"(seed {seed}); no robot, no clips."
        ),
        "duration_s": None,
        "frame_rate": None,
        "joint_names": None,
        "seed": seed,
        "representation": {"kind": "synthetic-uniform-ball", "reconstruction_error": None},
    }
    return Domain(name=name, features=features, metadata=metadata, source="built-in")


def builtin_dim(name: str) -> int | None:
    """The dimension of a built-in synthetic domain name (``synthetic-d6`` -> 6), else None."""
    match = _BUILTIN.match(name)
    return int(match.group(1)) if match else None
