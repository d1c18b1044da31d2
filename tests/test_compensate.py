"""Bias compensation (aic_cl.compensate): the light the geometry-term bound removes, paid back
by gathering, checked on the furnace, whose answer is known."""

import json

import numpy as np
import pytest

import aic_cl
from aic_cl.compensate import cut_fraction
from aic_cl.errors import SettingsError
from aic_cl.points import Clamp
from aic_cl.settings import RenderSettings

from _scenes import closed_box

#: the furnace at max_depth 3 (emission, direct light, one bounce): 1 + a + a^2 with a = 0.5
FURNACE_TRUTH = 1.75


def _furnace_means(seeds, **kw):
    scene = closed_box(albedo=0.5, max_depth=3, res=8)
    return np.array([aic_cl.render(scene, vpls=1000, vpl_seed=s, seed=s, **kw).image.mean(dtype=np.float64)
                     for s in seeds])


def test_cut_fraction_is_the_share_of_g_the_bound_removes():
    r2 = np.array([0.01, 0.25, 0.36, 1.0])
    cut = cut_fraction(Clamp("rmin", 0.6), r2, np.ones(4), np.ones(4))
    rm2 = float(np.float32(0.6)) ** 2
    assert np.allclose(cut, [1 - 0.01 / rm2, 1 - 0.25 / rm2, 1 - 0.36 / rm2, 0.0])
    assert cut[3] == 0 and cut[2] < 1e-6
    # gmax: G = cos cos / r^2 = 0.5 / 0.01 = 50 above g_max 10 loses 1 - 10 / 50
    cut = cut_fraction(Clamp("gmax", 10.0), np.array([0.01, 0.01, 1.0]), np.array([0.5, 0.0, 1.0]), np.ones(3))
    assert np.allclose(cut, [0.8, 0.0, 0.0])
    assert not cut_fraction(Clamp("none"), r2, np.ones(4), np.ones(4)).any()


@pytest.mark.parametrize("mode,value,gather", [("rmin", 0.6, 1024), ("gmax", 2.0, 1024), ("rmin", 0.6, 97)])
def test_compensation_converges_to_the_unbounded_value_where_the_bound_stays_biased(mode, value, gather):
    """Furnace (a = 0.5, max_depth 3: 1.75), 1000 VPLs, a large bound (r_min 0.6, a sixth of
    the diagonal; or g_max 2); the gathers sum every VPL, or a reweighted subset of 97.  Over 4 VPL sets (and compensation seeds), paired with the
    unbounded reference of each set: the bounded image loses over 0.05 (more than 8 standard
    errors of the paired difference); with the compensation 3 gathers deep the difference is
    within 4 standard errors (+ 0.002), and the mean is within 0.015 of 1.75 (the unbounded
    VPL estimate's own deficit is about 0.007 at 1000 VPLs)."""
    seeds = range(4)
    none = _furnace_means(seeds, clamp_mode="none")
    bounded = _furnace_means(seeds, clamp_mode=mode, clamp=value)
    comp = _furnace_means(seeds, clamp_mode=mode, clamp=value, compensate=3, compensate_samples=16,
                          compensate_vpls=gather)
    loss, left = none - bounded, none - comp
    se_loss = loss.std(ddof=1) / 2
    se_left = left.std(ddof=1) / 2
    assert loss.mean() > 0.05 and loss.mean() > 8 * se_loss, (loss, se_loss)
    assert abs(left.mean()) <= 4 * se_left + 0.002, (left, se_left)
    assert abs(comp.mean() - FURNACE_TRUTH) < 0.015, comp
    assert abs(bounded.mean() - FURNACE_TRUTH) > 0.05


def test_one_gather_pays_back_most_and_deeper_gathers_the_rest():
    """Each gather is bounded itself, so one level leaves a loss of order c^2 (c the share
    cut): on the furnace one level adds over 80 % of what three add, and a deeper gather
    only adds light (the first level's rays are the same)."""
    scene = closed_box(albedo=0.5, max_depth=3, res=8)
    common = dict(vpls=1000, clamp_mode="rmin", clamp=0.6, compensate_samples=16)
    bounded = aic_cl.render(scene, **common).image
    one = aic_cl.render(scene, compensate=1, **common).image
    three = aic_cl.render(scene, compensate=3, **common).image
    assert np.all(three >= one) and np.all(one >= bounded)
    added1, added3 = one.mean() - bounded.mean(), three.mean() - bounded.mean()
    assert 0.8 * added3 < added1 < added3, (added1, added3)


def test_compensation_only_adds_and_records_what_it_traced():
    """The reference part is the same bits; the compensation adds non-negative light; the
    sidecar lists the setting in ``features`` and what it traced in ``compensation``."""
    scene = closed_box(albedo=0.5, max_depth=3, res=8)
    plain = aic_cl.render(scene, vpls=200, clamp=0.6)
    comp = aic_cl.render(scene, vpls=200, clamp=0.6, compensate=1, compensate_samples=2)
    assert np.all(comp.image >= plain.image) and comp.image.mean() > plain.image.mean()
    st = comp.stats["compensation"]
    assert (st["levels"], st["samples"], st["vpls"], st["rays"]) == (1, 2, 1024, 2 * 64)
    assert 0 < st["gathers"] < st["rays"] and st["shadow_rays"] > 0
    assert comp.stats["features"]["compensation"] == 1
    assert {"compensate_rays", "compensate_gather"} <= set(comp.stats["stages"])
    assert "compensation" not in plain.stats and "compensation" not in plain.stats["features"]


def test_compensation_in_sampled_and_progressive_renders():
    scene = closed_box(albedo=0.5, max_depth=3, res=8)
    ic = aic_cl.render(scene, "ic", vpls=200, clamp=0.6, cache_points=8, spp=8, compensate=1)
    assert ic.stats["compensation"]["rays"] == 64
    prog = aic_cl.render(scene, "uniform", vpls=200, clamp=0.6, consistent=True, spp=8, pass_spp=4, compensate=1)
    assert prog.stats["passes"] == 2 and prog.stats["compensation"]["rays"] == 2 * 64
    plain = aic_cl.render(scene, "uniform", vpls=200, clamp=0.6, consistent=True, spp=8, pass_spp=4)
    assert prog.image.mean() > plain.image.mean()


def test_bad_compensation_settings_are_one_clear_error():
    with pytest.raises(SettingsError, match="compensate needs a bound"):
        RenderSettings(compensate=1, clamp_mode="none")
    with pytest.raises(SettingsError, match="compensate=5"):
        RenderSettings(compensate=5)
    with pytest.raises(SettingsError, match="compensate_samples"):
        RenderSettings(compensate=1, compensate_samples=0)
    with pytest.raises(SettingsError, match="compensate_vpls"):
        RenderSettings(compensate=1, compensate_vpls=-3)


def test_cli_compensate_writes_its_record(tmp_path, capsys):
    from aic_cl.cli import render_main
    out = str(tmp_path / "cb.exr")
    assert render_main([aic_cl.bundled_scene(), "-o", out, "--width", "16", "--height", "16", "--vpls", "64",
                        "--compensate", "2", "-q"]) == 0
    with open(str(tmp_path / "cb.json")) as fh:
        st = json.load(fh)
    assert st["compensation"]["levels"] == 2 and st["features"]["compensation"] == 2
    assert render_main([aic_cl.bundled_scene(), "-o", out, "--compensate", "1", "--clamp-mode", "none", "-q"]) == 2
    assert "compensate needs a bound" in capsys.readouterr().err
