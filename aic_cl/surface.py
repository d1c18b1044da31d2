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

from .bsdf import diffuse_albedo, glass_of, is_anisotropic, material_table
from .points import Lobes, Receivers
from .scene import Scene

__all__ = ["SurfaceCache", "SurfaceHits", "surface_at", "camera_samples", "camera_rays", "shading_points",
           "receiver_lobes", "triangle_dp_du", "shading_tangents"]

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
        #: the scene has a non-diffuse material (glass included): hits then carry their lobes
        self.glossy = any(m.glossy or glass_of(m) is not None for m in scene.materials)
        #: the scene has a delta surface: camera rays follow the specular chain
        self.chain = any(m.delta_bsdf is not None for m in scene.materials)
        #: bump / normal maps: (material index, NormalPerturbation) of the materials that have one
        self.bumped = [(i, m.normals) for i, m in enumerate(scene.materials) if m.normals is not None]
        self.is_bumped = np.array([m.normals is not None for m in scene.materials] or [False])
        if self.glossy:
            self.spec = np.stack([m.specular for m in scene.materials]).astype(np.float64)
            #: the material table (aic_cl.bsdf.material_table) and each material's row (-1: diffuse)
            self.table, self.row = material_table(scene.materials)
            #: materials whose diffuse part depends on the direction (coatings, conductors)
            self.coated = np.flatnonzero([m.kind not in ("diffuse", "phong") for m in scene.materials])
            #: materials with a delta reflection (plastic's coat, the smooth conductor)
            self.is_delta = np.array([m.delta for m in scene.materials])
        #: an anisotropic lobe in the scene (feature ``anisotropic``): hits carry tangents, from
        #: each triangle's dp/du (T, 3)
        self.aniso = self.glossy and is_anisotropic(self.table)
        if self.aniso:
            self.dp_du = triangle_dp_du(scene, self.e1, self.e2, self.ng)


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
    scenes only; tangent (n, 3): the shading frame's unit ``s`` (:func:`shading_tangents`),
    scenes with an anisotropic lobe only; ns_base (n, 3): the shading normal before the bump
    or normal map (on the same side as ``ns``), scenes with one only.
    """

    position: np.ndarray
    ng: np.ndarray
    ns: np.ndarray
    albedo: np.ndarray
    emission: np.ndarray
    spec: np.ndarray | None = None
    material: np.ndarray | None = None
    front: np.ndarray | None = None
    tangent: np.ndarray | None = None
    ns_base: np.ndarray | None = None

    def __repr__(self):
        return f"SurfaceHits(n={len(self.position)})"

    def take(self, idx) -> "SurfaceHits":
        """The hits ``idx`` (an index array or mask)."""
        return SurfaceHits(**{f.name: None if getattr(self, f.name) is None else getattr(self, f.name)[idx]
                              for f in dataclasses.fields(self)})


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
          + v * nrm.take(tri[:, 2], axis=0)).astype(np.float64, copy=False)
    ng = cache.ng.take(prim, axis=0)
    # Interpolated normals can be zero or point below the surface: fall back to ng
    ns_len = np.linalg.norm(ns, axis=1)
    bad = ~(ns_len > 1e-12)
    ns = np.where(bad[:, None], ng, ns / np.where(bad, 1.0, ns_len)[:, None])
    ns = np.where((np.einsum("ij,ij->i", ns, ng) < 0)[:, None], -ns, ns)
    ns_base = None
    if cache.bumped:
        ns_base = ns
        ns = perturbed_normals(cache, prim, u[:, 0], v[:, 0], ns, ng)

    front = np.einsum("ij,ij->i", ng, np.asarray(direction, np.float64)) < 0
    sign = np.where(front, 1.0, -1.0)[:, None]
    mat = scene.tri_material[prim]
    albedo = cache.albedo.take(mat, axis=0)  # a new array, written below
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
        spec = cache.spec.take(mat, axis=0)
        spec[black] = 0.0
        row = cache.row[mat]
        if cache.coated.size:
            cos_own = -np.einsum("ij,ij->i", ns * sign, np.asarray(direction, np.float64))
            for mi in cache.coated:
                sel = np.flatnonzero(mat == mi)
                if sel.size:
                    albedo[sel] = diffuse_albedo(scene.materials[mi], albedo[sel], cos_own[sel],
                                                 cache.table[cache.row[mi]])
    tangent = shading_tangents(cache.dp_du.take(prim, axis=0), ns) if cache.aniso else None
    return SurfaceHits(pos, ng * sign, ns * sign, albedo, emission, spec, row, front if cache.glossy else None,
                       tangent, None if ns_base is None else ns_base * sign)


def _coordinate_s(n: np.ndarray) -> np.ndarray:
    """The first axis (n, 3) of Mitsuba's ``coordinate_system(n)`` (Duff et al.'s branchless frame)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    return np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)


def triangle_dp_du(scene: Scene, e1: np.ndarray, e2: np.ndarray, ng: np.ndarray) -> np.ndarray:
    """dp/du (T, 3) float64 of each triangle as Mitsuba 3's mesh computes it: from the edges
    and the uv differences, ``(duv2.v e1 - duv1.v e2) / det``; where the uv determinant is 0
    (degenerate uvs) the first axis of ``coordinate_system`` of the face normal; a triangle
    without uvs (all three zero, as the scene stores a shape without them) takes the
    barycentric parametrisation, dp/du = e1 (Mitsuba 3.9's meshes without texcoords)."""
    tri = scene.triangles
    uv = scene.uvs.astype(np.float64)
    d1, d2 = uv[tri[:, 1]] - uv[tri[:, 0]], uv[tri[:, 2]] - uv[tri[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    ok = det != 0
    out = (d2[:, 1:2] * e1 - d1[:, 1:2] * e2) / np.where(ok, det, 1.0)[:, None]
    if not ok.all():
        out[~ok] = _coordinate_s(ng[~ok])
        none = ~np.any(uv[tri] != 0, axis=(1, 2))
        out[none] = e1[none]
    return out


def shading_tangents(dp_du: np.ndarray, ns: np.ndarray) -> np.ndarray:
    """The shading frame's ``s`` (n, 3): ``dp/du - ns (ns . dp/du)`` normalised (Mitsuba's
    ``SurfaceInteraction::initialize_sh_frame``; a normal map's frame alike), at unit shading
    normals ``ns``; ``coordinate_system(ns)``'s first axis where dp/du is along ``ns`` or zero.
    Bump maps: the unperturbed dp/du (Mitsuba's bumpmap tilts dp/du along the normal first)."""
    s = dp_du - ns * np.einsum("ij,ij->i", ns, dp_du)[:, None]
    ls = np.linalg.norm(s, axis=1)
    bad = ~(ls > 1e-12 * np.maximum(np.linalg.norm(dp_du, axis=1), 1e-300))
    s = s / np.where(bad, 1.0, ls)[:, None]
    if bad.any():
        s[bad] = _coordinate_s(ns[bad])
    return s


def _uv_frame(cache: SurfaceCache, prim: np.ndarray, u: np.ndarray, v: np.ndarray):
    """Texture coordinates (n, 2) and the position's derivatives dp/du, dp/dv (n, 3) at hits
    (Mitsuba's mesh: from the triangle's edges and uv differences; a triangle without a uv
    parametrisation gets a frame about its geometric normal)."""
    scene = cache.scene
    tri = scene.triangles[prim]
    uv0, uv1, uv2 = (scene.uvs[tri[:, i]].astype(np.float64) for i in range(3))
    w = (1.0 - u - v)[:, None]
    uv = w * uv0 + u[:, None] * uv1 + v[:, None] * uv2
    d1, d2 = uv1 - uv0, uv2 - uv0
    det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    e1, e2 = cache.e1[prim], cache.e2[prim]
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)[:, None]
    dp_du = (d2[:, 1:2] * e1 - d1[:, 1:2] * e2) * inv
    dp_dv = (-d2[:, 0:1] * e1 + d1[:, 0:1] * e2) * inv
    if not ok.all():  # any frame in the plane: the geometric normal's coordinate system
        n = cache.ng[prim[~ok]]
        a = np.where((np.abs(n[:, 0]) > 0.9)[:, None], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
        s = np.cross(a, n)
        s /= np.maximum(np.linalg.norm(s, axis=1), 1e-300)[:, None]
        dp_du[~ok], dp_dv[~ok] = s, np.cross(n, s)
    return uv, dp_du, dp_dv


def height_gradient(tex, uv: np.ndarray) -> np.ndarray:
    """(n, 2) gradient d/du, d/dv of a texture's bilinear luminance at ``uv`` (n, 2), in
    units per uv (as :meth:`aic_cl.scene.Texture.lookup` places its texels)."""
    img = tex.image
    h, w = img.shape[:2]
    lum = (img.reshape(h * w, -1)[:, :3].astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722]))
    x = uv[:, 0] * w - 0.5
    y = (1.0 - uv[:, 1]) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    xa, xb = x0 % w, (x0 + 1) % w
    ya, yb = (y0 % h) * w, ((y0 + 1) % h) * w
    t00, t01, t10, t11 = lum[ya + xa], lum[ya + xb], lum[yb + xa], lum[yb + xb]
    d_dx = (t01 - t00) * (1 - fy) + (t11 - t10) * fy
    d_dy = (t10 - t00) * (1 - fx) + (t11 - t01) * fx
    return np.stack([d_dx * w, -d_dy * h], axis=1)


def perturbed_normals(cache: SurfaceCache, prim, u, v, ns: np.ndarray, ng: np.ndarray) -> np.ndarray:
    """Shading normals ``ns`` (n, 3) (unit, on the side of the geometric normals ``ng``) with
    the scene's bump and normal maps applied, as Mitsuba 3's ``bumpmap`` and ``normalmap``:

    * bumpmap: ``g = scale * grad h(uv)``; ``dp/du' = dp/du + n (g_u - n . dp/du)`` and the
      same in v; the normal is ``dp/du' x dp/dv'``, turned to the geometric normal's side;
    * normalmap: ``m = 2 rgb - 1`` in the shading frame ``(s, t, n)``,
      ``s = dp/du - n (n . dp/du)`` normalised, ``t = n x s``.
    """
    mat = cache.scene.tri_material[prim]
    out = ns.copy()
    for mi, op in cache.bumped:
        sel = np.flatnonzero(mat == mi)
        if not sel.size:
            continue
        n = ns[sel]
        uv, dp_du, dp_dv = _uv_frame(cache, prim[sel], u[sel].astype(np.float64), v[sel].astype(np.float64))
        if op.kind == "bumpmap":
            g = op.scale * height_gradient(op.texture, uv)
            du = dp_du + n * (g[:, 0] - np.einsum("ij,ij->i", n, dp_du))[:, None]
            dv = dp_dv + n * (g[:, 1] - np.einsum("ij,ij->i", n, dp_dv))[:, None]
            m = np.cross(du, dv)
        else:
            t = op.texture.lookup(uv).astype(np.float64) * 2.0 - 1.0
            s_ = dp_du - n * np.einsum("ij,ij->i", n, dp_du)[:, None]
            s_ /= np.maximum(np.linalg.norm(s_, axis=1), 1e-300)[:, None]
            m = s_ * t[:, 0:1] + np.cross(n, s_) * t[:, 1:2] + n * t[:, 2:3]
        length = np.linalg.norm(m, axis=1)
        good = length > 1e-12
        m = np.where(good[:, None], m / np.where(good, length, 1.0)[:, None], n)
        m = np.where((np.einsum("ij,ij->i", m, ng[sel]) < 0)[:, None], -m, m)
        out[sel] = m
    return out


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


def receiver_lobes(cache: SurfaceCache, w: np.ndarray, s: SurfaceHits, scale: np.ndarray | None = None) -> Lobes:
    """The :class:`Lobes` of receivers at the hits ``s`` seen from directions ``w`` (n, 3)
    (towards the viewer), their weight times ``scale`` (n, 3) where given (a specular
    chain's throughput)."""
    spec = s.spec if scale is None else s.spec * scale
    return Lobes(w, spec, s.material, cache.table, s.tangent)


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


def camera_rays(scene: Scene, film_pos: np.ndarray | None = None):
    """The camera's rays, one per pixel through its film position ``film_pos`` (H W, 2)
    (:func:`camera_samples`; default: the pixel centres): ``(origin, direction, far)``,
    (H * W, 3) float64 origins on the near clip plane, unit directions, (H * W,) lengths to
    the far plane (t along the unit directions); pixel index = row-major ray index."""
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
    return o_near, d, far


def _camera_ray_chunks(tracer, scene: Scene, film_pos: np.ndarray | None = None):
    """:func:`camera_rays` chunk by chunk on the tracer's threads (each ray is computed from
    its own film position alone: the same bits as one call over every pixel)."""
    if film_pos is None:
        film_pos = camera_samples(scene.camera)
    n = len(film_pos)
    o, d, far = np.empty((n, 3)), np.empty((n, 3)), np.empty(n)

    def run(s):
        o[s], d[s], far[s] = camera_rays(scene, film_pos[s])

    tracer.map_chunks(run, n)
    return o, d, far


def shading_points(scene: Scene, tracer, cache: SurfaceCache | None = None, film_pos: np.ndarray | None = None,
                   rays=None):
    """Shading points of the scene's camera, one ray per pixel through its film position
    ``film_pos`` (H W, 2) (:func:`camera_samples`; default: the pixel centres).

    ``rays``: the camera rays ``(origin, direction, far)`` in place of ``film_pos``'s
    (default :func:`camera_rays`).
    A scene with delta surfaces (feature ``specular_chain``) follows the rays through them
    (:func:`aic_cl.specular.specular_chain`): a pixel may then have several shading
    points, or none.

    Returns
    -------
    receivers : :class:`Receivers` for the pixels whose ray hit a surface
    emitted : (H * W, 3) float32, radiance of emitters seen directly (area lights; the
        environment where the ray leaves the scene; zero elsewhere)
    """
    cache = cache or SurfaceCache(scene)
    o_near, d, far = _camera_ray_chunks(tracer, scene, film_pos) if rays is None else rays
    if cache.chain:
        from .specular import specular_chain

        def surface_fn(prim, u, v, direction):
            return _surface_chunks(tracer, cache, prim, u, v, direction)

        def lobes_fn(w, s, keep, scale):
            return receiver_lobes(cache, w, s.take(keep), scale)

        return specular_chain(scene, tracer, cache, o_near, d, far, np.arange(len(d)), surface_fn, lobes_fn)
    hits = tracer.intersect(o_near, d, far)
    emitted = np.zeros((d.shape[0], 3), np.float32)
    if scene.environment is not None:  # rays that leave the scene see the environment
        miss = np.flatnonzero(~hits.hit)
        emitted[miss] = scene.environment.eval(d[miss])
    idx = np.flatnonzero(hits.hit)
    md = scene.max_depth
    crossing = hits.crossed is not None and md >= 0
    if crossing:  # the environment seen past max_depth segments (mask layers count)
        emitted[np.flatnonzero(~hits.hit & (1 + hits.crossed > md))] = 0.0
    if idx.size == 0:
        return Receivers(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0),
                         Lobes.zeros(0) if cache.glossy else None,
                         np.zeros(0, np.int32) if crossing and md >= 3 else None), emitted
    rec = _receiver_chunks(tracer, cache, hits, idx, d, emitted)
    if crossing:
        rec = _behind_masks(rec, 1 + hits.crossed[idx], md, emitted, idx)
    return rec, emitted


def _behind_masks(rec: Receivers, seg: np.ndarray, md: int, emitted: np.ndarray, idx: np.ndarray) -> Receivers:
    """The camera's shading points ``rec`` of a scene with masks at a bounded ``max_depth``
    ``md``, ``seg`` (n,) camera segments each (1 + the mask layers its ray crossed, which
    are path vertices, :mod:`aic_cl.mask`): emission seen past ``md`` segments is dropped from
    ``emitted`` (rows ``idx``), points whose direct light is past ``md`` are dropped, and at
    ``md >= 3`` every point takes the VPLs of depth up to ``md - seg - 1``."""
    emitted[idx[seg > md]] = 0.0
    keep = np.flatnonzero((seg == 1) | (seg + 1 <= md))
    if keep.size < len(rec):
        rec, seg = rec.take(keep), seg[keep]
    if md >= 3:
        rec = dataclasses.replace(rec, vpl_depth_max=(md - seg - 1).astype(np.int32))
    return rec


def _receiver_chunks(tracer, cache: SurfaceCache, hits, idx: np.ndarray, d: np.ndarray,
                     emitted: np.ndarray) -> Receivers:
    """The :class:`Receivers` of the camera rays ``idx`` that hit (``hits``, directions ``d``),
    their emission written into ``emitted``: :func:`surface_at` chunk by chunk on the
    tracer's threads, each chunk writing its float32 rows in place, so the float64 values
    of a chunk stay in cache and no array of every hit is concatenated or converted after.
    Each row is computed from its own hit alone, with the same operations as over the
    whole batch, so the receivers are the same bits."""
    n = idx.size
    out = {k: np.empty((n, 3), np.float32) for k in ("position", "normal", "ray_origin", "brdf")}
    if cache.glossy:
        out.update(w=np.empty((n, 3), np.float32), spec=np.empty((n, 3), np.float32),
                   material=np.empty(n, np.int32))
    if cache.aniso:
        out["tangent"] = np.empty((n, 3), np.float32)
    eps = tracer.eps

    def run(sl):
        i = idx[sl]
        s = surface_at(cache, hits.prim[i], hits.u[i], hits.v[i], d[i])
        emitted[i] = s.emission
        out["position"][sl] = s.position
        out["normal"][sl] = s.ns
        out["ray_origin"][sl] = s.position + eps * s.ng
        out["brdf"][sl] = s.albedo / np.pi
        if cache.glossy:
            out["w"][sl] = -d[i]
            out["spec"][sl] = s.spec
            out["material"][sl] = s.material
        if cache.aniso:
            out["tangent"][sl] = s.tangent

    tracer.map_chunks(run, n)
    lobes = Lobes(out["w"], out["spec"], out["material"], cache.table, out.get("tangent")) if cache.glossy else None
    return Receivers(position=out["position"], normal=out["normal"], ray_origin=out["ray_origin"], brdf=out["brdf"],
                     pixel=idx, glossy=lobes)
