"""The viser inspector: the scene and scatter it builds, and its server's life cycle."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from preflab_robots import inspector, robots


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize("name", ["jaco-handover", "blossom-gesture"])
def test_scene_meshes_cover_every_visible_geom(name: str) -> None:
    scene = robots.get(name).load_scene(robots.get(name).variants[0])
    model = scene.model
    meshes = inspector.scene_meshes(model)
    names = {m.name for m in meshes}
    expected = {
        model.geom(g).name for g in range(model.ngeom)
        if model.geom_group[g] <= 2 and model.geom(g).name not in inspector.HIDDEN_GEOMS
        and not model.geom(g).name.startswith(inspector.HIDDEN_PREFIXES)
    }  # fmt: skip
    assert names == expected
    for m in meshes:
        assert m.vertices.ndim == 2 and m.vertices.shape[1] == 3 and len(m.vertices) >= 4
        assert np.all(np.isfinite(m.vertices))
        assert m.faces.min() >= 0 and m.faces.max() < len(m.vertices)
        assert 0 <= m.body < model.nbody
        assert np.linalg.norm(m.wxyz) == pytest.approx(1.0)
    if name == "jaco-handover":
        # The arm's links keep the dm_control meshes (1,000 triangles each), not boxes.
        link = next(m for m in meshes if m.name == "jaco_link_2")
        assert len(link.faces) == 1000


def test_latent_scatter_places_and_colours_the_items() -> None:
    features = np.array([[0.0, 0, 0, 0], [1, 0, 0, -1], [0, 1, 0, 1], [0, 0, 1, 0.5]])
    points, colors = inspector.latent_scatter(features, color_dim=3, origin=(1, 2, 3), scale=0.5)
    assert np.allclose(points[1], [1.5, 2, 3]) and np.allclose(points[3], [1, 2, 3.5])
    assert colors.dtype == np.uint8 and colors.shape == (4, 3)
    assert not np.array_equal(colors[1], colors[2])  # the extremes of dim 4 differ
    flat, _ = inspector.latent_scatter(features[:, :2], color_dim=0)
    assert np.all(flat[:, 2] == 0)  # 2-D domains lie in a plane
    with pytest.raises(ValueError, match="color_dim"):
        inspector.latent_scatter(features, color_dim=4)


def test_inspector_serves_on_a_free_port_and_stops(domains_dir: Path) -> None:
    port = free_port()
    handle = inspector.start("blossom-gesture", domains_dir=domains_dir, port=port)
    try:
        assert handle.port == port
        response = httpx.get(f"http://127.0.0.1:{port}/", timeout=10)
        assert response.status_code == 200 and "<html" in response.text.lower()
        assert handle.state["shown"] == (0, 0.0)
        assert handle.state["overlay"] == []
    finally:
        handle.stop()
    time.sleep(0.3)
    with pytest.raises(httpx.TransportError):
        httpx.get(f"http://127.0.0.1:{port}/", timeout=2)


def test_inspector_names_an_unknown_variant(domains_dir: Path) -> None:
    with pytest.raises(ValueError, match="no variant 'cup'"):
        inspector.start("blossom-gesture", domains_dir=domains_dir, port=free_port(), variant="cup")


def test_study_overlay_reads_recorded_queries(domains_dir: Path, tmp_path: Path) -> None:
    """A real SQLite database written through preflab.db, read back by the overlay."""
    from preflab.db.engine import Database
    from preflab.db.models import Base, Candidate, Participant, Query, Ranking, Study, Trial
    from preflab.services.auth import hash_token

    url = f"sqlite:///{tmp_path / 'study.db'}"
    db = Database(url)
    Base.metadata.create_all(db.engine)
    with db.write() as s:
        study = Study(
            name="s",
            protocol_name="p",
            protocol_source="p.yaml",
            protocol_yaml="",
            protocol={},
            seed=1,
            domains={},
        )
        s.add(study)
        s.flush()
        person = Participant(
            study_id=study.id,
            number=0,
            label="P1",
            token="t" * 32,
            token_hash=hash_token("t" * 32),
            condition_key="",
            condition_order={},
        )
        s.add(person)
        s.flush()
        trial = Trial(
            participant_id=person.id,
            position=0,
            block_position=0,
            block_name="social",
            trial_index=0,
            algorithm="cmaes-ig",
            variant="sad",
            domain="blossom-gesture",
            seed=3,
        )
        s.add(trial)
        s.flush()
        for iteration, (ids, best) in enumerate([((4, 9, 17), 9), ((2, 9, 30), 30)]):
            query = Query(trial_id=trial.id, iteration=iteration, points=[])
            s.add(query)
            s.flush()
            cands = [
                Candidate(query_id=query.id, position=i, trajectory_id=t, features=[])
                for i, t in enumerate(ids)
            ]
            s.add_all(cands)
            s.flush()
            s.add(
                Ranking(
                    participant_id=person.id,
                    trial_id=trial.id,
                    query_id=query.id,
                    iteration=iteration,
                    client_event_id=f"e{iteration}",
                    ranking=[cands[2].id, cands[0].id, cands[1].id],
                    plays={},
                    belief_mean=[0.0] * 6,
                    predicted_best=best,
                    answer={},
                )
            )
        study_id, participant_id = study.id, person.id
    db.dispose()

    overlay = inspector.load_overlay(
        database_url=url, study_id=study_id, participant_id=participant_id, domain="blossom-gesture"
    )
    assert [q.candidates for q in overlay] == [(4, 9, 17), (2, 9, 30)]
    assert [q.ranked_first for q in overlay] == [17, 30]
    assert [q.predicted_best for q in overlay] == [9, 30]
    assert overlay[0].label == "social trial 1 (sad) · query 1"
    assert (
        inspector.load_overlay(
            database_url=url,
            study_id=study_id,
            participant_id=participant_id,
            domain="jaco-handover",
        )
        == []
    )
    with pytest.raises(inspector.OverlayUnavailable, match="no participant"):
        inspector.load_overlay(
            database_url=url,
            study_id=study_id + 1,
            participant_id=participant_id,
            domain="blossom-gesture",
        )

    port = free_port()
    handle = inspector.start(
        "blossom-gesture",
        domains_dir=domains_dir,
        port=port,
        study_id=study_id,
        participant_id=participant_id,
        database_url=url,
    )
    try:
        assert handle.state["overlay_query"].candidates == (4, 9, 17)
    finally:
        handle.stop()
