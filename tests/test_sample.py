"""Mixture sampling and MIS (aic_cl/sample.py, cl/sample.cl): the sampling kernel against its
twin, the MIS weights, the pdf each estimate divides by against the frequency of its draws,
accumulation, and the table's banks."""

import dataclasses

import numpy as np
import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl as pytest_generate_tests  # noqa: F401
from scipy import stats

import aic_cl
from aic_cl.contrib import contrib_lum_np
from aic_cl.methods import get_method
from aic_cl.points import LUMINANCE
from aic_cl.frame import prepare_frame
from aic_cl.sample import (DeviceMixture, DeviceReceivers, Mixture, accumulate, accumulate_np, mixture_np,
                           mixture_to_host, sample_vpls, sample_vpls_np)
from aic_cl.settings import RenderSettings

from _scenes import glossy_scene, ic_sampling, light_kinds_room, mitsuba_scene, occluded_scene, random_envmap


@pytest.fixture(scope="module")
def prepared():
    """ic Mixtures for the occluded scene, built through the real stages: the techniques
    sampler with alpha-max (key False) and balance (True), and the mixture sampler
    ("mixture", and "fixed16" with the 16-bit table), all over the same cache points."""
    scene = occluded_scene(res=12)
    base = RenderSettings(vpls=300, cache_points=20, spp=1)
    jobs = {bal: prepare_frame(scene, base.replace(sampler="techniques", mis="balance" if bal else "alpha-max"))
            for bal in (False, True)}
    jobs["mixture"] = prepare_frame(scene, base.replace(sampler="mixture"))
    jobs["fixed16"] = prepare_frame(scene, base.replace(sampler="mixture", table="fixed16"))
    mixes = {bal: get_method("ic").cache(job).mixture for bal, job in jobs.items()}
    yield jobs[False], mixes
    for job in jobs.values():
        job.tracer.close()


# {{{ the kernel against its twin

@pytest.mark.parametrize("balance", [False, True, "mixture", "fixed16"])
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
    # technique and cache point choices sum float32 probabilities on the device: allow a rare flip
    same = j == j_np
    assert same.mean() > 0.98
    np.testing.assert_allclose(est[same], est_np[same], rtol=1e-4, atol=1e-7 * np.abs(est_np).max())
    assert (j >= 0).any()


@pytest.fixture(scope="module")
def wide():
    """ic (both samplers) and uniform mixtures over the receivers of 76 x 76 pixels, enough for every awkward size."""
    scene = occluded_scene(res=76)
    with ic_sampling(scene, vpls=60, cache_points=24, spp=1, sampler="techniques") as (job, mix, dr, dm):
        assert len(job.receivers) >= 126 + 4099
        uniform = get_method("uniform").cache(job).mixture
        mixture_job = dataclasses.replace(job, settings=job.settings.replace(sampler="mixture", mis="balance"))
        mixed = get_method("ic").cache(mixture_job)
        half_job = dataclasses.replace(job, settings=mixture_job.settings.replace(table="fixed16"))
        half = get_method("ic").cache(half_job)
        yield job, {"ic": (mix, dm), "uniform": (uniform, DeviceMixture(job.queue, uniform)),
                    "ic-mixture": (mixed.mixture, DeviceMixture(job.queue, mixed.mixture)),
                    "ic-fixed16": (half.mixture, DeviceMixture(job.queue, half.mixture))}, dr


@pytest.mark.parametrize("count, spp, i0", [(1, 8, 0), (255, 3, 7), (256, 1, 0), (257, 9, 100), (1019, 2, 3),
                                            (4099, 1, 126)])
@pytest.mark.parametrize("method", ["ic", "uniform", "ic-mixture", "ic-fixed16"])
def test_sampling_kernel_matches_twin_at_awkward_sizes(wide, count, spp, i0, method):
    """Receiver counts at work-group edges (the kernel's 64-wide groups), samples per receiver
    across the eight-lane random words; the same draws as the twin but for a rare flip of a
    technique or cache point choice (float32 sums on the device), the same estimates to float32."""
    job, mixes, dr = wide
    mix, dm = mixes[method]
    j, est = sample_vpls(job.queue, dr, job.device_vpls, dm, i0, count, spp, base=5, seed=11)
    assert j.shape == (count, spp) and est.shape == (count, spp, 3)
    j_np, est_np = sample_vpls_np(job.receivers, job.vpls, mix, mix.table.get()[1], job.clamp, i0, count, spp, 5, 11)
    same = j == j_np
    assert same.mean() > 0.98 and (j >= 0).any()
    np.testing.assert_allclose(est[same], est_np[same], rtol=1e-4, atol=1e-7 * np.abs(est_np).max())


@pytest.mark.parametrize("method", ["ic", "ic-mixture"])
def test_fixed_trip_search_draws_the_guided_searchs_samples(wide, method):
    """The fixed-trip search (no guide table, ceil(log2 nv) steps for every u) returns the
    guided search's entry: the same draws and estimates, bit for bit, for 4099 receivers at
    work-group edges and for both samplers (interleaved and one-row tables); nv = 60 is no
    power of two."""
    job, mixes, dr = wide
    mix, dm = mixes[method]
    fixed = DeviceMixture(job.queue, dataclasses.replace(mix, search="fixed"))
    assert "-DAIC_SEARCH_FIXED" in fixed.mix.flags and "-DAIC_SEARCH_FIXED" not in mix.flags
    assert len(job.vpls) & (len(job.vpls) - 1)
    for i0, count, spp in ((0, 1, 8), (126, 4099, 3), (7, 257, 9)):
        a = sample_vpls(job.queue, dr, job.device_vpls, dm, i0, count, spp, base=5, seed=11)
        b = sample_vpls(job.queue, dr, job.device_vpls, fixed, i0, count, spp, base=5, seed=11)
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("make", [glossy_scene, mitsuba_scene], ids=["phong", "mitsuba"])
def test_glossy_sampling_kernel_matches_twin(make):
    with ic_sampling(make(res=12), vpls=300, cache_points=20, spp=1) as (job, mix, dr, dm):
        n = len(job.receivers)
        i0, cnt, spp = 1, min(67, n - 1), 7
        j, est = sample_vpls(job.queue, dr, job.device_vpls, dm, i0, cnt, spp, base=3, seed=9)
        j_np, est_np = sample_vpls_np(job.receivers, job.vpls, mix, mix.table.get()[1], job.clamp, i0, cnt, spp, 3, 9)
    # technique / cache point choices sum float32 probabilities on the device: allow a rare flip
    same = j == j_np
    assert same.mean() > 0.98 and (j >= 0).any()
    np.testing.assert_allclose(est[same], est_np[same], rtol=2e-4, atol=1e-7 * np.abs(est_np).max())


def test_sampling_kernel_matches_twin_with_every_light_kind():
    """The sampling kernel (AIC_SPOT_VPLS, AIC_DIRECTIONAL_VPLS) against its twin on a scene lit
    by a spot, a point light, a sun and a sky."""
    scene = light_kinds_room(random_envmap(h=6, w=12))
    with ic_sampling(scene, vpls=301, cache_points=16, spp=1) as (job, mix, dr, dm):
        assert {"-DAIC_SPOT_VPLS", "-DAIC_DIRECTIONAL_VPLS", "-DAIC_OMNI_VPLS"} <= set(job.device_vpls.flags)
        n = len(job.receivers)
        i0, cnt, spp = 1, min(1003, n - 1), 7
        j, est = sample_vpls(job.queue, dr, job.device_vpls, dm, i0, cnt, spp, base=3, seed=2)
        j_np, est_np = sample_vpls_np(job.receivers, job.vpls, mix, mix.table.get()[1], job.clamp, i0, cnt, spp, 3, 2)
        same = j == j_np
        assert same.mean() > 0.98
        np.testing.assert_allclose(est[same], est_np[same], rtol=1e-4, atol=1e-7 * np.abs(est_np).max())
        kinds = job.vpls.kind[j[j >= 0]]
        assert set(np.unique(kinds)) >= {0, 2, 3}


@pytest.mark.parametrize("n, spp", [(1, 1), (255, 8), (256, 3), (257, 1), (1019, 7), (4099, 2), (5, 0)])
def test_accumulate_matches_twin(ctx_factory, n, spp):
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(n + spp)
    vis = rng.random((n, spp)) < 0.6
    est = (rng.random((n, spp, 3)) * 10.0 ** rng.uniform(-6, 3, (n, spp, 1))).astype(np.float32)
    got = accumulate(queue, vis, est)
    assert got.shape == (n, 3) and got.dtype == np.float32
    np.testing.assert_allclose(got, accumulate_np(vis, est), rtol=1e-6)  # float32 of a double sum
    sums, peak = accumulate(queue, vis, est, peak=True)
    _, want_peak = accumulate_np(vis, est, peak=True)
    assert np.array_equal(sums, got) and peak.shape == (n,) and peak.dtype == np.float32
    np.testing.assert_allclose(peak, want_peak, rtol=1e-6, atol=0)  # one float32 luminance, contraction aside
    assert (peak[~vis.any(axis=1)] == 0).all()

# }}}


# {{{ MIS and the pdf of the draws

@pytest.mark.parametrize("balance", [False, True, "mixture", "fixed16"])
def test_mis_weights_sum_to_one_where_a_vpl_is_drawable(prepared, balance):
    """For every receiver: every VPL is drawable (the conservative technique), and
    sum_t w_t(j) = 1 wherever some technique can draw j."""
    job, mixes = prepared
    mix = mixes[balance]
    pdf = mix.table.get()[0]  # the CDF steps, as the kernel reads them
    for i in range(0, len(job.receivers), 7):
        c, p, w = mixture_np(mix, pdf, i)
        drawable = (p > 0).any(axis=0)
        assert drawable.all()  # the conservative technique keeps every VPL drawable
        np.testing.assert_allclose(w.sum(axis=0)[drawable], 1.0, rtol=1e-12)


#: samples per receiver of the counting batch, and of the batch that learns the pdfs
_N, _N_LEARN = 2**20, 2**14


def _frequency_test(job, mix, i, seed):
    """The kernel's draws at receiver ``i`` against the pdfs it reports: the chi-square p-value
    over VPLs, and the z-score of the draws of the VPLs each technique wins (the largest
    ``c_t p_t(j)`` of the twin, :func:`mixture_np`), one per technique that wins some."""
    q = job.queue
    one = slice(i, i + 1)
    dr, dm = DeviceReceivers(q, job.receivers.take(one)), DeviceMixture(q, mix.take(one))
    lum = contrib_lum_np(job.receivers.take(one), job.vpls, job.clamp)[0]
    # the pdf each estimate divides by: est = C_ij / pdf, so pdf = Y(C_ij) / Y(est)
    j, est = (a[0] for a in sample_vpls(q, dr, job.device_vpls, dm, 0, 1, _N_LEARN, base=0, seed=seed))
    kept = j >= 0
    reported = lum[j[kept]] / (est[kept].astype(np.float64) @ LUMINANCE)
    pdf = np.zeros(len(job.vpls))
    pdf[j[kept]] = reported
    np.testing.assert_allclose(reported, pdf[j[kept]], rtol=1e-5)  # one pdf per VPL at a receiver
    # an independent batch (other sample indices) counts the draws of each VPL
    j2 = sample_vpls(q, dr, job.device_vpls, dm, 0, 1, _N, base=_N_LEARN, seed=seed)[0][0]
    counts = np.bincount(j2[j2 >= 0], minlength=len(job.vpls))
    # categories: each VPL expected at least 5 times, and all else (the rest, no estimate)
    big = np.flatnonzero(_N * pdf >= 5)
    big = big[np.argsort(pdf[big])]
    while _N * (1 - pdf[big].sum()) < 5 and len(big) > 1:
        big = big[1:]  # fold the rarest VPL into the rest until it is expected 5 times
    assert len(big) >= 20
    observed = np.append(counts[big], _N - counts[big].sum())
    expected = np.append(_N * pdf[big], _N * (1 - pdf[big].sum()))
    p_value = stats.chisquare(observed, expected).pvalue
    # pooled by winning technique: a pdf off by a factor on one technique shifts all its VPLs
    c, p, _ = mixture_np(mix, mix.table.get()[0], i)
    winner = np.argmax(c[:, None] * p, axis=0)
    z = {}
    for t in np.unique(winner[pdf > 0]):
        e = _N * pdf[(winner == t) & (pdf > 0)].sum()
        z[int(t)] = (counts[(winner == t) & (pdf > 0)].sum() - e) / np.sqrt(e * max(1 - e / _N, 1 / _N))
    return p_value, z


@pytest.mark.parametrize("kind", ["alpha-max", "balance", "uniform", "mixture", "fixed16"])
def test_reported_pdf_is_the_frequency_of_each_draw(prepared, kind):
    """The pdf the kernel divides an estimate by is the probability that it draws that VPL
    with an estimate: alpha-max keeps a draw of VPL j only from j's winning technique t, so
    P = c_t p_t(j); balance keeps every draw, P = sum_t c_t p_t(j); uniform draws by power;
    the mixture sampler draws a cache point, then VPL j from its one row, P = sum_k w_k p_k(j);
    with the 16-bit table p_k(j) is its rows' exact step_c * step_f / 2^39.

    At three lit receivers, a first batch of 2^14 samples reads each drawn VPL's pdf off
    its estimates (pdf = Y(C_ij) / Y(est); every draw of a VPL must give the same), then an
    independent batch of 2^20 samples counts the draws.  Tolerances, at each receiver:
    Pearson's chi-square over the VPLs expected at least 5 times plus one category for the
    rest (other VPLs, samples with no estimate) gives p > 1e-4; pooled over the VPLs each
    technique wins, the draws are within 4.5 binomial standard deviations of the reported
    pdfs' sum (two-sided 7e-6).  The seeds are fixed, so the test is deterministic.
    Checked by changing the kernel's factor: a reported pdf 5 % off on F (85 % of the draws),
    25 % off on U (2 % of the draws, at one of the receivers) or 50 % off on B or C fails it
    (for uniform, whose one technique is F, the first), each with a pooled |z| of 9.6 to 188."""
    job, mixes = prepared
    mix = (get_method("uniform").cache(job).mixture if kind == "uniform"
           else mixes[kind] if kind in ("mixture", "fixed16") else mixes[kind == "balance"])
    if kind == "balance":
        assert mix.balance
    lum = contrib_lum_np(job.receivers, job.vpls, job.clamp)
    lit = np.flatnonzero((lum > 0).sum(axis=1) >= 100)
    for i in lit[[0, len(lit) // 2, -1]]:
        p, z = _frequency_test(job, mix, int(i), seed=17)
        assert p > 1e-4 and all(abs(v) < 4.5 for v in z.values()), (i, p, z)

def test_mixture_sampler_draws_the_balance_heuristics_mixture(prepared):
    """The mixture sampler's pdf at a receiver, sum_k w_k p_k(j) over its cache points' one
    rows, is the techniques sampler's balance denominator sum_t c_t p_t(j) over the same cache
    points wherever those cache points have the same techniques of zero mass (both then
    renormalise the fractions over the same techniques: one estimator, drawn two ways);
    elsewhere both are distributions over the same drawable VPLs.
    Tolerance: a CDF step is a difference of two float32 values <= 1, off by up to 2^-24
    each, so 3e-7 absolute plus 1e-5 relative (float32 weights and fractions)."""
    job, mixes = prepared
    tech, mixed = mixes[True], mixes["mixture"]
    assert mixed.techniques == 1 and mixed.table.cache_points == tech.table.cache_points
    np.testing.assert_array_equal(mixed.rec, tech.rec)
    pdf_t, pdf_m = tech.table.get()[0], mixed.table.get()[0]
    flags = np.asarray(tech.table.flags).reshape(-1, tech.techniques)
    same = 0
    for i in range(len(job.receivers)):
        c, p, _ = mixture_np(tech, pdf_t, i)
        _, q, _ = mixture_np(mixed, pdf_m, i)
        denom = (c[:, None] * p).sum(axis=0)
        np.testing.assert_array_equal(q[0] > 0, denom > 0)
        r = tech.rec[i][tech.rec[i] >= 0]
        if (flags[r] == flags[r[0]]).all():
            np.testing.assert_allclose(q[0], denom, rtol=1e-5, atol=3e-7)
            same += 1
    assert same >= 20 and same < len(job.receivers)  # both kinds of receiver are there

# }}}


# {{{ the table the kernel reads

def test_mixture_needs_a_table_of_its_techniques(prepared):
    job, mixes = prepared
    mix = mixes[False]
    with pytest.raises(ValueError, match="needs a table of as many"):
        Mixture(table=mix.table, techniques=1, rec=mix.rec, weight=mix.weight, fractions=mix.fractions[:1],
                alpha=mix.alpha[:1])
    host = mixture_to_host(mix)
    assert not host.table.on_device and host.techniques == mix.techniques
    q = job.queue
    dr = DeviceReceivers(q, job.receivers)
    a = sample_vpls(q, dr, job.device_vpls, DeviceMixture(q, mix), 0, 50, 4, base=0, seed=1)
    b = sample_vpls(q, dr, job.device_vpls, DeviceMixture(q, host), 0, 50, 4, base=0, seed=1)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)  # the host form draws bitwise as the device form


@pytest.mark.parametrize("table", ["float32", "fixed16"])
def test_table_split_into_banks_gives_the_same_image(monkeypatch, table):
    """A cache table larger than the device's largest buffer lives in several buffers; the
    sampler finds each cache point in its bank, so the image does not change."""
    from aic_cl.cdf import CdfTable, Table16
    scene = occluded_scene(res=10)
    s = RenderSettings(vpls=200, cache_points=24, spp=4, quiet=True, table=table)
    one = aic_cl.render(scene, method="ic", settings=s)
    monkeypatch.setattr(CdfTable, "MAX_BUFFER", 7 * 4 * 200 * 4)  # 7 cache points per bank: 4 banks
    monkeypatch.setattr(Table16, "MAX_BUFFER", 7 * 256 * 2)       # likewise (200 VPLs: 4 blocks of 64)
    banked = aic_cl.render(scene, method="ic", settings=s)
    np.testing.assert_array_equal(one.image, banked.image)


def test_16_bit_table_host_and_device_forms(prepared):
    """The 16-bit table goes to the host (picklable) and back, banked anew, and draws the same bits."""
    import pickle

    job, mixes = prepared
    mix = mixes["fixed16"]
    host = pickle.loads(pickle.dumps(mixture_to_host(mix)))
    assert not host.table.on_device and host.table.kind == "fixed16" and host.table.to_host() is host.table
    with pytest.raises(ValueError, match="to_device"):
        host.table.args
    q = job.queue
    dr = DeviceReceivers(q, job.receivers)
    a = sample_vpls(q, dr, job.device_vpls, DeviceMixture(q, mix), 0, 50, 4, base=0, seed=1)
    banked = dataclasses.replace(host, table=host.table.to_device(q, max_buffer=6 * mix.table.row_entries * 2))
    assert mix.table.cache_points == 21 and len(banked.table.banks) == 4 and banked.table.bank_cache_points == 6
    for other in (host, banked):
        b = sample_vpls(q, dr, job.device_vpls, DeviceMixture(q, other), 0, 50, 4, base=0, seed=1)
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
    for x, y in zip(mix.table.get(), banked.table.get()):
        np.testing.assert_array_equal(x, y)

# }}}
