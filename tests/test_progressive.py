"""Progressive renders: jittered camera rays with Mitsuba's pixel filters, consistent VPL sets,
the bound that fades (aic_cl.progressive)."""

import math

import numpy as np
import pytest

import aic_cl
from aic_cl.errors import SettingsError
from aic_cl.points import Clamp
from aic_cl.progressive import faded_clamp
from aic_cl.settings import RenderSettings
from aic_cl.surface import camera_samples

from _scenes import Camera, Material, closed_box, lookat, make_scene, occluded_scene, quad
from _stats import assert_mean_matches_reference

#: film x of the emitter's edge in :func:`_edge_scene` (pixel 10 is 70 % covered)
EDGE_X, EDGE_W = 10.3, 16


def _edge_scene():
    """A camera looking straight down at an emitting half-plane (radiance 1) whose edge runs
    along the film column x = 10.3; max_depth 1 (only the emission the camera sees)."""
    cam = Camera(lookat((0, 0, 3.0), (0, 0, 0), (0, 1, 0)), fov_x=60.0, width=EDGE_W, height=4)
    tx = math.tan(math.radians(30.0))
    x_e = 3 * tx * (2 * EDGE_X / EDGE_W - 1)  # the world x seen at film x = EDGE_X
    tris = quad((x_e + 2.0, 0, 0), (2.0, 0, 0), (0, 3.0, 0))  # front side +z, towards the camera
    return make_scene(tris, [Material("lamp", reflectance=np.zeros(3))], [0, 0], tri_emission=np.ones((2, 3)),
                      camera=cam, max_depth=1)


def test_default_renders_keep_pixel_centres():
    scene = closed_box(res=8)
    s = RenderSettings().resolve(scene)
    assert s.pixel_filter == "centre" and not s.progressive and s.clamp_fade == 0
    c = RenderSettings(consistent=True).resolve(scene)
    assert c.pixel_filter == "scene" and c.progressive and c.clamp_fade == 0.25
    assert RenderSettings(consistent=True, clamp_mode="none").resolve(scene).clamp_fade == 0
    np.testing.assert_array_equal(camera_samples(scene.camera)[:3], [[0.5, 0.5], [1.5, 0.5], [2.5, 0.5]])


def test_camera_jitter_is_keyed_by_seed_and_pass_alone():
    cam = closed_box(res=8).camera
    a, b = camera_samples(cam, 3, 1, jitter=True), camera_samples(cam, 3, 1, jitter=True)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, camera_samples(cam, 4, 1, jitter=True))
    assert not np.array_equal(a, camera_samples(cam, 3, 2, jitter=True))
    off = a - camera_samples(cam)
    assert np.all((off >= -0.5) & (off < 0.5))


def test_jittered_box_filter_converges_to_pixel_coverage():
    """With the box filter a pixel is the mean over its area: 0.7 where the edge covers 70 % of
    it (256 passes: binomial standard error 0.029 per pixel, 4 rows, so 0.06 is ~4 sigma)."""
    img = aic_cl.render(_edge_scene(), pixel_filter="box", spp=256).image[..., 1]
    np.testing.assert_array_equal(img[:, :10], 0)
    np.testing.assert_array_equal(img[:, 11:], 1)
    assert abs(img[:, 10].mean() - 0.7) < 0.06
    centre = aic_cl.render(_edge_scene()).image[..., 1]
    np.testing.assert_array_equal(centre[:, 10], 1)  # the centre (10.5) lies on the emitter


def test_tent_filter_blurs_the_edge_into_the_next_pixel():
    """The tent (radius 1) reaches pixel 9 from samples beyond the edge: its weighted mean is
    about 0.02 / 1 (the tent's mass over x > 10.3 seen from 9.5), pixel 10 about 0.68."""
    img = aic_cl.render(_edge_scene(), pixel_filter="tent", spp=256).image[..., 1]
    assert 0.005 < img[:, 9].mean() < 0.05
    assert abs(img[:, 10].mean() - 0.68) < 0.06
    np.testing.assert_array_equal(img[:, :8], 0)


@pytest.mark.parametrize("method", ["uniform", "ic", "aic"])
def test_sampled_methods_are_unbiased_against_the_reference_of_the_same_passes(method):
    """Jittered tent-filtered passes: the mean over seeds of a sampled method equals the
    reference rendered with the same VPL set and the same camera rays (4 passes each)."""
    scene = occluded_scene(res=16)
    common = dict(vpls=400, pixel_filter="tent")
    ref = aic_cl.render(scene, "reference", spp=4, **common).image
    imgs = np.stack([aic_cl.render(scene, method, spp=16, pass_spp=4, cache_points=24, seed=s, **common).image
                     for s in range(16)])
    assert_mean_matches_reference(imgs, ref)


def test_consistent_furnace_converges_to_the_analytic_radiance():
    """Closed box, albedo 0.5, no bound: 1 / (1 - a) = 2 everywhere.  Without a bound the
    creases make the per-pixel error heavy-tailed, so the measure is the median absolute
    error: 32 VPL sets average to about 1 / sqrt(32) of one set's (measured 0.12-0.25 over
    seeds; asserted below 0.5), and the image mean to 2 within 0.06 (measured 0.037 at most
    over 3 seeds)."""
    scene = closed_box(albedo=0.5, max_depth=-1, res=8)
    err_one = np.mean([np.median(np.abs(aic_cl.render(scene, vpls=150, clamp_mode="none", vpl_seed=s).image - 2))
                       for s in range(4)])
    run = aic_cl.render(scene, vpls=150, clamp_mode="none", consistent=True, spp=32)
    assert run.stats["vpl_sets"] == 32 and run.stats["passes"] == 32 and run.stats["consistent"]
    err_all = np.median(np.abs(run.image - 2.0))
    assert err_all < 0.5 * err_one, (err_all, err_one)
    assert abs(run.image.mean() - 2.0) < 0.06


def test_consistent_sampled_method_is_unbiased_against_the_consistent_reference():
    """uniform with a new VPL set every 2 passes against the reference of the same sets and rays."""
    scene = occluded_scene(res=16)
    common = dict(vpls=200, consistent=True, set_passes=2)
    ref = aic_cl.render(scene, "reference", spp=4, **common)
    assert ref.stats["vpl_sets"] == 2 and len(set(ref.stats["clamp_values"])) == 2  # the bound fades by default
    imgs = np.stack([aic_cl.render(scene, "uniform", spp=16, pass_spp=4, seed=s, **common).image
                     for s in range(16)])
    assert_mean_matches_reference(imgs, ref.image)


def test_faded_clamp_steps():
    c = Clamp("rmin", 1.0)
    assert faded_clamp(c, 0, 0.25) == c and faded_clamp(c, 14, 0.25) == Clamp("rmin", 2 ** -0.75)
    assert faded_clamp(c, 15, 0.25) == Clamp("rmin", 0.5)
    assert faded_clamp(Clamp("gmax", 2.0), 15, 0.25) == Clamp("gmax", 8.0)  # r_min halved: G bound x 4
    assert faded_clamp(Clamp("none"), 99, 0.4) == Clamp("none")
    assert faded_clamp(c, 99, 0.0) == c


def test_fading_bound_converges_where_a_fixed_one_stays_biased():
    """Furnace (a = 0.5, one bounce: 1 + a = 1.5) with a large r_min (0.6, a sixth of the
    diagonal): the fixed bound loses energy near every crease whatever the number of sets;
    fading it (b = 0.45 over 48 sets) removes most of that loss."""
    scene = closed_box(albedo=0.5, max_depth=3, res=8)
    common = dict(vpls=200, consistent=True, spp=48, clamp_mode="rmin", clamp=0.6)
    fixed = aic_cl.render(scene, clamp_fade=0.0, **common)
    faded = aic_cl.render(scene, clamp_fade=0.45, **common)
    assert len(set(faded.stats["clamp_values"])) > 4
    loss_fixed, loss_faded = 1.75 - fixed.image.mean(), 1.75 - faded.image.mean()
    assert loss_fixed > 0.05, loss_fixed
    assert abs(loss_faded) < 0.4 * loss_fixed, (loss_faded, loss_fixed)


def test_bad_progressive_settings_are_one_clear_error():
    with pytest.raises(SettingsError, match="pixel_filter"):
        RenderSettings(pixel_filter="lanczos")
    with pytest.raises(SettingsError, match="clamp_fade needs consistent"):
        RenderSettings(clamp_fade=0.2)
    with pytest.raises(SettingsError, match="clamp_fade"):
        RenderSettings(consistent=True, clamp_fade=0.5)
    with pytest.raises(SettingsError, match="set_passes"):
        RenderSettings(set_passes=0)


def test_progressive_renders_refuse_another_executor():
    class Remote:
        pass

    from aic_cl import driver
    with pytest.raises(SettingsError, match="this machine"):
        driver.render(closed_box(res=4), "reference", executor=Remote(), consistent=True)


def test_cli_consistent_render_writes_its_passes_and_sets(tmp_path, capsys):
    import json

    from aic_cl.cli import render_main
    out = str(tmp_path / "cb.exr")
    assert render_main([aic_cl.bundled_scene(), "-o", out, "--width", "16", "--height", "16", "--vpls", "64",
                        "--method", "uniform", "--consistent", "--spp", "8", "--pass-spp", "2", "--set-passes", "2",
                        "-q"]) == 0
    with open(str(tmp_path / "cb.json")) as fh:
        st = json.load(fh)
    assert (st["consistent"], st["passes"], st["vpl_sets"], st["pixel_filter"]) == (True, 4, 2, "tent")
    assert st["vpl_paths"] > 0 and len(st["clamp_values"]) == 2 and "vpls" in st["stages"] and "film" in st["stages"]
    assert render_main([aic_cl.bundled_scene(), "-o", out, "--clamp-fade", "0.3", "-q"]) == 2
    assert "clamp_fade needs consistent" in capsys.readouterr().err
