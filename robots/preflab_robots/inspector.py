"""A 3-D inspector of a robot domain for researchers, served by viser.

``preflab inspect DOMAIN`` opens a viser server on 127.0.0.1 showing

- the robot scene, built from the MuJoCo model's own geoms and meshes
  (one viser frame per body, moved as the robot moves);
- a time slider and a play button over any trajectory of the dataset;
- a 3-D scatter of the latent features (first three dimensions), coloured by a
  chosen dimension, with the shown trajectory highlighted;
- given a study and a participant, the candidates of each recorded query
  highlighted in the scatter, with the ranked-first item and the
  predicted-best item (argmax of features @ posterior mean) marked.

The pure parts (:func:`scene_meshes`, :func:`latent_scatter`,
:func:`load_overlay`) build plain arrays and records and are tested on their
own; :func:`start` wires them to viser.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from preflab_robots import domain as domain_file
from preflab_robots import robots
from preflab_robots.gl import headless_mujoco
from preflab_robots.meshes import box, shape_mesh

#: Room walls hide the robot when the view is orbited; the inspector leaves them out.
HIDDEN_GEOMS = ("wall", "wall_side")
HIDDEN_PREFIXES = ("wall_visual",)

CANDIDATE_COLOUR = (255, 140, 0)
TOP_COLOUR = (30, 170, 60)
PREDICTED_COLOUR = (220, 20, 160)
SELECTED_COLOUR = (230, 30, 30)


def scene_domain(loaded: domain_file.Domain, domains_dir: Path) -> Any:
    """What poses the domain's MuJoCo scene: an imported model, or the robot its plug-in names."""
    meta = loaded.metadata
    if "mjcf" in meta:
        from preflab_robots.mjcf import MjcfScene

        return MjcfScene.from_metadata(meta, domains_dir)
    name = str(meta.get("clip_renderer") or meta["name"])
    try:
        return robots.get(name)
    except KeyError:
        raise ValueError(f"domain {meta['name']!r} has no MuJoCo scene to inspect") from None


def layout_view(scene: Any) -> Any:
    """The free view the layout is placed for: the clip camera, or one framing the model."""
    from preflab_robots.jaco.scene import CameraView

    if isinstance(scene.camera, CameraView):
        return scene.camera
    stat = scene.model.stat  # a model's own camera: look at the model from its front
    return CameraView(
        lookat=tuple(float(v) for v in stat.center),
        distance=2.5 * float(stat.extent),
        azimuth=90.0,
        elevation=-20.0,
    )


class OverlayUnavailable(RuntimeError):
    """The study overlay was asked for but cannot be read."""


@dataclass(frozen=True)
class GeomMesh:
    """One visible geom as a triangle mesh in its body's frame."""

    name: str
    body: int
    vertices: np.ndarray  # (n, 3) in the geom's frame
    faces: np.ndarray  # (m, 3)
    color: tuple[int, int, int]
    opacity: float
    position: np.ndarray  # geom origin in the body frame
    wxyz: np.ndarray  # geom orientation in the body frame


def scene_meshes(model: Any) -> list[GeomMesh]:
    """Triangle meshes of the model's visible geoms (groups 0-2, not fully transparent)."""
    mujoco = headless_mujoco()

    out = []
    for g in range(model.ngeom):
        rgba = model.geom_rgba[g]
        mat = model.geom_matid[g]
        if mat >= 0 and np.allclose(rgba, [0.5, 0.5, 0.5, 1]):
            rgba = model.mat_rgba[mat]
        name = model.geom(g).name
        hidden = name in HIDDEN_GEOMS or name.startswith(HIDDEN_PREFIXES)
        if model.geom_group[g] > 2 or rgba[3] <= 0 or hidden:
            continue
        kind = int(model.geom_type[g])
        size = model.geom_size[g]
        if kind == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = model.geom_dataid[g]
            v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
            vertices = np.array(model.mesh_vert[v0 : v0 + nv], dtype=float)
            faces = np.array(model.mesh_face[f0 : f0 + nf], dtype=np.int32)
        elif kind == mujoco.mjtGeom.mjGEOM_PLANE:
            half = (size[0] or 5.0, size[1] or 5.0, 0.001)
            vertices, faces = box(half)
        else:
            names = {
                mujoco.mjtGeom.mjGEOM_BOX: "box",
                mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
                mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule",
                mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinder",
                mujoco.mjtGeom.mjGEOM_ELLIPSOID: "ellipsoid",
            }
            if kind not in names:
                continue
            vertices, faces = shape_mesh(names[kind], tuple(float(s) for s in size))
        out.append(
            GeomMesh(
                name=name or f"geom_{g}",
                body=int(model.geom_bodyid[g]),
                vertices=vertices,
                faces=faces,
                color=tuple(round(255 * c) for c in rgba[:3]),  # type: ignore[arg-type]
                opacity=float(rgba[3]),
                position=np.array(model.geom_pos[g], dtype=float),
                wxyz=np.array(model.geom_quat[g], dtype=float),
            )
        )
    return out


def latent_scatter(
    features: np.ndarray,
    *,
    color_dim: int,
    origin: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
    scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Points (n, 3) of the first three feature dims and viridis colours (n, 3) uint8.

    Domains with fewer than three dimensions get zeros for the missing axes.
    """
    from matplotlib import colormaps

    features = np.asarray(features, dtype=float)
    n, d = features.shape
    if not 0 <= color_dim < d:
        raise ValueError(f"color_dim {color_dim} is outside 0..{d - 1}")
    xyz = np.zeros((n, 3))
    xyz[:, : min(3, d)] = features[:, :3]
    points = np.asarray(origin, dtype=float) + scale * xyz
    values = features[:, color_dim]
    span = float(values.max() - values.min())
    unit = (values - values.min()) / span if span > 0 else np.full(n, 0.5)
    colors = (255 * colormaps["viridis"](unit)[:, :3]).astype(np.uint8)
    return points, colors


@dataclass(frozen=True)
class OverlayQuery:
    """One recorded query of a participant: what was shown and what followed."""

    trial_id: str
    trial_label: str
    variant: str
    iteration: int
    candidates: tuple[int, ...]  # trajectory ids, in display order
    ranked_first: int | None  # trajectory id the participant ranked first (None: unanswered)
    predicted_best: int | None  # trajectory id predicted best after this ranking

    @property
    def label(self) -> str:
        return f"{self.trial_label} · query {self.iteration + 1}"


def load_overlay(
    *, database_url: str | None, study_id: int, participant_id: int, domain: str
) -> list[OverlayQuery]:
    """The participant's queries in ``domain``, read through ``preflab.db``."""
    try:
        from sqlalchemy import select

        from preflab.db.engine import Database
        from preflab.db.models import Candidate, Participant, Query, Ranking, Trial
    except ImportError as error:
        raise OverlayUnavailable(f"the study database layer is not available: {error}") from error
    if database_url is None:
        from preflab.settings import Settings

        database_url = Settings().database_url
    db = Database(database_url)
    try:
        with db.read() as s:
            participant = s.get(Participant, participant_id)
            if participant is None or participant.study_id != study_id:
                raise OverlayUnavailable(
                    f"study {study_id} has no participant {participant_id} in {database_url}"
                )
            trials = s.scalars(
                select(Trial)
                .where(Trial.participant_id == participant_id, Trial.domain == domain)
                .order_by(Trial.position)
            ).all()
            out = []
            for trial in trials:
                queries = s.scalars(
                    select(Query).where(Query.trial_id == trial.id).order_by(Query.iteration)
                ).all()
                for query in queries:
                    candidates = s.scalars(
                        select(Candidate)
                        .where(Candidate.query_id == query.id)
                        .order_by(Candidate.position)
                    ).all()
                    by_id = {c.id: c.trajectory_id for c in candidates}
                    ranking = s.scalars(select(Ranking).where(Ranking.query_id == query.id)).first()
                    first = by_id.get(ranking.ranking[0]) if ranking and ranking.ranking else None
                    out.append(
                        OverlayQuery(
                            trial_id=trial.id,
                            trial_label=_trial_label(trial),
                            variant=trial.variant,
                            iteration=int(query.iteration),
                            candidates=tuple(int(c.trajectory_id) for c in candidates),
                            ranked_first=None if first is None else int(first),
                            predicted_best=None if ranking is None else int(ranking.predicted_best),
                        )
                    )
    finally:
        db.dispose()
    return out


def _trial_label(trial: Any) -> str:
    return f"{trial.block_name} trial {trial.trial_index + 1} ({trial.variant})"


@dataclass
class InspectorHandle:
    server: Any
    port: int
    domain_name: str
    _stop: threading.Event = field(default_factory=threading.Event)
    _threads: list[threading.Thread] = field(default_factory=list)
    state: dict[str, Any] = field(default_factory=dict)

    def wait(self) -> None:
        while not self._stop.wait(0.5):
            pass

    def stop(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2)
        self.server.stop()


def start(
    domain: str,
    *,
    domains_dir: Path,
    host: str = "127.0.0.1",
    port: int = 8080,
    variant: str | None = None,
    study_id: int | None = None,
    participant_id: int | None = None,
    database_url: str | None = None,
) -> InspectorHandle:
    """Start the inspector's viser server and return at once (see :class:`InspectorHandle`)."""
    import viser

    from preflab_robots.trajectory import interpolate

    loaded = domain_file.read(domain_file.path_for(domains_dir, robots.ALIASES.get(domain, domain)))
    robot = scene_domain(loaded, Path(domains_dir))
    if loaded.trajectories is None:
        raise ValueError(f"{robot.name} has no joint trajectories to show")
    variant = variant or (loaded.variants[0] if loaded.variants else "")
    if loaded.variants and variant not in loaded.variants:
        raise ValueError(f"{robot.name} has no variant {variant!r} ({', '.join(loaded.variants)})")
    overlay: list[OverlayQuery] = []
    if study_id is not None and participant_id is not None:
        overlay = load_overlay(
            database_url=database_url,
            study_id=study_id,
            participant_id=participant_id,
            domain=robot.name,
        )

    scene = robot.load_scene(variant)
    model = scene.model
    server = viser.ViserServer(host=host, port=port, label=f"PrefLab · {robot.name}", verbose=False)
    handle = InspectorHandle(server=server, port=server.get_port(), domain_name=robot.name)

    # Robot: a frame per body, its geoms as children.
    body_frames = {}
    meshes = scene_meshes(model)
    for body in sorted({m.body for m in meshes}):
        body_frames[body] = server.scene.add_frame(f"/robot/body_{body}", show_axes=False)
    for m in meshes:
        server.scene.add_mesh_simple(
            f"/robot/body_{m.body}/{m.name}",
            m.vertices.astype(np.float32),
            m.faces,
            color=m.color,
            opacity=m.opacity if m.opacity < 1 else None,
            position=tuple(m.position),
            wxyz=tuple(m.wxyz),
        )

    features = loaded.features
    n, d = features.shape
    cam = layout_view(scene)
    # The scatter stands to the right of the robot as the clip camera sees it.
    az, el = np.deg2rad(cam.azimuth), np.deg2rad(cam.elevation)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    origin = np.array(cam.lookat) + 0.85 * cam.distance * right
    scale = 0.3 * cam.distance
    middle = np.array(cam.lookat) + 0.42 * cam.distance * right
    server.initial_camera.look_at = tuple(middle)
    server.initial_camera.position = tuple(middle - 1.7 * cam.distance * forward)
    server.initial_camera.up = (0.0, 0.0, 1.0)
    points, colors = latent_scatter(features, color_dim=0, origin=origin, scale=scale)
    point_size = 0.012 * cam.distance
    cloud = server.scene.add_point_cloud(
        "/latent/items", points, colors, point_size=point_size, point_shape="circle"
    )
    selected = server.scene.add_point_cloud(
        "/latent/selected",
        points[:1],
        np.array([SELECTED_COLOUR], np.uint8),
        point_size=3 * point_size,
        point_shape="circle",
    )
    server.scene.add_label(
        "/latent/title",
        f"latent features (dims 1-3 of {d})",
        position=tuple(origin + np.array([0, 0, 1.2 * scale])),
    )

    times_per_state = robot.duration_s
    gui = server.gui
    gui.add_markdown(
        f"**{robot.name}** — {n} trajectories, {d}-D {loaded.metadata['representation']['kind']} "
        f"features (reconstruction error "
        f"{loaded.metadata['representation']['reconstruction_error']:.3f})."
    )
    trajectory_id = gui.add_number("trajectory id", 0, min=0, max=n - 1, step=1)
    time_slider = gui.add_slider("time (s)", 0.0, times_per_state, 1 / 30, 0.0)
    play = gui.add_checkbox("play", False)
    color_by = gui.add_dropdown(
        "colour by", [f"dim {i + 1}" for i in range(d)], initial_value="dim 1"
    )
    lock = threading.Lock()

    def show_pose() -> None:
        with lock:
            tid = int(trajectory_id.value)
            state = interpolate(
                loaded.trajectories[tid],
                duration_s=robot.duration_s,
                times=np.array([time_slider.value]),
                kind=robot.interpolation,
            )[0]
            scene.show(state)
            with server.atomic():
                for body, frame in body_frames.items():
                    frame.position = tuple(scene.data.xpos[body])
                    frame.wxyz = tuple(scene.data.xquat[body])
            handle.state["shown"] = (tid, float(time_slider.value))

    def select_item(_: Any = None) -> None:
        tid = int(np.clip(int(trajectory_id.value), 0, n - 1))
        selected.points = points[tid : tid + 1].astype(np.float32)
        show_pose()

    def recolour(_: Any) -> None:
        dim = int(color_by.value.split()[1]) - 1
        cloud.colors = latent_scatter(features, color_dim=dim, origin=origin, scale=scale)[1]

    trajectory_id.on_update(select_item)
    time_slider.on_update(lambda _: show_pose())
    color_by.on_update(recolour)

    if overlay:
        labels = [q.label for q in overlay]
        query_menu = gui.add_dropdown("recorded query", labels, initial_value=labels[0])
        info = gui.add_markdown("")

        def show_query(_: Any = None) -> None:
            q = overlay[labels.index(query_menu.value)]
            ids = list(q.candidates)
            server.scene.add_point_cloud(
                "/latent/candidates",
                points[ids],
                np.array([CANDIDATE_COLOUR] * len(ids), np.uint8),
                point_size=2.2 * point_size,
                point_shape="diamond",
            )
            if q.ranked_first is not None:
                server.scene.add_point_cloud(
                    "/latent/ranked_first",
                    points[[q.ranked_first]],
                    np.array([TOP_COLOUR], np.uint8),
                    point_size=2.8 * point_size,
                    point_shape="diamond",
                )
            if q.predicted_best is not None:
                server.scene.add_point_cloud(
                    "/latent/predicted_best",
                    points[[q.predicted_best]],
                    np.array([PREDICTED_COLOUR], np.uint8),
                    point_size=3.4 * point_size,
                    point_shape="sparkle",
                )
            info.content = (
                f"candidates {ids} (orange); ranked first {q.ranked_first} (green); "
                f"predicted best {q.predicted_best} (magenta)"
            )
            handle.state["overlay_query"] = q

        query_menu.on_update(show_query)
        show_query()

    def player() -> None:
        while not handle._stop.wait(1 / 30):
            if play.value:
                t = time_slider.value + 1 / 30
                time_slider.value = 0.0 if t > times_per_state else round(t, 4)

    thread = threading.Thread(target=player, name="inspector-player", daemon=True)
    thread.start()
    handle._threads.append(thread)
    handle.state["overlay"] = overlay
    handle.state["time"] = time.time()
    select_item()
    return handle
