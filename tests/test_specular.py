"""The specular camera chain (aic_cl.specular): Mitsuba 3's Fresnel formulas, a mirror, glass
panes and slabs, several shading points per pixel in the film and in every method."""

import numpy as np
import pytest

import aic_cl
from aic_cl import specular
from aic_cl.driver import film_stage
from aic_cl.frame import prepare_frame
from aic_cl.settings import RenderSettings
from aic_cl.specular import fresnel_conductor, fresnel_dielectric, scatter_delta, thin_dielectric_reflectance
from aic_cl.surface import shading_points, SurfaceCache
from aic_cl.embree import Tracer

from _scenes import ic_sampling
from _specular_scenes import AL_ETA, AL_K, glass_room, mirror_scenes, mirror_wall_scenes, pane_scene
from _stats import assert_mean_matches_reference

# {{{ Fresnel


def test_dielectric_fresnel_known_values():
    eta = 1.5
    f, cos_t, eta_it, eta_ti = fresnel_dielectric(np.array([1.0, -1.0]), eta)
    np.testing.assert_allclose(f, ((eta - 1) / (eta + 1)) ** 2, rtol=1e-12)
    np.testing.assert_allclose(cos_t, [-1.0, 1.0])
    np.testing.assert_allclose(eta_it, [1.5, 1 / 1.5]) and np.testing.assert_allclose(eta_ti, [1 / 1.5, 1.5])
    # Brewster's angle: the p polarisation vanishes, F = rs^2 / 2
    tb = np.arctan(eta)
    ci, ct = np.cos(tb), np.sqrt(1 - np.sin(tb) ** 2 / eta ** 2)
    rs = (ci - eta * ct) / (ci + eta * ct)
    np.testing.assert_allclose(fresnel_dielectric(np.array([ci]), eta)[0], 0.5 * rs * rs, rtol=1e-12)
    # reciprocity: F from outside at theta_i equals F from inside at theta_t
    c = np.linspace(0.05, 1, 20)
    f_out, c_t, _, _ = fresnel_dielectric(c, eta)
    np.testing.assert_allclose(fresnel_dielectric(c_t, eta)[0], f_out, rtol=1e-10)


def test_total_internal_reflection_and_index_matching():
    crit = np.sqrt(1 - 1 / 1.5 ** 2)  # cos of the critical angle from inside
    f, cos_t, _, _ = fresnel_dielectric(-np.array([crit * 0.99, 1e-4, 0.0]), 1.5)
    assert np.all(f == 1.0) and np.all(cos_t[:2] == 0.0)  # exactly grazing (cos 0) reflects all too
    assert fresnel_dielectric(-np.array([crit * 1.01]), 1.5)[0][0] < 1.0
    f1 = fresnel_dielectric(np.linspace(-1, 1, 9), 1.0)[0]
    assert np.all(f1 == 0.0)  # eta = 1: no interface, even at grazing incidence
    assert np.all(thin_dielectric_reflectance(np.linspace(-1, 1, 9), 1.0) == 0.0)


def test_conductor_fresnel_matches_dielectric_for_a_real_index_and_mirrors():
    c = np.linspace(0, 1, 33)
    eta = np.full(3, 1.7)
    np.testing.assert_allclose(fresnel_conductor(c, eta, np.zeros(3)), np.repeat(fresnel_dielectric(c, 1.7)[0][:, None],
                                                                                3, axis=1), atol=1e-12)
    assert np.all(fresnel_conductor(c, np.zeros(3), np.ones(3)) == 1.0)  # Mitsuba's material "none"
    al = fresnel_conductor(np.array([1.0]), AL_ETA, AL_K)[0]
    np.testing.assert_allclose(al, ((AL_ETA - 1) ** 2 + AL_K ** 2) / ((AL_ETA + 1) ** 2 + AL_K ** 2), rtol=1e-12)
    graze = fresnel_conductor(np.array([1e-7]), AL_ETA, AL_K)[0]
    assert np.all(np.abs(graze - 1) < 1e-5)  # every conductor mirrors at grazing incidence
    assert np.all(fresnel_conductor(c, AL_ETA, AL_K).min(axis=0) < al)  # after a dip (the principal angle)


def test_thin_dielectric_sums_the_slab_series():
    c = np.linspace(0.01, 1, 17)
    f = fresnel_dielectric(c, 1.5)[0]
    series_r = f + sum((1 - f) ** 2 * f ** (2 * n + 1) for n in range(200))
    np.testing.assert_allclose(thin_dielectric_reflectance(c, 1.5), series_r, rtol=1e-10)


def test_scatter_delta_conserves_energy_and_refracts_by_snell():
    rng = np.random.default_rng(3)
    n = 500
    wi = rng.normal(size=(n, 3))
    wi /= np.linalg.norm(wi, axis=1)[:, None]
    nrm = np.tile([0.0, 0.0, 1.0], (n, 1))
    ones, zeros = np.ones((n, 3)), np.zeros((n, 3))
    kind = np.zeros(n, np.int64)
    eta = np.full(n, 1.33)
    w_r, d_r, w_t, d_t = scatter_delta(kind, eta, ones, ones, zeros, zeros, wi, nrm, wi[:, 2] > 0, np.ones(n, bool))
    eta_ti = np.where(wi[:, 2] > 0, 1 / 1.33, 1.33)
    # energy: R + T / eta_ti^2 = 1 (the radiance scale undone); Snell: sin_t = eta_ti sin_i
    np.testing.assert_allclose(w_r[:, 0] + w_t[:, 0] / eta_ti ** 2, 1.0, rtol=1e-12)
    sin_i = np.linalg.norm(wi[:, :2], axis=1)
    ok = w_t[:, 0] > 0
    np.testing.assert_allclose(np.linalg.norm(d_t[ok, :2], axis=1), (eta_ti * sin_i)[ok], rtol=1e-9, atol=1e-12)
    assert np.all(np.sign(d_t[ok, 2]) == -np.sign(wi[ok, 2]))  # refracted rays cross the surface
    np.testing.assert_allclose(d_r[:, 2], wi[:, 2]) and np.testing.assert_allclose(d_r[:, :2], -wi[:, :2])
    # a one-sided conductor is black from behind
    w_c = scatter_delta(np.full(n, 2), eta, ones, ones, np.tile(AL_ETA, (n, 1)), np.tile(AL_K, (n, 1)), wi, nrm,
                        wi[:, 2] > 0, np.zeros(n, bool))[0]
    assert np.all(w_c[wi[:, 2] <= 0] == 0) and np.all(w_c[wi[:, 2] > 0] > 0.8)

# }}}
# {{{ shading points behind specular surfaces


def _frame_points(scene):
    tracer = Tracer(scene.positions, scene.triangles, threads=1)
    try:
        return shading_points(scene, tracer, SurfaceCache(scene))
    finally:
        tracer.close()


def _cos_pixels(scene):
    cam = scene.camera
    py, px = np.mgrid[0:cam.height, 0:cam.width]
    return np.abs(cam.ray_directions(px.ravel() + 0.5, py.ravel() + 0.5)[:, 2])


@pytest.mark.parametrize("glossy", [False, True])
def test_a_mirror_shows_the_wall_times_the_conductor_fresnel(glossy):
    """The floor seen in an aluminium mirror equals the floor seen from the mirrored camera
    (flipped left to right) times the complex Fresnel of each pixel's incidence angle; for a
    glossy floor its lobe towards the mirror carries the Fresnel too."""
    from aic_cl.scene import Material
    floor = Material("glossy", reflectance=np.full(3, 0.3), kind="phong", specular=np.full(3, 0.5), exponent=20.0)
    mirror, direct = mirror_scenes(res=16, **({"floor": floor} if glossy else {}))
    a = aic_cl.render(mirror, vpls=64, clamp_mode="none")
    b = aic_cl.render(direct, vpls=64, clamp_mode="none")
    f = fresnel_conductor(_cos_pixels(mirror), AL_ETA, AL_K).reshape(16, 16, 3)
    expect = f * b.image[:, ::-1]
    assert expect.min() > 0.002 and expect.max() > 0.5
    np.testing.assert_allclose(a.image, expect, rtol=1e-3)
    assert a.stats["features"]["specular_chain"] and not b.stats["features"]["specular_chain"]
    assert a.stats["features"]["glossy"] == glossy


@pytest.mark.parametrize("thickness", [0.0, 0.05])
@pytest.mark.parametrize("eta", [1.5, 1.0])
def test_a_glass_pane_splits_into_fresnel_reflection_and_transmission(monkeypatch, thickness, eta):
    """A thin pane (thindielectric) and a real slab (dielectric, two faces) between the camera
    and a floor: the pixel's shading points carry T' x albedo / pi in all, its emission is
    R' x the sky, with R' = 2F / (1 + F) the slab's series (for the slab, every ray of the
    series is followed: roulette off).  eta = 1 leaves the floor as it is seen without glass."""
    monkeypatch.setattr(specular, "ROULETTE", 0.0)
    kind = "thindielectric" if thickness == 0 else "dielectric"
    scene = pane_scene(kind=kind, eta=eta, thickness=thickness, sky=0.5)
    rec, emitted = _frame_points(scene)
    r = thin_dielectric_reflectance(_cos_pixels(scene), eta)
    weight = np.zeros(64)
    np.add.at(weight, rec.pixel, rec.brdf[:, 0].astype(np.float64) / (0.6 / np.pi))
    np.testing.assert_allclose(weight, 1 - r, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(emitted[:, 1], 0.5 * r, rtol=1e-5, atol=1e-7)
    if thickness and eta != 1.0:
        assert np.bincount(rec.pixel).min() >= 2  # the slab's inner reflections: several per pixel
    if eta == 1.0:
        plain, _ = _frame_points(scene.replace(triangles=scene.triangles[:2], tri_material=scene.tri_material[:2],
                                               tri_emission=scene.tri_emission[:2]))
        assert np.bincount(rec.pixel).max() == 1
        # the continued ray starts eps off the pane along its normal: a lateral shift below eps
        np.testing.assert_allclose(rec.position, plain.position, atol=1e-5 * 150)


def test_roulette_keeps_the_slab_unbiased():
    """With roulette on (faint branches drawn per ray), the slab's transmitted weight still
    averages to the series' T' over the pixels."""
    scene = pane_scene(kind="dielectric", eta=1.5, thickness=0.05, res=32)
    rec, emitted = _frame_points(scene)
    weight = np.zeros(32 * 32)
    np.add.at(weight, rec.pixel, rec.brdf[:, 0].astype(np.float64) / (0.6 / np.pi))
    t = 1 - thin_dielectric_reflectance(_cos_pixels(scene), 1.5)
    assert np.abs(weight - t).max() < 3 * specular.ROULETTE  # a survivor carries ROULETTE, twice at most
    assert abs(weight.mean() - t.mean()) < 2e-4


def test_max_depth_bounds_the_chain():
    """A floor seen through a slab is 3 segments away: at max_depth 3 its direct light would
    be a path of 4, so it has no shading points (Mitsuba's image is black there); at 4 it has."""
    for depth, expect in ((3, 0), (4, 64)):
        rec, _ = _frame_points(pane_scene(kind="dielectric", thickness=0.05, max_depth=depth))
        assert len(np.unique(rec.pixel)) == expect


def test_a_mirror_at_max_depth_3_shows_the_direct_light_only():
    """Max_depth 3 behind a mirror (2 camera segments): the floor seen in the mirror gets only
    the emission VPLs' light, i.e. the floor seen directly at max_depth 2 times the Fresnel
    (rtol 1e-3, as the mirror test above); the direct view at max_depth 3 has the wall's
    bounce light, which the mirror image must not have."""
    mirror, direct = mirror_wall_scenes(res=16)
    assert mirror.max_depth == 3
    a = aic_cl.render(mirror, vpls=64, clamp_mode="none")
    b2 = aic_cl.render(direct.replace(max_depth=2), vpls=64, clamp_mode="none")
    b3 = aic_cl.render(direct, vpls=64, clamp_mode="none")
    f = fresnel_conductor(_cos_pixels(mirror), AL_ETA, AL_K).reshape(16, 16, 3)
    expect = f * b2.image[:, ::-1]
    assert expect.min() > 0.002
    np.testing.assert_allclose(a.image, expect, rtol=1e-3)
    assert (f * b3.image[:, ::-1]).sum() > 1.03 * expect.sum()  # one bounce more: what the limit removes
    assert a.stats["features"]["depth_limit"] and "-DAIC_DEPTH_LIMIT" in a.stats["features"]["kernel_flags"]
    assert not b3.stats["features"]["depth_limit"]


@pytest.mark.parametrize("thickness, limits", [(0.0, {3}), (0.05, {2, 0})])
def test_shading_points_carry_the_depth_left_to_them(thickness, limits):
    """At max_depth 6 a point k segments away takes VPLs of depth <= 6 - k - 1: the floor seen
    through a thin pane is 2 segments away (limit 3); through a slab 3 (limit 2), or 5 after
    a reflection inside the slab (limit 0); unbounded depth gives no limits."""
    rec, _ = _frame_points(pane_scene(kind="thindielectric" if thickness == 0 else "dielectric",
                                      thickness=thickness, max_depth=6))
    assert len(rec) and rec.vpl_depth_max is not None
    assert set(np.unique(rec.vpl_depth_max)) == limits
    assert len(np.unique(rec.pixel[rec.vpl_depth_max == max(limits)])) == 64  # every pixel's first point
    rec, _ = _frame_points(pane_scene(kind="dielectric", thickness=thickness, max_depth=-1))
    assert rec.vpl_depth_max is None


def test_sampling_kernel_matches_twin_with_depth_limits():
    """The sampling kernel under AIC_DEPTH_LIMIT against its twin on the glass room at max_depth
    4 (receivers with limits 0, 1 and 2 side by side); no draw is deeper than its receiver's limit."""
    from aic_cl.sample import sample_vpls, sample_vpls_np
    with ic_sampling(glass_room(res=16, max_depth=4), vpls=300, cache_points=20, spp=1) as (job, mix, dr, dm):
        assert "-DAIC_DEPTH_LIMIT" in job.device_vpls.flags and dr.depth_limit
        lim = job.receivers.vpl_depth_max
        assert set(np.unique(lim)) == {0, 1, 2} and job.vpls.depth.max() == 2
        n = len(job.receivers)
        i0, cnt, spp = 1, n - 1, 7
        j, est = sample_vpls(job.queue, dr, job.device_vpls, dm, i0, cnt, spp, base=3, seed=4)
        j_np, est_np = sample_vpls_np(job.receivers, job.vpls, mix, mix.table.get()[1], job.clamp, i0, cnt, spp, 3, 4)
    same = j == j_np
    assert same.mean() > 0.98 and (j >= 0).any()
    np.testing.assert_allclose(est[same], est_np[same], rtol=1e-4, atol=1e-7 * np.abs(est_np).max())
    drawn = j >= 0
    rows = np.broadcast_to(np.arange(i0, i0 + cnt)[:, None], j.shape)
    assert np.all(job.vpls.depth[j[drawn]] <= lim[rows[drawn]])
    assert (lim[rows[drawn]] < 2).any()


def test_film_adds_every_shading_point_of_a_pixel():
    frame = prepare_frame(glass_room(res=16), RenderSettings(vpls=50, quiet=True))
    try:
        counts = np.bincount(frame.receivers.pixel, minlength=256)
        assert counts.max() >= 2
        emitted = frame.emitted.copy()
        img = film_stage(frame, np.ones((len(frame.receivers), 3), np.float32)).reshape(-1, 3)
    finally:
        frame.close()
    np.testing.assert_allclose(img[:, 0], emitted[:, 0] + counts, rtol=1e-6)


@pytest.mark.parametrize("max_depth", [-1, 4])
@pytest.mark.parametrize("method", ["uniform", "ic", "aic"])
def test_sampled_methods_are_unbiased_behind_glass(method, max_depth):
    """A glass box in the occluded room, several shading points per pixel: the mean of 16
    renders matches the reference per 4x4 block and in the image mean (the t test of
    tests/_stats.py, as test_methods).  At max_depth 4 the points behind the glass have VPL depth
    limits (feature depth_limit): the cache points' rows use their own limits, the estimates
    the receivers'; the reference applies them too."""
    scene = glass_room(res=16, max_depth=max_depth)
    ref = aic_cl.render(scene, vpls=300)
    assert ref.stats["features"]["specular_chain"]
    assert ref.stats["features"]["depth_limit"] == (max_depth == 4)
    imgs = np.stack([aic_cl.render(scene, method=method, vpls=300, cache_points=24, spp=16, seed=s).image
                     for s in range(16)])
    assert_mean_matches_reference(imgs, ref.image)

# }}}


def test_glass_warns_once_per_render_that_caustics_are_missing(caplog):
    with caplog.at_level("WARNING", logger="aic_cl.specular"):
        aic_cl.render(glass_room(res=8), vpls=20)
        mirror, _ = mirror_scenes(res=8)
        aic_cl.render(mirror, vpls=20)
    msgs = [r.getMessage() for r in caplog.records if r.name == "aic_cl.specular"]
    assert len(msgs) == 1 and "caustics" in msgs[0] and "glass" in msgs[0]


def test_smooth_plastic_reflects_the_sky_and_shades_its_base():
    """A smooth plastic floor under a sky seen from above: each pixel has one shading point
    (the base: its diffuse BRDF, no lobe) and the coating's Fresnel x specular_reflectance
    times the sky in its emission."""
    from aic_cl.scene import EnvironmentLight, Material, PointLight
    from aic_cl.scene.surface_ops import DeltaBsdf
    from _scenes import Camera, lookat, make_scene, quad
    plastic = Material("plastic", reflectance=np.full(3, 0.4), kind="phong", specular=np.full(3, 0.08),
                       exponent=1000.0, delta_bsdf=DeltaBsdf("coat", eta=1.5, reflectance=(1.0, 0.5, 0.25)))
    cam = Camera(lookat((0, 0, 3.0), (0, 0, 0), (0, 1, 0)), fov_x=60.0, width=8, height=8)
    scene = make_scene(quad((0, 0, 0), (50, 0, 0), (0, 50, 0)), [plastic], [0, 0],
                       point_lights=[PointLight((0, 0, 1.0), (1, 1, 1))], camera=cam, max_depth=-1)
    scene = scene.replace(environment=EnvironmentLight(radiance=np.full(3, 2.0)))
    rec, emitted = _frame_points(scene)
    assert np.array_equal(rec.pixel, np.arange(64))
    np.testing.assert_allclose(rec.brdf, 0.4 / np.pi, rtol=1e-6)
    assert np.all(rec.glossy.spec == 0)
    f = fresnel_dielectric(_cos_pixels(scene), 1.5)[0]
    np.testing.assert_allclose(emitted, 2.0 * f[:, None] * [1.0, 0.5, 0.25], rtol=1e-5)
    assert aic_cl.render(scene, vpls=16).stats["features"]["specular_chain"]


DELTA_XML = """<scene version="3.0.0">
  <sensor type="perspective"><transform name="to_world"><lookat origin="0, 0, 3" target="0, 0, 0" up="0, 1, 0"/>
    </transform><film type="hdrfilm"><integer name="width" value="4"/><integer name="height" value="4"/></film></sensor>
  <bsdf type="dielectric" id="glass"><string name="int_ior" value="bk7"/><string name="ext_ior" value="air"/>
    <rgb name="specular_transmittance" value="0, 0, 0"/></bsdf>
  <bsdf type="thindielectric" id="pane"><float name="intIOR" value="1.33"/><float name="extIOR" value="1"/></bsdf>
  <bsdf type="twosided" id="chrome"><bsdf type="conductor"><rgb name="eta" value="4.37, 2.92, 1.65"/>
    <rgb name="k" value="5.21, 4.23, 3.75"/></bsdf></bsdf>
  <bsdf type="conductor" id="gold"><string name="material" value="Au"/></bsdf>
  <bsdf type="conductor" id="mirror"/>
  <bsdf type="roughconductor" id="brushed"/>
  <bsdf type="plastic" id="coat"><float name="int_ior" value="1.6"/></bsdf>
  <shape type="rectangle"><ref id="glass"/></shape><shape type="rectangle"><ref id="pane"/></shape>
  <shape type="rectangle"><ref id="chrome"/></shape><shape type="rectangle"><ref id="gold"/></shape>
  <shape type="rectangle"><ref id="mirror"/></shape><shape type="rectangle"><ref id="brushed"/></shape>
  <shape type="rectangle"><ref id="coat"/></shape>
  <shape type="rectangle"><transform name="to_world"><translate z="2"/><rotate x="1" angle="180"/></transform>
    <emitter type="area"><rgb name="radiance" value="1"/></emitter></shape>
</scene>"""


def test_mitsuba_delta_bsdfs_load(tmp_path):
    p = tmp_path / "d.xml"
    p.write_text(DELTA_XML)
    scene = aic_cl.load_scene(str(p))
    d = {m.name: m.delta_bsdf for m in scene.materials}
    assert d["glass"].kind == "dielectric" and d["glass"].eta == pytest.approx(1.5046 / 1.000277)
    assert np.all(d["glass"].transmittance == 0) and np.all(d["glass"].reflectance == 1)
    assert d["pane"].kind == "thindielectric" and d["pane"].eta == pytest.approx(1.33)
    assert d["chrome"].kind == "conductor" and np.allclose(d["chrome"].eta_c, [4.37, 2.92, 1.65])
    assert next(m for m in scene.materials if m.name == "chrome").twosided
    from aic_cl.scene.mitsuba.bsdfs import CONDUCTOR_PRESETS
    assert np.allclose(d["gold"].eta_c, CONDUCTOR_PRESETS["Au"][0]) and np.allclose(d["gold"].k, CONDUCTOR_PRESETS["Au"][1])
    assert np.all(d["mirror"].eta_c == 0) and np.all(d["mirror"].k == 1)
    assert d["brushed"] is None  # rough: a lobe, not followed by camera rays
    assert d["coat"].kind == "coat" and d["coat"].eta == pytest.approx(1.6 / 1.000277)
    assert all(np.all(m.reflectance == 0) for m in scene.materials if m.name in ("glass", "pane"))


@pytest.mark.parametrize("old, new, message", [
    ('<string name="int_ior" value="bk7"/>', '<string name="int_ior" value="glassy"/>',
     r"int_ior 'glassy' is neither a number nor a known ior name \(acetone"),
    ('<string name="int_ior" value="bk7"/>', '<float name="int_ior" value="-1"/>', "int_ior must be positive"),
    ('<bsdf type="conductor" id="mirror"/>', '<bsdf type="mask" id="mirror"/>', "mask without a nested bsdf"),
    ('<bsdf type="conductor" id="mirror"/>', '<bsdf type="bumpmap" id="mirror"/>', "bumpmap without a nested bsdf"),
])
def test_bad_delta_and_wrapper_input_is_one_scene_error(tmp_path, old, new, message):
    from aic_cl.errors import SceneError
    p = tmp_path / "bad.xml"
    p.write_text(DELTA_XML.replace(old, new))
    with pytest.raises(SceneError, match=message):
        aic_cl.load_scene(str(p))
