"""Scenes built to break the renderer: singular geometry, degenerate input, extreme scales.

Every case is rendered with the reference and every sampled method; each image must be
finite and non-negative.  Selected cases also check unbiasedness against the reference,
scale invariance, and that the image does not depend on how work is tiled (bitwise).
"""

import numpy as np
import pytest

import aic_cl
from aic_cl.scene import Camera, Material, PointLight

from _scenes import closed_box, lookat, make_scene, occluded_scene, quad
from _specular_scenes import camera_in_glass, glass_room, mirror_scenes

METHODS = ["reference", "uniform", "ic", "aic", "aic+", "ic-techniques", "aic-techniques", "aic:thresholds",
           "aic:fixed16"]
#: the cache methods with the techniques sampler (``ic`` and ``aic`` take the default, the mixture sampler)
TECHNIQUES = {"ic-techniques": "ic", "aic-techniques": "aic"}
#: method variants: a method name and the settings it takes here
VARIANTS = {"aic:thresholds": ("aic", dict(cluster_stop="thresholds")), "aic:fixed16": ("aic", dict(table="fixed16")),
            "ic:fixed16": ("ic", dict(table="fixed16"))}
GREY = Material("grey", reflectance=np.full(3, 0.7), twosided=True)
DARK = Material("dark", reflectance=np.zeros(3))


def _cam(origin, target, res=16, fov=60.0, up=(0, 0, 1)):
    return Camera(lookat(origin, target, up), fov_x=fov, width=res, height=res, near=1e-4)


def light_on_surface():
    """A point light lying exactly on the floor, and one a hair above it."""
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0))
    wall = quad((-1, 0, 1), (0, 0, 1), (0, 2, 0))
    lights = [PointLight((0.3, 0.0, 0.0), (5, 5, 5)), PointLight((-0.3, 0.2, 1e-7), (5, 5, 5))]
    return make_scene(np.concatenate([floor, wall]), [GREY], [0] * 4, point_lights=lights,
                      camera=_cam((1.5, -2, 1.5), (0, 0, 0.3)), max_depth=3)


def light_in_crease():
    """A small area light tucked into the 90-degree crease between floor and wall."""
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0))
    wall = quad((-1, 0, 1), (0, 0, 1), (0, 2, 0))  # the plane x = -1, facing +x
    light = quad((-0.999, 0, 0.02), (0, 0.1, 0), (0, 0, 0.01))  # facing +x, 1 mm off the wall
    em = np.zeros((6, 3))
    em[4:] = 50.0
    return make_scene(np.concatenate([floor, wall, light]), [GREY, DARK], [0, 0, 0, 0, 1, 1], tri_emission=em,
                      camera=_cam((1.5, -1.5, 1.2), (-1, 0, 0)), max_depth=4)


def grazing_light():
    """A wide light almost edge-on to the floor, far away: light at grazing incidence."""
    floor = quad((0, 0, 0), (3, 0, 0), (0, 3, 0))
    light = quad((-50, 0, 0.3), (0, 2, 0), (0, 0, 0.25))  # faces +x, 50 units away, 0.3 above
    em = np.zeros((4, 3))
    em[2:] = 2000.0
    return make_scene(np.concatenate([floor, light]), [GREY, DARK], [0, 0, 1, 1], tri_emission=em,
                      camera=_cam((0, -3, 2), (0, 0, 0)), max_depth=3)


def occluded_cache_points():
    """A low wall casts an umbra on the floor (direct light only): cache points there see no
    VPL at all (rows of F are zero), and receivers at the umbra's edge mix such cache points."""
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0))
    wall = quad((0, 0, 0.25), (0, 2, 0), (0, 0, 0.25))  # x = 0, height 0.5
    light = quad((1.0, 0, 1.5), (0, 0.2, 0), (0.2, 0, 0))  # facing down
    em = np.zeros((6, 3))
    em[4:] = 20.0
    return make_scene(np.concatenate([floor, wall, light]), [GREY, DARK], [0, 0, 0, 0, 1, 1], tri_emission=em,
                      camera=_cam((0, -2.5, 3), (0, 0, 0)), max_depth=2)


def thin_wall():
    """Two rooms split by a wall 1e-3 thick: cache points on the far side are near in space."""
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0))
    w1 = quad((0, 0, 0.5), (0, 2, 0), (0, 0, 0.5))
    w2 = quad((0.001, 0, 0.5), (0, 0, 0.5), (0, 2, 0))
    light = quad((-1, 0, 0.9), (0, 0.2, 0), (0.2, 0, 0))  # in the room x < 0 only
    em = np.zeros((8, 3))
    em[6:] = 30.0
    return make_scene(np.concatenate([floor, w1, w2, light]), [GREY, DARK], [0] * 6 + [1, 1], tri_emission=em,
                      camera=_cam((0, -0.2, 2.5), (0, 0.2, 0), up=(0, 1, 0), fov=90.0), max_depth=3)


def degenerate_triangles():
    """Zero-area, sliver and coincident triangles, some of them emissive."""
    base = occluded_scene(res=16)
    tri = base.positions[base.triangles].astype(np.float64)
    zero = np.array([[[0, 0, 0.2], [0.5, 0, 0.2], [1.0, 0, 0.2]], [[0.1, 0.1, 0.3]] * 3])   # collinear, point
    sliver = np.array([[[-1, -1, 0.01], [1, 1, 0.01], [1, 1 + 1e-6, 0.01]]])
    coincident = tri[:2] + 0.0  # the floor again, same place
    tris = np.concatenate([tri, zero, sliver, coincident])
    mat = np.concatenate([base.tri_material, [0, 0, 0, 0, 0]])
    em = np.concatenate([base.tri_emission, [[5, 5, 5], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]]])
    return make_scene(tris, base.materials, mat, tri_emission=em, camera=base.camera, max_depth=3)


def camera_inside_geometry():
    """The camera inside a closed, unlit box standing in a lit room: it sees only the inside."""
    room = occluded_scene(res=16)
    box = closed_box(res=16)
    tris = np.concatenate([room.positions[room.triangles], box.positions[box.triangles] * 0.2 + [0.3, 0, 0.3]])
    mat = np.concatenate([room.tri_material, np.zeros(box.triangle_count, np.int32)])
    em = np.concatenate([room.tri_emission, np.zeros((box.triangle_count, 3))])
    cam = _cam((0.3, 0, 0.3), (0.3, 1, 0.3))
    return make_scene(tris, room.materials, mat, tri_emission=em, camera=cam, max_depth=3)


def glass_box():
    """A glass box in the occluded room: several shading points per pixel behind it."""
    return glass_room(res=16)


def depth_limited_glass():
    """The glass box at max_depth 3, the shallowest depth with VPL depth limits: points seen
    through one face (2 segments) take the emission VPLs only, points further in the glass are
    dropped, direct hits take every VPL; limit-0 receivers beside cache points of limit 1."""
    return glass_room(res=16, max_depth=3)


def index_matched_glass():
    """Glass of eta = 1 (no reflection, straight transmission, still opaque to light paths)."""
    return glass_room(res=16, eta=1.0)


def grazing_mirror():
    """An aluminium mirror seen at grazing incidence (Fresnel near 1), the floor behind it lit
    by a point light."""
    from aic_cl.scene import Camera
    scene, _ = mirror_scenes(res=16, floor_half=30.0)
    cam = Camera(lookat((0, -8.0, 3.97), (0, 0, 3.6), (0, 0, 1)), fov_x=40.0, width=16, height=16, near=1e-4)
    return scene.replace(camera=cam)


def masked_leaf():
    """A half-transparent cut-out leaf lit from above, VPLs landing on it and on the floor
    seen through it."""
    from test_mask import checker, masked_scene
    return masked_scene(checker(), res=16)


def depth_limited_mask():
    """The cut-out leaf at max_depth 4 with the light 0.5 above it: camera rays, light paths
    and shadow rays cross it with 0, 1 or 2 segments to spare (a crossing is a path vertex),
    so receivers behind it take fewer VPLs and pairs pass fewer layers."""
    from test_mask import checker, masked_scene
    return masked_scene(checker(), res=16, light_z=1.0).replace(max_depth=4)


def bumped_grazing():
    """A bump-mapped floor lit by a point light 1e-3 above it at its edge: light reaches the
    bounce VPLs at grazing angles, where their weight takes max(0, ns . wi) / (ng . wi)."""
    from aic_cl.scene import PointLight as Light
    from aic_cl.scene.surface_ops import NormalPerturbation
    from test_bump import bumped_floor, ramp_texture
    scene = bumped_floor(NormalPerturbation("bumpmap", ramp_texture(0.3, 0.2), 3.0))
    return scene.replace(point_lights=(Light((1.99, 0.0, 1e-3), (3, 3, 3)),))


def _mitsuba_materials(alpha):
    """Mitsuba 3's families at roughness ``alpha`` (x2 for the conductor): a roughplastic
    floor, a smooth plastic, a roughconductor and a smooth conductor."""
    from aic_cl.scene.mitsuba.bsdfs import CONDUCTOR_PRESETS
    cu = CONDUCTOR_PRESETS["Cu"]
    return [Material("rp", (0.6, 0.5, 0.4), kind="roughplastic", specular=np.ones(3), alpha=alpha, distribution="ggx",
                     twosided=True),
            Material("pl", (0.3, 0.6, 0.3), kind="plastic", specular=np.ones(3), twosided=True),
            Material("rc", np.zeros(3), kind="roughconductor", specular=np.ones(3), alpha=2 * alpha, cond_eta=cu[0],
                     cond_k=cu[1], twosided=True),
            Material("mirror", np.zeros(3), kind="conductor", specular=np.ones(3), cond_eta=cu[0], cond_k=cu[1],
                     twosided=True)]


def near_mirror_microfacets():
    """Roughplastic and roughconductor at alpha 1e-4 / 2e-4 seen at grazing angles, with a
    smooth conductor and plastic beside them and two glass panes (a dielectric, a thin
    sheet) that light paths pass, lit by a point light lying on the rough plastic floor
    (VPLs on the receivers) and one just above the conductor wall."""
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0))
    wall = quad((-1, 0, 1), (0, 0, 1), (0, 2, 0))
    block = quad((0.5, 0.5, 0.3), (0.3, 0, 0), (0, 0.3, 0))
    panes = [quad((0.2, 0.2, 0.15), (0.3, 0, 0), (0, 0.3, 0)), quad((1.0, 1.0, 0.2), (0.3, 0, 0), (0, 0, 0.3))]
    glass = [Material("glass", np.zeros(3), kind="dielectric", specular=np.ones(3), eta=1.5),
             Material("sheet", np.zeros(3), kind="thindielectric", specular=np.ones(3), eta=1.5, twosided=True)]
    lights = [PointLight((0.3, 0.0, 0.0), (5, 5, 5)), PointLight((-0.999, 0.2, 0.8), (5, 5, 5))]
    return make_scene(np.concatenate([floor, wall, block] + panes), _mitsuba_materials(1e-4) + glass,
                      [0, 0, 2, 2, 1, 3, 5, 5, 4, 4], point_lights=lights, camera=_cam((2.5, -2, 0.05), (0, 0, 0.02)),
                      max_depth=4)


def occluded_glossy_cache_points():
    """:func:`occluded_cache_points` with Mitsuba's families on the floor and the wall: glossy
    receivers under the umbra have zero-mass rows (direct light only)."""
    base = occluded_cache_points()
    mats = _mitsuba_materials(0.2) + [DARK]
    return base.replace(materials=tuple(mats), tri_material=np.array([0, 0, 2, 1, 4, 4], np.int32))


def anisotropic_extremes():
    """Anisotropic roughconductors at their extremes: a GGX floor of alpha_u 1e-3 along its
    uvs' u with alpha_v 0.8, a Beckmann wall of alpha_u 0.9, alpha_v 2e-3 without uvs (the
    tangent along a triangle edge), a diffuse block; seen at grazing
    angles, lit by a point light lying on the floor (VPLs on the receivers) and one a hair
    above the wall."""
    from aic_cl.scene.mitsuba.bsdfs import CONDUCTOR_PRESETS
    au = CONDUCTOR_PRESETS["Au"]
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0))
    wall = quad((-1, 0, 1), (0, 0, 1), (0, 2, 0))
    block = quad((0.5, 0.5, 0.3), (0.3, 0, 0), (0, 0.3, 0))
    mats = [Material("brushed", np.zeros(3), kind="roughconductor", specular=np.ones(3), alpha=1e-3, alpha_v=0.8,
                     distribution="ggx", cond_eta=au[0], cond_k=au[1], twosided=True),
            Material("satin", np.zeros(3), kind="roughconductor", specular=np.ones(3), alpha=0.9, alpha_v=2e-3,
                     cond_eta=au[0], cond_k=au[1], twosided=True), GREY]
    lights = [PointLight((0.3, 0.0, 0.0), (5, 5, 5)), PointLight((-0.999, 0.2, 0.8), (5, 5, 5))]
    scene = make_scene(np.concatenate([floor, wall, block]), mats, [0, 0, 1, 1, 2, 2], point_lights=lights,
                       camera=_cam((2.5, -2, 0.05), (0, 0, 0.02)), max_depth=4)
    uvs = scene.uvs.copy()
    c, s_ = np.cos(0.5), np.sin(0.5)  # the floor's u axis turned 0.5 rad from x
    xy = scene.positions[:6, :2].astype(np.float64)
    uvs[:6] = np.stack([c * xy[:, 0] + s_ * xy[:, 1], -s_ * xy[:, 0] + c * xy[:, 1]], axis=1)
    return scene.replace(uvs=uvs)


CASES = {f.__name__: f for f in (light_on_surface, light_in_crease, grazing_light, occluded_cache_points, thin_wall,
                                 degenerate_triangles, camera_inside_geometry, glass_box, camera_in_glass,
                                 index_matched_glass, depth_limited_glass, grazing_mirror, masked_leaf, near_mirror_microfacets,
                                 occluded_glossy_cache_points, bumped_grazing, anisotropic_extremes,
                                 depth_limited_mask)}

#: the techniques sampler's share of the default run: zero-mass rows, VPLs on the receiver, grazing light
TECHNIQUES_DEFAULT_CASES = {"light_in_crease", "occluded_cache_points", "occluded_glossy_cache_points",
                            "light_on_surface", "grazing_light"}
#: the sampler, clustering and weighting variants share every other stage with ic and aic
#: (aic+ is aic with other interpolation weights): by default they render the cases that can
#: break a sampler or a weight (above); the other cases are slow for them
VARIANT_METHODS = set(TECHNIQUES) | set(VARIANTS) | {"aic+"}


def _method_grid(cases):
    return [pytest.param(c, m, marks=pytest.mark.slow) if m in VARIANT_METHODS and c not in TECHNIQUES_DEFAULT_CASES
            else (c, m) for m in METHODS for c in cases]


def _render(scene, method, **kw):
    method, extra = VARIANTS.get(method, (method, {}))
    kw = {**extra, **kw}
    kw.setdefault("vpls", 300)
    if method in TECHNIQUES:
        method, kw["sampler"] = TECHNIQUES[method], "techniques"
    if method != "reference":
        kw.setdefault("cache_points", 24)
        kw.setdefault("spp", 4)
    return aic_cl.render(scene, method=method, **kw)


@pytest.mark.parametrize("case, method", _method_grid(sorted(CASES)))
def test_images_are_finite_and_non_negative(case, method):
    img = _render(CASES[case](), method).image
    assert np.isfinite(img).all(), f"{case}/{method}: NaN or Inf pixels"
    assert img.min() >= 0, f"{case}/{method}: negative radiance {img.min()}"
    if case != "camera_inside_geometry":
        assert img.mean() > 0, f"{case}/{method}: black image"


@pytest.mark.parametrize("case", ["occluded_cache_points", "occluded_glossy_cache_points"])
def test_fully_occluded_cache_points_exist_and_are_flagged(case):
    """The umbra cases really have cache points that see no VPL: their F rows are zero-mass (flagged)."""
    from aic_cl.methods import get_method
    from aic_cl.frame import prepare_frame
    from aic_cl.settings import RenderSettings

    job = prepare_frame(CASES[case](), RenderSettings(vpls=300, cache_points=40, spp=1, sampler="techniques"))
    try:
        mix = get_method("ic").cache(job).mixture
    finally:
        job.tracer.close()
    f_rows = np.asarray(mix.table.flags)[0:-4:4]  # technique F of every cache point (the fallback last)
    assert (f_rows & 1).sum() >= 3


def test_total_internal_reflection_and_index_matching_in_the_chain():
    """Inside a glass box part of the view is totally reflected: those rays never leave and
    end black at the chain's last segment, the rest see the room through the faces; glass of
    eta = 1 gives one shading point per pixel, where the room's surfaces are."""
    from aic_cl.frame import prepare_frame
    from aic_cl.settings import RenderSettings
    inside = _render(camera_in_glass(), "reference").image
    assert inside.max() > 0 and (inside.max(axis=2) == 0).sum() > 10
    frame = prepare_frame(index_matched_glass(), RenderSettings(vpls=50, quiet=True))
    try:
        assert np.bincount(frame.receivers.pixel).max() == 1
        b = frame.receivers.brdf[:, 0]  # the grey surfaces' and the light's own, through glass of weight 1
        assert np.all(np.isclose(b, 0.7 / np.pi, rtol=1e-6) | (b == 0)) and (b > 0).sum() > 100
        assert np.all(frame.emitted == 0)
    finally:
        frame.close()


def test_camera_inside_a_closed_box_sees_black():
    img = _render(camera_inside_geometry(), "reference").image
    assert img.max() == 0


UNBIASED_CASES = ["light_in_crease", "occluded_cache_points", "thin_wall", "degenerate_triangles", "camera_in_glass",
                  "masked_leaf", "occluded_glossy_cache_points", "depth_limited_glass", "light_on_surface",
                  "grazing_light", "anisotropic_extremes", "depth_limited_mask"]


@pytest.mark.parametrize("case", UNBIASED_CASES)
@pytest.mark.parametrize("method", ["ic", "aic"])
def test_hard_cases_stay_unbiased(case, method):
    _assert_unbiased(case, method)


@pytest.mark.parametrize("case", [c if c in TECHNIQUES_DEFAULT_CASES else pytest.param(c, marks=pytest.mark.slow)
                                  for c in UNBIASED_CASES])
def test_hard_cases_stay_unbiased_with_aic_plus_weights(case):
    """aic+ mixes equal weights in where the cache points disagree: zero-mass rows, VPLs on
    the receivers and grazing light are where such weights could lose a VPL's probability."""
    _assert_unbiased(case, "aic+")


@pytest.mark.parametrize("case", [c if c in TECHNIQUES_DEFAULT_CASES else pytest.param(c, marks=pytest.mark.slow)
                                  for c in UNBIASED_CASES])
@pytest.mark.parametrize("method", ["ic-techniques", "aic-techniques"])
def test_hard_cases_stay_unbiased_with_the_techniques_sampler(case, method):
    _assert_unbiased(case, method)


@pytest.mark.parametrize("case", [c if c in TECHNIQUES_DEFAULT_CASES else pytest.param(c, marks=pytest.mark.slow)
                                  for c in UNBIASED_CASES])
@pytest.mark.parametrize("method", ["aic:fixed16", pytest.param("ic:fixed16", marks=pytest.mark.slow)])
def test_hard_cases_stay_unbiased_with_the_16_bit_table(case, method):
    """The 16-bit table's floor keeps every VPL of the rows drawable: zero-mass F rows beside
    lit ones, VPLs on the receivers, grazing light."""
    _assert_unbiased(case, method)


@pytest.mark.parametrize("case", ["occluded_cache_points", "light_on_surface", "grazing_light", "light_in_crease"])
@pytest.mark.parametrize("sampler", ["mixture", "techniques"])
def test_hard_cases_render_the_same_bits_with_the_fixed_trip_search(case, sampler):
    scene = CASES[case]()
    a, b = (_render(scene, "aic", sampler=sampler, search=search).image for search in ("guided", "fixed"))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("case", ["light_in_crease", "occluded_cache_points", "thin_wall", "degenerate_triangles"])
def test_hard_cases_stay_unbiased_with_the_threshold_clustering(case):
    _assert_unbiased(case, "aic:thresholds")


def _assert_unbiased(case, method):
    """Mean of 12 renders at 8 spp against the reference: the image mean within 4 standard
    errors of it (over the 12 renders), and no 4x4 block beyond |z| = 5.  Both samplers: the
    mixture's rows where a cache point's F is zero-mass beside lit ones (its row is U, B
    and C alone), VPLs lying on the receivers, grazing light."""
    scene = CASES[case]()
    ref = _render(scene, "reference").image
    imgs = np.stack([_render(scene, method, spp=8, seed=s).image for s in range(12)])
    means = imgs.mean(axis=(1, 2, 3))
    assert abs(means.mean() - ref.mean()) <= 4 * means.std(ddof=1) / np.sqrt(len(imgs)) + 1e-7 * ref.mean()
    blocks = imgs.reshape(12, 4, 4, 4, 4, 3).mean(axis=(2, 4))
    ref_b = ref.reshape(4, 4, 4, 4, 3).mean(axis=(1, 3))
    se = blocks.std(axis=0, ddof=1) / np.sqrt(len(imgs))
    lit = se > 1e-6 * max(ref.max(), 1e-30)
    assert np.all(np.abs(blocks.mean(axis=0) - ref_b)[lit] <= 5 * se[lit] + 1e-6 * ref_b[lit])


@pytest.mark.parametrize("scale", [1e-3, 1e4])
@pytest.mark.parametrize("method", ["reference", "ic"])
def test_images_do_not_depend_on_the_scene_scale(scale, method):
    """The same scene at 1e-3 and 1e4 times the size gives the same image (radiance is scale
    free; the ray offsets and the geometry bound scale with the scene)."""
    base = occluded_scene(res=16)
    m = base.camera.to_world.copy()
    m[:3, 3] *= scale
    big = base.replace(positions=(base.positions.astype(np.float64) * scale).astype(np.float32),
                       camera=Camera(m, base.camera.fov_x, 16, 16, near=base.camera.near * scale,
                                     far=base.camera.far * scale))
    a = _render(base, method, seed=1).image
    b = _render(big, method, seed=1).image
    # float32 positions at another scale round differently: a few pixels on edges may flip
    close = np.abs(a - b) <= 1e-3 * np.maximum(a, b) + 1e-6 * a.max()
    assert close.mean() > 0.97, close.mean()
    assert abs(a.mean() - b.mean()) <= 0.01 * a.mean()


@pytest.mark.parametrize("case", ["occluded_cache_points", "glass_box", "masked_leaf", "depth_limited_glass",
                                  "depth_limited_mask"])
@pytest.mark.parametrize("method", [m for m in METHODS if m not in VARIANT_METHODS]
                         + [pytest.param(m, marks=pytest.mark.slow) for m in METHODS if m in VARIANT_METHODS])
def test_result_does_not_depend_on_tiling(method, case):
    scene = CASES[case]()
    a = _render(scene, method, seed=3).image
    b = _render(scene, method, seed=3, tile_entries=97).image
    assert np.array_equal(a, b)


def test_hundred_thousand_vpls():
    scene = occluded_scene(res=8)
    ref = aic_cl.render(scene, vpls=100_000)
    assert ref.stats["vpls"] == 100_000 and np.isfinite(ref.image).all()
    ic = aic_cl.render(scene, method="ic", vpls=100_000, cache_points=8, spp=16)
    assert np.isfinite(ic.image).all() and ic.image.min() >= 0
    assert 0.5 < ic.image.mean() / ref.image.mean() < 1.5


# {{{ bias compensation (aic_cl.compensate): BSDF rays at grazing angles, near-mirror lobes,
# VPLs on the receiver (a light in a crease, a point light on the floor)

@pytest.mark.parametrize("case", sorted(CASES))
def test_compensation_only_adds_finite_light(case):
    """Two gathers deep, two rays per receiver: the reference's own bits plus a finite,
    non-negative compensation in every hard case."""
    scene = CASES[case]()
    plain = _render(scene, "reference").image
    r = _render(scene, "reference", compensate=2, compensate_samples=2)
    assert np.isfinite(r.image).all(), case
    assert np.all(r.image >= plain), case
    if scene.max_depth != 1 and case != "camera_inside_geometry":
        assert r.stats["compensation"]["rays"] > 0


@pytest.mark.parametrize("case", ["light_in_crease", "light_on_surface"])
def test_compensation_pays_back_light_near_the_receiver(case):
    """Where VPLs lie on the receivers the bound removes the most; the compensation gives
    back part of the unbounded reference's surplus over the bounded one, never more than
    twice it."""
    scene = CASES[case]()
    bounded = _render(scene, "reference", vpls=2000).image.mean()
    free = _render(scene, "reference", vpls=2000, clamp_mode="none").image.mean()
    comp = _render(scene, "reference", vpls=2000, compensate=2, compensate_samples=8).image.mean()
    assert free > bounded
    assert bounded < comp < bounded + 2 * (free - bounded), (bounded, comp, free)

# }}}


# {{{ VPLs where the camera looks (aic_cl.vpl_importance)

@pytest.mark.parametrize("case", sorted(CASES))
def test_importance_vpls_are_finite_and_keep_their_count(case):
    scene = CASES[case]()
    for rounds in (1, 3):
        r = _render(scene, "reference", vpls=100, vpl_importance=4, vpl_importance_rounds=rounds)
        assert np.isfinite(r.image).all() and r.image.min() >= 0, case
        if scene.max_depth != 1 and case != "camera_inside_geometry":
            assert r.stats["vpls"] == 100 and r.stats["vpl_importance"]["candidates"] == 400
            assert r.image.mean() > 0


@pytest.mark.parametrize("rounds", [1, 3])
@pytest.mark.parametrize("case", ["light_in_crease", "occluded_cache_points", "grazing_light",
                                  "near_mirror_microfacets"])
def test_importance_kept_sets_stay_unbiased(case, rounds):
    """VPLs on the receiver, zero-mass rows, grazing light, near-mirror lobes: the kept
    sets' mean reference over 48 draws against the candidates' (as
    tests/test_vpl_importance.py), in one round and in three."""
    from test_vpl_importance import kept_set_bias
    mean, se, kept, full = kept_set_bias(CASES[case](), count=50, rounds=rounds)
    means = kept.mean(axis=(1, 2))
    assert abs(means.mean() - full.mean()) <= 4 * means.std(ddof=1) / np.sqrt(len(means)) + 1e-5 * full.mean()
    lit = se > 1e-6 * full.max()
    assert np.all(np.abs(mean - full)[lit] <= 5 * se[lit] + 1e-4 * full[lit])

# }}}


# {{{ progressive renders: jittered pixels, a new VPL set every pass, the fading bound

PROGRESSIVE = dict(consistent=True, pixel_filter="gaussian", clamp_fade=0.45)


@pytest.mark.parametrize("case, method", _method_grid(sorted(CASES)))
def test_progressive_images_are_finite_and_non_negative(case, method):
    """Every hard case rendered with jittered gaussian-filtered pixels and a VPL set per pass
    (two passes: two sets, two bounds)."""
    r = _render(CASES[case](), method, spp=2 if method == "reference" else 8, pass_spp=4, **PROGRESSIVE)
    img = r.image
    assert r.stats["vpl_sets"] == 2 or CASES[case]().max_depth < 2
    assert np.isfinite(img).all() and img.min() >= 0, f"{case}/{method}"
    if case != "camera_inside_geometry":
        assert img.mean() > 0, f"{case}/{method}: black image"


@pytest.mark.parametrize("case", ["light_in_crease", "occluded_cache_points", "grazing_light"])
def test_progressive_hard_cases_stay_unbiased(case):
    """ic with a VPL set per pass (2 passes of 4 samples) against the reference of the same
    sets and camera rays: VPLs on the receiver's crease, zero-mass cache rows, grazing light;
    same tolerances as the fixed-set test above."""
    scene = CASES[case]()
    ref = _render(scene, "reference", spp=2, **PROGRESSIVE).image
    imgs = np.stack([_render(scene, "ic", spp=8, pass_spp=4, seed=s, **PROGRESSIVE).image for s in range(12)])
    means = imgs.mean(axis=(1, 2, 3))
    assert abs(means.mean() - ref.mean()) <= 4 * means.std(ddof=1) / np.sqrt(len(imgs)) + 1e-7 * ref.mean()
    blocks = imgs.reshape(12, 4, 4, 4, 4, 3).mean(axis=(2, 4))
    ref_b = ref.reshape(4, 4, 4, 4, 3).mean(axis=(1, 3))
    se = blocks.std(axis=0, ddof=1) / np.sqrt(len(imgs))
    lit = se > 1e-6 * max(ref.max(), 1e-30)
    assert np.all(np.abs(blocks.mean(axis=0) - ref_b)[lit] <= 5 * se[lit] + 1e-6 * ref_b[lit])

# }}}
