"""Sampled methods: the registry, unbiasedness against the reference, convergence, tiling
(the sampling kernel and MIS: tests/test_sample.py)."""

import numpy as np
import pytest

import aic_cl
from aic_cl.errors import SettingsError
from aic_cl.methods import get_method, method_names
from aic_cl.settings import RenderSettings

from _scenes import occluded_scene
from _stats import assert_mean_matches_reference


def test_registry_and_unknown_method():
    assert {"reference", "uniform", "ic"} <= set(method_names())
    with pytest.raises(SettingsError, match="known methods: .*ic.*reference.*uniform"):
        get_method("nope")


@pytest.mark.parametrize("method, sampler", [("uniform", "techniques"), ("ic", "techniques"), ("aic", "techniques"),
                                             ("aic-insert-only", "techniques"), ("aic-weights-only", "techniques"),
                                             ("ic", "mixture"), ("aic", "mixture"), ("ic", "mixture:fixed16"),
                                             ("aic", "mixture:fixed16"), ("aic+", "mixture"), ("aic+", "techniques")])
def test_sampled_methods_are_unbiased(method, sampler):
    """The mean of 16 independent 16-spp renders matches the reference.

    Tolerance: the deviation of the mean from the reference in units of its standard error
    over the 16 renders, per 4x4 block of pixels (single pixels in the penumbra are too
    heavy-tailed for a t-test at this sample count: a pixel lit by a few VPLs that a render
    draws rarely has a badly estimated spread): every block-channel's |t| (15 degrees of
    freedom) stays under the Bonferroni threshold that an unbiased estimator passes with
    probability 0.9995, and so does the image mean's (tests/_stats.py).
    """
    sampler, _, table = sampler.partition(":")
    scene = occluded_scene(res=16)
    ref = aic_cl.render(scene, vpls=400).image
    imgs = np.stack([aic_cl.render(scene, method=method, vpls=400, cache_points=24, spp=16, seed=s,
                                   sampler=sampler, table=table or "float32").image for s in range(16)])
    assert_mean_matches_reference(imgs, ref)


@pytest.mark.parametrize("sampler", ["mixture", "techniques"])
def test_rmse_falls_with_spp(sampler):
    """RMSE against the reference falls about as 1/sqrt(spp): x4 samples, about /2 error.
    The mean over 12 seeds: the pixel errors are heavy-tailed (a penumbra pixel's rare VPL),
    and over 4 seeds the ratio from 8 to 32 spp came out at 1.48 to 1.52 for either sampler
    (12 seeds: 1.64 to 1.68)."""
    scene = occluded_scene(res=16)
    ref = aic_cl.render(scene, vpls=300).image
    rmse = {}
    for spp in (2, 8, 32):
        errs = [np.sqrt(((aic_cl.render(scene, method="ic", vpls=300, cache_points=24, spp=spp, seed=s,
                                        sampler=sampler).image - ref) ** 2).mean()) for s in range(12)]
        rmse[spp] = np.mean(errs)
    assert 1.5 < rmse[2] / rmse[8] < 2.7 and 1.5 < rmse[8] / rmse[32] < 2.7, rmse


def test_ic_beats_uniform_in_the_cornell_box():
    """Measured at 64x64 (3 seeds): RMSE 0.042 (ic) against 0.098 (uniform) at 8 spp."""
    scene = aic_cl.load_scene(aic_cl.bundled_scene(), resx=64, resy=64)
    ref = aic_cl.render(scene, vpls=400).image
    err = {m: np.mean([np.sqrt(((aic_cl.render(scene, method=m, vpls=400, cache_points=64, spp=8, seed=s).image - ref)
                                ** 2).mean()) for s in range(3)]) for m in ("uniform", "ic")}
    assert err["ic"] < 0.7 * err["uniform"], err


def test_stats_cache_point_the_samples_and_passes():
    scene = occluded_scene(res=8)
    r = aic_cl.render(scene, method="ic", vpls=100, cache_points=10, spp=20)
    assert r.stats["spp"] == 20 and r.stats["passes"] == 3 and r.stats["cache_points"] == 10
    assert r.stats["rays"]["cache"] > 0 and r.stats["mis"] == "balance" and r.stats["sampler"] == "mixture"
    t = aic_cl.render(scene, method="ic", vpls=100, cache_points=10, spp=4, sampler="techniques")
    assert t.stats["sampler"] == "techniques" and t.stats["mis"] == "alpha-max"
    assert "sampler" not in aic_cl.render(scene, method="uniform", vpls=100, spp=4).stats
    u = aic_cl.render(scene, method="uniform", vpls=100, time_budget=1.0)
    assert u.stats["spp"] >= 1 and u.stats["time_budget"] == 1.0


def test_image_does_not_depend_on_tiling():
    scene = occluded_scene(res=10)
    a = aic_cl.render(scene, method="ic", vpls=100, cache_points=10, spp=4, seed=3).image
    b = aic_cl.render(scene, method="ic", vpls=100, cache_points=10, spp=4, seed=3, tile_entries=7).image
    assert np.array_equal(a, b)


@pytest.mark.parametrize("method", ["reference", "ic", "aic"])
def test_tiling_does_not_change_the_image(method):
    """Cache tables, reference tiles and sampling passes split by ``tile_entries``: the
    image is the same bit for bit whatever the split (random numbers are keyed by pixel)."""
    scene = occluded_scene(res=10)
    s = RenderSettings(vpls=200, cache_points=24, spp=4, quiet=True)
    big = aic_cl.render(scene, method=method, settings=s)
    small = aic_cl.render(scene, method=method, settings=s.replace(tile_entries=997))
    np.testing.assert_array_equal(big.image, small.image)
    assert big.image.max() > 0


def test_sampler_settings():
    """The sampler is one of two; the mixture sampler's estimate is the balance heuristic, so
    asking it for alpha-max is a mistake; an unset ``mis`` resolves per sampler."""
    with pytest.raises(SettingsError, match="sampler='fast' is not one of techniques, mixture"):
        RenderSettings(sampler="fast")
    with pytest.raises(SettingsError, match="mis='alpha-max' needs sampler='techniques'"):
        RenderSettings(sampler="mixture", mis="alpha-max")
    scene = occluded_scene(res=8)
    assert RenderSettings().resolve(scene).mis == "balance" and RenderSettings().sampler == "mixture"
    assert RenderSettings(sampler="techniques").resolve(scene).mis == "alpha-max"
    assert RenderSettings(sampler="mixture", mis="balance").resolve(scene).mis == "balance"


def test_table_and_search_settings():
    """The table is float32 or fixed16, the search guided or fixed; the 16-bit table holds
    the mixture sampler's one row per cache point, so the techniques sampler cannot take it.
    The sidecar says which table and search a cache method used."""
    with pytest.raises(SettingsError, match="table='half' is not one of float32, fixed16"):
        RenderSettings(table="half")
    with pytest.raises(SettingsError, match="search='linear' is not one of guided, fixed"):
        RenderSettings(search="linear")
    with pytest.raises(SettingsError, match="table='fixed16' needs sampler='mixture'"):
        RenderSettings(sampler="techniques", table="fixed16")
    assert (RenderSettings().table, RenderSettings().search) == ("float32", "guided")
    r = aic_cl.render(occluded_scene(res=8), method="ic", vpls=50, cache_points=8, spp=1, table="fixed16",
                      search="fixed")
    assert (r.stats["table"], r.stats["search"]) == ("fixed16", "fixed")


@pytest.mark.parametrize("sampler", ["mixture", "techniques"])
def test_fixed_search_renders_the_guided_searchs_image(sampler):
    """The fixed-trip search returns the guided search's entry for every u, so the image is the same bits."""
    scene = occluded_scene(res=12)
    a, b = (aic_cl.render(scene, method="aic", vpls=300, cache_points=24, spp=8, seed=3, sampler=sampler,
                          search=search).image for search in ("guided", "fixed"))
    np.testing.assert_array_equal(a, b)


def _ic_table(scene, **settings):
    """The mixture table of ic's cache of 12 cache points for ``scene`` with ``settings``."""
    from aic_cl.frame import prepare_frame
    frame = prepare_frame(scene, RenderSettings(cache_points=12, spp=1, **settings))
    try:
        return get_method("ic").cache(frame).mixture.table
    finally:
        frame.close()


def test_mixture_table_is_a_quarter_of_the_techniques_table():
    """One float32 CDF and one guide table per cache point instead of four."""
    scene = occluded_scene(res=10)
    t, m = (_ic_table(scene, vpls=200, sampler=sampler) for sampler in ("techniques", "mixture"))
    assert (t.techniques, m.techniques) == (4, 1) and t.cache_points == m.cache_points == 13
    assert 3.9 < t.nbytes / m.nbytes <= 4.0


def test_16_bit_table_is_about_half_the_float32_table():
    """2 bytes per (cache point, VPL), plus 4 per block of 64 (the coarse level) and the last
    block's padding, against 4 bytes and the guide table's 4 per 8 VPLs."""
    scene = occluded_scene(res=10)
    f, h = (_ic_table(scene, vpls=1000, table=table) for table in ("float32", "fixed16"))
    assert f.kind == "float32" and h.kind == "fixed16" and f.cache_points == h.cache_points == 13
    nb = -(-h.n // 64)
    assert h.n == f.n > 900 and sum(b.nbytes for b in h.banks) == 13 * nb * 64 * 2 and h.coarse.nbytes == 13 * nb * 4
    assert 0.45 < h.nbytes / f.nbytes < 0.5
