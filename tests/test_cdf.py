"""CDF tables and sampling on the device against their numpy twins, at awkward sizes.

Tolerances: a table equals ``build_cdfs_np(w, block=table.block)`` bit for bit (the same
arithmetic); against the plain float64 reasoning (one sequential ``np.cumsum`` per row,
divided by the row sum, rounded once) the cdf is within 1 float32 ulp and the pdf within
1 ulp (relative error <= 1e-6 where it is a normal float32).  Sampling: identical integers.
"""

import numpy as np
import pyopencl as cl
import pyopencl.array as cla
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl as pytest_generate_tests  # noqa: F401
from scipy import stats

from aic_cl import cdf
from aic_cl.cdf import CDF_INVALID, CDF_ZERO_MASS, U_MAX

TINY = np.finfo(np.float32).tiny


def _ulps(a, b):
    """|a - b| in float32 ulps of the larger magnitude (ulps of subnormals included)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    sp = np.spacing(np.maximum(np.abs(a), np.abs(b)).astype(np.float32)).astype(np.float64)
    return np.abs(a - b) / sp


def _reference(w):
    """Plain float64 reasoning: cleaned weights, one sequential cumsum, divided by the row sum."""
    w = np.asarray(w, np.float32)
    with np.errstate(invalid="ignore"):
        c = np.where(np.isfinite(w) & (w > 0), w, 0).astype(np.float64)
    pre = np.cumsum(c, axis=1)
    mass = pre[:, -1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(mass > 0, c / mass, 0), np.where(mass > 0, pre / mass, 0), mass[:, 0]


def _weights(rows, n, seed, zeros=0.2):
    rng = np.random.default_rng(seed)
    w = (rng.random((rows, n)) * 10 ** rng.uniform(-3, 3, (rows, n))).astype(np.float32)
    w[rng.random((rows, n)) < zeros] = 0
    return w


def _check_table(table, w):
    pdf, cdf_, mass, flags = table.get()
    # bit for bit the twin with the table's blocks
    tw = cdf.build_cdfs_np(w, block=table.block)
    for got, want in zip((pdf, cdf_, mass, flags), tw):
        assert got.dtype == want.dtype and got.shape == want.shape
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(table.mass_dev.get(), mass.astype(np.float32))
    np.testing.assert_array_equal(table.flags_dev.get(), flags)
    # the plain float64 reasoning within an ulp
    pdf_r, cdf_r, mass_r = _reference(w)
    assert _ulps(cdf_, cdf_r).max(initial=0) <= 1
    assert _ulps(pdf, pdf_r).max(initial=0) <= 1
    normal = pdf_r >= TINY
    np.testing.assert_array_less(np.abs(pdf[normal] - pdf_r[normal]), 1e-6 * pdf_r[normal])
    np.testing.assert_allclose(mass, mass_r, rtol=1e-12)
    # the exact properties of the conventions
    nz = mass > 0
    assert np.all(cdf_[nz, -1] == 1.0)
    assert np.all(np.diff(cdf_, axis=1) >= 0)
    with np.errstate(invalid="ignore"):
        c = np.where(np.isfinite(w) & (w > 0), w, 0)
    zero_step = np.diff(np.concatenate([np.zeros((len(w), 1), np.float32), cdf_], axis=1), axis=1) == 0
    assert np.all(zero_step[c == 0])
    n = w.shape[1]
    last = n - 1 - np.argmax(c[:, ::-1] > 0, axis=1)  # the last non-zero weight (rows with mass)
    assert np.all(cdf_[(np.arange(n)[None, :] >= last[:, None]) & nz[:, None]] == 1.0)
    assert np.all(pdf[~nz] == 0) and np.all(cdf_[~nz] == 0)
    assert np.all(np.isfinite(pdf)) and np.all(np.isfinite(cdf_))


@pytest.mark.parametrize("rows", [1, 3, 257])
@pytest.mark.parametrize("n", [1, 2, 255, 256, 257, 1019, 4099])
@pytest.mark.parametrize("method", ["rows", "blocks"])
def test_build_matches_twin_at_edges(ctx_factory, rows, n, method):
    queue = cl.CommandQueue(ctx_factory())
    w = _weights(rows, n, seed=rows * 7919 + n)
    if rows > 1:
        w[1] = 0  # a zero row among the others
    table = cdf.build_cdfs(queue, w, method=method)
    assert table.pdf.shape == table.cdf.shape == (rows, n)
    _check_table(table, w)
    if rows > 1:
        assert table.flags[1] == CDF_ZERO_MASS


@pytest.mark.parametrize("method", ["rows", "blocks"])
def test_one_long_row(ctx_factory, method):
    queue = cl.CommandQueue(ctx_factory())
    w = _weights(1, 2**20 + 1, seed=20)
    _check_table(cdf.build_cdfs(queue, w, method=method), w)


@pytest.mark.parametrize("method, block", [("rows", 1), ("rows", 3), ("rows", 127), ("blocks", 1), ("blocks", 7),
                                           ("blocks", 300), ("blocks", 5000)])
def test_block_sizes(ctx_factory, method, block):
    queue = cl.CommandQueue(ctx_factory())
    w = _weights(5, 1019, seed=block)
    table = cdf.build_cdfs(queue, w, method=method, block=block)
    _check_table(table, w)


@pytest.mark.parametrize("n", [10**5, 10**6])
def test_weights_spanning_38_decades(ctx_factory, n):
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(38)
    w = (10 ** rng.uniform(-30, 8, (1, n))).astype(np.float32)
    w[0, rng.permutation(n)[:3]] = [1e-30, 1e8, 1e-30]
    for method in ("rows", "blocks"):
        table = cdf.build_cdfs(queue, w, method=method)
        _check_table(table, w)
        pdf, cdf_, _, flags = table.get()
        assert flags[0] == 0 and cdf_[0, -1] == 1.0
        pdf_r, cdf_r, _ = _reference(w)
        assert _ulps(cdf_, cdf_r).max() <= 1
        normal = pdf_r >= TINY
        assert np.max(np.abs(pdf[normal] - pdf_r[normal]) / pdf_r[normal]) <= 1e-6


def test_device_weights_and_rebuild_in_place(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    w = _weights(7, 300, seed=7)
    t_host = cdf.build_cdfs(queue, w)
    wd = cla.to_device(queue, w)
    t_dev = cdf.build_cdfs(queue, wd)
    np.testing.assert_array_equal(t_dev.cdf.get(), t_host.cdf.get())
    w2 = _weights(7, 300, seed=8)
    w2[3] = 0
    t2 = cdf.build_cdfs(queue, cla.to_device(queue, w2), out=t_dev)
    assert t2 is t_dev
    _check_table(t2, w2)
    t_rows = cdf.build_cdfs(queue, wd[2:5])  # a slice of rows at an offset
    np.testing.assert_array_equal(t_rows.cdf.get(), t_host.cdf.get()[2:5])
    with pytest.raises(ValueError, match="out table"):
        cdf.build_cdfs(queue, w[:, :5], out=t_dev)
    with pytest.raises(TypeError):
        cdf.build_cdfs(queue, cla.to_device(queue, w.astype(np.float64)))


def test_rows_without_entries(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    table = cdf.build_cdfs(queue, np.zeros((3, 0), np.float32))
    assert table.pdf.shape == (3, 0)
    np.testing.assert_array_equal(table.flags, CDF_ZERO_MASS)
    np.testing.assert_array_equal(table.flags_dev.get(), CDF_ZERO_MASS)
    idx, p = cdf.sample_rows(queue, table, [0, 1, 2], np.full(3, 0.5, np.float32))
    np.testing.assert_array_equal(idx, -1)
    np.testing.assert_array_equal(p, 0)
    tw = cdf.build_cdfs_np(np.zeros((3, 0), np.float32))
    np.testing.assert_array_equal(tw[3], CDF_ZERO_MASS)


U_EDGES = np.array([0.0, -0.0, 1e-45, 1e-30, 0.5, U_MAX, 1.0, np.nextafter(np.float32(1), np.float32(2)), 2.0,
                    -1.0, np.inf, -np.inf, np.nan], np.float32)


@pytest.mark.parametrize("n", [1, 257, 1019])
def test_single_nonzero_entry_is_always_drawn(ctx_factory, n):
    queue = cl.CommandQueue(ctx_factory())
    where = sorted({0, n // 2, n - 1})
    w = np.zeros((len(where), n), np.float32)
    for r, j in enumerate(where):
        w[r, j] = 3.5e-7 * (r + 1)
    table = cdf.build_cdfs(queue, w)
    _check_table(table, w)
    u = np.concatenate([U_EDGES, np.random.default_rng(n).random(1000, dtype=np.float32)])
    for r, j in enumerate(where):
        idx, p = cdf.sample_rows(queue, table, r, u)
        np.testing.assert_array_equal(idx, j)
        np.testing.assert_array_equal(p, 1.0)
        idx_np, p_np = cdf.sample_rows_np(table.cdf.get(), table.pdf.get(), table.flags, r, u)
        np.testing.assert_array_equal(idx_np, j)
        np.testing.assert_array_equal(p_np, 1.0)


def test_zero_rows_are_flagged_and_never_sampled(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    w = _weights(4, 513, seed=4)
    w[0] = 0
    w[2] = -0.0  # still a zero row, not an invalid one
    table = cdf.build_cdfs(queue, w)
    _check_table(table, w)
    np.testing.assert_array_equal(table.flags, [CDF_ZERO_MASS, 0, CDF_ZERO_MASS, 0])
    np.testing.assert_array_equal(table.mass[[0, 2]], 0)
    pdf, cdf_, _, _ = table.get()
    assert not np.any(np.isnan(pdf)) and not np.any(np.isnan(cdf_))
    assert np.all(pdf[[0, 2]] == 0) and np.all(cdf_[[0, 2]] == 0)
    assert not np.signbit(pdf[2]).any()
    rows = np.tile(np.arange(4, dtype=np.int32), 50)
    u = np.random.default_rng(0).random(200, dtype=np.float32)
    idx, p = cdf.sample_rows(queue, table, rows, u)
    assert np.all(idx[rows % 2 == 0] == -1) and np.all(p[rows % 2 == 0] == 0)
    assert np.all(idx[rows % 2 == 1] >= 0) and np.all(p[rows % 2 == 1] > 0)


def test_invalid_entries_are_contained(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    w = _weights(5, 1019, seed=5)
    bad = {1: [(0, np.nan), (17, np.inf), (500, -np.inf), (700, -2.0), (1018, np.nan)],
           3: [(128, -1e-30), (129, np.float32(-np.nan))]}
    wb = w.copy()
    for r, items in bad.items():
        for j, v in items:
            wb[r, j] = v
    wb[4, :] = np.nan  # every entry invalid: zero mass and invalid
    for method in ("rows", "blocks"):
        table = cdf.build_cdfs(queue, wb, method=method, block=128 if method == "blocks" else None)
        _check_table(table, wb)
        np.testing.assert_array_equal(table.flags, [0, CDF_INVALID, 0, CDF_INVALID, CDF_ZERO_MASS | CDF_INVALID])
        pdf, cdf_, mass, _ = table.get()
        clean = wb.copy()
        clean[~np.isfinite(clean) | (clean < 0)] = 0
        ref = cdf.build_cdfs(queue, clean, method=method, block=table.block)
        assert np.all(ref.flags[[0, 1, 2, 3]] == 0)
        pdf_c, cdf_c, mass_c, _ = ref.get()
        np.testing.assert_array_equal(pdf, pdf_c)  # exactly as if the bad entries were 0
        np.testing.assert_array_equal(cdf_, cdf_c)
        np.testing.assert_array_equal(mass, mass_c)
        for r, items in bad.items():
            assert np.all(pdf[r, [j for j, _ in items]] == 0)
        clean_rows = cdf.build_cdfs(queue, w[[0, 2]], method=method, block=table.block).get()
        np.testing.assert_array_equal(pdf[[0, 2]], clean_rows[0])  # other rows untouched
        np.testing.assert_array_equal(cdf_[[0, 2]], clean_rows[1])


def test_denormal_weights(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    w = np.zeros((3, 300), np.float32)
    w[0] = 1e-40                 # every weight subnormal
    w[1, ::3] = 1e-45            # the smallest subnormal, among zeros
    w[2, :] = 1e-40
    w[2, 150] = 1.0              # subnormals beside a normal weight: subnormal pdfs, cdf < 2e-38
    table = cdf.build_cdfs(queue, w)
    _check_table(table, w)
    pdf, cdf_, mass, flags = table.get()
    np.testing.assert_array_equal(flags, 0)
    assert np.all(mass > 0)
    np.testing.assert_allclose(pdf[0], 1 / 300, rtol=1e-6)
    np.testing.assert_allclose(pdf[1, ::3], 1 / 100, rtol=1e-6)
    u = np.random.default_rng(1).random(5000, dtype=np.float32)
    for r in range(3):
        idx, p = cdf.sample_rows(queue, table, r, u)
        assert np.all(w[r, idx] > 0) and np.all(p == pdf[r, idx])
    assert np.all(idx[u > 1e-37] == 150)
    assert np.all(pdf[2, :150] > 0) and pdf[2, 150] == 1.0


def test_sampling_statistics(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(12345)
    n, count = 347, 10**6
    w = _weights(3, n, seed=99, zeros=0.25)
    w[1, :5] = 0
    w[1, -5:] = 0
    table = cdf.build_cdfs(queue, w)
    pdf_t = table.pdf.get()
    u = cla.to_device(queue, rng.random(count, dtype=np.float32))
    idx_d, p_d = cdf.sample_rows(queue, table, cla.to_device(queue, np.ones(count, np.int32)), u)
    assert isinstance(idx_d, cla.Array) and isinstance(p_d, cla.Array)
    idx, p = idx_d.get(), p_d.get()
    assert np.all(p == pdf_t[1, idx])  # the stored pdf of the entry drawn, exactly
    zero = w[1] == 0
    counts = np.bincount(idx, minlength=n)
    assert counts[zero].sum() == 0
    prob = w[1].astype(np.float64) / w[1].astype(np.float64).sum()
    # chi-square over the entries with weight, bins with fewer than 20 expected merged
    keep = ~zero
    obs, exp = counts[keep].astype(np.float64), count * prob[keep]
    small = exp < 20
    obs = np.append(obs[~small], obs[small].sum())
    exp = np.append(exp[~small], exp[small].sum())
    if exp[-1] == 0:
        obs, exp = obs[:-1], exp[:-1]
    exp *= obs.sum() / exp.sum()
    assert stats.chisquare(obs, exp).pvalue > 1e-3
    # 1/p-weighted frequencies: E[1{X = j} / p_j] = 1, binomial sigma sqrt((1 - p) / (N p))
    ratio = counts[keep] / (count * prob[keep])
    sigma = np.sqrt((1 - prob[keep]) / (count * prob[keep]))
    np.testing.assert_array_less(np.abs(ratio - 1), 5 * sigma)


def test_device_and_twin_draw_identical_indices(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(2024)
    rows, n = 6, 1019
    w = _weights(rows, n, seed=2024, zeros=0.3)
    w[2] = 0
    w[4, 10] = np.nan
    w[5, 600:] = 0  # the CDF reaches 1 before the end
    table = cdf.build_cdfs(queue, w)
    pdf_t, cdf_t, _, flags = table.get()
    r_list, u_list = [], []
    for r in range(rows):
        vals = cdf_t[r]
        us = [vals, np.nextafter(vals, np.float32(-1)), np.nextafter(vals, np.float32(2)), U_EDGES,
              rng.random(2000, dtype=np.float32)]
        us = np.concatenate(us).astype(np.float32)
        u_list.append(us)
        r_list.append(np.full(us.size, r, np.int32))
    u = np.concatenate(u_list)
    row = np.concatenate(r_list)
    row[:7] = [-1, rows, rows + 5, -100, 2, 2, 2]  # out of range and the zero row: -1
    idx, p = cdf.sample_rows(queue, table, row, u)
    idx_np, p_np = cdf.sample_rows_np(cdf_t, pdf_t, flags, row, u)
    np.testing.assert_array_equal(idx, idx_np)
    np.testing.assert_array_equal(p, p_np)
    bad = (row < 0) | (row >= rows) | (row == 2)
    assert np.all(idx[bad] == -1) and np.all(p[bad] == 0)
    ok = ~bad
    r, i = row[ok], idx[ok]
    with np.errstate(invalid="ignore"):
        uc = np.where(u[ok] >= 0, np.minimum(u[ok], U_MAX), np.float32(0))
    # upper bound: cdf[i] > u >= cdf[i - 1], so the entry has weight
    assert np.all(cdf_t[r, i] > uc)
    assert np.all(np.where(i > 0, cdf_t[r, np.maximum(i - 1, 0)] <= uc, True))
    assert np.all(pdf_t[r, i] > 0) and np.all(np.nan_to_num(w[r, i]) > 0)
    # ties: u == cdf[j] < 1 goes past j
    for rr in (0, 1, 3, 5):
        j = np.nonzero(cdf_t[rr] < 1)[0]
        k, _ = cdf.sample_rows(queue, table, rr, cdf_t[rr, j])
        assert np.all(k > j)


@pytest.mark.parametrize("n", [1, 7, 64, 1019, 5000])
def test_guided_search_equals_the_full_search(ctx_factory, n):
    """The guide table only narrows the search: the same index for every u, including u on
    the bucket edges k / G, on CDF values, and runs of zero weights (ties)."""
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(n)
    w = rng.random((3, n)).astype(np.float32)
    w[:, rng.random(n) < 0.4] = 0  # ties
    w[:, 0] += 1e-3
    table = cdf.build_cdfs(queue, w)
    pdf_h, cdf_h, _, flags = table.get()
    g = table.guide_size
    edges = np.arange(g + 1, dtype=np.float32) / np.float32(g)
    u = np.concatenate([edges, np.nextafter(edges, np.float32(0)), cdf_h.ravel(), rng.random(2000)]).astype(np.float32)
    u = np.clip(u, 0, 1)
    for r in range(3):
        idx, _ = cdf.sample_rows(queue, table, r, u)
        expect = np.minimum(np.searchsorted(cdf_h[r], np.minimum(u, cdf.U_MAX), side="right"), n - 1)
        assert np.array_equal(idx, expect)


@pytest.mark.parametrize("rows, n", [(1, 1), (3, 7), (65, 1019), (2, 5000), (130, 8)])
def test_guide_entries_are_the_searches_of_the_bucket_edges(ctx_factory, rows, n):
    """guide[r, k] = cdf_search(row r, k / G), exactly: rows with ties, trailing zeros (the CDF
    reaches 1 early), a zero-mass row and a row whose mass sits in its last entry."""
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(rows * 7 + n)
    w = rng.random((rows, n)).astype(np.float32)
    w[rng.random(w.shape) < 0.4] = 0
    w[0, n // 2:] = 0
    if rows > 1:
        w[1] = 0
    if rows > 2:
        w[2] = 0
        w[2, -1] = 1
    table = cdf.build_cdfs(queue, w)
    cdf_h = table.get()[1]
    np.testing.assert_array_equal(table.guide.get(), cdf.guide_np(cdf_h, table.guide_size))


# {{{ the interleaved table of the sampling kernel

@pytest.mark.parametrize("cache_points, T, n", [(1, 1, 1), (3, 4, 7), (5, 4, 1031), (2, 3, 4099)])
def test_mixture_table_interleaves_the_rows_exactly(ctx_factory, cache_points, T, n):
    from aic_cl.cdf import CdfTable, cdf_steps_np
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(cache_points * 100 + n)
    w = rng.random((cache_points * T, n)).astype(np.float32)
    w[rng.random(w.shape) < 0.3] = 0
    if cache_points * T > 1:
        w[1] = 0  # a zero-mass row keeps its flag
    whole = cdf.build_cdfs(queue, w)
    table = CdfTable.from_rows(queue, whole, T)
    pdf, cdf_, mass, flags = table.get()
    np.testing.assert_array_equal(cdf_, whole.cdf.get())
    np.testing.assert_array_equal(flags, whole.flags)
    np.testing.assert_array_equal(mass, whole.mass)
    np.testing.assert_array_equal(pdf, cdf_steps_np(cdf_))
    raw = table.banks[0].get()[: cache_points * n * T].reshape(cache_points, n, T)
    np.testing.assert_array_equal(raw[:, :, 0], cdf_.reshape(cache_points, T, n)[:, 0])
    # guide tables are the rows' own
    g = table.guide.get()
    np.testing.assert_array_equal(g[: cache_points * T], whole.guide.get())
    # the steps are the stored pdf up to the CDF's rounding, and exactly 0 where w is 0
    assert np.all(pdf[w == 0] == 0)
    ok = whole.flags == 0
    np.testing.assert_allclose(pdf[ok], whole.pdf.get()[ok], atol=4e-7)


def test_mixture_table_built_by_tiles_equals_whole(ctx_factory):
    from aic_cl.cdf import CdfTable
    queue = cl.CommandQueue(ctx_factory())
    T, n, cache_points = 4, 333, 9
    w = np.random.default_rng(1).random((cache_points * T, n)).astype(np.float32)
    whole = CdfTable.from_rows(queue, cdf.build_cdfs(queue, w), T)
    tiled = CdfTable.allocate(queue, cache_points, T, n, max_buffer=3 * T * n * 4 + 5)  # banks of three cache points
    assert len(tiled.banks) == 3 and tiled.bank_cache_points == 3
    for r0, r1 in ((0, 4), (4, 5), (5, 9)):
        tiled.set_cache_points(queue, r0, cdf.build_cdfs(queue, w[r0 * T:r1 * T]))
    for a, b in zip(whole.get(), tiled.get()):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(whole.guide.get(), tiled.guide.get())
    with pytest.raises(ValueError, match="does not fit"):
        tiled.set_cache_points(queue, 8, cdf.build_cdfs(queue, w[:2 * T]))
    with pytest.raises(ValueError, match="more than 4 device buffers"):
        CdfTable.allocate(queue, cache_points, T, n, max_buffer=2 * T * n * 4)
    with pytest.raises(ValueError, match="whole cache points"):
        CdfTable.from_rows(queue, cdf.build_cdfs(queue, w[:3]), T)


def test_table_host_and_device_forms(ctx_factory):
    """A table goes to the host (picklable numpy arrays: what the sampler reads) and back to
    a device, banked for it, unchanged; each form is itself when asked for it."""
    import pickle

    from aic_cl.cdf import CdfTable
    queue = cl.CommandQueue(ctx_factory())
    T, n, cache_points = 4, 257, 7
    w = np.random.default_rng(2).random((cache_points * T, n)).astype(np.float32)
    w[5] = 0
    dev = CdfTable.from_rows(queue, cdf.build_cdfs(queue, w), T, max_buffer=2 * T * n * 4)  # 4 banks of 2
    host = pickle.loads(pickle.dumps(dev.to_host()))
    assert not host.on_device and host.to_host() is host and dev.to_device(queue) is dev
    assert host.nbytes == cache_points * T * (n * 4 + host.guide_size * 4 + 1 + 8)
    with pytest.raises(ValueError, match="to_device"):
        host.args
    for back in (host.to_device(queue), host.to_device(queue, max_buffer=3 * T * n * 4 + 1)):
        assert back.on_device and len(back.args) == CdfTable.BANKS + 4
        for a, b in zip(dev.get(), back.get()):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(back.interleaved_cdf(), dev.interleaved_cdf())
        np.testing.assert_array_equal(back.guide.get()[: dev.rows], dev.guide.get()[: dev.rows])
        np.testing.assert_array_equal(back.flags_dev.get(), dev.flags)
    assert len(host.to_device(queue, max_buffer=3 * T * n * 4 + 1).banks) == 3
    np.testing.assert_array_equal(dev.flags_dev.get(), dev.flags)  # set_cache_points keeps the device flags


def test_a_build_table_is_a_one_technique_table(ctx_factory):
    """build_cdfs' table is the sampler's table of one technique (row-major, one bank) and
    keeps its stored pdf on the device; its host form carries the CDF alone."""
    queue = cl.CommandQueue(ctx_factory())
    w = np.random.default_rng(3).random((3, 1019)).astype(np.float32)
    t = cdf.build_cdfs(queue, w)
    assert (t.cache_points, t.techniques, t.rows, len(t.banks)) == (3, 1, 3, 1)
    np.testing.assert_array_equal(t.interleaved_cdf(), t.cdf.get().reshape(-1))
    host = t.to_host()
    assert host.pdf is None
    np.testing.assert_array_equal(host.cdf, t.cdf.get())
    np.testing.assert_array_equal(host.to_device(queue).get()[0], cdf.cdf_steps_np(t.cdf.get()))
    with pytest.raises(ValueError, match="stores no pdf"):
        cdf.sample_rows(queue, host.to_device(queue), 0, np.zeros(4, np.float32))

# }}}


# {{{ the 16-bit table

def _exact16(coarse, fine, n):
    """The exact probability of each entry of 16-bit rows, as integers over 2^39 (int64)."""
    rows, nb = coarse.shape
    cs = np.diff(coarse.astype(np.int64), axis=1, prepend=0)
    fs = np.diff(fine.astype(np.int64).reshape(rows, nb, cdf.TABLE16_BLOCK), axis=2, prepend=0)
    return (cs[:, :, None] * fs).reshape(rows, -1)[:, :n]


def _check_table16(queue, w):
    """The kernels against the twin (the same integers, masses and flags), and the table's
    conventions: each row with mass sums to 2^39 exactly, an entry has a step iff its
    cleaned weight is > 0, zero rows are all 0, the float32 pdf is the exact value rounded once."""
    t = cdf.build_table16(queue, w)
    coarse, fine, mass, flags = cdf.build_table16_np(w)
    np.testing.assert_array_equal(t.coarse_rows(), coarse)
    np.testing.assert_array_equal(t.fine_rows(), fine)
    np.testing.assert_array_equal(t.mass, mass)
    np.testing.assert_array_equal(t.flags, flags)
    np.testing.assert_array_equal(t.flags_dev.get()[: t.rows], flags)
    a = np.asarray(w, np.float32).reshape(len(flags), -1)
    n = a.shape[1]
    with np.errstate(invalid="ignore"):
        positive = np.isfinite(a) & (a > 0)
    exact = _exact16(coarse, fine, n)
    has = (flags & CDF_ZERO_MASS) == 0
    np.testing.assert_array_equal(exact[has].sum(axis=1), 2**39)
    np.testing.assert_array_equal(exact[has] > 0, positive[has])
    assert (exact[~has] == 0).all() and (coarse[~has] == 0).all() and (fine[~has] == 0).all()
    pdf = t.get()[0]
    np.testing.assert_array_equal(pdf, (exact.astype(np.float64) * 2.0**-39).astype(np.float32))
    return t, exact


@pytest.mark.parametrize("rows", [1, 3, 257])
@pytest.mark.parametrize("n", [1, 2, 63, 64, 65, 255, 1019, 4099])
def test_table16_build_matches_twin_at_edges(ctx_factory, rows, n):
    queue = cl.CommandQueue(ctx_factory())
    w = _weights(rows, n, seed=rows * 7919 + n)
    if rows > 1:
        w[1] = 0  # a zero-mass row
    _check_table16(queue, w)


def test_table16_keeps_every_positive_weight_drawable_and_close(ctx_factory):
    """Hard rows: one non-zero entry, a tiny mass next to a huge one, subnormal weights, 38
    decades, invalid entries.  Every entry of weight > 0 keeps a probability > 0, and none
    falls below (1 - 64 / 2^15) (1 - nb / 2^24) of its share of the float64 row: the floor
    takes at most K steps of a level's total, the rounding never lowers a step below its
    share of the rest (so no estimate's weight grows by more than 0.2 %)."""
    queue = cl.CommandQueue(ctx_factory())
    n = 1019
    rng = np.random.default_rng(5)
    w = np.zeros((8, n), np.float32)
    w[0, 517] = 3.0                                      # one non-zero entry
    w[1, [0, 1, 700]] = [1e-30, 1e30, 1e-38]             # tiny next to huge
    w[2] = 10.0 ** rng.uniform(-38, 38, n)               # 76 decades
    w[3, ::3] = np.float32(1e-45)                        # subnormal weights only
    w[4] = rng.random(n)
    w[4, 5], w[4, 9] = np.inf, -1.0                      # invalid entries: flagged, counted as 0
    w[5, -1] = 1.0                                       # the last entry, in the padded block
    w[6] = 1.0
    w[6, 64:128] = 0                                     # a zero block between blocks with mass
    w[7] = 0                                             # zero mass
    t, exact = _check_table16(queue, w)
    assert list(t.flags) == [0, 0, 0, 0, CDF_INVALID, 0, 0, CDF_ZERO_MASS]
    assert exact[0, 517] == 2**39 and exact[5, -1] == 2**39
    assert (exact[1, [0, 700]] > 0).all() and exact[1, 1] > 2**39 * (1 - 2 / 2**15)
    c = np.where(np.isfinite(w) & (w > 0), w, 0).astype(np.float64)
    share = c / c.sum(axis=1, keepdims=True).clip(1e-300)
    nb = t.nblocks
    floor = (1 - 64 / 2**15) * (1 - nb / 2**24)
    ok = share > 0
    assert (exact[ok] * 2.0**-39 >= floor * share[ok] * (1 - 1e-12)).all()


def _draws16(t, row, wc, wf):
    from aic_cl.sample import table16_search_np
    return np.array([table16_search_np(t.coarse_rows()[row], t.fine_rows()[row], a, b) for a, b in zip(wc, wf)])


def test_table16_draws_are_its_probabilities_exactly(ctx_factory):
    """On a row of 3 blocks, every (block word, entry word) pair: the twin's search returns
    each entry for exactly step_c * step_f of the 2^39 pairs (the search reads words >> 8 and
    >> 17: one word per value of each), so the probability is exact, not approximate."""
    queue = cl.CommandQueue(ctx_factory())
    w = _weights(1, 150, seed=9, zeros=0.3)
    t, exact = _check_table16(queue, w)
    c, f = t.coarse_rows()[0].astype(np.int64), t.fine_rows()[0].astype(np.int64)
    counts = np.zeros(150, np.int64)
    for b in range(t.nblocks):
        c_lo = c[b - 1] if b else 0
        if c[b] == c_lo:
            continue
        # every fine value x in [0, 2^15): the entry with the first fine > x in block b
        x = np.arange(2**15)
        e = np.searchsorted(f[b * 64:(b + 1) * 64], x, side="right")
        j = b * 64 + np.minimum(e, 63)
        # the twin's search at the block's coarse values agrees with the block and entry
        probe = _draws16(t, 0, [int(c_lo) << 8, (int(c[b]) - 1) << 8], [int(x[7]) << 17, int(x[-1]) << 17])
        assert list(probe) == [j[7], j[-1]]
        counts += np.bincount(j, minlength=150)[:150] * (c[b] - c_lo)
    np.testing.assert_array_equal(counts, exact[0])

# }}}
