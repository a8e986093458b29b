"""Domain files: the contract between the robots package and the study server.

A domain is one ``<name>.npz`` (loaded with ``allow_pickle=False``) holding
``features`` (n, d) float64 in the unit ball, ``trajectories`` (n, T, J)
float64, optional ``parameters`` (n, p) (the generator's sampled parameters,
named in the metadata) and ``metadata``, a 0-d unicode array holding one JSON
object (see :data:`REQUIRED_METADATA`). Reading needs numpy only.

Files are written byte-for-byte deterministically (fixed zip timestamps, no
build times in the metadata), so the same seed gives the same file.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

FORMAT_VERSION = 1
REQUIRED_METADATA = (
    "name", "dim", "n_items", "variants", "synthetic", "has_clips", "robot", "description",
    "duration_s", "frame_rate", "joint_names", "seed", "representation",
)  # fmt: skip


class DomainFileError(ValueError):
    """A domain file is missing, unreadable or breaks the format."""


@dataclass
class Domain:
    features: np.ndarray
    trajectories: np.ndarray | None
    metadata: dict[str, Any]
    parameters: np.ndarray | None = None

    @property
    def name(self) -> str:
        return str(self.metadata["name"])

    @property
    def variants(self) -> list[str]:
        return list(self.metadata["variants"])

    @property
    def n_items(self) -> int:
        return int(self.metadata["n_items"])


def validate(domain: Domain) -> None:
    """Raise :class:`DomainFileError` naming the first way ``domain`` breaks the format."""
    meta = domain.metadata
    missing = [k for k in REQUIRED_METADATA if k not in meta]
    if missing:
        raise DomainFileError(f"metadata lacks {', '.join(missing)}")
    f = domain.features
    if f.ndim != 2 or f.dtype != np.float64:
        raise DomainFileError(f"features must be float64 (n, d), got {f.dtype} {f.shape}")
    if f.shape != (meta["n_items"], meta["dim"]):
        raise DomainFileError(
            f"features shape {f.shape} disagrees with n_items={meta['n_items']}, dim={meta['dim']}"
        )
    if not np.all(np.isfinite(f)) or np.max(np.linalg.norm(f, axis=1)) > 1.0 + 1e-9:
        raise DomainFileError("features must be finite and lie within the unit ball")
    t = domain.trajectories
    if t is not None:
        if t.ndim != 3 or len(t) != len(f) or t.dtype != np.float64:
            raise DomainFileError(f"trajectories must be float64 (n, T, J), got {t.shape}")
        if len(meta["joint_names"]) != t.shape[2]:
            raise DomainFileError("joint_names must name every joint of the trajectories")
    if not meta["variants"] or len(set(meta["variants"])) != len(meta["variants"]):
        raise DomainFileError("variants must be a non-empty list of distinct names")


def _array_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    # np.ascontiguousarray would turn the 0-d metadata array into 1-d.
    array = array if array.flags.c_contiguous else array.copy(order="C")
    np.lib.format.write_array(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def write(path: Path, domain: Domain) -> Path:
    """Write ``domain`` to ``path`` atomically (a reader never sees half a file)."""
    validate(domain)
    arrays: dict[str, np.ndarray] = {"features": domain.features}
    if domain.trajectories is not None:
        arrays["trajectories"] = domain.trajectories
    if domain.parameters is not None:
        arrays["parameters"] = domain.parameters
    meta = {**domain.metadata, "format_version": FORMAT_VERSION}
    arrays["metadata"] = np.array(json.dumps(meta, sort_keys=True, indent=1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for key in sorted(arrays):
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, _array_bytes(arrays[key]))
    os.replace(partial, path)
    return path


def read(path: Path, *, trajectories: bool = True) -> Domain:
    """Load and validate a domain file."""
    path = Path(path)
    if not path.is_file():
        raise DomainFileError(f"no domain file at {path}")
    try:
        with np.load(path, allow_pickle=False) as npz:
            meta = json.loads(str(npz["metadata"][()]))
            features = np.asarray(npz["features"])
            traj = (
                np.asarray(npz["trajectories"]) if trajectories and "trajectories" in npz else None
            )
            params = np.asarray(npz["parameters"]) if "parameters" in npz else None
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as error:
        raise DomainFileError(f"{path} is not a readable domain file: {error}") from error
    domain = Domain(features=features, trajectories=traj, metadata=meta, parameters=params)
    try:
        validate(domain)
    except DomainFileError as error:
        raise DomainFileError(f"{path}: {error}") from error
    return domain


def path_for(domains_dir: Path, name: str) -> Path:
    return Path(domains_dir) / f"{name}.npz"
