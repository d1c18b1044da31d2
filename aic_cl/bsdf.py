"""The BSDF models of the renderer's materials, as Mitsuba 3 defines them (host side, float64).

Every non-diffuse material becomes one row of a small per-scene *material table*
(:func:`material_table`, float32 ``(M, ROW)``) that the kernels read (``cl/bsdf.h``) and the
light tracer samples (:func:`sample_bsdf`).  A point (receiver or VPL) stores only

* ``base`` (3,): its diffuse BRDF part towards its *own* direction (receivers: the viewer,
  VPLs: the light's previous vertex), i.e. ``albedo_eff / pi`` with the coating's
  transmittance on that side already applied (:func:`diffuse_albedo`);
* ``spec`` (3,): the specular colour (``specular_reflectance``; VPLs: path flux x it);
* ``w`` (3,): that own direction; ``material``: its row of the table (-1: diffuse).

The BRDF towards the other direction ``v`` (unit, the same hemisphere test as Mitsuba's
``cos_theta_o > 0``) is then

    f(w, v) = base * T(cos_v) + spec * lobe(w, v)                (1/sr; no cosine)

* diffuse (row -1) and ``phong``: ``T = 1``; ``phong``'s lobe is the normalised Phong lobe
  ``(e + 2) / (2 pi) max(0, reflect(w, n) . v)^e``;
* ``plastic`` (smooth): ``albedo_eff = diff / (1 - fdr_int [x diff if nonlinear]) / eta^2
  x (1 - F(cos_w))`` and ``T(c) = 1 - F(c, eta)`` (Mitsuba's ``plastic``); its coat
  reflection is a delta lobe (``lobe = 0`` here; light paths follow it, see :mod:`aic_cl.vpl`);
* ``roughplastic``: the same with Mitsuba's tabulated external transmittance (64 entries in
  cos, linear interpolation) and internal reflectance in place of ``1 - F`` and ``fdr_int``,
  and the microfacet lobe with the dielectric Fresnel ``F(w.h, eta)``;
* ``roughconductor``: no diffuse part; the microfacet lobe with the conductor Fresnel of the
  complex ior ``eta + i k`` per RGB channel;
* ``conductor`` (smooth): no diffuse part and a delta lobe only;
* ``dielectric``, ``thindielectric``: delta reflection and refraction only (black in every
  evaluation; light paths follow them, :func:`sample_dielectric`).

The microfacet lobe is ``D(h) G1(w, h) G1(v, h) F / (4 cos_w cos_v)`` with
``h = normalize(w + v)``, Mitsuba's GGX or Beckmann ``D`` and its Smith ``G1`` (Beckmann's
rational approximation).  An anisotropic ``roughconductor`` (``alpha_u != alpha_v``; the row's
``ALPHA_V`` slot non-zero, ``PARAM`` holding alpha_u) evaluates Mitsuba's anisotropic ``D`` and
its ``G1`` of the projected roughness in the point's shading frame ``(s, t, n)``: ``s`` the
point's unit *tangent* (the mesh's dp/du made orthogonal to ``n``, as Mitsuba's
``SurfaceInteraction``), ``t = n x s``; the functions take it as ``tangent`` (None: every
row isotropic, the anisotropic ones at alpha_u).  Only ``s`` up to its sign matters (D and G1
are even in both tangent coordinates).  Isotropic rows keep ``ALPHA_V = 0``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ROW", "TRANSMITTANCE_RES", "LOBE_NONE", "LOBE_PHONG", "LOBE_GGX", "LOBE_BECKMANN", "material_table",
           "material_row", "fresnel_dielectric", "fresnel_conductor", "fresnel_diffuse_reflectance",
           "microfacet_d", "smith_g1", "rough_reflectance", "rough_transmittance", "coat_transmittance", "diffuse_albedo", "bsdf_eval",
           "lobe_eval", "sample_bsdf", "bsdf_pdf", "lobe_bound", "internal_reflectance", "delta_reflectance",
           "sample_dielectric", "glass_of", "needs_row", "ALPHA_V", "microfacet_d_aniso", "smith_g1_aniso",
           "is_anisotropic", "is_anisotropic_row", "lobe_max_aniso"]

#: floats per material table row (cl/bsdf.h: AIC_MAT_ROW)
ROW = 80
#: entries of roughplastic's external transmittance table (Mitsuba's MI_ROUGH_TRANSMITTANCE_RES)
TRANSMITTANCE_RES = 64
# row layout (cl/bsdf.h spells the same offsets)
LOBE, PARAM, FRESNEL, ETA, CETA, CK, COAT, FMAX, TMAX, FDR, DELTA, TABLE = 0, 1, 2, 3, 4, 7, 10, 11, 12, 13, 14, 16
#: alpha_v of an anisotropic microfacet row (PARAM then holds alpha_u); 0 for every other row
ALPHA_V = 15
LOBE_NONE, LOBE_PHONG, LOBE_GGX, LOBE_BECKMANN = 0, 1, 2, 3
FRESNEL_ONE, FRESNEL_DIELECTRIC, FRESNEL_CONDUCTOR = 0, 1, 2
COAT_NONE, COAT_SMOOTH, COAT_TABLE = 0, 1, 2
#: the delta lobe of a row: none, a dielectric coat (plastic), a conductor, glass, a thin glass sheet
DELTA_NONE, DELTA_COAT, DELTA_CONDUCTOR, DELTA_DIELECTRIC, DELTA_THIN = 0, 1, 2, 3, 4
#: dielectric rows keep their transmittance and reflectance colours where conductors keep eta and k
TRANS, REFL = CETA, CK
GLASS_KINDS = ("dielectric", "thindielectric")


def glass_of(m):
    """``(kind, eta, reflectance, transmittance)`` of a material's glass, or None: its own
    kind (``dielectric``, ``thindielectric``), or a delta BSDF of those kinds attached to
    it (an attribute ``delta_bsdf`` with ``kind``, ``eta``, ``reflectance``, ``transmittance``)."""
    if m.kind in GLASS_KINDS:
        return m.kind, m.eta, m.specular, m.transmittance
    d = getattr(m, "delta_bsdf", None)
    if d is not None and getattr(d, "kind", None) in GLASS_KINDS:
        return d.kind, float(d.eta), d.reflectance, d.transmittance
    return None


def needs_row(m) -> bool:
    """True when a material has a row of the material table (it is not plain diffuse)."""
    return m.kind != "diffuse" or glass_of(m) is not None


# {{{ Fresnel and microfacet terms (Mitsuba 3: include/mitsuba/render/fresnel.h, microfacet.h)

def fresnel_dielectric(cos_i, eta):
    """Unpolarised Fresnel reflectance of a dielectric interface of relative ior ``eta``
    (``cos_i`` < 0: from inside), Mitsuba's ``fresnel``; 1 under total internal reflection."""
    cos_i = np.asarray(cos_i, np.float64)
    eta = np.asarray(eta, np.float64)
    outside = cos_i >= 0
    eta_it = np.where(outside, eta, 1 / eta)
    eta_ti = 1 / eta_it
    ct2 = 1 - (1 - cos_i * cos_i) * eta_ti * eta_ti
    ci = np.abs(cos_i)
    ct = np.sqrt(np.maximum(ct2, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        a_s = (ci - eta_it * ct) / (ci + eta_it * ct)
        a_p = (ct - eta_it * ci) / (ct + eta_it * ci)
        r = 0.5 * (a_s * a_s + a_p * a_p)
    r = np.where(ci == 0, 1.0, r)
    r = np.where(eta == 1, 0.0, r)
    return np.where(ct2 <= 0, 1.0, r)


def fresnel_conductor(cos_i, eta, k):
    """Unpolarised Fresnel reflectance of a conductor of complex ior ``eta + i k`` (broadcast),
    Mitsuba's ``fresnel_conductor``."""
    c = np.asarray(cos_i, np.float64)
    eta, k = np.asarray(eta, np.float64), np.asarray(k, np.float64)
    c2 = c * c
    s2 = 1 - c2
    s4 = s2 * s2
    t1 = eta * eta - k * k - s2
    a2b2 = np.sqrt(np.maximum(t1 * t1 + 4 * k * k * eta * eta, 0.0))
    a = np.sqrt(np.maximum(0.5 * (a2b2 + t1), 0.0))
    term1, term2 = a2b2 + c2, 2 * c * a
    with np.errstate(invalid="ignore", divide="ignore"):
        rs = (term1 - term2) / (term1 + term2)
        term3, term4 = a2b2 * c2 + s4, term2 * s2
        rp = rs * (term3 - term4) / (term3 + term4)
    return np.nan_to_num(0.5 * (rs + rp), nan=1.0)


def fresnel_diffuse_reflectance(eta: float) -> float:
    """Mitsuba's fit of the diffuse (hemispherically averaged) Fresnel reflectance."""
    inv = 1.0 / eta
    if eta < 1:
        return 0.0636 * inv + eta * (eta * -1.4399 + 0.7099) + 0.6681
    c = (0.919317, -3.4793, 6.75335, -7.80989, 4.98554, -1.36881)
    return float(sum(ci * inv ** i for i, ci in enumerate(c)))


def microfacet_d(cos_h, alpha, beckmann):
    """Isotropic microfacet distribution D at the half-vector's cosine ``cos_h``."""
    c = np.asarray(cos_h, np.float64)
    a2 = np.asarray(alpha, np.float64) ** 2
    c2 = c * c
    s2 = np.maximum(1 - c2, 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        dbk = np.exp(-s2 / np.where(c2 > 0, c2, 1.0) / a2) / (np.pi * a2 * c2 * c2)
        t = s2 / a2 + c2
        dggx = 1 / (np.pi * a2 * t * t)
    d = np.where(beckmann, dbk, dggx)
    return np.where((c > 0) & (d * c > 1e-20) & np.isfinite(d), d, 0.0)


def smith_g1(cos_v, cos_vh, alpha, beckmann):
    """Smith's G1 of a direction with cosine ``cos_v`` to the normal and ``cos_vh`` to the
    microfacet normal (Mitsuba's, Beckmann by its rational approximation)."""
    c = np.asarray(cos_v, np.float64)
    a = np.asarray(alpha, np.float64)
    s2 = np.maximum(1 - c * c, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        tan2a2 = a * a * s2 / (c * c)
    return _smith_g1_of(tan2a2, s2 == 0, np.asarray(cos_vh) * c > 0, beckmann)


def _smith_g1_of(tan2a2, at_normal, same_side, beckmann) -> np.ndarray:
    """Smith's G1 of ``tan2a2`` = (alpha tan theta)^2 (GGX exact, Beckmann's rational
    approximation): 1 where ``at_normal``, 0 where not ``same_side`` or not finite."""
    with np.errstate(divide="ignore", invalid="ignore"):
        x = 1 / np.sqrt(tan2a2)
        gb = np.where(x >= 1.6, 1.0, (3.535 * x + 2.181 * x * x) / (1 + 2.276 * x + 2.577 * x * x))
        gg = 2 / (1 + np.sqrt(1 + tan2a2))
    g = np.where(beckmann, gb, gg)
    g = np.where(at_normal, 1.0, g)
    return np.where(same_side & np.isfinite(g), g, 0.0)


def _lobe_max(alpha: float, beckmann: bool) -> float:
    """An upper bound of D G1 G1 / (4 cos_w cos_v) over all direction pairs (F <= 1)."""
    a = float(alpha)
    if beckmann:
        dmax = 1 / (np.pi * a * a) if 2 * a * a <= 1 else 4 * math.exp(1 / (a * a) - 2) / np.pi
        gmax = 3.535 * math.sqrt(1 + 2.56 * a * a) / a  # G1 / cos
    else:
        t = min(1.0, 1 / (a * a))
        dmax = 1 / (np.pi * a * a * t * t)
        gmax = 2 / min(a, 1.0)
    return float(dmax * gmax * gmax / 4)


def rough_reflectance(mu, alpha, beckmann, eta, n=96, transmit=False):
    """Directional albedo of a rough dielectric interface's reflection at ``cos = mu``:
    the integral over visible normals of F(wi.m) G1(wo, m) (Mitsuba's ``eval_reflectance``),
    by Gauss-Legendre quadrature in the distribution's own variable (``u`` with
    tan^2 = alpha^2 u / (1 - u) for GGX, -alpha^2 log(1 - u) for Beckmann) and in phi."""
    mu = np.maximum(np.atleast_1d(np.asarray(mu, np.float64)), 1e-6)
    x, wts = np.polynomial.legendre.leggauss(n)
    u = 0.5 * (x + 1)
    wu = 0.5 * wts
    phi = np.pi * (x + 1)
    wp = np.pi * wts
    a2 = alpha * alpha
    tan2 = -a2 * np.log1p(-u) if beckmann else a2 * u / (1 - u)
    cm = 1 / np.sqrt(1 + tan2)
    sm = np.sqrt(np.maximum(1 - cm * cm, 0))
    m = np.stack([sm[:, None] * np.cos(phi)[None], sm[:, None] * np.sin(phi)[None],
                  np.broadcast_to(cm[:, None], (n, n))], axis=-1)  # (u, phi, 3)
    wq = wu[:, None] * wp[None] / (2 * np.pi)  # the measure D cos_m d(omega) is du dphi / (2 pi)
    out = np.empty(mu.shape)
    for i, c in enumerate(mu):
        wi = np.array([math.sqrt(max(1 - c * c, 0)), 0.0, c])
        wim = m @ wi
        f = fresnel_dielectric(wim, eta)
        if transmit:
            # refraction into the layer through m (Mitsuba's refract, eta_ti = 1 / eta from outside)
            eta_ti = 1 / eta
            ct2 = 1 - (1 - wim * wim) * eta_ti * eta_ti
            ct = -np.sqrt(np.maximum(ct2, 0))
            wo = m * (wim * eta_ti + ct)[..., None] - wi * eta_ti
            keep, weight = wo[..., 2] * c < 0, 1 - f
        else:
            wo = 2 * wim[..., None] * m - wi
            keep, weight = wo[..., 2] > 0, f
        g = smith_g1(c, wim, alpha, beckmann) * smith_g1(wo[..., 2], np.einsum("...k,...k->...", wo, m), alpha,
                                                          beckmann)
        val = np.where(keep & (wim > 0), weight * g * wim / (c * m[..., 2]), 0.0)
        out[i] = float((val * wq).sum())
    return out


def rough_transmittance(mu, alpha, beckmann, eta, n=96):
    """Directional transmittance into a rough dielectric interface at ``cos = mu``: the
    integral over visible normals of (1 - F(wi.m)) G1(wt, m), wt the refracted direction
    (Mitsuba's ``eval_transmittance``); quadrature as :func:`rough_reflectance`."""
    return rough_reflectance(mu, alpha, beckmann, eta, n, transmit=True)

def sample_dielectric(rng, table, mat, ns, wi, front):
    """Light paths at glass (rows ``mat`` (k,) of kind dielectric / thin): reflect with the
    probability of the Fresnel reflectance (weight the row's reflectance colour), else
    refract by Snell's law (thin sheets: pass straight through) with weight the row's
    transmittance colour.  The
    flux a path carries is not scaled by eta^2 (that factor belongs to radiance).
    ``front`` (k,): the path arrives from the exterior (relative ior eta) or not (1 / eta);
    ``ns`` is oriented to the arrival side.  Returns directions (k, 3), weights (k, 3) and
    which paths passed through (k,)."""
    table = np.asarray(table, np.float64)
    idx = np.maximum(mat, 0)
    thin = table[idx, DELTA] == DELTA_THIN
    eta = np.where(front | thin, table[idx, ETA], 1 / table[idx, ETA])
    cos_i = np.clip(np.einsum("ij,ij->i", wi, ns), 0, 1)
    r = fresnel_dielectric(cos_i, eta)
    r = np.where(thin, np.where(r < 1, 2 * r / (1 + r), 1.0), r)  # a sheet's inter-reflections, as Mitsuba
    through = rng.random(len(mat)) >= r
    mirror = 2 * cos_i[:, None] * ns - wi
    eta_ti = 1 / eta
    ct = np.sqrt(np.maximum(1 - (1 - cos_i * cos_i) * eta_ti * eta_ti, 0))
    refr = -wi * eta_ti[:, None] + (cos_i * eta_ti - ct)[:, None] * ns
    passed = np.where(thin[:, None], -wi, refr)
    d = np.where(through[:, None], passed, mirror)
    thr = np.where(through[:, None], table[idx, TRANS:TRANS + 3], table[idx, REFL:REFL + 3])
    return d, thr, through


def delta_reflectance(table, mat, cos_i) -> np.ndarray:
    """The delta reflection's reflectance (k, 3) at ``cos_i`` (k,) of rows ``mat`` (k,):
    the dielectric Fresnel of a plastic coat, the conductor Fresnel, 0 for other rows
    (without the specular colour)."""
    table = np.asarray(table, np.float64)
    idx = np.maximum(mat, 0)
    kind = np.where(mat >= 0, table[idx, DELTA], DELTA_NONE)
    c = np.clip(cos_i, 0, 1)
    fd = fresnel_dielectric(c, np.where(kind == DELTA_COAT, table[idx, ETA], 1.5))[:, None]
    fc = fresnel_conductor(c[:, None], table[idx, CETA:CETA + 3], table[idx, CK:CK + 3])
    return np.where((kind == DELTA_COAT)[:, None], fd, np.where((kind == DELTA_CONDUCTOR)[:, None], fc, 0.0))


def material_row(m) -> np.ndarray:
    """The table row (ROW,) float64 of a :class:`aic_cl.scene.types.Material` (see the module docstring)."""
    row = np.zeros(ROW)
    row[TMAX] = 1.0
    glass = glass_of(m)
    if glass is not None:
        kind, eta, refl, trans = glass
        row[DELTA] = DELTA_DIELECTRIC if kind == "dielectric" else DELTA_THIN
        row[ETA], row[TRANS:TRANS + 3], row[REFL:REFL + 3] = eta, trans, refl
        return row
    kind = m.kind
    if kind == "phong":
        row[LOBE], row[PARAM] = LOBE_PHONG, m.exponent
        row[FMAX] = (m.exponent + 2) / (2 * np.pi)
        return row
    beck = m.distribution == "beckmann"
    if kind.startswith("rough"):
        row[LOBE], row[PARAM] = (LOBE_BECKMANN if beck else LOBE_GGX), m.alpha
        row[FMAX] = _lobe_max(m.alpha, beck)
        if getattr(m, "alpha_v", None) is not None:
            row[ALPHA_V] = m.alpha_v
            row[FMAX] = lobe_max_aniso(m.alpha, m.alpha_v, beck)
    if kind.endswith("plastic"):
        row[FRESNEL], row[ETA] = FRESNEL_DIELECTRIC, m.eta
        row[FDR] = internal_reflectance(m)
        if kind == "plastic":
            row[COAT], row[DELTA] = COAT_SMOOTH, DELTA_COAT
            row[TMAX] = 1 - float(fresnel_dielectric(1.0, m.eta))
        else:
            row[COAT] = COAT_TABLE
            mu = np.maximum(1e-6, np.linspace(0, 1, TRANSMITTANCE_RES))
            t = rough_transmittance(mu, m.alpha, beck, m.eta)
            row[TABLE:TABLE + TRANSMITTANCE_RES] = t
            row[TMAX] = float(t.max())
    elif kind.endswith("conductor"):
        row[FRESNEL] = FRESNEL_CONDUCTOR
        if kind == "conductor":
            row[DELTA] = DELTA_CONDUCTOR
        row[CETA:CETA + 3], row[CK:CK + 3] = m.cond_eta, m.cond_k
    return row


def material_table(materials) -> tuple[np.ndarray, np.ndarray]:
    """``(table, index)``: the table (M, ROW) float32 of the non-diffuse ``materials`` (at
    least one row, zeros when none) and each material's row (-1 for diffuse ones), int32."""
    rows, index = [], []
    for m in materials:
        if not needs_row(m):
            index.append(-1)
        else:
            index.append(len(rows))
            rows.append(material_row(m))
    table = np.stack(rows) if rows else np.zeros((1, ROW))
    return table.astype(np.float32), np.array(index, np.int32)


def internal_reflectance(m) -> float:
    """The coating's internal reflectance: ``fdr_int`` (plastic) or the mean of the rough
    reflectance from inside over the transmittance grid (roughplastic), as Mitsuba."""
    if m.kind == "plastic":
        return fresnel_diffuse_reflectance(1 / m.eta)
    mu = np.maximum(1e-6, np.linspace(0, 1, TRANSMITTANCE_RES))
    return float(np.mean(rough_reflectance(mu, m.alpha, m.distribution == "beckmann", 1 / m.eta) * mu) * 2)


def coat_transmittance(row, cos) -> np.ndarray:
    """T(cos) of a table row (1 for uncoated rows), float64, any shape of ``cos``; 0 below."""
    c = np.asarray(cos, np.float64)
    coat = int(row[COAT])
    if coat == COAT_NONE:
        return np.ones_like(c)
    if coat == COAT_SMOOTH:
        return np.where(c > 0, 1 - fresnel_dielectric(np.maximum(c, 0), row[ETA]), 0.0)
    x = np.clip(c, 0, 1) * (TRANSMITTANCE_RES - 1)
    i = np.minimum(x.astype(np.int64), TRANSMITTANCE_RES - 2)
    w1 = x - i
    tab = np.asarray(row[TABLE:TABLE + TRANSMITTANCE_RES], np.float64)
    return np.where(c > 0, (1 - w1) * tab[i] + w1 * tab[i + 1], 0.0)


def diffuse_albedo(m, albedo, cos_own, table_row=None) -> np.ndarray:
    """The effective diffuse albedo ``pi x base`` (n, 3) of material ``m`` at points of
    (textured) ``albedo`` (n, 3) whose own direction has cosine ``cos_own`` (n,): the albedo
    itself (diffuse, phong), scaled by the coating (plastic, roughplastic), zero (conductors)."""
    albedo = np.asarray(albedo, np.float64)
    if m.kind in ("diffuse", "phong"):
        return albedo
    if m.kind.endswith("conductor") or m.kind.endswith("dielectric"):
        return np.zeros_like(albedo)
    row = material_row(m) if table_row is None else np.asarray(table_row, np.float64)
    fdr = row[FDR]
    d = albedo / (1 - (albedo * fdr if m.nonlinear else fdr))
    return d / (m.eta * m.eta) * coat_transmittance(row, cos_own)[:, None]


def lobe_eval(table, mat, n, w, v, tangent=None) -> np.ndarray:
    """The specular lobe (..., 3) of rows ``mat`` (...,) at unit normals ``n``, own directions
    ``w`` and other directions ``v`` (..., 3), without the specular colour; ``tangent`` (..., 3):
    the points' shading-frame ``s`` for anisotropic rows (module docstring)."""
    table = np.asarray(table, np.float64)
    mat = np.asarray(mat)
    idx = np.maximum(mat, 0)
    lobe = np.where(mat >= 0, table[idx, LOBE], LOBE_NONE)
    par = table[idx, PARAM]
    cw = np.einsum("...k,...k->...", w, n)
    cv = np.einsum("...k,...k->...", v, n)
    r = 2 * cw[..., None] * n - w
    cr = np.maximum(np.einsum("...k,...k->...", r, v), 0.0)
    phong = (par + 2) / (2 * np.pi) * np.power(cr, np.where(lobe == LOBE_PHONG, par, 0.0))
    h = w + v
    hl = np.linalg.norm(h, axis=-1, keepdims=True)
    h = h / np.where(hl > 0, hl, 1.0)
    ch = np.einsum("...k,...k->...", h, n)
    wh = np.einsum("...k,...k->...", w, h)
    vh = np.einsum("...k,...k->...", v, h)
    beck = lobe == LOBE_BECKMANN
    alpha = np.where(lobe >= LOBE_GGX, par, 1.0)
    d = microfacet_d(ch, alpha, beck)
    g = smith_g1(cw, wh, alpha, beck) * smith_g1(cv, vh, alpha, beck)
    if tangent is not None:
        d, g = _anisotropic_terms(table, mat, n, tangent, h, w, v, d, g)
    ok = (cw > 0) & (cv > 0) & (hl[..., 0] > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        micro = np.where(ok, d * g / (4 * np.where(ok, cw * cv, 1.0)), 0.0)
    fres = table[idx, FRESNEL]
    fd = fresnel_dielectric(wh, np.where(fres == FRESNEL_DIELECTRIC, table[idx, ETA], 1.5))[..., None]
    fc = fresnel_conductor(wh[..., None], table[idx, CETA:CETA + 3], table[idx, CK:CK + 3])
    f = np.where((fres == FRESNEL_DIELECTRIC)[..., None], fd,
                 np.where((fres == FRESNEL_CONDUCTOR)[..., None], fc, 1.0))
    out = np.where((lobe == LOBE_PHONG)[..., None], phong[..., None],
                   np.where((lobe >= LOBE_GGX)[..., None], micro[..., None] * f, 0.0))
    return np.broadcast_to(out, np.broadcast_shapes(out.shape, cw.shape + (3,)))


def _transmittance(table, mat, cos):
    table = np.asarray(table, np.float64)
    mat = np.asarray(mat)
    out = np.ones(np.broadcast_shapes(mat.shape, np.shape(cos)))
    cos = np.broadcast_to(cos, out.shape)
    matb = np.broadcast_to(mat, out.shape)
    for r in np.unique(mat[mat >= 0]):
        sel = matb == r
        out[sel] = coat_transmittance(table[r], cos[sel])
    return out


def bsdf_eval(table, mat, n, w, v, base, spec, tangent=None) -> np.ndarray:
    """f(w, v) (..., 3) = base T(cos_v) + spec lobe(w, v), the module docstring's model
    (``tangent``: as :func:`lobe_eval`)."""
    cv = np.einsum("...k,...k->...", v, n)
    t = _transmittance(table, mat, cv)
    return np.asarray(base, np.float64) * t[..., None] + np.asarray(spec, np.float64) * lobe_eval(table, mat, n, w, v,
                                                                                                   tangent)


def lobe_bound(table, mat) -> np.ndarray:
    """(FMAX, TMAX) of rows ``mat``: bounds of the lobe and of T over all directions ((0, 1) for -1)."""
    table = np.asarray(table, np.float64)
    mat = np.asarray(mat)
    row = table[np.maximum(mat, 0)]
    return np.where(mat >= 0, row[..., FMAX], 0.0), np.where(mat >= 0, row[..., TMAX], 1.0)


# {{{ sampling (light paths)

def _frame(axis):
    s = np.where(axis[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (s + axis[:, 2])
    b = axis[:, 0] * axis[:, 1] * a
    t = np.stack([1 + s * axis[:, 0] ** 2 * a, s * b, -s * axis[:, 0]], axis=1)
    bt = np.stack([b, s + axis[:, 1] ** 2 * a, -axis[:, 1]], axis=1)
    return t, bt


def _to_world(local, normal):
    t, bt = _frame(normal)
    return local[:, :1] * t + local[:, 1:2] * bt + local[:, 2:3] * normal


def _spec_prob(table, mat, cos_w, base, spec):
    """Probability of sampling the specular lobe: Mitsuba's roughplastic choice
    ``(1 - t_i) s / ((1 - t_i) s + t_i (1 - s))`` with s the specular sampling weight
    ``Y(spec) / (Y(base) + Y(spec))``; 1 for conductors, ``Y(spec) / (Y(base) + Y(spec))`` for Phong."""
    lum = np.array([0.2126, 0.7152, 0.0722])
    table = np.asarray(table, np.float64)
    row = table[np.maximum(mat, 0)]
    yd, ys = np.asarray(base) @ lum, np.asarray(spec) @ lum
    tot = yd + ys
    s = np.where(tot > 0, ys / np.where(tot > 0, tot, 1), 0.0)
    coated = row[:, COAT] != COAT_NONE
    t_i = _transmittance(table, mat, cos_w)
    a, b = (1 - t_i) * s, t_i * (1 - s)
    ps = np.where(coated, np.where(a + b > 0, a / np.where(a + b > 0, a + b, 1), 0.0), s)
    return np.where((mat >= 0) & (row[:, LOBE] != LOBE_NONE), ps, 0.0)


def bsdf_pdf(table, mat, n, w, v, base, spec, tangent=None) -> np.ndarray:
    """Solid-angle pdf (n,) of :func:`sample_bsdf`'s direction ``v`` (``tangent``: as :func:`lobe_eval`)."""
    table = np.asarray(table, np.float64)
    row = table[np.maximum(mat, 0)]
    lobe = np.where(mat >= 0, row[:, LOBE], LOBE_NONE)
    par = row[:, PARAM]
    cw = np.einsum("ij,ij->i", w, n)
    cv = np.einsum("ij,ij->i", v, n)
    ps = _spec_prob(table, mat, cw, base, spec)
    pdf_d = np.maximum(cv, 0) / np.pi
    r = 2 * cw[:, None] * n - w
    cr = np.maximum(np.einsum("ij,ij->i", r, v), 0.0)
    e = np.where(lobe == LOBE_PHONG, par, 0.0)
    pdf_phong = (e + 1) / (2 * np.pi) * np.power(cr, e)
    h = w + v
    hl = np.linalg.norm(h, axis=1, keepdims=True)
    h = h / np.where(hl > 0, hl, 1.0)
    ch = np.einsum("ij,ij->i", h, n)
    vh = np.einsum("ij,ij->i", v, h)
    alpha = np.where(lobe >= LOBE_GGX, par, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        dm = microfacet_d(ch, alpha, lobe == LOBE_BECKMANN)
        if tangent is not None:
            dm, _ = _anisotropic_terms(table, mat, n, tangent, h, w, v, dm, None)
        pdf_m = np.where((vh > 0) & (ch > 0), dm * ch / (4 * np.where(vh > 0, vh, 1)), 0.0)
    pdf_s = np.where(lobe == LOBE_PHONG, pdf_phong, np.where(lobe >= LOBE_GGX, pdf_m, 0.0))
    return np.where(cv > 0, (1 - ps) * pdf_d + ps * pdf_s, 0.0)


def sample_bsdf(rng, table, mat, n, w, base, spec, tangent=None):
    """Directions (k, 3) by one-sample MIS over the diffuse part (cosine about ``n``) and the
    lobe (Phong about the mirror direction, or microfacet normals drawn from D cos_h and
    reflected), the lobe chosen with :func:`_spec_prob`; and the weights f cos / pdf (k, 3)
    with pdf the mixture's (:func:`bsdf_pdf`).  Directions below the surface weigh 0.
    Anisotropic rows (with ``tangent``, as :func:`lobe_eval`) draw their normals from their
    anisotropic D cos_h (:func:`_sample_normals_aniso`)."""
    k = len(n)
    table = np.asarray(table, np.float64)
    row = table[np.maximum(mat, 0)]
    lobe = np.where(mat >= 0, row[:, LOBE], LOBE_NONE)
    par = row[:, PARAM]
    cw = np.einsum("ij,ij->i", w, n)
    ps = _spec_prob(table, mat, cw, base, spec)
    use_s = rng.random(k) < ps
    u1, u2 = rng.random(k), rng.random(k)
    # diffuse: cosine
    rr, phi = np.sqrt(u1), 2 * np.pi * u2
    dloc = np.stack([rr * np.cos(phi), rr * np.sin(phi), np.sqrt(np.maximum(0.0, 1 - u1))], axis=1)
    # Phong: about the mirror direction
    e = np.where(lobe == LOBE_PHONG, par, 0.0)
    ca = np.power(u1, 1.0 / (e + 1.0))
    sa = np.sqrt(np.maximum(0.0, 1 - ca * ca))
    ploc = np.stack([sa * np.cos(phi), sa * np.sin(phi), ca], axis=1)
    mirror = 2 * cw[:, None] * n - w
    # microfacet: D(m) cos_m
    a2 = np.where(lobe >= LOBE_GGX, par, 1.0) ** 2
    with np.errstate(divide="ignore"):
        tan2 = np.where(lobe == LOBE_BECKMANN, -a2 * np.log1p(-u1), a2 * u1 / np.maximum(1 - u1, 1e-300))
    cm = 1 / np.sqrt(1 + tan2)
    sm = np.sqrt(np.maximum(0.0, 1 - cm * cm))
    m = _to_world(np.stack([sm * np.cos(phi), sm * np.sin(phi), cm], axis=1), n)
    if tangent is not None:
        m = _sample_normals_aniso(table, mat, n, tangent, u1, u2, m)
    mref = 2 * np.einsum("ij,ij->i", w, m)[:, None] * m - w
    d_d = _to_world(dloc, n)
    d_p = _to_world(ploc, mirror / np.maximum(np.linalg.norm(mirror, axis=1, keepdims=True), 1e-300))
    d_s = np.where((lobe == LOBE_PHONG)[:, None], d_p, mref)
    d = np.where(use_s[:, None], d_s, d_d)
    pdf = bsdf_pdf(table, mat, n, w, d, base, spec, tangent)
    f = bsdf_eval(table, mat, n, w, d, base, spec, tangent)
    cos = np.einsum("ij,ij->i", d, n)
    ok = (cos > 0) & (pdf > 0)
    thr = np.where(ok[:, None], f * (np.where(ok, cos, 0.0) / np.where(ok, pdf, 1.0))[:, None], 0.0)
    return d, thr

# }}}


# {{{ anisotropic microfacet lobes (Mitsuba 3: include/mitsuba/render/microfacet.h)

def microfacet_d_aniso(m, alpha_u, alpha_v, beckmann):
    """Anisotropic D at microfacet normals ``m`` (..., 3) in the shading frame (s, t, n):
    Beckmann ``exp(-((x / au)^2 + (y / av)^2) / z^2) / (pi au av z^4)``, GGX
    ``1 / (pi au av ((x / au)^2 + (y / av)^2 + z^2)^2)``; 0 where ``D cos`` <= 1e-20."""
    m = np.asarray(m, np.float64)
    x, y, z = m[..., 0], m[..., 1], m[..., 2]
    au, av = np.asarray(alpha_u, np.float64), np.asarray(alpha_v, np.float64)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        e = (x / au) ** 2 + (y / av) ** 2
        z2 = z * z
        dbk = np.exp(-e / z2) / (np.pi * au * av * z2 * z2)
        dggx = 1 / (np.pi * au * av * (e + z2) ** 2)
    d = np.where(beckmann, dbk, dggx)
    return np.where((z > 0) & (d * z > 1e-20) & np.isfinite(d), d, 0.0)


def smith_g1_aniso(v, cos_vm, alpha_u, alpha_v, beckmann):
    """Smith's G1 of directions ``v`` (..., 3) in the shading frame with the projected
    roughness: ``tan^2 alpha^2 = ((au x)^2 + (av y)^2) / z^2``, then the isotropic forms
    (Beckmann's rational approximation); 1 at the normal, 0 where ``cos_vm`` (v . m) and z
    differ in sign."""
    v = np.asarray(v, np.float64)
    z = v[..., 2]
    xy = (np.asarray(alpha_u) * v[..., 0]) ** 2 + (np.asarray(alpha_v) * v[..., 1]) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        tan2a2 = xy / (z * z)
    return _smith_g1_of(tan2a2, xy == 0, np.asarray(cos_vm) * z > 0, beckmann)


def is_anisotropic(table) -> bool:
    """True when the material table has an anisotropic microfacet row (feature ``anisotropic``)."""
    table = np.asarray(table)
    return bool(np.any((table[:, LOBE] >= LOBE_GGX) & (table[:, ALPHA_V] > 0)))


def is_anisotropic_row(table, mat) -> np.ndarray:
    """(...) bool: rows ``mat`` (-1: diffuse) are anisotropic microfacet rows."""
    table = np.asarray(table)
    mat = np.asarray(mat)
    row = table[np.maximum(mat, 0)]
    return (mat >= 0) & (row[..., LOBE] >= LOBE_GGX) & (row[..., ALPHA_V] > 0)


def _d_max(a: float, beckmann: bool) -> float:
    """The largest isotropic D of roughness ``a`` (as :func:`_lobe_max`)."""
    if beckmann:
        return 1 / (np.pi * a * a) if 2 * a * a <= 1 else 4 * math.exp(1 / (a * a) - 2) / np.pi
    t = min(1.0, 1 / (a * a))
    return 1 / (np.pi * a * a * t * t)


def _g1_over_cos_max(a: float, beckmann: bool) -> float:
    """A bound of the isotropic G1 / cos of roughness ``a`` (as :func:`_lobe_max`)."""
    return 3.535 * math.sqrt(1 + 2.56 * a * a) / a if beckmann else 2 / min(a, 1.0)


def lobe_max_aniso(alpha_u: float, alpha_v: float, beckmann: bool) -> float:
    """An upper bound of D G1 G1 / (4 cos_w cos_v) of an anisotropic lobe over all direction
    pairs (F <= 1): with ``a1 = max``, ``a0 = min`` of the roughnesses, ``D <= a1^2 / (au av)
    D_iso(a1)`` (both exponents / denominators are bounded by the isotropic ones of a1) and
    G1 decreases with the projected roughness, which is at least a0, so ``G1 / cos <=
    (G1 / cos)_iso(a0)``; the isotropic bound when they are equal."""
    a0, a1 = min(alpha_u, alpha_v), max(alpha_u, alpha_v)
    g = _g1_over_cos_max(a0, beckmann)
    return float(a1 * a1 / (alpha_u * alpha_v) * _d_max(a1, beckmann) * g * g / 4)


def _shading_frame(n, tangent):
    """``(s, t)`` of unit normals ``n`` and tangents (made orthogonal to ``n`` again, float64)."""
    n = np.asarray(n, np.float64)
    s = np.asarray(tangent, np.float64)
    s = s - n * np.einsum("...k,...k->...", n, s)[..., None]
    ls = np.linalg.norm(s, axis=-1, keepdims=True)
    s = s / np.where(ls > 0, ls, 1.0)
    return s, np.cross(n, s)


def _local(a, s, t, n):
    return np.stack([np.einsum("...k,...k->...", a, s), np.einsum("...k,...k->...", a, t),
                     np.einsum("...k,...k->...", a, n)], axis=-1)


def _anisotropic_terms(table, mat, n, tangent, h, w, v, d, g):
    """D (and G1(w) G1(v) unless ``g`` is None) with the anisotropic ones where a row is
    anisotropic, the isotropic ``d``, ``g`` elsewhere."""
    table = np.asarray(table, np.float64)
    mat = np.asarray(mat)
    row = table[np.maximum(mat, 0)]
    an = (mat >= 0) & (row[..., LOBE] >= LOBE_GGX) & (row[..., ALPHA_V] > 0)
    if not np.any(an):
        return d, g
    au, av = row[..., PARAM], np.where(an, row[..., ALPHA_V], 1.0)
    beck = row[..., LOBE] == LOBE_BECKMANN
    s, t = _shading_frame(np.broadcast_to(n, np.broadcast_shapes(np.shape(n), np.shape(h))), tangent)
    nn = np.broadcast_to(n, s.shape)
    da = microfacet_d_aniso(_local(h, s, t, nn), au, av, beck)
    d = np.where(an, da, d)
    if g is not None:
        wh = np.einsum("...k,...k->...", w, h)
        vh = np.einsum("...k,...k->...", v, h)
        ga = smith_g1_aniso(_local(w, s, t, nn), wh, au, av, beck) * smith_g1_aniso(_local(v, s, t, nn), vh, au,
                                                                                     av, beck)
        g = np.where(an, ga, g)
    return d, g


def _sample_normals_aniso(table, mat, n, tangent, u1, u2, m):
    """Microfacet normals (k, 3) drawn from anisotropic rows' D cos_m (Mitsuba's non-visible
    sampling: ``phi = atan(av / au tan(pi + 2 pi u2)) + pi floor(2 u2 + 1/2)``, ``1 / alpha^2
    = cos^2 phi / au^2 + sin^2 phi / av^2``, then tan^2 theta as isotropic); ``m`` elsewhere."""
    table = np.asarray(table, np.float64)
    row = table[np.maximum(mat, 0)]
    an = (mat >= 0) & (row[:, LOBE] >= LOBE_GGX) & (row[:, ALPHA_V] > 0)
    if not an.any():
        return m
    au, av = row[:, PARAM], np.where(an, row[:, ALPHA_V], 1.0)
    phi = np.arctan(av / au * np.tan(np.pi + 2 * np.pi * u2)) + np.pi * np.floor(2 * u2 + 0.5)
    cp, sp = np.cos(phi), np.sin(phi)
    a2 = 1 / ((cp / au) ** 2 + (sp / av) ** 2)
    with np.errstate(divide="ignore"):
        tan2 = np.where(row[:, LOBE] == LOBE_BECKMANN, -a2 * np.log1p(-u1), a2 * u1 / np.maximum(1 - u1, 1e-300))
    cm = 1 / np.sqrt(1 + tan2)
    sm = np.sqrt(np.maximum(0.0, 1 - cm * cm))
    s, t = _shading_frame(n, tangent)
    ma = (sm * cp)[:, None] * s + (sm * sp)[:, None] * t + cm[:, None] * np.asarray(n, np.float64)
    return np.where(an[:, None], ma, m)

# }}}
