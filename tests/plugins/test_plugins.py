"""Domain plug-ins: a package installed with an entry point registers a domain a study runs on."""

from __future__ import annotations

import importlib
import shutil
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from factories import REPO, Researcher, app_client, make_settings, start_participant

PLUGIN_SOURCE = Path(__file__).parent / "swatches_plugin"
N_SWATCHES = 10


@pytest.fixture
def on_sys_path() -> Iterator[list[Path]]:
    """Folders put on sys.path by a test, taken off again with what was imported from them."""
    added: list[Path] = []
    yield added
    for folder in added:
        sys.path.remove(str(folder))
    for name in [m for m in sys.modules if m.startswith("preflab_swatches")]:
        del sys.modules[name]
    importlib.invalidate_caches()


def install_swatches(tmp_path: Path, on_sys_path: list[Path]) -> Path:
    """pip-install the test tree's swatches package into a target folder put on sys.path."""
    source = tmp_path / "src"
    shutil.copytree(PLUGIN_SOURCE, source)
    subprocess.run(
        [sys.executable, str(source / "make_data.py"), str(source / "preflab_swatches"),
         str(N_SWATCHES)], check=True,
    )  # fmt: skip
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--no-index", "--target", str(target), str(source)],
        check=True, capture_output=True,
    )  # fmt: skip
    sys.path.insert(0, str(target))
    on_sys_path.append(target)
    importlib.invalidate_caches()
    return target


PROTOCOL = """\
name: swatches
title: Paint the robot
consent: {title: C, text: C.}
instructions: {title: I, text: I.}
optimizer: {k: 3, n_particles: 300}
trials: {min_iterations: 2, max_iterations: 2}
blocks:
  - {name: b, title: B, domain: colour-swatches, algorithms: [cmaes-ig], variants: [paint]}
"""


def test_an_installed_plugin_registers_a_domain_a_study_runs_on(
    tmp_path: Path, sqlite_database_url: str, on_sys_path: list[Path]
) -> None:
    from preflab.domains import plugins

    target = install_swatches(tmp_path, on_sys_path)
    found = plugins.discover()
    assert found["colour-swatches"].distribution == "preflab-swatches"
    settings = make_settings(sqlite_database_url, tmp_path)
    with app_client(settings) as client:
        researcher = Researcher(client)
        listed = {d["name"]: d for d in researcher.get("/api/v1/domains").json()}
        swatches = listed["colour-swatches"]
        assert swatches["source"] == "plugin:preflab-swatches"
        assert swatches["stimulus_kind"] == "image" and swatches["n_items"] == N_SWATCHES
        study = researcher.create_study(PROTOCOL)
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(client, created["token"])
        p.consent()
        p.instructions_done()
        images = target / "preflab_swatches" / "images"
        for _ in range(2):
            for c in p.doc["query"]["candidates"]:
                reply = client.get(c["stimulus"]["url"])
                assert reply.status_code == 200
                assert reply.headers["content-type"] == "image/png"
                assert reply.content == (images / f"{c['trajectory_id']}.png").read_bytes()
            p.rank()
        assert p.doc["step"] in ("questionnaire", "block_ranking", "done")
        rankings = researcher.export_rows(study["id"], "rankings")
        assert len({r["query_id"] for r in rankings}) == 2


def _dist_info(site: Path, name: str, entry_points: str) -> None:
    """An installed distribution's metadata, as pip writes it (what importlib.metadata reads)."""
    info = site / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(entry_points)


def test_a_plugin_that_cannot_load_stops_discovery_naming_it(
    tmp_path: Path, on_sys_path: list[Path]
) -> None:
    from preflab.domains import plugins
    from preflab.errors import DomainError

    _dist_info(tmp_path, "lab-broken", "[preflab.domains]\nbroken = lab_missing.module:PLUGIN\n")
    sys.path.insert(0, str(tmp_path))
    on_sys_path.append(tmp_path)
    with pytest.raises(DomainError, match=r"'broken' of lab-broken .*ModuleNotFoundError"):
        plugins.discover()


def test_a_plugin_whose_name_disagrees_with_its_entry_point_is_refused(
    tmp_path: Path, on_sys_path: list[Path]
) -> None:
    from preflab.domains import plugins
    from preflab.errors import DomainError

    # The JACO plug-in object under another entry-point name.
    _dist_info(
        tmp_path, "lab-alias", "[preflab.domains]\nmy-arm = preflab_robots.plugins:JACO_HANDOVER\n"
    )
    sys.path.insert(0, str(tmp_path))
    on_sys_path.append(tmp_path)
    with pytest.raises(DomainError, match="must agree"):
        plugins.discover()


def test_prefLabs_own_plugins_are_declared_as_entry_points() -> None:
    from preflab.domains import plugins

    declared = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["entry-points"]
    assert declared["preflab.domains"] == plugins.BUILTIN_ENTRY_POINTS
    found = plugins.discover()
    for name in plugins.BUILTIN_ENTRY_POINTS:
        assert found[name].name == name and found[name].clip_renderer


def test_no_code_picks_a_renderer_by_a_robot_name() -> None:
    # The renderer of a domain is its plug-in's: the build, scene, clip and render
    # modules hold no tests of a robot's name.
    package = REPO / "robots" / "preflab_robots"
    for module in ("build", "clips", "render", "robots", "sources", "mjcf"):
        path = package / f"{module}.py"
        text = path.read_text()
        for name in ("jaco-handover", "blossom-gesture"):
            assert f'name == "{name}"' not in text, path
            assert f"name == '{name}'" not in text, path


def test_a_domain_file_naming_no_installed_renderer_has_no_clips(tmp_path: Path) -> None:
    from preflab_robots import domain as domain_file
    from preflab_robots.clips import ClipService

    meta = {
        "name": "lab-arm", "dim": 2, "n_items": 4, "variants": [], "synthetic": False,
        "has_clips": True, "robot": "an arm", "description": "", "duration_s": 1.0,
        "frame_rate": 30, "joint_names": ["a"], "seed": 0, "representation": {},
        "clip_renderer": "not-installed",
    }  # fmt: skip
    domain_file.write(
        tmp_path / "lab-arm.npz",
        domain_file.Domain(
            features=np.zeros((4, 2)), trajectories=np.zeros((4, 5, 1)), metadata=meta
        ),
    )
    service = ClipService(cache_dir=tmp_path / "clips", domains_dir=tmp_path)
    with service, pytest.raises(KeyError, match=r"no installed plug-in renders .* 'not-installed'"):
        service.render_clip("lab-arm", "x", 0)
