"""The contribution kernels against their float64 numpy twins, at awkward sizes."""

import numpy as np
import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl as pytest_generate_tests  # noqa: F401

from aic_cl import contrib
from aic_cl.points import Clamp, Receivers, VPLs

from _scenes import bound_and_region_values

CLAMPS = [Clamp("rmin", 0.05), Clamp("gmax", 10.0), Clamp("none")]


def _unit(a):
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def _random_sets(n, m, omni_fraction, seed):
    rng = np.random.default_rng(seed)
    pts = Receivers(rng.random((n, 3)), _unit(rng.standard_normal((n, 3))), rng.random((n, 3)),
                    rng.random((n, 3)) / np.pi, np.arange(n))
    vpls = VPLs(rng.random((m, 3)), _unit(rng.standard_normal((m, 3))), rng.random((m, 3)),
                rng.random((m, 3)) * 10 ** rng.uniform(-3, 3, (m, 1)), rng.random(m) < omni_fraction, np.zeros(m))
    return pts, vpls


def _magnitude(pts, vpls, clamp):
    """|C_ij| with both cosines replaced by 1: the scale of float32 rounding in C_ij."""
    d = vpls.position[None].astype(np.float64) - pts.position[:, None]
    r2 = (d * d).sum(-1)
    if clamp.mode == "rmin":
        g = 1 / np.maximum(r2, clamp.value**2)
    elif clamp.mode == "gmax":
        g = np.minimum(1 / r2, clamp.value)
    else:
        g = 1 / r2
    return g


@pytest.mark.parametrize("n, m", [(1, 1), (1, 257), (255, 1), (256, 255), (257, 1019), (13, 4099)])
@pytest.mark.parametrize("clamp", CLAMPS, ids=lambda c: c.mode)
@pytest.mark.parametrize("omni", [0.0, 0.3])
def test_kernels_match_twins(ctx_factory, n, m, clamp, omni):
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _random_sets(n, m, omni, seed=n * 7919 + m)
    dv = contrib.DeviceVPLs(queue, vpls, clamp)
    assert ("-DAIC_OMNI_VPLS" in dv.flags) == vpls.has_omni
    lum = contrib.contrib_lum(queue, pts, dv)
    lum_np = contrib.contrib_lum_np(pts, vpls, clamp)
    assert lum.shape == (n, m) and lum.dtype == np.float32
    # float32 rounding of the cosines is relative to |n||d|, not to n.d: bound the error by
    # 1e-5 (about 100 float32 ulps) of the entry's magnitude with both cosines set to 1
    g_mag = _magnitude(pts, vpls, clamp)
    cond = g_mag * np.einsum("jc,ic,c->ij", vpls.weight.astype(np.float64), pts.brdf, contrib.LUMINANCE)
    np.testing.assert_array_less(np.abs(lum - lum_np), 1e-5 * cond + 1e-37)

    vis = np.random.default_rng(m).random((n, m)) < 0.6
    s = contrib.contrib_visible_sum(queue, pts, dv, vis)
    s_np = contrib.contrib_visible_sum_np(pts, vpls, clamp, vis)
    assert s.shape == (n, 3)
    # each term is rounded as above; the sum is accumulated in double
    bound = 1e-5 * ((g_mag * vis) @ vpls.weight.astype(np.float64)) * pts.brdf + 1e-37
    np.testing.assert_array_less(np.abs(s - s_np), bound)


def test_facing_and_coincident_points_contribute_nothing(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    # receiver at the origin facing +z; VPLs: above facing down (lit), above facing up
    # (faces away), below (behind the receiver), exactly at the receiver (coincident)
    pts = Receivers([[0, 0, 0]], [[0, 0, 1]], [[0, 0, 0]], [[1 / np.pi] * 3], [0])
    q = [[0, 0, 1], [0, 0, 1], [0, 0, -1], [0, 0, 0]]
    m = [[0, 0, -1], [0, 0, 1], [0, 0, 1], [0, 0, -1]]
    vpls = VPLs(q, m, q, np.ones((4, 3)), np.zeros(4, bool), np.zeros(4))
    for clamp in CLAMPS:
        lum = contrib.contrib_lum(queue, pts, contrib.DeviceVPLs(queue, vpls, clamp))[0]
        assert np.all(np.isfinite(lum))
        assert lum[0] == pytest.approx(1 / np.pi, rel=1e-6)
        assert lum[1] == lum[2] == lum[3] == 0


def test_occluded_pairs_add_nothing_to_the_visible_sum(ctx_factory):
    """An occluded pair contributes nothing, whatever its terms: an occluded VPL with an
    infinite weight leaves the receiver's sum that of its visible VPLs (skipping the pair
    and adding 0 * inf are not the same)."""
    queue = cl.CommandQueue(ctx_factory())
    pts = Receivers([[0, 0, 0], [1, 0, 0]], [[0, 0, 1], [0, 0, 1]], [[0, 0, 0], [1, 0, 0]],
                    [[1 / np.pi] * 3] * 2, [0, 1])
    q = [[0, 0, 1], [0.5, 0, 1]]
    weight = np.array([[1.0, 2.0, 3.0], [np.inf, 1.0, np.inf]], np.float32)
    vpls = VPLs(q, [[0, 0, -1]] * 2, q, weight, np.zeros(2, bool), np.zeros(2))
    vis = np.array([[1, 0], [1, 0]], np.uint8)
    for clamp in CLAMPS:
        dv = contrib.DeviceVPLs(queue, vpls, clamp)
        s = contrib.contrib_visible_sum(queue, pts, dv, vis)
        only = contrib.contrib_visible_sum(queue, pts, contrib.DeviceVPLs(queue, vpls.take([0]), clamp),
                                           vis[:, :1].copy())
        assert np.all(np.isfinite(s))
        assert np.array_equal(s.view(np.uint32), only.view(np.uint32))


def test_clamp_bounds_the_geometry_term(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    d = np.array([1e-4, 1e-2, 0.05, 0.2, 1.0])
    pts = Receivers(np.zeros((1, 3)), [[0, 0, 1]], np.zeros((1, 3)), np.ones((1, 3)), [0])
    q = np.stack([np.zeros_like(d), np.zeros_like(d), d], axis=1)
    vpls = VPLs(q, np.tile([0, 0, -1.0], (5, 1)), q, np.ones((5, 3)), np.zeros(5, bool), np.zeros(5))
    g_rmin = contrib.contrib_lum(queue, pts, contrib.DeviceVPLs(queue, vpls, Clamp("rmin", 0.1)))[0]
    np.testing.assert_allclose(g_rmin, 1 / np.maximum(d, 0.1) ** 2, rtol=1e-6)
    g_gmax = contrib.contrib_lum(queue, pts, contrib.DeviceVPLs(queue, vpls, Clamp("gmax", 50.0)))[0]
    np.testing.assert_allclose(g_gmax, np.minimum(1 / d**2, 50.0), rtol=1e-6)


def test_visibility_shape_is_checked(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _random_sets(3, 5, 0.0, 0)
    dv = contrib.DeviceVPLs(queue, vpls, Clamp("none"))
    with pytest.raises(ValueError, match="visibility shape"):
        contrib.contrib_visible_sum(queue, pts, dv, np.ones((5, 3), bool))


@pytest.mark.parametrize("n, m", [(1, 1), (257, 1019), (31, 4099)])
@pytest.mark.parametrize("clamp", CLAMPS, ids=lambda c: c.mode)
def test_bound_kernel_matches_twin(ctx_factory, n, m, clamp):
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _random_sets(n, m, 0.3, seed=n + m)
    radius = np.random.default_rng(n).uniform(0, 0.2, n)
    dv = contrib.DeviceVPLs(queue, vpls, clamp)
    b = contrib.contrib_bound_lum(queue, pts, radius, dv)
    b_np = contrib.contrib_bound_lum_np(pts, radius, vpls, clamp)
    # acos/asin/cos in float32: 1e-4 relative; an entry may flip to zero only at a cosine of ~0
    close = np.abs(b - b_np) <= 1e-4 * np.maximum(b, b_np) + 1e-30
    assert close.mean() > 0.999
    assert np.all(np.isfinite(b)) and b.min() >= 0


@pytest.mark.parametrize("n, m", [(1, 1), (3, 2), (1, 257), (255, 3), (257, 1019), (13, 4099)])
@pytest.mark.parametrize("clamp", CLAMPS, ids=lambda c: c.mode)
def test_four_vpls_per_item_are_the_scalar_kernels(ctx_factory, n, m, clamp):
    """``contrib_lum4`` and ``contrib_bound_lum4`` (float4 lanes, the default of builds
    without per-VPL kinds) give the scalar kernels' bits: at quad tails (m not a multiple of
    4), for VPLs on a receiver, inside its region, at grazing angles and in every direction."""
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(n * 7 + m)
    pts, vpls = _random_sets(n, m, 0.0, seed=n + 3 * m)
    pos = vpls.position.copy()
    normal = vpls.normal.copy()
    k = min(n, m)
    pos[:k:3] = pts.position[:k:3]  # VPLs on receivers: distance 0
    pos[1:k:3] = pts.position[1:k:3] + 1e-3 * rng.standard_normal((len(range(1, k, 3)), 3))  # inside the region
    if m > 4:  # grazing: a VPL normal perpendicular to the direction to receiver 0
        d = pos[4] - pts.position[0]
        normal[4] = _unit(np.cross(d, rng.standard_normal(3))[None])[0]
    vpls = VPLs(pos, normal, vpls.ray_target, vpls.weight, vpls.omni, vpls.depth)
    radius = rng.uniform(0, 0.2, n)
    radius[::5] = 0.0
    dv = contrib.DeviceVPLs(queue, vpls, clamp)
    assert contrib.quad_build(dv)
    for launch in (lambda **kw: contrib.contrib_lum(queue, pts, dv, **kw),
                   lambda **kw: contrib.contrib_bound_lum(queue, pts, radius, dv, **kw)):
        quad, scalar = launch(), launch(quad=False)
        assert quad.shape == (n, m)
        np.testing.assert_array_equal(quad.view(np.int32), scalar.view(np.int32))
        assert np.count_nonzero(quad) > 0 or n * m < 8  # (1, 1), (3, 2): every VPL sits on a receiver


def test_the_four_vpl_kernels_are_built_only_without_per_vpl_kinds(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _random_sets(3, 6, 0.5, 1)
    dv = contrib.DeviceVPLs(queue, vpls, Clamp("rmin", 0.05))
    assert not contrib.quad_build(dv)
    with pytest.raises(ValueError, match="four-VPL kernels"):
        contrib.contrib_bound_lum(queue, pts, np.ones(3), dv, quad=True)
    with pytest.raises(ValueError, match="four-VPL kernels"):
        contrib.contrib_lum(queue, pts, dv, quad=True)


def test_bound_holds_over_the_region():
    """Every receiver in the sphere, with its normal within the cone, gets at most the bound."""
    rng = np.random.default_rng(3)
    clamp = Clamp("rmin", 0.02)
    _, vpls = _random_sets(1, 2000, 0.2, seed=9)
    vpls = vpls.take(slice(None))
    vpls = type(vpls)(vpls.position * 4 - 2, vpls.normal, vpls.ray_target, vpls.weight, vpls.omni, vpls.depth)
    bound, actual = bound_and_region_values(rng, vpls, clamp)
    assert np.all(actual <= bound[None] * (1 + 1e-9))
    assert (bound > 0).sum() < 2000  # the bound is not trivially everything


def test_bound_cone_literals_are_the_devices_cos_and_sin(ctx_factory):
    """cl/contrib.cl writes cos and sin of AIC_BOUND_CONE as literals (so no call keeps the
    bound kernel scalar); they must be the bits the device's own cos and sin give."""
    import pyopencl.array as cla

    from aic_cl import opencl

    ctx = ctx_factory()
    queue = cl.CommandQueue(ctx)
    src = """
    #include "geometry.h"
    #include "contrib.cl"
    __kernel void cone_constants(__global float *out, const float w)
    { out[0] = cos(w); out[1] = sin(w); out[2] = AIC_BOUND_COS; out[3] = AIC_BOUND_SIN; out[4] = AIC_BOUND_CONE; }
    """
    # contrib.cl defines the literals next to AIC_BOUND_CONE; w, the host's cone, is passed at
    # run time so that the device computes cos and sin rather than the compiler
    prg = cl.Program(ctx, src).build(options=["-I", opencl.cl_dir()])
    out = cla.empty(queue, (5,), np.float32)
    w = np.float32(contrib.BOUND_CONE)
    prg.cone_constants(queue, (1,), None, out.data, w)
    c, s, c_lit, s_lit, cone = out.get()
    assert cone == w  # the kernel's cone is the host's, so the literals below are its cos and sin
    assert c.view(np.uint32) == c_lit.view(np.uint32) and s.view(np.uint32) == s_lit.view(np.uint32)


def _with_depths(pts, vpls, rng, max_depth=4):
    """``pts`` and ``vpls`` with random VPL depths 0 .. max_depth - 2 and receiver limits
    0 .. max_depth - 2 (a chain's limits: max_depth - k - 1 for k = 1 .. max_depth - 1)."""
    import dataclasses
    depth = rng.integers(0, max_depth - 1, len(vpls))
    limit = rng.integers(0, max_depth - 1, len(pts))
    return dataclasses.replace(pts, vpl_depth_max=limit), dataclasses.replace(vpls, depth=depth)


@pytest.mark.parametrize("n, m", [(1, 1), (1, 257), (255, 3), (257, 1019), (13, 4099)])
@pytest.mark.parametrize("clamp", CLAMPS, ids=lambda c: c.mode)
@pytest.mark.parametrize("glossy", [False, True])
def test_depth_limit_kernels_match_twins(ctx_factory, n, m, clamp, glossy):
    """AIC_DEPTH_LIMIT: the contribution, visible-sum and bound kernels against their twins for
    receivers with VPL depth limits; a pair past the limit is exactly 0, the others are the
    build without limits' values."""
    from test_glossy import _glossy_sets
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(n * 31 + m)
    base, vpls = (_glossy_sets if glossy else _random_sets)(n, m, 0.3, seed=n + 7 * m)
    pts, vpls = _with_depths(base, vpls, rng)
    ok = contrib.depth_mask_np(pts, vpls)
    assert ok.any() and (~ok).any() or n * m < 4
    feats = {**contrib.kernel_features(clamp, vpls), "omni_vpls": True}
    dv = contrib.DeviceVPLs(queue, vpls, clamp, {**feats, "depth_limit": True})
    plain = contrib.DeviceVPLs(queue, vpls, clamp, feats)
    assert "-DAIC_DEPTH_LIMIT" in dv.flags and "-DAIC_DEPTH_LIMIT" not in plain.flags
    lum = contrib.contrib_lum(queue, pts, dv)
    lum_np = contrib.contrib_lum_np(pts, vpls, clamp)
    assert np.all(lum[~ok] == 0) and np.all(lum_np[~ok] == 0)
    np.testing.assert_allclose(lum, lum_np, rtol=1e-4, atol=1e-6 * np.abs(lum_np).max() + 1e-37)
    np.testing.assert_allclose(lum[ok], contrib.contrib_lum(queue, base, plain)[ok], rtol=1e-6, atol=1e-37)

    vis = rng.random((n, m)) < 0.6
    s = contrib.contrib_visible_sum(queue, pts, dv, vis)
    np.testing.assert_allclose(s, contrib.contrib_visible_sum_np(pts, vpls, clamp, vis), rtol=1e-4,
                               atol=1e-6 * np.abs(lum_np).sum(axis=1).max() + 1e-37)
    np.testing.assert_allclose(s, contrib.contrib_visible_sum(queue, base, plain, vis & ok), rtol=1e-5, atol=1e-30)

    radius = rng.uniform(0.0, 0.2, n).astype(np.float32)
    b = contrib.contrib_bound_lum(queue, pts, radius, dv)
    b_np = contrib.contrib_bound_lum_np(pts, radius, vpls, clamp)
    assert np.all(b[~ok] == 0) and np.all(b_np[~ok] == 0)
    np.testing.assert_allclose(b[ok], contrib.contrib_bound_lum(queue, base, radius, plain)[ok], rtol=1e-6, atol=1e-37)


def test_depth_limits_need_their_build(ctx_factory):
    """Receivers with limits in a build without ``depth_limit`` are refused (the build would
    ignore them); receivers without limits in a ``depth_limit`` build take every VPL."""
    queue = cl.CommandQueue(ctx_factory())
    base, vpls = _random_sets(9, 33, 0.0, 4)
    pts, vpls = _with_depths(base, vpls, np.random.default_rng(1))
    clamp = Clamp("rmin", 0.05)
    with pytest.raises(ValueError, match="depth_limit"):
        contrib.contrib_lum(queue, pts, contrib.DeviceVPLs(queue, vpls, clamp))
    forced = contrib.DeviceVPLs(queue, vpls, clamp, {**contrib.kernel_features(clamp, vpls), "depth_limit": True})
    np.testing.assert_array_equal(contrib.contrib_lum(queue, base, forced),
                                  contrib.contrib_lum(queue, base, contrib.DeviceVPLs(queue, vpls, clamp)))
