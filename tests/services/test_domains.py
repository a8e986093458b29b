"""Domain files and the registry: checks, built-ins, and a study noticing changed data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from factories import Researcher, app_client, make_settings, protocol_yaml, start_participant

from preflab.domains import (
    Domain,
    DomainRegistry,
    read_domain_file,
    synthetic_domain,
    uniform_ball,
    write_domain_file,
)
from preflab.errors import DomainError, NotFound


def meta(name: str, n: int, d: int, **extra) -> dict:
    return {
        "name": name,
        "dim": d,
        "n_items": n,
        "variants": ["a", "b"],
        "synthetic": False,
        "has_clips": True,
        "robot": "test",
        "description": "test",
        "duration_s": 1.0,
        "frame_rate": 10,
        "joint_names": ["j"],
        "seed": 0,
        "representation": {"kind": "test"},
        **extra,
    }


def write_raw(path: Path, **arrays) -> Path:
    np.savez(path, **arrays)
    return path


def test_synthetic_domains_are_seeded_uniform_points_in_the_ball() -> None:
    d6 = synthetic_domain(6)
    assert d6.name == "synthetic-d6" and d6.features.shape == (1500, 6)
    assert d6.synthetic and not d6.has_clips and "Synthetic" in d6.description
    assert d6.fingerprint == synthetic_domain(6).fingerprint
    assert d6.fingerprint != synthetic_domain(6, seed=1).fingerprint
    radii = np.linalg.norm(uniform_ball(20000, 4, np.random.default_rng(0)), axis=1)
    assert radii.max() <= 1.0
    # Uniform in the 4-ball: P(r <= t) = t^4.
    for t in (0.5, 0.8, 0.95):
        assert abs(np.mean(radii <= t) - t**4) < 0.01
    assert not d6.features.flags.writeable


def test_files_round_trip_and_register(tmp_path: Path) -> None:
    features = uniform_ball(50, 3, np.random.default_rng(1))
    domain = Domain(name="toy", features=features, metadata=meta("toy", 50, 3), source="x")
    write_domain_file(domain, tmp_path / "toy.npz")
    back = read_domain_file(tmp_path / "toy.npz")
    assert back.fingerprint == domain.fingerprint and back.variants == ["a", "b"]
    registry = DomainRegistry(tmp_path)
    assert "toy" in registry.names() and "synthetic-d4" in registry.names()
    assert registry.get("synthetic-d9").dim == 9  # generated on demand
    with pytest.raises(NotFound, match="unknown domain 'nope'"):
        registry.get("nope")


@pytest.mark.parametrize(
    ("arrays", "fragment"),
    [
        (lambda f, m: {"features": f}, "missing array"),
        (lambda f, m: {"features": f, "metadata": np.array(1.0)}, "0-d unicode"),
        (lambda f, m: {"features": f, "metadata": np.array("{nope")}, "not valid JSON"),
        (lambda f, m: {"features": f * 3, "metadata": np.array(json.dumps(m))}, "unit ball"),
        (lambda f, m: {"features": f[:, :2], "metadata": np.array(json.dumps(m))}, "metadata says"),
        (
            lambda f, m: {"features": f, "metadata": np.array(json.dumps({**m, "name": "other"}))},
            "differs from the file name",
        ),
        (
            lambda f, m: {"features": f.astype(int), "metadata": np.array(json.dumps(m))},
            "2-D float",
        ),
        (
            lambda f, m: {"features": np.full_like(f, np.nan), "metadata": np.array(json.dumps(m))},
            "NaN",
        ),
        (
            lambda f, m: {
                "features": f,
                "metadata": np.array(json.dumps({**m, "stimulus_kind": "smell"})),
            },
            "stimulus_kind 'smell' is not one of",
        ),
        (
            lambda f, m: {
                "features": f,
                "metadata": np.array(json.dumps({**m, "stimulus_kind": "audio"})),
            },
            "needs its media files",
        ),
    ],
)
def test_bad_files_are_refused_naming_the_file(tmp_path: Path, arrays, fragment) -> None:
    f = uniform_ball(20, 3, np.random.default_rng(2)) * 0.9
    path = write_raw(tmp_path / "bad.npz", **arrays(f, meta("bad", 20, 3)))
    with pytest.raises(DomainError) as info:
        read_domain_file(path)
    assert str(path) in info.value.message and fragment in info.value.message
    with pytest.raises(DomainError):
        DomainRegistry(tmp_path)  # a server with this file refuses to start


def test_not_a_zip_file(tmp_path: Path) -> None:
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(DomainError, match=r"not a readable \.npz"):
        read_domain_file(tmp_path / "junk.npz")


def test_a_file_may_not_reuse_a_builtin_name_with_other_data(tmp_path: Path) -> None:
    same = synthetic_domain(4)
    write_domain_file(same, tmp_path / "synthetic-d4.npz")
    assert DomainRegistry(tmp_path).get("synthetic-d4").fingerprint == same.fingerprint
    other = synthetic_domain(4, seed=99, name="synthetic-d4")
    write_domain_file(other, tmp_path / "synthetic-d4.npz")
    with pytest.raises(DomainError, match="belongs to a built-in"):
        DomainRegistry(tmp_path)


def test_a_study_refuses_to_continue_on_changed_domain_data(
    tmp_path: Path, sqlite_database_url: str
) -> None:
    domains = tmp_path / "domains"
    domains.mkdir()
    features = uniform_ball(60, 4, np.random.default_rng(5))
    m = meta("lab", 60, 4, has_clips=False, variants=[])
    write_domain_file(
        Domain(name="lab", features=features, metadata=m, source="x"), domains / "lab.npz"
    )
    proto = protocol_yaml(
        blocks=[{"name": "b", "domain": "lab", "algorithms": ["cmaes-ig"], "variants": ["v"]}]
    )
    settings = make_settings(sqlite_database_url, tmp_path)
    with app_client(settings) as client:
        researcher = Researcher(client)
        study = researcher.create_study(proto)
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(client, created["token"])
        p.consent()
        p.instructions_done()
    changed = features.copy()
    changed[0] *= 0.5
    write_domain_file(
        Domain(name="lab", features=changed, metadata=m, source="x"), domains / "lab.npz"
    )
    with app_client(settings) as client:
        r = client.get("/api/v1/session", headers={"X-Participant-Token": created["token"]})
        assert r.status_code == 409 and r.json()["code"] == "domain_changed"
        assert "restore the original domain file" in r.json()["detail"]
