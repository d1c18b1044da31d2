"""Virtual point lights by light tracing (Keller's instant radiosity, as in Dachsbacher et al. 2014).

A light path starts on a light chosen with probability proportional to its power (area
lights: Y(L_e) * area * pi; point lights: 4 pi Y(I); spot lights: Y(I) times the solid
angle of their profile; directional lights: Y(E) pi R^2; the environment: pi R^2 times the
integral of Y(L) over the sphere, R the radius of the scene's bounding sphere), at a
uniformly chosen point of it.  That point is an *emission VPL* (it carries direct light).
Lights at infinity give *directional* emission VPLs (no position: the direction towards
the light, weight E / pmf or L(w) / (pdf(w) pmf) with w drawn by the map's luminance,
:mod:`aic_cl.envmap`); their paths start on the disc of radius R perpendicular to the
direction that covers the bounding sphere (pdf 1 / (pi R^2)).  The path then leaves in a
cosine-distributed direction (area lights), a uniform one (point lights), one uniform in
the cutoff cone (spot lights) or the light's direction (lights at infinity); every
diffuse hit is a *bounce VPL* carrying the path's flux times the BRDF there, and the
path continues with a cosine-distributed direction about the shading normal.  After
``rr_depth`` bounces Russian roulette ends a path with probability 1 - min(0.95, max rho).

In scenes with non-diffuse materials (:mod:`aic_cl.bsdf`) a bounce VPL also keeps its
lobe (the arrival direction, flux x the specular colour and its material row, see
:class:`aic_cl.points.VPLs`) and the path continues by one-sample MIS over the diffuse
part and the lobe (:func:`aic_cl.bsdf.sample_bsdf`): throughput x f cos / pdf with pdf the
mixture's, roulette on max(albedo + specular).  Delta lobes store no VPL: smooth
conductors reflect, plastic's coat reflects or lets the path into the diffuse base
(whose VPL the hit stores), glass reflects or refracts (:func:`_continue_glossy`).
Diffuse scenes take the diffuse code path and draw exactly the random numbers they
always did.

Depth follows Mitsuba's ``max_depth`` (the longest camera-to-light path, in segments):
bounce VPLs of depth k light camera paths of length k + 2, so max_depth 2 gives only
emission VPLs (direct light), 3 adds one bounce, -1 is unbounded (roulette alone).

Count: paths are traced in batches until ``count`` VPLs exist; the VPL set is the first
``count`` VPLs in (path, depth) order and the weights are divided by the number of paths
those VPLs come from.  Only the last of those paths can lose deeper bounces to the cut,
a bias of at most that one path's share of indirect light (1 / paths of it).

Random numbers come from a Philox generator keyed by ``seed`` alone, so the VPL set
depends on the scene, ``count`` and ``seed`` only (``--vpl-seed``), never on ``--seed``.
"""

from __future__ import annotations

import numpy as np

from . import bsdf
from .contrib import LUMINANCE, spot_falloff_np
from .envmap import EnvSampler
from .errors import SceneError
from .points import Lobes, VPLs
from .scene import Scene
from .surface import SurfaceCache, surface_at

__all__ = ["trace_vpls", "light_table", "light_powers", "sample_glossy", "glossy_pdf", "glossy_brdf", "phong_lobe",
           "reflect"]


def _frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tangent and bitangent (n, 3) completing unit ``axis`` (n, 3) to an orthonormal basis
    (Duff et al. 2017)."""
    s = np.where(axis[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (s + axis[:, 2])
    b = axis[:, 0] * axis[:, 1] * a
    t = np.stack([1 + s * axis[:, 0] ** 2 * a, s * b, -s * axis[:, 0]], axis=1)
    bt = np.stack([b, s + axis[:, 1] ** 2 * a, -axis[:, 1]], axis=1)
    return t, bt


def _to_world(local: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Directions ``local`` (n, 3) in the frame whose z axis is unit ``normal`` (n, 3), to world."""
    t, bt = _frame(normal)
    return local[:, :1] * t + local[:, 1:2] * bt + local[:, 2:3] * normal


def _cosine_hemisphere(rng, normal: np.ndarray) -> np.ndarray:
    """Cosine-distributed unit directions about unit ``normal`` (n, 3)."""
    n = normal.shape[0]
    u1, u2 = rng.random(n), rng.random(n)
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1 - u1))], axis=1)
    return _to_world(local, normal)


# {{{ glossy bounces (scenes with Phong lobes only; diffuse scenes never get here)

def reflect(w: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Mirror image of unit directions ``w`` (n, 3) about unit normals ``n``: 2 (w.n) n - w."""
    return 2.0 * np.einsum("ij,ij->i", w, n)[:, None] * n - w


def phong_lobe(cos_alpha: np.ndarray, exponent: np.ndarray) -> np.ndarray:
    """Normalised Phong lobe (e + 2) / (2 pi) max(0, cos alpha)^e (1/sr), float64."""
    e = np.asarray(exponent, np.float64)
    return (e + 2.0) / (2.0 * np.pi) * np.power(np.maximum(cos_alpha, 0.0), e)


def _phong_directions(rng, axis: np.ndarray, exponent: np.ndarray) -> np.ndarray:
    """Directions about unit ``axis`` with pdf (e + 1) / (2 pi) cos^e alpha (cos alpha = u^(1/(e+1)))."""
    n = axis.shape[0]
    u1, u2 = rng.random(n), rng.random(n)
    ca = np.power(u1, 1.0 / (np.asarray(exponent, np.float64) + 1.0))
    sa, phi = np.sqrt(np.maximum(0.0, 1 - ca * ca)), 2 * np.pi * u2
    return _to_world(np.stack([sa * np.cos(phi), sa * np.sin(phi), ca], axis=1), axis)


def _diffuse_share(kd, ks) -> np.ndarray:
    """pd = Y(kd) / (Y(kd) + Y(ks)), the probability of the diffuse lobe (1 with neither)."""
    yd, ys = kd @ LUMINANCE, ks @ LUMINANCE
    return np.where(yd + ys > 0, yd / np.where(yd + ys > 0, yd + ys, 1.0), 1.0)


def glossy_pdf(d, ns, wi, kd, ks, exponent):
    """Solid-angle pdf of :func:`sample_glossy`'s directions ``d`` (n, 3): the lobe-mixture
    pd cos / pi + (1 - pd) (e + 1) / (2 pi) cos^e alpha, pd = Y(kd) / (Y(kd) + Y(ks))."""
    pd = _diffuse_share(kd, ks)
    ca = np.einsum("ij,ij->i", d, reflect(wi, ns))
    e = np.asarray(exponent, np.float64)
    return (pd * np.maximum(np.einsum("ij,ij->i", d, ns), 0.0) / np.pi
            + (1 - pd) * (e + 1) / (2 * np.pi) * np.power(np.maximum(ca, 0.0), e))


def glossy_brdf(d, ns, wi, kd, ks, exponent):
    """Diffuse + normalised Phong BRDF f(wi, d) (n, 3), float64."""
    ca = np.einsum("ij,ij->i", d, reflect(wi, ns))
    return kd / np.pi + ks * phong_lobe(ca, exponent)[:, None]


def sample_glossy(rng, ns, wi, kd, ks, exponent):
    """One-sample MIS over the two lobes: the diffuse lobe (cosine sampling about ``ns``) with
    probability pd = Y(kd) / (Y(kd) + Y(ks)), else the Phong lobe about reflect(wi, ns).

    Returns directions (n, 3) and throughput weights f cos / pdf (n, 3), with pdf the
    mixture pdf (:func:`glossy_pdf`), so the weight does not depend on which lobe drew the
    direction; directions below the shading surface get weight 0.
    """
    use_d = rng.random(len(ns)) < _diffuse_share(kd, ks)
    d = np.where(use_d[:, None], _cosine_hemisphere(rng, ns), _phong_directions(rng, reflect(wi, ns), exponent))
    cos = np.einsum("ij,ij->i", d, ns)
    pdf = glossy_pdf(d, ns, wi, kd, ks, exponent)
    ok = (cos > 0) & (pdf > 0)
    f = glossy_brdf(d, ns, wi, kd, ks, exponent)
    thr = np.where(ok[:, None], f * (np.where(ok, cos, 0.0) / np.where(ok, pdf, 1.0))[:, None], 0.0)
    return d, thr

def _continue_glossy(rng, table, mat, ns, wi, alb, ks, front=None, tangent=None):
    """The next direction (k, 3) and throughput factor (k, 3) of light paths at glossy-scene
    hits: rows with a delta reflection (plastic's coat, the smooth conductor) reflect
    specularly or (plastic) enter the diffuse base; the others sample their BSDF by
    one-sample MIS (:func:`aic_cl.bsdf.sample_bsdf`).

    Plastic: the coat is chosen with probability ``ps = F s / (F s + (1 - F)(1 - s))``
    (Mitsuba's choice, ``F`` the Fresnel reflectance at the arrival angle, ``s = Y(ks) /
    (Y(albedo) + Y(ks))``), weight ``F ks / ps``; else a cosine direction with weight
    ``albedo T(cos_o) / (1 - ps)`` (albedo already holds the arrival side's transmittance).
    The smooth conductor reflects with weight ``F ks``; glass reflects or passes
    (:func:`aic_cl.bsdf.sample_dielectric`; ``front``: the side of arrival).  Returns the
    directions, the weights and which paths passed through glass (k,).  ``tangent``: the hits'
    shading-frame ``s`` (scenes with an anisotropic lobe)."""
    d, thr = bsdf.sample_bsdf(rng, table, mat, ns, wi, alb / np.pi, ks, tangent)
    kind = np.where(mat >= 0, table[np.maximum(mat, 0), bsdf.DELTA], bsdf.DELTA_NONE)
    through = np.zeros(len(mat), bool)
    gl = np.flatnonzero(kind >= bsdf.DELTA_DIELECTRIC)
    if gl.size:
        fr = np.ones(gl.size, bool) if front is None else front[gl]
        d[gl], thr[gl], through[gl] = bsdf.sample_dielectric(rng, table, mat[gl], ns[gl], wi[gl], fr)
    dl = np.flatnonzero((kind != bsdf.DELTA_NONE) & (kind < bsdf.DELTA_DIELECTRIC))
    if dl.size:
        cos_i = np.einsum("ij,ij->i", wi[dl], ns[dl])
        fr = bsdf.delta_reflectance(table, mat[dl], cos_i)
        mirror = 2 * cos_i[:, None] * ns[dl] - wi[dl]
        yd, ys = alb[dl] @ LUMINANCE, ks[dl] @ LUMINANCE
        sw = np.where(yd + ys > 0, ys / np.where(yd + ys > 0, yd + ys, 1.0), 0.0)
        f1 = fr[:, 0]
        coat = kind[dl] == bsdf.DELTA_COAT
        a, b = f1 * sw, (1 - f1) * (1 - sw)
        ps = np.where(coat, np.where(a + b > 0, a / np.where(a + b > 0, a + b, 1.0), 0.0), 1.0)
        spec = rng.random(dl.size) < ps
        dd = _cosine_hemisphere(rng, ns[dl])
        cos_o = np.einsum("ij,ij->i", dd, ns[dl])
        t_o = np.ones(dl.size)
        for r in np.unique(mat[dl][coat]):
            sel = coat & (mat[dl] == r)
            t_o[sel] = bsdf.coat_transmittance(table[r], cos_o[sel])
        w_spec = fr * ks[dl] / np.where(ps > 0, ps, 1.0)[:, None]
        w_diff = alb[dl] * (t_o / np.where(ps < 1, 1 - ps, 1.0))[:, None]
        d[dl] = np.where(spec[:, None], mirror, dd)
        thr[dl] = np.where(spec[:, None], w_spec, np.where((cos_o > 0)[:, None], w_diff, 0.0))
    return d, thr, through

# }}}


def _uniform_sphere(rng, n: int) -> np.ndarray:
    z = 1 - 2 * rng.random(n)
    r = np.sqrt(np.maximum(0.0, 1 - z * z))
    phi = 2 * np.pi * rng.random(n)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _disc_points(rng, center, axis, radius):
    """Uniform points (n, 3) on discs of ``radius`` about ``center`` (n, 3) perpendicular to unit ``axis`` (n, 3)."""
    n = axis.shape[0]
    r, phi = radius * np.sqrt(rng.random(n)), 2 * np.pi * rng.random(n)
    t, bt = _frame(axis)
    return center + (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * bt


def _cone_directions(rng, axis, cos_max):
    """Uniform directions (n, 3) in the cones of half-angle acos(cos_max) (n,) about unit ``axis`` (n, 3)."""
    n = axis.shape[0]
    z = 1 - rng.random(n) * (1 - cos_max)
    r, phi = np.sqrt(np.maximum(0.0, 1 - z * z)), 2 * np.pi * rng.random(n)
    t, bt = _frame(axis)
    return (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * bt + z[:, None] * axis


def light_powers(scene: Scene, cache: SurfaceCache, env_sampler=None) -> dict:
    """Luminance power of each emitter group, the light table's order: ``{"triangles": (tri_ids,
    power), "point", "spot", "directional", "environment"}`` (arrays of powers; see the module docstring)."""
    tri_ids = np.flatnonzero(scene.emissive_mask & (cache.area > 0))
    _, radius = scene.bounding_sphere
    disc = np.pi * radius ** 2
    env = []
    if scene.environment is not None:
        env = [disc * (env_sampler or EnvSampler(scene.environment)).power_integral]
    return {
        "triangles": (tri_ids, (scene.tri_emission[tri_ids] @ LUMINANCE) * cache.area[tri_ids] * np.pi),
        "point": np.array([4 * np.pi * float(pl.intensity @ LUMINANCE) for pl in scene.point_lights]),
        "spot": np.array([sl.solid_angle * float(sl.intensity @ LUMINANCE) for sl in scene.spot_lights]),
        "directional": np.array([disc * float(dl.irradiance @ LUMINANCE) for dl in scene.directional_lights]),
        "environment": np.array(env, np.float64),
    }


def light_table(scene: Scene, cache: SurfaceCache, env_sampler=None):
    """Emitters and their selection probabilities.

    Returns ``(tri_ids, point_ids, pmf)``: pmf over the concatenation of emissive
    triangles, point lights, spot lights, directional lights and the environment (one
    entry when there is one), proportional to power.
    """
    pw = light_powers(scene, cache, env_sampler)
    tri_ids, tri_power = pw["triangles"]
    power = np.concatenate([tri_power, pw["point"], pw["spot"], pw["directional"], pw["environment"]])
    power = power.astype(np.float64)
    total = power.sum()
    if not (total > 0) or not np.isfinite(total):
        raise SceneError(f"{scene.path or scene.name}: the scene's lights emit no power (no emitter with positive area and radiance)")
    return tri_ids, np.arange(len(scene.point_lights)), power / total


def _bumped_vpls(cache: SurfaceCache, prim: np.ndarray, d: np.ndarray, ns: np.ndarray, ng: np.ndarray,
                 ns_base: np.ndarray):
    """Bounce VPLs on bump- or normal-mapped surfaces, as Mitsuba's camera paths weigh them:
    the shading normal ``ns`` (perturbed) sets the cosine towards the light, the geometric
    ``ng`` the cosine towards the receiver (the area measure at the VPL).  Returns the VPL
    normals (``ng`` on bumped hits, else ``ns``) and ``(f_in, bumped)``: the weight factor
    ``max(0, ns . wi) S / (ng . wi)`` for light arriving along ``d`` (1 elsewhere), as
    Mitsuba 3's ``bumpmap`` / ``normalmap`` (src/bsdfs/perturbed.h) evaluate the nested
    BSDF towards ``wi``: 0 where the unperturbed shading normal ``ns_base`` has ``wi`` below
    it (they keep only directions on the same side of both normals), and ``S``, Estevez et
    al.'s shadow-terminator term ``2 / (1 + sqrt(1 + a2 tan^2 theta_wi))``, ``a2 = min(1,
    tan^2 theta_ns / 8)``, both angles from ``ns_base``; and the bumped mask.  The path's next
    bounce (cosine about ``ns``) takes ``f_in (ng . wo) / (ns . wo)`` (Veach's adjoint
    factor for shading normals)."""
    bumped = cache.is_bumped[cache.scene.tri_material[prim]]
    cos_s = -np.einsum("ij,ij->i", ns, d)
    cos_g = -np.einsum("ij,ij->i", ng, d)
    c_wi = -np.einsum("ij,ij->i", ns_base, d)
    c_n = np.einsum("ij,ij->i", ns_base, ns)
    with np.errstate(divide="ignore", invalid="ignore"):
        a2 = np.minimum(0.125 * np.maximum(1 - c_n * c_n, 0.0) / (c_n * c_n), 1.0)
        shadow = 2 / (1 + np.sqrt(1 + a2 * np.maximum(1 - c_wi * c_wi, 0.0) / (c_wi * c_wi)))
    shadow = np.where((c_wi > 0) & np.isfinite(shadow), shadow, 0.0)
    f_in = np.where(bumped, np.maximum(cos_s, 0.0) * shadow / np.where(cos_g > 0, cos_g, 1.0), 1.0)
    return np.where(bumped[:, None], ng, ns), (f_in, bumped)


def trace_vpls(scene: Scene, tracer, count: int, seed: int = 0, cache: SurfaceCache | None = None,
               rr_depth: int = 3, max_bounces: int = 64) -> VPLs:
    """``count`` VPLs of ``scene`` by light tracing; see the module docstring.

    Parameters
    ----------
    tracer : :class:`aic_cl.embree.Tracer` of the scene
    count : number of VPLs wanted (>= 1)
    seed : the VPL seed (``--vpl-seed``)
    max_bounces : hard cap on bounces when ``scene.max_depth`` is unbounded
    """
    cache = cache or SurfaceCache(scene)
    rng = np.random.Generator(np.random.Philox(key=int(seed)))
    env = EnvSampler(scene.environment) if scene.environment is not None else None
    tri_ids, _, pmf = light_table(scene, cache, env)
    cdf = np.cumsum(pmf)
    cdf[-1] = 1.0
    n_tri, n_pt, n_sp, n_dl = len(tri_ids), len(scene.point_lights), len(scene.spot_lights), len(scene.directional_lights)
    first = np.cumsum([0, n_tri, n_pt, n_sp, n_dl])  # first table entry of each group
    center, radius = scene.bounding_sphere
    depth_cap = max_bounces if scene.max_depth < 0 else min(max_bounces, scene.max_depth - 2)
    if scene.max_depth >= 0 and scene.max_depth < 2:
        raise ValueError("max_depth < 2 has no VPLs (only emitters seen directly); callers skip VPLs")

    eps = tracer.eps
    glossy = cache.glossy
    aniso = cache.aniso
    chunks = []  # (path_id, depth, pos, normal, target, weight, omni, spot, directional[, lobe w, spec, exponent])
    n_have, paths_started, batch = 0, 0, int(count)
    while n_have < count:
        b = max(int(batch), 64)
        pid = paths_started + np.arange(b)
        paths_started += b
        k = np.minimum(np.searchsorted(cdf, rng.random(b), side="right"), len(pmf) - 1)
        group = np.searchsorted(first[1:], k, side="right")  # 0 tri, 1 point, 2 spot, 3 directional, 4 env
        pos = np.empty((b, 3))
        nrm = np.zeros((b, 3))
        target = np.empty((b, 3))
        w = np.empty((b, 3))
        beta = np.empty((b, 3))
        d = np.empty((b, 3))
        origin = np.empty((b, 3))
        spot = np.zeros((b, 4))
        # Emission VPLs on area lights: uniform point on the triangle, pdf = pmf / area
        it = np.flatnonzero(group == 0)
        if it.size:
            t = tri_ids[k[it]]
            r1, r2 = np.sqrt(rng.random(it.size)), rng.random(it.size)
            pos[it] = cache.p0[t] + ((1 - r2) * r1)[:, None] * cache.e1[t] + (r2 * r1)[:, None] * cache.e2[t]
            nrm[it] = cache.ng[t]
            le_over_pdf = scene.tri_emission[t] * (cache.area[t] / pmf[k[it]])[:, None]
            w[it] = le_over_pdf
            beta[it] = np.pi * le_over_pdf
            d[it] = _cosine_hemisphere(rng, nrm[it])
            target[it] = origin[it] = pos[it] + eps * nrm[it]
        # Emission VPLs at point lights: omnidirectional
        ip = np.flatnonzero(group == 1)
        if ip.size:
            lights = scene.point_lights
            li = k[ip] - first[1]
            pos[ip] = np.stack([lights[i].position for i in li])
            inten = np.stack([lights[i].intensity for i in li]) / pmf[k[ip]][:, None]
            w[ip] = inten
            beta[ip] = 4 * np.pi * inten
            d[ip] = _uniform_sphere(rng, ip.size)
            target[ip] = origin[ip] = pos[ip]
        # Spot lights: the VPL carries I / pmf (its falloff is evaluated per receiver); paths
        # leave uniformly in the cutoff cone, pdf 1 / (2 pi (1 - cos cutoff)), times the falloff
        isp = np.flatnonzero(group == 2)
        if isp.size:
            lights = [scene.spot_lights[i] for i in k[isp] - first[2]]
            pos[isp] = np.stack([sl.position for sl in lights])
            nrm[isp] = np.stack([sl.axis for sl in lights])
            cut = np.array([sl.cutoff for sl in lights])
            bw = np.array([sl.beam for sl in lights])
            width = cut - bw
            spot[isp] = np.stack([np.cos(cut), np.cos(bw), cut, np.where(width > 0, 1 / np.where(width > 0, width, 1), 0)],
                                 axis=1)
            inten = np.stack([sl.intensity for sl in lights]) / pmf[k[isp]][:, None]
            w[isp] = inten
            d[isp] = _cone_directions(rng, nrm[isp], np.cos(cut))
            fall = spot_falloff_np(np.einsum("ij,ij->i", d[isp], nrm[isp])[None], spot[isp])[0]
            beta[isp] = inten * (2 * np.pi * (1 - np.cos(cut)) * fall)[:, None]
            target[isp] = origin[isp] = pos[isp]
        # Lights at infinity: the VPL's normal points towards the light; paths start on the disc of
        # the bounding sphere's radius perpendicular to their direction, pdf 1 / (pi R^2)
        idl = np.flatnonzero(group == 3)
        if idl.size:
            lights = [scene.directional_lights[i] for i in k[idl] - first[3]]
            nrm[idl] = -np.stack([dl.direction for dl in lights])
            w[idl] = np.stack([dl.irradiance for dl in lights]) / pmf[k[idl]][:, None]
            beta[idl] = w[idl] * (np.pi * radius ** 2)
        ie = np.flatnonzero(group == 4)
        if ie.size:
            wdir, pdf = env.sample(rng.random((ie.size, 3)))
            nrm[ie] = wdir
            w[ie] = scene.environment.eval(wdir) / (pdf * pmf[k[ie]])[:, None]
            beta[ie] = w[ie] * (np.pi * radius ** 2)
        inf = np.flatnonzero(group >= 3)
        if inf.size:
            pos[inf] = target[inf] = center + radius * nrm[inf]
            d[inf] = -nrm[inf]
            origin[inf] = _disc_points(rng, center + radius * nrm[inf], nrm[inf], radius)
        omni = (group == 1) | (group == 2)
        # emission VPLs are never glossy (zero lobes)
        chunks.append((pid, np.zeros(b, np.int8), pos, nrm, target, w, omni, spot, group >= 3)
                      + ((nrm, np.zeros((b, 3)), np.full(b, -1, np.int32)) if glossy else ())
                      + ((np.zeros((b, 3)),) if aniso else ()))
        n_have += b

        # Bounces (a path's depth: its bounces, plus the mask layers it crossed where
        # max_depth is bounded, which are path vertices as in Mitsuba: aic_cl.mask)
        alive = np.arange(b)
        crossed = np.zeros(b, np.int32)
        for depth in range(1, depth_cap + 1):
            if alive.size == 0:
                break
            hits = tracer.intersect(origin, d)
            keep = hits.hit
            if hits.crossed is not None and scene.max_depth >= 0:
                crossed = crossed + hits.crossed
                keep = keep & (depth + crossed <= depth_cap)
            alive, d, beta, crossed = alive[keep], d[keep], beta[keep], crossed[keep]
            if alive.size == 0:
                break
            s = surface_at(cache, hits.prim[keep], hits.u[keep], hits.v[keep], d)
            if glossy:
                # every hit that reflects continues (a delta reflection stores no VPL); those
                # with a diffuse part or a lobe store one
                lobe_on = cache.table[np.maximum(s.material, 0), bsdf.LOBE] != bsdf.LOBE_NONE
                spec_in = np.where(((s.material >= 0) & lobe_on)[:, None], s.spec, 0.0)
                glass = cache.table[np.maximum(s.material, 0), bsdf.DELTA] >= bsdf.DELTA_DIELECTRIC
                glass &= s.material >= 0
                lit = np.any(s.albedo > 0, axis=1) | np.any(s.spec > 0, axis=1) | glass
                store = (np.any(s.albedo > 0, axis=1) | np.any(spec_in > 0, axis=1))[lit]
                spec_in = spec_in[lit]
            else:
                lit = np.any(s.albedo > 0, axis=1)
            alive, d, beta, s_pos, s_ns, s_ng, alb, crossed = (alive[lit], d[lit], beta[lit], s.position[lit],
                                                               s.ns[lit], s.ng[lit], s.albedo[lit], crossed[lit])
            vdepth = (depth + crossed).astype(np.int8)
            if alive.size == 0:
                break
            wv = beta * alb / np.pi
            if glossy:
                # A glossy VPL keeps its lobe (weight beta ks, its own direction the arrival direction)
                ks, mat, wi, front = s.spec[lit], s.material[lit], -d, s.front[lit]
                tan = s.tangent[lit] if aniso else None
                st = np.flatnonzero(store)
                chunks.append((pid[alive[st]], vdepth[st], s_pos[st], s_ns[st],
                               s_pos[st] + eps * s_ng[st], wv[st], np.zeros(st.size, bool), np.zeros((st.size, 4)),
                               np.zeros(st.size, bool), wi[st], beta[st] * spec_in[st], mat[st])
                              + ((tan[st],) if aniso else ()))
                n_have += st.size
            else:
                v_nrm, shading = s_ns, None
                if cache.bumped:
                    v_nrm, shading = _bumped_vpls(cache, hits.prim[keep][lit], d, s_ns, s_ng, s.ns_base[lit])
                    wv = wv * shading[0][:, None]
                chunks.append((pid[alive], vdepth, s_pos, v_nrm, s_pos + eps * s_ng, wv,
                               np.zeros(alive.size, bool), np.zeros((alive.size, 4)), np.zeros(alive.size, bool)))
                n_have += alive.size
            if depth == depth_cap:
                break
            side = np.ones(alive.size)
            if glossy:
                d, thr, through = _continue_glossy(rng, cache.table, mat, s_ns, wi, alb, ks, front, tan)
                # paths through glass continue on its other side
                side = np.where(through, -1.0, 1.0)
                above = (np.einsum("ij,ij->i", d, s_ng) * side > 0) & np.any(thr > 0, axis=1)
                beta = beta * thr
                refl = np.maximum(alb + ks, np.where(through[:, None], thr, 0.0))
            else:
                # Continue: cosine about the shading normal; throughput *= rho
                d = _cosine_hemisphere(rng, s_ns)
                cos_g = np.einsum("ij,ij->i", d, s_ng)
                above = cos_g > 0
                beta = beta * alb
                if shading is not None:  # bump-mapped hits: the adjoint shading-normal factors
                    cos_s = np.einsum("ij,ij->i", d, s_ns)
                    beta = beta * np.where(shading[1], shading[0] * np.maximum(cos_g, 0.0)
                                           / np.where(cos_s > 0, cos_s, 1.0), 1.0)[:, None]
                refl = alb
            if depth >= rr_depth:
                q = np.minimum(0.95, refl.max(axis=1))
                above &= rng.random(alive.size) < q
                beta = beta / np.where(q > 0, q, 1.0)[:, None]
            above &= depth + crossed < depth_cap
            alive, d, beta, crossed = alive[above], d[above], beta[above], crossed[above]
            origin = s_pos[above] + eps * s_ng[above] * side[above, None]
        # Size the next batch from the VPLs per path seen so far
        per_path = n_have / paths_started
        batch = np.ceil((count - n_have) / per_path * 1.1) if n_have < count else 0

    pid = np.concatenate([c[0] for c in chunks])
    dep = np.concatenate([c[1] for c in chunks])
    order = np.lexsort((dep, pid))[:count]
    cols = [np.concatenate([c[i] for c in chunks])[order] for i in range(2, len(chunks[0]))]
    paths = int(pid[order].max()) + 1
    lobes = Lobes(cols[7], cols[8] / paths, cols[9], cache.table, cols[10] if aniso else None) if glossy else None
    return VPLs(position=cols[0], normal=cols[1], ray_target=cols[2], weight=cols[3] / paths,
                omni=cols[4], depth=dep[order], paths=paths, spot=cols[5], directional=cols[6], radius=radius,
                glossy=lobes)
