"""Reading and writing domain files (``<name>.npz``).

The format is the contract between the robots package (which writes the
JACO and Blossom domains) and the server (which only reads ``features``,
``metadata`` and, for a ``live`` domain, ``parameters``; it never loads
``trajectories`` and never imports MuJoCo). A domain with media files keeps
them in a folder beside the file (``metadata["media"]``, see
:mod:`preflab.domains.stimuli`).
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from preflab.domains.model import Domain
from preflab.domains.stimuli import check_stimulus_metadata, media_file_name
from preflab.enums import StimulusKind
from preflab.errors import DomainError

_REQUIRED_METADATA = ("name", "dim", "n_items", "variants", "synthetic", "has_clips")
# The newest domain-file format this server reads (preflab_robots.domain.FORMAT_VERSION).
_FORMAT_VERSION = 1
# Features are scaled into the unit ball; allow for float rounding of the scaling.
_BALL_TOLERANCE = 1e-6


def read_domain_file(path: Path) -> Domain:
    """Read and check one domain file; every problem raises :class:`DomainError` naming it."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            if "features" not in npz.files or "metadata" not in npz.files:
                missing = [k for k in ("features", "metadata") if k not in npz.files]
                raise DomainError(f"{path}: missing array(s) {missing} (has {npz.files})")
            features = npz["features"]
            raw_metadata = npz["metadata"]
            parameters = npz["parameters"] if "parameters" in npz.files else None
    except DomainError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise DomainError(f"{path}: not a readable .npz file ({exc})") from None

    if raw_metadata.shape != () or raw_metadata.dtype.kind != "U":
        raise DomainError(
            f"{path}: metadata must be a 0-d unicode array holding JSON, "
            f"got dtype {raw_metadata.dtype} shape {raw_metadata.shape}"
        )
    try:
        metadata = json.loads(str(raw_metadata[()]))
    except json.JSONDecodeError as exc:
        raise DomainError(f"{path}: metadata is not valid JSON ({exc})") from None
    if not isinstance(metadata, dict):
        raise DomainError(f"{path}: metadata must be a JSON object")
    version = metadata.get("format_version", 1)
    if not isinstance(version, int) or version > _FORMAT_VERSION:
        raise DomainError(
            f"{path}: domain-file format version {version!r} is newer than this server reads "
            f"(up to {_FORMAT_VERSION}); update PrefLab or rebuild the domain with it"
        )
    missing = [key for key in _REQUIRED_METADATA if key not in metadata]
    if missing:
        raise DomainError(f"{path}: metadata lacks {missing}")

    if features.ndim != 2 or features.dtype.kind != "f":
        raise DomainError(
            f"{path}: features must be a 2-D float array (n, d), "
            f"got dtype {features.dtype} shape {features.shape}"
        )
    n, d = features.shape
    if n < 2 or d < 1:
        raise DomainError(f"{path}: features shape {features.shape} is too small")
    if not np.all(np.isfinite(features)):
        raise DomainError(f"{path}: features hold NaN or infinite values")
    norms = np.linalg.norm(features, axis=1)
    if norms.max() > 1.0 + _BALL_TOLERANCE:
        row = int(norms.argmax())
        raise DomainError(
            f"{path}: features must lie in the unit ball; row {row} has norm {norms[row]:.6f}"
        )
    name = metadata["name"]
    if name != path.stem:
        raise DomainError(f"{path}: metadata name {name!r} differs from the file name")
    if metadata["dim"] != d or metadata["n_items"] != n:
        raise DomainError(
            f"{path}: metadata says dim={metadata['dim']}, n_items={metadata['n_items']} "
            f"but features have shape {features.shape}"
        )
    variants = metadata["variants"]
    if not isinstance(variants, list) or not all(isinstance(v, str) for v in variants):
        raise DomainError(f"{path}: metadata variants must be a list of strings")
    check_stimulus_metadata(metadata, str(path))
    live = metadata.get("stimulus_kind") == StimulusKind.live
    check_live_parameters(metadata, parameters, str(path))
    media_dir = None
    if metadata.get("media") is not None:
        media_dir = path.parent / str(metadata["media"]["directory"])
        check_media_files(metadata, media_dir, str(path))
    return Domain(
        name=name,
        features=features.astype(np.float64),
        metadata=metadata,
        source=str(path),
        parameters=parameters.astype(np.float64) if live and parameters is not None else None,
        media_dir=media_dir,
    )


def check_live_parameters(metadata: dict[str, Any], parameters: Any, where: str) -> None:
    """A live domain has finite parameters, one row per item, named if names are given."""
    if metadata.get("stimulus_kind") != StimulusKind.live:
        return
    n = int(metadata["n_items"])
    if parameters is None or parameters.ndim != 2 or len(parameters) != n:
        shape = None if parameters is None else parameters.shape
        raise DomainError(
            f"{where}: a live domain needs a parameters array with one row per item "
            f"({n}), got {shape}"
        )
    if parameters.dtype.kind not in "iuf" or not np.all(np.isfinite(parameters)):
        raise DomainError(f"{where}: live parameters must be finite numbers")
    names = (metadata.get("live") or {}).get("parameter_names")
    if names is not None and len(names) != parameters.shape[1]:
        raise DomainError(
            f"{where}: live.parameter_names names {len(names)} parameters but the "
            f"parameters array has {parameters.shape[1]} columns"
        )


def check_media_files(metadata: dict[str, Any], media_dir: Path, where: str) -> None:
    """Every item's media file is present (their digest is checked when they are imported)."""
    if not media_dir.is_dir():
        raise DomainError(f"{where}: its media folder {media_dir} is missing")
    n = int(metadata["n_items"])
    missing = [i for i in range(n) if not (media_dir / media_file_name(metadata, i)).is_file()]
    if missing:
        shown = ", ".join(media_file_name(metadata, i) for i in missing[:5])
        more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
        raise DomainError(
            f"{where}: {len(missing)} media file(s) missing in {media_dir}: {shown}{more}"
        )


def write_domain_file(domain: Domain, path: Path) -> Path:
    """Write ``domain`` as a domain file (atomically: a reader never sees half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {
        "features": np.asarray(domain.features, dtype=np.float64),
        "metadata": np.array(json.dumps(domain.metadata)),
    }
    if domain.parameters is not None:
        arrays["parameters"] = np.asarray(domain.parameters, dtype=np.float64)
    tmp = path.with_name(f".{path.stem}.tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)
    return path
