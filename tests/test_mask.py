"""Cut-out masks (aic_cl.mask, the re-trace loop of aic_cl.embree.Tracer): camera rays,
shadow rays and light paths pass through the transparent parts, a partial opacity lets
each ray through with probability 1 - opacity, and a crossing is a path vertex towards
max_depth."""

import numpy as np
import pytest

import aic_cl
from aic_cl.embree import Tracer
from aic_cl.mask import SurfaceMask, hash_uniform
from aic_cl.scene import Material, PointLight, Texture
from aic_cl.scene.surface_ops import Opacity
from aic_cl.surface import SurfaceCache, shading_points
from aic_cl.vpl import trace_vpls

from _scenes import Camera, lookat, make_scene, quad

CELLS = 8


def checker(cells=CELLS):
    """An opacity texture: cells x cells squares, opaque where (i + j) is even (nearest filter)."""
    i, j = np.mgrid[0:cells, 0:cells]
    img = np.repeat(((i + j) % 2 == 0).astype(np.float32)[..., None], 3, axis=2)
    return Texture(img, "checker", filter="nearest")


def masked_scene(opacity, res=32, light_z=2.0):
    """A floor z = 0 (half-size 2), a masked square z = 0.5 (half-size 1, uv over [0, 1]^2),
    a point light above at z = ``light_z``, a camera looking down from z = 3."""
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0))
    leaf = quad((0, 0, 0.5), (1, 0, 0), (0, 1, 0))
    op = Opacity(texture=opacity) if isinstance(opacity, Texture) else Opacity(float(opacity))
    mats = [Material("floor", reflectance=np.full(3, 0.5)),
            Material("leaf", reflectance=np.full(3, 0.8), twosided=True, mask=op)]
    cam = Camera(lookat((0, 0, 3.0), (0, 0, 0), (0, 1, 0)), fov_x=60.0, width=res, height=res)
    s = make_scene(np.concatenate([floor, leaf]), mats, [0, 0, 1, 1], point_lights=[PointLight((0, 0, light_z), (4, 4, 4))],
                   camera=cam, max_depth=3)
    # uvs of the leaf: its corners (-1, -1), (1, -1), (1, 1), (-1, 1) map to [0, 1]^2
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 0], [1, 1], [0, 1]], np.float32)
    uvs = s.uvs.copy()
    uvs[6:] = corners
    return s.replace(uvs=uvs)


def opaque_cell(x, y):
    """Whether the leaf point (x, y) lies in an opaque checker cell (uv (0, 0) at the bottom-left)."""
    u, v = (x + 1) / 2, (y + 1) / 2
    col = np.floor(u * CELLS).astype(int)
    row = np.floor((1 - v) * CELLS).astype(int)
    return (row + col) % 2 == 0


def _tracer(scene):
    return Tracer(scene.positions, scene.triangles, threads=1, mask=SurfaceMask.from_scene(scene))


def test_a_checker_mask_casts_its_shadow():
    """Shadow rays from floor points to the light are blocked exactly where they cross an
    opaque cell (away from the cell edges), through occluded() and visible() alike."""
    scene = masked_scene(checker())
    tracer = _tracer(scene)
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(-0.9, 0.9, (20000, 2)), np.zeros(20000)])
    light = np.array([0.0, 0.0, 2.0])
    a = p + [0, 0, tracer.eps]
    d = light - a
    dist = np.linalg.norm(d, axis=1)
    x = a + d * ((0.5 - a[:, 2]) / d[:, 2])[:, None]  # where the ray crosses the leaf
    cell = (x[:, :2] + 1) / 2 * CELLS
    inner = (np.abs(cell - np.round(cell)) > 0.02).all(axis=1)
    blocked = tracer.occluded(a, d / dist[:, None], dist - tracer.eps)
    vis = tracer.visible(a, np.broadcast_to(light, a.shape))
    expect = opaque_cell(x[:, 0], x[:, 1])
    assert inner.sum() > 15000
    assert np.array_equal(blocked[inner], expect[inner]) and np.array_equal(vis[inner], ~expect[inner])
    assert abs(blocked.mean() - 0.5) < 0.02
    assert tracer.rays["mask"] >= blocked.sum()
    tracer.close()


@pytest.mark.parametrize("opacity", [0.3, 0.75])
def test_partial_opacity_lets_rays_through_with_its_probability(opacity):
    """A constant opacity: the fraction of blocked shadow rays and of closest hits that stop
    on the leaf is the opacity (binomial, 4 standard deviations, 40,000 rays, fixed seed)."""
    scene = masked_scene(opacity)
    tracer = _tracer(scene)
    rng = np.random.default_rng(2)
    n = 40000
    p = np.column_stack([rng.uniform(-0.4, 0.4, (n, 2)), np.zeros(n)]) + [0, 0, tracer.eps]
    d = np.array([0.0, 0.0, 2.0]) - p
    dist = np.linalg.norm(d, axis=1)
    blocked = tracer.occluded(p, d / dist[:, None], dist - tracer.eps)
    sd = np.sqrt(opacity * (1 - opacity) / n)
    assert abs(blocked.mean() - opacity) < 4 * sd
    down = np.column_stack([p[:, :2], np.full(n, 2.0)])
    hits = tracer.intersect(down, np.tile([0.0, 0.0, -1.0], (n, 1)).astype(np.float32))
    on_leaf = scene.tri_material[hits.prim] == 1
    assert hits.hit.all() and abs(on_leaf.mean() - opacity) < 4 * sd
    np.testing.assert_allclose(hits.t[~on_leaf], 2.0, atol=1e-5)  # t from the ray's own origin
    tracer.close()


@pytest.mark.parametrize("gap, layers", [(1e-4, 1), (2e-2, 2)])
def test_layers_closer_than_mitsubas_ray_offset_are_one(gap, layers):
    """Two masked squares of opacity 0.5, ``gap`` apart: rays pass both with probability
    0.5^layers. Mitsuba starts a ray leaving a surface (1 + max |p|) 1500 x 2^-24 (here
    about 1.9e-4) off its plane, so a second face closer than that (the two faces of a thin
    slat) is not seen: one layer; 2 cm apart, two (closest hits and shadow rays alike;
    binomial, 4 standard deviations, 40,000 rays, fixed seed)."""
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0))
    leaves = [quad((0, 0, 0.5 + k * gap), (1, 0, 0), (0, 1, 0)) for k in range(2)]
    op = Opacity(0.5)
    mats = [Material("floor", reflectance=np.full(3, 0.5)),
            Material("leaf", reflectance=np.full(3, 0.8), twosided=True, mask=op)]
    scene = make_scene(np.concatenate([floor] + leaves), mats, [0, 0, 1, 1, 1, 1])
    tracer = _tracer(scene)
    rng = np.random.default_rng(3)
    n = 40000
    top = np.column_stack([rng.uniform(-0.6, 0.6, (n, 2)), np.full(n, 2.0)])
    d = rng.normal(size=(n, 3)) * [0.1, 0.1, 0.0] + [0.0, 0.0, -1.0]  # within ~6 degrees of straight down
    d = (d / np.linalg.norm(d, axis=1)[:, None]).astype(np.float32)
    hits = tracer.intersect(top, d)
    through = scene.tri_material[hits.prim] == 0
    expect = 0.5 ** layers
    sd = np.sqrt(expect * (1 - expect) / n)
    assert hits.hit.all() and abs(through.mean() - expect) < 4 * sd
    floor_pt = top + d * (-top[:, 2] / d[:, 2])[:, None] + [0, 0, tracer.eps]
    blocked = tracer.occluded(floor_pt, -d, (top[:, 2] - floor_pt[:, 2]) / -d[:, 2])
    assert abs((1 - blocked.mean()) - expect) < 4 * sd
    tracer.close()


def test_rays_with_a_far_limit_pass_the_cut_outs_and_leave_it_unchanged():
    """Closest hits with a finite ``tfar`` (camera rays have one) continue past transparent
    cells to the floor, opaque cells stop them, and the caller's tfar array is not written."""
    scene = masked_scene(checker())
    tracer = _tracer(scene)
    rng = np.random.default_rng(2)
    n = 4000
    xy = rng.uniform(-0.9, 0.9, (n, 2))
    o = np.column_stack([xy, np.full(n, 2.0)]).astype(np.float32)
    d = np.tile(np.float32([0.0, 0.0, -1.0]), (n, 1))
    far = np.full(n, 10.0, np.float32)
    hits = tracer.intersect(o, d, far)
    assert np.all(far == 10.0)
    opaque = np.array([opaque_cell(x, y) for x, y in xy])
    edge = np.array([min(abs(v * CELLS / 2 - round(v * CELLS / 2)) for v in (x, y)) < 1e-3 for x, y in xy])
    ok = ~edge
    assert np.all(hits.hit)
    assert np.allclose(hits.t[ok & opaque], 1.5, atol=1e-4) and np.allclose(hits.t[ok & ~opaque], 2.0, atol=1e-4)


def test_coins_are_fixed_per_ray_and_uniform():
    rng = np.random.default_rng(0)
    words = [rng.integers(0, 2 ** 31, 100000).astype(np.int32), rng.random(100000).astype(np.float32)]
    u = hash_uniform(*words)
    assert np.array_equal(u, hash_uniform(*words)) and u.min() >= 0 and u.max() < 1
    counts = np.bincount((u * 20).astype(int), minlength=20)
    chi2 = ((counts - 5000) ** 2 / 5000).sum()
    assert chi2 < 45  # 19 degrees of freedom: p < 1e-3


def test_the_camera_sees_through_the_cut_outs():
    scene = masked_scene(checker(), res=48)
    tracer = _tracer(scene)
    rec, _ = shading_points(scene, tracer, SurfaceCache(scene))
    tracer.close()
    on_leaf = rec.position[:, 2] > 0.25
    xy = rec.position[:, :2]
    # pixels whose ray crosses the leaf (|x|, |y| < 1 at z = 0.5) away from cell edges
    cam = scene.camera
    py, px = np.mgrid[0:48, 0:48]
    d = cam.ray_directions(px.ravel() + 0.5, py.ravel() + 0.5)[rec.pixel]
    x = cam.origin + d * ((0.5 - 3.0) / d[:, 2])[:, None]
    cell = (x[:, :2] + 1) / 2 * CELLS
    inside = (np.abs(x[:, :2]) < 1).all(axis=1) & (np.abs(cell - np.round(cell)) > 0.05).all(axis=1)
    assert inside.sum() > 300
    assert np.array_equal(on_leaf[inside], opaque_cell(x[inside, 0], x[inside, 1]))
    assert np.all(np.abs(xy[on_leaf]) <= 1 + 1e-6)


def _bare(scene, max_depth):
    """``scene`` (a :func:`masked_scene`) without its leaf."""
    return make_scene(scene.positions[:6].reshape(2, 3, 3), scene.materials[:1], [0, 0],
                      point_lights=scene.point_lights, camera=scene.camera, max_depth=max_depth)


def test_light_paths_pass_a_transparent_mask():
    """With opacity 0 and an unbounded max_depth the leaf is invisible to light paths: the
    VPLs are those of the scene without it (same count and places)."""
    clear = masked_scene(0.0).replace(max_depth=-1)
    tracer = _tracer(clear)
    v = trace_vpls(clear, tracer, 400, seed=4)
    tracer.close()
    bare = _bare(clear, -1)
    t2 = Tracer(bare.positions, bare.triangles, threads=1)
    w = trace_vpls(bare, t2, 400, seed=4)
    t2.close()
    assert len(v) == len(w) and np.array_equal(v.depth, w.depth)
    np.testing.assert_allclose(v.position, w.position, atol=1e-4)
    np.testing.assert_allclose(v.weight, w.weight, rtol=1e-4)


def test_a_light_path_crossing_a_mask_is_a_bounce_deeper():
    """At a bounded max_depth a crossing is a path vertex (Mitsuba 3.9's path tracer): at
    max_depth 3 (VPLs of depth 1 at most) no first-bounce VPL lies where the light's ray to
    it crosses the leaf, at max_depth 4 those lie there with depth 2."""
    def first_bounce_through(md):
        scene = masked_scene(0.0).replace(max_depth=md)
        tracer = _tracer(scene)
        v = trace_vpls(scene, tracer, 2000, seed=4)
        tracer.close()
        x = v.position[:, :2] * 0.75  # where the segment from the light at z = 2 crosses z = 0.5
        through = (np.abs(x) < 0.98).all(axis=1) & (v.position[:, 2] < 0.25)
        inside = (np.abs(x) < 1.02).all(axis=1) & (v.position[:, 2] < 0.25)
        return v.depth[through], v.depth[~inside & (v.position[:, 2] < 0.25)]
    d3, out3 = first_bounce_through(3)
    d4, out4 = first_bounce_through(4)
    assert d3.size == 0 and np.all(out3 == 1)
    assert d4.size > 100 and np.all(d4 == 2) and np.all(out4 == 1)


@pytest.mark.parametrize("md", [2, 3, 4])
def test_a_mask_crossing_is_a_path_vertex_for_camera_and_shadow_rays(md):
    """Through a leaf of opacity 0, as in Mitsuba 3.9 (a crossing counts towards max_depth,
    next-event rays stop at masks): the floor seen through it is black at max_depth 2 and 3
    (its direct light is a path of 4 segments) and lit as without the leaf at 4; the ring of
    floor seen beside it, whose light crosses it, is black at max_depth 2 and lit as without
    the leaf at 3."""
    res = 24
    clear = masked_scene(0.0, res=res, light_z=1.0).replace(max_depth=md)
    img = aic_cl.render(clear, method="reference", vpls=64).image.reshape(-1, 3)
    bare = aic_cl.render(_bare(clear, 2), method="reference", vpls=64).image.reshape(-1, 3)
    cam = clear.camera
    py, px = np.mgrid[0:res, 0:res]
    d = cam.ray_directions(px.ravel() + 0.5, py.ravel() + 0.5)
    leaf = cam.origin + d * ((0.5 - 3.0) / d[:, 2])[:, None]  # the camera ray at the leaf's plane
    floor = cam.origin + d * ((0.0 - 3.0) / d[:, 2])[:, None]
    seen = (np.abs(leaf[:, :2]) < 0.95).all(axis=1)
    clear_of = (np.abs(leaf[:, :2]) > 1.05).any(axis=1)
    # its light (from z = 1) crosses the leaf at half its distance from the axis
    ring = clear_of & (np.abs(floor[:, :2] * 0.5) < 0.95).all(axis=1)
    assert seen.sum() > 100 and ring.sum() > 100
    assert bare[seen].min() > 0 and bare[ring].min() > 0
    if md == 4:
        np.testing.assert_allclose(img, bare, rtol=1e-5, atol=1e-7)
        return
    assert np.all(img[seen] == 0)
    if md == 2:
        assert np.all(img[ring] == 0)
    else:
        np.testing.assert_allclose(img[ring], bare[ring], rtol=1e-5)


def test_renders_through_a_mask_and_lists_the_feature():
    r = aic_cl.render(masked_scene(checker(), res=16), vpls=100)
    f = r.stats["features"]
    assert f["mask"] and not f["bump"] and not f["specular_chain"] and r.stats["rays"]["mask"] > 0
    assert np.isfinite(r.image).all() and r.image.max() > 0
    plain = aic_cl.render(masked_scene(1.0, res=16).replace(materials=(masked_scene(1.0).materials[0],
                                                                       Material("leaf", reflectance=np.full(3, 0.8),
                                                                                twosided=True))), vpls=100)
    assert not plain.stats["features"]["mask"] and "mask" not in plain.stats["rays"]


MASK_XML = """<scene version="3.0.0">
  <sensor type="perspective"><float name="fov" value="60"/>
    <transform name="to_world"><lookat origin="0, 0, 3" target="0, 0, 0" up="0, 1, 0"/></transform>
    <film type="hdrfilm"><integer name="width" value="8"/><integer name="height" value="8"/></film></sensor>
  <bsdf type="mask" id="leaf"><spectrum name="opacity" value="0.25"/>
    <bsdf type="twosided"><bsdf type="diffuse"/></bsdf></bsdf>
  <bsdf type="mask" id="cut"><texture name="opacity" type="bitmap"><string name="filename" value="op.exr"/>
    <string name="filter_type" value="nearest"/></texture><bsdf type="diffuse"/></bsdf>
  <shape type="rectangle"><ref id="leaf"/></shape>
  <shape type="rectangle"><transform name="to_world"><translate z="-1"/></transform><ref id="cut"/></shape>
  <shape type="rectangle"><transform name="to_world"><translate z="2"/><rotate x="1" angle="180"/></transform>
    <emitter type="area"><rgb name="radiance" value="1"/></emitter></shape>
</scene>"""


def test_mitsuba_mask_loads_opacity_values_and_textures(tmp_path):
    aic_cl.write_image(str(tmp_path / "op.exr"), checker(4).image)
    (tmp_path / "s.xml").write_text(MASK_XML)
    scene = aic_cl.load_scene(str(tmp_path / "s.xml"))
    masks = {m.name: m.mask for m in scene.materials}
    assert masks["leaf"].texture is None and masks["leaf"].value == pytest.approx(0.25)
    assert masks["cut"].texture is not None and set(np.unique(masks["cut"].texture.image)) == {0.0, 1.0}
    assert next(m for m in scene.materials if m.name == "leaf").twosided
    assert not any("'mask' is not simulated" in w for w in scene.warnings)
