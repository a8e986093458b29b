"""Low-polygon triangle meshes of round primitives, and adding them to an MjSpec.

Why: MuJoCo draws its analytic capsules, cylinders, ellipsoids and planes
with immediate-mode tessellation on every frame, which on Mesa's CPU
renderer costs ~0.1 ms per capsule and ~0.5 ms per plane; the same shapes as
mesh assets are uploaded once and cost almost nothing per frame. The scenes
therefore build their round parts through :func:`add_shape`. The same
vertex/face arrays feed the viser inspector.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from preflab_robots.gl import headless_mujoco

Mesh = tuple[np.ndarray, np.ndarray]  # vertices (n, 3) float64, faces (m, 3) int32


def _ring_faces(rings: int, segments: int, offset: int = 0) -> list[tuple[int, int, int]]:
    """Quads (as two triangles) between consecutive rings of ``segments`` vertices."""
    faces = []
    for r in range(rings - 1):
        for s in range(segments):
            a = offset + r * segments + s
            b = offset + r * segments + (s + 1) % segments
            c, d = a + segments, b + segments
            faces += [(a, b, d), (a, d, c)]
    return faces


def _surface_of_revolution(profile: np.ndarray, segments: int) -> Mesh:
    """Revolve a (radius, z) profile about z; closes ends that reach the axis or the caps."""
    theta = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    rings = [
        np.column_stack([r * np.cos(theta), r * np.sin(theta), np.full(segments, z)])
        for r, z in profile
    ]
    vertices = np.vstack(rings)
    faces = _ring_faces(len(profile), segments)
    bottom, top = len(vertices), len(vertices) + 1
    vertices = np.vstack([vertices, [0, 0, profile[0][1]], [0, 0, profile[-1][1]]])
    last = (len(profile) - 1) * segments
    for s in range(segments):
        t = (s + 1) % segments
        faces.append((bottom, t, s))
        faces.append((top, last + s, last + t))
    return vertices, np.asarray(faces, dtype=np.int32)


def ellipsoid(radii: tuple[float, float, float], *, segments: int = 16, stacks: int = 9) -> Mesh:
    phi = np.linspace(-np.pi / 2, np.pi / 2, stacks + 2)[1:-1]
    profile = np.column_stack([np.cos(phi), np.sin(phi)])
    vertices, faces = _surface_of_revolution(profile, segments)
    vertices[-2:] = [[0, 0, -1], [0, 0, 1]]
    return vertices * np.asarray(radii, dtype=float), faces


def capsule(radius: float, half_length: float, *, segments: int = 14, cap_stacks: int = 4) -> Mesh:
    phi = np.linspace(0, np.pi / 2, cap_stacks + 1)[1:]
    lower = [(radius * np.sin(p), -half_length - radius * np.cos(p)) for p in phi]
    upper = [(radius * np.sin(p), half_length + radius * np.cos(p)) for p in phi[::-1]]
    vertices, faces = _surface_of_revolution(np.array(lower + upper), segments)
    vertices[-2:] = [[0, 0, -half_length - radius], [0, 0, half_length + radius]]
    return vertices, faces


def cylinder(radius: float, half_height: float, *, segments: int = 18) -> Mesh:
    # Duplicate rims so the caps shade flat and the side smooth.
    profile = np.array([(radius, -half_height), (radius, half_height)])
    side_v, side_f = _surface_of_revolution(profile, segments)
    return side_v, side_f


def box(half: tuple[float, float, float]) -> Mesh:
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    faces = [
        (0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
        (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3),
    ]  # fmt: skip
    return corners * np.asarray(half, dtype=float), np.asarray(faces, dtype=np.int32)


def quat_z_to(direction: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) rotating +z onto ``direction``."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return np.array([1.0, 0, 0, 0]) if d[2] > 0 else np.array([0.0, 1, 0, 0])
    angle = np.arctan2(s, float(np.dot(z, d)))
    axis = axis / s
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def shape_mesh(kind: str, size: tuple[float, ...]) -> Mesh:
    """The mesh of a MuJoCo-style primitive given MuJoCo's ``size`` convention."""
    if kind == "ellipsoid":
        return ellipsoid((size[0], size[1], size[2]))
    if kind == "sphere":
        return ellipsoid((size[0], size[0], size[0]))
    if kind == "capsule":
        return capsule(size[0], size[1])
    if kind == "cylinder":
        return cylinder(size[0], size[1])
    if kind == "box":
        return box((size[0], size[1], size[2]))
    raise ValueError(f"no mesh for primitive {kind!r}")


def add_shape(
    spec: Any,
    body: Any,
    kind: str,
    *,
    name: str,
    size: tuple[float, ...] | list[float],
    rgba: tuple[float, ...] | list[float],
    pos: Any = (0.0, 0.0, 0.0),
    quat: Any = (1.0, 0.0, 0.0, 0.0),
    fromto: Any = None,
    **geom_kwargs: Any,
) -> Any:
    """Add a primitive to ``body`` as a mesh geom (boxes stay analytic: they are cheap).

    ``fromto`` (capsules and cylinders) gives the two end points of the axis,
    as in MJCF, with ``size = (radius,)``.
    """
    mujoco = headless_mujoco()

    size = tuple(float(s) for s in size)
    if fromto is not None:
        a, b = np.asarray(fromto[:3], float), np.asarray(fromto[3:], float)
        pos, quat = (a + b) / 2, quat_z_to(b - a)
        size = (size[0], float(np.linalg.norm(b - a)) / 2)
    if kind == "box":
        return body.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(size),
            pos=list(pos),
            quat=list(quat),
            rgba=list(rgba),
            **geom_kwargs,
        )
    vertices, faces = shape_mesh(kind, size)
    mesh_name = f"mesh_{name}"
    spec.add_mesh(
        name=mesh_name, uservert=vertices.ravel().tolist(), userface=faces.ravel().tolist()
    )
    return body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=mesh_name,
        pos=list(pos),
        quat=list(quat),
        rgba=list(rgba),
        **geom_kwargs,
    )


def _quat_matrix(quat: Any) -> np.ndarray:
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


class StaticBatch:
    """Static scenery drawn as one mesh per colour, collided as exact primitives.

    Why: on Mesa's CPU renderer each drawn geom has a fixed cost, so a person
    proxy of twenty-odd parts costs more than its triangles. Each part added
    here becomes (a) an analytic collision geom in group 3, which is never
    drawn, and (b) triangles appended to a per-colour visual mesh, which
    never collides. Call :meth:`finish` once, after the last part.
    """

    COLLISION_GROUP = 3

    def __init__(self, spec: Any, body: Any, prefix: str) -> None:
        self.spec, self.body, self.prefix = spec, body, prefix
        self._parts: dict[tuple[float, ...], list[Mesh]] = {}

    def add(
        self,
        kind: str,
        *,
        name: str,
        size: tuple[float, ...] | list[float],
        rgba: tuple[float, ...] | list[float],
        pos: Any = (0.0, 0.0, 0.0),
        quat: Any = (1.0, 0.0, 0.0, 0.0),
        fromto: Any = None,
        **geom_kwargs: Any,
    ) -> Any:
        mujoco = headless_mujoco()

        size = tuple(float(s) for s in size)
        if fromto is not None:
            a, b = np.asarray(fromto[:3], float), np.asarray(fromto[3:], float)
            pos, quat = (a + b) / 2, quat_z_to(b - a)
            size = (size[0], float(np.linalg.norm(b - a)) / 2)
        vertices, faces = shape_mesh(kind, size)
        world = vertices @ _quat_matrix(quat).T + np.asarray(pos, dtype=float)
        self._parts.setdefault(tuple(float(c) for c in rgba), []).append((world, faces))
        geom_type = getattr(mujoco.mjtGeom, f"mjGEOM_{kind.upper()}")
        padded = list(size) + [0.0] * (3 - len(size))
        return self.body.add_geom(
            name=name,
            type=geom_type,
            size=padded,
            pos=list(pos),
            quat=list(quat),
            rgba=list(rgba),
            group=self.COLLISION_GROUP,
            **geom_kwargs,
        )

    def finish(self) -> None:
        mujoco = headless_mujoco()

        for i, (rgba, parts) in enumerate(self._parts.items()):
            offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
            vertices = np.vstack([v for v, _ in parts])
            faces = np.vstack([f + o for (_, f), o in zip(parts, offsets, strict=True)])
            mesh_name = f"{self.prefix}_visual_{i}"
            self.spec.add_mesh(
                name=mesh_name, uservert=vertices.ravel().tolist(), userface=faces.ravel().tolist()
            )
            self.body.add_geom(
                name=mesh_name,
                type=mujoco.mjtGeom.mjGEOM_MESH,
                meshname=mesh_name,
                rgba=list(rgba),
                contype=0,
                conaffinity=0,
                group=0,
                density=0,
            )
        self._parts.clear()
