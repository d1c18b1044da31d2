"""VPLs where the camera looks: candidates accepted by their light at the camera's shading points.

Georgiev and Slusallek 2010, "Simple and robust iterative importance sampling of virtual
point lights", in the form of an unequal-probability sample of a larger VPL set:

    candidates = trace_vpls(K x vpls)                      # a plain set, K times too large
    phi_i = sum over S shading points x of Y(W_i G_c(x, i) f_x V(x, i))   # stage vpl_importance
    p_i = clip(phi_i / T, p_min, 1), T such that sum_i p_i = vpls
    keep vpls of them, candidate i with probability p_i (systematic sampling)
    weight of a kept VPL: W_i / p_i (and its lobe S_i / p_i)

Every candidate is kept with probability exactly ``p_i`` and weighted by ``1 / p_i``, so the
kept set's contribution at any receiver is an unbiased estimate of the candidate set's,
itself a plain VPL set (of ``K x vpls`` VPLs from the same light paths): the kept set's
reference is unbiased against the plain reference.  Systematic sampling along the
candidates' (path, depth) order keeps exactly ``vpls`` of them (the inclusion
probabilities sum to ``vpls``) and spreads them over the light paths.

``p_min = FLOOR x vpls / candidates`` keeps every candidate drawable, since the sampled
shading points are not every pixel: a candidate that lights none of them may light
another pixel (at ``1 / p_min`` times its weight, i.e. ``1 / FLOOR`` times a plain set's
VPL).  The shading points are :data:`SAMPLE_POINTS` receivers drawn uniformly (Philox keyed
by the set's light-path seed), with the bound and the shadow rays of the render's own
gather, so VPLs behind walls or facing away from everything the camera sees weigh
nothing.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .contrib import DeviceVPLs, contrib_lum
from .points import Lobes, VPLs
from .rays import RayBuilder
from .mask import crossing_budget, receiver_limits
from .tiles import visible_pairs
from .vpl import trace_vpls

__all__ = ["importance_vpls", "candidate_light", "inclusion_probabilities", "systematic_sample", "reweighted",
           "SAMPLE_POINTS", "FLOOR"]

#: the camera's shading points each candidate's light is measured at
SAMPLE_POINTS = 256
#: the smallest inclusion probability, as a share of the mean one (vpls / candidates)
FLOOR = 0.25
#: the Philox key word of the acceptance stream ('VPLI')
_STREAM = 0x56504C49


def candidate_light(frame, vpls: VPLs, points) -> np.ndarray:
    """(len(vpls),) float64: each VPL's luminance summed over the receivers ``points`` (the
    frame's bound and kernel build; a shadow ray per pair with a positive contribution)."""
    out = np.zeros(len(vpls), np.float64)
    if not len(vpls) or not len(points):
        return out
    dv = DeviceVPLs(frame.queue, vpls, frame.clamp, frame.features.kernel)
    rb = RayBuilder.for_vpls(frame.queue, vpls, frame.tracer.eps, frame.features.kernel)
    rows = max(1, frame.settings.tile_entries // len(vpls))
    for s in range(0, len(points), rows):
        tile = points.take(slice(s, s + rows))
        lum = contrib_lum(frame.queue, tile, dv)
        vis = visible_pairs(frame.tracer, rb, tile.ray_origin, lum, kind="importance",
                            layers=crossing_budget(receiver_limits(frame.tracer.mask, tile), vpls.depth))
        out += (lum.astype(np.float64) * vis).sum(axis=0)
    return out


def inclusion_probabilities(phi: np.ndarray, count: int, floor: float = FLOOR) -> np.ndarray:
    """(m,) float64 ``p_i = clip(phi_i / T, p_min, 1)`` summing to ``count`` (``p_min = floor
    x count / m``; T by bisection).  All ones when ``count >= m``; where even T -> 0 cannot
    reach ``count`` (too few candidates with light), the lit ones get 1 and the rest share
    what is left equally."""
    phi = np.asarray(phi, np.float64)
    m = len(phi)
    if count >= m:
        return np.ones(m)
    p_min = floor * count / m
    lit = phi > 0
    n_lit = int(lit.sum())
    if n_lit + p_min * (m - n_lit) >= count:
        def total(t):
            return np.clip(phi / t, p_min, 1.0).sum()
        lo, hi = phi[lit].min() * 1e-3, phi.sum() / (count * p_min) + phi.max()  # total(lo) >= count >= total(hi)
        for _ in range(200):
            mid = math.sqrt(lo * hi)
            if total(mid) > count:
                lo = mid
            else:
                hi = mid
            if hi / lo - 1 < 1e-15:
                break
        p = np.clip(phi / hi, p_min, 1.0)
        # float rounding: share the last fraction among the unsaturated entries
        free = p < 1.0
        p[free] *= (count - (~free).sum()) / p[free].sum()
        return np.minimum(p, 1.0)
    p = np.where(lit, 1.0, (count - n_lit) / max(m - n_lit, 1))
    return p


def systematic_sample(p: np.ndarray, u: float) -> np.ndarray:
    """Indices (k,) of a systematic sample with inclusion probabilities ``p`` (each in [0, 1])
    and the uniform offset ``u`` in [0, 1): entry i is kept when an integer lies in
    ``(c_{i-1} + u, c_i + u]``, c the running sum, so it is kept with probability ``p_i`` and
    ``round(sum p)`` entries are kept (give or take one at a rounding edge)."""
    c = np.concatenate([[0.0], np.cumsum(np.asarray(p, np.float64))]) + u
    return np.flatnonzero(np.floor(c[1:]) > np.floor(c[:-1]))


def reweighted(vpls: VPLs, keep: np.ndarray, p: np.ndarray) -> VPLs:
    """The VPLs ``keep`` of ``vpls``, their weight (and lobe weight) divided by ``p[keep]``."""
    sub = vpls.take(keep)
    inv = (1.0 / p[keep])[:, None]
    glossy = sub.glossy
    if glossy is not None:
        glossy = Lobes(glossy.w, glossy.spec * inv, glossy.material, glossy.table)
    return dataclasses.replace(sub, weight=sub.weight * inv, glossy=glossy)


def importance_vpls(frame, seed: int) -> tuple[VPLs, dict]:
    """``frame.settings.vpls`` VPLs drawn from ``vpl_importance`` x as many candidates (light
    paths of ``seed``) by their light at a sample of the frame's receivers, and the
    sidecar's record of it (see the module docstring)."""
    s = frame.settings
    count = s.vpls
    with frame.stage("vpls"):
        cands = trace_vpls(frame.scene, frame.tracer, int(math.ceil(s.vpl_importance * count)), seed=seed,
                           cache=frame.surfaces)
    rng = np.random.Generator(np.random.Philox(key=[int(seed) & (2 ** 64 - 1), (int(seed) >> 64) << 32 | _STREAM]))
    rec = frame.receivers
    with frame.stage("vpl_importance"):
        pick = np.sort(rng.choice(len(rec), size=min(SAMPLE_POINTS, len(rec)), replace=False)) if len(rec) else \
            np.zeros(0, np.int64)
        phi = candidate_light(frame, cands, rec.take(pick))
        p = inclusion_probabilities(phi, count)
        keep = systematic_sample(p, float(rng.random()))
        vpls = reweighted(cands, keep, p)
    stats = {"factor": s.vpl_importance, "candidates": len(cands), "candidate_paths": cands.paths,
             "sample_points": int(len(pick)), "kept": len(vpls), "lit_candidates": int((phi > 0).sum()),
             "min_probability": float(p.min()) if len(p) else 1.0}
    return vpls, stats
