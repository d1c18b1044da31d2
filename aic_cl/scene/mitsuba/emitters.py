"""Emitter plugins outside shapes: ``point``, ``spot``, ``directional``, ``constant``, ``envmap``
(area emitters belong to their shape, :mod:`aic_cl.scene.mitsuba.shapes`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..meshfiles import resolve_file
from ..textures import load_texture
from ..types import DirectionalLight, EnvironmentLight, SpotLight
from .textures import colour

if TYPE_CHECKING:
    from .parser import Parser

__all__ = ["emitter"]


def emitter(ps: Parser, el):
    t = ps.attr(el, "type")
    p = ps.props(el)
    if t == "point":
        pos = ps.get_point(p, "position", None)
        if pos is None:
            pos = ps.get_transform(p, "to_world")[:3, 3]
        inten = np.asarray(colour(ps, el, p, "intensity", np.ones(3), emitter=True, allow_texture=False))
        if np.any(inten < 0) or not np.all(np.isfinite(inten)):
            ps.fail(el, f"intensity {inten.tolist()} must be finite and non-negative")
        ps.builder.add_point_light(pos, inten)
    elif t == "spot":
        spot(ps, el, p)
    elif t == "directional":
        directional(ps, el, p)
    elif t in ("constant", "envmap"):
        if ps.builder.environment is not None:
            ps.fail(el, "a second environment emitter (constant / envmap); a scene has at most one")
        ps.builder.environment = constant(ps, el, p) if t == "constant" else envmap(ps, el, p)
    elif t == "area":
        ps.warn(f"{ps.where(el)}: an area emitter outside a shape has no geometry; ignored")
    else:
        ps.warn(f"emitter type '{t}' is not simulated yet, ignored (first: {ps.where(el)})", key=("emitter", t))


def _emission(ps: Parser, el, p, name):
    c = np.asarray(colour(ps, el, p, name, np.ones(3), emitter=True, allow_texture=False), np.float64)
    if np.any(c < 0) or not np.all(np.isfinite(c)):
        ps.fail(el, f"{name} {c.tolist()} must be finite and non-negative")
    return c


def _frame(ps: Parser, el, p):
    """to_world of a light, or the look-at frame of ``position`` / ``target`` (Mitsuba 0.5 style)."""
    m = ps.get_transform(p, "to_world")
    pos, target = ps.get_point(p, "position", None), ps.get_point(p, "target", None)
    if pos is not None or target is not None:
        if "to_world" in p:
            ps.fail(el, "give either 'to_world' or 'position' / 'target', not both")
        pos = np.zeros(3) if pos is None else pos
        target = pos + np.array([0.0, 0.0, 1.0]) if target is None else target
        d = target - pos
        if not np.linalg.norm(d) > 0:
            ps.fail(el, "'target' equals 'position'")
        m = np.eye(4)
        m[:3, 2], m[:3, 3] = d / np.linalg.norm(d), pos
    return m


def spot(ps: Parser, el, p):
    m = _frame(ps, el, p)
    axis = m[:3, :3] @ np.array([0.0, 0.0, 1.0])
    if not np.linalg.norm(axis) > 0:
        ps.fail(el, "to_world is singular (no spot axis)")
    cutoff = ps.get_float(p, "cutoff_angle", 20.0)
    beam = ps.get_float(p, "beam_width", cutoff * 0.75)
    if not (0 < cutoff <= 180):
        ps.fail(p.get("cutoff_angle", el), f"cutoff_angle {cutoff} must lie in (0, 180] degrees")
    if not (0 <= beam):
        ps.fail(p.get("beam_width", el), f"beam_width {beam} must be non-negative")
    if beam > cutoff:
        ps.warn(f"{ps.where(el)}: beam_width {beam} exceeds cutoff_angle {cutoff}; using {cutoff}")
        beam = cutoff
    if "texture" in p:
        ps.warn(f"{ps.where(el)}: a spot light's texture is not simulated; ignored", key=("spottex",))
    inten = _emission(ps, el, p, "intensity")
    ps.builder.spot_lights.append(SpotLight(position=m[:3, 3], axis=axis, intensity=inten,
                                            cutoff=math.radians(cutoff), beam=math.radians(beam)))


def directional(ps: Parser, el, p):
    if "direction" in p:
        if "to_world" in p:
            ps.fail(el, "give either 'to_world' or 'direction', not both")
        d = ps.vec3(p["direction"], "value", 0.0)
    else:
        d = ps.get_transform(p, "to_world")[:3, :3] @ np.array([0.0, 0.0, 1.0])
    if not np.linalg.norm(d) > 0:
        ps.fail(el, "direction is zero")
    e = _emission(ps, el, p, "irradiance")
    ps.builder.directional_lights.append(DirectionalLight(direction=d, irradiance=e))


def constant(ps: Parser, el, p):
    return EnvironmentLight(radiance=_emission(ps, el, p, "radiance"))


def envmap(ps: Parser, el, p):
    fname = ps.get_str(p, "filename", None)
    if fname is None:
        ps.fail(el, "envmap without a 'filename'")
    fpath = resolve_file(ps.folder, fname)
    if fpath is None:
        ps.fail(el, f"envmap file '{fname}' not found")
    scale = ps.get_float(p, "scale", 1.0)
    if not (scale >= 0) or not math.isfinite(scale):
        ps.fail(p.get("scale", el), f"scale {scale} must be finite and non-negative")
    tex = load_texture(fpath, "bilinear", False, f"{ps.label}: {ps.where(el)}")
    if tex.image.shape[0] < 2 or tex.image.shape[1] < 2:
        ps.fail(el, f"envmap '{fname}' is {tex.image.shape[1]}x{tex.image.shape[0]}; need at least 2x2")
    if np.any(tex.image < 0):
        ps.fail(el, f"envmap '{fname}' has negative pixels")
    m = ps.get_transform(p, "to_world")
    if not abs(np.linalg.det(m[:3, :3])) > 0:
        ps.fail(el, "envmap to_world is singular")
    rot = m[:3, :3]
    if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-4):
        # Mitsuba 3 looks the map up at to_world^-1 w unnormalised (acos of its clamped y):
        # with a scale or shear that is no longer a lat-long map of directions
        ps.warn(f"{ps.where(el)}: envmap to_world has a scale or shear; Mitsuba 3 evaluates such a map at the "
                "unnormalised to_world^-1 w, aic_cl at its direction (the two differ); use a rotation",
                key=("envscale",))
    return EnvironmentLight(image=tex.image * np.float32(scale), to_world=m, filename=fpath)
