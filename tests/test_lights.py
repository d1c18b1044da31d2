"""Spot, directional and environment lights: closed forms, sampling pdfs, kernels and twins, flags."""

import math

import numpy as np
import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl as pytest_generate_tests  # noqa: F401
from scipy import stats

import aic_cl
from aic_cl import contrib
from aic_cl.envmap import EnvSampler
from aic_cl.points import Clamp, Receivers, VPLs
from aic_cl.frame import prepare_frame
from aic_cl.scene import DirectionalLight, EnvironmentLight, PointLight, SpotLight
from aic_cl.settings import RenderSettings

from _scenes import WINDOW, bound_and_region_values, plane_points, plane_scene, random_envmap, window_room
from _stats import assert_mean_matches_reference


# {{{ closed forms

def test_spot_light_over_a_plane():
    """L = (rho / pi) I falloff(theta) cos(theta) / r^2 for a spot pointing straight down:
    full inside the beam (the centre pixel), Mitsuba's linear ramp, exactly 0 outside the cone."""
    spot = SpotLight((0, 0, 1.0), (0, 0, -1), (2, 3, 4), cutoff=math.radians(40), beam=math.radians(25))
    scene = plane_scene(albedo=0.6, res=33, spot_lights=(spot,))
    res = aic_cl.render(scene, vpls=3, clamp_mode="none")
    p = plane_points(scene)
    r = np.linalg.norm(p - spot.position, axis=1)
    cos = 1.0 / r
    theta = np.arccos(cos)
    fall = np.where(theta < spot.beam, 1.0, np.clip((spot.cutoff - theta) / (spot.cutoff - spot.beam), 0, 1))
    expect = 0.6 / np.pi * np.array([2, 3, 4.0]) * (fall * cos / r**2)[:, None]
    img = res.image.reshape(-1, 3)
    np.testing.assert_allclose(img, expect, rtol=1e-4, atol=1e-6 * expect.max())
    centre = 16 * 33 + 16
    assert img[centre, 1] == pytest.approx(0.6 / np.pi * 3, rel=1e-5)  # on the axis, r = 1
    outside = theta > spot.cutoff + 0.01
    ramp = (theta > spot.beam + 0.01) & (theta < spot.cutoff - 0.01)
    assert outside.sum() > 100 and np.all(img[outside] == 0)
    assert ramp.sum() > 50 and np.all(img[ramp] > 0) and np.all(img[ramp] < expect[centre] * 1.0)
    assert "-DAIC_SPOT_VPLS" in res.stats["features"]["kernel_flags"]


def test_spot_light_paths_carry_its_power():
    """Bounce VPLs of a spot over a plane carry the flux the plane receives: the sum of their
    weights times pi / rho is the spot's power falling on the plane (all of it: cone < 90 deg)."""
    spot = SpotLight((0, 0, 0.5), (0, 0, -1), (1, 1, 1), cutoff=math.radians(30), beam=math.radians(10))
    scene = plane_scene(albedo=0.5, half=50.0, spot_lights=(spot,)).replace(max_depth=3)
    job = prepare_frame(scene, RenderSettings(vpls=20000, vpl_seed=1))
    try:
        v = job.vpls
        flux = v.weight[v.depth == 1, 1].astype(np.float64).sum() * np.pi / 0.5
        # power = I x solid angle of the profile; standard error from the per-path spread
        per_path = np.zeros(v.paths)
        per_path[: (v.depth == 1).sum()] = v.weight[v.depth == 1, 1] * v.paths * np.pi / 0.5
        se = per_path.std() / np.sqrt(v.paths)
        assert flux == pytest.approx(spot.solid_angle, abs=4 * se)
        assert abs(spot.solid_angle - 2 * np.pi * (1 - np.cos(math.radians(30)))) > 10 * se  # the ramp matters
    finally:
        job.tracer.close()


def test_spot_solid_angle_closed_form():
    spot = SpotLight((0, 0, 0), (0, 0, 1), (1, 1, 1), cutoff=1.0, beam=0.4)
    th = np.linspace(0, np.pi, 200001)
    numeric = np.trapezoid(2 * np.pi * spot.falloff(np.cos(th)) * np.sin(th), th)
    assert spot.solid_angle == pytest.approx(numeric, rel=1e-6)
    hard = SpotLight((0, 0, 0), (0, 0, 1), (1, 1, 1), cutoff=1.0, beam=1.0)
    assert hard.solid_angle == pytest.approx(2 * np.pi * (1 - np.cos(1.0)), rel=1e-12)


def test_directional_light_on_a_plane_and_its_shadow():
    """L = (rho / pi) E cos(theta) everywhere the sun is not blocked, and exactly 0 in the
    shadow of a square occluder, displaced along the light's direction."""
    d = np.array([0.8, -0.2, -1.0])
    sun = DirectionalLight(d, (1, 2, 3))
    scene = plane_scene(albedo=0.6, res=41, occluder=((0, 0, 1.0), 0.25), directional_lights=(sun,))
    res = aic_cl.render(scene, vpls=7, clamp_mode="rmin", clamp=0.3)  # the bound never applies to the sun
    img = res.image.reshape(-1, 3)
    cos = 1 / np.linalg.norm(d)
    lit_value = 0.6 / np.pi * np.array([1, 2, 3.0]) * cos
    p = plane_points(scene)
    # shadow of the square |x|, |y| < 0.25 at z = 1: shifted by 1 * (dx, dy) / |dz|
    sx, sy = p[:, 0] - 0.8, p[:, 1] + 0.2
    seen_occ = (np.abs(p[:, 0]) < 0.25 * 3 / 2 + 0.02) & (np.abs(p[:, 1]) < 0.25 * 3 / 2 + 0.02)
    shadow = (np.abs(sx) < 0.23) & (np.abs(sy) < 0.23) & ~seen_occ
    lit = ((np.abs(sx) > 0.27) | (np.abs(sy) > 0.27)) & ~seen_occ
    assert shadow.sum() > 20 and np.all(img[shadow] == 0)
    np.testing.assert_allclose(img[lit], np.broadcast_to(lit_value, img[lit].shape), rtol=1e-5)
    flags = res.stats["features"]["kernel_flags"]
    assert "-DAIC_DIRECTIONAL_VPLS" in flags and "-DAIC_OMNI_VPLS" not in flags and "-DAIC_SPOT_VPLS" not in flags


def _square_form_factor(h, c):
    """Form factor from a point to a parallel square of half-size h centred at height c above it."""
    a = h / c
    x = a / np.sqrt(1 + a * a)
    return 4 * (1 / (2 * np.pi)) * 2 * x * np.arctan(a / np.sqrt(1 + a * a))


def _estimate_at(scene, vpls, vpl_seed, point):
    """The VPL estimate of the radiance (green) at the upward plane point ``point`` and its
    standard error over the light paths."""
    job = prepare_frame(scene, RenderSettings(vpls=vpls, vpl_seed=vpl_seed))
    try:
        p = np.asarray([point], np.float64)
        rec = Receivers(p, [[0, 0, 1]], p + [0, 0, job.tracer.eps], [[0.6 / np.pi] * 3], [0])
        v = job.vpls
        g = contrib.vpl_term_np(rec.position, rec.normal, v, job.clamp)
        vis = job.visibility(rec, g)[0]
        per = g[0] * vis * v.weight[:, 1] * rec.brdf[0, 1] * v.paths
    finally:
        job.tracer.close()
    return per.mean(), per.std() / np.sqrt(v.paths)


@pytest.mark.parametrize("occluded", [False, True])
def test_constant_environment_on_an_open_plane(occluded):
    """A constant sky over an upward plane: L = rho L_env (1 - F) at the plane's centre, F the
    form factor of a black square occluder centred above it (0 without one), within 4
    standard errors of the VPL estimate; the reference image has that estimate; camera rays
    that miss the plane see L_env."""
    env = EnvironmentLight(radiance=(0.5, 1.0, 2.0))
    occ = ((0, 0, 0.4), 0.3) if occluded else None
    scene = plane_scene(albedo=0.6, res=17, half=1.0, occluder=occ, environment=env)
    f = _square_form_factor(0.3, 0.4) if occluded else 0.0
    expect = 0.6 * 1.0 * (1 - f)
    mean, se = _estimate_at(scene, 8192, 3, (0, 0, 0))
    assert abs(mean - expect) < 4 * se, (mean, expect, se)
    assert se < 0.03 * expect  # the test has power: a 12 % error fails it
    res = aic_cl.render(scene, vpls=8192, vpl_seed=3)
    img = res.image.reshape(-1, 3)
    if not occluded:  # the centre pixel sees the point (0, 0, 0)
        assert img[8 * 17 + 8, 1] == pytest.approx(mean, rel=1e-4)
    # plane half-size 1 seen from height 3 with fov 60 (+-1.73): the corners see the sky
    assert np.allclose(img[0], [0.5, 1.0, 2.0])
    flags = res.stats["features"]["kernel_flags"]
    assert "-DAIC_DIRECTIONAL_VPLS" in flags and "-DAIC_OMNI_VPLS" not in flags

# }}}


# {{{ environment sampling

def test_env_sampling_follows_the_luminance_chi_square():
    """Cells drawn in proportion to their probabilities (chi-square, 2e5 draws, p > 1e-4), and
    those probabilities proportional to the cells' corner luminance times solid angle."""
    rot = np.eye(4)
    rot[:3, :3] = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]
    env = EnvironmentLight(image=random_envmap(), to_world=rot)
    s = EnvSampler(env)
    n = 200_000
    w, pdf = s.sample(np.random.default_rng(1).random((n, 3)))
    counts = np.bincount(s.cell_of(w), minlength=s.cell_p.size)
    expect = s.cell_p * n
    ok = expect > 5
    chi2 = ((counts[ok] - expect[ok]) ** 2 / expect[ok]).sum()
    assert stats.chi2.sf(chi2, ok.sum() - 1) > 1e-4
    assert counts[~ok].sum() <= max(5 * (~ok).sum(), 10)
    # a wrong distribution fails the same test: uniform over the cells
    wrong = np.full(s.cell_p.size, n / s.cell_p.size)
    assert stats.chi2.sf(((counts - wrong) ** 2 / wrong).sum(), s.cell_p.size - 1) < 1e-12
    y = env.image.astype(np.float64) @ contrib.LUMINANCE
    corner = 0.25 * (y[:-1] + y[1:] + np.roll(y[:-1], -1, 1) + np.roll(y[1:], -1, 1))
    np.testing.assert_allclose(s.cell_p, (corner * s.cell_omega[:, None]).ravel() / (corner * s.cell_omega[:, None]).sum())
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1, rtol=1e-12)


def test_env_pdf_is_consistent_and_the_estimator_unbiased():
    """pdf(w) of a drawn direction is the pdf it was drawn with; the pdf integrates to one;
    E[L(w) / pdf(w)] is the integral of L over the sphere (against a fine quadrature)."""
    env = EnvironmentLight(image=random_envmap(seed=2))
    s = EnvSampler(env)
    n = 200_000
    w, pdf = s.sample(np.random.default_rng(2).random((n, 3)))
    np.testing.assert_allclose(s.pdf(w), pdf, rtol=1e-9)
    # quadrature over (theta, phi)
    th = (np.arange(420) + 0.5) * np.pi / 420
    ph = (np.arange(840) + 0.5) * 2 * np.pi / 840
    T, P = np.meshgrid(th, ph, indexing="ij")
    v = np.stack([np.sin(T) * np.sin(P), np.cos(T), -np.sin(T) * np.cos(P)], -1).reshape(-1, 3)
    dw = (np.sin(T) * (np.pi / 420) * (2 * np.pi / 840)).ravel()
    assert (s.pdf(v) * dw).sum() == pytest.approx(1.0, rel=1e-3)
    integral = (env.eval(v) * dw[:, None]).sum(axis=0)
    est = env.eval(w) / pdf[:, None]
    se = est.std(axis=0) / np.sqrt(n)
    assert np.all(np.abs(est.mean(axis=0) - integral) < 4 * se + 1e-3 * integral)
    # every direction with light has a positive pdf
    lit = env.eval(v) @ contrib.LUMINANCE > 0
    assert np.all(s.pdf(v)[lit] > 0)


def test_env_lat_long_mapping():
    """Mitsuba 3's convention: +y is row 0, u = atan2(x, -z) / 2 pi, columns at u W - 1/2."""
    img = np.zeros((5, 8, 3), np.float32)
    img[0] = 1.0                      # the pole +y
    img[2, 4] = (0, 2, 0)             # horizon, u = 4.5 / 8: atan2(x, -z) = 2 pi 4.5 / 8
    env = EnvironmentLight(image=img)
    assert np.allclose(env.eval([[0, 1, 0]]), 1.0)
    phi = 2 * np.pi * 4.5 / 8
    assert np.allclose(env.eval([[np.sin(phi), 0, -np.cos(phi)]]), [0, 2, 0])
    assert np.allclose(env.eval([[0, -1, 0]]), 0.0)
    rot = np.eye(4)
    rot[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # map +y to world +z
    assert np.allclose(EnvironmentLight(image=img, to_world=rot).eval([[0, 0, 1]]), 1.0)

# }}}


# {{{ kernels against their twins

def _unit(a):
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def _mixed_vpls(m, seed):
    """Surface, point, spot and directional VPLs mixed at random."""
    rng = np.random.default_rng(seed)
    kind = rng.integers(0, 4, m)
    cut = rng.uniform(0.2, 1.5, m)
    beam = cut * rng.uniform(0, 1, m)
    width = cut - beam
    spot = np.where((kind == 2)[:, None], np.stack([np.cos(cut), np.cos(beam), cut, np.where(width > 0, 1 / width, 0)], 1),
                    0.0)
    q = rng.random((m, 3))
    return VPLs(q, _unit(rng.standard_normal((m, 3))), q, rng.random((m, 3)) * 10 ** rng.uniform(-2, 2, (m, 1)),
                (kind == 1) | (kind == 2), np.zeros(m), spot=spot, directional=kind == 3, radius=2.0)


@pytest.mark.parametrize("n, m", [(1, 1), (7, 1003), (1003, 7), (64, 257)])
@pytest.mark.parametrize("clamp", [Clamp("rmin", 0.05), Clamp("gmax", 10.0), Clamp("none")], ids=lambda c: c.mode)
def test_light_kind_kernels_match_twins(ctx_factory, n, m, clamp):
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(n + 31 * m)
    pts = Receivers(rng.random((n, 3)), _unit(rng.standard_normal((n, 3))), rng.random((n, 3)),
                    rng.random((n, 3)) / np.pi, np.arange(n))
    vpls = _mixed_vpls(m, seed=n * 3 + m)
    dv = contrib.DeviceVPLs(queue, vpls, clamp)
    assert ("-DAIC_SPOT_VPLS" in dv.flags) == vpls.has_spot
    assert ("-DAIC_DIRECTIONAL_VPLS" in dv.flags) == vpls.has_directional
    lum, lum_np = contrib.contrib_lum(queue, pts, dv), contrib.contrib_lum_np(pts, vpls, clamp)
    d = vpls.position[None].astype(np.float64) - pts.position[:, None]
    r2 = (d * d).sum(-1)
    g_mag = np.where(vpls.directional[None], 1.0, 1 / np.maximum(r2, 0.05**2 if clamp.mode == "rmin" else 1e-12))
    if clamp.mode == "gmax":
        g_mag = np.where(vpls.directional[None], 1.0, np.minimum(1 / r2, 10.0))
    cond = g_mag * np.einsum("jc,ic,c->ij", vpls.weight.astype(np.float64), pts.brdf, contrib.LUMINANCE)
    # the spot ramp adds acos in float32: 1e-4 of the magnitude there, 1e-5 elsewhere
    tol = np.where(vpls.is_spot[None], 1e-4, 1e-5) * cond + 1e-37
    close = np.abs(lum - lum_np) <= tol
    assert close.mean() > 0.999 and np.all(np.abs(lum - lum_np) <= 10 * tol + 1e-3 * cond * vpls.is_spot[None])
    vis = np.random.default_rng(m).random((n, m)) < 0.6
    s, s_np = contrib.contrib_visible_sum(queue, pts, dv, vis), contrib.contrib_visible_sum_np(pts, vpls, clamp, vis)
    bound = 1e-4 * ((g_mag * vis) @ vpls.weight.astype(np.float64)) * pts.brdf + 1e-37
    np.testing.assert_array_less(np.abs(s - s_np), bound)
    radius = rng.uniform(0, 0.2, n)
    b, b_np = contrib.contrib_bound_lum(queue, pts, radius, dv), contrib.contrib_bound_lum_np(pts, radius, vpls, clamp)
    assert (np.abs(b - b_np) <= 1e-4 * np.maximum(b, b_np) + 1e-30).mean() > 0.999


def test_bound_holds_for_spot_and_directional_vpls():
    """Every receiver in a cache point's sphere, with its normal in the cone, gets at most the bound."""
    rng = np.random.default_rng(4)
    clamp = Clamp("rmin", 0.02)
    v = _mixed_vpls(2000, seed=5)
    vpls = VPLs(v.position * 4 - 2, v.normal, v.ray_target, v.weight, v.omni, v.depth, spot=v.spot,
                directional=v.directional, radius=2.0)
    bound, actual = bound_and_region_values(rng, vpls, clamp)
    assert np.all(actual <= bound[None] * (1 + 1e-9))
    for sel in (vpls.is_spot, vpls.directional):
        assert (actual[:, sel] > 0).any() and (bound[sel] < bound[sel].max()).any()

# }}}


# {{{ flags, the window room, unbiasedness

def test_each_kind_is_compiled_in_only_when_present():
    spot = SpotLight((0, 0, 1.0), (0, 0, -1), (1, 1, 1))
    sun = DirectionalLight((0, 0, -1), (1, 1, 1))
    cases = {
        "spot": ({"spot_lights": (spot,)}, {"-DAIC_SPOT_VPLS", "-DAIC_OMNI_VPLS"}, {"-DAIC_DIRECTIONAL_VPLS"}),
        "sun": ({"directional_lights": (sun,)}, {"-DAIC_DIRECTIONAL_VPLS"}, {"-DAIC_SPOT_VPLS", "-DAIC_OMNI_VPLS"}),
        "sky": ({"environment": EnvironmentLight(radiance=(1, 1, 1))}, {"-DAIC_DIRECTIONAL_VPLS"},
                {"-DAIC_SPOT_VPLS", "-DAIC_OMNI_VPLS"}),
        "point": ({"point_lights": (PointLight((0, 0, 1), (1, 1, 1)),)}, {"-DAIC_OMNI_VPLS"},
                  {"-DAIC_SPOT_VPLS", "-DAIC_DIRECTIONAL_VPLS"}),
    }
    for name, (lights, has, lacks) in cases.items():
        res = aic_cl.render(plane_scene(res=4, **lights), vpls=16)
        flags = set(res.stats["features"]["kernel_flags"])
        assert has <= flags and not (lacks & flags), (name, flags)
    f = aic_cl.render(plane_scene(res=4, environment=EnvironmentLight(radiance=(1, 1, 1))), vpls=4).stats["features"]
    assert f["environment"] == "constant" and not f["spot_lights"] and not f["directional_lights"]


def test_window_room_sun_patch():
    """Direct sun through the ceiling window: the floor inside the window's projection gets
    (rho / pi) E cos exactly, the floor outside it nothing (max_depth 2)."""
    d = np.array([0.3, 0.2, -1.0])
    scene = window_room(res=32, max_depth=2, sun=DirectionalLight(d, (2, 2, 2)))
    job = prepare_frame(scene, RenderSettings(vpls=8))
    try:
        rec = job.receivers
    finally:
        job.tracer.close()
    img = aic_cl.render(scene, vpls=8).image.reshape(-1, 3)
    floor = np.abs(rec.position[:, 2] + 1) < 1e-5
    # floor point p is lit when p - 2 (dx, dy) / |dz| lies in the window
    sx, sy = rec.position[:, 0] - 2 * 0.3, rec.position[:, 1] - 2 * 0.2
    inside = floor & (np.abs(sx) < WINDOW - 0.02) & (np.abs(sy) < WINDOW - 0.02)
    outside = floor & ((np.abs(sx) > WINDOW + 0.02) | (np.abs(sy) > WINDOW + 0.02))
    assert inside.sum() > 10 and outside.sum() > 100
    np.testing.assert_allclose(img[rec.pixel[inside]], 0.6 / np.pi * 2 / np.linalg.norm(d), rtol=1e-5)
    assert np.all(img[rec.pixel[outside]] == 0)


@pytest.mark.parametrize("method", ["uniform", "aic"])
def test_sampled_methods_are_unbiased_in_the_window_room(method):
    """Sun and sky through a window with one bounce: the mean of 16 independent renders matches
    the reference per 4x4 block of pixels and in the image mean (the t test of tests/_stats.py,
    as in test_methods)."""
    scene = window_room(res=16, max_depth=3, sun=DirectionalLight((0.3, 0.2, -1), (3, 3, 3)),
                        environment=EnvironmentLight(image=random_envmap(h=6, w=12)))
    ref = aic_cl.render(scene, vpls=300).image
    imgs = np.stack([aic_cl.render(scene, method=method, vpls=300, cache_points=24, spp=16, seed=s).image
                     for s in range(16)])
    assert_mean_matches_reference(imgs, ref)

# }}}


def test_reference_cache_key_sees_the_new_lights():
    """aic-compare's cached references are keyed by the scene content: a changed sun, spot or
    sky gives another key."""
    from aic_cl.report.plan import _digest_scene
    sun = DirectionalLight((0, 0, -1), (1, 1, 1))
    base = plane_scene(res=4, directional_lights=(sun,))
    keys = {_digest_scene(base),
            _digest_scene(base.replace(directional_lights=(DirectionalLight((0, 0, -1), (1, 1, 1.01)),))),
            _digest_scene(base.replace(spot_lights=(SpotLight((0, 0, 1), (0, 0, -1), (1, 1, 1)),))),
            _digest_scene(base.replace(environment=EnvironmentLight(radiance=(1, 1, 1)))),
            _digest_scene(base.replace(environment=EnvironmentLight(image=random_envmap())))}
    assert len(keys) == 5
