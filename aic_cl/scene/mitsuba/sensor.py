"""The sensor (a pinhole camera and its film) and the integrator (its ``max_depth``)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..types import Camera

if TYPE_CHECKING:
    from .parser import Parser

__all__ = ["sensor", "integrator", "fov_to_x", "PATH_LIKE"]

PATH_LIKE = {
    "path", "volpath", "volpathmis", "prb", "prb_basic", "prbvolpath", "ptracer", "bdpt", "mlt",
    "pssmlt", "erpt", "photonmapper", "ppm", "sppm", "vpl",
}


def fov_to_x(fov: float, axis: str, width: int, height: int) -> float:
    """Mitsuba's ``fov_axis`` conversion to the horizontal field of view (degrees)."""
    aspect = width / height
    axis = axis.lower()
    if axis == "smaller":
        axis = "y" if aspect > 1 else "x"
    elif axis == "larger":
        axis = "x" if aspect > 1 else "y"
    if axis == "x":
        return fov
    if axis == "y":
        return math.degrees(2 * math.atan(math.tan(math.radians(fov) / 2) * aspect))
    if axis == "diagonal":
        diag = 2 * math.tan(math.radians(fov) / 2)
        w = diag / math.sqrt(1 + 1 / (aspect * aspect))
        return math.degrees(2 * math.atan(w / 2))
    raise ValueError(f"unknown fov_axis {axis!r} (x, y, diagonal, smaller, larger)")


def sensor(ps: Parser, el) -> Camera:
    t = ps.attr(el, "type")
    p = ps.props(el)
    if t == "thinlens":
        ps.warn(f"{ps.where(el)}: thinlens camera treated as a pinhole (no depth of field)")
    elif t != "perspective":
        ps.fail(el, f"sensor type '{t}' is not supported (perspective, thinlens)")
    width, height = 768, 576
    rfilter, rfilter_param = "gaussian", None  # Mitsuba's default filter
    for c in el:
        if c.tag == "film":
            fp = ps.props(c)
            width = ps.get_int(fp, "width", width)
            height = ps.get_int(fp, "height", height)
            if width < 1 or height < 1:
                ps.fail(c, f"film size {width}x{height} must be positive")
            for rf in c.iter("rfilter"):
                rfilter = ps.attr(rf, "type")
                rp = ps.props(rf)
                if rfilter == "tent":
                    rfilter_param = ps.get_float(rp, "radius", 1.0)
                elif rfilter == "gaussian":
                    rfilter_param = ps.get_float(rp, "stddev", 0.5)
                elif rfilter != "box":
                    ps.warn(f"{ps.where(rf)}: rfilter '{rfilter}' is not simulated; the gaussian filter is used",
                            key=("rfilter", rfilter))
                    rfilter = "gaussian"
                if rfilter_param is not None and not rfilter_param > 0:
                    ps.fail(rf, f"rfilter {rfilter}: its parameter must be positive, not {rfilter_param}")
            for k in fp:
                if k.startswith("crop_"):
                    ps.warn(f"{ps.where(c)}: film crop is not simulated; the full film is rendered",
                            key=("crop",))
    if "fov" in p and "focal_length" in p:
        ps.fail(el, "give either 'fov' or 'focal_length', not both")
    if "fov" in p:
        fov = ps.get_float(p, "fov", 0.0)
        axis = ps.get_str(p, "fov_axis", "x")
    else:
        fl = ps.get_str(p, "focal_length", "50mm").strip()
        try:
            f_mm = float(fl[:-2] if fl.endswith("mm") else fl)
        except ValueError:
            ps.fail(p.get("focal_length", el), f"focal_length {fl!r} is not like '50mm'")
        if not f_mm > 0:
            ps.fail(p.get("focal_length", el), "focal_length must be positive")
        fov = math.degrees(2 * math.atan(math.sqrt(36 * 36 + 24 * 24) / (2 * f_mm)))
        axis = "diagonal"
    try:
        fov_x = fov_to_x(fov, axis, width, height)
    except ValueError as e:
        ps.fail(p.get("fov_axis", el), str(e))
    if not (0 < fov_x < 180):
        ps.fail(p.get("fov", el), f"field of view {fov} ({axis}) gives a horizontal fov of {fov_x:.4g} degrees, "
                "outside (0, 180)")
    near = ps.get_float(p, "near_clip", 1e-2)
    far = ps.get_float(p, "far_clip", 1e4)
    if not (0 < near < far):
        ps.fail(el, f"near_clip {near} / far_clip {far}: need 0 < near < far")
    m = ps.get_transform(p, "to_world")
    lin = m[:3, :3]
    ln = np.linalg.norm(lin, axis=0)
    if not np.allclose(ln, 1.0, atol=1e-3) or not np.allclose(lin.T @ lin, np.diag(ln ** 2), atol=1e-3 * ln.max() ** 2):
        if not np.all(ln > 0):
            ps.fail(el, "camera to_world is singular")
        ps.warn(f"{ps.where(el)}: camera to_world has a scale / shear; its columns were normalised "
                "(Mitsuba 3 rejects scaled cameras)")
        m = m.copy()
        m[:3, :3] = lin / ln
    if not np.allclose(m[3], [0, 0, 0, 1]):
        ps.fail(el, "camera to_world is projective")
    for k in ("principal_point_offset_x", "principal_point_offset_y"):
        if ps.get_float(p, k, 0.0) != 0.0:
            ps.warn(f"{ps.where(el)}: {k} is not simulated; ignored")
    return Camera(to_world=m, fov_x=fov_x, width=width, height=height, near=near, far=far, rfilter=rfilter,
                  rfilter_param=rfilter_param)


def integrator(ps: Parser, el) -> int:
    t = ps.attr(el, "type")
    order = [el] + [c for c in el.iter("integrator") if c is not el]
    max_depth = None
    src = None
    for integ in order:
        ip = ps.props(integ)
        if "max_depth" in ip:
            max_depth = ps.get_int(ip, "max_depth", -1)
            src = integ
            break
    has_direct = any(ps.attr(i, "type") == "direct" for i in order)
    if max_depth is None and has_direct and t not in PATH_LIKE:
        max_depth = 2
    if max_depth is None:
        max_depth = -1
    if max_depth < -1 or max_depth == 0:
        ps.fail(src if src is not None else el, f"max_depth {max_depth}: use -1 (unbounded) or a positive depth")
    if t not in PATH_LIKE:
        if t == "direct":
            ps.warn(f"{ps.where(el)}: integrator 'direct' is simulated as max_depth=2 (direct light only)")
        else:
            what = "global illumination" if max_depth != 2 else "direct light only"
            ps.warn(f"{ps.where(el)}: integrator '{t}' is not simulated; rendering {what} with "
                    f"max_depth={max_depth}")
    return max_depth
