"""aic_cl's all-VPL reference against Mitsuba 3's path tracer, one small scene per material
family and light kind (default run; skipped only where ``mitsuba`` is not installed).

The scenes are ``tests/data/scenes/*.xml`` (an open box with a box and a sphere; each file
says what it tests), rendered by both renderers from the same file at ``RES`` x ``RES``.
Compared (``aic_cl.groundtruth.compare``) over the pixels that see no emitter (Mitsuba's
max_depth 1 image, dilated by a pixel) and lie on no geometric edge (their 4 x 4 sub-pixel
rays hit one plane): the mean per RGB channel, and the luminance of each 8 x 8 block.

Tolerance, derived from both renderers' noise measured in the same run:

* Mitsuba renders ``spp`` in 4 independent batches; the batches' spread gives each pixel's
  variance of the mean, and the s.e. of a mean over K pixels is ``sqrt(sum var) / K``
  (pixels are independent).  ``spp`` per scene below keeps that under ~0.3 %.
* aic_cl renders ``SEEDS`` independent VPL sets (the seeds' images are averaged); the s.d.
  of their relative means / sqrt(SEEDS), raised to its one-sided 90 % upper confidence
  bound (x 1.76 for 6 seeds: a few samples can under-estimate an s.d. badly), is the VPL
  noise.  Pixels of one VPL set are correlated, so only seeds measure it.
* The window for ``d = aic / Mitsuba - 1`` is ``+- (3 sigma + 0.5 %)`` with ``sigma^2``
  the sum of the two squared relative errors; the 0.5 % is the pixel-centre (aic_cl)
  versus box-filtered pixel (Mitsuba) difference, measured at most 0.13 % on the Cornell
  box.  Downwards only, it is widened by twice the light the VPL bound removes
  (``clamp_mode="rmin"``, the default), measured on seed 0 against ``"none"``.
* Where a scene has detail finer than a pixel that the edge test does not see, aic_cl
  renders ``PASSES`` camera passes jittered within the pixel and box-filtered, the area
  average Mitsuba's film computes, instead of the pixel centre: the mask's stripes are
  about 1.5 pixels wide (the edge test traces the panel's plane, not its opacity), and the
  floor behind it is lit in stripes.  With centre samples it measured +1.0 / -1.8 / -3.1 %
  (R, G, B) and blocks up to 10 % off; with the 4 passes the test renders +0.04 / +0.07 /
  +0.14 %, blocks 0.980-1.015 (16 passes: +0.11 / +0.13 / +0.14 %).  Each seed's jitter has
  its own camera seed, so the seeds' spread holds the jitter's noise too.
* Blocks: the same with 4 sigma per block (16 blocks a scene; Mitsuba's block s.e. from the
  per-pixel variances of luminance, the VPL noise from the seeds' block ratios).
* Where a material model is not exact, its measured error is added on both sides
  (``MODEL_ALLOWANCE``): roughplastic's diffuse-under-coating transmittance comes from aic_cl's
  own quadrature tables and its f cos agrees with Mitsuba's ``bsdf.eval`` within 1 % per
  direction pair and 0.3 % on average (``tests/test_bsdf.py``), so a block lit from few
  directions can sit up to about 0.5 % beyond the noise; one block of the 32 x 32 box measured
  +1.1 % with Mitsuba's ``llvm_ad_rgb`` and +1.5 % with ``scalar_rgb`` (its window without the
  allowance: +1.2 %).

``test_tolerance_catches_3_percent`` scales aic_cl's images by 0.97 and 1.03 and asserts
that the check fails for every scene the renderer handles today.

Families the renderer does not model yet are ``xfail(strict=True)``: they fail today, and
pass (XPASS, a failure under ``xfail_strict``) once the model lands, when the marker is
removed.  Mitsuba's renders and aic_cl's are made once per session (``_RESULTS``).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("mitsuba")

from aic_cl import groundtruth as gt  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
SCENES = os.path.join(HERE, "data", "scenes")
RES = 32
SEEDS = 6

#: scene -> (aic_cl VPLs, Mitsuba spp, reason it fails today or None); point_spot has twice the
#: VPL noise of an area light at equal VPLs, and more Mitsuba noise per sample
CASES = {
    "diffuse_area": (8192, 1024, None),
    "point_spot": (16384, 2048, None),
    "plastic": (8192, 1024, "2 of 16 blocks 4.8 and about 3.4 % below Mitsuba (windows 3.5 %), the mean within its "
                            "window: the first, the floor beside the box's and the sphere's base, is lit by light their "
                            "smooth coat reflects, a caustic VPLs miss (with that coat's specular_reflectance 0 in "
                            "both renderers it is 1.01); the other is 0.965 at max_depth 2 already and 0.983 with "
                            "16 box-filtered passes (the pixel footprint)"),
    "roughplastic_ggx": (8192, 1024, None),
    "roughplastic_beckmann": (8192, 1024, None),
    "roughconductor": (8192, 2048, None),
    "roughconductor_aniso": (8192, 2048, None),
    "conductor": (8192, 1024, "2 to 4 % below Mitsuba: light the mirror reflects onto the room (caustics) "
                              "is missing"),
    "dielectric": (8192, 1024, "one of 16 blocks 1.8 % below Mitsuba (window 1.6 %), the mean within its window; "
                               "0.997 with 16 box-filtered passes (the pixel footprint of what the glass shows), but "
                               "the jitter's noise widens the windows of the blocks seen through the glass to 6-8 % "
                               "(8 passes), where two stay 2 % low (0.979 with 16), so passes would hide them"),
    "mask": (8192, 1024, None),
    "bumpmap": (8192, 1024, None),
}
PASSING = [c for c, (_, _, why) in CASES.items() if why is None]
#: scene -> aic_cl's box-filtered camera passes (module docstring; default: 1, the pixel centre)
PASSES = {"mask": 4}
#: scene -> the material model's measured error beyond the noise (module docstring)
MODEL_ALLOWANCE = {"roughplastic_ggx": 0.005, "roughplastic_beckmann": 0.005}

_RESULTS: dict = {}


def _params(depth=None):
    p = {"resx": RES, "resy": RES}
    if depth is not None:
        p["max_depth"] = depth
    return p


def result(case: str) -> dict:
    """Both renderers' images of one scene, rendered on first use in this session."""
    if case in _RESULTS:
        return _RESULTS[case]
    vpls, spp, _ = CASES[case]
    path = os.path.join(SCENES, case + ".xml")
    mi, variant = gt.setup_mitsuba()
    truth = gt.MitsubaTruth(mi, path, **_params())
    mit, var, mit_s = truth.render(spp, batches=4, seed=1)
    light = truth.light_mask()
    keep = ~light & ~truth.edge_mask()
    passes = PASSES.get(case, 1)
    aic = np.stack([gt.aic_reference(path, vpls, s, "rmin", passes=passes, camera_seed=s, **_params())[0]
                    for s in range(SEEDS)])
    none0, _ = gt.aic_reference(path, vpls, 0, "none", passes=passes, camera_seed=0, **_params())
    loss = 1 - gt.channel_means(aic[0], keep) / gt.channel_means(none0, keep)
    _RESULTS[case] = r = {"mit": mit, "var": var, "keep": keep, "aic": aic, "loss": loss, "variant": variant,
                          "mitsuba_s": mit_s}
    return r


def _report(c: dict) -> str:
    pct = lambda v: " ".join(f"{100 * x:+.2f}" for x in v)  # noqa: E731
    return (f"d {pct(c['diff'])} %, window [{pct(c['lo'])}] .. [{pct(c['hi'])}] %, sigma Mitsuba "
            f"{pct(c['sigma_mitsuba'])} %, VPL {pct(c['sigma_vpl'])} %, clamp loss {pct(c['clamp_loss'])} %; "
            + "; ".join(c["failures"]))


def _check(case: str, scale: float = 1.0) -> dict:
    r = result(case)
    assert r["keep"].sum() > 0.6 * r["keep"].size, "too few pixels compared"
    return gt.compare(scale * r["aic"], r["mit"], r["var"], r["keep"], r["loss"],
                      model_allowance=MODEL_ALLOWANCE.get(case, 0.0))


@pytest.mark.parametrize("case", [c if why is None else pytest.param(c, marks=pytest.mark.xfail(strict=True, reason=why))
                                  for c, (_, _, why) in CASES.items()])
def test_reference_matches_mitsuba(case):
    c = _check(case)
    # the windows are tight enough to mean something: Mitsuba's noise alone is small
    assert np.all(c["sigma_mitsuba"] < 0.004), _report(c)
    assert not c["failures"], f"{case}: " + _report(c)


@pytest.mark.parametrize("case", PASSING)
def test_tolerance_catches_3_percent(case):
    """aic_cl's images x0.97 and x1.03 fail the mean check (every channel) of a scene that passes."""
    for scale in (0.97, 1.03):
        c = _check(case, scale)
        assert all(any(f.startswith(f"mean {ch}") for f in c["failures"]) for ch in "RGB"), \
            f"{case}: x{scale} passes: " + _report(c)


if __name__ == "__main__":  # the figures of docs/RESULTS.md: python tests/test_mitsuba_families.py [CASE ...]
    import sys
    for name in sys.argv[1:] or CASES:
        c = _check(name)
        print(f"{name}: {_report(c)}; x0.97 / x1.03 fail: {bool(_check(name, 0.97)['failures'])} / "
              f"{bool(_check(name, 1.03)['failures'])}", flush=True)
