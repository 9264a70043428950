"""The robot's own surface, as points: its description (the MuJoCo model's geoms) placed by its
joint state.

A real robot knows its links' shapes (its URDF / meshes) and, from its joint encoders, where
each link is; the camera sees the same links. Comparing the two is how a camera's extrinsics
and depth scale are checked online (:mod:`geomanip.perception.calibration`). This module
samples each robot geom's surface once, in the geom's own frame, and places the samples with
the geom's current pose (forward kinematics of the robot's joints — proprioception; no object
state is read).

Sampling (deterministic, seed 0), with ``a`` the target spacing in metres:

* mesh: ``⌈A / a²⌉`` points on its triangles, area-weighted (``A``: the mesh's area);
* box with half-sizes ``(x, y, z)``: each face in proportion to its area;
* sphere, capsule, cylinder, ellipsoid: by area on their analytic surfaces.

Planes and height fields (floors) are not robot links and are skipped.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.render import mujoco

DEFAULT_SPACING_M = 0.01
"""Target distance between neighbouring samples, metres."""


def _count(area_m2: float, spacing_m: float) -> int:
    return max(4, int(np.ceil(area_m2 / (spacing_m * spacing_m))))


def _mesh_samples(model: mujoco.MjModel, mesh_id: int, spacing_m: float,
                  rng: np.random.Generator) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    v0, nv = int(model.mesh_vertadr[mesh_id]), int(model.mesh_vertnum[mesh_id])
    f0, nf = int(model.mesh_faceadr[mesh_id]), int(model.mesh_facenum[mesh_id])
    verts = np.asarray(model.mesh_vert[v0:v0 + nv], dtype=np.float64)
    faces = np.asarray(model.mesh_face[f0:f0 + nf], dtype=np.int64)
    if len(faces) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    cross = np.cross(b - a, c - a)
    areas = 0.5 * np.linalg.norm(cross, axis=1)
    total = float(areas.sum())
    if total <= 0.0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    normals = cross / np.maximum(2.0 * areas, 1e-18)[:, None]
    n = _count(total, spacing_m)
    tri = rng.choice(len(faces), size=n, p=areas / total)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    pts = ((1 - s)[:, None] * a[tri] + (s * (1 - r2))[:, None] * b[tri]
           + (s * r2)[:, None] * c[tri])
    return pts, normals[tri]


def _box_samples(half: NDArray[np.float64], spacing_m: float,
                 rng: np.random.Generator) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    out, nrm = [], []
    for axis in range(3):
        u, w = [i for i in range(3) if i != axis]
        area = 4.0 * half[u] * half[w]
        n = _count(area, spacing_m)
        for sign in (-1.0, 1.0):
            p = np.empty((n, 3))
            p[:, axis] = sign * half[axis]
            p[:, u] = rng.uniform(-half[u], half[u], n)
            p[:, w] = rng.uniform(-half[w], half[w], n)
            out.append(p)
            q = np.zeros((n, 3))
            q[:, axis] = sign
            nrm.append(q)
    return np.concatenate(out), np.concatenate(nrm)


def _unit_sphere(n: int, rng: np.random.Generator) -> NDArray[np.float64]:
    v = rng.normal(size=(n, 3))
    return np.asarray(v / np.linalg.norm(v, axis=1, keepdims=True), dtype=np.float64)


def _round_samples(kind: int, size: NDArray[np.float64], spacing_m: float,
                   rng: np.random.Generator) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r = float(size[0])
    if kind == int(mujoco.mjtGeom.mjGEOM_SPHERE):
        u = _unit_sphere(_count(4 * np.pi * r * r, spacing_m), rng)
        return r * u, u
    if kind == int(mujoco.mjtGeom.mjGEOM_ELLIPSOID):
        mean_r = float(np.mean(size[:3]))
        u = _unit_sphere(_count(4 * np.pi * mean_r ** 2, spacing_m), rng)
        n = u / size[:3]  # the gradient of Σ (x_i / a_i)² at x = a ∘ u
        return u * size[:3], n / np.linalg.norm(n, axis=1, keepdims=True)
    h = float(size[1])
    n_side = _count(2 * np.pi * r * 2 * h, spacing_m)
    phi = rng.uniform(0, 2 * np.pi, n_side)
    radial = np.stack([np.cos(phi), np.sin(phi), np.zeros(n_side)], axis=1)
    side = r * radial
    side[:, 2] = rng.uniform(-h, h, n_side)
    if kind == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
        u = _unit_sphere(_count(4 * np.pi * r * r, spacing_m), rng)
        caps = r * u
        caps[:, 2] += np.where(caps[:, 2] >= 0, h, -h)
        return np.concatenate([side, caps]), np.concatenate([radial, u])
    n_cap = _count(np.pi * r * r, spacing_m)
    rad = r * np.sqrt(rng.random(2 * n_cap))
    ang = rng.uniform(0, 2 * np.pi, 2 * n_cap)
    sign = np.concatenate([np.ones(n_cap), -np.ones(n_cap)])
    cap = np.stack([rad * np.cos(ang), rad * np.sin(ang), h * sign], axis=1)
    cap_n = np.stack([np.zeros(2 * n_cap), np.zeros(2 * n_cap), sign], axis=1)
    return np.concatenate([side, cap]), np.concatenate([radial, cap_n])


def geom_surface_samples(
    model: mujoco.MjModel, geom: int, spacing_m: float = DEFAULT_SPACING_M,
    *, rng: np.random.Generator | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points on the surface of ``geom`` and their outward unit normals, both (N, 3) in the
    geom's own frame (points in metres); empty for a plane or height field."""
    rng = rng if rng is not None else np.random.default_rng(0)
    kind = int(model.geom_type[geom])
    size = np.asarray(model.geom_size[geom], dtype=np.float64)
    if kind == int(mujoco.mjtGeom.mjGEOM_MESH):
        return _mesh_samples(model, int(model.geom_dataid[geom]), spacing_m, rng)
    if kind == int(mujoco.mjtGeom.mjGEOM_BOX):
        return _box_samples(size, spacing_m, rng)
    if kind in (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_ELLIPSOID),
                int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)):
        return _round_samples(kind, size, spacing_m, rng)
    return np.zeros((0, 3)), np.zeros((0, 3))


@dataclass(frozen=True)
class RobotSurface:
    """Surface samples of the robot's geoms, each in its geom's frame.

    Attributes:
        geoms: the geom ids, one per block.
        local: per geom, (N_g, 3) samples in that geom's frame, metres.
        normals: per geom, (N_g, 3) outward unit normals of the samples, same frame.
    """

    geoms: tuple[int, ...]
    local: tuple[NDArray[np.float64], ...]
    normals: tuple[NDArray[np.float64], ...]

    @classmethod
    def of(cls, model: mujoco.MjModel, geoms: Sequence[int],
           spacing_m: float = DEFAULT_SPACING_M) -> RobotSurface:
        """Sample ``geoms`` of ``model`` (one generator, seed 0: the same samples every time)."""
        rng = np.random.default_rng(0)
        kept, local, normals = [], [], []
        for g in geoms:
            pts, nrm = geom_surface_samples(model, int(g), spacing_m, rng=rng)
            if len(pts):
                kept.append(int(g))
                local.append(pts)
                normals.append(nrm)
        return cls(geoms=tuple(kept), local=tuple(local), normals=tuple(normals))

    def world(self, geom_xpos: NDArray[np.float64], geom_xmat: NDArray[np.float64]) -> NDArray[np.float64]:
        """All samples in world coordinates for the geoms' poses ``x = R_g p + t_g`` (the
        robot's forward kinematics: ``geom_xpos``/``geom_xmat`` of the robot's own geoms),
        (N, 3) metres."""
        return self.world_with_normals(geom_xpos, geom_xmat)[0]

    def world_with_normals(
        self, geom_xpos: NDArray[np.float64], geom_xmat: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`world` and the samples' outward unit normals ``R_g n`` in world, (N, 3) each."""
        if not self.geoms:
            return np.zeros((0, 3)), np.zeros((0, 3))
        out, nrm = [], []
        for g, pts, n in zip(self.geoms, self.local, self.normals, strict=True):
            R = np.asarray(geom_xmat[g], dtype=np.float64).reshape(3, 3)
            out.append(pts @ R.T + np.asarray(geom_xpos[g], dtype=np.float64))
            nrm.append(n @ R.T)
        return np.concatenate(out), np.concatenate(nrm)
