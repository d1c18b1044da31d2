"""The tile split never changes an image: what lets tiles run anywhere (aic_cl.tiles).

Random numbers are keyed by (seed, pixel, sample), kernels compute each receiver alone and
pass sums are float64 additions in pass order, so any split of the receivers into tiles and
launches, and any grouping of passes into one tile call, gives the same bits."""

import numpy as np
import pytest

import aic_cl
from aic_cl.frame import prepare_frame
from aic_cl.methods import get_method
from aic_cl.settings import RenderSettings
from aic_cl.tiles import PASS_SAMPLES, pass_plan, sampled_tile
from _scenes import plane_with_point_light


@pytest.fixture(scope="module")
def cornell():
    return aic_cl.load_scene(aic_cl.bundled_scene(), resx=24, resy=20)


@pytest.mark.parametrize("method", ["reference", "uniform", "ic", "aic"])
def test_tile_entries_do_not_change_the_image(cornell, method):
    kw = dict(vpls=150, spp=11, cache_points=40, seed=5)
    a = aic_cl.render(cornell, method, **kw)
    for entries in (7, 1003):  # one receiver per launch here, and launches of 1003 pairs
        b = aic_cl.render(cornell, method, tile_entries=entries, **kw)
        assert np.array_equal(a.image, b.image), (method, entries)
        assert b.stats["rays"] == a.stats["rays"]
    assert a.image.max() > 0  # the comparison is not between two black images


@pytest.mark.parametrize("method", ["ic", "aic"])
def test_receiver_order_of_the_passes_does_not_change_the_image(cornell, method, monkeypatch):
    """The passes take the receivers grouped by nearest cache point (aic_cl.sample.sample_order);
    rendering them in pixel order instead gives the same bits, by time budget's passes too."""
    import importlib

    from aic_cl.sample import sample_order
    render_mod = importlib.import_module("aic_cl.passes")

    seen = []

    def spy(mix):
        order = sample_order(mix)
        seen.append(order)
        return order

    kw = dict(vpls=150, spp=11, cache_points=40, seed=5)
    monkeypatch.setattr(render_mod, "sample_order", spy)
    a = aic_cl.render(cornell, method, **kw)
    order = seen[-1]
    assert order is not None and not np.array_equal(order, np.arange(len(order)))  # a real reordering
    monkeypatch.setattr(render_mod, "sample_order", lambda mix: None)
    b = aic_cl.render(cornell, method, **kw)
    assert np.array_equal(a.image, b.image) and a.stats["rays"] == b.stats["rays"]
    assert a.image.max() > 0


def test_point_light_scene_too():
    scene = plane_with_point_light(res=13)
    a = aic_cl.render(scene, "ic", vpls=64, spp=9, cache_points=8)
    b = aic_cl.render(scene, "ic", vpls=64, spp=9, cache_points=8, tile_entries=5)
    assert np.array_equal(a.image, b.image) and a.image.max() > 0


def test_pass_plan_covers_every_sample_once():
    for base, spp in ((0, 1), (0, 8), (0, 17), (3, 29)):
        plan = pass_plan(base, spp)
        assert all(0 < k <= PASS_SAMPLES for _, k in plan)
        samples = [b + i for b, k in plan for i in range(k)]
        assert samples == list(range(base, spp))


def test_sampled_tile_ranges_and_pass_grouping(cornell):
    """Any receiver range of a tile call is the slice of the whole, and one call over several
    passes is bitwise the pass-by-pass float64 sum the local driver keeps."""
    job = prepare_frame(cornell, RenderSettings(vpls=120, cache_points=30, seed=2, spp=19))
    try:
        mix = get_method("ic").cache(job).mixture
        work = job.tile_work(mix)
        n = len(job.receivers)
        passes = pass_plan(0, 19)
        whole, rays, peak = sampled_tile(work, 0, n, passes)
        step = np.zeros((n, 3))
        for p in passes:
            step += sampled_tile(work, 0, n, [p])[0]
        assert np.array_equal(whole, step)
        assert rays > 0 and whole.max() > 0
        for i0, cnt in ((0, 1), (5, 7), (n - 3, 3), (1, n - 1)):
            part, _, part_peak = sampled_tile(work, i0, cnt, passes)
            assert np.array_equal(part, whole[i0:i0 + cnt]), (i0, cnt)
            assert np.array_equal(part_peak, peak[i0:i0 + cnt]), (i0, cnt)
    finally:
        job.tracer.close()
