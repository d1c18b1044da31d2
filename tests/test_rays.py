"""Shadow-ray batches built on the device against their twins and against Tracer.visible."""

import numpy as np
import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl as pytest_generate_tests  # noqa: F401

import aic_cl
from aic_cl.embree import Tracer
from aic_cl.rays import RayBuilder, pair_rays_np, sample_rays_np

from _scenes import glossy_scene, ic_sampling, light_kinds_room, occluded_scene


def _ends(n, m, seed, eps):
    rng = np.random.default_rng(seed)
    a = (rng.random((n, 3)) * 4 - 2).astype(np.float32)
    b = (rng.random((m, 3)) * 4 - 2).astype(np.float32)
    if n and m:
        b[0] = a[0] + np.float32(eps) * 0.5  # an end closer than eps: counts as visible, no ray
    return a, b


def _same(batch, twin):
    for name in ("origin", "direction", "tfar", "wanted"):
        np.testing.assert_array_equal(getattr(batch, name), getattr(twin, name), err_msg=name)


@pytest.mark.parametrize("n, m", [(1, 1), (7, 1), (1, 65), (63, 130), (257, 1031)])
def test_pair_rays_match_twin_bitwise(ctx_factory, n, m):
    queue = cl.CommandQueue(ctx_factory())
    eps = 1e-4
    a, b = _ends(n, m, n * 31 + m, eps)
    lum = np.random.default_rng(m).random((n, m)).astype(np.float32)
    lum[lum < 0.3] = 0.0
    rb = RayBuilder(queue, b, eps)
    got = rb.pairs(a, lum)
    _same(got, pair_rays_np(a, b, lum, eps))
    assert got.origin.shape == (n * m, 3) and got.tfar.dtype == np.float32
    assert np.all(got.tfar[~got.wanted] == -1)


@pytest.mark.parametrize("count, spp, i0", [(1, 1, 0), (5, 3, 2), (129, 8, 11), (1000, 7, 3)])
def test_sample_rays_match_twin_bitwise(ctx_factory, count, spp, i0):
    queue = cl.CommandQueue(ctx_factory())
    eps = 1e-4
    a, b = _ends(i0 + count, 97, count + spp, eps)
    j = np.random.default_rng(count).integers(-1, 97, (count, spp)).astype(np.int32)
    rb = RayBuilder(queue, b, eps)
    rb.set_origins(a)
    _same(rb.samples(i0, j), sample_rays_np(a, b, i0, j, eps))


def test_pairs_shape_mismatch_is_refused(ctx_factory):
    rb = RayBuilder(cl.CommandQueue(ctx_factory()), np.zeros((4, 3), np.float32), 1e-4)
    with pytest.raises(ValueError, match="does not match"):
        rb.pairs(np.zeros((2, 3), np.float32), np.ones((2, 5), np.float32))


def test_batches_trace_as_tracer_visible():
    """The same answers as Tracer.visible on the same pairs, in an occluded scene."""
    scene = occluded_scene(res=8)
    tracer = Tracer(scene.positions, scene.triangles)
    try:
        queue = cl.CommandQueue(aic_cl.opencl.get_context())
        rng = np.random.default_rng(3)
        # ends below and above the floating blocker (z = 0.6, |x - 0.3|, |y| < 0.35)
        a = (np.array([-0.2, -0.5, 0.05]) + rng.random((40, 3)) * [1.0, 1.0, 0.4]).astype(np.float32)
        b = (np.array([-0.2, -0.5, 0.8]) + rng.random((300, 3)) * [1.0, 1.0, 0.7]).astype(np.float32)
        lum = (rng.random((40, 300)) > 0.2).astype(np.float32)
        batch = RayBuilder(queue, b, tracer.eps).pairs(a, lum)
        blocked = tracer.occluded(batch.origin, batch.direction, batch.tfar, count=batch.wanted.sum())
        ii, jj = np.nonzero(lum > 0)
        want = tracer.visible(a[ii], b[jj])
        got = (~blocked).reshape(40, 300)[ii, jj]
        np.testing.assert_array_equal(got, want)
        assert 0.05 < 1 - want.mean() < 0.95  # the scene really occludes some of these rays
        assert tracer.rays["shadow"] == 2 * ii.size  # only the wanted rays are counted
    finally:
        tracer.close()


@pytest.mark.parametrize("n, m", [(1, 3), (63, 130), (257, 1031)])
def test_directional_rays_match_twins_bitwise(ctx_factory, n, m):
    """VPLs at infinity: rays run ``far`` along the VPL's normal from the receiver."""
    queue = cl.CommandQueue(ctx_factory())
    eps, far = 1e-4, 7.5
    a, b = _ends(n, m, n + 5 * m, eps)
    rng = np.random.default_rng(m)
    directional = rng.random(m) < 0.4
    normal = rng.standard_normal((m, 3)).astype(np.float32)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    lum = (rng.random((n, m)) > 0.2).astype(np.float32)
    rb = RayBuilder(queue, b, eps, directional, normal, far)
    assert rb.flags == ("-DAIC_DIRECTIONAL_VPLS",)
    got = rb.pairs(a, lum)
    _same(got, pair_rays_np(a, b, lum, eps, directional, normal, far))
    d = np.tile(directional, n) & got.wanted
    np.testing.assert_allclose(got.tfar[d], far - eps, rtol=1e-5)
    j = rng.integers(-1, m, (n, 5)).astype(np.int32)
    rb.set_origins(a)
    _same(rb.samples(0, j), sample_rays_np(a, b, 0, j, eps, directional, normal, far))
    assert RayBuilder(queue, b, eps, np.zeros(m, bool), normal, far).flags == ()


@pytest.mark.parametrize("kind", ["point", "light kinds", "glossy"])
def test_sample_pass_equals_sampling_then_ray_batch(kind):
    """The render's fused launch (sample_pass: samples and their rays together) gives bit for
    bit what sample_vpls then RayBuilder.samples give, at awkward tile sizes, also for VPLs
    at infinity (AIC_DIRECTIONAL_VPLS) and glossy builds; the estimates it leaves on the
    device accumulate as the host copies do."""
    from aic_cl.sample import accumulate, sample_pass, sample_vpls

    env = np.random.default_rng(4).random((6, 12, 3)).astype(np.float32) + 0.1
    scene = {"point": lambda: occluded_scene(res=12), "light kinds": lambda: light_kinds_room(env),
             "glossy": lambda: glossy_scene(res=12)}[kind]()
    with ic_sampling(scene, vpls=301, cache_points=16, spp=1) as (job, mix, dr, dm):
        q = job.queue
        job.rays.set_origins(job.receivers.ray_origin)
        n = len(job.receivers)
        if kind == "light kinds":
            assert "-DAIC_DIRECTIONAL_VPLS" in job.device_vpls.flags and job.rays.end_args
        drawn = False
        for i0, cnt, spp in [(0, 1, 1), (3, min(65, n - 3), 7), (1, n - 1, 8)]:
            j, est = sample_vpls(q, dr, job.device_vpls, dm, i0, cnt, spp, base=5, seed=3)
            want = job.rays.samples(i0, j)
            with sample_pass(q, dr, job.device_vpls, dm, job.rays, i0, cnt, spp, base=5, seed=3) as p:
                np.testing.assert_array_equal(p.j, j)
                _same(p.rays, want)
                assert np.array_equal(p.est.get()[: est.size].view(np.uint32), est.reshape(-1).view(np.uint32))
                vis = np.random.default_rng(cnt).random(j.shape) < 0.7
                assert np.array_equal(accumulate(q, vis, p.est), accumulate(q, vis, est))
            assert p.rays is None  # released with the block
            drawn |= bool((j >= 0).any())
        assert drawn  # (one sample of one receiver may draw nothing: a glossy draw outside both lobes)


def test_sample_pass_needs_the_receivers_origins():
    from aic_cl.sample import sample_pass

    with ic_sampling(occluded_scene(res=8), vpls=50, cache_points=4, spp=1) as (job, mix, dr, dm):
        with pytest.raises(ValueError, match="set_origins"):
            sample_pass(job.queue, dr, job.device_vpls, dm, job.rays, 0, 4, 2, 0, 1)
