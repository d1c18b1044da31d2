"""Error metrics against hand-computed values; ground-truth checks; log-log curve reading."""

import math

import numpy as np
import pytest

import aic_cl
from aic_cl import metrics
from aic_cl.errors import SettingsError


def test_rmse_is_over_every_pixel_channel():
    a = np.zeros((1, 1, 3))
    b = np.array([[[1.0, 2.0, 2.0]]])
    assert metrics.rmse(a, b) == pytest.approx(math.sqrt(3.0))  # (1 + 4 + 4) / 3
    a = np.zeros((2, 1, 3), np.float32)
    b = np.array([[[1, 1, 1]], [[0, 0, 0]]], np.float32)
    assert metrics.rmse(a, b) == pytest.approx(math.sqrt(0.5))  # 3 / 6, not per pixel
    assert metrics.mse(a, b) == pytest.approx(0.5)
    assert metrics.rmse(b, b) == 0.0


def test_rmse_is_symmetric_and_float64():
    rng = np.random.default_rng(1)
    a = rng.random((5, 4, 3)).astype(np.float32)
    b = rng.random((5, 4, 3)).astype(np.float32)
    expect = math.sqrt(np.mean((a.astype(np.float64) - b) ** 2))
    assert metrics.rmse(a, b) == pytest.approx(expect, rel=1e-12)
    assert metrics.rmse(b, a) == metrics.rmse(a, b)


def test_rel_mse_hand_values_and_eps():
    assert metrics.RELMSE_EPS == 1e-2
    a, b = np.full((1, 1, 3), 1.1), np.ones((1, 1, 3))
    assert metrics.rel_mse(a, b) == pytest.approx(0.01 / 1.01)
    # black reference: squared error over eps
    assert metrics.rel_mse(np.full((1, 1, 3), 0.1), np.zeros((1, 1, 3))) == pytest.approx(1.0)
    assert metrics.rel_mse(np.full((1, 1, 3), 0.1), np.zeros((1, 1, 3)), eps=1.0) == pytest.approx(0.01)
    # bright pixels: eps hardly matters, it is the squared relative error
    assert metrics.rel_mse(np.full((1, 1, 3), 110.0), np.full((1, 1, 3), 100.0)) == pytest.approx(0.01, rel=1e-5)
    # mean over channels of different references
    a = np.array([[[1.0, 0.1, 2.0]]])
    b = np.array([[[1.0, 0.0, 1.0]]])
    assert metrics.rel_mse(a, b) == pytest.approx((0 + 0.01 / 0.01 + 1 / 1.01) / 3)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="eps"):
            metrics.rel_mse(a, b, eps=bad)


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="shape"):
        metrics.rmse(np.zeros((2, 2, 3)), np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="shape"):
        metrics.rel_mse(np.zeros((2, 2, 3)), np.zeros((2, 2, 1)))


def test_error_map_per_pixel_over_channels_and_seeds():
    a = np.zeros((1, 2, 3))
    b = np.array([[[3.0, 0.0, 0.0], [1.0, 1.0, 1.0]]])
    np.testing.assert_allclose(metrics.error_map(a, b), [[math.sqrt(3.0), 1.0]])
    stack = np.stack([a, 2 * b])  # two seeds: errors b and -b at each pixel
    np.testing.assert_allclose(metrics.error_map(stack, b), [[math.sqrt(3.0), 1.0]])
    # the mean of the squared map is the MSE
    rng = np.random.default_rng(2)
    x, y = rng.random((4, 5, 3)), rng.random((4, 5, 3))
    assert np.mean(metrics.error_map(x, y) ** 2) == pytest.approx(metrics.mse(x, y))
    assert np.mean(metrics.rel_error_map(x, y)) == pytest.approx(metrics.rel_mse(x, y))
    with pytest.raises(ValueError):
        metrics.error_map(np.zeros((2, 3, 3, 3)), np.zeros((3, 2, 3)))


def test_spread_of_seeds():
    s = metrics.spread([1.0, 2.0, 3.0])
    assert (s["mean"], s["std"], s["min"], s["max"], s["n"]) == (2.0, 1.0, 1.0, 3.0, 3)
    assert metrics.spread([5.0])["std"] == 0.0
    assert math.isnan(metrics.spread([])["mean"])


def test_ground_truth_size_must_match(tmp_path):
    img = np.random.default_rng(3).random((3, 4, 3)).astype(np.float32)
    path = str(tmp_path / "gt.exr")
    aic_cl.write_image(path, img)
    back = metrics.load_ground_truth(path, 4, 3)
    assert back.shape == (3, 4, 3) and back.dtype == np.float64 and np.array_equal(back, img)
    with pytest.raises(SettingsError, match=r"gt\.exr.*4x3.*5x3"):
        metrics.load_ground_truth(path, 5, 3)
    with pytest.raises(SettingsError, match="not found"):
        metrics.load_ground_truth(str(tmp_path / "nope.exr"), 4, 3)
    bad = img.copy()
    bad[0, 0, 0] = np.nan
    aic_cl.write_image(str(tmp_path / "nan.exr"), bad)
    with pytest.raises(SettingsError, match="NaN"):
        metrics.load_ground_truth(str(tmp_path / "nan.exr"), 4, 3)


def test_loglog_interpolation_of_an_error_time_curve():
    t, e = [1.0, 4.0], [1.0, 0.5]  # slope -1/2
    assert metrics.loglog_interp(t, e, 2.0) == pytest.approx(1 / math.sqrt(2))
    assert metrics.loglog_interp(t, e, 1.0) == pytest.approx(1.0)
    assert math.isnan(metrics.loglog_interp(t, e, 16.0))
    assert metrics.loglog_interp(t, e, 16.0, slope=metrics.MC_SLOPE) == pytest.approx(0.25)
    assert metrics.loglog_interp(t, e, 0.25, slope=-0.5) == pytest.approx(2.0)
    # order of the points does not matter
    assert metrics.loglog_interp([4.0, 1.0], [0.5, 1.0], 2.0) == pytest.approx(1 / math.sqrt(2))


def test_time_to_error():
    t, e = [1.0, 4.0], [1.0, 0.5]
    assert metrics.time_to_error(t, e, 1 / math.sqrt(2)) == pytest.approx(2.0)
    assert metrics.time_to_error(t, e, 0.5) == pytest.approx(4.0)
    assert math.isnan(metrics.time_to_error(t, e, 0.25))
    assert metrics.time_to_error(t, e, 0.25, slope=-0.5) == pytest.approx(16.0)
    assert metrics.time_to_error(t, e, 2.0, slope=-0.5) == pytest.approx(0.25)
    # not monotone: the first crossing
    assert metrics.time_to_error([1.0, 2.0, 4.0], [1.0, 0.25, 0.5], 0.5) == pytest.approx(2 ** 0.5)
