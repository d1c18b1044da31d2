"""Mitsuba 3's BSDFs (aic_cl/bsdf.py, cl/bsdf.h): the models against Mitsuba's own eval, the
kernels against the twins at awkward sizes, the bound over a region, the light tracer's
sampler (chi-square against its pdf, mean weight = directional albedo) and its delta
bounces, and unbiased sampled renders of a scene with every family."""

import numpy as np
import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl
from scipy import stats

import aic_cl
from aic_cl import bsdf, contrib
from aic_cl.points import Clamp, Lobes, Receivers, VPLs
from aic_cl.scene import Material
from aic_cl.scene.mitsuba.bsdfs import CONDUCTOR_PRESETS
from aic_cl.vpl import _continue_glossy

from _scenes import mitsuba_scene, region_points
from _stats import assert_mean_matches_reference
from _twins import assert_kernels_match_twins

pytest_generate_tests = pytest_generate_tests_for_pyopencl  # the ctx_factory fixture

CU = CONDUCTOR_PRESETS["Cu"]
AU = CONDUCTOR_PRESETS["Au"]


def _unit(a):
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def _materials():
    """One material of every family and distribution (a diffuse one first)."""
    return [Material("d", np.full(3, 0.6)),
            Material("phong", np.full(3, 0.3), kind="phong", specular=np.full(3, 0.4), exponent=30.0),
            Material("plastic", (0.8, 0.3, 0.1), kind="plastic", specular=np.ones(3)),
            Material("plastic_nl", (0.8, 0.3, 0.1), kind="plastic", specular=np.ones(3), nonlinear=True,
                     eta=1.7 / 1.000277),
            Material("rp_ggx", (0.8, 0.3, 0.1), kind="roughplastic", specular=np.ones(3), alpha=0.2,
                     distribution="ggx"),
            Material("rp_beck", (0.5, 0.6, 0.1), kind="roughplastic", specular=np.full(3, 0.7), alpha=0.05,
                     nonlinear=True),
            Material("rc_ggx", np.zeros(3), kind="roughconductor", specular=np.ones(3), alpha=0.3, distribution="ggx",
                     cond_eta=CU[0], cond_k=CU[1]),
            Material("rc_beck", np.zeros(3), kind="roughconductor", specular=(0.9, 0.8, 1.0), alpha=0.1,
                     cond_eta=AU[0], cond_k=AU[1]),
            Material("conductor", np.zeros(3), kind="conductor", specular=np.ones(3), cond_eta=CU[0], cond_k=CU[1])]


def _eval_cos(m, wi, wo):
    """f(wi, wo) cos_o (k, 3) of material ``m`` about +z by aic_cl.bsdf (Mitsuba's eval)."""
    table, idx = bsdf.material_table([m])
    k = len(wi)
    n = np.tile([0, 0, 1.0], (k, 1))
    base = bsdf.diffuse_albedo(m, np.tile(m.reflectance, (k, 1)), wi[:, 2]) / np.pi
    return bsdf.bsdf_eval(table, np.full(k, idx[0]), n, wi, wo, base, np.tile(m.specular, (k, 1))) * wo[:, 2:3]


def _mitsuba_dict(m):
    d = {"type": m.kind, "specular_reflectance": {"type": "rgb", "value": m.specular.tolist()}}
    if m.kind.endswith("plastic"):
        d.update(diffuse_reflectance={"type": "rgb", "value": m.reflectance.tolist()}, nonlinear=m.nonlinear,
                 int_ior=m.eta * 1.000277, ext_ior=1.000277)
    if m.kind.endswith("conductor"):
        d.update(eta={"type": "rgb", "value": m.cond_eta.tolist()}, k={"type": "rgb", "value": m.cond_k.tolist()})
    if m.kind.startswith("rough"):
        d.update(alpha=m.alpha, distribution=m.distribution)
    return d


@pytest.mark.parametrize("name", ["plastic", "plastic_nl", "rp_ggx", "rp_beck", "rc_ggx", "rc_beck"])
def test_eval_matches_mitsuba(name):
    """aic_cl.bsdf's f cos against ``bsdf.eval`` of the Mitsuba 3 plugin (scalar_rgb) at 300
    random direction pairs of the upper hemisphere.  Closed forms agree to float32 rounding
    (1e-4); roughplastic's tabulated transmittance and internal reflectance come from a
    different quadrature of the same integrals: 1 % per pair, 0.3 % on the mean."""
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    m = {x.name: x for x in _materials()}[name]
    rng = np.random.default_rng(3)
    wi, wo = _unit(rng.standard_normal((300, 3))), _unit(rng.standard_normal((300, 3)))
    wi[:, 2], wo[:, 2] = np.abs(wi[:, 2]), np.abs(wo[:, 2])
    plugin = mi.load_dict(_mitsuba_dict(m))
    ctx = mi.BSDFContext()
    ref = []
    for a, b in zip(wi, wo):
        si = mi.SurfaceInteraction3f()
        si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
        si.wi = mi.Vector3f(*a)
        v = plugin.eval(ctx, si, mi.Vector3f(*b))
        ref.append([v[0], v[1], v[2]])
    ref = np.array(ref)
    got = _eval_cos(m, wi, wo)
    rel = np.abs(got - ref) / np.maximum(np.abs(ref), 1e-3 * np.abs(ref).max())
    coated = m.kind == "roughplastic"
    assert rel.max() < (1e-2 if coated else 1e-4), rel.max()
    assert abs(got.sum() / ref.sum() - 1) < (3e-3 if coated else 1e-5)


def test_conductor_presets_are_mitsubas():
    """The RGB eta / k of the presets are those Mitsuba 3's scalar_rgb variant reports."""
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    for name in ("Ag", "Al", "Au", "Cu", "Cr", "W"):
        p = mi.traverse(mi.load_dict({"type": "roughconductor", "material": name}))
        eta, k = CONDUCTOR_PRESETS[name]
        assert np.allclose([p["eta.value"][i] for i in range(3)], eta, rtol=1e-5)
        assert np.allclose([p["k.value"][i] for i in range(3)], k, rtol=1e-5)


def test_smooth_plastic_and_conductor_have_no_glossy_lobe():
    """Delta lobes are invisible to evaluation: plastic keeps its diffuse base, a smooth
    conductor evaluates to 0; their delta reflectances are the Fresnel terms."""
    ms = {m.name: m for m in _materials()}
    rng = np.random.default_rng(0)
    wi, wo = _unit(np.abs(rng.standard_normal((50, 3)))), _unit(np.abs(rng.standard_normal((50, 3))))
    assert np.all(_eval_cos(ms["conductor"], wi, wo) == 0)
    table, idx = bsdf.material_table([ms["plastic"], ms["conductor"]])
    c = np.array([1.0, 0.5, 1e-3])
    fr = bsdf.delta_reflectance(table, np.array([0, 1, 1]), c)
    assert fr[0] == pytest.approx(np.full(3, bsdf.fresnel_dielectric(1.0, ms["plastic"].eta)))
    assert np.allclose(fr[1], bsdf.fresnel_conductor(0.5, CU[0], CU[1]))
    assert np.all(fr[2] > 0.99 * fr[1])  # towards 1 at grazing


# {{{ kernels against twins

def _sets(n, m, seed, alpha_scale=1.0):
    """Receivers and VPLs of every material family (a third diffuse), random directions."""
    rng = np.random.default_rng(seed)
    mats = _materials()
    if alpha_scale != 1.0:
        mats = [Material(x.name, x.reflectance, kind=x.kind, specular=x.specular, exponent=x.exponent,
                         alpha=x.alpha * alpha_scale, distribution=x.distribution, eta=x.eta, nonlinear=x.nonlinear,
                         cond_eta=x.cond_eta, cond_k=x.cond_k) for x in mats]
    table, index = bsdf.material_table(mats)

    def lobes(k, scale):
        mi = rng.integers(0, len(mats), k)
        spec = np.stack([mats[i].specular for i in mi]) * scale * rng.random((k, 1))
        return Lobes(_unit(rng.standard_normal((k, 3))), spec, index[mi], table)

    lr = lobes(n, 1.0)
    pts = Receivers(rng.random((n, 3)), _unit(rng.standard_normal((n, 3))), rng.random((n, 3)),
                    rng.random((n, 3)) / np.pi, np.arange(n), glossy=lr)
    lv = lobes(m, 10.0)
    vpls = VPLs(rng.random((m, 3)), _unit(rng.standard_normal((m, 3))), rng.random((m, 3)),
                rng.random((m, 3)) * 10 ** rng.uniform(-3, 3, (m, 1)), np.zeros(m, bool), np.ones(m), glossy=lv)
    return pts, vpls


@pytest.mark.parametrize("n, m", [(1, 1), (7, 257), (257, 1019), (13, 4099)])
@pytest.mark.parametrize("clamp", [Clamp("rmin", 0.05), Clamp("gmax", 10.0), Clamp("none")], ids=lambda c: c.mode)
def test_kernels_match_twins(ctx_factory, n, m, clamp):
    """contrib_lum, contrib_visible_sum and contrib_bound_lum with every material family:
    float32 against the float64 twins, 1e-4 relative in at least 99.9 % of the pairs (float32
    near the lobes' cut-offs), every value finite and non-negative."""
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _sets(n, m, seed=n * 17 + m)
    radius = np.random.default_rng(n).uniform(0, 0.2, n)
    assert_kernels_match_twins(queue, pts, vpls, clamp, radius, flags=("-DAIC_GLOSSY", "-DAIC_MICROFACET"))


def test_phong_build_refuses_mitsuba_lobes(ctx_factory):
    """Lobes of Mitsuba's families need the microfacet feature: a glossy-only build refuses
    them (VPLs on upload, receivers at launch) rather than dropping their coat and lobe."""
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _sets(3, 5, seed=1)
    with pytest.raises(ValueError, match="microfacet"):
        contrib.DeviceVPLs(queue, vpls, Clamp("none"), {"glossy": True})
    plain = VPLs(vpls.position, vpls.normal, vpls.ray_target, vpls.weight, vpls.omni, vpls.depth)
    dv = contrib.DeviceVPLs(queue, plain, Clamp("none"), {"glossy": True})
    with pytest.raises(ValueError, match="microfacet"):
        contrib.contrib_lum(queue, pts, dv)


def test_near_mirror_roughness_and_grazing_pairs_stay_finite(ctx_factory):
    """alpha 1e-4 (x 1e-3 of the families' alphas) and directions a hair above the surface:
    kernels finite, non-negative and equal to the twins where both are well conditioned."""
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _sets(64, 515, seed=4, alpha_scale=1e-3)
    # graze: receivers' own directions and normals nearly perpendicular
    w = pts.glossy.w.astype(np.float64)
    nrm = pts.normal.astype(np.float64)
    w = _unit(w - np.einsum("ij,ij->i", w, nrm)[:, None] * nrm + 1e-4 * nrm)
    pts = Receivers(pts.position, pts.normal, pts.ray_origin, pts.brdf, pts.pixel,
                    glossy=Lobes(w, pts.glossy.spec, pts.glossy.material, pts.glossy.table))
    clamp = Clamp("rmin", 0.05)
    dv = contrib.DeviceVPLs(queue, vpls, clamp)
    lum = contrib.contrib_lum(queue, pts, dv)
    lum_np = contrib.contrib_lum_np(pts, vpls, clamp)
    b = contrib.contrib_bound_lum(queue, pts, np.full(64, 0.1), dv)
    for a in (lum, b):
        assert np.all(np.isfinite(a)) and a.min() >= 0
    assert np.all(np.isfinite(lum_np))
    assert (np.abs(lum - lum_np) <= 1e-3 * lum_np + 1e-30).mean() > 0.99
    assert np.all(lum <= b * (1 + 1e-5) + 1e-30)  # the bound holds at the cache point itself


def test_vpl_on_the_receiver_contributes_nothing(ctx_factory):
    """A glossy VPL at the receiver's own position: G = 0, and so is every lobe's share."""
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _sets(5, 5, seed=8)
    vpls = VPLs(pts.position, vpls.normal, vpls.ray_target, vpls.weight, vpls.omni, vpls.depth, glossy=vpls.glossy)
    dv = contrib.DeviceVPLs(queue, vpls, Clamp("none"))
    lum = contrib.contrib_lum(queue, pts, dv)
    assert np.all(np.isfinite(lum)) and np.all(np.diag(lum) == 0)


def test_bound_holds_over_the_region():
    """Receivers of a cache point's region (normals in the cone, any view direction, the
    cache point's material and diffuse part) and glossy VPLs of every family: no
    contribution exceeds the bound."""
    rng = np.random.default_rng(5)
    clamp = Clamp("rmin", 0.02)
    mats = _materials()
    table, index = bsdf.material_table(mats)
    _, vpls = _sets(1, 3000, seed=9)
    vpls = VPLs(vpls.position * 4 - 2, vpls.normal, vpls.ray_target, vpls.weight, vpls.omni, vpls.depth,
                glossy=vpls.glossy)
    radius = np.array([0.25])
    k = 300
    offs, nrm = region_points(rng, radius[0], k, contrib.BOUND_CONE)
    for mat in mats[1:]:
        ks = mat.specular[None]
        row = index[[mats.index(mat)]]
        centre = Receivers([[0, 0, 0]], [[0, 0, 1]], np.zeros((1, 3)), [[0.2, 0.3, 0.1]], [0],
                           glossy=Lobes([[0, 0, 1]], ks, row, table))
        bound = contrib.contrib_bound_lum_np(centre, radius, vpls, clamp)[0]
        wo = _unit(rng.standard_normal((k, 3)))
        pts = Receivers(offs, nrm, offs, np.tile(centre.brdf, (k, 1)), np.arange(k),
                        glossy=Lobes(wo, np.tile(ks, (k, 1)), np.repeat(row, k), table))
        actual = contrib.contrib_lum_np(pts, vpls, clamp)
        assert np.all(actual <= bound[None] * (1 + 1e-9)), mat.name

# }}}


# {{{ light tracing

def _hemisphere_grid(nz=120, nphi=240):
    z = (np.arange(nz) + 0.5) / nz
    ph = (np.arange(nphi) + 0.5) * 2 * np.pi / nphi
    Z, P = np.meshgrid(z, ph, indexing="ij")
    r = np.sqrt(1 - Z ** 2)
    return np.stack([r * np.cos(P), r * np.sin(P), Z], axis=-1).reshape(-1, 3), 2 * np.pi / (nz * nphi)


@pytest.mark.parametrize("name, cos_i", [("rp_ggx", 0.8), ("rp_beck", 0.3), ("rc_ggx", 0.6), ("rc_beck", 0.9),
                                         ("phong", 0.7), ("plastic", 0.5)])
def test_sampler_matches_its_pdf_and_albedo(name, cos_i):
    """:func:`aic_cl.bsdf.sample_bsdf` at one incidence: chi-square of 100,000 directions in
    (cos theta, phi) cells against the pdf integrated by quadrature (cells with < 5 expected
    merged; p > 1e-4), and the mean weight f cos / pdf equals the directional albedo
    int f cos dw by the same quadrature (within 4 s.e.)."""
    m = {x.name: x for x in _materials()}[name]
    table, index = bsdf.material_table([m])
    rng = np.random.default_rng(11)
    k = 100_000
    n = np.tile([0, 0, 1.0], (k, 1))
    wi = np.tile([np.sqrt(1 - cos_i ** 2), 0, cos_i], (k, 1))
    base = np.tile(bsdf.diffuse_albedo(m, m.reflectance[None], np.array([cos_i]))[0] / np.pi, (k, 1))
    spec = np.tile(m.specular, (k, 1))
    mat = np.full(k, index[0])
    d, thr = bsdf.sample_bsdf(rng, table, mat, n, wi, base, spec)
    assert np.all(np.isfinite(thr)) and thr.min() >= 0
    nz, nphi = 20, 40
    dirs, cell = _hemisphere_grid(8 * nz, 8 * nphi)
    q = len(dirs)
    pdf = bsdf.bsdf_pdf(table, np.full(q, index[0]), np.tile([0, 0, 1.0], (q, 1)), np.tile(wi[0], (q, 1)), dirs,
                        np.tile(base[0], (q, 1)), np.tile(spec[0], (q, 1)))
    zi = np.minimum((dirs[:, 2] * nz).astype(int), nz - 1)
    pi_ = np.minimum((np.mod(np.arctan2(dirs[:, 1], dirs[:, 0]), 2 * np.pi) / (2 * np.pi) * nphi).astype(int), nphi - 1)
    expected = np.bincount(zi * nphi + pi_, weights=pdf * cell, minlength=nz * nphi) * k
    up = d[:, 2] > 0
    dz = np.minimum((d[up, 2] * nz).astype(int), nz - 1)
    dp = np.minimum((np.mod(np.arctan2(d[up, 1], d[up, 0]), 2 * np.pi) / (2 * np.pi) * nphi).astype(int), nphi - 1)
    observed = np.bincount(dz * nphi + dp, minlength=nz * nphi).astype(float)
    small = expected < 5
    obs, exp = observed[~small], expected[~small]
    if small.any():
        obs, exp = np.append(obs, observed[small].sum()), np.append(exp, expected[small].sum())
    exp *= obs.sum() / exp.sum()
    _, p = stats.chisquare(obs, exp)
    assert p > 1e-4, p
    f = bsdf.bsdf_eval(table, np.full(q, index[0]), np.tile([0, 0, 1.0], (q, 1)), np.tile(wi[0], (q, 1)), dirs,
                       np.tile(base[0], (q, 1)), np.tile(spec[0], (q, 1)))
    albedo = (f * dirs[:, 2:3]).sum(axis=0) * cell
    assert np.all(albedo <= 1 + 1e-3)
    t = thr.mean(axis=0)
    se = thr.std(axis=0) / np.sqrt(k)
    assert np.all(np.abs(t - albedo) < 4 * se + 2e-3 * albedo), (t, albedo)


@pytest.mark.parametrize("name, cos_i", [("plastic", 0.9), ("plastic", 0.1), ("plastic_nl", 0.5), ("conductor", 0.4)])
def test_delta_bounces_carry_the_whole_albedo(name, cos_i):
    """Light paths at plastic and smooth conductors: the mean weight of the continuation is
    the Fresnel reflectance x specular colour (the delta lobe) plus the diffuse base's
    directional albedo (quadrature); conductors reflect every path to the mirror direction."""
    m = {x.name: x for x in _materials()}[name]
    table, index = bsdf.material_table([m])
    rng = np.random.default_rng(2)
    k = 200_000
    n = np.tile([0, 0, 1.0], (k, 1))
    wi = np.tile([np.sqrt(1 - cos_i ** 2), 0, cos_i], (k, 1))
    alb = np.tile(bsdf.diffuse_albedo(m, m.reflectance[None], np.array([cos_i]))[0], (k, 1))
    d, thr, through = _continue_glossy(rng, table, np.full(k, index[0]), n, wi, alb, np.tile(m.specular, (k, 1)))
    assert not through.any()
    fr = bsdf.delta_reflectance(table, index[:1], np.array([cos_i]))[0] * m.specular
    dirs, cell = _hemisphere_grid()
    q = len(dirs)
    f = bsdf.bsdf_eval(table, np.full(q, index[0]), np.tile([0, 0, 1.0], (q, 1)), np.tile(wi[0], (q, 1)), dirs,
                       np.tile(alb[0] / np.pi, (q, 1)), np.zeros((q, 3)))
    albedo = fr + (f * dirs[:, 2:3]).sum(axis=0) * cell
    t, se = thr.mean(axis=0), thr.std(axis=0) / np.sqrt(k)
    assert np.all(np.abs(t - albedo) < 4 * se + 1e-3 * albedo), (t, albedo)
    if m.kind == "conductor":
        assert np.allclose(d, [-wi[0, 0], 0, cos_i])


@pytest.mark.parametrize("kind, front, cos_i", [("dielectric", True, 0.8), ("dielectric", True, 0.05),
                                                ("dielectric", False, 0.9), ("dielectric", False, 0.5),
                                                ("thindielectric", True, 0.3)])
def test_glass_reflects_or_passes_by_fresnel(kind, front, cos_i):
    """Light paths at glass: every path continues with weight 1 (white glass: no flux is
    lost), the share reflected is the Fresnel reflectance (a thin sheet's 2R / (1 + R)) within
    4 s.e., reflections are mirror directions, refractions obey Snell's law (from inside:
    1 / eta, total internal reflection beyond the critical angle), sheets pass straight."""
    eta = 1.5
    m = Material("glass", np.zeros(3), kind=kind, specular=np.ones(3), eta=eta)
    table, index = bsdf.material_table([m])
    rng = np.random.default_rng(6)
    k = 100_000
    n = np.tile([0, 0, 1.0], (k, 1))
    wi = np.tile([np.sqrt(1 - cos_i ** 2), 0, cos_i], (k, 1))
    d, thr, through = _continue_glossy(rng, table, np.full(k, index[0]), n, wi, np.zeros((k, 3)),
                                       np.ones((k, 3)), np.full(k, front))
    assert np.all(thr == 1)
    e = eta if front or kind == "thindielectric" else 1 / eta
    r = float(bsdf.fresnel_dielectric(cos_i, e))
    if kind == "thindielectric":
        r = 2 * r / (1 + r)
    share = 1 - through.mean()
    assert abs(share - r) < 4 * np.sqrt(r * (1 - r) / k) + 1e-9, (share, r)
    assert np.allclose(d[~through], [-wi[0, 0], 0, cos_i])
    if through.any():
        t = d[through]
        if kind == "thindielectric":
            assert np.allclose(t, -wi[0])
        else:
            sin_t = np.hypot(t[:, 0], t[:, 1])
            assert np.allclose(sin_t, np.sqrt(1 - cos_i ** 2) / e) and np.all(t[:, 2] < 0)
            assert np.allclose(np.linalg.norm(t, axis=1), 1)


def test_glass_given_as_an_attached_delta_bsdf_gets_its_row():
    """Glass may also come as a diffuse material carrying a ``delta_bsdf`` (kind, eta,
    reflectance, transmittance): it gets a glass row with those colours."""
    from types import SimpleNamespace
    m = Material("g", np.zeros(3))
    object.__setattr__(m, "delta_bsdf", SimpleNamespace(kind="thindielectric", eta=1.33, reflectance=np.full(3, 0.8),
                                                       transmittance=np.array([0.9, 0.5, 0.2])))
    table, index = bsdf.material_table([Material("d"), m])
    assert index.tolist() == [-1, 0]
    row = table[0]
    assert row[bsdf.DELTA] == bsdf.DELTA_THIN and row[bsdf.ETA] == pytest.approx(1.33)
    assert np.allclose(row[bsdf.TRANS:bsdf.TRANS + 3], [0.9, 0.5, 0.2]) and np.allclose(row[bsdf.REFL:bsdf.REFL + 3], 0.8)
    d, thr, through = bsdf.sample_dielectric(np.random.default_rng(0), table, np.zeros(1000, np.int32),
                                             np.tile([0, 0, 1.0], (1000, 1)), np.tile([0, 0, 1.0], (1000, 1)),
                                             np.ones(1000, bool))
    assert np.allclose(thr[through], [0.9, 0.5, 0.2]) and np.allclose(thr[~through], 0.8) and (~through).any()


def test_light_passes_a_glass_pane_onto_the_floor():
    """A thin glass pane between the light and the floor: bounce VPLs land on the floor under
    it (paths pass the glass; several times as many as when the pane is black, whose
    shadow only the wall's bounce light reaches), none lies on the glass itself."""
    from _scenes import occluded_scene
    base = occluded_scene(res=8, max_depth=4)
    mats = (Material("floor", np.full(3, 0.7), twosided=True), Material("light", np.zeros(3)),
            Material("pane", np.zeros(3), kind="thindielectric", specular=np.ones(3), twosided=True),
            Material("wall", np.full(3, 0.7), twosided=True))
    scene = base.replace(materials=mats, tri_material=np.array([0, 0, 2, 2, 3, 3, 1, 1], np.int32))
    res = aic_cl.render(scene, vpls=2000)
    v = res.vpls
    pos = v.position[v.depth > 0]
    # the blocker quad: z = 0.6, x in [0.3, 0.65], y in [0, 0.35]
    on_pane = np.abs(pos[:, 2] - 0.6) < 1e-4
    assert not on_pane.any()
    def under(p):
        return int(((np.abs(p[:, 2]) < 1e-4) & (p[:, 0] > 0.35) & (p[:, 0] < 0.6) & (p[:, 1] > 0.05)
                    & (p[:, 1] < 0.3)).sum())

    black = scene.replace(materials=mats[:2] + (Material("pane", np.zeros(3), twosided=True),) + mats[3:])
    vb = aic_cl.render(black, vpls=2000).vpls
    assert under(pos) > 3 * under(vb.position[vb.depth > 0]) + 5, (under(pos), under(vb.position[vb.depth > 0]))
    assert "thindielectric" in res.stats["features"]["materials"]
    assert "-DAIC_MICROFACET" not in res.stats["features"]["kernel_flags"]
    assert np.all(np.isfinite(res.image)) and res.image.min() >= 0


def test_no_vpl_is_stored_at_a_delta_bounce():
    """A scene whose every wall is a smooth conductor or plastic: no bounce VPL lies on a
    conductor; plastic hits store VPLs without a lobe; paths still reach further bounces."""
    scene = mitsuba_scene(res=8, max_depth=5)
    res = aic_cl.render(scene, vpls=600)
    v = res.vpls
    tri_of = {m.name: i for i, m in enumerate(scene.materials)}
    assert v.glossy is not None and (v.depth >= 2).any()
    rows = v.glossy.material[v.depth > 0]
    cond_row = bsdf.material_table(scene.materials)[1][tri_of["mirror"]]
    assert not np.any(rows == cond_row)
    assert np.all(np.isfinite(res.image)) and res.image.min() >= 0

# }}}


# {{{ renders

@pytest.fixture(scope="module")
def mitsuba_reference():
    scene = mitsuba_scene(res=16)
    return scene, aic_cl.render(scene, vpls=400)


def test_scene_lists_its_material_families(mitsuba_reference):
    scene, ref = mitsuba_reference
    f = ref.stats["features"]
    assert {"roughplastic", "roughconductor", "plastic", "conductor"} <= set(f["materials"])
    assert "-DAIC_GLOSSY" in f["kernel_flags"]


@pytest.mark.parametrize("method", ["uniform", "ic", "aic"])
def test_sampled_methods_are_unbiased_on_a_mitsuba_material_scene(mitsuba_reference, method):
    """As the glossy scene's test: the mean of 16 independent 64-spp renders matches the
    all-VPL reference (the t test of tests/_stats.py per 4x4 block and channel, and of the image mean)."""
    scene, ref = mitsuba_reference
    imgs = np.stack([aic_cl.render(scene, method=method, vpls=400, cache_points=24, spp=64, seed=s).image
                     for s in range(16)])
    assert_mean_matches_reference(imgs, ref.image)

# }}}


# {{{ the loader

def _load(tmp_path, bsdf_xml):
    from aic_cl import load_scene
    p = tmp_path / "scene.xml"
    p.write_text(f'<scene version="3.0.0">\n{bsdf_xml}\n<shape type="rectangle"><ref id="m"/></shape>\n'
                 '<shape type="rectangle"><transform name="to_world"><translate z="2"/></transform>'
                 '<emitter type="area"><rgb name="radiance" value="1"/></emitter></shape>\n</scene>\n')
    return load_scene(str(p))


def test_loader_keeps_mitsubas_parameters(tmp_path):
    """Mitsuba 3's names, defaults and presets reach the materials: ior names, nonlinear,
    distribution and alpha, conductor presets (default: a perfect mirror), a roughconductor's
    anisotropy (alpha_u, alpha_v; no warning), a roughplastic's geometric mean (warned)."""
    s = _load(tmp_path, '<bsdf type="roughplastic" id="m"><string name="int_ior" value="bk7"/>'
                        '<boolean name="nonlinear" value="true"/><string name="distribution" value="ggx"/>'
                        '<float name="alpha" value="0.3"/></bsdf>')
    m = next(x for x in s.materials if x.name == "m")
    assert (m.kind, m.distribution, m.alpha, m.nonlinear) == ("roughplastic", "ggx", 0.3, True)
    assert m.eta == pytest.approx(1.5046 / 1.000277) and np.allclose(m.reflectance, 0.5)
    s = _load(tmp_path, '<bsdf type="roughconductor" id="m"><float name="alpha_u" value="0.1"/>'
                        '<float name="alpha_v" value="0.4"/><string name="material" value="Au"/></bsdf>')
    m = next(x for x in s.materials if x.name == "m")
    assert (m.alpha, m.alpha_v, m.distribution) == (pytest.approx(0.1), pytest.approx(0.4), "beckmann")
    assert np.allclose(m.cond_eta, AU[0]) and not any("anisotropic" in w for w in s.warnings)
    s = _load(tmp_path, '<bsdf type="roughplastic" id="m"><float name="alpha_u" value="0.1"/>'
                        '<float name="alpha_v" value="0.4"/></bsdf>')
    m = next(x for x in s.materials if x.name == "m")
    assert m.alpha == pytest.approx(0.2) and m.alpha_v is None and any("anisotropic" in w for w in s.warnings)
    s = _load(tmp_path, '<bsdf type="roughconductor" id="m"><float name="alpha_u" value="0.2"/>'
                        '<float name="alpha_v" value="0.2"/></bsdf>')
    assert next(x for x in s.materials if x.name == "m").alpha_v is None  # equal: isotropic
    m = next(x for x in _load(tmp_path, '<bsdf type="conductor" id="m"/>').materials if x.name == "m")
    assert m.kind == "conductor" and np.allclose(m.cond_eta, 0) and np.allclose(m.cond_k, 1)


@pytest.mark.parametrize("t, alpha, kind", [("roughplastic", 0.01, "plastic"), ("roughplastic", 0.011, "roughplastic"),
                                            ("roughconductor", 0.005, "conductor"),
                                            ("roughconductor", 0.02, "roughconductor")])
def test_near_mirror_roughness_is_simulated_as_the_smooth_plugin(tmp_path, t, alpha, kind):
    """A rough plastic or conductor of alpha at most NEAR_MIRROR_ALPHA (0.01) becomes the smooth
    plugin, whose mirror lobe the camera chain follows, with a warning; rougher ones stay."""
    s = _load(tmp_path, f'<bsdf type="{t}" id="m"><float name="alpha" value="{alpha}"/>'
                        '<string name="distribution" value="ggx"/></bsdf>')
    m = next(x for x in s.materials if x.name == "m")
    assert m.kind == kind and (m.delta_bsdf is not None) == (kind == t[5:])
    assert any("simulated as" in w and t in w for w in s.warnings) == (kind == t[5:])


@pytest.mark.parametrize("xml, what", [
    ('<bsdf type="roughplastic" id="m"><string name="distribution" value="phong"/></bsdf>', "distribution"),
    ('<bsdf type="roughconductor" id="m"><float name="alpha" value="0"/></bsdf>', "alpha"),
    ('<bsdf type="plastic" id="m"><string name="int_ior" value="unobtainium"/></bsdf>', "int_ior"),
    ('<bsdf type="plastic" id="m"><float name="int_ior" value="1.2"/><float name="ext_ior" value="1.2"/></bsdf>',
     "differ"),
    ('<bsdf type="conductor" id="m"><string name="material" value="Au"/><rgb name="eta" value="1"/></bsdf>',
     "not both"),
])
def test_loader_rejects_bad_parameters(tmp_path, xml, what):
    """Bad BSDF parameters: one SceneError naming the parameter, before any work."""
    from aic_cl.errors import SceneError
    with pytest.raises(SceneError, match=what):
        _load(tmp_path, xml)

# }}}
