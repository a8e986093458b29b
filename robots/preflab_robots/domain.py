"""Domain files: the contract between the robots package and the study server.

A domain is one ``<name>.npz`` (loaded with ``allow_pickle=False``) holding
``features`` (n, d) float64 in the unit ball, ``trajectories`` (n, T, J)
float64 (absent for domains whose items are not motions), optional
``parameters`` (n, p) (the generator's sampled parameters, named in the
metadata), optional further per-item arrays (``extras``: e.g. a replayable
action sequence; any numeric dtype, first axis n) and ``metadata``, a 0-d
unicode array holding one JSON object (see :data:`REQUIRED_METADATA`).
Reading needs numpy and the server's check of a file's array sizes
(:func:`preflab.domains.files.check_npz`), which runs before any array is read.

``metadata["format_version"]`` is written as :data:`FORMAT_VERSION`. Version 1
files without extras or ``stimulus`` metadata are still version 1: every
addition so far is optional, so older readers keep working. A file from a
newer version is refused with an error that says so.

Files are written byte-for-byte deterministically (fixed zip timestamps, no
build times in the metadata), so the same seed gives the same file.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from preflab.domains.files import check_npz
from preflab.errors import DomainError

FORMAT_VERSION = 1
REQUIRED_METADATA = (
    "name", "dim", "n_items", "variants", "synthetic", "has_clips", "robot", "description",
    "duration_s", "frame_rate", "joint_names", "seed", "representation",
)  # fmt: skip


# Members of the .npz that are not extras.
CORE_ARRAYS = ("features", "trajectories", "parameters", "metadata")


class DomainFileError(ValueError):
    """A domain file is missing, unreadable or breaks the format."""


@dataclass
class Domain:
    features: np.ndarray
    trajectories: np.ndarray | None
    metadata: dict[str, Any]
    parameters: np.ndarray | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)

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
    variants = meta["variants"]
    if not isinstance(variants, list) or len(set(variants)) != len(variants):
        raise DomainFileError("variants must be a list of distinct names")
    p = domain.parameters
    if p is not None and (p.ndim != 2 or len(p) != len(f)):
        raise DomainFileError(f"parameters must be (n, p) with n={len(f)}, got {p.shape}")
    for key, array in domain.extras.items():
        if key in CORE_ARRAYS or not key.isidentifier():
            raise DomainFileError(f"extra array name {key!r} is reserved or not an identifier")
        if array.ndim < 1 or len(array) != len(f) or array.dtype.kind not in "biuf":
            raise DomainFileError(
                f"extra array {key!r} must be numeric with one row per item, "
                f"got {array.dtype} {array.shape}"
            )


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
    arrays.update(domain.extras)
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
    """Load and validate a domain file (``trajectories=False`` skips trajectories and extras)."""
    path = Path(path)
    if not path.is_file():
        raise DomainFileError(f"no domain file at {path}")
    try:
        # One open file for the check and the read: a file swapped in between is not read.
        with path.open("rb") as handle:
            _check_sizes(handle, path)
            handle.seek(0)
            with np.load(handle, allow_pickle=False) as npz:
                meta = json.loads(str(npz["metadata"][()]))
                features = np.asarray(npz["features"])
                traj = (
                    np.asarray(npz["trajectories"])
                    if trajectories and "trajectories" in npz
                    else None
                )
                params = np.asarray(npz["parameters"]) if "parameters" in npz else None
                # Extras can be as large as the trajectories, so they load with them.
                extras = {
                    key.removesuffix(".npy"): np.asarray(npz[key])
                    for key in (npz.files if trajectories else ())
                    if key not in CORE_ARRAYS
                }
    except DomainFileError:
        raise
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as error:
        raise DomainFileError(f"{path} is not a readable domain file: {error}") from error
    check_format_version(meta, path)
    domain = Domain(
        features=features, trajectories=traj, metadata=meta, parameters=params, extras=extras
    )
    try:
        validate(domain)
    except DomainFileError as error:
        raise DomainFileError(f"{path}: {error}") from error
    return domain


def _check_sizes(handle: BinaryIO, path: Path) -> None:
    """The server's check of a domain file's arrays before any is read (their sizes and
    dtypes): a .npz is a zip archive, where a few megabytes can inflate to gigabytes."""
    try:
        check_npz(handle, str(path))
    except DomainError as error:
        why = error.message.removeprefix(f"{path}: ")
        raise DomainFileError(f"{path} is not a readable domain file: {why}") from None


def check_format_version(meta: dict[str, Any], path: Path) -> None:
    """Refuse a file written by a newer format than this reader knows."""
    version = meta.get("format_version", 1)
    if not isinstance(version, int) or version < 1:
        raise DomainFileError(f"{path}: format_version {version!r} is not a positive integer")
    if version > FORMAT_VERSION:
        raise DomainFileError(
            f"{path} uses domain-file format version {version}, but this PrefLab reads "
            f"versions up to {FORMAT_VERSION}; update PrefLab or rebuild the domain with it"
        )


def path_for(domains_dir: Path, name: str) -> Path:
    return Path(domains_dir) / f"{name}.npz"
