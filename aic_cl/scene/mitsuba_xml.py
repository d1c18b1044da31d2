"""A subset of Mitsuba's XML scene format (0.4 / 0.5 camelCase and 2.0 / 3.0 snake_case).

Property names are normalised from camelCase to snake_case (``toWorld`` -> ``to_world``,
``fovAxis`` -> ``fov_axis``, ``maxDepth`` -> ``max_depth``, ``diffuseReflectance`` ->
``diffuse_reflectance``, ``filterType`` -> ``filter_type``, ...), the way Mitsuba 3 upgrades
old files, so both spellings give identical scenes.  ``$name`` is replaced in every attribute
value by the ``load_scene`` parameter or ``<default name= value=>`` of that name.

What is supported, what warns (the element is skipped or approximated and a message goes to
``Scene.warnings`` and the ``aic_cl.scene`` logger), and what is an error (``SceneError``):

=====================================  =========  =====================================================
element / attribute                    outcome    what is done
=====================================  =========  =====================================================
``<default>``, ``$name``               supported  params override defaults; an undefined ``$name`` errors
``<include>``                          warns      skipped
``<alias id= as=>``                    supported  second id for the same object
``<integrator>`` path-like types       supported  ``max_depth`` (default -1); nested integrators searched
``<integrator>`` other types (aov,...)  warns      "not simulated"; max_depth of the first nested
                                                  integrator that has one; ``direct`` means max_depth 2
``<sensor type="perspective">``        supported  fov / fov_axis (x, y, diagonal, smaller, larger) or
                                                  focal_length; near/far clip; to_world; film size
``<sensor type="thinlens">``           warns      treated as a pinhole (no depth of field)
other sensor types (orthographic...)   error      cannot be simulated by a pinhole camera
no ``<sensor>``                        warns      default camera framing the bounding box
film crop / camera scale               warns      crop ignored; non-unit camera scale normalised away
shape ``obj``, ``ply``                 supported  via trimesh; ``name.gz`` tried when ``name`` is missing;
                                                  the file's materials are ignored (as Mitsuba)
shape ``serialized``                   supported  own reader (format v3/v4, zlib), ``shape_index``
shape ``rectangle``/``cube``/          supported  tessellated (see ``shapes``); sphere ``center`` /
``sphere``/``disk``                               ``radius`` / ``to_world``
shape ``instance``/``shapegroup``/     warns      skipped (instancing and other analytic shapes are not
other types (cylinder, ...)                       implemented)
``face_normals``, ``flip_normals``     supported  flat normals; flip both normals and winding
``flip_tex_coords`` (obj)              supported  default true as Mitsuba
missing mesh / texture file            error
NaN / Inf vertex positions             error      names the shape and file
``<bsdf type="diffuse">``              supported  reflectance rgb / srgb / spectrum / float / bitmap / ref
``twosided``                           supported  wraps one bsdf (a second, back-side bsdf warns)
``<bsdf type="phong">``                supported  diffuse_reflectance (0.5) + normalised Phong lobe with
                                                  specular_reflectance (0.2) and exponent (30)
plastic, roughplastic                  warns      once per type: diffuse_reflectance (0.5) + Phong lobe
                                                  of weight specular_reflectance (1) x the hemispherical
                                                  mean Fresnel reflectance of int_ior/ext_ior (1.49 /
                                                  1.000277: 0.09); exponent n = 2 / alpha^2 - 2 (alpha:
                                                  plastic 0.01, roughplastic 0.1), at most 1000
conductor, roughconductor              warns      once per type: Phong lobe only (no diffuse part) of
                                                  weight specular_reflectance (1) x the normal-incidence
                                                  Fresnel of eta/k (or a ``material`` preset, RGB table;
                                                  default none: 1); exponent as plastic
ward, roughdiffuse, principled         warns      once per type: diffuse with its diffuse_reflectance
(base_color), modifiedphong, irawan               (default 0.5); specular part dropped
dielectric, thindielectric,            warns      once per type: opaque black (light reaching it is
roughdielectric, null, ...                        absorbed; it casts shadows); docs/DESIGN.md
kd + ks above 1 (glossy)               warns      ks scaled down to 1 - kd (energy conservation)
mask, bumpmap, normalmap, coating,     warns      the nested bsdf is used; the wrapper's effect dropped
blendbsdf, mixturebsdf
unknown bsdf types                     warns      diffuse 0.5
reflectance outside [0, 1]             warns      clamped (energy conservation)
NaN in any colour / number             error
``<texture type="bitmap">``            supported  OpenImageIO; 8/16-bit = sRGB-encoded unless ``raw``;
                                                  ``filter_type`` bilinear / nearest
texture wrap_mode / to_uv / u,vscale   warns      ignored (repeat, identity)
other texture types (checkerboard...)  warns      constant: checkerboard mean, else 0.5
``<emitter type="area">`` in a shape   supported  ``radiance`` -> that shape's triangles (front side)
zero-area area light                   error
negative / NaN radiance or intensity   error
``<emitter type="point">``             supported  ``position`` or ``to_world``; ``intensity``
``<emitter type="spot">``              supported  ``intensity``, ``cutoff_angle`` (20), ``beam_width``
                                                  (3/4 cutoff; above cutoff warns, clamped); ``to_world``
                                                  or ``position`` / ``target``; ``texture`` warns, ignored
``<emitter type="directional">``       supported  ``irradiance``; ``direction`` or ``to_world`` (+z)
``<emitter type="constant">``          supported  ``radiance``
``<emitter type="envmap">``            supported  ``filename`` (OpenImageIO, at least 2x2), ``scale``,
                                                  ``to_world``; Mitsuba 3's lat-long mapping, bilinear
missing envmap file                    error      names the file
a second constant / envmap             error      at most one environment per scene
other emitters (sky, sunsky, ...)      warns      "not simulated yet, ignored"
``<medium>``, ``<phase>``, media refs  warns      ignored (no participating media)
no light at all                        error      "no light"
malformed XML                          error      file name, line and column
bad number / boolean                   error      names the element and attribute
=====================================  =========  =====================================================

Spectra are converted to linear sRGB as Mitsuba 3's RGB variants do (see ``spectra``).
Referenced top-level objects (bsdfs, textures) are parsed on first use, in any order; an
unreferenced top-level bsdf or texture is not read (so a missing texture of an unused
bsdf is not an error).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import xml.parsers.expat as expat
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from ..imageio import srgb_decode
from .builder import Diagnostics, SceneBuilder
from .meshfiles import read_mesh_file, read_serialized, resolve_file
from .meshpart import MeshPart, flip_part, transform_part
from .shapes import cube, disk, rectangle, sphere
from .spectra import parse_spectrum_text, spectrum_list_to_srgb, uniform_to_srgb
from .textures import load_texture
from .transforms import parse_floats, parse_transform_ops, scale as scale_m, translate
from .types import MAX_PHONG_EXPONENT, Camera, DirectionalLight, EnvironmentLight, Material, SpotLight, Texture

__all__ = ["load_mitsuba_xml", "camel_to_snake", "fov_to_x"]

_VAR = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")
_CAMEL = re.compile(r"(?<=[a-z0-9])([A-Z])")

PATH_LIKE = {
    "path", "volpath", "volpathmis", "prb", "prb_basic", "prbvolpath", "ptracer", "bdpt", "mlt",
    "pssmlt", "erpt", "photonmapper", "ppm", "sppm", "vpl",
}
PROPERTY_TAGS = {"string", "float", "integer", "boolean", "rgb", "srgb", "color", "spectrum", "blackbody",
                 "point", "vector", "transform"}
PLASTIC_LIKE = {"ward", "roughdiffuse", "modifiedphong", "irawan"}
GLOSSY = {"phong", "plastic", "roughplastic", "conductor", "roughconductor"}
#: normal-incidence reflectance (linear RGB) of Mitsuba's conductor presets, approximated
#: by Real-Time Rendering (4th ed.) table 9.2 values; presets not listed warn and use Al
CONDUCTOR_F0 = {"none": (1.0, 1.0, 1.0), "Au": (1.0, 0.71, 0.29), "Ag": (0.95, 0.93, 0.88),
                "Al": (0.91, 0.92, 0.92), "Cu": (0.95, 0.64, 0.54), "Cr": (0.55, 0.56, 0.55),
                "Fe": (0.56, 0.57, 0.58), "Ti": (0.54, 0.50, 0.45), "Ni": (0.66, 0.61, 0.53)}
BLACK_LIKE = {"conductor", "roughconductor", "dielectric", "roughdielectric", "thindielectric", "null",
              "polarizer", "retarder", "measured", "hair", "pplastic"}
WRAPPERS = {"mask", "bumpmap", "normalmap", "coating", "roughcoating", "bump", "blendbsdf", "mixturebsdf"}


def camel_to_snake(name: str) -> str:
    return _CAMEL.sub(r"_\1", name).lower()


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


@dataclass
class _Bsdf:
    reflectance: np.ndarray  # (3,)
    texture: Texture | None
    twosided: bool
    name: str
    kind: str = "diffuse"
    specular: np.ndarray | None = None  # (3,) for kind "phong"
    exponent: float = 0.0

    def with_(self, **kw) -> "_Bsdf":
        return dataclasses.replace(self, **kw)


def alpha_to_exponent(alpha: float) -> float:
    """Phong exponent matching a Beckmann roughness ``alpha``: n = 2 / alpha^2 - 2 (Walter et
    al. 2007), clamped to [0, MAX_PHONG_EXPONENT]."""
    a = max(float(alpha), 1e-6)
    return float(min(max(2.0 / (a * a) - 2.0, 0.0), MAX_PHONG_EXPONENT))


def fresnel_dielectric(cos_i: np.ndarray, eta: float) -> np.ndarray:
    """Unpolarised Fresnel reflectance of a dielectric interface (relative ior ``eta``)."""
    cos_i = np.clip(cos_i, 0.0, 1.0)
    sin_t2 = (1.0 - cos_i ** 2) / (eta * eta)
    cos_t = np.sqrt(np.maximum(0.0, 1.0 - sin_t2))
    rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    return np.where(sin_t2 >= 1.0, 1.0, 0.5 * (rs * rs + rp * rp))


def mean_fresnel(eta: float) -> float:
    """Hemispherical (cosine-weighted) mean of the dielectric Fresnel reflectance,
    2 int_0^1 F(mu) mu dmu (midpoint rule, 4096 steps: error below 1e-6)."""
    mu = (np.arange(4096) + 0.5) / 4096
    return float(2.0 * np.mean(fresnel_dielectric(mu, eta) * mu))


def conductor_f0(eta: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Normal-incidence Fresnel reflectance of a conductor: ((eta-1)^2 + k^2) / ((eta+1)^2 + k^2)."""
    return ((eta - 1) ** 2 + k ** 2) / ((eta + 1) ** 2 + k ** 2)


class _Parser:
    def __init__(self, path: str, params: dict):
        self.path = path
        self.folder = os.path.dirname(os.path.abspath(path))
        self.label = os.path.basename(path)
        self.diag = Diagnostics()
        self.lines: dict[int, int] = {}
        self.params: dict[str, str] = {}
        self.user_params = {k: _param_str(v) for k, v in params.items()}
        self.builder = SceneBuilder(self.label, self.diag)
        self.objects: dict[str, ET.Element] = {}  # top-level id -> element
        self._bsdf_cache: dict[int, _Bsdf] = {}
        self._tex_cache: dict[int, object] = {}
        self._in_progress: set[int] = set()

    # ---- errors and attributes ---------------------------------------------------
    def where(self, el: ET.Element) -> str:
        attrs = "".join(f' {k}="{el.get(k)}"' for k in ("type", "name", "id") if el.get(k) is not None)
        line = self.lines.get(id(el))
        return f"<{el.tag}{attrs}>" + (f" (line {line})" if line else "")

    def fail(self, el: ET.Element, msg: str):
        raise SceneError(f"{self.label}: {self.where(el)}: {msg}")

    def warn(self, msg: str, key=None):
        self.diag.warn(f"{self.label}: {msg}", key=key)

    def sub(self, el: ET.Element, s: str) -> str:
        if "$" not in s:
            return s

        def rep(m):
            n = m.group(1)
            if n in self.params:
                return self.params[n]
            self.fail(el, f"parameter '${n}' is not defined (no <default name=\"{n}\"> and not passed to load_scene)")

        return _VAR.sub(rep, s)

    def attr(self, el: ET.Element, name: str, default=None):
        v = el.get(name)
        if v is None:
            return default
        return self.sub(el, v)

    # ---- properties ------------------------------------------------------------
    def props(self, el: ET.Element) -> dict[str, ET.Element]:
        out = {}
        for c in el:
            if c.tag in PROPERTY_TAGS or c.get("name") is not None:
                n = self.attr(c, "name")
                if n is None:
                    if c.tag in PROPERTY_TAGS:
                        self.fail(c, "property without a 'name' attribute")
                    continue
                out[camel_to_snake(n)] = c
        return out

    def value_of(self, el: ET.Element) -> str:
        v = self.attr(el, "value")
        if v is None:
            self.fail(el, "missing attribute 'value'")
        return v

    def get_float(self, props, name, default):
        el = props.get(name)
        if el is None:
            return default
        s = self.value_of(el)
        try:
            v = float(s)
        except ValueError:
            self.fail(el, f"value {s!r} is not a number")
        if math.isnan(v):
            self.fail(el, "value is NaN")
        return v

    def get_int(self, props, name, default):
        el = props.get(name)
        if el is None:
            return default
        s = self.value_of(el)
        try:
            f = float(s)
            if f != int(f):
                raise ValueError
            return int(f)
        except (ValueError, OverflowError):
            self.fail(el, f"value {s!r} is not an integer")

    def get_bool(self, props, name, default):
        el = props.get(name)
        if el is None:
            return default
        s = self.value_of(el).strip().lower()
        if s in ("true", "1", "yes"):
            return True
        if s in ("false", "0", "no"):
            return False
        self.fail(el, f"value {s!r} is not a boolean (true/false)")

    def get_str(self, props, name, default):
        el = props.get(name)
        if el is None:
            return default
        return self.value_of(el)

    def get_point(self, props, name, default):
        el = props.get(name)
        if el is None:
            return default
        return self.vec3(el, "value", 0.0)

    def vec3(self, el, attr_name, comp_default):
        s = self.attr(el, attr_name)
        try:
            if s is not None:
                v = parse_floats(s)
                if len(v) == 1:
                    v = v * 3
            else:
                v = [float(self.attr(el, c, comp_default)) for c in "xyz"]
        except (ValueError, TypeError):
            self.fail(el, "expects three numbers (x, y, z or value)")
        if len(v) != 3:
            self.fail(el, f"expects three numbers, got {len(v)}")
        if not np.all(np.isfinite(v)):
            self.fail(el, "value is NaN or infinite")
        return np.array(v, np.float64)

    def get_transform(self, props, name="to_world") -> np.ndarray:
        el = props.get(name)
        if el is None:
            return np.eye(4)
        if el.tag != "transform":
            self.fail(el, "expected a <transform>")
        kids = list(el)

        def getter(c):
            return lambda a, d: self.attr(c, a, d)

        def fail(i, msg):
            self.fail(kids[i], msg)

        return parse_transform_ops([(c.tag, getter(c)) for c in kids], fail)

    def colour(self, owner, props, name, default, *, emitter: bool, allow_texture: bool):
        """rgb (3,) float64 or a Texture for the colour-valued property ``name``."""
        el = props.get(name)
        if el is None:
            return default
        return self.colour_el(owner, el, emitter=emitter, allow_texture=allow_texture)

    def colour_el(self, owner, el, *, emitter: bool, allow_texture: bool):
        tag = el.tag
        if tag in ("rgb", "srgb", "color"):
            s = self.value_of(el).strip()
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
                self.fail(el, f"value {s!r} is not 'r, g, b' or one number")
            if len(v) != 3:
                self.fail(el, f"value {s!r} needs 1 or 3 numbers")
            rgb = np.array(v, np.float64)
            if tag == "srgb":
                rgb = srgb_decode(np.clip(rgb, 0, None))
        elif tag in ("float", "integer"):
            rgb = np.full(3, self.get_float({"x": el}, "x", 0.0))
        elif tag == "spectrum":
            rgb = self.spectrum(el, emitter)
        elif tag == "blackbody":
            self.fail(el, "blackbody spectra are not supported (Mitsuba 3 supports them in spectral variants only)")
        elif tag == "texture":
            tex = self.texture(el)
            return self._tex_result(el, tex, allow_texture)
        elif tag == "ref":
            rid = self.attr(el, "id")
            tgt = self.objects.get(rid)
            if tgt is None:
                self.fail(el, f"reference to unknown id '{rid}'")
            if tgt.tag != "texture":
                self.fail(el, f"id '{rid}' is a <{tgt.tag}>, not a texture")
            return self._tex_result(el, self.texture(tgt), allow_texture)
        else:
            self.fail(el, "expected <rgb>, <spectrum>, <float> or <texture>")
        if np.any(np.isnan(rgb)):
            self.fail(el, "colour is NaN")
        return rgb

    def _tex_result(self, el, tex, allow_texture):
        if isinstance(tex, Texture):
            if allow_texture:
                return tex
            mean = tex.image.reshape(-1, 3).mean(axis=0).astype(np.float64)
            self.warn(f"{self.where(el)}: textured emission is not simulated; using the texture mean "
                      f"{np.round(mean, 4).tolist()}")
            return mean
        return tex

    def spectrum(self, el, emitter: bool) -> np.ndarray:
        st = self.attr(el, "type")
        if st is not None:
            p = self.props(el)
            if st == "uniform":
                return uniform_to_srgb(self.get_float(p, "value", 1.0), emitter=emitter)
            if st == "d65":
                if "color" in p:
                    return self.colour_el(el, p["color"], emitter=True, allow_texture=False) * self.get_float(p, "scale", 1.0)
                return np.full(3, self.get_float(p, "scale", self.get_float(p, "value", 1.0)))
            if st == "srgb":
                return self.colour_el(el, p["color"], emitter=emitter, allow_texture=False)
            self.fail(el, f"spectrum type '{st}' is not supported (uniform, d65, srgb or an inline value)")
        fname = self.attr(el, "filename")
        try:
            if fname is not None:
                fpath = resolve_file(self.folder, fname)
                if fpath is None:
                    self.fail(el, f"spectrum file '{fname}' not found")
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
                const, wl, vals = parse_spectrum_text(self.value_of(el))
        except ValueError as e:
            self.fail(el, f"bad spectrum: {e}")
        if const is not None:
            if math.isnan(const):
                self.fail(el, "value is NaN")
            return uniform_to_srgb(const, emitter=emitter)
        if np.any(np.isnan(vals)):
            self.fail(el, "spectrum contains NaN")
        rgb = spectrum_list_to_srgb(wl, vals, emitter=emitter)
        if emitter:
            if np.any(vals < 0):
                self.fail(el, "negative spectral radiance")
            rgb = np.maximum(rgb, 0.0)  # Mitsuba clamps out-of-gamut negatives
        return rgb

    # ---- textures ----------------------------------------------------------------
    def texture(self, el):
        """A Texture, or a constant rgb for texture types that are approximated."""
        k = id(el)
        if k in self._tex_cache:
            return self._tex_cache[k]
        t = self.attr(el, "type")
        p = self.props(el)
        if t == "bitmap":
            fname = self.get_str(p, "filename", None)
            if fname is None:
                self.fail(el, "bitmap texture without a 'filename'")
            fpath = resolve_file(self.folder, fname)
            if fpath is None:
                self.fail(el, f"texture file '{fname}' not found")
            ft = self.get_str(p, "filter_type", "bilinear").lower()
            if ft not in ("bilinear", "nearest"):
                self.warn(f"{self.where(el)}: filter_type '{ft}' not supported; using bilinear", key=("filter", ft))
                ft = "bilinear"
            raw = self.get_bool(p, "raw", False)
            wrap = self.get_str(p, "wrap_mode", self.get_str(p, "wrap_mode_u", "repeat")).lower()
            if wrap != "repeat":
                self.warn(f"{self.where(el)}: wrap_mode '{wrap}' is not simulated; textures repeat",
                          key=("wrap", wrap))
            ignored = [n for n in ("to_uv", "uscale", "vscale", "uoffset", "voffset", "gamma") if n in p]
            for n in ignored:
                if n == "to_uv" and np.allclose(self.get_transform(p, "to_uv"), np.eye(4)):
                    continue
                if n in ("uscale", "vscale") and self.get_float(p, n, 1.0) == 1.0:
                    continue
                if n in ("uoffset", "voffset") and self.get_float(p, n, 0.0) == 0.0:
                    continue
                self.warn(f"{self.where(el)}: texture property '{n}' is not simulated; ignored", key=("texprop", n))
            res = load_texture(fpath, ft, raw, f"{self.label}: {self.where(el)}")
        elif t == "checkerboard":
            c0 = self.colour(el, p, "color0", np.full(3, 0.4), emitter=False, allow_texture=False)
            c1 = self.colour(el, p, "color1", np.full(3, 0.2), emitter=False, allow_texture=False)
            res = 0.5 * (np.asarray(c0) + np.asarray(c1))
            self.warn(f"{self.where(el)}: texture type 'checkerboard' is not simulated; using its mean colour "
                      f"{np.round(res, 4).tolist()}", key=("texture", t))
        else:
            res = np.full(3, 0.5)
            self.warn(f"{self.where(el)}: texture type '{t}' is not simulated; using constant 0.5 grey",
                      key=("texture", t))
        self._tex_cache[k] = res
        return res

    # ---- bsdfs -------------------------------------------------------------------
    def bsdf(self, el) -> _Bsdf:
        k = id(el)
        if k in self._bsdf_cache:
            return self._bsdf_cache[k]
        if k in self._in_progress:
            self.fail(el, "bsdf references itself")
        self._in_progress.add(k)
        try:
            res = self._bsdf(el)
        finally:
            self._in_progress.discard(k)
        self._bsdf_cache[k] = res
        return res

    def _nested_bsdfs(self, el):
        out = []
        for c in el:
            if c.tag == "bsdf":
                out.append(c)
            elif c.tag == "ref":
                tgt = self.resolve_ref(c)
                if tgt.tag == "bsdf":
                    out.append(tgt)
        return out

    def resolve_ref(self, c):
        rid = self.attr(c, "id")
        if rid is None:
            self.fail(c, "missing attribute 'id'")
        tgt = self.objects.get(rid)
        if tgt is None:
            self.fail(c, f"reference to unknown id '{rid}'")
        return tgt

    def _bsdf(self, el) -> _Bsdf:
        t = self.attr(el, "type")
        bid = self.attr(el, "id")
        name = bid or f"{t}@line{self.lines.get(id(el), 0)}"
        p = self.props(el)
        if t is None:
            self.fail(el, "missing attribute 'type'")
        if t == "twosided":
            nested = self._nested_bsdfs(el)
            if not nested:
                self.fail(el, "twosided without a nested bsdf")
            if len(nested) > 1:
                self.warn(f"{self.where(el)}: a different back-side bsdf is not simulated; both sides use the first",
                          key=("twosided2",))
            inner = self.bsdf(nested[0])
            return inner.with_(twosided=True, name=bid or inner.name)
        if t in WRAPPERS:
            nested = self._nested_bsdfs(el)
            self.warn(f"bsdf type '{t}' is not simulated; its nested bsdf is used as it is "
                      f"(first: {self.where(el)})", key=("bsdf", t))
            if not nested:
                return _Bsdf(np.full(3, 0.5), None, False, name)
            inner = self.bsdf(nested[0])
            return inner.with_(name=bid or inner.name)
        glossy = None
        if t == "diffuse":
            refl = self.colour(el, p, "reflectance", np.full(3, 0.5), emitter=False, allow_texture=True)
        elif t in GLOSSY:
            refl, glossy = self._glossy(el, t, p)
        elif t in PLASTIC_LIKE or t == "principled" or t == "principledthin":
            key = "base_color" if t.startswith("principled") else "diffuse_reflectance"
            if t == "roughdiffuse":
                key = "reflectance"
            refl = self.colour(el, p, key, np.full(3, 0.5), emitter=False, allow_texture=True)
            self.warn(f"bsdf type '{t}' is not simulated; treated as diffuse with its {key} (default 0.5), "
                      f"specular part dropped (first: {self.where(el)})", key=("bsdf", t))
        elif t in BLACK_LIKE:
            refl = np.zeros(3)
            self.warn(f"bsdf type '{t}' is not simulated; treated as opaque black (light reaching it is absorbed, "
                      f"it casts shadows) (first: {self.where(el)})", key=("bsdf", t))
        else:
            refl = np.full(3, 0.5)
            self.warn(f"unknown bsdf type '{t}'; treated as diffuse 0.5 (first: {self.where(el)})", key=("bsdf", t))
        tex = None
        if isinstance(refl, Texture):
            tex = refl
            img = tex.image
            if img.size and (img.min() < 0 or img.max() > 1):
                self.warn(f"{self.where(el)}: texture values outside [0, 1] clamped (energy conservation)")
                tex = Texture(np.clip(img, 0, 1).astype(np.float32), tex.filename, tex.filter)
            refl = tex.image.reshape(-1, 3).mean(axis=0).astype(np.float64)
        else:
            refl = np.asarray(refl, np.float64)
            if np.any(refl < 0) or np.any(refl > 1):
                c = np.clip(refl, 0, 1)
                self.warn(f"{self.where(el)}: reflectance {np.round(refl, 4).tolist()} outside [0, 1] clamped to "
                          f"{np.round(c, 4).tolist()} (energy conservation)")
                refl = c
        if glossy is None:
            return _Bsdf(refl, tex, False, name)
        ks, n = glossy
        kd_max = np.asarray(refl, np.float64)
        if np.any(kd_max + ks > 1.0 + 1e-6):
            scaled = np.minimum(ks, np.maximum(1.0 - kd_max, 0.0))
            self.warn(f"{self.where(el)}: diffuse {np.round(kd_max, 4).tolist()} + specular "
                      f"{np.round(ks, 4).tolist()} exceeds 1; specular scaled to {np.round(scaled, 4).tolist()} "
                      "(energy conservation)")
            ks = scaled
        return _Bsdf(refl, tex, False, name, kind="phong", specular=ks, exponent=n)

    def _glossy(self, el, t, p):
        """(diffuse reflectance or Texture, (specular (3,), exponent)) of a bsdf mapped to the
        diffuse + normalised Phong model (table in the module docstring)."""
        def spec_colour(default):
            ks = self.colour(el, p, "specular_reflectance", np.full(3, default), emitter=False, allow_texture=True)
            if isinstance(ks, Texture):
                mean = ks.image.reshape(-1, 3).mean(axis=0).astype(np.float64)
                self.warn(f"{self.where(el)}: textured specular_reflectance is not simulated; using its mean "
                          f"{np.round(mean, 4).tolist()}", key=("spectex",))
                ks = mean
            return np.clip(np.asarray(ks, np.float64), 0.0, 1.0)

        if t == "phong":
            kd = self.colour(el, p, "diffuse_reflectance", np.full(3, 0.5), emitter=False, allow_texture=True)
            ks = spec_colour(0.2)
            n = self.get_float(p, "exponent", 30.0)
            if not (n >= 0):
                self.fail(p["exponent"], f"Phong exponent must be non-negative, got {n}")
            if n > MAX_PHONG_EXPONENT:
                self.warn(f"{self.where(el)}: Phong exponent {n:g} clamped to {MAX_PHONG_EXPONENT:g}",
                          key=("phongmax",))
                n = MAX_PHONG_EXPONENT
            return kd, (ks, float(n))
        rough = t.startswith("rough")
        alpha = self.get_float(p, "alpha", 0.1) if rough else 0.01
        if not (alpha > 0):
            self.fail(p.get("alpha", el), f"roughness alpha must be positive, got {alpha}")
        n = alpha_to_exponent(alpha)
        if t.endswith("plastic"):
            kd = self.colour(el, p, "diffuse_reflectance", np.full(3, 0.5), emitter=False, allow_texture=True)
            eta = self.get_float(p, "int_ior", 1.49) / self.get_float(p, "ext_ior", 1.000277)
            if not (eta > 0):
                self.fail(el, f"int_ior / ext_ior must be positive, got {eta}")
            f = mean_fresnel(eta)
            self.warn(f"bsdf type '{t}' is approximated: diffuse_reflectance + a normalised Phong lobe of weight "
                      f"specular_reflectance x mean Fresnel {f:.4f} and exponent {n:g} (alpha {alpha:g}) "
                      f"(first: {self.where(el)})", key=("bsdf", t))
            return kd, (spec_colour(1.0) * f, n)
        # conductor / roughconductor: a lobe only
        if "eta" in p or "k" in p:
            eta = np.asarray(self.colour(el, p, "eta", np.zeros(3), emitter=False, allow_texture=False), np.float64)
            k = np.asarray(self.colour(el, p, "k", np.ones(3), emitter=False, allow_texture=False), np.float64)
            f0 = conductor_f0(eta, k)
            what = "normal-incidence Fresnel of eta/k"
        else:
            preset = self.get_str(p, "material", "none")
            if preset not in CONDUCTOR_F0:
                self.warn(f"{self.where(el)}: conductor material '{preset}' is not in the preset table; using Al",
                          key=("conductor", preset))
                preset = "Al"
            f0 = np.array(CONDUCTOR_F0[preset])
            what = f"preset '{preset}'"
        self.warn(f"bsdf type '{t}' is approximated: a normalised Phong lobe (no diffuse part) of weight "
                  f"specular_reflectance x {what} and exponent {n:g} (alpha {alpha:g}) (first: {self.where(el)})",
                  key=("bsdf", t))
        return np.zeros(3), (spec_colour(1.0) * np.clip(f0, 0.0, 1.0), n)

    def material_index(self, b: _Bsdf, key) -> int:
        return self.builder.material(
            key, lambda: Material(name=b.name, reflectance=b.reflectance, texture=b.texture, twosided=b.twosided,
                                  kind=b.kind, specular=b.specular if b.specular is not None else np.zeros(3),
                                  exponent=b.exponent)
        )

    # ---- shapes --------------------------------------------------------------------
    def shape(self, el):
        t = self.attr(el, "type")
        sid = self.attr(el, "id")
        p = self.props(el)
        label = self.where(el)
        if t in ("instance", "shapegroup"):
            self.warn(f"{label}: shape type '{t}' (instancing) is not supported; skipped", key=("shape", t, sid))
            return
        m = self.get_transform(p, "to_world")
        face_normals = self.get_bool(p, "face_normals", False)
        flip = self.get_bool(p, "flip_normals", False)
        if t in ("obj", "ply"):
            fname = self.get_str(p, "filename", None)
            if fname is None:
                self.fail(el, "missing <string name=\"filename\">")
            fpath = resolve_file(self.folder, fname)
            if fpath is None:
                self.fail(el, f"mesh file '{fname}' not found (also tried '{fname}.gz')")
            label = f"{label} ({fname})"
            parts, _ = read_mesh_file(fpath, f"{self.label}: {label}", want_materials=False)
            part = _concat(parts)
            flip_tc = self.get_bool(p, "flip_tex_coords", True) if t == "obj" else False
            if part.uvs is not None and not flip_tc:
                part.uvs = np.stack([part.uvs[:, 0], 1.0 - part.uvs[:, 1]], axis=1)
        elif t == "serialized":
            fname = self.get_str(p, "filename", None)
            if fname is None:
                self.fail(el, "missing <string name=\"filename\">")
            fpath = resolve_file(self.folder, fname)
            if fpath is None:
                self.fail(el, f"mesh file '{fname}' not found")
            label = f"{label} ({fname})"
            part = read_serialized(fpath, self.get_int(p, "shape_index", 0), f"{self.label}: {label}")
        elif t == "rectangle":
            part = rectangle()
        elif t == "cube":
            part = cube()
        elif t == "disk":
            part = disk()
        elif t == "sphere":
            center = self.get_point(p, "center", np.zeros(3))
            radius = self.get_float(p, "radius", 1.0)
            if not radius > 0:
                self.fail(p["radius"], f"sphere radius must be positive, got {radius}")
            m = m @ translate(center) @ scale_m([radius])
            part = sphere()
        else:
            self.warn(f"{label}: shape type '{t}' is not supported; skipped", key=("shape", t, sid))
            return
        part = transform_part(part, m)
        if flip:
            part = flip_part(part)
        # bsdf
        nested = self._nested_bsdfs(el)
        if len(nested) > 1:
            self.warn(f"{label}: several bsdfs; the first is used")
        if nested:
            b = self.bsdf(nested[0])
            mat = self.material_index(b, id(nested[0]))
        else:
            mat = self.builder.material(
                "__default__", lambda: Material(name="default", reflectance=np.full(3, 0.5), twosided=False)
            )
        # emitters
        em = np.zeros(3)
        for c in el:
            if c.tag == "emitter":
                et = self.attr(c, "type")
                if et != "area":
                    self.warn(f"{self.where(c)} inside {label}: emitter type '{et}' is not simulated yet, ignored",
                              key=("emitter", et))
                    continue
                ep = self.props(c)
                em = np.asarray(self.colour(c, ep, "radiance", np.ones(3), emitter=True, allow_texture=False))
                if np.any(em < 0) or not np.all(np.isfinite(em)):
                    self.fail(c, f"radiance {em.tolist()} must be finite and non-negative")
                if not np.any(em > 0):
                    self.warn(f"{label}: area emitter with zero radiance emits nothing")
            elif c.tag == "medium":
                self.warn("participating media are not simulated; <medium> ignored", key=("medium",))
        for k in p:
            if k in ("interior", "exterior"):
                self.warn("participating media are not simulated; <medium> ignored", key=("medium",))
        self.builder.add(part, mat, em, label, flat=face_normals or t in ("rectangle", "cube", "disk"))

    # ---- emitters ----------------------------------------------------------------
    def emitter(self, el):
        t = self.attr(el, "type")
        p = self.props(el)
        if t == "point":
            pos = self.get_point(p, "position", None)
            if pos is None:
                pos = self.get_transform(p, "to_world")[:3, 3]
            inten = np.asarray(self.colour(el, p, "intensity", np.ones(3), emitter=True, allow_texture=False))
            if np.any(inten < 0) or not np.all(np.isfinite(inten)):
                self.fail(el, f"intensity {inten.tolist()} must be finite and non-negative")
            self.builder.add_point_light(pos, inten)
        elif t == "spot":
            self.spot(el, p)
        elif t == "directional":
            self.directional(el, p)
        elif t in ("constant", "envmap"):
            if self.builder.environment is not None:
                self.fail(el, "a second environment emitter (constant / envmap); a scene has at most one")
            self.builder.environment = self.constant(el, p) if t == "constant" else self.envmap(el, p)
        elif t == "area":
            self.warn(f"{self.where(el)}: an area emitter outside a shape has no geometry; ignored")
        else:
            self.warn(f"emitter type '{t}' is not simulated yet, ignored (first: {self.where(el)})", key=("emitter", t))

    def _emission(self, el, p, name):
        c = np.asarray(self.colour(el, p, name, np.ones(3), emitter=True, allow_texture=False), np.float64)
        if np.any(c < 0) or not np.all(np.isfinite(c)):
            self.fail(el, f"{name} {c.tolist()} must be finite and non-negative")
        return c

    def _frame(self, el, p):
        """to_world of a light, or the look-at frame of ``position`` / ``target`` (Mitsuba 0.5 style)."""
        m = self.get_transform(p, "to_world")
        pos, target = self.get_point(p, "position", None), self.get_point(p, "target", None)
        if pos is not None or target is not None:
            if "to_world" in p:
                self.fail(el, "give either 'to_world' or 'position' / 'target', not both")
            pos = np.zeros(3) if pos is None else pos
            target = pos + np.array([0.0, 0.0, 1.0]) if target is None else target
            d = target - pos
            if not np.linalg.norm(d) > 0:
                self.fail(el, "'target' equals 'position'")
            m = np.eye(4)
            m[:3, 2], m[:3, 3] = d / np.linalg.norm(d), pos
        return m

    def spot(self, el, p):
        m = self._frame(el, p)
        axis = m[:3, :3] @ np.array([0.0, 0.0, 1.0])
        if not np.linalg.norm(axis) > 0:
            self.fail(el, "to_world is singular (no spot axis)")
        cutoff = self.get_float(p, "cutoff_angle", 20.0)
        beam = self.get_float(p, "beam_width", cutoff * 0.75)
        if not (0 < cutoff <= 180):
            self.fail(p.get("cutoff_angle", el), f"cutoff_angle {cutoff} must lie in (0, 180] degrees")
        if not (0 <= beam):
            self.fail(p.get("beam_width", el), f"beam_width {beam} must be non-negative")
        if beam > cutoff:
            self.warn(f"{self.where(el)}: beam_width {beam} exceeds cutoff_angle {cutoff}; using {cutoff}")
            beam = cutoff
        if "texture" in p:
            self.warn(f"{self.where(el)}: a spot light's texture is not simulated; ignored", key=("spottex",))
        inten = self._emission(el, p, "intensity")
        self.builder.spot_lights.append(SpotLight(position=m[:3, 3], axis=axis, intensity=inten,
                                                  cutoff=math.radians(cutoff), beam=math.radians(beam)))

    def directional(self, el, p):
        if "direction" in p:
            if "to_world" in p:
                self.fail(el, "give either 'to_world' or 'direction', not both")
            d = self.vec3(p["direction"], "value", 0.0)
        else:
            d = self.get_transform(p, "to_world")[:3, :3] @ np.array([0.0, 0.0, 1.0])
        if not np.linalg.norm(d) > 0:
            self.fail(el, "direction is zero")
        e = self._emission(el, p, "irradiance")
        self.builder.directional_lights.append(DirectionalLight(direction=d, irradiance=e))

    def constant(self, el, p):
        return EnvironmentLight(radiance=self._emission(el, p, "radiance"))

    def envmap(self, el, p):
        fname = self.get_str(p, "filename", None)
        if fname is None:
            self.fail(el, "envmap without a 'filename'")
        fpath = resolve_file(self.folder, fname)
        if fpath is None:
            self.fail(el, f"envmap file '{fname}' not found")
        scale = self.get_float(p, "scale", 1.0)
        if not (scale >= 0) or not math.isfinite(scale):
            self.fail(p.get("scale", el), f"scale {scale} must be finite and non-negative")
        tex = load_texture(fpath, "bilinear", False, f"{self.label}: {self.where(el)}")
        if tex.image.shape[0] < 2 or tex.image.shape[1] < 2:
            self.fail(el, f"envmap '{fname}' is {tex.image.shape[1]}x{tex.image.shape[0]}; need at least 2x2")
        if np.any(tex.image < 0):
            self.fail(el, f"envmap '{fname}' has negative pixels")
        m = self.get_transform(p, "to_world")
        if not abs(np.linalg.det(m[:3, :3])) > 0:
            self.fail(el, "envmap to_world is singular")
        return EnvironmentLight(image=tex.image * np.float32(scale), to_world=m, filename=fpath)

    # ---- sensor ------------------------------------------------------------------
    def sensor(self, el) -> Camera:
        t = self.attr(el, "type")
        p = self.props(el)
        if t == "thinlens":
            self.warn(f"{self.where(el)}: thinlens camera treated as a pinhole (no depth of field)")
        elif t != "perspective":
            self.fail(el, f"sensor type '{t}' is not supported (perspective, thinlens)")
        width, height = 768, 576
        for c in el:
            if c.tag == "film":
                fp = self.props(c)
                width = self.get_int(fp, "width", width)
                height = self.get_int(fp, "height", height)
                if width < 1 or height < 1:
                    self.fail(c, f"film size {width}x{height} must be positive")
                for k in fp:
                    if k.startswith("crop_"):
                        self.warn(f"{self.where(c)}: film crop is not simulated; the full film is rendered",
                                  key=("crop",))
        if "fov" in p and "focal_length" in p:
            self.fail(el, "give either 'fov' or 'focal_length', not both")
        if "fov" in p:
            fov = self.get_float(p, "fov", 0.0)
            axis = self.get_str(p, "fov_axis", "x")
        else:
            fl = self.get_str(p, "focal_length", "50mm").strip()
            try:
                f_mm = float(fl[:-2] if fl.endswith("mm") else fl)
            except ValueError:
                self.fail(p.get("focal_length", el), f"focal_length {fl!r} is not like '50mm'")
            if not f_mm > 0:
                self.fail(p.get("focal_length", el), "focal_length must be positive")
            fov = math.degrees(2 * math.atan(math.sqrt(36 * 36 + 24 * 24) / (2 * f_mm)))
            axis = "diagonal"
        try:
            fov_x = fov_to_x(fov, axis, width, height)
        except ValueError as e:
            self.fail(p.get("fov_axis", el), str(e))
        if not (0 < fov_x < 180):
            self.fail(p.get("fov", el), f"field of view {fov} ({axis}) gives a horizontal fov of {fov_x:.4g} degrees, "
                      "outside (0, 180)")
        near = self.get_float(p, "near_clip", 1e-2)
        far = self.get_float(p, "far_clip", 1e4)
        if not (0 < near < far):
            self.fail(el, f"near_clip {near} / far_clip {far}: need 0 < near < far")
        m = self.get_transform(p, "to_world")
        lin = m[:3, :3]
        ln = np.linalg.norm(lin, axis=0)
        if not np.allclose(ln, 1.0, atol=1e-3) or not np.allclose(lin.T @ lin, np.diag(ln ** 2), atol=1e-3 * ln.max() ** 2):
            if not np.all(ln > 0):
                self.fail(el, "camera to_world is singular")
            self.warn(f"{self.where(el)}: camera to_world has a scale / shear; its columns were normalised "
                      "(Mitsuba 3 rejects scaled cameras)")
            m = m.copy()
            m[:3, :3] = lin / ln
        if not np.allclose(m[3], [0, 0, 0, 1]):
            self.fail(el, "camera to_world is projective")
        for k in ("principal_point_offset_x", "principal_point_offset_y"):
            if self.get_float(p, k, 0.0) != 0.0:
                self.warn(f"{self.where(el)}: {k} is not simulated; ignored")
        return Camera(to_world=m, fov_x=fov_x, width=width, height=height, near=near, far=far)

    # ---- integrator --------------------------------------------------------------
    def integrator(self, el) -> int:
        t = self.attr(el, "type")
        order = [el] + [c for c in el.iter("integrator") if c is not el]
        max_depth = None
        src = None
        for integ in order:
            ip = self.props(integ)
            if "max_depth" in ip:
                max_depth = self.get_int(ip, "max_depth", -1)
                src = integ
                break
        has_direct = any(self.attr(i, "type") == "direct" for i in order)
        if max_depth is None and has_direct and t not in PATH_LIKE:
            max_depth = 2
        if max_depth is None:
            max_depth = -1
        if max_depth < -1 or max_depth == 0:
            self.fail(src if src is not None else el, f"max_depth {max_depth}: use -1 (unbounded) or a positive depth")
        if t not in PATH_LIKE:
            if t == "direct":
                self.warn(f"{self.where(el)}: integrator 'direct' is simulated as max_depth=2 (direct light only)")
            else:
                what = "global illumination" if max_depth != 2 else "direct light only"
                self.warn(f"{self.where(el)}: integrator '{t}' is not simulated; rendering {what} with "
                          f"max_depth={max_depth}")
        return max_depth

    # ---- driver ------------------------------------------------------------------
    def parse(self):
        try:
            with open(self.path, "rb") as fh:
                data = fh.read()
        except OSError as e:
            raise SceneError(f"{self.label}: cannot read scene file '{self.path}': {e.strerror or e}") from None
        root = self._parse_xml(data)
        if root.tag != "scene":
            raise SceneError(f"{self.label}: the root element is <{root.tag}>, expected <scene>")
        # defaults, then parameters
        for c in root:
            if c.tag == "default":
                n, v = c.get("name"), c.get("value")
                if n is None or v is None:
                    self.fail(c, "<default> needs 'name' and 'value'")
                self.params[n] = v
        self.params.update(self.user_params)
        # ids
        for c in root.iter():
            if c.tag in ("bsdf", "texture", "shape", "emitter", "medium", "spectrum", "rgb"):
                cid = c.get("id")
                if cid is not None:
                    cid = self.sub(c, cid)
                    if cid in self.objects and c.tag in ("bsdf", "texture"):
                        self.fail(c, f"duplicate id '{cid}'")
                    self.objects.setdefault(cid, c)
        for c in root:
            if c.tag == "alias":
                a, b = self.attr(c, "id"), self.attr(c, "as")
                if a not in self.objects:
                    self.fail(c, f"alias of unknown id '{a}'")
                self.objects[b] = self.objects[a]

        camera = None
        max_depth = -1
        seen_integrator = False
        for c in root:
            tag = c.tag
            if tag in ("default", "alias", "bsdf", "texture", "spectrum", "rgb"):
                continue
            if tag == "include":
                self.warn(f"{self.where(c)}: <include> is not supported; the included file is skipped")
            elif tag == "integrator":
                if seen_integrator:
                    self.warn(f"{self.where(c)}: a second <integrator> is ignored")
                    continue
                seen_integrator = True
                max_depth = self.integrator(c)
            elif tag == "sensor":
                if camera is not None:
                    self.warn(f"{self.where(c)}: only the first <sensor> is used")
                    continue
                camera = self.sensor(c)
            elif tag == "shape":
                self.shape(c)
            elif tag == "emitter":
                self.emitter(c)
            elif tag in ("medium", "phase", "volume"):
                self.warn("participating media are not simulated; <medium> ignored", key=("medium",))
            else:
                self.warn(f"{self.where(c)}: unknown element <{tag}> ignored", key=("tag", tag))
        size = (768, 576)  # Mitsuba's default film, for the default camera
        return self.builder.build(
            camera, size, max_depth,
            name=os.path.splitext(self.label)[0] if self.label != "scene.xml" else os.path.basename(self.folder),
            path=os.path.abspath(self.path), params=self.params,
        )

    def _parse_xml(self, data: bytes) -> ET.Element:
        p = expat.ParserCreate()
        stack: list[ET.Element] = []
        root: list[ET.Element] = []

        def start(tag, attrs):
            e = ET.Element(tag, attrs)
            self.lines[id(e)] = p.CurrentLineNumber
            if stack:
                stack[-1].append(e)
            else:
                root.append(e)
            stack.append(e)

        def end(tag):
            stack.pop()

        p.StartElementHandler = start
        p.EndElementHandler = end
        try:
            p.Parse(data, True)
        except expat.ExpatError as e:
            raise SceneError(
                f"{self.label}: malformed XML at line {e.lineno}, column {e.offset + 1}: "
                f"{expat.ErrorString(e.code)}"
            ) from None
        if not root:
            raise SceneError(f"{self.label}: empty XML document")
        self._root = root[0]
        return root[0]


def _concat(parts: list[MeshPart]) -> MeshPart:
    if len(parts) == 1:
        return parts[0]
    offs = np.cumsum([0] + [len(q.positions) for q in parts])
    has_n = all(q.normals is not None for q in parts)
    has_uv = all(q.uvs is not None for q in parts)
    return MeshPart(
        positions=np.concatenate([q.positions for q in parts]),
        faces=np.concatenate([q.faces + o for q, o in zip(parts, offs[:-1])]),
        normals=np.concatenate([q.normals for q in parts]) if has_n else None,
        uvs=np.concatenate([q.uvs for q in parts]) if has_uv else None,
    )


def _param_str(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def load_mitsuba_xml(path: str, params: dict):
    """Parse a Mitsuba XML file into a :class:`~aic_cl.scene.types.Scene`."""
    return _Parser(path, params).parse()
