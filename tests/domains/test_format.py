"""The domain-file format: extras, domains without variants, the version check in both readers."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from preflab.domains import read_domain_file
from preflab.errors import DomainError
from preflab_robots import domain as domain_file


def _domain(n: int = 8, **extras: np.ndarray) -> domain_file.Domain:
    rng = np.random.default_rng(0)
    features = rng.uniform(-0.4, 0.4, size=(n, 4))
    metadata = {
        "name": "tiny", "dim": 4, "n_items": n, "variants": [], "synthetic": False,
        "has_clips": False, "robot": "test", "description": "a test domain", "duration_s": None,
        "frame_rate": None, "joint_names": None, "seed": 0, "representation": {"kind": "test"},
    }  # fmt: skip
    return domain_file.Domain(
        features=features, trajectories=None, metadata=metadata, extras=dict(extras)
    )


def test_extras_round_trip_and_load_with_the_trajectories(tmp_path: Path) -> None:
    actions = np.arange(8 * 5, dtype=np.int8).reshape(8, 5)
    path = domain_file.write(tmp_path / "tiny.npz", _domain(actions=actions))
    full = domain_file.read(path)
    assert (
        np.array_equal(full.extras["actions"], actions) and full.extras["actions"].dtype == np.int8
    )
    assert domain_file.read(path, trajectories=False).extras == {}
    # The server reads the same file (features and metadata only).
    served = read_domain_file(path)
    assert served.n_items == 8 and served.variants == [] and not served.has_clips


def test_bad_extras_are_refused_and_nothing_is_written(tmp_path: Path) -> None:
    target = tmp_path / "tiny.npz"
    with pytest.raises(domain_file.DomainFileError, match="one row per item"):
        domain_file.write(target, _domain(actions=np.zeros((3, 2))))
    with pytest.raises(domain_file.DomainFileError, match="reserved"):
        domain_file.write(target, _domain(features=np.zeros((8, 4))))
    with pytest.raises(domain_file.DomainFileError, match="numeric"):
        domain_file.write(target, _domain(labels=np.array(["a"] * 8)))
    assert not target.exists()


def test_clips_that_do_not_vary_by_variant_serve_any_task_label(tmp_path: Path) -> None:
    # E.g. Lunar Lander: one clip per item, whatever the protocol calls the task.
    unvaried = _domain()
    unvaried.metadata["has_clips"] = True
    path = domain_file.write(tmp_path / "tiny.npz", unvaried)
    served = read_domain_file(path)
    assert served.has_clips and served.variants == []
    assert served.accepts_variant("land-softly") and served.accepts_variant("anything")


def _with_version(path: Path, version: object) -> Path:
    """Write to ``path`` a copy of ../tiny.npz whose metadata claims another format version."""
    with np.load(path.parent.parent / "tiny.npz", allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(str(arrays["metadata"][()]))
    meta["format_version"] = version
    arrays["metadata"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    return path


def test_both_readers_refuse_a_newer_format_with_a_clear_error(tmp_path: Path) -> None:
    path = domain_file.write(tmp_path / "tiny.npz", _domain())
    assert domain_file.read(path).metadata["format_version"] == domain_file.FORMAT_VERSION
    (tmp_path / "newer").mkdir()
    newer = _with_version(tmp_path / "newer" / "tiny.npz", domain_file.FORMAT_VERSION + 1)
    with pytest.raises(domain_file.DomainFileError, match=r"format version 2.*update PrefLab"):
        domain_file.read(newer)
    with pytest.raises(DomainError, match="format version 2 is newer than this server reads"):
        read_domain_file(newer)
    assert zipfile.is_zipfile(newer)
