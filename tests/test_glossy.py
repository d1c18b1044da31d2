"""Glossy (Phong) materials: kernels against twins, the diffuse build's identity, the lobe
sampler, light tracing's energy at glossy bounces, and unbiased sampled renders."""

import numpy as np
import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl

import aic_cl
from aic_cl import bsdf, contrib
from aic_cl.embree import Tracer
from aic_cl.points import Clamp, Lobes, Receivers, VPLs
from aic_cl.scene import Material
from aic_cl.vpl import glossy_brdf, glossy_pdf, phong_lobe, sample_glossy, trace_vpls

from _scenes import closed_box, glossy_scene, region_points
from _stats import assert_mean_matches_reference

pytest_generate_tests = pytest_generate_tests_for_pyopencl  # the ctx_factory fixture

CLAMPS = [Clamp("rmin", 0.05), Clamp("gmax", 10.0), Clamp("none")]


def _unit(a):
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def _lobes(rng, n, scale=1.0):
    """Random Phong lobes: a third of the points diffuse (spec 0), exponents in [0, 200]
    (one material row each)."""
    spec = rng.random((n, 3)) * scale * (rng.random((n, 1)) > 1 / 3)
    return _phong_lobes(_unit(rng.standard_normal((n, 3))), spec, rng.uniform(0, 200, n) * (spec[:, 0] > 0))


def _phong_lobes(w, spec, exponent):
    """Lobes of Phong materials of the given exponents (rows 0 .. n - 1; -1 where spec is 0)."""
    table, _ = bsdf.material_table([Material("p", kind="phong", specular=np.ones(3), exponent=e) for e in exponent]
                                   or [Material("d")])
    mat = np.where(np.asarray(spec).any(axis=1), np.arange(len(spec)), -1)
    return Lobes(w, spec, mat, table)


def _exponent(lobes):
    """Each point's Phong exponent (0 for diffuse points)."""
    return np.where(lobes.material >= 0, lobes.table[np.maximum(lobes.material, 0), bsdf.PARAM], 0.0)


def _glossy_sets(n, m, omni_fraction, seed):
    rng = np.random.default_rng(seed)
    pts = Receivers(rng.random((n, 3)), _unit(rng.standard_normal((n, 3))), rng.random((n, 3)),
                    rng.random((n, 3)) / np.pi, np.arange(n), glossy=_lobes(rng, n))
    omni = rng.random(m) < omni_fraction
    w = rng.random((m, 3)) * 10 ** rng.uniform(-3, 3, (m, 1))
    lv = _lobes(rng, m, 10.0)
    lv = Lobes(lv.w, lv.spec * ~omni[:, None], np.where(omni, -1, lv.material), lv.table)  # point lights have no lobe
    vpls = VPLs(rng.random((m, 3)), _unit(rng.standard_normal((m, 3))), rng.random((m, 3)), w, omni, np.zeros(m),
                glossy=lv)
    return pts, vpls


def _magnitude(pts, vpls, clamp):
    """|C_ij| with both cosines set to 1 and both lobes at their maximum: the float32 scale."""
    d = vpls.position[None].astype(np.float64) - pts.position[:, None]
    r2 = (d * d).sum(-1)
    g = {"rmin": lambda: 1 / np.maximum(r2, clamp.value ** 2), "gmax": lambda: np.minimum(1 / r2, clamp.value),
         "none": lambda: 1 / r2}[clamp.mode]()
    lv, lr = vpls.glossy, pts.glossy
    w = vpls.weight + lv.spec * ((_exponent(lv) + 2) / (2 * np.pi))[:, None]
    f = pts.brdf + lr.spec * ((_exponent(lr) + 2) / (2 * np.pi))[:, None]
    return g * np.einsum("jc,ic,c->ij", w.astype(np.float64), f.astype(np.float64), contrib.LUMINANCE)


# {{{ kernels

@pytest.mark.parametrize("n, m", [(1, 1), (7, 257), (257, 1019), (13, 4099)])
@pytest.mark.parametrize("clamp", CLAMPS, ids=lambda c: c.mode)
def test_glossy_kernels_match_twins(ctx_factory, n, m, clamp):
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _glossy_sets(n, m, 0.2, seed=n * 31 + m)
    dv = contrib.DeviceVPLs(queue, vpls, clamp)
    assert "-DAIC_GLOSSY" in dv.flags
    # float32 rounding: 1e-5 of the magnitude (cosines as in test_contrib), plus the lobe's
    # cos^e, whose absolute error is about e x 1e-7 of its maximum: 1e-6 (e_i + e_j) more
    mag = _magnitude(pts, vpls, clamp)
    tol = (1e-5 + 1e-6 * (_exponent(pts.glossy)[:, None] + _exponent(vpls.glossy)[None])) * mag + 1e-37
    lum = contrib.contrib_lum(queue, pts, dv)
    np.testing.assert_array_less(np.abs(lum - contrib.contrib_lum_np(pts, vpls, clamp)), tol)
    assert (lum > 0).mean() > 0.1

    _visible_sum_and_bound_match_twins(queue, pts, vpls, dv, clamp, tol, agree=0.999)


def _visible_sum_and_bound_match_twins(queue, pts, vpls, dv, clamp, tol, agree):
    """contrib_visible_sum within the summed per-pair tolerance ``tol`` (n, m), and
    contrib_bound_lum against its twin on random radii: 1e-4 relative plus the lobe term,
    in at least the share ``agree`` of the pairs (acos/asin/cos and pow in float32: rare
    flips at cos ~ 0)."""
    n, m = tol.shape
    vis = np.random.default_rng(m).random((n, m)) < 0.6
    s = contrib.contrib_visible_sum(queue, pts, dv, vis)
    s_np = contrib.contrib_visible_sum_np(pts, vpls, clamp, vis)
    np.testing.assert_array_less(np.abs(s - s_np).max(axis=1), (tol * vis).sum(axis=1) / 0.0722 + 1e-37)

    radius = np.random.default_rng(n).uniform(0, 0.2, n)
    b = contrib.contrib_bound_lum(queue, pts, radius, dv)
    b_np = contrib.contrib_bound_lum_np(pts, radius, vpls, clamp)
    close = np.abs(b - b_np) <= (1e-4 + 1e-6 * _exponent(vpls.glossy)[None]) * np.maximum(b, b_np) + 1e-30
    assert close.mean() > agree and np.all(np.isfinite(b)) and b.min() >= 0


def _kinds_sets(n, m, seed):
    """Glossy receivers and VPLs of every kind: glossy surface VPLs, point, spot and
    directional emission VPLs (no lobes), as the light tracer makes them."""
    from aic_cl.points import KIND_DIRECTIONAL, KIND_OMNI, KIND_SPOT
    pts, vpls = _glossy_sets(n, m, 0.0, seed)
    rng = np.random.default_rng(seed + 1)
    kind = rng.integers(0, 4, m)
    kind[: min(m, 4)] = np.arange(min(m, 4))
    emit = kind > 0
    cut = rng.uniform(0.3, 1.2, m)
    beam = cut * rng.uniform(0, 1, m)
    spot = np.where((kind == KIND_SPOT)[:, None],
                    np.stack([np.cos(cut), np.cos(beam), cut, 1 / (cut - beam)], axis=1), 0.0)
    lv = vpls.glossy
    lv = Lobes(lv.w, lv.spec * ~emit[:, None], np.where(emit, -1, lv.material), lv.table)  # emission VPLs have no lobe
    v = VPLs(vpls.position, vpls.normal, vpls.ray_target, vpls.weight, (kind == KIND_OMNI) | (kind == KIND_SPOT),
             np.zeros(m), spot=spot, directional=kind == KIND_DIRECTIONAL, radius=2.0, glossy=lv)
    assert set(np.unique(v.kind)) == set(range(min(m, 4)))
    return pts, v


@pytest.mark.parametrize("n, m", [(1, 4), (7, 257), (257, 1019)])
@pytest.mark.parametrize("clamp", CLAMPS, ids=lambda c: c.mode)
def test_glossy_receivers_under_every_light_kind_match_twins(ctx_factory, n, m, clamp):
    """A glossy receiver evaluates its lobe towards spot, point and directional VPLs too
    (towards the light's direction for VPLs at infinity): kernels against the twins."""
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _kinds_sets(n, m, seed=n * 7 + m)
    dv = contrib.DeviceVPLs(queue, vpls, clamp)
    assert {"-DAIC_GLOSSY", "-DAIC_OMNI_VPLS", "-DAIC_SPOT_VPLS", "-DAIC_DIRECTIONAL_VPLS"} <= set(dv.flags)
    mag = _magnitude(pts, vpls, clamp)
    dr = vpls.directional
    mag[:, dr] = _magnitude(pts, vpls, Clamp("gmax", 1.0))[:, dr]  # G <= 1 at infinity
    # spot falloff: acos in float32 near the ramp, 1e-4 of the magnitude
    tol = (1e-4 + 1e-6 * (_exponent(pts.glossy)[:, None] + _exponent(vpls.glossy)[None])) * mag + 1e-37
    lum = contrib.contrib_lum(queue, pts, dv)
    lum_np = contrib.contrib_lum_np(pts, vpls, clamp)
    np.testing.assert_array_less(np.abs(lum - lum_np), tol)
    # the receiver's lobe towards directional VPLs is evaluated along their normal
    glossy_rec = pts.glossy.spec.any(axis=1)
    if m > 100 and glossy_rec.any():
        diffuse_only = contrib.contrib_lum_np(Receivers(pts.position, pts.normal, pts.ray_origin, pts.brdf, pts.pixel,
                                                        Lobes.zeros(n)), vpls, clamp)
        assert (lum_np[glossy_rec][:, dr] > diffuse_only[glossy_rec][:, dr]).any()

    _visible_sum_and_bound_match_twins(queue, pts, vpls, dv, clamp, tol, agree=0.995)
    # the bound holds at the receiver itself (radius 0 region around it)
    b0 = contrib.contrib_bound_lum_np(pts, np.zeros(n), vpls, clamp)
    assert np.all(b0 >= lum_np * (1 - 1e-9) - 1e-30)


@pytest.mark.parametrize("n, m", [(1, 1), (255, 257), (1003, 13)])
def test_glossy_build_of_diffuse_points_is_bitwise_the_diffuse_build(ctx_factory, n, m):
    """Zero lobes add exactly 0 (geometry.h), so the general build equals the specialised one."""
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(n + m)
    pts = Receivers(rng.random((n, 3)), _unit(rng.standard_normal((n, 3))), rng.random((n, 3)),
                    rng.random((n, 3)) / np.pi, np.arange(n))
    vpls = VPLs(rng.random((m, 3)), _unit(rng.standard_normal((m, 3))), rng.random((m, 3)), rng.random((m, 3)),
                np.zeros(m, bool), np.zeros(m))
    clamp = Clamp("rmin", 0.05)
    diffuse = contrib.DeviceVPLs(queue, vpls, clamp)
    general = contrib.DeviceVPLs(queue, vpls, clamp, {**clamp.features, "glossy": True, "omni_vpls": True})
    assert "-DAIC_GLOSSY" not in diffuse.flags and "-DAIC_GLOSSY" in general.flags
    vis = rng.random((n, m)) < 0.5
    radius = rng.uniform(0, 0.2, n)
    for a, b in [(contrib.contrib_lum(queue, pts, diffuse), contrib.contrib_lum(queue, pts, general)),
                 (contrib.contrib_visible_sum(queue, pts, diffuse, vis),
                  contrib.contrib_visible_sum(queue, pts, general, vis)),
                 (contrib.contrib_bound_lum(queue, pts, radius, diffuse),
                  contrib.contrib_bound_lum(queue, pts, radius, general))]:
        assert np.array_equal(a, b)


def test_diffuse_build_refuses_glossy_points(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _glossy_sets(3, 5, 0.0, 1)
    with pytest.raises(ValueError, match="glossy"):
        contrib.DeviceVPLs(queue, vpls, Clamp("none"), {"glossy": False})


def test_glossy_bound_holds_over_the_region():
    """Receivers in the sphere (normals within the cone, any view direction, the cache point's
    material) and glossy VPLs: every contribution is at most the bound."""
    rng = np.random.default_rng(5)
    clamp = Clamp("rmin", 0.02)
    ks, e = np.array([[0.3, 0.2, 0.4]]), np.array([30.0])
    centre = Receivers([[0, 0, 0]], [[0, 0, 1]], np.zeros((1, 3)), [[0.2, 0.3, 0.1]], [0],
                       glossy=_phong_lobes([[0, 0, 1]], ks, e))
    radius = np.array([0.25])
    _, vpls = _glossy_sets(1, 2000, 0.2, seed=9)
    vpls = VPLs(vpls.position * 4 - 2, vpls.normal, vpls.ray_target, vpls.weight, vpls.omni, vpls.depth,
                glossy=vpls.glossy)
    bound = contrib.contrib_bound_lum_np(centre, radius, vpls, clamp)[0]
    k = 400
    offs, nrm = region_points(rng, radius[0], k, contrib.BOUND_CONE)
    wo = _unit(rng.standard_normal((k, 3)))
    pts = Receivers(offs, nrm, offs, np.tile(centre.brdf, (k, 1)), np.arange(k),
                    glossy=Lobes(wo, np.tile(ks, (k, 1)), np.zeros(k, np.int32), centre.glossy.table))
    actual = contrib.contrib_lum_np(pts, vpls, clamp)
    assert np.all(actual <= bound[None] * (1 + 1e-9))
    assert (actual.max(axis=0) > 0.05 * bound).mean() > 0.05  # and it is not hopelessly loose everywhere

# }}}


# {{{ the lobe sampler and light tracing

def _hemisphere_bins(nz, nphi):
    """Bin edges in (z = cos theta, phi) about +z: equal solid angle dz dphi per bin."""
    return np.linspace(0, 1, nz + 1), np.linspace(-np.pi, np.pi, nphi + 1)


@pytest.mark.parametrize("kd, ks, e, theta_i", [(0.5, 0.4, 10.0, 0.3), (0.0, 0.9, 40.0, 1.1), (0.2, 0.7, 3.0, 0.0)])
def test_lobe_sampler_chi_square_and_albedo(kd, ks, e, theta_i):
    """Directions of :func:`sample_glossy` follow :func:`glossy_pdf` (chi-square over 20 x 24
    equal-solid-angle bins plus one bin for directions below the surface, bins with fewer
    than 5 expected draws pooled; p > 1e-4 at a fixed seed), and the mean throughput
    f cos / pdf equals the directional albedo by quadrature within 4 standard errors."""
    from scipy import stats

    n = 200_000
    rng = np.random.Generator(np.random.Philox(key=17))
    ns = np.tile([0.0, 0.0, 1.0], (n, 1))
    wi = np.tile([np.sin(theta_i), 0.0, np.cos(theta_i)], (n, 1))
    kdv, ksv, ev = np.full((n, 3), kd), np.full((n, 3), ks), np.full(n, e)
    d, thr = sample_glossy(rng, ns, wi, kdv, ksv, ev)
    # expected bin masses: midpoint rule on a 8 x 8 grid inside each bin
    zb, pb = _hemisphere_bins(20, 24)
    sub = 8
    z = (np.arange(20 * sub) + 0.5) / (20 * sub)
    ph = -np.pi + (np.arange(24 * sub) + 0.5) * 2 * np.pi / (24 * sub)
    Z, P = np.meshgrid(z, ph, indexing="ij")
    r = np.sqrt(1 - Z ** 2)
    dirs = np.stack([r * np.cos(P), r * np.sin(P), Z], axis=-1).reshape(-1, 3)
    m = len(dirs)
    pdf = glossy_pdf(dirs, np.tile(ns[:1], (m, 1)), np.tile(wi[:1], (m, 1)), np.full((m, 3), kd),
                     np.full((m, 3), ks), np.full(m, e)).reshape(Z.shape)
    cell = (1 / (20 * sub)) * (2 * np.pi / (24 * sub))
    mass = pdf.reshape(20, sub, 24, sub).sum(axis=(1, 3)) * cell
    expected = np.append(mass.ravel(), max(1 - mass.sum(), 0.0)) * n
    up = d[:, 2] > 0
    h, _, _ = np.histogram2d(d[up, 2], np.arctan2(d[up, 1], d[up, 0]), bins=[zb, pb])
    observed = np.append(h.ravel(), (~up).sum())
    small = expected < 5
    obs, exp = observed[~small], expected[~small]
    if small.any():
        obs, exp = np.append(obs, observed[small].sum()), np.append(exp, expected[small].sum())
    exp *= obs.sum() / exp.sum()  # quadrature error of the total: under 1e-3
    _, p = stats.chisquare(obs, exp)
    assert p > 1e-4, p
    # albedo: int f cos dwo, same quadrature (the integrand is smooth at these exponents)
    f = glossy_brdf(dirs, np.tile(ns[:1], (m, 1)), np.tile(wi[:1], (m, 1)), np.full((m, 3), kd),
                    np.full((m, 3), ks), np.full(m, e))[:, 0]
    albedo = (f * dirs[:, 2]).sum() * cell
    assert albedo <= kd + ks + 1e-9  # energy conservation of the normalised lobe
    t = thr[:, 0]
    assert abs(t.mean() - albedo) < 4 * t.std() / np.sqrt(n) + 1e-4, (t.mean(), albedo)


def test_phong_lobe_is_normalised():
    """int lobe cos dw = 1 for a lobe about the normal (n + 2 normalisation), by quadrature."""
    z = (np.arange(20000) + 0.5) / 20000
    for e in (0.0, 1.0, 20.0, 500.0):
        assert 2 * np.pi * np.mean(phong_lobe(z, e) * z) == pytest.approx(1.0, rel=1e-3)


def _hh_albedo(kd, ks, e, k=64):
    """Cosine-weighted mean over incidence of the directional albedo of diffuse + Phong (quadrature)."""
    out = 0.0
    zb = (np.arange(k) + 0.5) / k  # cos theta_i, cosine-weighted: density 2 z
    z = (np.arange(200) + 0.5) / 200
    ph = (np.arange(200) + 0.5) * 2 * np.pi / 200
    Z, P = np.meshgrid(z, ph, indexing="ij")
    r = np.sqrt(1 - Z ** 2)
    dirs = np.stack([r * np.cos(P), r * np.sin(P), Z], axis=-1).reshape(-1, 3)
    m = len(dirs)
    for zi in zb:
        wi = np.tile([np.sqrt(1 - zi * zi), 0, zi], (m, 1))
        f = glossy_brdf(dirs, np.tile([0, 0, 1.0], (m, 1)), wi, np.full((m, 3), kd), np.full((m, 3), ks),
                        np.full(m, e))[:, 0]
        out += (f * dirs[:, 2]).sum() * (2 * np.pi / m) * 2 * zi / k
    return out


def test_light_tracing_at_glossy_bounces_keeps_the_flux():
    """A closed box emitting L = 1 from every inner face (power 24 pi) with a diffuse + Phong
    material: every depth-1 VPL receives the path's flux (sum of beta = the power, exactly
    for full paths), and the depth-2 flux is the power times the cosine-weighted albedo
    (the radiance at the walls of a uniformly lit box is uniform, so incidence is cosine
    distributed); 4 standard errors over the paths."""
    kd, ks, e = 0.3, 0.5, 8.0
    box = closed_box(max_depth=5)
    mat = Material("gloss", reflectance=np.full(3, kd), kind="phong", specular=np.full(3, ks), exponent=e)
    scene = box.replace(materials=(mat,))
    tracer = Tracer(scene.positions, scene.triangles, threads=2)
    try:
        v = trace_vpls(scene, tracer, 30000, seed=3)
    finally:
        tracer.close()
    assert v.glossy is not None
    power = 24 * np.pi
    path = np.cumsum(v.depth == 0) - 1
    full = path < path.max()  # the last path may be cut
    npaths = path.max()
    beta = v.glossy.spec[:, 0].astype(np.float64) / ks * v.paths  # flux of the path at the VPL
    d1 = np.zeros(npaths)
    d2 = np.zeros(npaths)
    np.add.at(d1, path[full & (v.depth == 1)], beta[full & (v.depth == 1)])
    np.add.at(d2, path[full & (v.depth == 2)], beta[full & (v.depth == 2)])
    np.testing.assert_allclose(d1, power, rtol=1e-5)
    # glossy VPLs keep the diffuse weight beta kd / pi beside the lobe's beta ks
    dep = v.depth > 0
    np.testing.assert_allclose(v.weight[dep, 0] * np.pi / kd, v.glossy.spec[dep, 0] / ks, rtol=1e-5)
    want = power * _hh_albedo(kd, ks, e)
    assert abs(d2.mean() - want) < 4 * d2.std() / np.sqrt(npaths), (d2.mean(), want)

# }}}


# {{{ renders

@pytest.fixture(scope="module")
def glossy_reference():
    scene = glossy_scene(res=16, exponent=8.0)
    return scene, aic_cl.render(scene, vpls=400)


def test_glossy_scene_builds_glossy_kernels_and_says_so(glossy_reference):
    scene, ref = glossy_reference
    f = ref.stats["features"]
    assert f["glossy"] and "phong" in f["materials"] and "-DAIC_GLOSSY" in f["kernel_flags"]
    assert "-DAIC_MICROFACET" not in f["kernel_flags"]  # Phong alone: no Mitsuba models compiled
    assert ref.vpls.glossy is not None and (ref.vpls.glossy.spec.sum(axis=1) > 0).any()
    assert (ref.vpls.weight.sum(axis=1)[ref.vpls.depth > 0] == 0).any()  # lobe-only (metal) VPLs occur
    # the lobes matter: the image differs from the same scene made diffuse
    flat = scene.replace(materials=tuple(Material(m.name, m.reflectance, twosided=m.twosided) for m in scene.materials))
    assert abs(aic_cl.render(flat, vpls=400).image.mean() - ref.image.mean()) > 0.02 * ref.image.mean()


@pytest.mark.parametrize("method", ["uniform", "ic", "aic"])
def test_sampled_methods_are_unbiased_on_a_glossy_scene(glossy_reference, method):
    """As test_methods.test_sampled_methods_are_unbiased, on the glossy scene: the mean of 16
    independent 64-spp renders matches the all-VPL reference per 4x4 block and channel and in
    the image mean (the t test of tests/_stats.py: a false alarm with probability at most 1e-3 for
    normal block means).

    Lobes make the per-render block means heavy-tailed (lobe-only VPLs and sharp
    highlights are drawn rarely and weigh much), so the test needs more samples than on
    the diffuse scene: at 16 spp a block's median render sits 25 % under the mean and
    |t| reached 8 although 8192 spp agree with the reference.  Exponent 8 (metal 16) at
    64 spp gave max |t| <= 2.8 over 3 methods x 2 seed sets (exponent 20: up to 5.2)."""
    scene, ref = glossy_reference
    imgs = np.stack([aic_cl.render(scene, method=method, vpls=400, cache_points=24, spp=64, seed=s).image
                     for s in range(16)])
    assert_mean_matches_reference(imgs, ref.image)

# }}}
