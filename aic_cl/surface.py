"""Surface queries on the host: what a ray hit, and the camera's shading points.

:class:`SurfaceCache` holds per-triangle data derived once from a :class:`Scene`
(unit geometric normals, areas, material tables).  :func:`surface_at` turns Embree hits
into positions, oriented normals, albedo (textures looked up here, on the host, so no
kernel ever needs them) and emitted radiance.  :func:`shading_points` traces one camera
ray per pixel through its centre.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .bsdf import diffuse_albedo, glass_of, material_table
from .points import Lobes, Receivers
from .scene import Scene

__all__ = ["SurfaceCache", "SurfaceHits", "surface_at", "shading_points"]


class SurfaceCache:
    """Per-triangle tables of a scene, computed once."""

    def __init__(self, scene: Scene):
        self.scene = scene
        p = scene.positions.astype(np.float64)
        tri = scene.triangles
        self.p0, self.e1, self.e2 = p[tri[:, 0]], p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]]
        cross = np.cross(self.e1, self.e2)
        norm = np.linalg.norm(cross, axis=1)
        self.area = 0.5 * norm
        # Degenerate triangles get a zero normal: nothing reflects or emits from them
        self.ng = cross / np.where(norm > 0, norm, 1.0)[:, None]
        self.albedo = np.stack([m.reflectance for m in scene.materials]).astype(np.float64) if scene.materials \
            else np.zeros((1, 3))
        self.twosided = np.array([m.twosided for m in scene.materials] or [False])
        self.is_textured = np.array([m.texture is not None for m in scene.materials] or [False])
        self.textured = np.flatnonzero(self.is_textured)  # their indices, ascending
        #: the scene has a non-diffuse material (glass included): hits then carry their lobes
        self.glossy = any(m.glossy or glass_of(m) is not None for m in scene.materials)
        if self.glossy:
            self.spec = np.stack([m.specular for m in scene.materials]).astype(np.float64)
            #: the material table (aic_cl.bsdf.material_table) and each material's row (-1: diffuse)
            self.table, self.row = material_table(scene.materials)
            #: materials whose diffuse part depends on the direction (coatings, conductors)
            self.coated = np.flatnonzero([m.kind not in ("diffuse", "phong") for m in scene.materials])
            #: materials with a delta reflection (plastic's coat, the smooth conductor)
            self.is_delta = np.array([m.delta for m in scene.materials])


@dataclass(frozen=True, repr=False)
class SurfaceHits:
    """Surface data at hit points, oriented towards the incoming ray's origin.

    position (n, 3) float64; ng, ns (n, 3) unit geometric / shading normals on the side
    the ray came from; albedo (n, 3) (zero on the back of one-sided materials);
    emission (n, 3) radiance towards the ray origin (zero from an emitter's back);
    spec (n, 3), material (n,): the specular colour (zero where albedo is) and the row of
    the material table (:mod:`aic_cl.bsdf`, -1 for diffuse materials), None when the scene
    has no glossy material.  For coated materials albedo is the effective diffuse albedo
    towards the ray's origin (:func:`aic_cl.bsdf.diffuse_albedo`), zero for conductors and
    glass; front (n,): the ray arrived on the front side (the geometric normal's), glossy
    scenes only.
    """

    position: np.ndarray
    ng: np.ndarray
    ns: np.ndarray
    albedo: np.ndarray
    emission: np.ndarray
    spec: np.ndarray | None = None
    material: np.ndarray | None = None
    front: np.ndarray | None = None

    def __repr__(self):
        return f"SurfaceHits(n={len(self.position)})"


def surface_at(cache: SurfaceCache, prim: np.ndarray, u: np.ndarray, v: np.ndarray,
               direction: np.ndarray) -> SurfaceHits:
    """Surface data at the hits ``prim, u, v`` of rays travelling along ``direction`` (n, 3)."""
    scene = cache.scene
    u = u.astype(np.float64)[:, None]
    v = v.astype(np.float64)[:, None]
    w = 1.0 - u - v
    # rows by take(): faster than fancy indexing, the same rows
    pos = cache.p0.take(prim, axis=0) + u * cache.e1.take(prim, axis=0) + v * cache.e2.take(prim, axis=0)
    tri = scene.triangles.take(prim, axis=0)
    nrm = scene.normals
    ns = (w * nrm.take(tri[:, 0], axis=0) + u * nrm.take(tri[:, 1], axis=0)
          + v * nrm.take(tri[:, 2], axis=0)).astype(np.float64)
    ng = cache.ng[prim]
    # Interpolated normals can be zero or point below the surface: fall back to ng
    ns_len = np.linalg.norm(ns, axis=1)
    bad = ~(ns_len > 1e-12)
    ns = np.where(bad[:, None], ng, ns / np.where(bad, 1.0, ns_len)[:, None])
    ns = np.where((np.einsum("ij,ij->i", ns, ng) < 0)[:, None], -ns, ns)

    front = np.einsum("ij,ij->i", ng, np.asarray(direction, np.float64)) < 0
    sign = np.where(front, 1.0, -1.0)[:, None]
    mat = scene.tri_material[prim]
    albedo = cache.albedo[mat].copy()
    if cache.textured.size:
        # the hits on textured materials, grouped by material (one gather, then a slice each)
        tex = np.flatnonzero(cache.is_textured[mat])
        order = tex[np.argsort(mat[tex], kind="stable")]
        uvs = scene.uvs[tri[order]].astype(np.float64)
        uv = w[order] * uvs[:, 0] + u[order] * uvs[:, 1] + v[order] * uvs[:, 2]
        mats = mat[order]
        for mi, a, b in zip(cache.textured, np.searchsorted(mats, cache.textured),
                            np.searchsorted(mats, cache.textured, side="right")):
            if b > a:
                albedo[order[a:b]] = scene.materials[mi].texture.lookup(uv[a:b])
    black = ~(front | cache.twosided[mat])
    albedo[black] = 0.0
    emission = np.where(front[:, None], scene.tri_emission[prim], 0.0)
    spec = row = None
    if cache.glossy:
        spec = cache.spec[mat].copy()
        spec[black] = 0.0
        row = cache.row[mat]
        if cache.coated.size:
            cos_own = -np.einsum("ij,ij->i", ns * sign, np.asarray(direction, np.float64))
            for mi in cache.coated:
                sel = np.flatnonzero(mat == mi)
                if sel.size:
                    albedo[sel] = diffuse_albedo(scene.materials[mi], albedo[sel], cos_own[sel],
                                                 cache.table[cache.row[mi]])
    return SurfaceHits(pos, ng * sign, ns * sign, albedo, emission, spec, row, front if cache.glossy else None)


def _surface_chunks(tracer, cache: SurfaceCache, prim, u, v, direction) -> SurfaceHits:
    """:func:`surface_at` over chunks of the hits on the tracer's threads (every value is
    computed per hit, so the chunks change nothing but the time)."""
    parts = {}

    def run(s):
        parts[s.start] = surface_at(cache, prim[s], u[s], v[s], direction[s])

    tracer.map_chunks(run, len(prim))
    parts = [parts[k] for k in sorted(parts)]
    if len(parts) == 1:
        return parts[0]
    cat = {}
    for f in dataclasses.fields(SurfaceHits):
        vals = [getattr(p, f.name) for p in parts]
        cat[f.name] = None if vals[0] is None else np.concatenate(vals)
    return SurfaceHits(**cat)


def shading_points(scene: Scene, tracer, cache: SurfaceCache | None = None):
    """Shading points of the scene's camera, one ray per pixel through its centre.

    Returns
    -------
    receivers : :class:`Receivers` for the pixels whose ray hit a surface
    emitted : (H * W, 3) float32, radiance of emitters seen directly (area lights; the
        environment where the ray leaves the scene; zero elsewhere)
    """
    cache = cache or SurfaceCache(scene)
    cam = scene.camera
    py, px = np.mgrid[0:cam.height, 0:cam.width]
    d = cam.ray_directions(px.ravel() + 0.5, py.ravel() + 0.5)
    o = np.broadcast_to(cam.origin, d.shape)
    # Start rays at the near clip plane: t is measured along unit directions
    cos_axis = d @ cam.to_world[:3, 2] / np.linalg.norm(cam.to_world[:3, 2])
    tnear = cam.near / np.maximum(cos_axis, 1e-6)
    o_near = o + d * tnear[:, None]
    far = np.maximum(cam.far / np.maximum(cos_axis, 1e-6) - tnear, 0.0)
    hits = tracer.intersect(o_near, d, far)
    emitted = np.zeros((d.shape[0], 3), np.float32)
    if scene.environment is not None:  # rays that leave the scene see the environment
        miss = np.flatnonzero(~hits.hit)
        emitted[miss] = scene.environment.eval(d[miss])
    idx = np.flatnonzero(hits.hit)
    if idx.size == 0:
        return Receivers(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0),
                         Lobes.zeros(0) if cache.glossy else None), emitted
    s = _surface_chunks(tracer, cache, hits.prim[idx], hits.u[idx], hits.v[idx], d[idx])
    emitted[idx] = s.emission
    lobes = Lobes(-d[idx], s.spec, s.material, cache.table) if cache.glossy else None
    rec = Receivers(
        position=s.position,
        normal=s.ns,
        ray_origin=s.position + tracer.eps * s.ng,
        brdf=s.albedo / np.pi,
        pixel=idx,
        glossy=lobes,
    )
    return rec, emitted
