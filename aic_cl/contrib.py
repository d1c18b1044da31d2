"""Contributions of VPLs at receiver points (kernels in ``cl/contrib.cl``).

The unoccluded contribution of VPL j at receiver i, towards the viewer, is

    C_ij = W_j * G_ij * f_i          (RGB; W: VPL weight, f: receiver BRDF, see points.py)

with the bounded geometry term G of ``cl/geometry.h`` (bound: :class:`aic_cl.points.Clamp`).
The full contribution is C_ij * V_ij with V from Embree shadow rays.  Spot VPLs multiply G
by their falloff; VPLs at infinity (directional, environment) have ``G = max(0, n_i . m_j)``.
In a glossy build (``AIC_GLOSSY``) W and f become the points' BSDFs (:mod:`aic_cl.bsdf`,
``cl/bsdf.h``), evaluated along the pair's unit direction d_ij (receiver to VPL; a VPL at
infinity's normal m_j):

    C_ij = (W_j T_j(-d_ij) + S_j lobe_j(-d_ij)) * G_ij * (f_i T_i(d_ij) + ks_i lobe_i(d_ij))

Emission VPLs have S_j = 0; a glossy receiver evaluates its lobe towards every kind of VPL.
Receivers with a VPL depth limit (``Receivers.vpl_depth_max``, scenes with a specular camera
chain and a bounded ``max_depth``; build feature ``depth_limit``) have ``C_ij = 0`` for VPLs
deeper than their limit (``DEPTH_CUT`` in ``cl/geometry.h``; :func:`depth_mask_np`).

Launchers take numpy arrays, run on the queue the caller gives, and return numpy arrays.
The kernels take receivers and VPLs as the argument lists ``POINT_ARGS`` and ``VPL_ARGS``
of ``cl/args.h``; :func:`point_args` and :func:`vpl_args` give them as host arrays.  VPLs
are uploaded once (:class:`DeviceVPLs`, whose ``args`` are those on the device) and reused
for every tile of receivers.
Each launcher has a float64 numpy twin (``*_np``) written for clarity; tests compare them.
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl
import pyopencl.array as cla

from . import opencl
from . import bsdf
from .bsdf import bsdf_eval, lobe_bound
from .opencl import columns
from .points import LUMINANCE, Clamp, Lobes, Receivers, VPLs

__all__ = ["DeviceVPLs", "kernel_features", "needs_microfacet", "needs_anisotropic", "lobes_for", "point_args", "vpl_args", "contrib_rgb_np", "contrib_lum",
           "contrib_visible_sum", "contrib_bound_lum", "contrib_lum_np", "contrib_visible_sum_np",
           "contrib_bound_lum_np", "depth_mask_np", "geometry_term_np", "vpl_term_np", "vpl_dir_np", "spot_falloff_np", "LUMINANCE"]


def kernel_features(clamp: Clamp, vpls: VPLs) -> dict:
    """The kernel features a VPL set needs by itself: the clamp, ``omni_vpls`` when some VPL is
    a point or spot light, ``spot_vpls`` / ``directional_vpls`` for spot VPLs / VPLs at infinity,
    ``glossy`` when it carries lobes, ``microfacet`` when their material table has Mitsuba 3
    models, ``anisotropic`` when it has an anisotropic row (the driver passes the scene's
    instead)."""
    micro = vpls.glossy is not None and needs_microfacet(vpls.glossy)
    feats = {**clamp.features, "glossy": vpls.glossy is not None, "microfacet": micro, "omni_vpls": vpls.has_omni,
             "spot_vpls": vpls.has_spot, "directional_vpls": vpls.has_directional}
    if needs_anisotropic(vpls.glossy):
        feats["anisotropic"] = True
    return feats


def needs_microfacet(lobes: Lobes | None) -> bool:
    """True when ``lobes``' material table has a row beyond Phong (a coating, a microfacet
    lobe or a conductor's Fresnel): kernels then need the ``microfacet`` feature."""
    if lobes is None:
        return False
    t = lobes.table
    return bool(np.any((t[:, bsdf.LOBE] >= bsdf.LOBE_GGX) | (t[:, bsdf.COAT] != 0) | (t[:, bsdf.FRESNEL] != 0)))


def needs_anisotropic(lobes: Lobes | None) -> bool:
    """True when ``lobes``' material table has an anisotropic row: kernels then need the
    ``anisotropic`` feature and the points' tangents."""
    return lobes is not None and bsdf.is_anisotropic(lobes.table)


def _tangent_args(lobes: Lobes | None, aniso: bool) -> list:
    """``ANISO_POINT_ARGS`` / ``ANISO_VPL_ARGS`` (cl/args.h): the tangent columns in an
    ``anisotropic`` build (zeros for points without tangents: no anisotropic row reads them)."""
    if not aniso:
        return []
    if lobes is None or lobes.tangent is None:
        if lobes is not None and lobes.material.size and needs_anisotropic(lobes) and \
                np.any(bsdf.is_anisotropic_row(lobes.table, lobes.material)):
            raise ValueError("points with anisotropic lobes need their tangents")
        n = 0 if lobes is None else len(lobes)
        return [np.zeros(n, np.float32)] * 3
    return [*columns(lobes.tangent)]


def lobes_for(pts, glossy: bool) -> Lobes | None:
    """The lobes a kernel build needs of ``pts`` (receivers or VPLs): theirs, zeros for diffuse
    points in a glossy build, None in a diffuse build (an error if ``pts`` has a lobe)."""
    if glossy:
        return pts.glossy if pts.glossy is not None else Lobes.zeros(len(pts))
    if pts.glossy is not None and pts.glossy.spec.any():
        raise ValueError("points with glossy lobes need a build with the 'glossy' feature")
    return None


def _lobe_args(lobes: Lobes | None) -> list:
    """``GLOSSY_POINT_ARGS`` / ``GLOSSY_VPL_ARGS`` (cl/args.h): lobe w and spec columns, the
    material rows and the material table."""
    if lobes is None:
        return []
    return [*columns(lobes.w), *columns(lobes.spec), lobes.material, lobes.table.reshape(-1)]


#: a receiver's VPL depth limit when it has none (deeper than any VPL: depths are int8)
NO_DEPTH_LIMIT = 127


def depth_limits_for(pts: Receivers, depth_limit: bool) -> list:
    """``DEPTH_POINT_ARGS`` (cl/args.h): the receivers' VPL depth limits in a ``depth_limit``
    build (:data:`NO_DEPTH_LIMIT` for receivers without one), nothing otherwise (an error if
    ``pts`` has limits: the build would ignore them)."""
    if depth_limit:
        lim = pts.vpl_depth_max
        return [np.full(len(pts), NO_DEPTH_LIMIT, np.int32) if lim is None else lim]
    if pts.vpl_depth_max is not None:
        raise ValueError("receivers with a VPL depth limit need a build with the 'depth_limit' feature")
    return []


def point_args(pts: Receivers, glossy: bool, depth_limit: bool = False, aniso: bool = False) -> list:
    """``POINT_ARGS`` (cl/args.h) of receivers as host arrays: their count, position, normal and
    BRDF columns, in a ``glossy`` build their lobes, in an ``anisotropic`` build their
    tangents, in a ``depth_limit`` build their VPL depth limits."""
    lobes = lobes_for(pts, glossy)
    return [len(pts), *columns(pts.position), *columns(pts.normal), *columns(pts.brdf),
            *_lobe_args(lobes), *_tangent_args(lobes, aniso), *depth_limits_for(pts, depth_limit)]


def vpl_args(vpls: VPLs, glossy: bool, depth_limit: bool = False, aniso: bool = False) -> list:
    """``VPL_ARGS`` (cl/args.h) of VPLs as host arrays: their count, position, normal and weight
    columns, kind bytes, spot cones (one zero cone without spot VPLs), in a ``glossy``
    build their lobes, in an ``anisotropic`` build their tangents, in a ``depth_limit``
    build their depths (int8)."""
    cone = vpls.spot.reshape(-1) if vpls.has_spot else np.zeros(4, np.float32)
    lobes = lobes_for(vpls, glossy)
    return [len(vpls), *columns(vpls.position), *columns(vpls.normal), *columns(vpls.weight), vpls.kind, cone,
            *_lobe_args(lobes), *_tangent_args(lobes, aniso), *([vpls.depth] if depth_limit else [])]


class DeviceVPLs:
    """VPL arrays on the device, plus the build flags their kernels need.

    ``omni`` kernels are built only when some VPL is omnidirectional (a point or spot light),
    the spot falloff only with spot VPLs (``AIC_SPOT_VPLS``), the term of VPLs at infinity
    only with directional / environment VPLs (``AIC_DIRECTIONAL_VPLS``).  The per-VPL byte
    ``vomni`` holds the kind (:data:`aic_cl.points.KIND_SURFACE` ...), ``vcone`` the spot cones.
    ``features`` (see :func:`kernel_features`, the default) decide the build; ``glossy``
    kernels only for scenes with glossy materials, the VPLs' depths uploaded only with
    ``depth_limit`` (receivers' VPL depth limits).  A feature may be on without the VPLs
    needing it (a general build): the kernels then give the same results.  ``args``: the
    kernels' ``VPL_ARGS`` on the device.
    """

    def __init__(self, queue: cl.CommandQueue, vpls: VPLs, clamp: Clamp, features: dict | None = None):
        self.queue = queue
        self.n = len(vpls)
        self.clamp = clamp
        feats = dict(features) if features is not None else kernel_features(clamp, vpls)
        for need, name, what in ((needs_microfacet(vpls.glossy), "microfacet", "Mitsuba-material"),
                                 (needs_anisotropic(vpls.glossy), "anisotropic", "anisotropic-material"),
                                 (vpls.has_omni, "omni_vpls", "point- and spot-light"),
                                 (vpls.has_spot, "spot_vpls", "spot-light"),
                                 (vpls.has_directional, "directional_vpls", "directional and environment")):
            if need and not feats.get(name):
                raise ValueError(f"{what} VPLs need a build with the {name!r} feature")
        self.features = feats
        self.glossy = bool(feats.get("glossy"))
        self.depth_limit = bool(feats.get("depth_limit"))
        self.aniso = bool(feats.get("anisotropic"))
        self.flags = opencl.flags_from_features(feats)
        self.args = opencl.device_args(queue, vpl_args(vpls, self.glossy, self.depth_limit, self.aniso))

    def __repr__(self):
        return f"DeviceVPLs(n={self.n}, flags={' '.join(self.flags)})"


def quad_build(dv: DeviceVPLs) -> bool:
    """Whether ``dv``'s build has the kernels that take four VPLs per work-item in float4
    lanes (``contrib_lum4``, ``contrib_bound_lum4``): builds without per-VPL kinds or lobes
    (no glossy, omni, spot, directional or depth-limit feature)."""
    f = dv.features
    return not (dv.glossy or dv.depth_limit or f.get("omni_vpls") or f.get("spot_vpls") or f.get("directional_vpls"))


def _quad(dv: DeviceVPLs, quad: bool | None) -> bool:
    quad = quad_build(dv) if quad is None else bool(quad)
    if quad and not quad_build(dv):
        raise ValueError(f"{dv!r}: the four-VPL kernels are built only without per-VPL kinds or lobes")
    return quad


def _check_build(pts: Receivers, dv: DeviceVPLs):
    if needs_microfacet(pts.glossy) and not dv.features.get("microfacet"):
        raise ValueError("receivers with Mitsuba-material lobes need a build with the 'microfacet' feature")
    if needs_anisotropic(pts.glossy) and not dv.aniso:
        raise ValueError("receivers with anisotropic lobes need a build with the 'anisotropic' feature")


def contrib_lum(queue: cl.CommandQueue, pts: Receivers, dv: DeviceVPLs, quad: bool | None = None) -> np.ndarray:
    """Unoccluded luminance contributions Y(C_ij), (len(pts), dv.n) float32.

    ``quad``: four VPLs per work-item (``contrib_lum4``, the same bits); default where the
    build has that kernel (:func:`quad_build`)."""
    _check_build(pts, dv)
    n, m = len(pts), dv.n
    out = cla.empty(queue, (n, m), np.float32)
    name, size = ("contrib_lum4", (-(-m // 4), n)) if _quad(dv, quad) else ("contrib_lum", (m, n))
    opencl.run(queue, ("contrib", dv.flags), name, size, *point_args(pts, dv.glossy, dv.depth_limit, dv.aniso), *dv.args, out)
    return out.get()


def contrib_visible_sum(queue: cl.CommandQueue, pts: Receivers, dv: DeviceVPLs, vis: np.ndarray) -> np.ndarray:
    """Sum over VPLs of C_ij * V_ij, (len(pts), 3) float32; ``vis`` is (len(pts), dv.n) uint8/bool."""
    _check_build(pts, dv)
    n, m = len(pts), dv.n
    if vis.shape != (n, m):
        raise ValueError(f"visibility shape {vis.shape} != ({n}, {m})")
    if not (n and m):
        return np.zeros((n, 3), np.float32)
    out = cla.empty(queue, (n, 3), np.float32)
    opencl.run(queue, ("contrib", dv.flags), "contrib_visible_sum", n, *point_args(pts, dv.glossy, dv.depth_limit, dv.aniso), *dv.args, vis,
               out)
    return out.get()


BOUND_CONE = np.pi / 4  # normal spread of a cache point's region (cl/contrib.cl: AIC_BOUND_CONE)


def bound_floor2(clamp: Clamp, radius: np.ndarray) -> float:
    """Squared distance floor of the bounded term: r_min^2, or 1e-4 x the mean radius^2 without it."""
    if clamp.mode == "rmin":
        return float(np.float32(clamp.value) ** 2)
    return float(np.float32(max(1e-4 * float(np.mean(np.square(radius))) if len(radius) else 1e-12, 1e-30)))




def contrib_bound_lum(queue: cl.CommandQueue, pts: Receivers, radius: np.ndarray, dv: DeviceVPLs,
                      quad: bool | None = None) -> np.ndarray:
    """Luminance of an upper bound of C_ij over the sphere of ``radius[i]`` about receiver i, (n, m) float32.

    The receiver normal may vary by up to ``BOUND_CONE`` in the region; visibility is ignored.
    ``quad``: four VPLs per work-item (``contrib_bound_lum4``, the same bits); default where
    the build has that kernel (:func:`quad_build`).
    """
    _check_build(pts, dv)
    n, m = len(pts), dv.n
    out = cla.empty(queue, (n, m), np.float32)
    name, size = ("contrib_bound_lum4", (-(-m // 4), n)) if _quad(dv, quad) else ("contrib_bound_lum", (m, n))
    opencl.run(queue, ("contrib", dv.flags), name, size, *point_args(pts, dv.glossy, dv.depth_limit, dv.aniso), *dv.args,
               radius, bound_floor2(dv.clamp, radius), out)
    return out.get()


# {{{ numpy twins (float64)

def geometry_term_np(p, n, q, m, omni, clamp: Clamp) -> np.ndarray:
    """Bounded geometry term G (len(p), len(q)) float64, as ``cl/geometry.h``."""
    p, n, q, m = (np.asarray(a, np.float64) for a in (p, n, q, m))
    d = q[None, :, :] - p[:, None, :]
    r2 = np.einsum("ijk,ijk->ij", d, d)
    cx = np.einsum("ik,ijk->ij", n, d)
    cy = np.where(np.asarray(omni, bool)[None, :], np.sqrt(r2), -np.einsum("jk,ijk->ij", m, d))
    ok = (cx > 0) & (cy > 0) & (r2 > np.finfo(np.float32).tiny)
    r2s = np.where(ok, r2, 1.0)
    if clamp.mode == "rmin":
        g = (cx / r2s) * (cy / np.maximum(r2s, float(np.float32(clamp.value) ** 2)))
    elif clamp.mode == "gmax":
        g = np.minimum((cx / r2s) * (cy / r2s), float(np.float32(clamp.value)))
    else:
        g = (cx / r2s) * (cy / r2s)
    return np.where(ok, g, 0.0)


def spot_falloff_np(cos_t, spot) -> np.ndarray:
    """Twin of ``spot_falloff`` (cl/geometry.h): ``cos_t`` (..., m), ``spot`` (m, 4) VPL cones."""
    spot = np.asarray(spot, np.float64)
    c = np.asarray(cos_t, np.float64)
    ramp = np.clip((spot[:, 2] - np.arccos(np.clip(c, -1, 1))) * spot[:, 3], 0.0, 1.0)
    return np.where(c > spot[:, 0], np.where(c >= spot[:, 1], 1.0, ramp), 0.0)


def vpl_term_np(p, n, vpls: VPLs, clamp: Clamp) -> np.ndarray:
    """G (len(p), len(vpls)) float64 for every kind of VPL, as ``vpl_term`` (cl/geometry.h)."""
    g = geometry_term_np(p, n, vpls.position, vpls.normal, vpls.omni, clamp)
    if vpls.has_spot:
        sp = vpls.is_spot
        d = np.asarray(p, np.float64)[:, None, :] - vpls.position[sp].astype(np.float64)[None]
        cos_t = np.einsum("ijk,jk->ij", d, vpls.normal[sp].astype(np.float64)) / np.maximum(
            np.linalg.norm(d, axis=-1), 1e-300)
        g[:, sp] *= spot_falloff_np(cos_t, vpls.spot[sp])
    if vpls.has_directional:
        dr = vpls.directional
        g[:, dr] = np.maximum(np.asarray(n, np.float64) @ vpls.normal[dr].astype(np.float64).T, 0.0)
    return g


def vpl_dir_np(p, vpls: VPLs) -> np.ndarray:
    """Unit directions (len(p), len(vpls), 3) float64 from receivers ``p`` towards each VPL, as
    ``vpl_dir`` (cl/geometry.h): towards its position, or its normal for a VPL at infinity."""
    d = vpls.position[None].astype(np.float64) - np.asarray(p, np.float64)[:, None]
    dn = np.linalg.norm(d, axis=-1, keepdims=True)
    dhat = d / np.where(dn > 0, dn, 1.0)
    if vpls.has_directional:
        dr = vpls.directional
        dhat[:, dr] = vpls.normal[dr].astype(np.float64)[None]
    return dhat


def _brdf_np(lobes: Lobes, base, n, v):
    """f(w, v) (..., k, 3) of points with ``lobes``, diffuse parts ``base`` (k, 3) and normals
    ``n`` (k, 3) towards directions ``v`` (..., k, 3): :func:`aic_cl.bsdf.bsdf_eval`."""
    shape = np.broadcast_shapes(v.shape[:-1], (len(lobes),))
    bc = lambda a: np.broadcast_to(np.asarray(a, np.float64), shape + (3,))
    return bsdf_eval(lobes.table, np.broadcast_to(lobes.material, shape), bc(n), bc(lobes.w), v, bc(base),
                     bc(lobes.spec), None if lobes.tangent is None else bc(lobes.tangent))


def depth_mask_np(pts: Receivers, vpls: VPLs) -> np.ndarray:
    """(len(pts), len(vpls)) bool: VPL j may light receiver i (its depth is within the
    receiver's ``vpl_depth_max``; all True without limits), as ``DEPTH_OK`` (cl/geometry.h)."""
    if pts.vpl_depth_max is None:
        return np.ones((len(pts), len(vpls)), bool)
    return vpls.depth.astype(np.int32)[None, :] <= pts.vpl_depth_max[:, None]


def contrib_rgb_np(pts: Receivers, vpls: VPLs, clamp: Clamp) -> np.ndarray:
    """Unoccluded RGB contributions C_ij (len(pts), len(vpls), 3), float64 (the kernels' definition)."""
    g = np.where(depth_mask_np(pts, vpls), vpl_term_np(pts.position, pts.normal, vpls, clamp), 0.0)
    w = np.broadcast_to(vpls.weight.astype(np.float64)[None], g.shape + (3,))
    f = np.broadcast_to(pts.brdf.astype(np.float64)[:, None], g.shape + (3,))
    if pts.glossy is not None or vpls.glossy is not None:
        dhat = vpl_dir_np(pts.position, vpls)
        if vpls.glossy is not None:
            w = _brdf_np(vpls.glossy, vpls.weight, vpls.normal, -dhat)
        if pts.glossy is not None:
            f = np.swapaxes(_brdf_np(pts.glossy, pts.brdf, pts.normal, np.swapaxes(dhat, 0, 1)), 0, 1)
    return np.where(g[..., None] > 0, g[..., None] * w * f, 0.0)


def contrib_lum_np(pts: Receivers, vpls: VPLs, clamp: Clamp) -> np.ndarray:
    """Twin of :func:`contrib_lum`, float64."""
    return contrib_rgb_np(pts, vpls, clamp) @ LUMINANCE


def contrib_visible_sum_np(pts: Receivers, vpls: VPLs, clamp: Clamp, vis: np.ndarray) -> np.ndarray:
    """Twin of :func:`contrib_visible_sum`, float64."""
    return np.einsum("ijc,ij->ic", contrib_rgb_np(pts, vpls, clamp), np.asarray(vis, np.float64))

def _widened_cos(c, widen):
    a = np.arccos(np.clip(c, -1, 1)) - widen
    return np.where(a <= 0, 1.0, np.cos(np.maximum(a, 0)))


def contrib_bound_lum_np(pts: Receivers, radius: np.ndarray, vpls: VPLs, clamp: Clamp) -> np.ndarray:
    """Twin of :func:`contrib_bound_lum`, float64."""
    p, n = pts.position.astype(np.float64), pts.normal.astype(np.float64)
    q, m = vpls.position.astype(np.float64), vpls.normal.astype(np.float64)
    d = q[None] - p[:, None]
    dist = np.linalg.norm(d, axis=-1)
    r = np.asarray(radius, np.float64)[:, None]
    floor2 = bound_floor2(clamp, radius)
    safe = np.where(dist > r, dist, 1.0)
    alpha = np.arcsin(np.clip(r / safe, 0, 1))
    cx = _widened_cos(np.einsum("ik,ijk->ij", n, d) / safe, alpha + BOUND_CONE)
    cy = np.where(vpls.omni[None], 1.0, _widened_cos(-np.einsum("jk,ijk->ij", m, d) / safe, alpha))
    if vpls.has_spot:
        sp = vpls.is_spot
        cy[:, sp] = spot_falloff_np(_widened_cos(-np.einsum("jk,ijk->ij", m[sp], d[:, sp]) / safe[:, sp],
                                                 alpha[:, sp]), vpls.spot[sp])
    dm = dist - r
    g = np.where((cx > 0) & (cy > 0), cx * cy / np.maximum(dm * dm, floor2), 0.0)
    g = np.where(dist <= r, 1.0 / floor2, g)
    if clamp.mode == "gmax":
        g = np.minimum(g, float(np.float32(clamp.value)))
    if vpls.has_directional:
        dr = vpls.directional
        g[:, dr] = np.maximum(_widened_cos(n @ m[dr].T, BOUND_CONE), 0.0)
    g = np.where(depth_mask_np(pts, vpls), g, 0.0)
    w = np.broadcast_to(vpls.weight.astype(np.float64)[None], g.shape + (3,))
    f = np.broadcast_to(pts.brdf.astype(np.float64)[:, None], g.shape + (3,))
    if vpls.glossy is not None:
        fmax, tmax = lobe_bound(vpls.glossy.table, vpls.glossy.material)
        w = w * tmax[None, :, None] + vpls.glossy.spec.astype(np.float64)[None] * fmax[None, :, None]
    if pts.glossy is not None:
        fmax, tmax = lobe_bound(pts.glossy.table, pts.glossy.material)
        f = f * tmax[:, None, None] + (pts.glossy.spec.astype(np.float64) * fmax[:, None])[:, None]
    return g * ((w * f) @ LUMINANCE)

# }}}
