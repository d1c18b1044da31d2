"""VPLs where the camera looks: candidates accepted by their light at the camera's shading points.

Georgiev and Slusallek 2010, "Simple and robust iterative importance sampling of virtual
point lights", in the form of an unequal-probability sample of a larger VPL set, in R
rounds (``vpl_importance_rounds``, default 1):

    candidates = trace_vpls(K x vpls)                      # a plain set, K times too large
    split the candidates into R groups of consecutive (path, depth) order; round r:
        S shading points x drawn afresh
        E(x) = the light of the VPLs rounds 0 .. r-1 kept (reweighted), at x   # none in round 0
        w(x) = 1 / (E(x) + EPS x mean E)       (w = 1 in round 0)
        phi_i = sum_x w(x) Y(W_i G_c(x, i) f_x V(x, i))   for the group's candidates
        p_i = clip(phi_i / T, p_min, 1), T such that sum_i p_i = the round's share of vpls
        keep the round's share, candidate i with probability p_i (systematic sampling)
    weight of a kept VPL: W_i / p_i (and its lobe S_i / p_i)

Every candidate is kept with probability exactly ``p_i`` and weighted by ``1 / p_i``; a
round's probabilities depend on the candidates and on the earlier rounds' draws only, so
given them the round's kept VPLs are an unbiased estimate of its group's light, and the
kept set's contribution at any receiver is an unbiased estimate of the candidate set's,
itself a plain VPL set (of ``K x vpls`` VPLs from the same light paths): the kept set's
reference is unbiased against the plain reference.  Systematic sampling along the
candidates' (path, depth) order keeps exactly the round's count (the inclusion
probabilities sum to it) and spreads them over the light paths.

The rounds are the paper's iteration: its acceptance is refined from the image the VPLs
accepted so far render.  Here a round's threshold T is exact (bisection over its
candidates), so what the earlier rounds refine is the importance itself: a candidate's
light at x counts relative to the light x already gets, so a later round favours the
candidates that light what the earlier rounds left dark (a shadowed pillar beside a
sunlit floor) over more light where there is plenty.  One round is the plain form: the
total light at the sample points.

``p_min = FLOOR x count / candidates`` (per round) keeps every candidate drawable, since
the sampled shading points are not every pixel: a candidate that lights none of them may
light another pixel (at ``1 / p_min`` times its weight, i.e. ``1 / FLOOR`` times a plain
set's VPL).  The shading points are :data:`SAMPLE_POINTS` receivers per round drawn
uniformly (Philox keyed by the set's light-path seed), with the bound and the shadow rays
of the render's own gather, so VPLs behind walls or facing away from everything the
camera sees weigh nothing.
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

__all__ = ["importance_vpls", "accept", "candidate_light", "point_light", "pair_light", "relative_weight",
           "inclusion_probabilities", "systematic_sample", "reweighted", "SAMPLE_POINTS", "FLOOR", "EPS"]

#: the camera's shading points each candidate's light is measured at
SAMPLE_POINTS = 256
#: the smallest inclusion probability, as a share of the mean one (vpls / candidates)
FLOOR = 0.25
#: the relative importance's floor, as a share of the mean light the earlier rounds brought
#: to the sample points: points darker than this count as this dark
EPS = 0.1
#: the Philox key word of the acceptance stream ('VPLI')
_STREAM = 0x56504C49


def candidate_light(frame, vpls: VPLs, points, point_weight: np.ndarray | None = None) -> np.ndarray:
    """(len(vpls),) float64: each VPL's luminance summed over the receivers ``points`` (the
    frame's bound and kernel build; a shadow ray per pair with a positive contribution),
    each receiver's term times ``point_weight`` (len(points),) when given."""
    out = np.zeros(len(vpls), np.float64)
    if not len(vpls) or not len(points):
        return out
    for s, light in pair_light(frame, vpls, points):
        if point_weight is None:
            out += light.sum(axis=0)
        else:
            out += (light * point_weight[s:s + len(light), None]).sum(axis=0)
    return out


def point_light(frame, vpls: VPLs, points) -> np.ndarray:
    """(len(points),) float64: the luminance the VPLs ``vpls`` bring to each receiver of
    ``points`` (bounded, visible: the terms :func:`candidate_light` sums the other way)."""
    out = np.zeros(len(points), np.float64)
    if not len(vpls) or not len(points):
        return out
    for s, light in pair_light(frame, vpls, points):
        out[s:s + len(light)] = light.sum(axis=1)
    return out


def pair_light(frame, vpls: VPLs, points):
    """Yields ``(first row, (rows, len(vpls)) float64)``: the luminance of every (receiver,
    VPL) pair's bounded contribution times its visibility, in tiles of ``tile_entries``."""
    dv = DeviceVPLs(frame.queue, vpls, frame.clamp, frame.features.kernel)
    rb = RayBuilder.for_vpls(frame.queue, vpls, frame.tracer.eps, frame.features.kernel)
    rows = max(1, frame.settings.tile_entries // len(vpls))
    for s in range(0, len(points), rows):
        tile = points.take(slice(s, s + rows))
        lum = contrib_lum(frame.queue, tile, dv)
        vis = visible_pairs(frame.tracer, rb, tile.ray_origin, lum, kind="importance",
                            layers=crossing_budget(receiver_limits(frame.tracer.mask, tile), vpls.depth))
        yield s, lum.astype(np.float64) * vis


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
        glossy = Lobes(glossy.w, glossy.spec * inv, glossy.material, glossy.table, glossy.tangent)
    return dataclasses.replace(sub, weight=sub.weight * inv, glossy=glossy)


def importance_vpls(frame, seed: int) -> tuple[VPLs, dict]:
    """``frame.settings.vpls`` VPLs drawn from ``vpl_importance`` x as many candidates (light
    paths of ``seed``) by their light at a sample of the frame's receivers, in
    ``vpl_importance_rounds`` rounds, and the sidecar's record of it (see the module
    docstring)."""
    s = frame.settings
    count, rounds = s.vpls, s.vpl_importance_rounds
    with frame.stage("vpls"):
        cands = trace_vpls(frame.scene, frame.tracer, int(math.ceil(s.vpl_importance * count)), seed=seed,
                           cache=frame.surfaces)
    rng = np.random.Generator(np.random.Philox(key=[int(seed) & (2 ** 64 - 1), (int(seed) >> 64) << 32 | _STREAM]))
    with frame.stage("vpl_importance"):
        keep, p, phi, points = accept(frame, cands, count, rounds, rng)
        vpls = reweighted(cands, keep, p)
    stats = {"factor": s.vpl_importance, "candidates": len(cands), "candidate_paths": cands.paths,
             "sample_points": points, "kept": len(vpls), "lit_candidates": int((phi > 0).sum()),
             "min_probability": float(p.min()) if len(p) else 1.0}
    if rounds > 1:
        stats["rounds"] = rounds
    return vpls, stats


def accept(frame, cands: VPLs, count: int, rounds: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Which of the candidates ``cands`` to keep, ``count`` of them in ``rounds`` rounds
    (the module docstring's loop), drawing sample points and offsets from ``rng``: the
    kept indices (count,) (ascending), every candidate's inclusion probability (m,)
    float64 (the one its round used), its importance phi (m,) and the sample points used."""
    rec = frame.receivers
    m = len(cands)
    p, phi = np.ones(m), np.zeros(m)
    keep, points = [], 0
    for r in range(rounds):
        lo, hi = m * r // rounds, m * (r + 1) // rounds
        group = cands if rounds == 1 else cands.take(slice(lo, hi))
        pick = np.sort(rng.choice(len(rec), size=min(SAMPLE_POINTS, len(rec)), replace=False)) if len(rec) else \
            np.zeros(0, np.int64)
        pts = rec.take(pick)
        weight = None
        if r:  # the light the rounds so far accepted, at this round's points
            weight = relative_weight(point_light(frame, reweighted(cands, np.concatenate(keep), p), pts))
        phi[lo:hi] = candidate_light(frame, group, pts, weight)
        p[lo:hi] = inclusion_probabilities(phi[lo:hi], count * (r + 1) // rounds - count * r // rounds)
        keep.append(lo + systematic_sample(p[lo:hi], float(rng.random())))
        points += len(pick)
    return np.concatenate(keep), p, phi, points


def relative_weight(light: np.ndarray, eps: float = EPS) -> np.ndarray | None:
    """(n,) float64 ``1 / (E(x) + eps x mean E)``: how much a unit of light at each sample
    point counts in the next round's importance, given the light ``E`` (n,) the rounds so
    far accepted there; ``None`` (every point alike) when they brought none."""
    light = np.asarray(light, np.float64)
    mean = light.mean() if len(light) else 0.0
    if not mean > 0:
        return None
    return 1.0 / (light + eps * mean)
