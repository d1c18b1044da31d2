"""The specular camera chain: camera rays followed through delta surfaces before the VPL gather.

Camera rays that hit a smooth ``dielectric``, ``thindielectric`` or ``conductor``
(:class:`aic_cl.scene.surface_ops.DeltaBsdf`) are reflected and refracted with Mitsuba 3's
Fresnel weights, up to the integrator's ``max_depth``, until they reach a non-delta
surface, which becomes a shading point whose BRDF (and Phong lobe weight) is multiplied by
the chain's RGB throughput.  Smooth ``plastic`` is both: its coating reflects the ray
(dielectric Fresnel x ``specular_reflectance``) and the hit is a shading point of its
diffuse base, whose specular lobe is dropped (the chain carries the coating's reflection).  Emitters and the environment seen along the chain add
throughput x radiance to the pixel's ``emitted``.

Deterministic splitting: at a dielectric both branches are followed, so one pixel can
have several shading points, while the pixel has at most ``SPLIT_CAP`` rays in flight;
past that a pixel's rays follow one branch each, drawn with probability proportional to
the branch weights' luminance and weighted by one over it (a hash of the pixel, the
segment and the direction: fixed per frame).  Zero-weight branches (total internal
reflection's transmission, a black ``specular_transmittance``) are dropped, and a branch
whose throughput luminance falls under ``ROULETTE`` survives with probability Y / ROULETTE
and weight divided by it (unbiased; this ends the long trains of internal reflections).

Path length: a chain of k segments reaches its shading point.  The point is kept when its
direct light is within ``max_depth`` D (``k + 1 <= D``) and takes light from the VPLs of
depth ``d <= D - k - 1`` only (``Receivers.vpl_depth_max``; the kernels' ``depth_limit``
feature, on for D >= 3), so that no path is longer than D segments, as in Mitsuba.
Emitters seen at segment k count when ``k <= D``.  Unbounded depth stops chains at
``MAX_SEGMENTS`` and needs no limit.

Fresnel formulas (written after Mitsuba 3's ``fresnel``, ``fresnel_conductor`` and the
``dielectric``, ``thindielectric``, ``conductor`` plugins): :func:`fresnel_dielectric`,
:func:`fresnel_conductor`, :func:`thin_dielectric_reflectance`.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from .bsdf import fresnel_conductor as bsdf_fresnel_conductor
from .mask import hash_uniform
from .points import LUMINANCE, Lobes, Receivers

__all__ = ["warn_caustics", "fresnel_dielectric", "fresnel_conductor", "thin_dielectric_reflectance", "scatter_delta",
           "specular_chain", "SPLIT_CAP", "MAX_SEGMENTS"]

_log = logging.getLogger(__name__)

#: the render-time warning of a scene with glass (docs/DESIGN.md, "Surfaces the method does not model")
CAUSTICS_WARNING = ("the scene has {n} dielectric material(s) ({names}): camera rays follow them, but VPLs "
                    "cannot carry light that reaches a diffuse surface through them (caustics), and they block "
                    "shadow rays: surfaces lit through glass are darker than in Mitsuba (on Bitterli's scenes "
                    "at max_depth 5 Mitsuba carries 10.5 % of the light by way of glass in staircase2, "
                    "0.5 % in kitchen, 0.4 % in bathroom; 0.7 % in staircase2 at max_depth 3)")


def warn_caustics(scene) -> str | None:
    """Log (once per call: once per render) and return the caustics warning when ``scene``
    has a dielectric or thin dielectric; None otherwise."""
    names = sorted({m.name for m in scene.materials if m.delta_bsdf is not None
                    and m.delta_bsdf.kind in ("dielectric", "thindielectric")})
    if not names:
        return None
    msg = CAUSTICS_WARNING.format(n=len(names), names=", ".join(names[:4]) + (", ..." if len(names) > 4 else ""))
    _log.warning("%s", msg)
    return msg


#: most rays in flight per pixel along the chain (deterministic splitting up to it)
SPLIT_CAP = 8
#: longest chain (segments) for an unbounded max_depth
MAX_SEGMENTS = 16
#: branches whose throughput luminance falls below this go on by Russian roulette
#: (survival probability Y / ROULETTE, weight divided by it)
ROULETTE = 0.01


def fresnel_dielectric(cos_i: np.ndarray, eta):
    """Mitsuba 3's ``fresnel(cos_theta_i, eta)`` for a dielectric interface.

    ``cos_i`` (n,): cosine between the direction towards the viewer and the normal on the
    outside (the side the normal points to; negative from inside); ``eta`` = int / ext (a
    scalar or (n,)).  Returns ``(F, cos_t, eta_it, eta_ti)``: the unpolarised reflectance
    (1 under total internal reflection, 0 for eta = 1), the signed cosine of the
    transmitted direction (opposite in sign to ``cos_i``) and the relative indices.
    """
    cos_i = np.asarray(cos_i, np.float64)
    eta = np.broadcast_to(np.asarray(eta, np.float64), cos_i.shape)
    outside = cos_i >= 0
    eta_it = np.where(outside, eta, 1.0 / eta)
    eta_ti = np.where(outside, 1.0 / eta, eta)
    cos_t2 = 1.0 - (1.0 - cos_i * cos_i) * (eta_ti * eta_ti)
    ci = np.abs(cos_i)
    ct = np.sqrt(np.maximum(cos_t2, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        a_s = (ci - eta_it * ct) / (ci + eta_it * ct)
        a_p = (ct - eta_it * ci) / (ct + eta_it * ci)
    r = 0.5 * (a_s * a_s + a_p * a_p)
    matched = eta == 1.0
    r = np.where(matched | (ci == 0), np.where(matched, 0.0, 1.0), r)  # past the critical angle ct = 0: r = 1
    cos_t = -np.sign(np.where(cos_i == 0, 1.0, cos_i)) * ct
    return r, cos_t, eta_it, eta_ti


def fresnel_conductor(cos_i: np.ndarray, eta: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Unpolarised reflectance (n, 3) of a conductor of complex index ``eta + i k`` ((3,) or
    (n, 3)) at ``cos_i`` (n,), clipped to [0, 1]: :func:`aic_cl.bsdf.fresnel_conductor`."""
    return bsdf_fresnel_conductor(np.clip(np.asarray(cos_i, np.float64), 0.0, 1.0)[:, None], eta, k)


def thin_dielectric_reflectance(cos_i: np.ndarray, eta) -> np.ndarray:
    """Reflectance of a thin slab (Mitsuba 3's ``thindielectric``): the interface's F with
    the slab's inter-reflections, ``2 F / (1 + F)`` (F < 1); transmission is one minus it."""
    r = fresnel_dielectric(np.abs(np.asarray(cos_i, np.float64)), eta)[0]
    return np.where(r < 1.0, 2.0 * r / (1.0 + r), 1.0)


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def scatter_delta(kind: np.ndarray, eta: np.ndarray, refl: np.ndarray, trans: np.ndarray, eta_c: np.ndarray,
                  k: np.ndarray, wi: np.ndarray, n: np.ndarray, front: np.ndarray, twosided: np.ndarray):
    """The two branches of delta hits: ``(w_r, d_r, w_t, d_t)``, weights (n, 3) and unit
    directions (n, 3) of the reflected and transmitted rays (weight zero where absent).

    kind (n,) int: 0 dielectric, 1 thindielectric, 2 conductor, 3 coat; eta (n,); refl, trans,
    eta_c, k (n, 3); wi (n, 3) unit, towards the viewer; n (n, 3) the shading normal on the
    outside of the surface (the side the geometric normal points to); front (n,) whether the
    ray arrived from that side; twosided (n,) (a one-sided conductor is black from behind).
    """
    cos_i = _dot(wi, n)
    d_r = 2.0 * cos_i[:, None] * n - wi
    w_r = np.zeros_like(refl)
    w_t = np.zeros_like(refl)
    d_t = -wi.copy()
    # dielectric: Fresnel reflection, Snell refraction with radiance scaled by eta_ti^2
    die = kind == 0
    if die.any():
        f, cos_t, _, eta_ti = fresnel_dielectric(cos_i[die], eta[die])
        w_r[die] = f[:, None] * refl[die]
        w_t[die] = ((1.0 - f) * eta_ti * eta_ti)[:, None] * trans[die]
        wd, nd = wi[die], n[die]
        t = -eta_ti[:, None] * (wd - cos_i[die][:, None] * nd) + cos_t[:, None] * nd
        d_t[die] = t / np.maximum(np.linalg.norm(t, axis=1), 1e-300)[:, None]
    thin = kind == 1
    if thin.any():
        r = thin_dielectric_reflectance(cos_i[thin], eta[thin])
        w_r[thin] = r[:, None] * refl[thin]
        w_t[thin] = (1.0 - r)[:, None] * trans[thin]
    con = kind == 2
    if con.any():
        lit = front[con] | twosided[con]
        f = fresnel_conductor(np.abs(cos_i[con]), eta_c[con], k[con])
        w_r[con] = np.where(lit[:, None], f * refl[con], 0.0)
    coat = kind == 3
    if coat.any():  # plastic's coating: Fresnel reflection; the base is shaded separately
        lit = front[coat] | twosided[coat]
        f = fresnel_dielectric(np.abs(cos_i[coat]), eta[coat])[0]
        w_r[coat] = np.where(lit[:, None], f[:, None] * refl[coat], 0.0)
    return w_r, d_r, w_t, d_t


class _DeltaTable:
    """Per-material delta parameters of a scene (rows for every material; ``is_delta`` marks them)."""

    def __init__(self, scene):
        mats = scene.materials
        n = max(len(mats), 1)
        self.is_delta = np.zeros(n, bool)
        self.kind = np.zeros(n, np.int64)
        self.eta = np.ones(n)
        self.refl = np.zeros((n, 3))
        self.trans = np.zeros((n, 3))
        self.eta_c = np.zeros((n, 3))
        self.k = np.zeros((n, 3))
        self.twosided = np.zeros(n, bool)
        #: delta surfaces that are also shading points (a coating over a diffuse base)
        self.shaded = np.zeros(n, bool)
        codes = {"dielectric": 0, "thindielectric": 1, "conductor": 2, "coat": 3}
        for i, m in enumerate(mats):
            self.twosided[i] = m.twosided
            if m.delta_bsdf is None:
                continue
            b = m.delta_bsdf
            self.is_delta[i] = True
            self.kind[i], self.eta[i] = codes[b.kind], b.eta
            self.shaded[i] = b.kind == "coat"
            self.refl[i], self.trans[i], self.eta_c[i], self.k[i] = b.reflectance, b.transmittance, b.eta_c, b.k


def specular_chain(scene, tracer, cache, origin: np.ndarray, direction: np.ndarray, far: np.ndarray,
                   pixel: np.ndarray, surface_fn, lobes_fn=None, split_cap: int = SPLIT_CAP):
    """Follow camera rays through the scene's delta surfaces; see the module docstring.

    origin, direction (n, 3) float64 (unit directions), far (n,), pixel (n,) int64: the
    camera rays.  ``surface_fn(prim, u, v, direction)`` gives the
    :class:`aic_cl.surface.SurfaceHits` of hits, ``lobes_fn(w, hits, keep, scale)`` the
    :class:`Lobes` of the shading points ``keep`` of ``hits`` seen from ``w`` with their
    weight times ``scale`` (glossy scenes).  Returns ``(receivers, emitted)``:
    :class:`Receivers` (several per pixel where the chain splits; first-segment ones first,
    in ray order; with their VPL depth limits where :func:`aic_cl.features.needs_depth_limit`)
    and (H * W, 3) float32 emission seen along the chains.
    """
    from .features import needs_depth_limit
    table = _DeltaTable(scene)
    cam = scene.camera
    emitted = np.zeros((cam.width * cam.height, 3))
    md = scene.max_depth
    last = MAX_SEGMENTS if md < 0 else max(1, min(md, MAX_SEGMENTS))
    limited = needs_depth_limit(md)
    parts = []
    o, d, f, pix = origin, direction, far, np.asarray(pixel, np.int64)
    thr = np.ones((len(pix), 3))
    env = scene.environment
    # mask layers a ray crossed count as segments (aic_cl.mask) where max_depth is bounded
    crossing = getattr(tracer, "mask", None) is not None and md >= 0
    extra = np.zeros(len(pix), np.int64)
    for seg in range(1, last + 1):
        if len(pix) == 0:
            break
        hits = tracer.intersect(o, d, f)
        if crossing:
            extra = extra + hits.crossed
        k = seg + extra  # the segments of each ray so far
        miss = np.flatnonzero(~hits.hit)
        if env is not None and miss.size:
            seen = (k[miss] <= md)[:, None] if crossing else 1.0
            np.add.at(emitted, pix[miss], thr[miss] * env.eval(d[miss]) * seen)
        idx = np.flatnonzero(hits.hit)
        if idx.size == 0:
            break
        s = surface_fn(hits.prim[idx], hits.u[idx], hits.v[idx], d[idx])
        np.add.at(emitted, pix[idx], thr[idx] * s.emission * ((k[idx] <= md)[:, None] if crossing else 1.0))
        mat = scene.tri_material[hits.prim[idx]]
        delta = table.is_delta[mat]
        # Non-delta hits and coatings' bases: shading points (their direct light within
        # max_depth past the first segment)
        keep = np.flatnonzero(~delta | table.shaded[mat])
        if crossing:
            kk = k[idx[keep]]
            keep = keep[(kk == 1) | (kk + 1 <= md)]
        elif seg > 1 and md >= 0 and seg + 1 > md:
            keep = keep[:0]
        if keep.size:
            ki, t = idx[keep], thr[idx[keep]]
            lobes = None
            if cache.glossy:  # a coating's lobe is its delta reflection, followed here instead
                lobes = lobes_fn(-d[ki], s, keep, np.where(table.shaded[mat[keep]][:, None], 0.0, t))
            # camera - seg segments - point - VPL of depth d - ... - light: seg + 1 + d <= md
            limit = (md - k[ki] - 1).astype(np.int32) if limited else None
            parts.append(Receivers(position=s.position[keep], normal=s.ns[keep],
                                   ray_origin=s.position[keep] + tracer.eps * s.ng[keep],
                                   brdf=s.albedo[keep] / np.pi * t, pixel=pix[ki], glossy=lobes,
                                   vpl_depth_max=limit))
        if seg == last:
            break
        di = np.flatnonzero(delta)
        if di.size == 0:
            break
        hi, m = idx[di], mat[di]
        ng_o, ns_o = s.ng[di], s.ns[di]  # oriented towards the ray's origin
        front = np.einsum("ij,ij->i", cache.ng[hits.prim[hi]], d[hi]) < 0
        sign = np.where(front, 1.0, -1.0)[:, None]
        w_r, d_r, w_t, d_t = scatter_delta(table.kind[m], table.eta[m], table.refl[m], table.trans[m],
                                           table.eta_c[m], table.k[m], -d[hi], ns_o * sign, front,
                                           table.twosided[m])
        w_r, w_t = w_r * thr[hi], w_t * thr[hi]
        y_r, y_t = w_r @ LUMINANCE, w_t @ LUMINANCE
        has_r, has_t = y_r > 0, y_t > 0
        both = has_r & has_t
        # Splitting up to the cap: a pixel whose rays would exceed it draws one branch per ray
        n_pix = np.bincount(pix[hi], minlength=len(emitted))
        n_next = n_pix + np.bincount(pix[hi], weights=both, minlength=len(emitted))
        over = both & (n_next[pix[hi]] > split_cap)
        if over.any():
            dd = np.ascontiguousarray(d[hi][over], np.float32)
            u = hash_uniform(pix[hi][over].astype(np.uint32), np.full(int(over.sum()), seg, np.uint32),
                             dd[:, 0], dd[:, 1], dd[:, 2])
            p_r = y_r[over] / (y_r[over] + y_t[over])
            take_r = u < p_r
            o_idx = np.flatnonzero(over)
            w_r[o_idx] = np.where(take_r[:, None], w_r[o_idx] / p_r[:, None], 0.0)
            w_t[o_idx] = np.where(take_r[:, None], 0.0, w_t[o_idx] / (1.0 - p_r)[:, None])
            has_r[o_idx], has_t[o_idx] = take_r, ~take_r
        # Russian roulette on faint branches (hash of pixel, segment, branch and direction)
        dd = np.ascontiguousarray(d[hi], np.float32)
        for b, (has, w, y) in enumerate(((has_r, w_r, y_r), (has_t, w_t, y_t))):
            faint = np.flatnonzero(has & (y < ROULETTE))
            if faint.size:
                q = np.minimum(w[faint] @ LUMINANCE / ROULETTE, 1.0)
                u = hash_uniform(pix[hi][faint].astype(np.uint32), np.full(faint.size, seg * 2 + b, np.uint32),
                                 dd[faint, 0], dd[faint, 1], dd[faint, 2])
                live = u < q
                has[faint] = live
                w[faint] = np.where(live[:, None], w[faint] / np.where(q > 0, q, 1.0)[:, None], 0.0)
        pos = s.position[di]
        new_o, new_d, new_w, new_p, new_x = [], [], [], [], []
        for has, w, nd in ((has_r, w_r, d_r), (has_t, w_t, d_t)):
            if crossing:  # a ray with no segment left ends
                has = has & (k[hi] < md)
            j = np.flatnonzero(has)
            if not j.size:
                continue
            side = np.where(np.einsum("ij,ij->i", nd[j], ng_o[j]) >= 0, 1.0, -1.0)[:, None]
            new_o.append(pos[j] + tracer.eps * side * ng_o[j])
            new_d.append(nd[j] / np.linalg.norm(nd[j], axis=1)[:, None])
            new_w.append(w[j])
            new_p.append(pix[hi][j])
            new_x.append(extra[hi][j])
        if not new_o:
            break
        o, d, thr, pix, extra = (np.concatenate(x) for x in (new_o, new_d, new_w, new_p, new_x))
        f = None
    if not parts:
        empty = np.zeros((0, 3))
        return Receivers(empty, empty, empty, empty, np.zeros(0), Lobes.zeros(0) if cache.glossy else None,
                         np.zeros(0, np.int32) if limited else None), \
            emitted.astype(np.float32)
    rec = parts[0] if len(parts) == 1 else _concat(parts, cache.glossy)
    return rec, emitted.astype(np.float32)


def _concat(parts, glossy: bool) -> Receivers:
    cat = {k: np.concatenate([getattr(p, k) for p in parts]) for k in ("position", "normal", "ray_origin", "brdf",
                                                                     "pixel")}
    lobes = None
    if glossy:  # per-point arrays joined, shared ones (a material table) kept
        first = parts[0].glossy
        n0 = len(first)
        lobes = type(first)(**{f.name: np.concatenate([getattr(p.glossy, f.name) for p in parts])
                               if isinstance(getattr(first, f.name), np.ndarray) and len(getattr(first, f.name)) == n0
                               and all(len(getattr(p.glossy, f.name)) == len(p.glossy) for p in parts)
                               else getattr(first, f.name) for f in dataclasses.fields(first)})
    limits = None if parts[0].vpl_depth_max is None else np.concatenate([p.vpl_depth_max for p in parts])
    return Receivers(glossy=lobes, vpl_depth_max=limits, **cat)
