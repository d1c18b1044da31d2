"""The tracer module against analytic geometry and against raw single-threaded embreex."""

import numpy as np
import pytest

from aic_cl.embree import Tracer, offset_eps

from _scenes import closed_box, quad


def _plane_tracer(threads=2, scale=1.0, shift=0.0):
    tris = np.array(quad((shift, shift, shift), (scale, 0, 0), (0, scale, 0)), np.float64)
    return Tracer(tris.reshape(-1, 3), np.arange(6).reshape(2, 3), threads=threads), tris


def test_closest_hit_distance_and_barycentrics():
    tracer, tris = _plane_tracer()
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.99, 0.99, (1000, 2))
    o = np.column_stack([xy, np.full(1000, 2.0)])
    d = np.tile([0, 0, -1.0], (1000, 1))
    h = tracer.intersect(o, d)
    assert h.hit.all()
    np.testing.assert_allclose(h.t, 2.0, rtol=1e-6)
    p = tris[h.prim, 0] + h.u[:, None] * (tris[h.prim, 1] - tris[h.prim, 0]) + h.v[:, None] * (tris[h.prim, 2] - tris[h.prim, 0])
    np.testing.assert_allclose(p[:, :2], xy, atol=1e-6)
    miss = tracer.intersect(o + [5, 0, 0], d)
    assert not miss.hit.any() and np.all(miss.prim == -1)


def test_occlusion_respects_tfar():
    tracer, _ = _plane_tracer()
    o = np.array([[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]])
    d = np.array([[0, 0, -1.0], [0, 0, -1.0], [0, 0, 1.0]])
    assert tracer.occluded(o, d, np.array([0.5, 1.5, 10.0])).tolist() == [False, True, False]


@pytest.mark.parametrize("n", [1, 65535, 65537, 300001])
def test_threaded_batches_equal_single_thread(n):
    scene = closed_box()
    rng = np.random.default_rng(n)
    o = rng.uniform(-0.9, 0.9, (n, 3))
    d = rng.standard_normal((n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t1 = Tracer(scene.positions, scene.triangles, threads=1)
    t2 = Tracer(scene.positions, scene.triangles, threads=2)
    h1, h2 = t1.intersect(o, d), t2.intersect(o, d)
    assert np.array_equal(h1.prim, h2.prim) and np.array_equal(h1.t, h2.t)
    far = rng.uniform(0, 2, n)
    assert np.array_equal(t1.occluded(o, d, far), t2.occluded(o, d, far))
    assert t2.rays == {"closest": n, "shadow": n}
    t1.close(), t2.close()


@pytest.mark.parametrize("kind", ["diffuse", "glossy"])
def test_shading_points_in_chunks_equal_one_chunk(kind):
    """Camera rays and the surface data of their hits are computed in chunks on the tracer's
    threads when there are more than 65536 of them, each chunk writing its receivers' rows;
    every field must equal the one-chunk result, the glossy lobes included."""
    import dataclasses

    from _scenes import glossy_scene

    from aic_cl.surface import shading_points

    base = closed_box(res=300) if kind == "diffuse" else glossy_scene(res=300)  # 90,000 camera rays
    scene = dataclasses.replace(base, name="chunks")
    out = []
    for threads in (1, 2):
        t = Tracer(scene.positions, scene.triangles, threads=threads)
        out.append(shading_points(scene, t))
        t.close()
    (r1, e1), (r2, e2) = out
    assert len(r1) > 65536 and np.array_equal(e1, e2)
    for f in ("position", "normal", "ray_origin", "brdf", "pixel"):
        assert getattr(r1, f).tobytes() == getattr(r2, f).tobytes(), f
    assert (r1.glossy is None) == (kind == "diffuse")
    if r1.glossy is not None:
        for f in ("w", "spec", "material"):
            assert getattr(r1.glossy, f).tobytes() == getattr(r2.glossy, f).tobytes(), f
        assert np.any(r1.glossy.spec > 0)


@pytest.mark.parametrize("scale, shift", [(1e-3, 0.0), (1.0, 0.0), (1e4, 0.0), (1.0, 1e3)])
def test_offsets_scale_with_the_scene(scale, shift):
    """Points pushed off a surface by eps see each other across it, never the surface itself."""
    tracer, _ = _plane_tracer(scale=scale, shift=shift)
    rng = np.random.default_rng(1)
    n = 20000
    a = np.column_stack([rng.uniform(-0.9, 0.9, (n, 2)) * scale + shift, np.full(n, shift)])
    b = np.column_stack([rng.uniform(-0.9, 0.9, (n, 2)) * scale + shift, np.full(n, shift)])
    up = np.array([0, 0, tracer.eps])
    assert tracer.visible(a + up, b + up).all()          # both above: free
    assert not tracer.visible(a + up, b - up).any()      # across the plane: blocked
    # and the offset stays a negligible length: 1e-5 of the extent plus 8 float32 ulps
    extent = 2 * np.sqrt(2) * scale
    ulp = np.spacing(np.float32(abs(shift) + scale))
    assert tracer.eps <= 1e-5 * extent * 1.001 + 8 * ulp


def test_offset_eps_formula():
    assert offset_eps(np.zeros(3), np.ones(3)) == pytest.approx(1e-5 * np.sqrt(3) + 8 * np.spacing(np.float32(1)))
