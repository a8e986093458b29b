"""``preflab domains import``: a lab's own recordings or MuJoCo model as a study domain.

Two sources, one result (a domain file ``<domains>/<name>.npz`` and its folder
``<name>.files/`` beside it, registered by the server like every domain file):

* **Recordings** (:func:`import_recordings`): a feature table (``.npy``,
  ``.csv`` or ``.parquet``; one row per item) and a folder of media files
  (video, image or audio), matched to the items by file name
  (``<item_id>.<ext>``). The media are copied in as ``<row>.<ext>``.
* **A MuJoCo model** (:func:`import_mujoco`): joint trajectories
  (``.npy``, items x states x joints) and the model's XML; the model's
  folder is copied in and PrefLab's clip renderer draws the clips (the
  ``mujoco-model`` plug-in), from a camera given on the command line or
  defined in the model.

Features are either already low-dimensional (used as they are, scaled into
the unit ball if they are not in it) or raw, in which case
``represent="pca"|"autoencoder"`` learns a ``dim``-D representation with the
same code as the robot domains (:mod:`preflab_robots.representation`).

Every problem of the input is collected and reported at once
(:class:`DomainImportError`), and nothing is written unless there is none:
missing, extra, ambiguous or unreadable media, a wrong row count, duplicate
or unusable ids, joints the model lacks.

The input may be a download, so it is read as untrusted: array headers are
checked before numpy allocates what they declare (the limits of domain files,
:func:`preflab.domains.files.read_npy_header`), running out of memory is a
problem like any other, and a symbolic link that leads out of the folder being
imported is refused rather than followed.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import shutil
import subprocess
import wave
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from preflab.domains import files as domain_limits
from preflab.errors import DomainError
from preflab_robots import domain as domain_file
from preflab_robots import representation

KINDS = ("video", "image", "audio")
#: Extensions each kind may be imported as (the server serves exactly these).
EXTENSIONS = {
    "video": ("mp4", "webm"),
    "image": ("png", "jpg", "jpeg", "webp"),
    "audio": ("wav", "mp3", "ogg", "webm"),
}
# Without --represent, more columns than this are taken for raw features.
MAX_DIRECT_DIM = 16
MAX_MODEL_BYTES = 200 * 1024 * 1024
_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")
_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")
SHOWN = 8  # problems of one sort listed by name before "and N more"


class DomainImportError(ValueError):
    """The input cannot become a domain; ``problems`` lists every reason found."""

    def __init__(self, name: str, problems: list[str]) -> None:
        self.problems = problems
        lines = "\n".join(f"  - {p}" for p in problems)
        super().__init__(
            f"cannot import domain {name!r} ({len(problems)} problem"
            f"{'s' if len(problems) != 1 else ''}); nothing was registered:\n{lines}"
        )


@dataclass
class Imported:
    path: Path  # the domain file
    media_dir: Path
    metadata: dict[str, Any]
    notes: list[str] = field(default_factory=list)


def _listing(items: list[str]) -> str:
    shown = ", ".join(items[:SHOWN])
    return shown + (f" and {len(items) - SHOWN} more" if len(items) > SHOWN else "")


_Import = TypeVar("_Import", bound=Callable[..., "Imported"])


def _out_of_memory_is_a_problem(function: _Import) -> _Import:
    """Running out of memory anywhere in an import (``function(name, ...)``) is reported
    like any problem of the input, not as a traceback: the input is simply too large."""

    @functools.wraps(function)
    def guarded(name: str, *args: Any, **kwargs: Any) -> Imported:
        try:
            return function(name, *args, **kwargs)
        except MemoryError:
            raise DomainImportError(
                name,
                ["the input is too large to import: this machine ran out of memory reading "
                 "or learning from it"],
            ) from None  # fmt: skip

    return guarded  # type: ignore[return-value]


def _too_large(path: Path) -> ValueError:
    return ValueError(f"{path}: too large to read: this machine ran out of memory reading it")


def load_npy(path: Path) -> np.ndarray:
    """A .npy array, its header checked before numpy allocates what it declares (the
    limits of domain files); every problem is a ValueError naming ``path``."""
    try:
        with path.open("rb") as handle:
            domain_limits.read_npy_header(
                handle, str(path), stored_bytes=os.fstat(handle.fileno()).st_size
            )
            handle.seek(0)
            array: np.ndarray = np.load(handle, allow_pickle=False)
            return array
    except DomainError as exc:
        raise ValueError(exc.message) from None
    except (ValueError, OSError) as exc:
        raise ValueError(f"{path}: not a readable .npy array ({exc})") from None
    except MemoryError:
        raise _too_large(path) from None


def links_leaving(folder: Path, paths: Iterable[Path]) -> list[str]:
    """The ``paths`` (inside ``folder``) that are symbolic links leading out of it.

    A downloaded folder could link ``take-3.png`` to any file of the researcher's (a
    private photo, a key): following it would copy that file into the domain, where
    participants are served it. A link to a file within the folder is the lab's own
    (two items sharing one recording) and is followed."""
    root = folder.resolve()
    return [
        str(path.relative_to(folder))
        for path in paths
        if path.is_symlink() and not path.resolve().is_relative_to(root)
    ]


# -------------------------------------------------------------------- inputs


def read_table(path: Path) -> tuple[np.ndarray, list[str] | None]:
    """A feature table's numeric rows and, if it has one, its ``item_id`` column.

    ``.npy``: a 2-D numeric array. ``.csv``: comma-separated, an optional header
    row naming the columns (a column ``item_id`` holds the ids). ``.parquet``
    (needs pyarrow): numeric columns, and optionally ``item_id``.
    """
    suffix = path.suffix.lower()
    if not path.is_file():
        raise ValueError(f"no features file {path}")
    try:
        table, ids = _read_table(path, suffix)
    except MemoryError:
        raise _too_large(path) from None
    if table.ndim != 2 or table.dtype.kind not in "biuf":
        raise ValueError(
            f"{path}: features must be a 2-D numeric table (items x columns), got "
            f"{table.dtype} {table.shape}"
        )
    return table.astype(np.float64), ids


def _read_table(path: Path, suffix: str) -> tuple[np.ndarray, list[str] | None]:
    ids: list[str] | None = None
    if suffix == ".npy":
        table = load_npy(path)
    elif suffix == ".csv":
        import csv

        with path.open(newline="") as handle:
            rows = [row for row in csv.reader(handle) if any(cell.strip() for cell in row)]
        if not rows:
            raise ValueError(f"{path}: the file is empty")
        header = None
        try:
            [float(cell) for cell in rows[0]]
        except ValueError:
            header, rows = [cell.strip() for cell in rows[0]], rows[1:]
        if header is not None and "item_id" in header:
            column = header.index("item_id")
            ids = [row[column].strip() for row in rows]
            rows = [row[:column] + row[column + 1 :] for row in rows]
        widths = Counter(len(row) for row in rows)
        if len(widths) > 1:
            raise ValueError(f"{path}: rows have different numbers of columns {dict(widths)}")
        try:
            table = np.array([[float(cell) for cell in row] for row in rows], dtype=np.float64)
        except ValueError as exc:
            raise ValueError(f"{path}: a value is not a number ({exc})") from None
    elif suffix == ".parquet":
        try:
            import pyarrow.parquet as pq
        except ImportError:
            raise ValueError(
                f"{path}: reading .parquet needs pyarrow (pip install pyarrow), "
                "or give the features as .npy or .csv"
            ) from None
        # The footer declares the table's size; like a zip, a parquet file can inflate
        # a few kilobytes of repeated values to gigabytes, so it is judged first.
        footer = pq.read_metadata(path)
        if footer.num_rows * footer.num_columns * 8 > domain_limits.MAX_ARRAY_BYTES:
            raise ValueError(
                f"{path}: {footer.num_rows} rows of {footer.num_columns} columns are more "
                f"than the {domain_limits.byte_size(domain_limits.MAX_ARRAY_BYTES)} of "
                "features a domain may hold"
            )
        frame = pq.read_table(path)
        columns = []
        for name in frame.column_names:
            values = frame.column(name).to_pylist()
            if name == "item_id":
                ids = [str(v) for v in values]
                continue
            try:
                columns.append(np.asarray(values, dtype=np.float64))
            except (TypeError, ValueError):
                raise ValueError(f"{path}: column {name!r} is not numeric") from None
        table = np.column_stack(columns) if columns else np.empty((0, 0))
    else:
        raise ValueError(f"{path}: features must be .npy, .csv or .parquet, not {suffix or '?'}")
    return table, ids


def read_ids(path: Path) -> list[str]:
    """Item ids, one per line (blank lines and surrounding spaces ignored)."""
    if not path.is_file():
        raise ValueError(f"no ids file {path}")
    return [line.strip() for line in path.read_text().splitlines() if line.strip()]


def check_ids(ids: list[str], n_rows: int, problems: list[str], *, rows_of: str) -> None:
    if len(ids) != n_rows:
        problems.append(
            f"wrong row count: {rows_of} has {n_rows} rows but there are {len(ids)} item ids"
        )
    duplicates = sorted(i for i, count in Counter(ids).items() if count > 1)
    if duplicates:
        problems.append(f"duplicate item ids: {_listing(duplicates)}")
    bad = [i for i in ids if not _ID.match(i)]
    if bad:
        problems.append(
            "item ids must be file-name stems (letters, digits, . _ -): "
            + _listing([repr(i) for i in bad])
        )


def check_name(name: str, domains_dir: Path, *, replace: bool, problems: list[str]) -> None:
    if not _NAME.match(name):
        problems.append(f"domain name {name!r}: use lower-case letters, digits, - and _ (up to 64)")
    elif name.startswith("synthetic-"):
        problems.append(f"domain name {name!r}: names starting synthetic- are the built-in ones")
    elif domain_file.path_for(domains_dir, name).exists() and not replace:
        problems.append(
            f"a domain {name!r} already exists in {domains_dir} (pass --replace to replace it; "
            "studies created on it then refuse to continue, as their fingerprint changes)"
        )


def _ffmpeg() -> str:
    from preflab_robots.render import ffmpeg_exe

    return ffmpeg_exe()


def readable(path: Path, kind: str) -> str | None:
    """Why ``path`` is not a playable ``kind`` file, or None if it is."""
    try:
        if kind == "image":
            from PIL import Image

            with Image.open(path) as image:
                image.verify()
            return None
        if path.suffix.lower() == ".wav":
            with wave.open(str(path), "rb") as w:
                if w.getnframes() == 0:
                    return "holds no audio frames"
            return None
    except Exception as exc:  # PIL and wave raise many kinds; the message is what matters
        return f"{type(exc).__name__}: {exc}".strip()
    stream = "0:v:0" if kind == "video" else "0:a:0"
    result = subprocess.run(
        [_ffmpeg(), "-nostdin", "-v", "error", "-i", str(path), "-map", stream, "-t", "1",
         "-f", "null", "-"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    if result.returncode != 0:
        message = result.stderr.strip().splitlines()
        return message[-1] if message else f"ffmpeg could not decode its {kind} stream"
    return None


def match_media(
    media_dir: Path, ids: list[str], kind: str | None, problems: list[str]
) -> tuple[str | None, dict[str, Path]]:
    """The media kind and each id's file; every mismatch goes into ``problems``."""
    if not media_dir.is_dir():
        problems.append(f"no media folder {media_dir}")
        return kind, {}
    files = sorted(p for p in media_dir.iterdir() if p.is_file() and not p.name.startswith("."))
    leaving = links_leaving(media_dir, files)
    if leaving:
        problems.append(
            "media file(s) that are links to files outside the media folder (copy the "
            f"recordings in instead): {_listing(leaving)}"
        )
    by_stem: dict[str, list[Path]] = {}
    for path in files:
        by_stem.setdefault(path.stem, []).append(path)
    extensions = Counter(p.suffix.lower().lstrip(".") for p in files)
    if kind is None:
        kinds = {k for k, exts in EXTENSIONS.items() for e in extensions if e in exts}
        if len(kinds) == 1:
            kind = kinds.pop()
        elif "webm" in extensions and kinds <= {"video", "audio"}:
            problems.append("webm files may be video or audio: give --kind video or --kind audio")
        else:
            problems.append(
                f"cannot tell the media kind from the extensions {sorted(extensions)}: "
                "give --kind video, image or audio"
            )
    if kind is not None:
        wrong = sorted(e for e in extensions if e not in EXTENSIONS[kind])
        if wrong:
            problems.append(
                f"{kind} media must be {', '.join('.' + e for e in EXTENSIONS[kind])}; found "
                + ", ".join(f".{e} ({extensions[e]})" for e in wrong)
            )
        elif len(extensions) > 1:
            problems.append(
                "all media files must share one extension (the study serves one type); found "
                + ", ".join(f".{e} ({c})" for e, c in sorted(extensions.items()))
            )
    wanted = set(ids)
    missing = [i for i in ids if i not in by_stem]
    if missing:
        problems.append(f"missing media for {len(missing)} item(s): {_listing(missing)}")
    extra = sorted(p.name for stem, paths in by_stem.items() if stem not in wanted for p in paths)
    if extra:
        problems.append(f"extra media file(s) matching no item id: {_listing(extra)}")
    ambiguous = sorted(stem for stem, paths in by_stem.items() if stem in wanted and len(paths) > 1)
    if ambiguous:
        problems.append(f"more than one media file for item(s): {_listing(ambiguous)}")
    matched = {i: by_stem[i][0] for i in ids if i in by_stem and len(by_stem[i]) == 1}
    if kind is not None:
        unreadable = []
        for path in matched.values():
            if path.name in leaving:
                continue  # not opened: what it leads to is none of the import's business
            why = readable(path, kind)
            if why is not None:
                unreadable.append(f"{path.name} ({why})")
        if unreadable:
            problems.append(f"unreadable {kind} file(s): {_listing(unreadable)}")
    return kind, matched


def features_of(
    table: np.ndarray,
    *,
    represent: str | None,
    dim: int | None,
    seed: int,
    scaling: str,
    problems: list[str],
    rows_of: str,
) -> tuple[np.ndarray, dict[str, Any]] | None:
    """The features in the unit ball and the representation's report (None after a problem)."""
    if not np.all(np.isfinite(table)):
        bad = sorted({int(r) for r in np.argwhere(~np.isfinite(table))[:, 0]})
        problems.append(
            f"{rows_of} holds NaN or infinite values in row(s) {_listing([str(r) for r in bad])}"
        )
        return None
    n, d = table.shape
    if n < 2 or d < 1:
        problems.append(f"{rows_of} must have at least 2 rows and 1 column, got {table.shape}")
        return None
    if represent is None:
        if dim is not None and dim != d:
            problems.append(f"--dim {dim} without --represent: the features have {d} columns")
            return None
        if d > MAX_DIRECT_DIM:
            problems.append(
                f"{rows_of} has {d} columns: raw features need --represent pca|autoencoder "
                f"--dim D (D at most {MAX_DIRECT_DIM}; the paper's spaces have 4 to 6)"
            )
            return None
        norms = np.linalg.norm(table, axis=1)
        if norms.max() <= 1.0:
            return table, {"kind": "given", "dim": d, "reconstruction_error": None}
        features, report = representation.scale_into_ball(table, scaling=scaling)
        return features, {"kind": "given", "dim": d, "reconstruction_error": None,
                          "scaling": report}  # fmt: skip
    if dim is None:
        problems.append(f"--represent {represent} needs --dim D")
        return None
    try:
        # One state of d "joints": each column standardised on its own over the items.
        learned = representation.learn(
            table[:, None, :], dim=dim, kind=represent, seed=seed, scaling=scaling
        )
    except ValueError as exc:
        problems.append(f"learning the representation failed: {exc}")
        return None
    info = dict(learned.info)
    info["input"] = "the imported features, each column standardised over the items"
    return learned.features, info


# -------------------------------------------------------------------- output


def _copy_folder(files: dict[str, Path], target: Path) -> str:
    """Copy ``files`` (new name -> source) into ``target`` (replaced whole); their digest."""
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(f".{target.name}.{os.getpid()}.partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir()
    digest = hashlib.sha256()
    for new_name in sorted(files):
        destination = partial / new_name
        destination.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(files[new_name], destination)
        digest.update(new_name.encode() + b"\0" + destination.read_bytes())
    old = target.with_name(f".{target.name}.{os.getpid()}.old")
    if target.exists():
        target.rename(old)
    partial.rename(target)
    shutil.rmtree(old, ignore_errors=True)
    return digest.hexdigest()


def _write(
    name: str,
    domains_dir: Path,
    files: dict[str, Path],
    features: np.ndarray,
    metadata: dict[str, Any],
    trajectories: np.ndarray | None = None,
) -> tuple[Path, Path, dict[str, Any]]:
    media_dir = Path(domains_dir) / f"{name}.files"
    digest = _copy_folder(files, media_dir)
    if "media" in metadata:
        metadata["media"]["sha256"] = digest
    if "mjcf" in metadata:
        metadata["mjcf"]["sha256"] = digest
    domain = domain_file.Domain(
        features=np.ascontiguousarray(features, dtype=np.float64),
        trajectories=trajectories,
        metadata=metadata,
    )
    try:
        path = domain_file.write(domain_file.path_for(domains_dir, name), domain)
    except BaseException:
        shutil.rmtree(media_dir, ignore_errors=True)
        raise
    return path, media_dir, metadata


@_out_of_memory_is_a_problem
def import_recordings(
    name: str,
    *,
    features: Path,
    media: Path,
    domains_dir: Path,
    kind: str | None = None,
    ids: Path | None = None,
    represent: str | None = None,
    dim: int | None = None,
    seed: int = 0,
    scaling: str = representation.DEFAULT_SCALING,
    description: str = "",
    replace: bool = False,
) -> Imported:
    """Import recordings (see the module docstring); DomainImportError lists every problem."""
    problems: list[str] = []
    check_name(name, domains_dir, replace=replace, problems=problems)
    if kind is not None and kind not in KINDS:
        problems.append(f"--kind must be one of {', '.join(KINDS)}, not {kind!r}")
        kind = None
    table: np.ndarray | None = None
    item_ids: list[str] = []
    try:
        table, table_ids = read_table(Path(features))
    except ValueError as exc:
        problems.append(str(exc))
        table_ids = None
    if ids is not None:
        try:
            item_ids = read_ids(Path(ids))
        except ValueError as exc:
            problems.append(str(exc))
    elif table_ids is not None:
        item_ids = table_ids
    elif table is not None:
        item_ids = [str(i) for i in range(len(table))]
    rows_of = Path(features).name
    if table is not None and (item_ids or ids is not None):
        check_ids(item_ids, len(table), problems, rows_of=rows_of)
    kind, matched = match_media(Path(media), item_ids, kind, problems)
    result = None
    if table is not None:
        result = features_of(
            table, represent=represent, dim=dim, seed=seed, scaling=scaling,
            problems=problems, rows_of=rows_of,
        )  # fmt: skip
    if problems or result is None or kind is None:
        raise DomainImportError(name, problems or ["nothing to import"])
    values, info = result
    extension = next(iter(matched.values())).suffix.lower().lstrip(".")
    files = {f"{row}.{extension}": matched[item_id] for row, item_id in enumerate(item_ids)}
    metadata: dict[str, Any] = {
        "name": name,
        "dim": int(values.shape[1]),
        "n_items": len(values),
        "variants": [],
        "synthetic": False,
        "has_clips": True,
        "robot": None,
        "description": description or f"Imported {kind} recordings ({len(values)} items).",
        "duration_s": None,
        "frame_rate": None,
        "joint_names": None,
        "seed": int(seed),
        "representation": info,
        "stimulus_kind": kind,
        "media": {
            "directory": f"{name}.files",
            "file_pattern": f"{{id}}.{extension}",
            "extension": extension,
            "count": len(values),
        },
        # Row i of the features is the item the lab calls item_ids[i].
        "item_ids": item_ids,
        "import": {"features": Path(features).name, "media": Path(media).name},
    }
    path, media_dir, metadata = _write(name, domains_dir, files, values, metadata)
    return Imported(path=path, media_dir=media_dir, metadata=metadata)


@dataclass(frozen=True)
class Camera:
    """A free camera for an imported model (the same four numbers as the robots' views)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float

    @classmethod
    def parse(cls, text: str) -> Camera:
        """``x,y,z,distance,azimuth,elevation`` (metres and degrees)."""
        try:
            values = [float(v) for v in text.split(",")]
        except ValueError:
            values = []
        if len(values) != 6 or not np.all(np.isfinite(values)) or values[3] <= 0:
            raise ValueError(
                f"--camera {text!r}: give x,y,z,distance,azimuth,elevation (the point looked "
                "at in metres, a positive distance, then degrees)"
            )
        return cls(tuple(values[:3]), values[3], values[4], values[5])  # type: ignore[arg-type]


@_out_of_memory_is_a_problem
def import_mujoco(
    name: str,
    *,
    trajectories: Path,
    mjcf: Path,
    joints: list[str],
    domains_dir: Path,
    duration_s: float,
    camera: Camera | None = None,
    camera_name: str | None = None,
    interpolation: str = "linear",
    features: Path | None = None,
    ids: Path | None = None,
    represent: str | None = "pca",
    dim: int | None = 4,
    seed: int = 0,
    scaling: str = representation.DEFAULT_SCALING,
    description: str = "",
    replace: bool = False,
) -> Imported:
    """Import a MuJoCo model and joint trajectories (see the module docstring)."""
    from preflab_robots import mjcf as mjcf_model
    from preflab_robots.trajectory import INTERPOLATIONS

    problems: list[str] = []
    check_name(name, domains_dir, replace=replace, problems=problems)
    if not duration_s > 0:
        problems.append(f"--duration must be positive seconds, not {duration_s}")
    if interpolation not in INTERPOLATIONS:
        problems.append(f"--interpolation must be one of {INTERPOLATIONS}")
    if camera is not None and camera_name is not None:
        problems.append("give --camera or --camera-name, not both")
    states: np.ndarray | None = None
    path = Path(trajectories)
    try:
        states = load_npy(path)
    except ValueError as exc:
        problems.append(str(exc))
    if states is not None and (states.ndim != 3 or states.dtype.kind not in "biuf"):
        problems.append(
            f"{path.name}: trajectories must be numeric (items, states, joints), got "
            f"{states.dtype} {states.shape}"
        )
        states = None
    if states is not None:
        states = states.astype(np.float64)
        if not np.all(np.isfinite(states)):
            problems.append(f"{path.name} holds NaN or infinite values")
        if states.shape[1] < 2:
            problems.append(f"{path.name}: each trajectory needs at least 2 states")
        if states.shape[2] != len(joints):
            problems.append(
                f"{path.name} has {states.shape[2]} joint columns but --joints names {len(joints)}"
            )
    facts = None
    model_path = Path(mjcf)
    if not model_path.is_file():
        problems.append(f"no MuJoCo model {model_path}")
    else:
        try:
            model = mjcf_model.load_model(model_path)
            facts = mjcf_model.model_facts(model, joints, model_path.name)
        except mjcf_model.MjcfError as exc:
            problems.append(str(exc))
    if facts is not None:
        if camera is None and camera_name is None:
            if facts.cameras:
                camera_name = facts.cameras[0]
            else:
                problems.append(
                    f"{model_path.name} defines no <camera>: give --camera "
                    "x,y,z,distance,azimuth,elevation or add a camera to the model"
                )
        elif camera_name is not None and camera_name not in facts.cameras:
            problems.append(
                f"{model_path.name} has no camera {camera_name!r} (its cameras: {facts.cameras})"
            )
        if states is not None and states.shape[2] == len(joints):
            outside = []
            for j, bounds in enumerate(facts.ranges):
                if bounds is None:
                    continue
                rows = np.flatnonzero(
                    (states[:, :, j].min(axis=1) < bounds[0] - 1e-9)
                    | (states[:, :, j].max(axis=1) > bounds[1] + 1e-9)
                )
                if len(rows):
                    outside.append(
                        f"{joints[j]} (range {bounds[0]:g}..{bounds[1]:g}) in item(s) "
                        + _listing([str(r) for r in rows])
                    )
            if outside:
                problems.append("trajectories leave joint ranges: " + "; ".join(outside))
    model_files: dict[str, Path] = {}
    if model_path.is_file():
        folder = model_path.parent
        model_files = {
            f"model/{p.relative_to(folder)}": p
            for p in sorted(folder.rglob("*"))
            if p.is_file() and not any(part.startswith(".") for part in p.relative_to(folder).parts)
        }
        leaving = links_leaving(folder, model_files.values())
        if leaving:
            problems.append(
                f"file(s) in the model's folder {folder} that are links to files outside it "
                f"(copy them in instead): {_listing(leaving)}"
            )
        size = sum(p.stat().st_size for p in model_files.values())
        if size > MAX_MODEL_BYTES:
            problems.append(
                f"the model's folder {folder} holds {size / 1e6:.0f} MB; put the model and the "
                f"files it uses in a folder of their own (at most {MAX_MODEL_BYTES // 2**20} MB)"
            )
    item_ids: list[str] = []
    n = len(states) if states is not None else 0
    if ids is not None:
        try:
            item_ids = read_ids(Path(ids))
        except ValueError as exc:
            problems.append(str(exc))
        else:
            check_ids(item_ids, n, problems, rows_of=path.name)
    else:
        item_ids = [str(i) for i in range(n)]
    result = None
    if states is not None and np.all(np.isfinite(states)):
        if features is not None:
            try:
                table, _ = read_table(Path(features))
            except ValueError as exc:
                problems.append(str(exc))
            else:
                if len(table) != n:
                    problems.append(
                        f"wrong row count: {Path(features).name} has {len(table)} rows but "
                        f"{path.name} holds {n} trajectories"
                    )
                else:
                    result = features_of(
                        table, represent=None if represent == "given" else represent, dim=dim,
                        seed=seed, scaling=scaling, problems=problems,
                        rows_of=Path(features).name,
                    )  # fmt: skip
        elif represent is None:
            problems.append("give --features FILE or --represent pca|autoencoder --dim D")
        else:
            if dim is None:
                problems.append(f"--represent {represent} needs --dim D")
            else:
                try:
                    learned = representation.learn(
                        states, dim=dim, kind=represent, seed=seed, scaling=scaling
                    )
                    result = (learned.features, learned.info)
                except ValueError as exc:
                    problems.append(f"learning the representation failed: {exc}")
    if problems or result is None or states is None:
        raise DomainImportError(name, problems or ["nothing to import"])
    values, info = result
    metadata: dict[str, Any] = {
        "name": name,
        "dim": int(values.shape[1]),
        "n_items": n,
        "variants": [],
        "synthetic": False,
        "has_clips": True,
        "robot": f"a lab's MuJoCo model ({model_path.name})",
        "description": description
        or f"Imported MuJoCo model {model_path.name}: {n} trajectories of {len(joints)} joints.",
        "duration_s": float(duration_s),
        "frame_rate": 30,
        "n_states": int(states.shape[1]),
        "interpolation": interpolation,
        "joint_names": list(joints),
        "seed": int(seed),
        "representation": info,
        "stimulus_kind": "video",
        "clip_renderer": "mujoco-model",
        "inspector": "viser",
        "mjcf": {
            "directory": f"{name}.files",
            "model": f"model/{model_path.name}",
            "joints": list(joints),
            "camera": None
            if camera is None
            else {
                "lookat": list(camera.lookat),
                "distance": camera.distance,
                "azimuth": camera.azimuth,
                "elevation": camera.elevation,
            },
            "camera_name": camera_name if camera is None else None,
        },
        "item_ids": item_ids,
        "import": {"trajectories": path.name, "mjcf": model_path.name},
    }
    out, media_dir, metadata = _write(name, domains_dir, model_files, values, metadata, states)
    return Imported(path=out, media_dir=media_dir, metadata=metadata)
