"""Image error metrics and equal-time bookkeeping.

* :func:`rmse` is the paper's RMSE (Yoshida et al., section 5): the square root of the
  mean, over all ``H x W x 3`` pixel channels, of the squared difference to the
  reference.
* :func:`rel_mse` is the relative MSE: the mean over all pixel channels of
  ``(a - b)^2 / (b^2 + eps)`` with ``eps`` = :data:`RELMSE_EPS` (0.01) unless given.
  ``eps`` keeps black reference pixels from dominating: where ``b^2`` is well above
  ``eps`` it is the squared relative error, where ``b`` is black it is the squared
  absolute error over ``eps`` (an error of 0.1 on black counts as much as 100 % on a
  bright pixel).
* :func:`error_map` is the per-pixel RMSE over the channels (and over several images when
  given a stack), the false-colour pictures' quantity (the paper's figs. 7-9).
* :func:`load_ground_truth` reads an external ground truth (e.g. a converged path-traced
  EXR) and checks its size, so a method's error can be reported against it next to the
  error against the all-VPL reference: the gap between the two is the bias of the VPL
  approximation and of the geometry-term bound, the error against the reference is noise.
* :func:`loglog_interp` and :func:`time_to_error` read an RMSE-time curve in log-log
  (where Monte Carlo error is a straight line, slope -1/2: :data:`MC_SLOPE`), for
  equal-time and equal-error comparisons between methods measured at slightly different
  times; beyond the measured times they extrapolate at a given slope, or give NaN.

All functions work in float64 whatever the input precision.
"""

from __future__ import annotations

import math
import os

import numpy as np

from .errors import SettingsError

__all__ = ["RELMSE_EPS", "MC_SLOPE", "rmse", "mse", "rel_mse", "error_map", "rel_error_map", "spread", "load_ground_truth",
           "check_same_shape", "loglog_interp", "time_to_error", "image_errors"]

#: default ``eps`` of :func:`rel_mse` (added to the squared reference value)
RELMSE_EPS = 1e-2
#: log-log slope of Monte Carlo error against time (error ~ t^-1/2)
MC_SLOPE = -0.5


def check_same_shape(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both as float64 arrays; a ``ValueError`` naming both shapes unless they agree."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"images differ in shape: {a.shape} against {b.shape}")
    return a, b


def mse(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over every element (pixel channel) of ``(a - b)^2``."""
    a, b = check_same_shape(a, b)
    return float(np.mean((a - b) ** 2)) if a.size else 0.0


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """The paper's RMSE: ``sqrt(mean over H*W*3 of (a - b)^2)``."""
    return math.sqrt(mse(a, b))


def rel_mse(a: np.ndarray, b: np.ndarray, eps: float = RELMSE_EPS) -> float:
    """Relative MSE of ``a`` against the reference ``b``: ``mean((a - b)^2 / (b^2 + eps))``.

    ``eps`` must be positive (it is what makes black reference pixels finite).
    """
    if not (eps > 0 and math.isfinite(eps)):
        raise ValueError(f"rel_mse: eps={eps!r} must be a positive number")
    a, b = check_same_shape(a, b)
    return float(np.mean((a - b) ** 2 / (b * b + eps))) if a.size else 0.0


def error_map(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel RMSE over the channels: ``sqrt(mean_c (a - b)^2)``, shape (H, W).

    ``a`` may also be a stack (S, H, W, C) of images of the same method (several seeds):
    then the mean runs over the seeds too, a steadier estimate of that method's error at
    each pixel than one image gives.
    """
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.ndim == b.ndim + 1:
        if a.shape[1:] != b.shape:
            raise ValueError(f"images differ in shape: {a.shape[1:]} against {b.shape}")
        return np.sqrt(np.mean((a - b[None]) ** 2, axis=(0, 3)))
    a, b = check_same_shape(a, b)
    if a.ndim != 3:
        raise ValueError(f"error_map expects (H, W, C) images, got {a.shape}")
    return np.sqrt(np.mean((a - b) ** 2, axis=2))


def rel_error_map(a: np.ndarray, b: np.ndarray, eps: float = RELMSE_EPS) -> np.ndarray:
    """Per-pixel relative MSE over the channels, shape (H, W) (the mean of which is :func:`rel_mse`)."""
    a, b = check_same_shape(a, b)
    return np.mean((a - b) ** 2 / (b * b + eps), axis=2)


def image_errors(image: np.ndarray, reference: np.ndarray, eps: float = RELMSE_EPS) -> dict:
    """``{"rmse": ..., "relmse": ...}`` of ``image`` against ``reference``."""
    return {"rmse": rmse(image, reference), "relmse": rel_mse(image, reference, eps)}


def spread(values) -> dict:
    """Summary of repeated measurements (seeds): mean, sample standard deviation (0 for
    one value), min, max and the count."""
    v = np.asarray(list(values), np.float64)
    if v.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "min": float("nan"), "max": float("nan"), "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "min": float(v.min()), "max": float(v.max()), "n": int(v.size)}


def load_ground_truth(path: str, width: int, height: int) -> np.ndarray:
    """An external ground-truth image as (H, W, 3) float64, checked against the film size.

    Raises :class:`aic_cl.SettingsError` (a user mistake) when the file is missing,
    unreadable, of another size than ``width x height``, has fewer than 3 channels or
    holds non-finite values.
    """
    from .errors import AicError
    from .film import read_image

    if not os.path.isfile(path):
        raise SettingsError(f"ground truth {path!r} not found")
    try:
        img = read_image(path)
    except AicError as exc:
        raise SettingsError(f"ground truth {path!r}: {exc}") from None
    h, w, c = img.shape
    if (w, h) != (int(width), int(height)):
        raise SettingsError(f"ground truth {path!r} is {w}x{h} pixels but the comparison renders "
                            f"{int(width)}x{int(height)} (give --width/--height to match, or another file)")
    if c < 3:
        raise SettingsError(f"ground truth {path!r} has {c} channel(s); RGB is needed")
    img = np.asarray(img[..., :3], np.float64)
    if not np.all(np.isfinite(img)):
        raise SettingsError(f"ground truth {path!r} holds NaN or infinite values")
    return img


def loglog_interp(times, errors, t: float, slope: float | None = None) -> float:
    """The error of an error-time curve at time ``t``, interpolated linearly in
    ``log t -> log error``.  Outside the measured times: NaN, or with ``slope`` given
    (e.g. -0.5, the Monte Carlo rate) extrapolated from the nearest end point along
    ``error ~ t^slope``."""
    x, y = _curve(times, errors)
    if x.size == 0 or not (t > 0):
        return float("nan")
    lt = math.log(t)
    if lt < x[0] - 1e-12 or lt > x[-1] + 1e-12:
        if slope is None:
            return float("nan")
        i = 0 if lt < x[0] else -1
        return float(math.exp(y[i] + slope * (lt - x[i])))
    if x.size == 1:
        return float(math.exp(y[0]))
    return float(math.exp(np.interp(lt, x, y)))


def time_to_error(times, errors, target: float, slope: float | None = None) -> float:
    """The time at which an error-time curve reaches the error ``target``, interpolated in
    log-log between the two measurements that bracket it (where the curve is not
    monotone, the first crossing, the shortest time).  When no measured segment brackets
    it: NaN, or with ``slope`` given (negative, e.g. -0.5) extrapolated along
    ``error ~ t^slope`` from the last point (targets below its error) or the first one
    (targets above)."""
    x, y = _curve(times, errors)
    if x.size == 0 or not (target > 0):
        return float("nan")
    ly = math.log(target)
    for i in range(x.size):
        if abs(y[i] - ly) < 1e-12:
            return float(math.exp(x[i]))
        if i + 1 < x.size and (y[i] - ly) * (y[i + 1] - ly) < 0:
            f = (ly - y[i]) / (y[i + 1] - y[i])
            return float(math.exp(x[i] + f * (x[i + 1] - x[i])))
    if slope is None or not slope < 0:
        return float("nan")
    i = -1 if ly < y[-1] else 0
    return float(math.exp(x[i] + (ly - y[i]) / slope))


def _curve(times, errors):
    t = np.asarray(list(times), np.float64)
    e = np.asarray(list(errors), np.float64)
    if t.shape != e.shape:
        raise ValueError(f"times and errors differ in length: {t.shape} against {e.shape}")
    ok = (t > 0) & (e > 0) & np.isfinite(t) & np.isfinite(e)
    t, e = t[ok], e[ok]
    order = np.argsort(t, kind="stable")
    return np.log(t[order]), np.log(e[order])
