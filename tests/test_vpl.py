"""Light tracing: VPL counts, determinism, energy."""

import numpy as np
import pytest

from aic_cl.embree import Tracer
from aic_cl.vpl import trace_vpls

from _scenes import closed_box, plane_with_point_light


def _trace(scene, count, seed=0):
    tracer = Tracer(scene.positions, scene.triangles, threads=2)
    try:
        return trace_vpls(scene, tracer, count, seed=seed)
    finally:
        tracer.close()


@pytest.mark.parametrize("count", [1, 7, 1000, 4099])
def test_exact_count_and_depth_order(count):
    v = _trace(closed_box(max_depth=6), count)
    assert len(v) == count
    assert v.depth.max() <= 4  # max_depth 6: at most 4 bounces
    assert v.paths == int((v.depth == 0).sum())  # every path starts with its emission VPL


def test_vpl_set_depends_on_vpl_seed_alone():
    scene = closed_box(max_depth=5)
    a, b, c = _trace(scene, 500, 3), _trace(scene, 500, 3), _trace(scene, 500, 4)
    assert np.array_equal(a.position, b.position) and np.array_equal(a.weight, b.weight)
    assert not np.array_equal(a.position, c.position)


def test_direct_only_has_only_emission_vpls():
    v = _trace(closed_box(max_depth=2), 300)
    assert v.paths == 300 and np.all(v.depth == 0)


def test_emission_vpls_carry_the_light_power():
    """Sum over emission VPLs of pi * W is the emitted power (exactly, for a single light kind)."""
    scene = closed_box(radiance=2.0, max_depth=2)
    v = _trace(scene, 1000)
    power = 2.0 * 24.0 * np.pi  # radiance * area of the six faces * pi
    np.testing.assert_allclose(np.pi * v.weight.sum(axis=0), power, rtol=1e-5)
    # point light: sum of W is the intensity
    v = _trace(plane_with_point_light(intensity=(2, 3, 4)), 64)
    assert v.omni.all()
    np.testing.assert_allclose(v.weight.sum(axis=0), [2, 3, 4], rtol=1e-5)


def test_bounce_energy_follows_albedo():
    """In the furnace, the power of depth-k VPLs is a^k of the emitted power (in expectation)."""
    a = 0.5
    scene = closed_box(albedo=a, max_depth=5)
    v = _trace(scene, 60000, seed=1)
    # a bounce VPL's W = beta * rho / pi, so pi * W / rho is the flux arriving there
    flux = [np.pi * v.weight[v.depth == k, 1].sum() / (1.0 if k == 0 else a) for k in range(4)]
    # depth-k arriving flux = a^(k-1) * emitted (k >= 1); roulette starts at depth 3
    for k in range(1, 4):
        assert flux[k] / flux[0] == pytest.approx(a ** (k - 1), rel=0.03)
