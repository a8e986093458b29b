"""Domain files: the contract with the server, representations, determinism, the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from preflab_robots import domain as domain_file
from preflab_robots import representation
from preflab_robots.build import build_domain

CONTRACT_KEYS = {
    "name", "dim", "n_items", "variants", "synthetic", "has_clips", "robot", "description",
    "duration_s", "frame_rate", "joint_names", "seed", "representation",
}  # fmt: skip


@pytest.mark.parametrize(
    ("name", "dim", "shape", "variants"),
    [
        ("jaco-handover", 4, (50, 6), ["marker", "cup", "spoon"]),
        ("blossom-gesture", 6, (50, 4), ["happy", "sad", "angry"]),
    ],
)
def test_domain_file_follows_the_contract(
    domains_dir: Path,
    build_seed: int,
    small_n: dict[str, int],
    name: str,
    dim: int,
    shape: tuple[int, int],
    variants: list[str],
) -> None:
    path = domains_dir / f"{name}.npz"
    with np.load(path, allow_pickle=False) as npz:  # exactly as the server reads it
        features = npz["features"]
        trajectories = npz["trajectories"]
        meta = json.loads(str(npz["metadata"][()]))
    n = small_n[name]
    assert set(meta) >= CONTRACT_KEYS
    assert features.dtype == np.float64 and features.shape == (n, dim)
    assert trajectories.dtype == np.float64 and trajectories.shape == (n, *shape)
    assert meta["name"] == name and meta["dim"] == dim and meta["n_items"] == n
    assert meta["variants"] == variants
    assert meta["synthetic"] is False and meta["has_clips"] is True
    assert meta["seed"] == build_seed and meta["frame_rate"] == 30
    assert len(meta["joint_names"]) == shape[1]
    rep = meta["representation"]
    assert rep["kind"] == "autoencoder" and rep["dim"] == dim
    assert 0 <= rep["reconstruction_error"] < 1
    # Features fill the unit ball robustly: centred on the median, the 99th-percentile
    # norm at the surface, the farthest 1 % moved onto it.
    norms = np.linalg.norm(features, axis=1)
    assert norms.max() == pytest.approx(1.0) and np.all(norms <= 1.0 + 1e-12)
    scaling = rep["scaling"]
    assert scaling["method"] == "p99-clip" and scaling["n_clipped"] == np.sum(norms > 1 - 1e-12)
    assert 1 <= scaling["n_clipped"] <= max(1, round(0.01 * n))
    assert np.allclose(np.median(features, axis=0), 0, atol=0.05)
    assert meta["stimulus"]["kind"] == "video"


def test_same_seed_gives_the_same_file(
    domains_dir: Path, tmp_path: Path, build_seed: int, small_n: dict[str, int]
) -> None:
    n = small_n["blossom-gesture"]
    again = build_domain("blossom-gesture", seed=build_seed, out_dir=tmp_path, n=n)
    original = domains_dir / "blossom-gesture.npz"
    assert again.path.read_bytes() == original.read_bytes()
    other = build_domain("blossom-gesture", seed=build_seed + 1, out_dir=tmp_path / "other", n=n)
    assert other.domain.features.tobytes() != again.domain.features.tobytes()


def test_autoencoder_beats_nothing_and_pca_is_available() -> None:
    rng = np.random.default_rng(0)
    # Trajectories that really are 2-dimensional: both methods should find them.
    basis = rng.normal(size=(2, 20, 3))
    codes = rng.normal(size=(150, 2))
    trajectories = np.einsum("nk,ktj->ntj", codes, basis)
    pca = representation.learn(trajectories, dim=2, kind="pca")
    assert pca.info["reconstruction_error"] < 1e-10
    ae = representation.learn(trajectories, dim=2, kind="autoencoder", max_iter=300)
    assert ae.info["reconstruction_error"] < 0.2
    for rep in (pca, ae):
        assert rep.features.shape == (150, 2)
        assert np.linalg.norm(rep.features, axis=1).max() == pytest.approx(1.0)


def test_representation_refuses_bad_sizes() -> None:
    with pytest.raises(ValueError, match="dim"):
        representation.learn(np.zeros((5, 10, 2)), dim=8)
    with pytest.raises(ValueError, match="representation must be"):
        representation.learn(np.zeros((50, 10, 2)), dim=2, kind="umap")
    with pytest.raises(ValueError, match="no variety"):
        representation.learn(np.ones((50, 10, 2)), dim=2, kind="pca")


def test_reading_rejects_broken_files_and_writing_keeps_the_old_one(
    domains_dir: Path, tmp_path: Path
) -> None:
    good = domain_file.read(domains_dir / "jaco-handover.npz")
    target = tmp_path / "jaco-handover.npz"
    domain_file.write(target, good)
    before = target.read_bytes()
    broken = domain_file.Domain(
        features=good.features * 2, trajectories=good.trajectories, metadata=good.metadata
    )
    with pytest.raises(domain_file.DomainFileError, match="unit ball"):
        domain_file.write(target, broken)
    assert target.read_bytes() == before  # nothing stored was lost or changed
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(domain_file.DomainFileError, match="not a readable domain file"):
        domain_file.read(tmp_path / "junk.npz")
    with pytest.raises(domain_file.DomainFileError, match="no domain file"):
        domain_file.read(tmp_path / "missing.npz")


def test_cli_builds_with_a_small_n_and_names_bad_input(tmp_path: Path) -> None:
    command = [sys.executable, "-m", "preflab.cli", "robots", "build"]
    done = subprocess.run(
        [*command, "--domain", "blossom", "--seed", "2", "--n", "30", "--out", str(tmp_path),
         "--representation", "pca"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "blossom-gesture: 30 trajectories" in done.stdout
    built = domain_file.read(tmp_path / "blossom-gesture.npz")
    assert built.metadata["representation"]["kind"] == "pca" and built.n_items == 30
    bad = subprocess.run(
        [*command, "--n", "3", "--out", str(tmp_path)], capture_output=True, text=True, timeout=60
    )
    assert bad.returncode == 2 and "--n must be at least 10" in bad.stderr
