"""Reading and writing domain files (``<name>.npz``).

The format is the contract between the robots package (which writes the
JACO and Blossom domains) and the server (which only reads ``features``,
``metadata`` and, for a ``live`` domain, ``parameters``; it never loads
``trajectories`` and never imports MuJoCo). A domain with media files keeps
them in a folder beside the file (``metadata["media"]``, see
:mod:`preflab.domains.stimuli`).

A domain file may come from anywhere (a download, a colleague) and every server
worker reads every one at start, so a file is judged before numpy reads it: a
``.npz`` is a zip archive, where a few megabytes can inflate to gigabytes, and
a ``.npy`` header alone decides how much numpy allocates (:func:`check_npz`,
:func:`read_npy_header`; ``preflab domains import`` checks its inputs with
them too).
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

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

# The most one array of a domain file may hold once read, and all of them together.
# The largest domain PrefLab builds, lunar-lander at its default 1000 items, holds
# 38 MB of trajectories (1000 x 600 states x 8 float64) and about 45 MB in all; the
# limits leave room for builds ten times larger, and keep a hostile file (the attack
# report's: 3.2 GB inflated from 3.2 MB) from taking a worker's memory. Read when a
# file is checked, so a test may lower them.
MAX_ARRAY_BYTES = 512 * 2**20
MAX_DOMAIN_BYTES = 2**30
# Room for a .npy header (numpy refuses headers over 10,000 bytes) beside its data.
_NPY_HEADER_ROOM = 16 * 1024
# bool, integers, floats and text (the metadata): no Python objects (numpy would
# unpickle them), records or dates, which no domain array is.
_PLAIN_KINDS = "biufSU"


@dataclass(frozen=True)
class ArrayHeader:
    """What a .npy header declares: enough to judge an array before numpy allocates it."""

    shape: tuple[int, ...]
    dtype: np.dtype[Any]

    @property
    def nbytes(self) -> int:
        return math.prod(self.shape) * self.dtype.itemsize


def byte_size(n: int) -> str:
    """``n`` bytes for a researcher: 3.2 GB, 512 MiB (the limits are powers of two)."""
    for unit, binary in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= binary:
            if n % binary == 0:
                return f"{n // binary} {unit}"
            break
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


def read_npy_header(stream: IO[bytes], where: str, *, stored_bytes: int) -> ArrayHeader:
    """The header of the .npy array at the start of ``stream`` (``stored_bytes`` long in
    all), checked: a plain dtype, at most :data:`MAX_ARRAY_BYTES` of data, and no more
    data than the stream holds. Raises :class:`DomainError` naming ``where``."""
    try:
        version = np.lib.format.read_magic(stream)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(stream)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(stream)
        else:
            # Version 3.0 exists only for records with non-ASCII field names.
            raise DomainError(
                f"{where}: .npy format version {version[0]}.{version[1]} is not one a domain "
                "array is written in (1.0 or 2.0)"
            )
    except (ValueError, EOFError) as exc:
        raise DomainError(f"{where}: not a .npy array ({exc})") from None
    header = ArrayHeader(tuple(int(n) for n in shape), dtype)
    if dtype.hasobject:
        raise DomainError(f"{where}: holds Python objects; a domain array holds plain numbers")
    if dtype.fields is not None or dtype.subdtype is not None:
        raise DomainError(f"{where}: holds records ({dtype}); a domain array holds plain numbers")
    if dtype.kind not in _PLAIN_KINDS:
        kind = "datetime" if dtype.kind in "mM" else "unsupported"
        raise DomainError(
            f"{where}: holds {kind} values ({dtype}); a domain array holds plain numbers, "
            "true/false or text"
        )
    if any(n < 0 for n in header.shape):
        raise DomainError(f"{where}: not a .npy array (negative shape {header.shape})")
    declared = f"a {header.shape} {dtype} array of {byte_size(header.nbytes)}"
    if header.nbytes > MAX_ARRAY_BYTES:
        raise DomainError(
            f"{where}: declares {declared}, more than the {byte_size(MAX_ARRAY_BYTES)} one "
            "domain array may hold"
        )
    data = stored_bytes - stream.tell()
    if header.nbytes > data:
        raise DomainError(
            f"{where}: declares {declared} but holds only {byte_size(max(data, 0))} of data "
            "(a damaged or forged file)"
        )
    return header


def check_npz(stream: IO[bytes], where: str) -> dict[str, ArrayHeader]:
    """Each array's checked header (by name) in the .npz archive ``stream``, before any is
    read: every member is a .npy array (:func:`read_npy_header`), none inflates to more
    than :data:`MAX_ARRAY_BYTES` and all together to no more than :data:`MAX_DOMAIN_BYTES`
    (sizes as the archive declares them, which is all a reader inflates). Raises
    :class:`DomainError` naming ``where`` and the member."""
    headers: dict[str, ArrayHeader] = {}
    try:
        with zipfile.ZipFile(stream) as archive:
            members = archive.infolist()
            for info in members:
                member = f"{where}: {info.filename}"
                if not info.filename.endswith(".npy"):
                    raise DomainError(
                        f"{member} is not a .npy array; a domain file holds only arrays"
                    )
                if info.file_size > MAX_ARRAY_BYTES + _NPY_HEADER_ROOM:
                    raise DomainError(
                        f"{member} inflates to {byte_size(info.file_size)}, more than the "
                        f"{byte_size(MAX_ARRAY_BYTES)} one domain array may hold"
                    )
                if info.flag_bits & 0x1:
                    raise DomainError(f"{member} is encrypted; a domain file cannot be")
            total = sum(info.file_size for info in members)
            if total > MAX_DOMAIN_BYTES:
                raise DomainError(
                    f"{where}: its arrays inflate to {byte_size(total)} in all, more than the "
                    f"{byte_size(MAX_DOMAIN_BYTES)} a domain file may hold"
                )
            for info in members:
                with archive.open(info) as data:
                    header = read_npy_header(
                        data, f"{where}: {info.filename}", stored_bytes=info.file_size
                    )
                headers[info.filename.removesuffix(".npy")] = header
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, NotImplementedError) as exc:
        raise DomainError(f"{where}: not a readable .npz file ({exc})") from None
    return headers


def read_domain_file(path: Path) -> Domain:
    """Read and check one domain file; every problem raises :class:`DomainError` naming it.

    The arrays' headers are checked first, then the metadata, then the features'
    declared shape against it, so a bad file is refused before its features are read."""
    try:
        # One open file for the check and the read: a file swapped in between is not read.
        with path.open("rb") as handle:
            headers = check_npz(handle, str(path))
            if "features" not in headers or "metadata" not in headers:
                missing = [k for k in ("features", "metadata") if k not in headers]
                raise DomainError(f"{path}: missing array(s) {missing} (has {list(headers)})")
            raw = headers["metadata"]
            if raw.shape != () or raw.dtype.kind != "U":
                raise DomainError(
                    f"{path}: metadata must be a 0-d unicode array holding JSON, "
                    f"got dtype {raw.dtype} shape {raw.shape}"
                )
            handle.seek(0)
            with np.load(handle, allow_pickle=False) as npz:
                metadata = _metadata(str(npz["metadata"][()]), path)
                _check_features_header(headers["features"], metadata, path)
                features = npz["features"]
                parameters = npz["parameters"] if "parameters" in headers else None
    except DomainError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise DomainError(f"{path}: not a readable .npz file ({exc})") from None

    if not np.all(np.isfinite(features)):
        raise DomainError(f"{path}: features hold NaN or infinite values")
    norms = np.linalg.norm(features, axis=1)
    if norms.max() > 1.0 + _BALL_TOLERANCE:
        row = int(norms.argmax())
        raise DomainError(
            f"{path}: features must lie in the unit ball; row {row} has norm {norms[row]:.6f}"
        )
    name = metadata["name"]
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


def _metadata(text: str, path: Path) -> dict[str, Any]:
    """The metadata JSON of the domain file at ``path``, checked on its own."""
    try:
        metadata = json.loads(text)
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
    if metadata["name"] != path.stem:
        raise DomainError(f"{path}: metadata name {metadata['name']!r} differs from the file name")
    return metadata


def _check_features_header(header: ArrayHeader, metadata: dict[str, Any], path: Path) -> None:
    """The features' declared dtype and shape, against the metadata, before they are read."""
    if len(header.shape) != 2 or header.dtype.kind != "f":
        raise DomainError(
            f"{path}: features must be a 2-D float array (n, d), "
            f"got dtype {header.dtype} shape {header.shape}"
        )
    n, d = header.shape
    if n < 2 or d < 1:
        raise DomainError(f"{path}: features shape {header.shape} is too small")
    if metadata["dim"] != d or metadata["n_items"] != n:
        raise DomainError(
            f"{path}: metadata says dim={metadata['dim']}, n_items={metadata['n_items']} "
            f"but features have shape {header.shape}"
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
