"""BSDF plugins mapped to the renderer's materials (:class:`aic_cl.scene.types.Material`).

``diffuse``, ``phong``, ``plastic``, ``roughplastic``, ``conductor`` and ``roughconductor``
keep Mitsuba 3's parameters (the models in :mod:`aic_cl.bsdf`); smooth dielectrics,
conductors and plastic's coating also get a delta BSDF that the camera chain follows
(``_delta``); ``mask``, ``bumpmap`` and ``normalmap`` attach their operation to their nested
bsdf (``_wrapper``); ``twosided`` and the other wrappers (``coating``, ``blendbsdf``, ...)
use their nested bsdf; the rest are diffuse or opaque black, with a warning per type (table
in :mod:`aic_cl.scene.mitsuba`).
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

__all__ = ["bsdf", "nested_bsdfs", "material_index", "CONDUCTOR_PRESETS", "IOR_NAMES"]

PLASTIC_LIKE = {"ward", "roughdiffuse", "modifiedphong", "irawan"}
GLOSSY = {"phong"}
#: plugins evaluated as Mitsuba 3 defines them (aic_cl.bsdf)
MITSUBA_MODELS = {"plastic", "roughplastic", "conductor", "roughconductor"}
#: roughplastic / roughconductor at most this rough are simulated as plastic / conductor
NEAR_MIRROR_ALPHA = 0.01
#: Mitsuba 3's named indices of refraction (include/mitsuba/render/ior.h)
IOR_NAMES = {"vacuum": 1.0, "helium": 1.000036, "hydrogen": 1.000132, "air": 1.000277, "carbon dioxide": 1.00045,
             "water": 1.3330, "acetone": 1.36, "ethanol": 1.361, "carbon tetrachloride": 1.461, "glycerol": 1.4729,
             "benzene": 1.501, "silicone oil": 1.52045, "bromine": 1.661, "water ice": 1.31, "fused quartz": 1.458,
             "pyrex": 1.470, "acrylic glass": 1.49, "polypropylene": 1.49, "bk7": 1.5046, "sodium chloride": 1.544,
             "amber": 1.55, "pet": 1.5750, "diamond": 2.419}
#: complex ior (eta, k) in linear RGB of Mitsuba 3's conductor presets, as its scalar_rgb
#: variant reports them (``mi.traverse(bsdf)['eta.value']``, ``['k.value']``; "none": a perfect mirror)
CONDUCTOR_PRESETS = {
    "none": ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)),
    "Ag": ((0.155276, 0.116728, 0.138388), (4.828354, 3.122222, 2.146901)),
    "Al": ((1.657501, 0.880405, 0.521244), (9.223811, 6.269502, 4.837004)),
    "Au": ((0.143036, 0.375307, 1.442045), (3.982997, 2.385556, 1.603359)),
    "Cu": ((0.201005, 0.923750, 1.102215), (3.913262, 2.453045, 2.142090)),
    "Cr": ((4.369668, 2.916505, 1.654905), (5.206547, 4.231306, 3.754699)),
    "Hg": ((2.398939, 1.440028, 0.909570), (6.327587, 4.371925, 3.421764)),
    "W": ((4.370817, 3.300246, 2.998407), (3.500641, 2.604874, 2.273233)),
    "Li": ((0.265791, 0.195618, 0.220949), (3.540155, 2.311123, 1.668607)),
    "K": ((0.064043, 0.046410, 0.038185), (2.104200, 1.348940, 0.913126)),
    "Be": ((4.185012, 3.185029, 2.784061), (3.835466, 3.010122, 2.868994)),
    "Ir": ((3.086300, 2.082191, 1.617915), (5.592153, 4.067088, 3.267312)),
    "a-C": ((2.944046, 2.227136, 1.968162), (0.887465, 0.799299, 0.815290)),
    "Cu2O": ((3.551773, 2.949870, 2.751875), (0.114207, 0.193897, 0.606134)),
    "CuO": ((3.247541, 2.447805, 2.210220), (0.521090, 0.570031, 0.722179)),
    "d-C": ((2.708720, 2.318826, 2.228898), (0.0, 0.0, 0.0)),
    "HgTe": ((4.779040, 3.231196, 2.659901), (1.631613, 1.580810, 1.729287)),
    "Ta": ((2.062721, 2.392939, 2.627929), (2.408360, 1.741486, 1.947028)),
    "TiN": ((1.648450, 1.150516, 1.379823), (3.368328, 1.943498, 1.102068)),
    "TiC": ((3.700528, 2.837422, 2.582287), (3.265635, 2.351589, 2.172791)),
    "VN": ((2.865602, 2.119189, 1.940091), (3.032243, 2.056116, 1.616306)),
    "Mo": ((4.483974, 3.525131, 2.776310), (4.111437, 3.420827, 3.150607)),
    "Na_palik": ((0.060269, 0.056141, 0.061988), (3.179273, 2.112490, 1.579041)),
    "Nb": ((3.420074, 2.790093, 2.395629), (3.441395, 2.737666, 2.579746)),
    "Rh": ((2.585793, 1.860216, 1.554263), (6.782260, 4.702987, 3.976073)),
    "Se": ((4.058311, 2.842935, 2.820853), (0.754050, 0.638444, 0.521808)),
    "SnTe": ((4.524250, 1.981645, 1.281591), (0.0, 0.0, 0.0)),
}
BLACK_LIKE = {"dielectric", "roughdielectric", "thindielectric", "null",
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
    specular: np.ndarray | None = None  # (3,) for kind "phong" and the Mitsuba models
    exponent: float = 0.0
    params: dict = dataclasses.field(default_factory=dict)  # Material keywords of the Mitsuba models
    # surface operations (aic_cl/scene/surface_ops.py; _wrapper, _delta below)
    mask: Opacity | None = None
    normals: NormalPerturbation | None = None
    delta_bsdf: DeltaBsdf | None = None

    def with_(self, **kw) -> "_Bsdf":
        return dataclasses.replace(self, **kw)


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
    elif t in MITSUBA_MODELS:
        return _mitsuba_model(ps, el, t, p, name)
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
        tex, refl = _clamped_texture(ps, el, refl)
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


def _clamped_texture(ps: Parser, el, tex: Texture) -> tuple[Texture, np.ndarray]:
    """A reflectance texture with its values clamped to [0, 1] (with a warning where any were
    outside: energy conservation), and its mean colour (3,) float64."""
    img = tex.image
    if img.size and (img.min() < 0 or img.max() > 1):
        ps.warn(f"{ps.where(el)}: texture values outside [0, 1] clamped (energy conservation)")
        tex = Texture(np.clip(img, 0, 1).astype(np.float32), tex.filename, tex.filter)
    return tex, tex.image.reshape(-1, 3).mean(axis=0).astype(np.float64)


def _glossy(ps: Parser, el, t, p):
    """(diffuse reflectance or Texture, (specular (3,), exponent)) of ``phong``: diffuse +
    normalised Phong lobe."""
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
    raise AssertionError(f"_glossy: {t}")  # pragma: no cover (GLOSSY is phong alone)


def material_index(ps: Parser, b: _Bsdf, key) -> int:
    return ps.builder.material(
        key, lambda: Material(name=b.name, reflectance=b.reflectance, texture=b.texture, twosided=b.twosided,
                              kind=b.kind, specular=b.specular if b.specular is not None else np.zeros(3),
                              exponent=b.exponent, mask=b.mask, normals=b.normals, delta_bsdf=b.delta_bsdf,
                              **b.params)
    )


# {{{ plastic, roughplastic, conductor, roughconductor: Mitsuba 3's models (aic_cl.bsdf)

def _ior(ps: Parser, el, p, name, default: str) -> float:
    """An index of refraction given as a number or one of Mitsuba's names."""
    node = p.get(name)
    if node is None:
        return IOR_NAMES[default]
    s = ps.value_of(node).strip()
    if s.lower() in IOR_NAMES:
        return IOR_NAMES[s.lower()]
    try:
        v = float(s)
    except ValueError:
        ps.fail(node, f"{name} {s!r} is neither a number nor a known ior name ({', '.join(sorted(IOR_NAMES))})")
    if not (v > 0):
        ps.fail(node, f"{name} must be positive, got {v}")
    return v


def _roughness(ps: Parser, el, p, anisotropic: bool = False) -> dict:
    """``distribution`` and ``alpha``; ``alpha_u`` / ``alpha_v``: with ``anisotropic`` (roughconductor)
    ``alpha`` = alpha_u and ``alpha_v`` where they differ, else their geometric mean, with a warning."""
    dist = ps.get_str(p, "distribution", "beckmann").strip().lower()
    if dist not in ("beckmann", "ggx"):
        ps.fail(p["distribution"], f"microfacet distribution {dist!r} is not simulated (beckmann, ggx)")
    if "alpha_u" in p or "alpha_v" in p:
        au, av = ps.get_float(p, "alpha_u", 0.1), ps.get_float(p, "alpha_v", 0.1)
        if not (au > 0 and av > 0):
            ps.fail(el, f"roughness alpha_u {au}, alpha_v {av} must be positive")
        if anisotropic and au != av:
            if not (np.isfinite(au) and np.isfinite(av)):
                ps.fail(el, f"roughness alpha_u {au}, alpha_v {av} must be finite")
            return {"distribution": dist, "alpha": float(au), "alpha_v": float(av)}
        alpha = float(np.sqrt(au * av))
        if au != av:
            ps.warn(f"{ps.where(el)}: anisotropic roughness alpha_u {au:g}, alpha_v {av:g} is simulated as "
                    f"isotropic alpha {alpha:g}", key=("aniso",))
    else:
        alpha = ps.get_float(p, "alpha", 0.1)
    if not (alpha > 0 and np.isfinite(alpha)):
        ps.fail(p.get("alpha", el), f"roughness alpha must be positive, got {alpha}")
    return {"distribution": dist, "alpha": float(alpha)}


def _specular_colour(ps: Parser, el, p) -> np.ndarray:
    ks = colour(ps, el, p, "specular_reflectance", np.ones(3), emitter=False, allow_texture=True)
    if isinstance(ks, Texture):
        mean = ks.image.reshape(-1, 3).mean(axis=0).astype(np.float64)
        ps.warn(f"{ps.where(el)}: textured specular_reflectance is not simulated; using its mean "
                f"{np.round(mean, 4).tolist()}", key=("spectex",))
        ks = mean
    return np.clip(np.asarray(ks, np.float64), 0.0, None)


def _mitsuba_model(ps: Parser, el, t, p, name) -> _Bsdf:
    """A plastic / conductor plugin with its Mitsuba 3 parameters (defaults as Mitsuba's).
    A rough one of ``alpha`` at most :data:`NEAR_MIRROR_ALPHA` is simulated as the smooth
    plugin (its lobe followed as a mirror by the camera chain), with a warning."""
    params = _roughness(ps, el, p, anisotropic=t == "roughconductor") if t.startswith("rough") else {}
    if params and max(params["alpha"], params.get("alpha_v", 0.0)) <= NEAR_MIRROR_ALPHA:
        ps.warn(f"{ps.where(el)}: {t} alpha {max(params['alpha'], params.get('alpha_v', 0.0)):g} (at most {NEAR_MIRROR_ALPHA:g}) is simulated as "
                f"{t[5:]}: camera rays follow its reflection as a mirror (point VPLs cannot carry a lobe this "
                f"narrow: an area light's reflection in it would be a scatter of spikes)", key=("nearmirror", t))
        t, params = t[5:], {}
    ks = _specular_colour(ps, el, p)
    tex = None
    if t.endswith("plastic"):
        eta = _ior(ps, el, p, "int_ior", "polypropylene") / _ior(ps, el, p, "ext_ior", "air")
        if eta == 1:
            ps.fail(el, "int_ior and ext_ior must differ")
        params.update(eta=float(eta), nonlinear=bool(ps.get_bool(p, "nonlinear", False)))
        refl = colour(ps, el, p, "diffuse_reflectance", np.full(3, 0.5), emitter=False, allow_texture=True)
        if isinstance(refl, Texture):
            tex, refl = _clamped_texture(ps, el, refl)
        refl = np.clip(np.asarray(refl, np.float64), 0.0, 1.0)
    else:
        if "eta" in p or "k" in p:
            if "material" in p:
                ps.fail(el, "give either a conductor 'material' preset or 'eta' and 'k', not both")
            ceta = np.asarray(colour(ps, el, p, "eta", np.zeros(3), emitter=False, allow_texture=False), np.float64)
            ck = np.asarray(colour(ps, el, p, "k", np.ones(3), emitter=False, allow_texture=False), np.float64)
        else:
            preset = ps.get_str(p, "material", "none")
            if preset not in CONDUCTOR_PRESETS:
                ps.warn(f"{ps.where(el)}: conductor material '{preset}' is not among Mitsuba 3's presets "
                        f"simulated here; using Al", key=("conductor", preset))
                preset = "Al"
            ceta, ck = (np.array(v) for v in CONDUCTOR_PRESETS[preset])
        params.update(cond_eta=ceta, cond_k=ck)
        refl = np.zeros(3)
    delta = None
    if t in ("plastic", "conductor"):  # smooth: the camera chain and light paths follow the mirror lobe
        delta = _delta(ps, el, t, p, params)
        ps.warn(f"bsdf type '{t}': its mirror reflection (a delta lobe) is followed by camera rays and light "
                f"paths, but light reaching other surfaces by way of it (caustics) is missing "
                f"(first: {ps.where(el)})", key=("bsdf", t))
    return _Bsdf(refl, tex, False, name, kind=t, specular=ks, params=params, delta_bsdf=delta)


# }}}


# {{{ wrappers and delta BSDFs (masks, bump and normal maps, the camera chain's surfaces)

def _delta(ps: Parser, el, t: str, p, params: dict | None = None) -> DeltaBsdf:
    """The :class:`DeltaBsdf` of a smooth ``dielectric``, ``thindielectric``, ``conductor`` or
    ``plastic`` (its coating); ``params``: the conductor's ``cond_eta`` / ``cond_k`` as
    :func:`_mitsuba_model` read them."""
    def factor(key):
        c = colour(ps, el, p, key, np.ones(3), emitter=False, allow_texture=True)
        if isinstance(c, Texture):
            mean = c.image.reshape(-1, 3).mean(axis=0).astype(np.float64)
            ps.warn(f"{ps.where(el)}: textured {key} is not simulated; using its mean {np.round(mean, 4).tolist()}",
                    key=("deltatex", key))
            c = mean
        return np.clip(np.asarray(c, np.float64), 0.0, None)

    if t == "conductor":
        eta, k = np.asarray(params["cond_eta"], np.float64), np.asarray(params["cond_k"], np.float64)
        ext = _ior(ps, el, p, "ext_eta", "vacuum")
        return DeltaBsdf("conductor", reflectance=factor("specular_reflectance"), eta_c=eta / ext, k=k / ext)
    if t == "plastic":  # the smooth coating's delta reflection (its base is the material's diffuse part)
        eta = _ior(ps, el, p, "int_ior", "polypropylene") / _ior(ps, el, p, "ext_ior", "air")
        return DeltaBsdf("coat", eta=eta, reflectance=factor("specular_reflectance"))
    eta = _ior(ps, el, p, "int_ior", "bk7") / _ior(ps, el, p, "ext_ior", "air")
    ps.warn(f"bsdf type '{t}' is approximated: camera rays and light paths follow it (Fresnel-weighted "
            f"reflection and {'refraction' if t == 'dielectric' else 'transmission'}), but it blocks shadow "
            f"rays, so light through it onto the surfaces seen (caustics) is missing "
            f"(first: {ps.where(el)})", key=("bsdf", t))
    return DeltaBsdf(t, eta=eta, reflectance=factor("specular_reflectance"),
                     transmittance=factor("specular_transmittance"))


def _float_texture(ps: Parser, el, name: str):
    """The texture (or constant) named ``name`` of ``el``, else its nested texture whatever its
    name (Mitsuba 3's ``bumpmap`` takes its one texture child by type, not by name): the
    unnamed one first, else the only one."""
    p = ps.props(el)
    if name in p:
        return colour(ps, el, p, name, None, emitter=False, allow_texture=True)
    textures = [c for c in el if c.tag == "texture"]
    unnamed = [c for c in textures if c.get("name") is None]
    pick = unnamed[:1] or (textures if len(textures) == 1 else [])
    if pick:
        return colour_el(ps, el, pick[0], emitter=False, allow_texture=True)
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
