"""An environment map's orientation and sampling against Mitsuba 3 (default run; skipped
only where ``mitsuba`` is not installed).

The test writes an asymmetric 16 x 32 lat-long map (a dim sky brighter towards one side,
a bright warm patch of 2 x 3 texels in one direction, a weaker blue one in another) and a
scene lit by it alone: a floor with three boxes of different heights, seen from above so
that few pixels see the sky.  The envmap is rotated (``rotate x 40, rotate y 70``), once in
a Mitsuba 3 file (``to_world``, snake_case) and once in a Mitsuba 0.5 file (``toWorld``,
camelCase names throughout), which Mitsuba 3 upgrades on loading.

* ``test_envmap_eval_matches_mitsuba``: aic_cl's ``EnvironmentLight.eval`` against
  Mitsuba's ``envmap`` emitter ``eval`` in 500 random directions, both forms and a 0.5 file
  whose ``toWorld`` matrix holds a reflection and a translation (float32 agreement).
* ``test_scaled_envmap_warns``: a ``to_world`` with a scale loads with a warning (Mitsuba 3
  evaluates such a map at the unnormalised ``to_world^-1 w``, no longer a lat-long map of
  directions; aic_cl normalises).
* ``test_envmap_direct_light_matches_mitsuba``: both renderers at max_depth 2 (direct light
  only, where the map's light lands) at 32 x 32, compared mean per channel and 8 x 8 block by
  block with the windows of ``aic_cl.groundtruth.compare`` (derived from Mitsuba's batch
  variance and aic_cl's spread over ``SEEDS`` VPL sets; see ``tests/test_mitsuba_families``).
* ``test_envmap_one_bounce_matches_mitsuba``: the same at max_depth 3 (light paths that
  start at the map: its sampling, the disc across the direction, one diffuse bounce).
* ``test_wrong_orientation_fails``: the same map turned by a quarter turn of azimuth or
  mirrored in u, rendered by aic_cl, fails that comparison: the check sees where light lands.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mitsuba")

import aic_cl  # noqa: E402
from aic_cl import groundtruth as gt  # noqa: E402
from aic_cl.scene import EnvironmentLight  # noqa: E402

RES, SPP, VPLS, SEEDS = 32, 1024, 16384, 6

SCENE3 = """<scene version="3.0.0">
  <default name="resx" value="32"/>
  <default name="resy" value="32"/>
  <default name="max_depth" value="2"/>
  <integrator type="path"><integer name="max_depth" value="$max_depth"/></integrator>
  <sensor type="perspective">
    <float name="fov" value="55"/>
    <transform name="to_world"><lookat origin="0.3, 3.2, 2.6" target="0, 0, -0.1" up="0, 1, 0"/></transform>
    <sampler type="independent"><integer name="sample_count" value="16"/></sampler>
    <film type="hdrfilm"><integer name="width" value="$resx"/><integer name="height" value="$resy"/>
      <rfilter type="box"/></film>
  </sensor>
  <bsdf type="diffuse" id="grey"><rgb name="reflectance" value="0.6, 0.55, 0.5"/></bsdf>
  <shape type="rectangle"><transform name="to_world"><rotate x="1" angle="-90"/><scale value="2.5"/></transform>
    <ref id="grey"/></shape>
  <shape type="cube"><transform name="to_world"><scale x="0.25" y="0.7" z="0.25"/><translate x="-0.7" y="0.7" z="-0.4"/></transform>
    <ref id="grey"/></shape>
  <shape type="cube"><transform name="to_world"><scale x="0.4" y="0.3" z="0.2"/><translate x="0.6" y="0.3" z="0.3"/></transform>
    <ref id="grey"/></shape>
  <shape type="cube"><transform name="to_world"><scale x="0.15" y="0.45" z="0.4"/><translate x="0.1" y="0.45" z="-0.9"/></transform>
    <ref id="grey"/></shape>
  <emitter type="envmap"><string name="filename" value="sky.exr"/>
    <transform name="to_world"><rotate x="1" angle="40"/><rotate y="1" angle="70"/></transform></emitter>
</scene>
"""
#: the same scene in Mitsuba 0.5's spelling
SCENE05 = (SCENE3.replace('version="3.0.0"', 'version="0.5.0"').replace('"to_world"', '"toWorld"')
           .replace('"max_depth" value="$max_depth"', '"maxDepth" value="$max_depth"')
           .replace('"sample_count"', '"sampleCount"'))
#: a 0.5 file whose envmap has a matrix with a reflection (det -1) and a translation
SCENE05_MATRIX = SCENE05.replace('<rotate x="1" angle="40"/><rotate y="1" angle="70"/>',
                                 '<matrix value="0 0 -1 3  0.6 0.8 0 -1  0.8 -0.6 0 2  0 0 0 1"/>')


def sky_map(path, turn: int = 0, mirror: bool = False):
    """The asymmetric map: ``turn`` quarter turns of azimuth (columns rolled by W / 4), or
    ``mirror``-ed in u, for the wrong-orientation check."""
    import OpenImageIO as oiio
    h, w = 16, 32
    t = (np.arange(h) / (h - 1))[:, None, None]
    u = (np.arange(w) / w)[None, :, None]
    img = (np.array([0.2, 0.22, 0.3]) * (1.1 - t) * (0.6 + 0.5 * np.cos(2 * np.pi * (u - 0.2)))
           + 0.02).astype(np.float32)
    img = np.broadcast_to(img, (h, w, 3)).copy()
    img[4:6, 9:12] = (40, 30, 18)   # the sun-like patch
    img[7:9, 24:26] = (2, 4, 9)     # a weaker blue patch, elsewhere
    if turn:
        img = np.roll(img, turn * w // 4, axis=1)
    if mirror:
        img = img[:, ::-1]
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(w, h, 3, oiio.FLOAT))
    out.write_image(np.ascontiguousarray(img))
    out.close()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("mitsuba_envmap")
    sky_map(d / "sky.exr")
    out = {}
    for name, text in (("snake", SCENE3), ("camel", SCENE05), ("matrix", SCENE05_MATRIX)):
        out[name] = str(d / f"{name}.xml")
        with open(out[name], "w", encoding="utf-8") as f:
            f.write(text)
    return out


@pytest.fixture(scope="module")
def truth(files):
    """Mitsuba's image of each form, its variance and the kept pixels."""
    mi, _ = gt.setup_mitsuba()
    out = {}
    for name in ("snake", "camel"):
        t = gt.MitsubaTruth(mi, files[name], resx=RES, resy=RES)
        mit, var, _ = t.render(SPP, batches=4, seed=3)
        keep = ~t.light_mask() & ~t.edge_mask()
        out[name] = (mit, var, keep)
    return out


@pytest.fixture(scope="module")
def truth3(files):
    mi, _ = gt.setup_mitsuba()
    t = gt.MitsubaTruth(mi, files["snake"], resx=RES, resy=RES, max_depth=3)
    mit, var, _ = t.render(SPP, batches=4, seed=4)
    keep = ~t.light_mask() & ~t.edge_mask()
    return mit, var, keep


def _aic(scene, clamp_mode="rmin", seeds=SEEDS):
    return np.stack([np.asarray(aic_cl.render(scene, vpls=VPLS, vpl_seed=s, clamp_mode=clamp_mode, quiet=True).image,
                                np.float64) for s in range(seeds)])


def _compare(scene, mit, var, keep):
    aic = _aic(scene)
    none0 = _aic(scene, "none", 1)[0]
    loss = 1 - gt.channel_means(aic[0], keep) / gt.channel_means(none0, keep)
    return gt.compare(aic, mit, var, keep, loss)


@pytest.mark.parametrize("form", ["snake", "camel", "matrix"])
def test_envmap_eval_matches_mitsuba(files, form):
    mi, _ = gt.setup_mitsuba()
    em = mi.load_file(files[form], resx=RES, resy=RES).environment()
    env = aic_cl.load_scene(files[form], resx=RES, resy=RES).environment
    rng = np.random.default_rng(5)
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    si = mi.SurfaceInteraction3f()
    theirs = np.zeros((len(d), 3))
    if mi.variant().startswith("scalar"):
        for i, di in enumerate(d):
            si.wi = mi.Vector3f(*(-di))
            theirs[i] = np.array(em.eval(si))[:3]
    else:
        si.wi = mi.Vector3f(*(-d.T.astype(np.float32)))
        theirs = np.asarray(em.eval(si), np.float64).reshape(3, -1).T
    ours = env.eval(d)
    assert ours.max() > 10 * np.median(ours)  # the patch is among the directions
    np.testing.assert_allclose(ours, theirs, rtol=2e-4, atol=1e-5)


@pytest.mark.parametrize("form", ["snake", "camel"])
def test_envmap_direct_light_matches_mitsuba(files, truth, form):
    mit, var, keep = truth[form]
    assert keep.mean() > 0.5
    scene = aic_cl.load_scene(files[form], resx=RES, resy=RES)
    c = _compare(scene, mit, var, keep)
    assert c["blocks"] >= 12
    assert not c["failures"], (form, c["diff"], c["failures"])


def test_envmap_one_bounce_matches_mitsuba(files, truth3):
    mit, var, keep = truth3
    scene = aic_cl.load_scene(files["snake"], resx=RES, resy=RES, max_depth=3)
    c = _compare(scene, mit, var, keep)
    assert not c["failures"], (c["diff"], c["failures"])


@pytest.mark.parametrize("wrong", ["quarter_turn", "mirrored"])
def test_wrong_orientation_fails(files, truth, wrong, tmp_path):
    mit, var, keep = truth["snake"]
    scene = aic_cl.load_scene(files["snake"], resx=RES, resy=RES)
    env = scene.environment
    img = np.roll(env.image, env.image.shape[1] // 4, axis=1) if wrong == "quarter_turn" else env.image[:, ::-1]
    bad = scene.replace(environment=EnvironmentLight(image=img, to_world=env.to_world, filename=env.filename))
    c = _compare(bad, mit, var, keep)
    assert any("blocks" in f for f in c["failures"]), (wrong, c["diff"])


def test_scaled_envmap_warns(files, tmp_path):
    text = SCENE3.replace('<rotate x="1" angle="40"/><rotate y="1" angle="70"/>', '<scale x="2"/>')
    path = tmp_path / "scaled.xml"
    path.write_text(text.replace('value="sky.exr"', f'value="{files["snake"][:-9]}sky.exr"'), encoding="utf-8")
    scene = aic_cl.load_scene(str(path), resx=RES, resy=RES)
    assert any("envmap" in w and "scale" in w for w in scene.warnings), scene.warnings


if __name__ == "__main__":  # the figures of docs/RESULTS.md: python tests/test_mitsuba_envmap.py
    import pathlib
    import tempfile
    folder = pathlib.Path(tempfile.mkdtemp())
    sky_map(folder / "sky.exr")
    mi, _ = gt.setup_mitsuba()
    for name, text in (("snake", SCENE3), ("camel", SCENE05)):
        path = folder / f"{name}.xml"
        path.write_text(text, encoding="utf-8")
        t = gt.MitsubaTruth(mi, str(path), resx=RES, resy=RES)
        mit, var, _ = t.render(SPP, batches=4, seed=3)
        keep = ~t.light_mask() & ~t.edge_mask()
        c = _compare(aic_cl.load_scene(str(path), resx=RES, resy=RES), mit, var, keep)
        pct = lambda v: " ".join(f"{100 * x:+.2f}" for x in v)  # noqa: E731
        print(f"{name}: d {pct(c['diff'])} %, window +-{pct(c['hi'])} %, sigma Mitsuba {pct(c['sigma_mitsuba'])} %, "
              f"VPL {pct(c['sigma_vpl'])} %, blocks {c['blocks']}: {c['block_ratio'].min():.3f} to "
              f"{c['block_ratio'].max():.3f}; {c['failures']}")
