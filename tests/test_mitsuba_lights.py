"""Spot, directional, constant and envmap emitters against Mitsuba 3 (slow; skipped without ``mitsuba``).

An independent check of the loader and renderer together: the scene files of
``scripts/compare_mitsuba_lights.py`` (a floor and a cube above it; a sun and a constant
sky, or a tilted envmap) rendered by both at 32 x 32, Mitsuba 1024 spp with a box filter,
aic_cl's reference with VPL seed 0.  Compared: the image mean per RGB channel,
aic_cl / Mitsuba - 1.

Windows: 3 sigma + 0.25 % (the pixel-centre versus box-filter difference, as in
``test_mitsuba_compare``), sigma the largest channel s.d. of aic_cl over VPL seeds 0-3
rounded up, measured with ``python scripts/compare_mitsuba_lights.py --seeds 4`` (Mitsuba
llvm_ad_rgb, 1024 spp; its own noise 0.01-0.15 %), in %:

    case                           VPLs    s.d. over seeds   sigma   seed 0 (R G B)        window
    sun + constant sky, depth 2    8192    0.53              0.6     +0.74 +0.52 +0.02     2.05
    sun + constant sky, depth 3    16384   1.05              1.2     -0.01 -0.26 -0.83     3.85
    envmap (tilted), depth 2       8192    0.47              0.8     +1.24 +0.87 -0.01     2.65

(envmap: sigma 0.8 rather than 0.5, since its seeds' mean is +0.67 % red, +0.49 % green,
+0.07 % blue: within the window, but a 4-seed s.d. can be low by a third.)

They catch real errors (checked here every run): the sun's irradiance x0.95 leaves the
direct window; the envmap mirrored in u (measured -4.7 % red) leaves the envmap window.
The spot light's profile is compared point by point with Mitsuba's spot emitter.
"""

import importlib.util
import math
import os

import numpy as np
import pytest

pytest.importorskip("mitsuba")

import aic_cl  # noqa: E402
from aic_cl.scene import DirectionalLight, EnvironmentLight, SpotLight  # noqa: E402

pytestmark = pytest.mark.slow

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RES, SPP = 32, 1024
WINDOW = {"sky2": 0.0205, "sky3": 0.0385, "env2": 0.0265}


def _script():
    path = os.path.join(ROOT, "scripts", "compare_mitsuba_lights.py")
    spec = importlib.util.spec_from_file_location("compare_mitsuba_lights", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    cm = _script()
    files = cm.write_files(tmp_path_factory.mktemp("mitsuba_lights"))
    return cm, files, cm.mitsuba_means(files, RES, SPP)


def test_sun_and_constant_sky_match_mitsuba(setup):
    cm, files, mit = setup
    s2 = aic_cl.load_scene(files["sky"], max_depth=2, res=RES)
    d2 = cm.aic_mean(s2, 8192) / mit["sky2"] - 1
    assert np.all(np.abs(d2) < WINDOW["sky2"]), d2
    s3 = aic_cl.load_scene(files["sky"], max_depth=3, res=RES)
    d3 = cm.aic_mean(s3, 16384) / mit["sky3"] - 1
    assert np.all(np.abs(d3) < WINDOW["sky3"]), d3
    # a 5 % error in the sun leaves the window
    sun = s2.directional_lights[0]
    weak = s2.replace(directional_lights=(DirectionalLight(sun.direction, 0.95 * sun.irradiance),))
    assert np.any(np.abs(cm.aic_mean(weak, 8192) / mit["sky2"] - 1) > WINDOW["sky2"])


def test_envmap_matches_mitsuba(setup):
    cm, files, mit = setup
    s = aic_cl.load_scene(files["env"], max_depth=2, res=RES)
    d = cm.aic_mean(s, 8192) / mit["env2"] - 1
    assert np.all(np.abs(d) < WINDOW["env2"]), d
    # the map mirrored in u (a wrong azimuth convention) leaves the window
    env = s.environment
    mirrored = s.replace(environment=EnvironmentLight(image=env.image[:, ::-1], to_world=env.to_world))
    assert np.any(np.abs(cm.aic_mean(mirrored, 8192) / mit["env2"] - 1) > WINDOW["env2"])


def test_spot_profile_matches_mitsuba():
    """SpotLight's intensity profile against Mitsuba 3's spot emitter (cutoff 40, beam 25
    degrees), over a plane below it: inside the beam, on the ramp and outside the cone."""
    mi, _ = _script().setup_mitsuba()
    em = mi.load_dict({"type": "spot", "cutoff_angle": 40.0, "beam_width": 25.0,
                       "intensity": {"type": "rgb", "value": [1.0, 2.0, 3.0]},
                       "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 1], target=[0, 0, 0], up=[0, 1, 0])})
    spot = SpotLight((0, 0, 1), (0, 0, -1), (1, 2, 3), math.radians(40), math.radians(25))
    xs = np.linspace(0, 1.2, 25)
    it = mi.Interaction3f()
    it.p = mi.Point3f(xs, np.zeros_like(xs), np.zeros_like(xs))
    _, spec = em.sample_direction(it, mi.Point2f(0.5, 0.5))
    r2 = xs**2 + 1
    ours = spot.falloff(1 / np.sqrt(r2)) * 2 / r2
    theirs = np.asarray(spec)[1]
    np.testing.assert_allclose(theirs, ours, rtol=1e-5, atol=1e-6)
    assert (ours > 0).sum() > 5 and (ours == 0).sum() > 5 and ((ours > 0) & (ours * r2 < 1.99)).sum() > 3
