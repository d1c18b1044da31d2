"""Mitsuba's analytic shapes, tessellated in local space (Mitsuba's definitions).

``rectangle`` (2 triangles), ``cube`` (12, flat), ``sphere`` (UV sphere, 48 x 24 -> 2208
triangles, smooth normals), ``disk`` (128-segment fan).  Sphere and disk vertices are
scaled outwards slightly so that the tessellated area equals the analytic one (4 pi r^2,
pi r^2): area lights keep Mitsuba's emitted power.  Texture coordinates are stored with
``v`` up (see :mod:`aic_cl.scene.meshfiles`): Mitsuba's ``v`` is replaced by ``1 - v``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .meshpart import MeshPart

__all__ = ["rectangle", "cube", "sphere", "disk"]


def rectangle() -> MeshPart:
    """[-1, 1]^2 at z = 0, normal +z, 2 triangles."""
    p = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]])
    uv_mi = (p[:, :2] + 1.0) * 0.5
    return MeshPart(
        positions=p,
        faces=np.array([[0, 1, 2], [2, 3, 0]], np.int64),
        normals=np.tile([0.0, 0.0, 1.0], (4, 1)),
        uvs=np.stack([uv_mi[:, 0], 1.0 - uv_mi[:, 1]], axis=1),
    )


def cube() -> MeshPart:
    """[-1, 1]^3, outward normals, 12 triangles, 24 vertices (no sharing between faces)."""
    ps, ns, uvs, fs = [], [], [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sign
            u_ax, v_ax = [a for a in range(3) if a != axis]
            # choose tangent u, v so that u x v = n (counter-clockwise seen from outside)
            u = np.zeros(3)
            v = np.zeros(3)
            u[u_ax] = 1.0
            v[v_ax] = 1.0
            if np.dot(np.cross(u, v), n) < 0:
                u = -u
            base = len(ps) * 4
            quad = [n - u - v, n + u - v, n + u + v, n - u + v]
            ps.append(np.array(quad))
            ns.append(np.tile(n, (4, 1)))
            uvs.append(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))
            fs.append(np.array([[0, 1, 2], [2, 3, 0]]) + base)
    return MeshPart(
        positions=np.concatenate(ps),
        faces=np.concatenate(fs).astype(np.int64),
        normals=np.concatenate(ns),
        uvs=np.concatenate(uvs),
    )


def sphere(n_phi: int = 48, n_theta: int = 24) -> MeshPart:
    """Unit sphere at the origin: UV sphere, smooth outward normals, area 4 pi exactly."""
    th = np.linspace(0.0, math.pi, n_theta + 1)
    ph = np.linspace(0.0, 2.0 * math.pi, n_phi + 1)
    T, P = np.meshgrid(th, ph, indexing="ij")  # (n_theta+1, n_phi+1)
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1).reshape(-1, 3)
    d[np.abs(d) < 1e-15] = 0.0
    uv_mi = np.stack([P / (2 * math.pi), T / math.pi], axis=-1).reshape(-1, 2)
    idx = np.arange((n_theta + 1) * (n_phi + 1)).reshape(n_theta + 1, n_phi + 1)
    a = idx[:-1, :-1]
    b = idx[1:, :-1]
    c = idx[1:, 1:]
    e = idx[:-1, 1:]
    # going down in theta (b) then along phi (c) is counter-clockwise seen from outside
    t1 = np.stack([a, b, c], axis=-1)[:-1, :]  # b, c coincide at the south pole: skip that row
    t2 = np.stack([a, c, e], axis=-1)[1:, :]  # a, e coincide at the north pole
    faces = np.concatenate([t1.reshape(-1, 3), t2.reshape(-1, 3)]).astype(np.int64)
    part = MeshPart(positions=d, faces=faces, normals=d.copy(), uvs=np.stack([uv_mi[:, 0], 1 - uv_mi[:, 1]], 1))
    c_, _ = part.face_geometry()
    cen = d[faces].mean(axis=1)
    if np.mean(np.sum(c_ * cen, axis=1) > 0) < 0.5:
        part = replace(part, faces=faces[:, ::-1].copy())
    s = math.sqrt(4.0 * math.pi / part.area())
    return replace(part, positions=part.positions * s)


def disk(segments: int = 128) -> MeshPart:
    """Unit disk at z = 0, normal +z, triangle fan; area pi exactly."""
    ph = np.linspace(0.0, 2.0 * math.pi, segments + 1)[:-1]
    ring = np.stack([np.cos(ph), np.sin(ph), np.zeros_like(ph)], axis=1)
    p = np.concatenate([np.zeros((1, 3)), ring])
    i = np.arange(segments)
    faces = np.stack([np.zeros_like(i), 1 + i, 1 + (i + 1) % segments], axis=1).astype(np.int64)
    r = np.linalg.norm(p[:, :2], axis=1)
    phi = np.mod(np.arctan2(p[:, 1], p[:, 0]), 2 * math.pi) / (2 * math.pi)
    part = MeshPart(positions=p, faces=faces, normals=np.tile([0.0, 0.0, 1.0], (len(p), 1)),
                    uvs=np.stack([r, 1.0 - phi], axis=1))
    s = math.sqrt(math.pi / part.area())
    return replace(part, positions=part.positions * np.array([s, s, 1.0]))
