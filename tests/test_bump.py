"""Bump and normal maps (aic_cl.surface.perturbed_normals): the shading normal of Mitsuba 3's
``bumpmap`` (a height field's uv gradient) and ``normalmap`` (tangent-space normals), at
camera hits and at VPLs."""

import numpy as np
import pytest

import aic_cl
from aic_cl.embree import Tracer
from aic_cl.scene import Material, PointLight, Texture
from aic_cl.scene.surface_ops import NormalPerturbation
from aic_cl.surface import SurfaceCache, height_gradient, shading_points, surface_at
from aic_cl.vpl import trace_vpls

from _scenes import Camera, lookat, make_scene, quad

H = W = 64


def ramp_texture(a=0.3, b=0.1):
    """Heights h = a u + b v + ... sampled at the texel centres (row 0 at v = 1): a plane in uv."""
    y, x = np.mgrid[0:H, 0:W]
    u, v = (x + 0.5) / W, 1 - (y + 0.5) / H
    h = a * u + b * v
    return Texture(np.repeat(h[..., None], 3, axis=2).astype(np.float32), "ramp")


def bumped_floor(normals, res=16):
    """A floor z = 0 of half-size 2 (uv = ((x + 2) / 4, (y + 2) / 4): dp/du = (4, 0, 0),
    dp/dv = (0, 4, 0)) with a normal perturbation, a point light above, a camera looking down."""
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0))
    mat = Material("floor", reflectance=np.full(3, 0.5), normals=normals)
    cam = Camera(lookat((0, 0, 3.0), (0, 0, 0), (0, 1, 0)), fov_x=60.0, width=res, height=res)
    s = make_scene(floor, [mat], [0, 0], point_lights=[PointLight((0, 0, 1.0), (3, 3, 3))], camera=cam, max_depth=3)
    p = s.positions.astype(np.float64)
    return s.replace(uvs=((p[:, :2] + 2) / 4).astype(np.float32))


def test_height_gradient_is_the_finite_difference_of_the_lookup():
    rng = np.random.default_rng(5)
    tex = Texture(rng.random((9, 13, 3)).astype(np.float32), "noise")
    uv = rng.uniform(0.05, 0.95, (400, 2))
    g = height_gradient(tex, uv)
    lum = np.array([0.2126, 0.7152, 0.0722])
    e = 1e-6
    for k in range(2):
        du = np.zeros(2)
        du[k] = e
        fd = (tex.lookup(uv + du).astype(np.float64) @ lum - tex.lookup(uv - du).astype(np.float64) @ lum) / (2 * e)
        # float32 texels: the central difference is good to a few 1e-2 at this step; skip texel edges
        x = uv[:, 0] * 13 - 0.5 if k == 0 else (1 - uv[:, 1]) * 9 - 0.5
        far = np.abs(x - np.round(x)) > 0.01
        np.testing.assert_allclose(g[far, k], fd[far], rtol=0, atol=0.05 * np.abs(g[:, k]).max())


def test_bumpmap_normal_of_a_height_ramp_is_analytic():
    """h = a u + b v, times ``scale``, on a floor with dp/du = (4, 0, 0), dp/dv = (0, 4, 0):
    Mitsuba's bump normal is (4, 0, g_u) x (0, 4, g_v) = (-4 g_u, -4 g_v, 16), normalised."""
    a, b, scale = 0.3, 0.1, 2.5
    scene = bumped_floor(NormalPerturbation("bumpmap", ramp_texture(a, b), scale))
    tracer = Tracer(scene.positions, scene.triangles, threads=1)
    rec, _ = shading_points(scene, tracer, SurfaceCache(scene))
    tracer.close()
    g = scale * np.array([a, b])
    n = np.array([-4 * g[0], -4 * g[1], 16.0])
    n /= np.linalg.norm(n)
    uv = (rec.position[:, :2] + 2) / 4
    inner = (np.abs(uv * [W, H] - 0.5 - np.round(uv * [W, H] - 0.5)) > 1e-3).all(axis=1)
    inner &= (uv > 1 / W).all(axis=1) & (uv < 1 - 1 / W).all(axis=1)  # away from the wrapping border
    assert inner.sum() > 200
    np.testing.assert_allclose(rec.normal[inner], np.tile(n, (inner.sum(), 1)), atol=2e-5)


def test_normalmap_uses_the_tangent_frame():
    """A constant tangent-space normal m: the shading normal is m in (s, t, n) with
    s along dp/du = +x, t = n x s = +y, n = +z."""
    m = np.array([0.3, -0.2, 0.9])
    m /= np.linalg.norm(m)
    img = np.tile(((m + 1) / 2).astype(np.float32), (4, 4, 1))
    scene = bumped_floor(NormalPerturbation("normalmap", Texture(img, "nm")))
    tracer = Tracer(scene.positions, scene.triangles, threads=1)
    rec, _ = shading_points(scene, tracer, SurfaceCache(scene))
    tracer.close()
    np.testing.assert_allclose(rec.normal, np.tile(m, (len(rec), 1)), atol=1e-6)


def test_vpls_on_a_bumped_floor_weigh_as_mitsubas_camera_paths():
    """Bounce VPLs on a bumped floor carry the geometric normal (their cosine towards a
    receiver converts its solid angle to the floor's area) and the weight of a flat floor's
    VPL times max(0, n . wi) / (ng . wi), n the bumped normal and wi towards the light (the
    cosine Mitsuba's camera path takes at the floor, in the perturbed frame) times Mitsuba's
    shadow-terminator term."""
    normals = NormalPerturbation("bumpmap", ramp_texture(0.3, 0.0), 2.0)
    scene = bumped_floor(normals)
    tracer = Tracer(scene.positions, scene.triangles, threads=1)
    v = trace_vpls(scene, tracer, 400, seed=1)
    tracer.close()
    bounce = np.flatnonzero(v.depth == 1)
    assert bounce.size > 50 and (v.depth[bounce - 1] == 0).all()  # (path, depth) order
    np.testing.assert_allclose(v.normal[bounce], np.tile([0.0, 0.0, 1.0], (bounce.size, 1)), atol=1e-6)
    n = np.array([-4 * 0.6, 0.0, 16.0])
    n /= np.linalg.norm(n)
    wi = np.array([0.0, 0.0, 1.0]) - v.position[bounce]
    wi /= np.linalg.norm(wi, axis=1)[:, None]
    # emission VPL: I / pmf; its path carries 4 pi I / pmf, the floor VPL beta rho / pi f_in,
    # f_in with Mitsuba's shadow-terminator term of the bumped normal's tilt
    a2 = min(0.125 * (1 - n[2] ** 2) / n[2] ** 2, 1.0)
    shadow = 2 / (1 + np.sqrt(1 + a2 * (1 - wi[:, 2] ** 2) / wi[:, 2] ** 2))
    expect = 4 * 0.5 * np.maximum(wi @ n, 0.0) * shadow / wi[:, 2]
    assert np.ptp(expect) > 0.1  # the factor varies over the floor
    np.testing.assert_allclose(v.weight[bounce] / v.weight[bounce - 1], np.repeat(expect[:, None], 3, axis=1),
                               rtol=1e-4)


def test_bumped_floor_renders_with_the_feature_and_a_flat_one_without():
    bumped = aic_cl.render(bumped_floor(NormalPerturbation("bumpmap", ramp_texture(), 3.0)), vpls=64)
    flat = aic_cl.render(bumped_floor(None), vpls=64)
    assert bumped.stats["features"]["bump"] and not flat.stats["features"]["bump"]
    assert np.isfinite(bumped.image).all() and not np.allclose(bumped.image, flat.image)


BUMP_XML = """<scene version="3.0.0">
  <sensor type="perspective"><float name="fov" value="60"/>
    <transform name="to_world"><lookat origin="0, 0, 3" target="0, 0, 0" up="0, 1, 0"/></transform>
    <film type="hdrfilm"><integer name="width" value="8"/><integer name="height" value="8"/></film></sensor>
  <bsdf type="bumpmap" id="bumped"><texture name="map" type="bitmap"><string name="filename" value="h.exr"/>
    </texture><float name="scale" value="0.5"/><bsdf type="twosided"><bsdf type="diffuse"/></bsdf></bsdf>
  <bsdf type="normalmap" id="nm"><texture name="normalmap" type="bitmap"><string name="filename" value="h.exr"/>
    <boolean name="raw" value="true"/></texture><bsdf type="diffuse"/></bsdf>
  <shape type="rectangle"><ref id="bumped"/></shape>
  <shape type="rectangle"><transform name="to_world"><translate z="-1"/></transform><ref id="nm"/></shape>
  <shape type="rectangle"><transform name="to_world"><translate z="2"/><rotate x="1" angle="180"/></transform>
    <emitter type="area"><rgb name="radiance" value="1"/></emitter></shape>
</scene>"""


def test_mitsuba_bumpmap_and_normalmap_load(tmp_path):
    aic_cl.write_image(str(tmp_path / "h.exr"), ramp_texture().image)
    (tmp_path / "s.xml").write_text(BUMP_XML)
    scene = aic_cl.load_scene(str(tmp_path / "s.xml"))
    ops = {m.name: m.normals for m in scene.materials}
    assert ops["bumped"].kind == "bumpmap" and ops["bumped"].scale == 0.5
    assert ops["nm"].kind == "normalmap"
    assert next(m for m in scene.materials if m.name == "bumped").twosided
    r = aic_cl.render(scene, vpls=32)
    assert r.stats["features"]["bump"] and np.isfinite(r.image).all()


def test_perturbation_kind_is_checked():
    with pytest.raises(ValueError, match="bumpmap, normalmap"):
        NormalPerturbation("bump", ramp_texture())


def test_bumped_vpl_weight_is_mitsubas_eval():
    """The factor a bounce VPL on a bumped surface takes for light arriving from ``wi``
    (``aic_cl.vpl._bumped_vpls``: ``f_in (ng . wi)``) is Mitsuba 3's ``bumpmap`` eval over
    a white diffuse x pi (the height map and scale of ``tests/data/scenes/bumpmap.xml``), on
    a floor whose vertex normals lean 31 degrees off the geometric normal: the perturbed
    cosine, and 0 where ``wi`` lies below the unperturbed shading normal though above the
    perturbed one (Mitsuba's ``cos_theta(wo) cos_theta(perturbed_wo) > 0``), at 60 points x
    200 directions."""
    mi = pytest.importorskip("mitsuba")
    import drjit as dr
    from aic_cl.vpl import _bumped_vpls
    mi.set_variant("scalar_rgb")
    import os
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "scenes", "bumpmap.xml")
    bumps = next(m.normals for m in aic_cl.load_scene(path, resx=4, resy=4).materials if m.normals is not None)
    floor = np.array(quad((0, 0, 0), (1, 0, 0), (0, 1, 0)))
    scene = make_scene(floor, [Material("floor", reflectance=np.ones(3), normals=bumps)],
                       [0, 0], point_lights=[PointLight((0, 0, 1.0), (1, 1, 1))],
                       camera=Camera(lookat((0, 0, 3.0), (0, 0, 0), (0, 1, 0)), fov_x=60.0, width=4, height=4))
    lean = np.array([0.6, 0.0, 1.0]) / np.linalg.norm([0.6, 0.0, 1.0])
    p = scene.positions.astype(np.float64)
    uv = (p[:, :2] + 1) / 2
    scene = scene.replace(normals=np.tile(lean, (len(p), 1)).astype(np.float32), uvs=uv.astype(np.float32))
    bump = mi.load_dict({"type": "bumpmap", "scale": bumps.scale,
                         "arbitrary": {"type": "bitmap", "raw": True,
                                       "filename": os.path.join(os.path.dirname(path), "textures", "ridges_height.png")},
                         "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}}})
    props = mi.Properties()
    props["bsdf"] = bump
    mesh = mi.Mesh("floor", len(p), 2, props, has_vertex_normals=True, has_vertex_texcoords=True)
    prm = mi.traverse(mesh)
    prm["vertex_positions"] = dr.scalar.ArrayXf(scene.positions.ravel())
    prm["vertex_normals"] = dr.scalar.ArrayXf(scene.normals.ravel())
    prm["vertex_texcoords"] = dr.scalar.ArrayXf(np.stack([uv[:, 0], 1 - uv[:, 1]], 1).astype(np.float32).ravel())
    prm["faces"] = dr.scalar.ArrayXu(scene.triangles.astype(np.uint32).ravel())
    prm.update()
    mscene = mi.load_dict({"type": "scene", "floor": mesh})
    cache = SurfaceCache(scene)
    rng = np.random.default_rng(6)
    rule = 0
    for x, y in rng.uniform(-0.8, 0.8, (60, 2)):
        ray = mi.Ray3f(mi.Point3f(x, y, 1.0), mi.Vector3f(0, 0, -1))
        pi = mscene.ray_intersect_preliminary(ray)
        si = pi.compute_surface_interaction(ray)
        si.wi = si.to_local(mi.Vector3f(0, 0, 1))
        k = 200
        wi = rng.standard_normal((k, 3))
        wi /= np.linalg.norm(wi, axis=1)[:, None]
        wi[:, 2] = np.abs(wi[:, 2])
        ref = np.array([np.pi * bump.eval(mi.BSDFContext(), si, si.to_local(mi.Vector3f(*w)))[0] for w in wi])
        prim = np.full(k, int(pi.prim_index))
        s = surface_at(cache, prim, np.full(k, float(pi.prim_uv[0]), np.float32),
                       np.full(k, float(pi.prim_uv[1]), np.float32), np.tile([0, 0, -1.0], (k, 1)))
        _, (f_in, bumped) = _bumped_vpls(cache, prim, -wi, s.ns, s.ng, s.ns_base)
        assert bumped.all()
        got = f_in * np.einsum("ij,ij->i", s.ng, wi)
        rule += int(((wi @ lean <= 0) & (np.einsum("ij,ij->i", s.ns, wi) > 0)).sum())
        np.testing.assert_allclose(got, ref, atol=2e-4)
    assert rule > 20  # directions where only the unperturbed normal's side test zeroes them
