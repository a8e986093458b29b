"""The paper's four RQ2 simulation domains, built as PrefLab domain files.

``lunar-lander``, ``driving``, ``robot-face`` and ``robot-voice`` (the
paper's "Performance Across Representation Spaces"). Each module generates
its items and their 4-D representation; :func:`build` scales the
representation into the unit ball and writes ``<out>/<name>.npz``, the same
format the study server registers (see ``preflab_robots.domain``).

They live beside the JACO and Blossom builders rather than in the server's
``preflab.domains``: like those, they are offline generators with heavy
dependencies (Box2D, pyribs, torch, espeak-ng, resemblyzer, pylips) that the
server never imports; the server reads only the files they write.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from pathlib import Path

from preflab_robots import representation
from preflab_robots.rq2.base import (
    Built,
    MissingDependency,
    NullProgress,
    Progress,
    finish,
    sidecar_dir,
)

GENERATOR_VERSION = 1  # bumped when the same seed would generate different items


@dataclass(frozen=True)
class Rq2Domain:
    name: str
    title: str  # the paper's name for it
    module: str
    default_n: int
    min_n: int  # the smallest build that still exercises every stage
    stimulus: str  # what a participant would be shown


DOMAINS = {
    d.name: d
    for d in (
        Rq2Domain("lunar-lander", "Lunar Lander", "lander", 1000, 12, "video"),
        Rq2Domain("driving", "Driving", "driving", 1000, 12, "video"),
        Rq2Domain("robot-face", "Robot Face Design", "face", 1000, 12, "image"),
        Rq2Domain("robot-voice", "Robot Voice Design", "voice", 1000, 12, "audio"),
    )
}


def get(name: str) -> Rq2Domain:
    try:
        return DOMAINS[name]
    except KeyError:
        raise KeyError(f"unknown RQ2 domain {name!r}; known: {', '.join(DOMAINS)}") from None


def build(
    name: str,
    *,
    seed: int,
    out_dir: Path,
    n_items: int | None = None,
    jobs: int = 1,
    scaling: str = representation.DEFAULT_SCALING,
    progress: Progress | None = None,
) -> Built:
    """Generate and write the RQ2 domain ``name``; deterministic in ``seed``."""
    spec = get(name)
    n = spec.default_n if n_items is None else n_items
    if n < spec.min_n:
        raise ValueError(f"{name} needs at least {spec.min_n} items, not {n}")
    if seed < 0:
        raise ValueError("seed must be non-negative")
    module = importlib.import_module(f"preflab_robots.rq2.{spec.module}")
    started = time.perf_counter()
    generated = module.generate(n, seed=seed, jobs=jobs, progress=progress or NullProgress())
    generated.metadata["generation"]["version"] = GENERATOR_VERSION
    generated.metadata.setdefault("paper_domain", spec.title)
    generated.seconds["build_s"] = time.perf_counter() - started
    return finish(name=name, generated=generated, seed=seed, out_dir=out_dir, scaling=scaling)


__all__ = ["DOMAINS", "Built", "MissingDependency", "Rq2Domain", "build", "get", "sidecar_dir"]
