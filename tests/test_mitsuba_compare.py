"""aic_cl's all-VPL reference against Mitsuba 3's path tracer on the bundled Cornell box (slow).

An independent check: Mitsuba (``pip install mitsuba``; skipped without it) renders the
very scene file aic_cl loads.  The comparison itself lives in
``scripts/compare_mitsuba.py`` (which also prints the full table with several VPL seeds
and both clamp modes); see there for how pixels are chosen.  In short: 128 x 128, pixels
that see the light (dilated by one pixel) and pixels on geometric edges are left out,
and the mean per RGB channel over the kept pixels is compared for direct light
(max_depth 2), one bounce (max_depth 3), the indirect part alone (3 minus 2) and full
global illumination (max_depth 6).

The windows (``TOLERANCE``, justified below from measured noise and bias) are tight enough
to catch real errors, checked by scaling aic_cl's images (a scratch run, and
``test_tolerance_catches_errors`` redoes it every time): direct light x0.97 / x1.03 gives
-2.97 % / +3.03 % against a +-0.70 % window; indirect light x0.9 gives -11.8 -10.7 -10.9 %
(R G B) against -6.6 %.  Takes about 2 minutes on two cores with Mitsuba's llvm_ad_rgb
variant, about 3 with scalar_rgb (the fallback where no LLVM 17-19 library is found).
"""

import importlib.util
import os

import numpy as np
import pytest

pytest.importorskip("mitsuba")

pytestmark = pytest.mark.slow

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "scenes", "cornell-box", "scene.xml")

RES = 128
SPP = 1024
VPL_SEED = 0
#: VPLs per max_depth: 4096 light paths give the direct light to ~0.1 %; the indirect part
#: needs more paths (16384 VPLs at max_depth 3 are ~9,100 light paths)
VPLS = {2: 4096, 3: 16384, 6: 16384}

# Tolerance on aic_cl / Mitsuba - 1 of the kept-pixel channel means, (low, high) as
# fractions, for aic_cl with its default bound clamp_mode="rmin" (r_min = 0.03 x diagonal =
# 0.104 here) and VPL seed 0.  Measured with ``scripts/compare_mitsuba.py`` (vpl_seeds 0-3,
# Mitsuba llvm_ad_rgb 1024 spp), in %, largest channel:
#
#   case         VPL noise: s.d. of one render      Mitsuba  rmin / none - 1 (paired)  sigma
#                128^2, VPLS   128^2, 4096 VPLs      s.e.     128^2   64^2 x 32768 VPLs  used
#   direct       0.11          0.11                  0.01     0.00    0.00               0.15
#   one bounce   0.45          0.86 (= 0.43 scaled)  0.02     -0.27   -0.37              0.5
#   indirect     1.41          3.08 (= 1.54 scaled)  0.08     -0.91   -1.24              1.7
#   full GI      1.08          0.69 (= 0.35 scaled)  0.02     -0.60   -0.83              1.2
#
# ("scaled": / 2 for the 4 x VPL count of VPLS.)  sigma is the largest of these VPL-noise
# figures, rounded up (a 4-seed s.d. can easily be low by a third); Mitsuba's s.e. adds
# nothing in quadrature.  Each window is
#     high = 3 sigma + 0.25 %,    low = -(high + rmin bias),
# with the rmin bias the larger (64^2, 8 x VPLs) paired loss, rounded up: the loss comes
# from rare VPLs closer than r_min to a receiver (creases), a heavy tail that fewer VPLs
# under-sample.  The 0.25 % covers the one systematic difference left: aic_cl samples each
# pixel at its centre, Mitsuba box-filters it (largest effect seen: 0.13 %, blue direct
# light at 64^2).  Seed 0 itself measured (R G B): direct +0.03 +0.07 +0.07, one bounce
# -0.59 -0.17 -0.17, indirect -1.99 -0.77 -0.96, full -1.39 +0.28 +0.20.
TOLERANCE = {
    "direct": (-0.0070, 0.0070),       # 3 x 0.15 + 0.25
    "one_bounce": (-0.0215, 0.0175),   # 3 x 0.5 + 0.25, bias 0.4
    "indirect": (-0.0660, 0.0535),     # 3 x 1.7 + 0.25, bias 1.25
    "full": (-0.0470, 0.0385),         # 3 x 1.2 + 0.25, bias 0.85
}


def _script():
    path = os.path.join(ROOT, "scripts", "compare_mitsuba.py")
    spec = importlib.util.spec_from_file_location("compare_mitsuba", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def comparison():
    cm = _script()
    variant, masks, mit, means, rel_se = cm.mitsuba_reference(SCENE, RES, SPP)
    aic, _ = cm.aic_cases(SCENE, RES, VPLS, VPL_SEED, "rmin")
    return cm, variant, masks["keep"], mit, rel_se, aic


def _outside(cm, aic, mit, keep):
    """{case: channels whose relative difference lies outside its window}, and the differences."""
    diff = cm.rel_diff(aic, mit, keep)
    bad = {}
    for case, (lo, hi) in TOLERANCE.items():
        out = [cm.CHANNELS[k] for k in range(3) if not lo <= diff[case][k] <= hi]
        if out:
            bad[case] = out
    return bad, diff


def test_reference_matches_mitsuba(comparison):
    """Direct, one-bounce, indirect-only and full-GI channel means within the windows above."""
    cm, variant, keep, mit, rel_se, aic = comparison
    assert keep.sum() > 0.9 * keep.size  # the masks leave out ~5 % of the pixels
    # Mitsuba's own noise must be far below the windows (measured 0.01-0.09 %)
    for case, (lo, hi) in TOLERANCE.items():
        assert np.all(rel_se[case] < 0.1 * hi), (case, rel_se[case])
    bad, diff = _outside(cm, aic, mit, keep)
    report = ", ".join(f"{c}: " + " ".join(f"{100 * x:+.2f}%" for x in d) for c, d in diff.items())
    assert not bad, f"aic_cl vs Mitsuba ({variant}) outside tolerance in {bad}; R G B differences {report}"


def test_tolerance_catches_errors(comparison):
    """The windows are tight enough: scaling aic_cl's direct light by 0.97 or 1.03 fails the
    direct check, scaling its indirect light (everything beyond max_depth 2) by 0.9 fails the
    indirect check (and, for seed 0, the red channel of full GI: -5.9 % against -4.7 %)."""
    cm, variant, keep, mit, rel_se, aic = comparison
    direct = aic["direct"]
    for scale in (0.97, 1.03):
        wrong = {c: img + (scale - 1) * direct for c, img in aic.items() if c != "indirect"}
        wrong["indirect"] = aic["indirect"]  # the direct light cancels in 3 minus 2
        bad, _ = _outside(cm, wrong, mit, keep)
        assert "direct" in bad, f"direct light x{scale} passes"
    wrong = {c: direct + 0.9 * (img - direct) for c, img in aic.items() if c != "indirect"}
    wrong["indirect"] = 0.9 * aic["indirect"]
    bad, _ = _outside(cm, wrong, mit, keep)
    assert "indirect" in bad, f"indirect light x0.9 passes the indirect check: only {bad}"
