"""What every RQ2 domain builder shares: progress, dependency checks, scaling and writing.

A builder returns :class:`Generated` (its items' raw 4-D representation, what
a later renderer needs to show each item, and facts for the metadata);
:func:`finish` scales the representation into the unit ball, assembles the
metadata and writes the domain file (plus any sidecar files, e.g. WAVs).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from preflab_robots import domain as domain_file
from preflab_robots import representation

DIM = 4  # the paper's RQ2 domains are all 4-D


class MissingDependency(RuntimeError):
    """A package or program a builder needs is not installed; the message says how to get it."""


class Progress(Protocol):
    def stage(self, name: str, total: int) -> None: ...

    def advance(self, n: int = 1) -> None: ...


class NullProgress:
    def stage(self, name: str, total: int) -> None:
        pass

    def advance(self, n: int = 1) -> None:
        pass


EXTRA_HINT = (
    "install the optional extra: .venv/bin/pip install torch==2.13.0 && "
    ".venv/bin/pip install -e '.[dev,rq2]' (make test does both)"
)


def require_modules(domain: str, *modules: str) -> None:
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise MissingDependency(
            f"{domain} needs the Python package(s) {', '.join(missing)}: {EXTRA_HINT}"
        )


def require_program(domain: str, program: str, debian_package: str) -> str:
    path = shutil.which(program)
    if path is None:
        raise MissingDependency(
            f"{domain} needs the program {program!r}: apt-get install {debian_package} "
            "(make system-packages installs it)"
        )
    return path


@dataclass
class Generated:
    """One built collection before scaling (rows are items)."""

    codes: np.ndarray  # (n, 4) the representation, unscaled
    metadata: dict[str, Any]  # domain-specific keys (robot, description, stimulus, ...)
    trajectories: np.ndarray | None = None  # (n, T, J) float64
    parameters: np.ndarray | None = None  # (n, p) what was sampled or searched per item
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    sidecar: dict[str, bytes] = field(default_factory=dict)  # file name -> bytes, one per item
    # Stage timings, reported by the command; never in the metadata (files stay byte-identical).
    seconds: dict[str, float] = field(default_factory=dict)


@dataclass
class Built:
    path: Path
    domain: domain_file.Domain
    seconds: dict[str, float]


def sidecar_dir(out_dir: Path, name: str) -> Path:
    """Where a domain's per-item files live: ``<out>/<name>.files/`` beside ``<name>.npz``."""
    return Path(out_dir) / f"{name}.files"


def finish(
    *,
    name: str,
    generated: Generated,
    seed: int,
    out_dir: Path,
    scaling: str,
) -> Built:
    """Scale ``generated.codes`` into the unit ball and write the domain (and sidecar files)."""
    features, scaling_info = representation.scale_into_ball(generated.codes, scaling=scaling)
    meta = dict(generated.metadata)
    rep = dict(meta.pop("representation"))
    rep["dim"] = DIM
    rep["scaling"] = scaling_info
    metadata: dict[str, Any] = {
        "name": name,
        "dim": DIM,
        "n_items": len(features),
        "variants": [],
        "synthetic": False,
        "has_clips": False,  # a domain with clips or media says so in its own metadata
        "seed": int(seed),
        "representation": rep,
        "frame_rate": None,
        "duration_s": None,
        "joint_names": None,
        **meta,
    }
    if generated.sidecar:
        files = _write_sidecar(sidecar_dir(out_dir, name), generated.sidecar)
        metadata["stimulus"] = {**metadata["stimulus"], "files": files}
        if metadata.get("stimulus_kind") in ("video", "image", "audio"):
            # The per-item files are what the study serves (see preflab.domains.stimuli).
            names = sorted(generated.sidecar)
            extension = names[0].rsplit(".", 1)[-1]
            width = len(names[0].rsplit(".", 1)[0])
            metadata["media"] = {
                "directory": files["directory"],
                "file_pattern": f"{{id:0{width}d}}.{extension}",
                "extension": extension,
                "count": files["count"],
                "sha256": files["sha256"],
            }
    built = domain_file.Domain(
        features=features.astype(np.float64),
        trajectories=generated.trajectories,
        metadata=metadata,
        parameters=generated.parameters,
        extras=generated.extras,
    )
    path = domain_file.write(domain_file.path_for(out_dir, name), built)
    return Built(path=path, domain=built, seconds=generated.seconds)


def _write_sidecar(folder: Path, files: dict[str, bytes]) -> dict[str, Any]:
    """Write the per-item files into ``folder`` (replaced whole); return what metadata records."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    partial = folder.with_name(f".{folder.name}.{os.getpid()}.partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir()
    digest = hashlib.sha256()
    for file_name in sorted(files):
        data = files[file_name]
        (partial / file_name).write_bytes(data)
        digest.update(file_name.encode() + b"\0" + data)
    old = folder.with_name(f".{folder.name}.{os.getpid()}.old")
    if folder.exists():
        folder.rename(old)
    partial.rename(folder)
    shutil.rmtree(old, ignore_errors=True)
    return {
        "directory": folder.name,  # relative to the domain file's folder
        "count": len(files),
        "sha256": digest.hexdigest(),  # over sorted (name, bytes) pairs
    }
