"""Adaptive importance caching: clustering, insertion, Clarberg weights (kernel = twin).

Unbiasedness of aic and its ablations is tested with the other sampled methods in test_methods.py."""

import math

import numpy as np
import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl as pytest_generate_tests  # noqa: F401

import aic_cl
from aic_cl.cache import cluster_keys, cluster_labels, cluster_points, cluster_points_thresholds, one_per_cluster
from aic_cl.errors import SettingsError
from aic_cl.cache.weights import (clarberg_weights, clarberg_weights_np, defensive_weights, interpolation_l1,
                                  interpolation_l1_np, w_floor)
from aic_cl.points import Receivers
from aic_cl.scene import Material

from _scenes import make_scene, occluded_scene, plane_with_point_light, quad
from _stats import assert_mean_matches_reference


def _unit(a):
    return a / np.linalg.norm(a, axis=1, keepdims=True)


# {{{ clustering

@pytest.mark.parametrize("n, target", [(1, 1), (10, 3), (1000, 64), (20000, 700), (50, 500)])
def test_clustering_covers_every_point_exactly_once(n, target):
    rng = np.random.default_rng(n)
    keys = cluster_keys(rng.random((n, 3)) * [10, 1, 3], _unit(rng.standard_normal((n, 3))))
    assert np.abs(keys[:, :3]).max() <= 1 + 1e-12
    labels = cluster_points(keys, target)
    assert labels.shape == (n,)
    k = labels.max() + 1
    assert k == min(n, target)
    assert set(np.unique(labels)) == set(range(k))  # every label used, every point labelled once
    # clusters are boxes split at midpoints: the biggest cluster is about n / k (heap on counts)
    assert np.bincount(labels).max() <= max(2 * n / k, 2)
    pick = one_per_cluster(labels, np.random.default_rng(0))
    assert np.array_equal(labels[pick], np.arange(k))
    taken = np.zeros(n, bool)
    taken[pick] = True
    again = one_per_cluster(labels, np.random.default_rng(1), exclude=taken)
    ok = again >= 0
    assert not taken[again[ok]].any() and np.array_equal(labels[again[ok]], np.flatnonzero(ok))
    assert np.array_equal(~ok, np.bincount(labels) == 1)  # -1 exactly where the cluster is used up


def _cluster_points_by_index_sets(keys, target, min_extent=1e-3):
    """The clustering in its plain form (index sets split at box midpoints, biggest first)."""
    import heapq
    n = len(keys)
    heap, final, tie = [(-n, 0, np.arange(n))], [], 1
    while heap and len(heap) + len(final) < target:
        _, _, idx = heapq.heappop(heap)
        k = keys[idx]
        lo, hi = k.min(axis=0), k.max(axis=0)
        axis = int(np.argmax(hi - lo))
        if (hi - lo)[axis] <= min_extent or len(idx) < 2:
            final.append(idx)
            continue
        left = k[:, axis] <= (lo[axis] + hi[axis]) / 2
        for part in (idx[left], idx[~left]):
            heapq.heappush(heap, (-len(part), tie, part))
            tie += 1
    final.extend(item[2] for item in heap)
    final.sort(key=lambda a: int(a.min()))
    labels = np.empty(n, np.int64)
    for c, idx in enumerate(final):
        labels[idx] = c
    return labels


def _one_per_cluster_by_lexsort(labels, rng, exclude=None):
    n, k = len(labels), int(labels.max()) + 1
    key = rng.random(n)
    if exclude is not None:
        key = np.where(exclude, np.inf, key)
    order = np.lexsort((key, labels))
    first = np.searchsorted(labels[order], np.arange(k))
    pick = order[np.minimum(first, n - 1)]
    ok = (first < n) & (labels[pick] == np.arange(k)) & np.isfinite(key[pick])
    return np.where(ok, pick, -1)


@pytest.mark.parametrize("case", ["random", "duplicates", "grid", "tiny extent"])
def test_clustering_equals_its_plain_form(case):
    rng = np.random.default_rng(7)
    n = 5000
    if case == "random":
        keys = cluster_keys(rng.random((n, 3)) * [10, 1, 3], _unit(rng.standard_normal((n, 3))))
    elif case == "duplicates":  # many equal points: ties at the midpoints and unsplittable boxes
        keys = np.repeat(rng.random((40, 6)), n // 40, axis=0)[rng.permutation(n)]
    elif case == "grid":  # coordinates exactly on the midpoints
        keys = np.stack(np.meshgrid(*[np.arange(4.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
        keys = np.hstack([np.repeat(keys, 5, axis=0), np.zeros((320, 3))]) / 3
    else:
        keys = 1 + rng.random((n, 6)) * 2e-3
    for target in (1, 7, 64, 999, 20000):
        labels = cluster_points(keys, target)
        assert np.array_equal(labels, _cluster_points_by_index_sets(keys, target)), target
        for seed in range(3):
            taken = np.random.default_rng(seed + 10).random(len(keys)) < 0.6 if seed else None
            got = one_per_cluster(labels, np.random.default_rng(seed), exclude=taken)
            want = _one_per_cluster_by_lexsort(labels, np.random.default_rng(seed), exclude=taken)
            assert np.array_equal(got, want), (target, seed)


def test_one_per_cluster_ties_and_empty_clusters():
    labels = np.array([2, 0, 2, 2, 0, 5])  # clusters 1, 3 and 4 have no member

    class Fixed:
        def random(self, n):
            return np.array([0.5, 0.7, 0.25, 0.25, 0.7, 0.1])

    assert one_per_cluster(labels, Fixed()).tolist() == [1, -1, 2, -1, -1, 5]
    excl = np.array([False, False, True, False, False, True])
    assert one_per_cluster(labels, Fixed(), exclude=excl).tolist() == [1, -1, 3, -1, -1, -1]


def test_identical_points_are_not_split_forever():
    keys = np.zeros((100, 6))
    assert np.array_equal(cluster_points(keys, 10), np.zeros(100))
    assert np.array_equal(cluster_points_thresholds(keys, 3, 0.0), np.zeros(100))


def _cluster_points_thresholds_by_index_sets(keys, max_count, min_extent):
    """The paper's rule in its plain recursive form: split unless few points or a small box."""
    final = []

    def split(idx):
        k = keys[idx]
        ext = k.max(axis=0) - k.min(axis=0)
        axis = int(np.argmax(ext))
        if len(idx) <= max_count or ext[axis] <= min_extent:
            final.append(idx)
            return
        left = k[:, axis] <= (k[:, axis].min() + k[:, axis].max()) / 2
        split(idx[left])
        split(idx[~left])

    split(np.arange(len(keys)))
    final.sort(key=lambda a: int(a.min()))
    labels = np.empty(len(keys), np.int64)
    for c, idx in enumerate(final):
        labels[idx] = c
    return labels


def _dense_and_wide(rng):
    """4000 points in a box 0.02 wide (a small patch seen by many pixels) and 1000 spread over [0, 1]^6."""
    return np.vstack([-1 + 0.02 * rng.random((4000, 6)), rng.random((1000, 6))]), np.arange(5000) < 4000


def test_where_each_stop_rule_stops():
    """The target rule splits the most populous cluster first, so the dense patch takes most
    clusters; the paper's thresholds stop at the patch's box size and split only the wide part,
    each cluster until it holds at most max_count points."""
    keys, dense = _dense_and_wide(np.random.default_rng(3))
    target = cluster_points(keys, 20)
    assert target.max() + 1 == 20
    assert len(np.unique(target[dense])) >= 14                  # 4/5 of the points: most of the clusters
    assert not set(target[dense]) & set(target[~dense])         # no cluster straddles the two
    thr = cluster_points_thresholds(keys, 200, 0.05)
    assert len(np.unique(thr[dense])) == 1                      # the patch is one box under 0.05: never split
    wide = np.unique(thr[~dense])
    assert not set(thr[dense]) & set(wide)
    counts = np.bincount(thr)[wide]
    assert counts.max() <= 200 and len(wide) >= 1000 // 200     # split until <= 200 points each
    # a looser count stops earlier, a box threshold above the patch's width changes nothing in it
    assert cluster_points_thresholds(keys, 400, 0.05).max() < thr.max()
    # with no box threshold the patch is split by count alone
    assert len(np.unique(cluster_points_thresholds(keys, 200, 0.0)[dense])) >= 4000 // 200


@pytest.mark.parametrize("case", ["random", "duplicates", "dense and wide"])
@pytest.mark.parametrize("max_count, min_extent", [(1, 0.0), (7, 0.01), (100, 0.1), (6000, 0.0), (50, 3.0)])
def test_threshold_clustering_equals_its_plain_form(case, max_count, min_extent):
    rng = np.random.default_rng(11)
    n = 3000
    if case == "random":
        keys = cluster_keys(rng.random((n, 3)) * [10, 1, 3], _unit(rng.standard_normal((n, 3))))
    elif case == "duplicates":
        keys = np.repeat(rng.random((30, 6)), n // 30, axis=0)[rng.permutation(n)]
    else:
        keys = _dense_and_wide(rng)[0]
    labels = cluster_points_thresholds(keys, max_count, min_extent)
    assert np.array_equal(labels, _cluster_points_thresholds_by_index_sets(keys, max_count, min_extent))
    for c in range(labels.max() + 1):  # every cluster meets a threshold
        k = keys[labels == c]
        assert len(k) <= max_count or (k.max(axis=0) - k.min(axis=0)).max() <= min_extent


def _kernel_case(case, n, rng):
    if case == "random":
        return cluster_keys(rng.random((n, 3)) * [10, 1, 3], _unit(rng.standard_normal((n, 3))))
    if case == "duplicates":
        return np.repeat(rng.random((max(1, n // 40), 6)), 40, axis=0)[rng.permutation(max(1, n // 40) * 40)][:n]
    if case == "grid":
        g = np.stack(np.meshgrid(*[np.arange(4.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
        return (np.hstack([np.repeat(g, -(-n // 64), axis=0), np.zeros((64 * -(-n // 64), 3))]) / 3)[:n]
    return _dense_and_wide(rng)[0][rng.permutation(5000)[:n]]


@pytest.mark.parametrize("n", [1, 2, 255, 257, 1019, 5000])
@pytest.mark.parametrize("case", ["random", "duplicates", "grid", "dense and wide"])
def test_cluster_kernel_matches_twins(ctx_factory, n, case):
    """The device's splits and the host's replay of the stop rule give the twins' labels exactly."""
    queue = cl.CommandQueue(ctx_factory())
    keys = _kernel_case(case, n, np.random.default_rng(n))
    for target in (1, 2, 7, 64, 999, 20000):
        assert np.array_equal(cluster_labels(queue, keys, target), cluster_points(keys, target)), target
    for max_count, min_extent in ((1, 0.0), (7, 0.01), (100, 0.1), (6000, 0.0), (3, 3.0)):
        assert np.array_equal(cluster_labels(queue, keys, max_count=max_count, min_extent=min_extent),
                              cluster_points_thresholds(keys, max_count, min_extent)), (max_count, min_extent)
    with pytest.raises(ValueError, match="one stop rule"):
        cluster_labels(queue, keys, 3, max_count=3)


@pytest.mark.parametrize("bad", [dict(cluster_stop="median"), dict(cluster_extent=-0.1), dict(cluster_extent=5.0),
                                 dict(cluster_extent=float("nan")), dict(cluster_count=0)])
def test_bad_cluster_settings_are_refused(bad):
    with pytest.raises(SettingsError, match=next(iter(bad))):
        aic_cl.render(occluded_scene(res=8), method="aic", vpls=10, spp=1, **bad)

# }}}


# {{{ weights

def _weights_case(rng, n, r):
    pts = Receivers(rng.random((n, 3)), _unit(rng.standard_normal((n, 3)) + [0, 0, 3]), np.zeros((n, 3)),
                    np.ones((n, 3)), np.arange(n))
    recs = Receivers(rng.random((r, 3)), _unit(rng.standard_normal((r, 3)) + [0, 0, 3]), np.zeros((r, 3)),
                     np.ones((r, 3)), np.arange(r))
    rec = rng.integers(-1, r, (n, 3)).astype(np.int32)
    return pts, recs, rec


@pytest.mark.parametrize("n", [1, 255, 257, 4099])
def test_clarberg_kernel_matches_twin(ctx_factory, n):
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(n)
    pts, recs, rec = _weights_case(rng, n, 50)
    for d_max in (0.2, 1.0, 10.0):
        w = clarberg_weights(queue, pts, recs, rec, d_max)
        w_np = clarberg_weights_np(pts, recs, rec, d_max)
        np.testing.assert_allclose(w, w_np, atol=2e-5)
        found = (rec >= 0).any(axis=1)
        np.testing.assert_allclose(w.sum(axis=1)[found], 1.0, atol=1e-5)   # normalised
        assert np.all(w >= 0) and np.all(w[rec < 0] == 0)


def test_clarberg_degenerate_cases(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    up = [[0, 0, 1.0]]
    x = Receivers([[0, 0, 0]], up, [[0, 0, 0]], [[1, 1, 1]], [0])
    # cache points: at the receiver itself, straight above it (|n.v| = 1), far away, turned 90 degrees
    recs = Receivers([[0, 0, 0], [0, 0, 0.1], [5, 0, 0], [0.1, 0, 0]], [[0, 0, 1], [0, 0, 1], [0, 0, 1], [1, 0, 0]],
                     np.zeros((4, 3)), np.ones((4, 3)), np.arange(4))
    w = clarberg_weights(queue, x, recs, np.array([[0, 1, 2]], np.int32), d_max=1.0)[0]
    assert np.all(np.isfinite(w))
    assert w[0] == pytest.approx(1.0) and w[1] == 0 and w[2] == 0  # coincident cache point: factor 1; others 0
    # every weight zero (far and turned cache points): equal weights over the found ones
    w = clarberg_weights(queue, x, recs, np.array([[2, 3, -1]], np.int32), d_max=1.0)[0]
    np.testing.assert_allclose(w, [0.5, 0.5, 0.0])
    # a zero-length normal (a hit on a degenerate triangle): finite weights that still sum to 1
    z = Receivers([[0, 0, 0]], [[0, 0, 0]], [[0, 0, 0]], [[1, 1, 1]], [0])
    wz = clarberg_weights(queue, z, recs, np.array([[0, 1, 3]], np.int32), d_max=1.0)[0]
    assert np.all(np.isfinite(wz)) and wz.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(wz, clarberg_weights_np(z, recs, np.array([[0, 1, 3]]), d_max=1.0)[0], atol=1e-6)
    # the paper's constants: w(d_max, theta_max) with theta_max = pi / 6, lambda = 5
    assert w_floor() == pytest.approx((1 - 1 / 6) * (1 - 1 / 6))
    # weight falls with distance and with the normal angle
    near = Receivers([[0.05, 0, 0], [0.3, 0, 0], [0.05, 0, 0]], [[0, 0, 1], [0, 0, 1],
                     [math.sin(0.3), 0, math.cos(0.3)]], np.zeros((3, 3)), np.ones((3, 3)), np.arange(3))
    raw = clarberg_weights_np(x, near, np.array([[0, 1, 2]]), d_max=1.0)[0]
    assert raw[0] > raw[1] > 0 and raw[0] > raw[2] > 0


@pytest.mark.parametrize("R, nv", [(1, 1), (3, 257), (257, 1019)])
def test_interpolation_l1_matches_twin(ctx_factory, R, nv):
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(R * nv)
    w = rng.random((R, nv)) * (rng.random((R, nv)) < 0.7)
    pdf = (w / np.maximum(w.sum(axis=1, keepdims=True), 1e-30)).astype(np.float32)
    nb = rng.integers(-1, R, (R, 3)).astype(np.int32)
    nw = rng.random((R, 3)).astype(np.float32)
    nw /= nw.sum(axis=1, keepdims=True)
    d = interpolation_l1(queue, pdf, nb, nw)
    np.testing.assert_allclose(d, interpolation_l1_np(pdf, nb, nw), rtol=1e-5, atol=1e-6)
    same = interpolation_l1(queue, pdf, np.tile(np.arange(R, dtype=np.int32)[:, None], (1, 3)),
                            np.full((R, 3), 1 / 3, np.float32))
    np.testing.assert_allclose(same, 0.0, atol=1e-6)  # a cache point interpolated from itself

# }}}


# {{{ insertion and rendering

def shadow_plane(res=48):
    """A point light over a plane with a square occluder: a hard shadow |x|, |y| < 0.5."""
    base = plane_with_point_light(res=res)
    tris = np.concatenate([np.array(quad((0, 0, 0), (2, 0, 0), (0, 2, 0))), quad((0, 0, 0.5), (0.25, 0, 0), (0, 0.25, 0))])
    mat = Material("grey", reflectance=np.full(3, 0.6), twosided=True)
    return make_scene(tris, [mat], [0] * 4, point_lights=base.point_lights, camera=base.camera, max_depth=2)


def test_insertion_adds_cache_points_near_the_shadow_boundary():
    scene = shadow_plane(res=48)
    r = aic_cl.render(scene, method="aic", vpls=8, cache_points=160, spp=1, seed=2)
    rec = r.cache_points
    assert len(rec) == 160 and r.stats["cache_points_used"] == 160          # the budget, exactly
    assert rec.inserted.sum() == r.stats["aic_inserted"] > 0
    assert not rec.inserted[: r.stats["aic_initial"]].any()                 # initial first, then only additions
    assert len(np.unique(rec.index)) == len(rec)                            # no cache point twice
    p = rec.receivers.position.astype(np.float64)
    on_floor = p[:, 2] < 0.1
    # distance to the shadow's boundary, the square |x|, |y| = 0.5 on the floor
    q = np.abs(p[:, :2])
    inside = (q < 0.5).all(axis=1)
    dist = np.where(inside, 0.5 - q.max(axis=1), np.linalg.norm(np.maximum(q - 0.5, 0), axis=1))
    d_ins = dist[on_floor & rec.inserted].mean()
    d_init = dist[on_floor & ~rec.inserted].mean()
    assert d_ins < 0.6 * d_init, (d_ins, d_init)


@pytest.mark.parametrize("count, cache_points", [(None, 50), (8, 50), (8, 20)])
def test_threshold_rule_places_within_the_budget(count, cache_points):
    """Under the paper's rule the clusters are what the thresholds give; each gets an initial
    cache point while the budget lasts (the most populous first), insertion spends the rest."""
    scene = occluded_scene(res=24)
    r = aic_cl.render(scene, method="aic", vpls=200, cache_points=cache_points, spp=1, cluster_stop="thresholds",
                      cluster_count=count, cluster_extent=0.0)
    st = r.stats
    assert st["cache_points_used"] == cache_points and len(np.unique(r.cache_points.index)) == cache_points
    assert st["aic_initial"] == min(st["aic_clusters"], cache_points)
    if count == 8:  # 576 shading points in clusters of at most 8: more clusters than cache points
        assert st["aic_clusters"] >= 576 // 8 > cache_points and st["aic_inserted"] == 0
    else:  # twice the target rule's mean cluster: about as many clusters as the target rule's 30
        assert 15 <= st["aic_clusters"] <= 45 and st["aic_inserted"] == cache_points - st["aic_initial"]


def test_threshold_rule_is_unbiased():
    """Placement alone changes: the mean of 16 renders matches the reference as for the default rule."""
    scene = occluded_scene(res=16)
    ref = aic_cl.render(scene, vpls=400).image
    imgs = np.stack([aic_cl.render(scene, method="aic", vpls=400, cache_points=24, spp=16, seed=s,
                                   cluster_stop="thresholds").image for s in range(16)])
    assert_mean_matches_reference(imgs, ref)


def test_aic_uses_the_same_budget_as_ic():
    scene = occluded_scene(res=24)
    a = aic_cl.render(scene, method="aic", vpls=200, cache_points=50, spp=1)
    i = aic_cl.render(scene, method="ic", vpls=200, cache_points=50, spp=1)
    assert a.stats["cache_points_used"] == i.stats["cache_points_used"] == 50
    assert a.stats["rays"]["cache"] <= i.stats["rays"]["cache"] * 1.5  # contributions once per cache point

# }}}


# {{{ aic+: defensive weights


def test_defensive_weights_move_from_given_to_equal_with_the_disagreement():
    """eps = min(1, max_k d[rec_k] / 2): agreeing cache points keep the given weights, a cache
    point that differs wholly (d = 2) gives equal weights, in between the mix is linear; the
    weights sum to one over the found cache points and are 0 on empty slots."""
    rng = np.random.default_rng(5)
    n, M, R = 1019, 3, 40
    rec = rng.integers(0, R, (n, M)).astype(np.int32)
    rec[:7, 2] = -1                                   # fewer cache points found
    w = rng.random((n, M)).astype(np.float32) * (rec >= 0)
    w[10] = 0                                         # a receiver whose given weights are all zero
    w[10, 0] = 1
    for d_val, eps in ((0.0, 0.0), (2.0, 1.0), (3.0, 1.0), (0.5, 0.25)):
        out = defensive_weights(w, rec, np.full(R, d_val, np.float32))
        found = rec >= 0
        eq = found / found.sum(axis=1, keepdims=True)
        wn = w / w.sum(axis=1, keepdims=True)
        np.testing.assert_allclose(out, (1 - eps) * wn + eps * eq, atol=1e-6)
        np.testing.assert_allclose(out.sum(axis=1), 1.0, atol=1e-6)
        assert np.all(out[~found] == 0) and np.all(out >= 0)
    # the share is the largest disagreement among the receiver's own cache points
    d = np.zeros(R, np.float32)
    d[rec[0, 1]] = 1.0
    out = defensive_weights(w, rec, d)
    others = ~np.isin(rec, [rec[0, 1]]).any(axis=1)
    np.testing.assert_allclose(out[others], (w / w.sum(axis=1, keepdims=True))[others], atol=1e-6)
    wn0 = w[0] / w[0].sum()
    np.testing.assert_allclose(out[0], 0.5 * wn0 + 0.5 * (rec[0] >= 0) / (rec[0] >= 0).sum(), atol=1e-6)


def test_aic_plus_keeps_aics_cache_points_and_table():
    """aic+ changes the interpolation only: the same cache points, the same table rows, and
    weights that equal aic's where the cache points agree; its disagreement is the insertion
    criterion over the final cache points (in [0, 2])."""
    from aic_cl.frame import prepare_frame
    from aic_cl.methods import get_method
    from aic_cl.settings import RenderSettings

    frame = prepare_frame(occluded_scene(res=24), RenderSettings(vpls=200, cache_points=40, spp=1, seed=3))
    try:
        a, p = get_method("aic").cache(frame), get_method("aic+").cache(frame)
    finally:
        frame.close()
    np.testing.assert_array_equal(a.cache_points.index, p.cache_points.index)
    np.testing.assert_array_equal(a.mixture.rec, p.mixture.rec)
    np.testing.assert_array_equal(a.mixture.table.get()[1], p.mixture.table.get()[1])
    d = p.cache_points.disagreement
    assert d.shape == (40,) and np.all((d >= 0) & (d <= 2 + 1e-5)) and d.max() > 0.1  # the umbra's edge disagrees
    assert a.cache_points.disagreement is None
    np.testing.assert_allclose(p.mixture.weight, defensive_weights(a.mixture.weight, a.mixture.rec, d), atol=1e-6)
    assert not np.allclose(p.mixture.weight, a.mixture.weight)

# }}}
