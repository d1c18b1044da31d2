"""Bias compensation: the light the geometry-term bound removes, added back by gathering.

The bound (:class:`aic_cl.points.Clamp`) replaces G(x, y) by a smaller G_c(x, y) where x and
y are close; the energy it removes at a receiver x is the integral over directions of
``f(x) cos_x L(y -> x) (1 - G_c / G)``, y the surface point seen along the direction
(Kollig and Keller 2004, "Illumination in the presence of weak singularities"; pbrt-v2's
``igi`` integrator).  Per receiver and sample:

    d, thr = sample the receiver's BSDF (cosine for diffuse points)    # thr = f cos / pdf
    y = closest hit along d (Embree)                                  # stage compensate_rays
    cut = 1 - r^2 / r_min^2  (rmin)  or  1 - g_max / G  (gmax), where positive
    L(y -> x) = emission of y towards x + the VPLs' (bounded) light at y reflected towards x
                [+ the compensation at y, ``levels`` > 1]              # stage compensate_gather
    estimate = thr * cut * L(y -> x)

The gathers sum ``compensate_vpls`` VPLs (default 1024; 0: all): a systematic subset of
the set drawn per pass, each VPL weighted by the inverse of its probability, so that a
pass's compensation costs a fixed number of shadow rays per gather whatever the set's size.

Only pairs the bound cuts cost a gather, so its price is the closest-hit rays (one per
receiver and sample) plus the all-VPL sums at the few points y close to a receiver.  L at y
is itself bounded (one level: its own bound's loss is not paid back), which keeps the
recursion finite: with a fraction c of the light cut at every gather, one level leaves a
loss of order c^2 instead of c.  ``levels`` k pays back k gathers deep (c^(k + 1)).

Depth: y is one segment further from the camera than x, so it takes VPLs one bounce less
deep than x (``max_depth`` D: x takes VPLs of depth <= D - 2, y of depth <= D - 3; one less
per mask layer the ray to y crossed, :mod:`aic_cl.mask`); its emission counts when x takes
any VPL.  Light lost to the bound from point and spot lights
(``omni`` VPLs) has no surface to gather from and is not paid back; VPLs at infinity are
never bounded.  Random numbers: a Philox stream keyed by ``(seed, pass index, sample)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bsdf import sample_bsdf
from .contrib import DeviceVPLs, contrib_lum, contrib_visible_sum
from .points import Clamp, Receivers
from .surface import receiver_lobes, surface_at
from .mask import crossing_budget
from .tiles import visible_pairs

__all__ = ["Compensation", "compensation", "cut_fraction", "MAX_LEVELS"]

#: the most gathers deep the compensation recurses
MAX_LEVELS = 4
#: the Philox key words of the compensation's streams ('COMP'; 'GATH', the gathers' VPL subset)
_STREAM = 0x434F4D50
_GATHER_STREAM = 0x47415448


def cut_fraction(clamp: Clamp, r2: np.ndarray, cos_x: np.ndarray, cos_y: np.ndarray) -> np.ndarray:
    """``1 - G_c / G`` (n,) float64: the share of a pair's unbounded geometry term that the
    bound removes (0 where it removes none), for squared distances ``r2`` and the cosines
    at both ends (clamped at zero).  ``rmin``: ``1 - r^2 / r_min^2`` below ``r_min`` (the
    cosines cancel); ``gmax``: ``1 - g_max / G`` above ``g_max``."""
    r2 = np.asarray(r2, np.float64)
    if clamp.mode == "rmin":
        rm2 = float(np.float32(clamp.value)) ** 2  # the kernels' float32 bound
        return np.where(r2 < rm2, 1.0 - r2 / rm2, 0.0)
    if clamp.mode == "gmax":
        g = np.maximum(cos_x, 0) * np.maximum(cos_y, 0) / np.maximum(r2, 1e-300)
        gm = float(np.float32(clamp.value))
        return np.where(g > gm, 1.0 - gm / np.where(g > gm, g, 1.0), 0.0)
    return np.zeros_like(r2)


@dataclass
class Compensation:
    """What the compensation of a render did (the JSON sidecar's ``compensation``):
    ``levels``, ``samples`` per receiver and pass, ``vpls`` summed per gather (0: all),
    ``rays`` (closest-hit rays traced),
    ``gathers`` (points y whose VPL light was summed, every level) and ``shadow_rays``."""

    levels: int
    samples: int
    vpls: int = 0
    rays: int = 0
    gathers: int = 0
    shadow_rays: int = 0

    def stats(self) -> dict:
        return {"levels": self.levels, "samples": self.samples, "vpls": self.vpls, "rays": self.rays, "gathers": self.gathers,
                "shadow_rays": self.shadow_rays}


class _Gather:
    """The bounded VPL sums at points y (the reference's sums, for another set of receivers),
    over the VPLs a y of each depth limit may take: all of them, or a systematic subset of
    ``compensate_vpls`` (each VPL kept with probability k / m and weighted by m / k, so the
    sum stays unbiased), drawn once per pass with ``rng``."""

    def __init__(self, frame, rng):
        self.frame = frame
        self.rng = rng
        self.sets: dict = {}

    def _vpls(self, limit):
        """(VPLs, DeviceVPLs, RayBuilder) of depth <= ``limit`` (None: all)."""
        if limit not in self.sets:
            f = self.frame
            sub = f.vpls if limit is None else f.vpls.take(np.flatnonzero(f.vpls.depth.astype(np.int32) <= limit))
            m, k = len(sub), f.settings.compensate_vpls
            if 0 < k < m:
                from .vpl_importance import reweighted, systematic_sample
                p = np.full(m, k / m)
                sub = reweighted(sub, systematic_sample(p, float(self.rng.random())), p)
            if sub is f.vpls:
                self.sets[limit] = (f.vpls, f.device_vpls, f.rays)
            elif len(sub):
                from .rays import RayBuilder
                self.sets[limit] = (sub, DeviceVPLs(f.queue, sub, f.clamp, f.features.kernel),
                                    RayBuilder.for_vpls(f.queue, sub, f.tracer.eps, f.features.kernel))
            else:
                self.sets[limit] = (sub, None, None)
        return self.sets[limit]

    def __call__(self, pts: Receivers, limit, record: Compensation, limits=None) -> np.ndarray:
        """(len(pts), 3) float64: every VPL of depth <= ``limit`` summed at ``pts`` (bounded,
        with a shadow ray each); ``limits`` (len(pts),) the points' own VPL depth limits,
        which bound the mask layers their shadow rays pass (None: no limit)."""
        f = self.frame
        out = np.zeros((len(pts), 3), np.float64)
        vpls, dv, rb = self._vpls(limit)
        if dv is None or not len(pts):
            return out
        rows = max(1, f.settings.tile_entries // len(vpls))
        for s in range(0, len(pts), rows):
            tile = pts.take(slice(s, s + rows))
            lum = contrib_lum(f.queue, tile, dv)
            vis = visible_pairs(f.tracer, rb, tile.ray_origin, lum, kind="compensate",
                                layers=None if limits is None else crossing_budget(limits[s:s + len(tile)], vpls.depth))
            record.shadow_rays += int((lum > 0).sum())
            out[s:s + len(tile)] = contrib_visible_sum(f.queue, tile, dv, vis)
        return out


def compensation(frame, pass_index: int = 0, receivers: Receivers | None = None,
                 record: Compensation | None = None) -> np.ndarray:
    """(n, 3) float32: the compensation estimate at the frame's receivers (or ``receivers``)
    for camera pass ``pass_index``: the mean of ``settings.compensate_samples`` samples, each
    ``levels = settings.compensate`` gathers deep (see the module docstring).  Adds what it
    traced to ``record``."""
    s = frame.settings
    pts = frame.receivers if receivers is None else receivers
    record = record if record is not None else Compensation(s.compensate, s.compensate_samples, s.compensate_vpls)
    out = np.zeros((len(pts), 3), np.float64)
    if frame.vpls is None or not len(frame.vpls) or frame.clamp.mode == "none" or not len(pts):
        return out.astype(np.float32)
    gather = _Gather(frame, np.random.Generator(np.random.Philox(key=[int(s.seed), (int(pass_index) << 40)
                                                                     | _GATHER_STREAM])))
    d_max = frame.scene.max_depth
    base_limit = None if d_max < 0 else d_max - 2
    for k in range(s.compensate_samples):
        rng = np.random.Generator(np.random.Philox(key=[int(s.seed), (int(pass_index) << 40) | (k << 32) | _STREAM]))
        out += _level(frame, gather, rng, pts, _limits(pts, base_limit), s.compensate, record)
    return (out / s.compensate_samples).astype(np.float32)


def _limits(pts: Receivers, base_limit):
    """(n,) int32 VPL depth limits of ``pts`` (receivers' own, else ``base_limit``), or None
    when unbounded."""
    if pts.vpl_depth_max is not None:
        return pts.vpl_depth_max.astype(np.int32)
    if base_limit is None:
        return None
    return np.full(len(pts), base_limit, np.int32)


def _level(frame, gather, rng, pts: Receivers, lim, levels: int, record: Compensation) -> np.ndarray:
    """(len(pts), 3) float64: one compensation sample at each of ``pts`` (VPL depth limits
    ``lim``, (n,) or None), ``levels`` deep."""
    out = np.zeros((len(pts), 3), np.float64)
    live = np.flatnonzero(np.any(pts.brdf > 0, axis=1) | (np.any(pts.glossy.spec > 0, axis=1)
                                                          if pts.glossy is not None else False))
    if lim is not None:
        live = live[lim[live] >= 0]  # a receiver that takes no VPL loses nothing to the bound
    if not live.size:
        return out
    n = pts.normal[live].astype(np.float64)
    with frame.stage("compensate_rays"):
        if pts.glossy is None:
            d = _cosine(rng, n)
            thr = pts.brdf[live].astype(np.float64) * np.pi
        else:
            g = pts.glossy
            d, thr = sample_bsdf(rng, g.table, g.material[live], n, g.w[live].astype(np.float64),
                                 pts.brdf[live].astype(np.float64), g.spec[live].astype(np.float64),
                                 None if g.tangent is None else g.tangent[live].astype(np.float64))
        # above the geometric surface (the shading normal's hemisphere may reach below it)
        ng = pts.ray_origin[live].astype(np.float64) - pts.position[live]
        ok = np.any(thr > 0, axis=1) & (np.einsum("ij,ij->i", d, ng) > 0)
        live, d, thr, n = live[ok], d[ok], thr[ok], n[ok]
        hits = frame.tracer.intersect(pts.ray_origin[live].astype(np.float64), d)
        record.rays += len(live)
        h = np.flatnonzero(hits.hit)
        live, d, thr, n = live[h], d[h], thr[h], n[h]
        crossed = np.zeros(h.size, np.int32) if hits.crossed is None else hits.crossed[h]
        sy = surface_at(frame.surfaces, hits.prim[h], hits.u[h], hits.v[h], d)
        r2 = np.einsum("ij,ij->i", sy.position - pts.position[live], sy.position - pts.position[live])
        cut = cut_fraction(frame.clamp, r2, np.einsum("ij,ij->i", n, d), -np.einsum("ij,ij->i", sy.ns, d))
        c = np.flatnonzero(cut > 0)
    if not c.size:
        return out
    live, d, thr, cut, sy, crossed = live[c], d[c], thr[c], cut[c], sy.take(c), crossed[c]
    with frame.stage("compensate_gather"):
        radiance = sy.emission.astype(np.float64).copy()
        # mask layers crossed on the way to y are path segments (aic_cl.mask)
        y_lim = None if lim is None else lim[live] - 1 - crossed
        if y_lim is not None:
            radiance[y_lim < -1] = 0.0  # y's emission reaches the camera within max_depth
        ys = Receivers(position=sy.position, normal=sy.ns, ray_origin=sy.position + frame.tracer.eps * sy.ng,
                       brdf=sy.albedo / np.pi, pixel=pts.pixel[live],
                       glossy=receiver_lobes(frame.surfaces, -d, sy) if frame.surfaces.glossy else None,
                       vpl_depth_max=y_lim if frame.device_vpls.depth_limit else None)
        record.gathers += len(ys)
        mask_lim = None if frame.tracer.mask is None else y_lim
        if frame.device_vpls.depth_limit or y_lim is None:
            radiance += gather(ys, None, record, mask_lim)
        else:  # no specular chain: the VPLs of each point's depth limit
            for u in np.unique(y_lim):
                sel = np.flatnonzero(y_lim == u)
                radiance[sel] += gather(ys.take(sel), int(u), record, None if mask_lim is None else mask_lim[sel])
    if levels > 1:
        radiance += _level(frame, gather, rng, ys, y_lim, levels - 1, record)
    out[live] = thr * cut[:, None] * radiance
    return out


def _cosine(rng, n: np.ndarray) -> np.ndarray:
    """Cosine-distributed unit directions (k, 3) about the unit normals ``n``."""
    from .bsdf import _to_world
    u1, u2 = rng.random(len(n)), rng.random(len(n))
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1 - u1))], axis=1)
    return _to_world(local, n)
