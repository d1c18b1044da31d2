"""Sampled methods: the registry, the sampling kernel against its twin, MIS structure, unbiasedness."""

import numpy as np
import pytest

import aic_cl
from aic_cl.errors import SettingsError
from aic_cl.methods import get_method, method_names
from aic_cl.render import start_job
from aic_cl.sample import DeviceMixture, DeviceReceivers, mixture_np, sample_vpls, sample_vpls_np
from aic_cl.settings import RenderSettings

from _scenes import occluded_scene
from _stats import assert_mean_matches_reference


def test_registry_and_unknown_method():
    assert {"reference", "uniform", "ic"} <= set(method_names())
    with pytest.raises(SettingsError, match="known methods: .*ic.*reference.*uniform"):
        get_method("nope")


@pytest.fixture(scope="module")
def prepared():
    """ic Mixtures (alpha-max and balance) for the occluded scene, built through the real stages."""
    scene = occluded_scene(res=12)
    base = RenderSettings(vpls=300, cache_points=20, spp=1)
    jobs = {bal: start_job(scene, base.replace(mis="balance" if bal else "alpha-max")) for bal in (False, True)}
    mixes = {bal: get_method("ic").prepare(job) for bal, job in jobs.items()}
    yield jobs[False], mixes
    for job in jobs.values():
        job.tracer.close()


@pytest.mark.parametrize("balance", [False, True])
def test_sampling_kernel_matches_twin(prepared, balance):
    job, mixes = prepared
    mix = mixes[balance]
    q = job.queue
    dr, dm = DeviceReceivers(q, job.receivers), DeviceMixture(q, mix)
    n = len(job.receivers)
    i0, cnt, spp = 3, min(37, n - 3), 7
    j, est = sample_vpls(q, dr, job.device_vpls, dm, i0, cnt, spp, base=11, seed=5)
    cdf = mix.table.get()[1]
    j_np, est_np = sample_vpls_np(job.receivers, job.vpls, mix, cdf, job.clamp, i0, cnt, spp, 11, 5)
    # technique and record choices sum float32 probabilities on the device: allow a rare flip
    same = j == j_np
    assert same.mean() > 0.98
    np.testing.assert_allclose(est[same], est_np[same], rtol=1e-4, atol=1e-7 * np.abs(est_np).max())
    assert (j >= 0).any()


@pytest.mark.parametrize("balance", [False, True])
def test_mis_weights_sum_to_one_and_estimator_is_exact_in_expectation(prepared, balance):
    """For every receiver: sum_t w_t(j) = 1 wherever some technique can draw j, and the exact
    expectation sum_t c_t sum_j p_t(j) [estimate] equals the sum of the contributions."""
    job, mixes = prepared
    mix = mixes[balance]
    pdf = mix.table.get()[0]  # the CDF steps, as the kernel reads them
    from aic_cl.contrib import contrib_lum_np
    lum = contrib_lum_np(job.receivers, job.vpls, job.clamp)
    for i in range(0, len(job.receivers), 7):
        c, p, w = mixture_np(mix, pdf, i)
        drawable = (p > 0).any(axis=0)
        assert drawable.all()  # the conservative technique keeps every VPL drawable
        np.testing.assert_allclose(w.sum(axis=0)[drawable], 1.0, rtol=1e-12)
        # one-sample MIS: estimate of technique t at j is w_t f / (c_t p_t)
        with np.errstate(divide="ignore", invalid="ignore"):
            e = np.where(p > 0, w * lum[i][None] / (c[:, None] * p), 0.0)
        expect = (c[:, None] * p * e).sum()
        assert expect == pytest.approx(lum[i].sum(), rel=1e-9)


@pytest.mark.parametrize("method", ["uniform", "ic", "aic", "aic-insert-only", "aic-weights-only"])
def test_sampled_methods_are_unbiased(method):
    """The mean of 16 independent 16-spp renders matches the reference.

    Tolerance: the deviation of the mean from the reference in units of its standard error
    over the 16 renders, per 4x4 block of pixels (single pixels in the penumbra are too
    heavy-tailed for a z-test at this sample count: a pixel lit by a few VPLs that a render
    draws rarely has a badly estimated spread); 16 blocks x 3 channels, so |z| > 4.5 has
    probability ~3e-4 for an unbiased estimator.  The image mean agrees within 3 standard
    errors.
    """
    scene = occluded_scene(res=16)
    ref = aic_cl.render(scene, vpls=400).image
    imgs = np.stack([aic_cl.render(scene, method=method, vpls=400, cache_points=24, spp=16, seed=s).image
                     for s in range(16)])
    assert_mean_matches_reference(imgs, ref)


def test_rmse_falls_with_spp():
    """RMSE against the reference falls about as 1/sqrt(spp): x4 samples, about /2 error."""
    scene = occluded_scene(res=16)
    ref = aic_cl.render(scene, vpls=300).image
    rmse = {}
    for spp in (2, 8, 32):
        errs = [np.sqrt(((aic_cl.render(scene, method="ic", vpls=300, cache_points=24, spp=spp, seed=s).image - ref)
                         ** 2).mean()) for s in range(4)]
        rmse[spp] = np.mean(errs)
    assert 1.5 < rmse[2] / rmse[8] < 2.7 and 1.5 < rmse[8] / rmse[32] < 2.7, rmse


def test_ic_beats_uniform_in_the_cornell_box():
    """Measured at 64x64 (3 seeds): RMSE 0.042 (ic) against 0.098 (uniform) at 8 spp."""
    scene = aic_cl.load_scene(aic_cl.bundled_scene(), resx=64, resy=64)
    ref = aic_cl.render(scene, vpls=400).image
    err = {m: np.mean([np.sqrt(((aic_cl.render(scene, method=m, vpls=400, cache_points=64, spp=8, seed=s).image - ref)
                                ** 2).mean()) for s in range(3)]) for m in ("uniform", "ic")}
    assert err["ic"] < 0.7 * err["uniform"], err


def test_stats_record_the_samples_and_passes():
    scene = occluded_scene(res=8)
    r = aic_cl.render(scene, method="ic", vpls=100, cache_points=10, spp=20)
    assert r.stats["spp"] == 20 and r.stats["passes"] == 3 and r.stats["cache_points"] == 10
    assert r.stats["rays"]["cache"] > 0 and r.stats["mis"] == "alpha-max"
    t = aic_cl.render(scene, method="uniform", vpls=100, time_budget=1.0)
    assert t.stats["spp"] >= 1 and t.stats["time_budget"] == 1.0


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


def test_table_split_into_banks_gives_the_same_image(monkeypatch):
    """A cache table larger than the device's largest buffer lives in several buffers; the
    sampler finds each record in its bank, so the image does not change."""
    from aic_cl.cdf import CdfTable
    scene = occluded_scene(res=10)
    s = RenderSettings(vpls=200, cache_points=24, spp=4, quiet=True)
    one = aic_cl.render(scene, method="ic", settings=s)
    monkeypatch.setattr(CdfTable, "MAX_BUFFER", 7 * 4 * 200 * 4)  # 7 records per bank: 4 banks
    banked = aic_cl.render(scene, method="ic", settings=s)
    np.testing.assert_array_equal(one.image, banked.image)
