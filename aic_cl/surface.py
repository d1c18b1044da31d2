"""Surface queries on the host: what a ray hit, and the camera's shading points.

:class:`SurfaceCache` holds per-triangle data derived once from a :class:`Scene`
(unit geometric normals, areas, material tables).  :func:`surface_at` turns Embree hits
into positions, oriented normals, albedo (textures looked up here, on the host, so no
kernel ever needs them) and emitted radiance.  :func:`camera_samples` gives the film
position of each pixel's camera ray in a pass (its centre, or jittered within the pixel
as a function of the seed and the pass index alone); :func:`shading_points` traces those
rays.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .points import Lobes, Receivers
from .scene import Scene

__all__ = ["SurfaceCache", "SurfaceHits", "surface_at", "camera_samples", "shading_points"]

#: the Philox key word that tells camera jitter apart from every other stream ('CAMJ')
_CAMERA_STREAM = 0x43414D4A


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
        #: the scene has a material with a Phong lobe: hits then carry their lobes
        self.glossy = any(m.glossy for m in scene.materials)
        if self.glossy:
            self.spec = np.stack([m.specular for m in scene.materials]).astype(np.float64)
            self.exponent = np.array([m.exponent for m in scene.materials], np.float64)


@dataclass(frozen=True, repr=False)
class SurfaceHits:
    """Surface data at hit points, oriented towards the incoming ray's origin.

    position (n, 3) float64; ng, ns (n, 3) unit geometric / shading normals on the side
    the ray came from; albedo (n, 3) (zero on the back of one-sided materials);
    emission (n, 3) radiance towards the ray origin (zero from an emitter's back);
    spec (n, 3), exponent (n,): the Phong lobe (ks zero where albedo is), None when the
    scene has no glossy material.
    """

    position: np.ndarray
    ng: np.ndarray
    ns: np.ndarray
    albedo: np.ndarray
    emission: np.ndarray
    spec: np.ndarray | None = None
    exponent: np.ndarray | None = None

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
    spec = exponent = None
    if cache.glossy:
        spec = cache.spec[mat].copy()
        spec[black] = 0.0
        exponent = cache.exponent[mat]
    return SurfaceHits(pos, ng * sign, ns * sign, albedo, emission, spec, exponent)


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


def camera_samples(camera, pass_index: int = 0, seed: int = 0, jitter: bool = False) -> np.ndarray:
    """Film positions (H W, 2) float64 of one camera ray per pixel (row-major; x right, y
    down, pixel (i, j) covering [i, i + 1) x [j, j + 1)): the pixel centres, or with
    ``jitter`` uniform within each pixel, drawn from a Philox stream keyed by ``seed`` and
    ``pass_index`` alone (the same rays for every method and every render of that pass)."""
    py, px = np.mgrid[0:camera.height, 0:camera.width]
    pos = np.stack([px.ravel(), py.ravel()], axis=1).astype(np.float64)
    if not jitter:
        return pos + 0.5
    rng = np.random.Generator(np.random.Philox(key=[int(seed), (int(pass_index) << 32) | _CAMERA_STREAM]))
    return pos + rng.random(pos.shape)


def shading_points(scene: Scene, tracer, cache: SurfaceCache | None = None, film_pos: np.ndarray | None = None):
    """Shading points of the scene's camera, one ray per pixel through its film position
    ``film_pos`` (H W, 2) (:func:`camera_samples`; default: the pixel centres).

    Returns
    -------
    receivers : :class:`Receivers` for the pixels whose ray hit a surface
    emitted : (H * W, 3) float32, radiance of emitters seen directly (area lights; the
        environment where the ray leaves the scene; zero elsewhere)
    """
    cache = cache or SurfaceCache(scene)
    cam = scene.camera
    if film_pos is None:
        film_pos = camera_samples(cam)
    d = cam.ray_directions(film_pos[:, 0], film_pos[:, 1])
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
    lobes = Lobes(-d[idx], s.spec, s.exponent) if cache.glossy else None
    rec = Receivers(
        position=s.position,
        normal=s.ns,
        ray_origin=s.position + tracer.eps * s.ng,
        brdf=s.albedo / np.pi,
        pixel=idx,
        glossy=lobes,
    )
    return rec, emitted
