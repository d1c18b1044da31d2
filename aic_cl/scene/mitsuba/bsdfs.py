"""BSDF plugins mapped to the renderer's materials: diffuse, or diffuse + a normalised Phong lobe.

``twosided`` and the other wrappers (``coating``, ``blendbsdf``, ...) use their nested bsdf;
``mask``, ``bumpmap`` and ``normalmap`` attach their operation to it, and smooth
dielectrics and conductors a delta BSDF (``_wrapper``, ``_delta``); the glossy types become
a Phong lobe (table in :mod:`aic_cl.scene.mitsuba`); the rest are diffuse or opaque black,
with a warning per type.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..surface_ops import DeltaBsdf, NormalPerturbation, Opacity
from ..types import MAX_PHONG_EXPONENT, Material, Texture
from .textures import colour, colour_el

if TYPE_CHECKING:
    from .parser import Parser

__all__ = ["bsdf", "nested_bsdfs", "material_index", "alpha_to_exponent", "fresnel_dielectric", "mean_fresnel",
           "conductor_f0"]

PLASTIC_LIKE = {"ward", "roughdiffuse", "modifiedphong", "irawan"}
GLOSSY = {"phong", "plastic", "roughplastic", "conductor", "roughconductor"}
#: normal-incidence reflectance (linear RGB) of Mitsuba's conductor presets, approximated
#: by Real-Time Rendering (4th ed.) table 9.2 values; presets not listed warn and use Al
CONDUCTOR_F0 = {"none": (1.0, 1.0, 1.0), "Au": (1.0, 0.71, 0.29), "Ag": (0.95, 0.93, 0.88),
                "Al": (0.91, 0.92, 0.92), "Cu": (0.95, 0.64, 0.54), "Cr": (0.55, 0.56, 0.55),
                "Fe": (0.56, 0.57, 0.58), "Ti": (0.54, 0.50, 0.45), "Ni": (0.66, 0.61, 0.53)}
BLACK_LIKE = {"conductor", "roughconductor", "dielectric", "roughdielectric", "thindielectric", "null",
              "polarizer", "retarder", "measured", "hair", "pplastic"}
#: wrappers simulated as Mitsuba defines them (_wrapper); the other WRAPPERS use their nested bsdf
SIMULATED_WRAPPERS = {"mask", "bumpmap", "normalmap"}
#: smooth delta BSDFs the camera chain follows (_delta)
DELTA_TYPES = {"dielectric", "thindielectric", "conductor", "plastic"}
WRAPPERS = {"mask", "bumpmap", "normalmap", "coating", "roughcoating", "bump", "blendbsdf", "mixturebsdf"}


@dataclass
class _Bsdf:
    reflectance: np.ndarray  # (3,)
    texture: Texture | None
    twosided: bool
    name: str
    kind: str = "diffuse"
    specular: np.ndarray | None = None  # (3,) for kind "phong"
    exponent: float = 0.0
    # surface operations (aic_cl/scene/surface_ops.py; _wrapper, _delta below)
    mask: Opacity | None = None
    normals: NormalPerturbation | None = None
    delta_bsdf: DeltaBsdf | None = None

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


def bsdf(ps: Parser, el) -> _Bsdf:
    k = id(el)
    if k in ps.bsdf_cache:
        return ps.bsdf_cache[k]
    if k in ps.bsdf_in_progress:
        ps.fail(el, "bsdf references itself")
    ps.bsdf_in_progress.add(k)
    try:
        res = _bsdf(ps, el)
    finally:
        ps.bsdf_in_progress.discard(k)
    ps.bsdf_cache[k] = res
    return res


def nested_bsdfs(ps: Parser, el):
    out = []
    for c in el:
        if c.tag == "bsdf":
            out.append(c)
        elif c.tag == "ref":
            tgt = ps.resolve_ref(c)
            if tgt.tag == "bsdf":
                out.append(tgt)
    return out


def _bsdf(ps: Parser, el) -> _Bsdf:
    t = ps.attr(el, "type")
    bid = ps.attr(el, "id")
    name = bid or f"{t}@line{ps.lines.get(id(el), 0)}"
    p = ps.props(el)
    if t is None:
        ps.fail(el, "missing attribute 'type'")
    if t == "twosided":
        nested = nested_bsdfs(ps, el)
        if not nested:
            ps.fail(el, "twosided without a nested bsdf")
        if len(nested) > 1:
            ps.warn(f"{ps.where(el)}: a different back-side bsdf is not simulated; both sides use the first",
                    key=("twosided2",))
        inner = bsdf(ps, nested[0])
        return inner.with_(twosided=True, name=bid or inner.name)
    if t in SIMULATED_WRAPPERS:
        return _wrapper(ps, el, t, p, bid, name)
    if t in WRAPPERS:
        nested = nested_bsdfs(ps, el)
        ps.warn(f"bsdf type '{t}' is not simulated; its nested bsdf is used as it is "
                f"(first: {ps.where(el)})", key=("bsdf", t))
        if not nested:
            return _Bsdf(np.full(3, 0.5), None, False, name)
        inner = bsdf(ps, nested[0])
        return inner.with_(name=bid or inner.name)
    glossy = None
    if t == "diffuse":
        refl = colour(ps, el, p, "reflectance", np.full(3, 0.5), emitter=False, allow_texture=True)
    elif t in GLOSSY:
        refl, glossy = _glossy(ps, el, t, p)
    elif t in PLASTIC_LIKE or t == "principled" or t == "principledthin":
        key = "base_color" if t.startswith("principled") else "diffuse_reflectance"
        if t == "roughdiffuse":
            key = "reflectance"
        refl = colour(ps, el, p, key, np.full(3, 0.5), emitter=False, allow_texture=True)
        ps.warn(f"bsdf type '{t}' is not simulated; treated as diffuse with its {key} (default 0.5), "
                f"specular part dropped (first: {ps.where(el)})", key=("bsdf", t))
    elif t in ("dielectric", "thindielectric"):
        refl = np.zeros(3)  # light paths end there and shadow rays are blocked, as Mitsuba's NEE
    elif t in BLACK_LIKE:
        refl = np.zeros(3)
        ps.warn(f"bsdf type '{t}' is not simulated; treated as opaque black (light reaching it is absorbed, "
                f"it casts shadows) (first: {ps.where(el)})", key=("bsdf", t))
    else:
        refl = np.full(3, 0.5)
        ps.warn(f"unknown bsdf type '{t}'; treated as diffuse 0.5 (first: {ps.where(el)})", key=("bsdf", t))
    # smooth dielectrics and conductors: the camera chain follows them (aic_cl/specular.py)
    delta = _delta(ps, el, t, p) if t in DELTA_TYPES else None
    tex = None
    if isinstance(refl, Texture):
        tex = refl
        img = tex.image
        if img.size and (img.min() < 0 or img.max() > 1):
            ps.warn(f"{ps.where(el)}: texture values outside [0, 1] clamped (energy conservation)")
            tex = Texture(np.clip(img, 0, 1).astype(np.float32), tex.filename, tex.filter)
        refl = tex.image.reshape(-1, 3).mean(axis=0).astype(np.float64)
    else:
        refl = np.asarray(refl, np.float64)
        if np.any(refl < 0) or np.any(refl > 1):
            c = np.clip(refl, 0, 1)
            ps.warn(f"{ps.where(el)}: reflectance {np.round(refl, 4).tolist()} outside [0, 1] clamped to "
                    f"{np.round(c, 4).tolist()} (energy conservation)")
            refl = c
    if glossy is None:
        return _Bsdf(refl, tex, False, name, delta_bsdf=delta)
    ks, n = glossy
    kd_max = np.asarray(refl, np.float64)
    if np.any(kd_max + ks > 1.0 + 1e-6):
        scaled = np.minimum(ks, np.maximum(1.0 - kd_max, 0.0))
        ps.warn(f"{ps.where(el)}: diffuse {np.round(kd_max, 4).tolist()} + specular "
                f"{np.round(ks, 4).tolist()} exceeds 1; specular scaled to {np.round(scaled, 4).tolist()} "
                "(energy conservation)")
        ks = scaled
    return _Bsdf(refl, tex, False, name, kind="phong", specular=ks, exponent=n, delta_bsdf=delta)


def _glossy(ps: Parser, el, t, p):
    """(diffuse reflectance or Texture, (specular (3,), exponent)) of a bsdf mapped to the
    diffuse + normalised Phong model (table in the module docstring)."""
    def spec_colour(default):
        ks = colour(ps, el, p, "specular_reflectance", np.full(3, default), emitter=False, allow_texture=True)
        if isinstance(ks, Texture):
            mean = ks.image.reshape(-1, 3).mean(axis=0).astype(np.float64)
            ps.warn(f"{ps.where(el)}: textured specular_reflectance is not simulated; using its mean "
                    f"{np.round(mean, 4).tolist()}", key=("spectex",))
            ks = mean
        return np.clip(np.asarray(ks, np.float64), 0.0, 1.0)

    if t == "phong":
        kd = colour(ps, el, p, "diffuse_reflectance", np.full(3, 0.5), emitter=False, allow_texture=True)
        ks = spec_colour(0.2)
        n = ps.get_float(p, "exponent", 30.0)
        if not (n >= 0):
            ps.fail(p["exponent"], f"Phong exponent must be non-negative, got {n}")
        if n > MAX_PHONG_EXPONENT:
            ps.warn(f"{ps.where(el)}: Phong exponent {n:g} clamped to {MAX_PHONG_EXPONENT:g}",
                    key=("phongmax",))
            n = MAX_PHONG_EXPONENT
        return kd, (ks, float(n))
    rough = t.startswith("rough")
    alpha = ps.get_float(p, "alpha", 0.1) if rough else 0.01
    if not (alpha > 0):
        ps.fail(p.get("alpha", el), f"roughness alpha must be positive, got {alpha}")
    n = alpha_to_exponent(alpha)
    if t.endswith("plastic"):
        kd = colour(ps, el, p, "diffuse_reflectance", np.full(3, 0.5), emitter=False, allow_texture=True)
        eta = ps.get_float(p, "int_ior", 1.49) / ps.get_float(p, "ext_ior", 1.000277)
        if not (eta > 0):
            ps.fail(el, f"int_ior / ext_ior must be positive, got {eta}")
        f = mean_fresnel(eta)
        ps.warn(f"bsdf type '{t}' is approximated: diffuse_reflectance + a normalised Phong lobe of weight "
                f"specular_reflectance x mean Fresnel {f:.4f} and exponent {n:g} (alpha {alpha:g}) "
                f"(first: {ps.where(el)})", key=("bsdf", t))
        return kd, (spec_colour(1.0) * f, n)
    # conductor / roughconductor: a lobe only
    if "eta" in p or "k" in p:
        eta = np.asarray(colour(ps, el, p, "eta", np.zeros(3), emitter=False, allow_texture=False), np.float64)
        k = np.asarray(colour(ps, el, p, "k", np.ones(3), emitter=False, allow_texture=False), np.float64)
        f0 = conductor_f0(eta, k)
        what = "normal-incidence Fresnel of eta/k"
    else:
        preset = ps.get_str(p, "material", "none")
        if preset not in CONDUCTOR_F0:
            ps.warn(f"{ps.where(el)}: conductor material '{preset}' is not in the preset table; using Al",
                    key=("conductor", preset))
            preset = "Al"
        f0 = np.array(CONDUCTOR_F0[preset])
        what = f"preset '{preset}'"
    ps.warn(f"bsdf type '{t}' is approximated: a normalised Phong lobe (no diffuse part) of weight "
            f"specular_reflectance x {what} and exponent {n:g} (alpha {alpha:g}) (first: {ps.where(el)})",
            key=("bsdf", t))
    return np.zeros(3), (spec_colour(1.0) * np.clip(f0, 0.0, 1.0), n)


def material_index(ps: Parser, b: _Bsdf, key) -> int:
    return ps.builder.material(
        key, lambda: Material(name=b.name, reflectance=b.reflectance, texture=b.texture, twosided=b.twosided,
                              kind=b.kind, specular=b.specular if b.specular is not None else np.zeros(3),
                              exponent=b.exponent, mask=b.mask, normals=b.normals, delta_bsdf=b.delta_bsdf)
    )


# {{{ wrappers and delta BSDFs (masks, bump and normal maps, the camera chain's surfaces)

#: Mitsuba's named indices of refraction (``int_ior`` / ``ext_ior`` given by name)
IOR_PRESETS = {"vacuum": 1.0, "helium": 1.000036, "hydrogen": 1.000132, "air": 1.000277,
               "carbon dioxide": 1.00045, "water": 1.3330, "acetone": 1.36, "ethanol": 1.361,
               "carbon tetrachloride": 1.461, "glycerol": 1.4729, "benzene": 1.501, "silicone oil": 1.52045,
               "bromine": 1.661, "water ice": 1.31, "fused quartz": 1.458, "pyrex": 1.470,
               "acrylic glass": 1.49, "polypropylene": 1.49, "bk7": 1.5046, "sodium chloride": 1.544,
               "amber": 1.55, "pet": 1.5750, "diamond": 2.419}
#: complex index (eta, k) in linear RGB of Mitsuba's conductor presets that real scenes use
#: (the RGB values of Mitsuba 0.5's spectral tables); other presets take an equivalent
#: dielectric index from CONDUCTOR_F0
CONDUCTOR_ETA_K = {"none": ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)),
                   "Ag": ((0.155265, 0.116723, 0.138342), (4.82835, 3.12225, 2.14696)),
                   "Al": ((1.65746, 0.880369, 0.521229), (9.22387, 6.26952, 4.837)),
                   "Au": ((0.143119, 0.374957, 1.44248), (3.98316, 2.38572, 1.60322)),
                   "Cu": ((0.200438, 0.924033, 1.10221), (3.91295, 2.45285, 2.14219))}


def _ior(ps: Parser, el, p, name: str, default: float) -> float:
    """An index of refraction given as a number or by Mitsuba's preset name."""
    q = p.get(name)
    if q is None:
        return default
    raw = ps.value_of(q).strip()
    if raw.lower() in IOR_PRESETS:
        return IOR_PRESETS[raw.lower()]
    try:
        float(raw)
    except ValueError:
        ps.fail(q, f"{name} {raw!r} is neither a number nor one of Mitsuba's named indices "
                   f"({', '.join(sorted(IOR_PRESETS))})")
    v = ps.get_float(p, name, default)
    if not (v > 0):
        ps.fail(q, f"{name} must be positive, got {v}")
    return v


def _delta(ps: Parser, el, t: str, p) -> DeltaBsdf:
    """The :class:`DeltaBsdf` of a smooth ``dielectric``, ``thindielectric``, ``conductor`` or
    ``plastic`` (its coating)."""
    def factor(key):
        c = colour(ps, el, p, key, np.ones(3), emitter=False, allow_texture=True)
        if isinstance(c, Texture):
            mean = c.image.reshape(-1, 3).mean(axis=0).astype(np.float64)
            ps.warn(f"{ps.where(el)}: textured {key} is not simulated; using its mean {np.round(mean, 4).tolist()}",
                    key=("deltatex", key))
            c = mean
        return np.clip(np.asarray(c, np.float64), 0.0, None)

    if t == "conductor":
        if "eta" in p or "k" in p:
            eta = np.asarray(colour(ps, el, p, "eta", np.zeros(3), emitter=False, allow_texture=False), np.float64)
            k = np.asarray(colour(ps, el, p, "k", np.ones(3), emitter=False, allow_texture=False), np.float64)
        else:
            preset = ps.get_str(p, "material", "none")
            if preset in CONDUCTOR_ETA_K:
                eta, k = (np.array(x, np.float64) for x in CONDUCTOR_ETA_K[preset])
            else:  # a real index with the preset's normal-incidence reflectance
                r = np.sqrt(np.clip(np.array(CONDUCTOR_F0.get(preset, CONDUCTOR_F0["Al"])), 0.0, 0.999))
                eta, k = (1 + r) / (1 - r), np.zeros(3)
        ext = _ior(ps, el, p, "ext_eta", 1.0)
        return DeltaBsdf("conductor", reflectance=factor("specular_reflectance"), eta_c=eta / ext, k=k / ext)
    if t == "plastic":  # the smooth coating's delta reflection (its base is the material's diffuse part)
        eta = _ior(ps, el, p, "int_ior", 1.49) / _ior(ps, el, p, "ext_ior", 1.000277)
        return DeltaBsdf("coat", eta=eta, reflectance=factor("specular_reflectance"))
    eta = _ior(ps, el, p, "int_ior", 1.5046) / _ior(ps, el, p, "ext_ior", 1.000277)
    ps.warn(f"bsdf type '{t}' is approximated: camera rays follow it (Fresnel-weighted reflection and "
            f"{'refraction' if t == 'dielectric' else 'transmission'}); light paths end at it and it blocks "
            f"shadow rays, so light through it onto other surfaces (caustics) is missing "
            f"(first: {ps.where(el)})", key=("bsdf", t))
    return DeltaBsdf(t, eta=eta, reflectance=factor("specular_reflectance"),
                     transmittance=factor("specular_transmittance"))


def _float_texture(ps: Parser, el, name: str):
    """The texture (or constant) named ``name`` of ``el``, or its only unnamed nested texture."""
    p = ps.props(el)
    if name in p:
        return colour(ps, el, p, name, None, emitter=False, allow_texture=True)
    for c in el:
        if c.tag == "texture" and c.get("name") is None:
            return colour_el(ps, el, c, emitter=False, allow_texture=True)
    return None


def _wrapper(ps: Parser, el, t: str, p, bid, name) -> _Bsdf:
    """``mask`` (opacity), ``bumpmap`` (a height field) and ``normalmap`` (tangent-space
    normals) around their nested bsdf: the surface operation is attached to its material."""
    nested = nested_bsdfs(ps, el)
    if not nested:
        ps.fail(el, f"{t} without a nested bsdf")
    inner = bsdf(ps, nested[0])
    if t == "mask":
        op = _float_texture(ps, el, "opacity")
        if op is None:
            op = np.full(3, 0.5)  # Mitsuba's default opacity
        if isinstance(op, Texture):
            return inner.with_(mask=Opacity(texture=op), name=bid or inner.name)
        value = float(np.clip(np.dot(np.asarray(op, np.float64), [0.2126, 0.7152, 0.0722]), 0.0, 1.0))
        return inner.with_(mask=None if value >= 1.0 else Opacity(value), name=bid or inner.name)
    tex = _float_texture(ps, el, "normalmap" if t == "normalmap" else "map")
    if not isinstance(tex, Texture):
        ps.warn(f"{ps.where(el)}: {t} without a bitmap texture changes nothing; ignored", key=("bump", t))
        return inner.with_(name=bid or inner.name)
    scale = ps.get_float(p, "scale", 1.0) if t == "bumpmap" else 1.0
    return inner.with_(normals=NormalPerturbation(t, tex, scale), name=bid or inner.name)

# }}}
