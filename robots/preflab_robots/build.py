"""Building a domain file: generate trajectories, learn features, write ``<name>.npz``."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from preflab_robots import domain as domain_file
from preflab_robots import representation, robots

GENERATOR_VERSION = 1  # bumped when the same seed would generate different trajectories


@dataclass
class BuildResult:
    path: Path
    domain: domain_file.Domain
    seconds: dict[str, float]


def build_domain(
    name: str,
    *,
    seed: int,
    out_dir: Path,
    n: int | None = None,
    representation_kind: str = "autoencoder",
    scaling: str = representation.DEFAULT_SCALING,
    progress: Callable[[int], None] | None = None,
) -> BuildResult:
    """Generate, represent and write the domain ``name``; deterministic in ``seed``."""
    robot = robots.get(name)
    n = robot.default_n if n is None else n
    if n <= robot.latent_dim + 1:
        raise ValueError(f"n={n} is too small to learn a {robot.latent_dim}-D representation")
    timings: dict[str, float] = {}
    started = time.perf_counter()
    generated = robot.generate(n, seed=seed, progress=progress)
    trajectories, parameters = generated.trajectories, generated.parameters
    extra: dict[str, Any] = dict(generated.metadata)
    extra["generation"] = {**extra["generation"], "version": GENERATOR_VERSION}
    timings["generate_s"] = time.perf_counter() - started

    started = time.perf_counter()
    rep = representation.learn(
        trajectories, dim=robot.latent_dim, kind=representation_kind, seed=seed, scaling=scaling
    )
    timings["represent_s"] = time.perf_counter() - started

    metadata = {
        "name": robot.name,
        "dim": robot.latent_dim,
        "n_items": len(trajectories),
        "variants": list(robot.variants),
        "synthetic": False,
        "has_clips": True,
        "robot": robot.robot,
        "description": robot.description,
        "duration_s": robot.duration_s,
        "frame_rate": 30,
        "n_states": robot.n_states,
        "state_rate_hz": (robot.n_states - 1) / robot.duration_s,
        "interpolation": robot.interpolation,
        "joint_names": list(robot.joint_names),
        "joint_units": robot.joint_units,
        "seed": int(seed),
        "representation": rep.info,
        # What the study shows for an item: a clip rendered by preflab_robots.clips.
        "stimulus_kind": "video",
        # The plug-in (entry point preflab.domains) whose renderer draws the clips.
        "clip_renderer": robot.name,
        "inspector": "viser",
        "stimulus": {"kind": "video", "renderer": "preflab_robots.clips", "source": "trajectories"},
        **extra,
    }
    built = domain_file.Domain(
        features=rep.features,
        trajectories=trajectories,
        metadata=metadata,
        parameters=parameters,
    )
    path = domain_file.write(domain_file.path_for(out_dir, robot.name), built)
    return BuildResult(path=path, domain=built, seconds=timings)
