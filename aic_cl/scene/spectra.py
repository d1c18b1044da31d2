"""Spectra -> linear sRGB, as Mitsuba 3's RGB variants convert them when a scene is loaded.

Mitsuba 3 (``src/core/xml.cpp``: ``create_texture_from_spectrum``; ``src/core/spectrum.cpp``:
``spectrum_list_to_srgb``) does the following in ``scalar_rgb`` / ``llvm_ad_rgb`` variants:

* ``<spectrum value="0.5"/>`` (one number, a *uniform* spectrum):

  - in a BSDF (bounded quantity): the constant itself, ``(v, v, v)``;
  - in an emitter: ``v * xyz_to_srgb(1, 1, 1)`` = ``v * (1.2048, 0.9483, 0.9089)``.  A flat
    (equal-energy, illuminant E) spectrum is *not* white in sRGB, whose white point is D65;
    Mitsuba keeps this slightly purple colour so that RGB and spectral variants agree.

* ``<spectrum value="400:0.1, 500:0.2, ..."/>`` (wavelength:value pairs, nm, increasing):
  the values are scaled by ``MI_CIE_Y_NORMALIZATION = 1 / 106.75...``, linearly
  interpolated, and integrated against the CIE 1931 2-degree colour matching functions with
  a 1000-point Riemann sum over 360..830 nm (wavelengths outside the given range contribute
  nothing), then mapped XYZ -> linear sRGB (Rec. 709 primaries):

  - in a BSDF the integrand is also multiplied by the (luminance-normalised) CIE D65
    illuminant, so a flat reflectance spectrum ``v`` gives ``(v, v, v)`` (to ~1e-3); the
    result is clamped to [0, 1] ("bounded");
  - in an emitter there is no D65 factor (the values are absolute spectral radiance), so a
    flat list ``v`` gives about ``v * (1.2048, 0.9483, 0.9089)``, consistent with the
    uniform case above; negative channels are clamped to 0.

  (The task brief guessed that emitter spectra are normalised so that a constant maps to the
  same constant in every channel; Mitsuba 3's source does *not* do that, and this module
  follows the source.)

The tables below are the CIE 1931 2-degree standard observer at 5 nm from 360 to 830 nm
(95 samples, the same table Mitsuba 3 ships) and the CIE D65 relative spectral power
distribution at the same wavelengths.  No analytic fit is used.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "CIE_MIN",
    "CIE_MAX",
    "CIE_WAVELENGTHS",
    "CIE_XYZ",
    "CIE_D65",
    "XYZ_TO_SRGB",
    "cie1931_xyz",
    "spectrum_list_to_srgb",
    "uniform_to_srgb",
    "parse_spectrum_text",
]

CIE_MIN = 360.0
CIE_MAX = 830.0
CIE_SAMPLES = 95
CIE_WAVELENGTHS = np.linspace(CIE_MIN, CIE_MAX, CIE_SAMPLES)
CIE_Y_NORMALIZATION = 1.0 / 106.7502593994140625
CIE_D65_NORMALIZATION = 1.0 / 98.99741751876255

_X = [
    0.000129900000, 0.000232100000, 0.000414900000, 0.000741600000, 0.001368000000,
    0.002236000000, 0.004243000000, 0.007650000000, 0.014310000000, 0.023190000000,
    0.043510000000, 0.077630000000, 0.134380000000, 0.214770000000, 0.283900000000,
    0.328500000000, 0.348280000000, 0.348060000000, 0.336200000000, 0.318700000000,
    0.290800000000, 0.251100000000, 0.195360000000, 0.142100000000, 0.095640000000,
    0.057950010000, 0.032010000000, 0.014700000000, 0.004900000000, 0.002400000000,
    0.009300000000, 0.029100000000, 0.063270000000, 0.109600000000, 0.165500000000,
    0.225749900000, 0.290400000000, 0.359700000000, 0.433449900000, 0.512050100000,
    0.594500000000, 0.678400000000, 0.762100000000, 0.842500000000, 0.916300000000,
    0.978600000000, 1.026300000000, 1.056700000000, 1.062200000000, 1.045600000000,
    1.002600000000, 0.938400000000, 0.854449900000, 0.751400000000, 0.642400000000,
    0.541900000000, 0.447900000000, 0.360800000000, 0.283500000000, 0.218700000000,
    0.164900000000, 0.121200000000, 0.087400000000, 0.063600000000, 0.046770000000,
    0.032900000000, 0.022700000000, 0.015840000000, 0.011359160000, 0.008110916000,
    0.005790346000, 0.004109457000, 0.002899327000, 0.002049190000, 0.001439971000,
    0.000999949300, 0.000690078600, 0.000476021300, 0.000332301100, 0.000234826100,
    0.000166150500, 0.000117413000, 0.000083075270, 0.000058706520, 0.000041509940,
    0.000029353260, 0.000020673830, 0.000014559770, 0.000010253980, 0.000007221456,
    0.000005085868, 0.000003581652, 0.000002522525, 0.000001776509, 0.000001251141,
]
_Y = [
    0.000003917000, 0.000006965000, 0.000012390000, 0.000022020000, 0.000039000000,
    0.000064000000, 0.000120000000, 0.000217000000, 0.000396000000, 0.000640000000,
    0.001210000000, 0.002180000000, 0.004000000000, 0.007300000000, 0.011600000000,
    0.016840000000, 0.023000000000, 0.029800000000, 0.038000000000, 0.048000000000,
    0.060000000000, 0.073900000000, 0.090980000000, 0.112600000000, 0.139020000000,
    0.169300000000, 0.208020000000, 0.258600000000, 0.323000000000, 0.407300000000,
    0.503000000000, 0.608200000000, 0.710000000000, 0.793200000000, 0.862000000000,
    0.914850100000, 0.954000000000, 0.980300000000, 0.994950100000, 1.000000000000,
    0.995000000000, 0.978600000000, 0.952000000000, 0.915400000000, 0.870000000000,
    0.816300000000, 0.757000000000, 0.694900000000, 0.631000000000, 0.566800000000,
    0.503000000000, 0.441200000000, 0.381000000000, 0.321000000000, 0.265000000000,
    0.217000000000, 0.175000000000, 0.138200000000, 0.107000000000, 0.081600000000,
    0.061000000000, 0.044580000000, 0.032000000000, 0.023200000000, 0.017000000000,
    0.011920000000, 0.008210000000, 0.005723000000, 0.004102000000, 0.002929000000,
    0.002091000000, 0.001484000000, 0.001047000000, 0.000740000000, 0.000520000000,
    0.000361100000, 0.000249200000, 0.000171900000, 0.000120000000, 0.000084800000,
    0.000060000000, 0.000042400000, 0.000030000000, 0.000021200000, 0.000014990000,
    0.000010600000, 0.000007465700, 0.000005257800, 0.000003702900, 0.000002607800,
    0.000001836600, 0.000001293400, 0.000000910930, 0.000000641530, 0.000000451810,
]
_Z = [
    0.000606100000, 0.001086000000, 0.001946000000, 0.003486000000, 0.006450001000,
    0.010549990000, 0.020050010000, 0.036210000000, 0.067850010000, 0.110200000000,
    0.207400000000, 0.371300000000, 0.645600000000, 1.039050100000, 1.385600000000,
    1.622960000000, 1.747060000000, 1.782600000000, 1.772110000000, 1.744100000000,
    1.669200000000, 1.528100000000, 1.287640000000, 1.041900000000, 0.812950100000,
    0.616200000000, 0.465180000000, 0.353300000000, 0.272000000000, 0.212300000000,
    0.158200000000, 0.111700000000, 0.078249990000, 0.057250010000, 0.042160000000,
    0.029840000000, 0.020300000000, 0.013400000000, 0.008749999000, 0.005749999000,
    0.003900000000, 0.002749999000, 0.002100000000, 0.001800000000, 0.001650001000,
    0.001400000000, 0.001100000000, 0.001000000000, 0.000800000000, 0.000600000000,
    0.000340000000, 0.000240000000, 0.000190000000, 0.000100000000, 0.000049999990,
    0.000030000000, 0.000020000000, 0.000010000000,
] + [0.0] * 37
_D65 = [
    46.6383, 49.3637, 52.0891, 51.0323, 49.9755, 52.3118, 54.6482, 68.7015, 82.7549,
    87.1204, 91.486, 92.4589, 93.4318, 90.057, 86.6823, 95.7736, 104.865, 110.936,
    117.008, 117.41, 117.812, 116.336, 114.861, 115.392, 115.923, 112.367, 108.811,
    109.082, 109.354, 108.578, 107.802, 106.296, 104.79, 106.239, 107.689, 106.047,
    104.405, 104.225, 104.046, 102.023, 100.0, 98.1671, 96.3342, 96.0611, 95.788,
    92.2368, 88.6856, 89.3459, 90.0062, 89.8026, 89.5991, 88.6489, 87.6987, 85.4936,
    83.2886, 83.4939, 83.6992, 81.863, 80.0268, 80.1207, 80.2146, 81.2462, 82.2778,
    80.281, 78.2842, 74.0027, 69.7213, 70.6652, 71.6091, 72.979, 74.349, 67.9765,
    61.604, 65.7448, 69.8856, 72.4863, 75.087, 69.3398, 63.5927, 55.0054, 46.4182,
    56.6118, 66.8054, 65.0941, 63.3828, 63.8434, 64.304, 61.8779, 59.4519, 55.7054,
    51.959, 54.6998, 57.4406, 58.8765, 60.3125,
]

#: (95, 3) CIE 1931 2-degree colour matching functions x-bar, y-bar, z-bar at CIE_WAVELENGTHS.
CIE_XYZ = np.stack([np.array(_X), np.array(_Y), np.array(_Z)], axis=1)
#: (95,) CIE D65 relative spectral power (100 at 560 nm) at CIE_WAVELENGTHS.
CIE_D65 = np.array(_D65)
assert CIE_XYZ.shape == (CIE_SAMPLES, 3) and CIE_D65.shape == (CIE_SAMPLES,)

#: XYZ -> linear sRGB (Rec. 709 primaries, D65 white), Mitsuba's matrix.
XYZ_TO_SRGB = np.array(
    [
        [3.240479, -1.537150, -0.498535],
        [-0.969256, 1.875991, 0.041556],
        [0.055648, -0.204043, 1.057311],
    ]
)


def _table_lerp(table: np.ndarray, w: np.ndarray) -> np.ndarray:
    t = (w - CIE_MIN) * ((CIE_SAMPLES - 1) / (CIE_MAX - CIE_MIN))
    i0 = np.clip(t.astype(np.int64), 0, CIE_SAMPLES - 2)
    w1 = (t - i0)[..., None] if table.ndim == 2 else t - i0
    out = table[i0] * (1.0 - w1) + table[i0 + 1] * w1
    inside = (w >= CIE_MIN) & (w <= CIE_MAX)
    if table.ndim == 2:
        return np.where(inside[:, None], out, 0.0)
    return np.where(inside, out, 0.0)


def cie1931_xyz(wavelengths) -> np.ndarray:
    """CIE 1931 x-bar, y-bar, z-bar (n, 3) at ``wavelengths`` (nm), linearly interpolated; 0 outside 360..830."""
    return _table_lerp(CIE_XYZ, np.asarray(wavelengths, np.float64).reshape(-1))


def cie_d65(wavelengths) -> np.ndarray:
    """CIE D65 normalised to unit luminance, as Mitsuba's ``cie_d65``."""
    return _table_lerp(CIE_D65, np.asarray(wavelengths, np.float64).reshape(-1)) * CIE_D65_NORMALIZATION


def spectrum_list_to_srgb(wavelengths, values, *, emitter: bool) -> np.ndarray:
    """Linear sRGB (3,) float64 of a piecewise-linear spectrum given as wavelength/value lists.

    ``emitter`` False: a reflectance (D65-weighted, Mitsuba "bounded"); the caller clamps to
    [0, 1].  ``emitter`` True: absolute radiance, no D65 weight.  No clamping is done here.
    """
    wl = np.asarray(wavelengths, np.float64).reshape(-1)
    vals = np.asarray(values, np.float64).reshape(-1) * CIE_Y_NORMALIZATION
    if wl.size != vals.size or wl.size == 0:
        raise ValueError("wavelengths and values must be non-empty and of equal length")
    if wl.size == 1:
        # Mitsuba needs two points; a single pair is a delta we cannot integrate: treat as flat.
        wl = np.array([wl[0], wl[0]])
        vals = np.array([vals[0], vals[0]])
    if np.any(np.diff(wl) < 0):
        raise ValueError("wavelengths must be given in increasing order")
    steps = 1000
    w = CIE_MIN + (np.arange(steps) / (steps - 1)) * (CIE_MAX - CIE_MIN)
    keep = (w >= wl[0]) & (w <= wl[-1])
    w = w[keep]
    v = np.interp(w, wl, vals)
    weight = v * (cie_d65(w) if not emitter else 1.0)
    xyz = (cie1931_xyz(w) * weight[:, None]).sum(axis=0)
    xyz *= (CIE_MAX - CIE_MIN) / steps
    return XYZ_TO_SRGB @ xyz


def uniform_to_srgb(value: float, *, emitter: bool) -> np.ndarray:
    """Linear sRGB of a uniform (constant) spectrum, as Mitsuba 3's RGB variants."""
    if emitter:
        return float(value) * (XYZ_TO_SRGB @ np.ones(3))
    return np.full(3, float(value))


def parse_spectrum_text(text: str) -> tuple[float | None, np.ndarray | None, np.ndarray | None]:
    """Parse a ``<spectrum value=...>`` string.

    Returns ``(constant, None, None)`` for a single number, or ``(None, wavelengths, values)``
    for ``"400:0.1, 500:0.2, ..."``.  Raises ValueError with a short reason otherwise.
    """
    s = text.strip()
    if ":" not in s:
        parts = s.replace(",", " ").split()
        if len(parts) != 1:
            raise ValueError(f"expected one number or wavelength:value pairs, got {text!r}")
        return float(parts[0]), None, None
    wl, vals = [], []
    for item in s.replace(",", " ").split():
        if ":" not in item:
            raise ValueError(f"expected wavelength:value, got {item!r}")
        a, b = item.split(":", 1)
        wl.append(float(a))
        vals.append(float(b))
    if len(wl) < 1:
        raise ValueError("empty spectrum")
    wl_a = np.array(wl)
    if np.any(np.diff(wl_a) <= 0):
        raise ValueError("wavelengths must be strictly increasing")
    return None, wl_a, np.array(vals)
