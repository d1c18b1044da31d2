"""Colour-valued properties: ``rgb`` / ``srgb`` / ``spectrum`` / ``float`` values, references,
and the texture plugins (``bitmap`` read through :mod:`aic_cl.scene.textures`;
``checkerboard`` and others approximated by a constant colour).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ...imageio import srgb_decode
from ..meshfiles import resolve_file
from ..spectra import parse_spectrum_text, spectrum_list_to_srgb, uniform_to_srgb
from ..textures import load_texture
from ..transforms import parse_floats
from ..types import Texture

if TYPE_CHECKING:
    from .parser import Parser

__all__ = ["colour", "colour_el", "spectrum", "texture"]


def colour(ps: Parser, owner, props, name, default, *, emitter: bool, allow_texture: bool):
    """rgb (3,) float64 or a Texture for the colour-valued property ``name``."""
    el = props.get(name)
    if el is None:
        return default
    return colour_el(ps, owner, el, emitter=emitter, allow_texture=allow_texture)


def colour_el(ps: Parser, owner, el, *, emitter: bool, allow_texture: bool):
    tag = el.tag
    if tag in ("rgb", "srgb", "color"):
        s = ps.value_of(el).strip()
        try:
            if s.startswith("#"):
                h = s[1:]
                if len(h) != 6:
                    raise ValueError
                v = [int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4)]
                if tag == "rgb":
                    tag = "srgb"  # hex colours are sRGB-encoded
            else:
                v = parse_floats(s)
                if len(v) == 1:
                    v = v * 3
        except ValueError:
            ps.fail(el, f"value {s!r} is not 'r, g, b' or one number")
        if len(v) != 3:
            ps.fail(el, f"value {s!r} needs 1 or 3 numbers")
        rgb = np.array(v, np.float64)
        if tag == "srgb":
            rgb = srgb_decode(np.clip(rgb, 0, None))
    elif tag in ("float", "integer"):
        rgb = np.full(3, ps.get_float({"x": el}, "x", 0.0))
    elif tag == "spectrum":
        rgb = spectrum(ps, el, emitter)
    elif tag == "blackbody":
        ps.fail(el, "blackbody spectra are not supported (Mitsuba 3 supports them in spectral variants only)")
    elif tag == "texture":
        tex = texture(ps, el)
        return _tex_result(ps, el, tex, allow_texture)
    elif tag == "ref":
        rid = ps.attr(el, "id")
        tgt = ps.objects.get(rid)
        if tgt is None:
            ps.fail(el, f"reference to unknown id '{rid}'")
        if tgt.tag != "texture":
            ps.fail(el, f"id '{rid}' is a <{tgt.tag}>, not a texture")
        return _tex_result(ps, el, texture(ps, tgt), allow_texture)
    else:
        ps.fail(el, "expected <rgb>, <spectrum>, <float> or <texture>")
    if np.any(np.isnan(rgb)):
        ps.fail(el, "colour is NaN")
    return rgb


def _tex_result(ps: Parser, el, tex, allow_texture):
    if isinstance(tex, Texture):
        if allow_texture:
            return tex
        mean = tex.image.reshape(-1, 3).mean(axis=0).astype(np.float64)
        ps.warn(f"{ps.where(el)}: textured emission is not simulated; using the texture mean "
                f"{np.round(mean, 4).tolist()}")
        return mean
    return tex


def spectrum(ps: Parser, el, emitter: bool) -> np.ndarray:
    st = ps.attr(el, "type")
    if st is not None:
        p = ps.props(el)
        if st == "uniform":
            return uniform_to_srgb(ps.get_float(p, "value", 1.0), emitter=emitter)
        if st == "d65":
            if "color" in p:
                return colour_el(ps, el, p["color"], emitter=True, allow_texture=False) * ps.get_float(p, "scale", 1.0)
            return np.full(3, ps.get_float(p, "scale", ps.get_float(p, "value", 1.0)))
        if st == "srgb":
            return colour_el(ps, el, p["color"], emitter=emitter, allow_texture=False)
        ps.fail(el, f"spectrum type '{st}' is not supported (uniform, d65, srgb or an inline value)")
    fname = ps.attr(el, "filename")
    try:
        if fname is not None:
            fpath = resolve_file(ps.folder, fname)
            if fpath is None:
                ps.fail(el, f"spectrum file '{fname}' not found")
            wl, vals = [], []
            with open(fpath) as fh:
                for line in fh:
                    line = line.strip()
                    if not line or line.startswith("#"):
                        continue
                    a, b = line.split()[:2]
                    wl.append(float(a))
                    vals.append(float(b))
            const, wl, vals = None, np.array(wl), np.array(vals)
        else:
            const, wl, vals = parse_spectrum_text(ps.value_of(el))
    except ValueError as e:
        ps.fail(el, f"bad spectrum: {e}")
    if const is not None:
        if math.isnan(const):
            ps.fail(el, "value is NaN")
        return uniform_to_srgb(const, emitter=emitter)
    if np.any(np.isnan(vals)):
        ps.fail(el, "spectrum contains NaN")
    rgb = spectrum_list_to_srgb(wl, vals, emitter=emitter)
    if emitter:
        if np.any(vals < 0):
            ps.fail(el, "negative spectral radiance")
        rgb = np.maximum(rgb, 0.0)  # Mitsuba clamps out-of-gamut negatives
    return rgb


def texture(ps: Parser, el):
    """A Texture, or a constant rgb for texture types that are approximated."""
    k = id(el)
    if k in ps.texture_cache:
        return ps.texture_cache[k]
    t = ps.attr(el, "type")
    p = ps.props(el)
    if t == "bitmap":
        fname = ps.get_str(p, "filename", None)
        if fname is None:
            ps.fail(el, "bitmap texture without a 'filename'")
        fpath = resolve_file(ps.folder, fname)
        if fpath is None:
            ps.fail(el, f"texture file '{fname}' not found")
        ft = ps.get_str(p, "filter_type", "bilinear").lower()
        if ft not in ("bilinear", "nearest"):
            ps.warn(f"{ps.where(el)}: filter_type '{ft}' not supported; using bilinear", key=("filter", ft))
            ft = "bilinear"
        raw = ps.get_bool(p, "raw", False)
        wrap = ps.get_str(p, "wrap_mode", ps.get_str(p, "wrap_mode_u", "repeat")).lower()
        if wrap != "repeat":
            ps.warn(f"{ps.where(el)}: wrap_mode '{wrap}' is not simulated; textures repeat",
                    key=("wrap", wrap))
        ignored = [n for n in ("to_uv", "uscale", "vscale", "uoffset", "voffset", "gamma") if n in p]
        for n in ignored:
            if n == "to_uv" and np.allclose(ps.get_transform(p, "to_uv"), np.eye(4)):
                continue
            if n in ("uscale", "vscale") and ps.get_float(p, n, 1.0) == 1.0:
                continue
            if n in ("uoffset", "voffset") and ps.get_float(p, n, 0.0) == 0.0:
                continue
            ps.warn(f"{ps.where(el)}: texture property '{n}' is not simulated; ignored", key=("texprop", n))
        res = load_texture(fpath, ft, raw, f"{ps.label}: {ps.where(el)}")
    elif t == "checkerboard":
        c0 = colour(ps, el, p, "color0", np.full(3, 0.4), emitter=False, allow_texture=False)
        c1 = colour(ps, el, p, "color1", np.full(3, 0.2), emitter=False, allow_texture=False)
        res = 0.5 * (np.asarray(c0) + np.asarray(c1))
        ps.warn(f"{ps.where(el)}: texture type 'checkerboard' is not simulated; using its mean colour "
                f"{np.round(res, 4).tolist()}", key=("texture", t))
    else:
        res = np.full(3, 0.5)
        ps.warn(f"{ps.where(el)}: texture type '{t}' is not simulated; using constant 0.5 grey",
                key=("texture", t))
    ps.texture_cache[k] = res
    return res
