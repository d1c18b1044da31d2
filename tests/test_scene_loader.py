"""Tests for aic_cl.scene.loader (Mitsuba XML subset and bare meshes)."""

from __future__ import annotations

import gzip
import logging
import math
import os
import shutil
import struct
import zlib

import numpy as np
import pytest

from aic_cl.errors import SceneError
from aic_cl.scene import load_scene
from aic_cl.scene import meshfiles, shapes
from aic_cl.scene.mitsuba import fov_to_x
from aic_cl.scene.spectra import spectrum_list_to_srgb, uniform_to_srgb
from aic_cl.scene.transforms import look_at, rotate, scale, translate

DATA = os.path.join(os.path.dirname(__file__), "data", "scenes")
# Real scenes kept outside the repository (beside the checkout); tests on them skip without it
SHARED = os.environ.get("AIC_SHARED_SCENES") or os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "..", "shared", "scenes")
BUNDLED = os.path.join(os.path.dirname(__file__), "..", "scenes", "cornell-box", "scene.xml")


def shared(rel):
    p = os.path.join(SHARED, rel)
    if not os.path.exists(p):
        pytest.skip(f"shared test scene {rel} not available")
    return p


def tri_areas(scene, mask=None):
    p = scene.positions.astype(np.float64)
    t = scene.triangles if mask is None else scene.triangles[mask]
    c = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
    return 0.5 * np.linalg.norm(c, axis=1), c


LIGHT = """<shape type="rectangle" id="Light"><transform name="to_world"><translate z="5"/></transform>
<emitter type="area"><rgb name="radiance" value="1"/></emitter></shape>"""


def write_xml(tmp_path, body, name="scene.xml", light=True):
    p = tmp_path / name
    p.write_text(f'<scene version="3.0.0">\n{body}\n{LIGHT if light else ""}\n</scene>\n')
    return str(p)


def obj_text(v, f, extra=""):
    return "".join(f"v {x} {y} {z}\n" for x, y, z in v) + extra + "".join(
        "f " + " ".join(str(i) for i in face) + "\n" for face in f
    )


# ---------------------------------------------------------------------------------------
# analytic shapes


def test_rectangle_cube_counts_areas_normals():
    r = shapes.rectangle()
    assert r.face_count == 2 and math.isclose(r.area(), 4.0)
    c, _ = r.face_geometry()
    assert np.all(c[:, 2] > 0)
    cube = shapes.cube()
    assert cube.face_count == 12 and len(cube.positions) == 24
    assert math.isclose(cube.area(), 24.0)
    cg, _ = cube.face_geometry()
    centroid = cube.positions[cube.faces].mean(axis=1)
    assert np.all(np.sum(cg * centroid, axis=1) > 0)  # outward winding
    n = cube.normals[cube.faces[:, 0]]
    assert np.allclose(np.linalg.norm(n, axis=1), 1)
    assert np.all(np.sum(n * centroid, axis=1) > 0)
    assert cube.positions.min() == -1 and cube.positions.max() == 1


def test_sphere_and_disk():
    s = shapes.sphere()
    assert 1500 <= s.face_count <= 3000
    assert abs(s.area() - 4 * math.pi) / (4 * math.pi) < 1e-9
    c, ln = s.face_geometry()
    assert np.all(ln > 0)  # no degenerate pole triangles
    cen = s.positions[s.faces].mean(axis=1)
    assert np.all(np.sum(c * cen, axis=1) > 0)
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1)
    assert np.all(np.sum(s.normals * s.positions, axis=1) > 0)
    d = shapes.disk()
    assert d.face_count == 128 and math.isclose(d.area(), math.pi, rel_tol=1e-9)
    c, _ = d.face_geometry()
    assert np.all(c[:, 2] > 0) and np.all(d.positions[:, 2] == 0)


def test_fixture_scene_shapes_world_space():
    s = load_scene(os.path.join(DATA, "box_snake.xml"))
    # rectangle floor: rotate x by -90 then scale 2 -> 4x4 in the y = 0 plane, facing +y
    fl = s.tri_material == s.tri_material[0]
    areas, c = tri_areas(s, np.arange(2))
    assert math.isclose(areas.sum(), 16.0, rel_tol=1e-6)
    assert np.allclose(c / np.linalg.norm(c, axis=1, keepdims=True), [0, 1, 0], atol=1e-6)
    assert np.allclose(s.normals[s.triangles[:2]].reshape(-1, 3), [0, 1, 0], atol=1e-6)
    assert fl.sum() == 2
    # sphere light: radius 0.1 at (0, 1.8, 0)
    em = s.emissive_mask
    lamp = np.all(np.isclose(s.tri_emission, [10, 8, 6]), axis=1)
    a, _ = tri_areas(s, lamp)
    assert abs(a.sum() - 4 * math.pi * 0.01) / (4 * math.pi * 0.01) < 0.01
    pts = s.positions[s.triangles[lamp]].reshape(-1, 3)
    assert np.allclose(np.linalg.norm(pts - [0, 1.8, 0], axis=1).mean(), 0.1, rtol=0.01)
    # disk light: radius 0.2, rotated to face -y... rotate x 90 maps +z to -y
    spot = em & ~lamp
    a, c = tri_areas(s, spot)
    assert spot.sum() == 128 and math.isclose(a.sum(), math.pi * 0.04, rel_tol=1e-6)
    assert np.allclose(c / np.linalg.norm(c, axis=1, keepdims=True), [0, -1, 0], atol=1e-6)
    # unit normals everywhere
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1, atol=1e-5)
    # point light: spectrum 5 in an emitter = 5 * xyz_to_srgb(1, 1, 1)
    assert len(s.point_lights) == 1
    assert np.allclose(s.point_lights[0].intensity, uniform_to_srgb(5, emitter=True))
    assert np.allclose(s.point_lights[0].position, [0, 1.5, 1])


# ---------------------------------------------------------------------------------------
# transforms and camera


def test_transform_order_matches_mitsuba(tmp_path):
    body = """<shape type="rectangle" id="R"><transform name="to_world">
      <translate x="1" y="2" z="3"/><rotate z="1" angle="90"/><scale x="2" y="1" z="1"/>
      <matrix value="1 0 0 0.5  0 1 0 0  0 0 1 0  0 0 0 1"/>
    </transform></shape>"""
    s = load_scene(write_xml(tmp_path, body))
    m = translate([0.5, 0, 0]) @ scale([2, 1, 1]) @ rotate([0, 0, 1], 90) @ translate([1, 2, 3])
    r = shapes.rectangle()
    expect = (r.positions @ m[:3, :3].T + m[:3, 3])[r.faces]
    assert np.allclose(s.positions[s.triangles[:2]], expect, atol=1e-6)
    # hand-computed: rotate z 90 maps x -> y, y -> -x
    r = rotate([0, 0, 1], 90)
    assert np.allclose(r[:3, :3] @ [1, 0, 0], [0, 1, 0]) and np.allclose(r[:3, :3] @ [0, 1, 0], [-1, 0, 0])
    # the corner (-1, -1, 0): +t -> (0, 1, 3); rot -> (-1, 0, 3); scale -> (-2, 0, 3); +0.5 -> (-1.5, 0, 3)
    assert np.allclose(s.positions[s.triangles[0, 0]], [-1.5, 0, 3], atol=1e-6)


def test_value_forms_of_translate_rotate_scale(tmp_path):
    a = """<shape type="rectangle"><transform name="to_world"><translate value="1 2 3"/>
      <rotate value="0, 1, 0" angle="30"/><scale value="2"/></transform></shape>"""
    b = """<shape type="rectangle"><transform name="to_world"><translate x="1" y="2" z="3"/>
      <rotate y="1" angle="30"/><scale x="2" y="2" z="2"/></transform></shape>"""
    sa = load_scene(write_xml(tmp_path, a, "a.xml"))
    sb = load_scene(write_xml(tmp_path, b, "b.xml"))
    assert np.allclose(sa.positions, sb.positions)


def test_lookat_camera_convention():
    m = look_at([0, 1, 5], [0, 1, 0], [0, 1, 0])
    assert np.allclose(m[:3, 2], [0, 0, -1])  # forward
    assert np.allclose(m[:3, 1], [0, 1, 0])  # up
    assert np.allclose(m[:3, 0], [-1, 0, 0])  # local +x = image left = world -x here
    assert np.allclose(m[:3, 3], [0, 1, 5])
    s = load_scene(os.path.join(DATA, "box_snake.xml"))
    cam = s.camera
    assert np.allclose(cam.to_world, m)
    d = cam.ray_directions(np.array([cam.width / 2, 0.0]), np.array([cam.height / 2, cam.height / 2]))
    assert np.allclose(d[0], [0, 0, -1])
    assert d[1][0] < 0  # left edge of the image looks towards world -x
    assert cam.near == 0.1 and cam.far == 100
    assert (cam.width, cam.height) == (64, 48)


def test_fov_axis_conversions():
    assert fov_to_x(40, "x", 64, 48) == 40
    y = fov_to_x(40, "y", 64, 48)
    assert math.isclose(math.tan(math.radians(y) / 2), math.tan(math.radians(20)) * 64 / 48)
    dg = fov_to_x(40, "diagonal", 64, 48)
    tx = math.tan(math.radians(dg) / 2)
    ty = tx * 48 / 64
    assert math.isclose(math.hypot(tx, ty), math.tan(math.radians(20)))
    assert fov_to_x(40, "smaller", 64, 48) == pytest.approx(y)  # landscape: smaller = y
    assert fov_to_x(40, "larger", 64, 48) == 40
    assert fov_to_x(40, "smaller", 48, 64) == 40  # portrait: smaller = x
    assert fov_to_x(40, "larger", 48, 64) == pytest.approx(fov_to_x(40, "y", 48, 64))
    s = load_scene(os.path.join(DATA, "box_snake.xml"))
    assert s.camera.fov_x == pytest.approx(y)


def test_focal_length_and_default_film(tmp_path):
    body = """<sensor type="perspective"><string name="focal_length" value="50mm"/></sensor>"""
    s = load_scene(write_xml(tmp_path, body))
    assert (s.camera.width, s.camera.height) == (768, 576)
    diag = math.degrees(2 * math.atan(math.hypot(36, 24) / 100))
    assert s.camera.fov_x == pytest.approx(fov_to_x(diag, "diagonal", 768, 576))


def test_missing_sensor_gives_default_camera_and_warning(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="aic_cl.scene"):
        s = load_scene(write_xml(tmp_path, '<shape type="cube"/>'))
    assert any("no camera" in w for w in s.warnings)
    assert any("no camera" in r.getMessage() for r in caplog.records)
    lo, hi = s.bbox
    assert s.camera.origin[2] > hi[2]
    d = s.camera.ray_directions(np.array([s.camera.width / 2]), np.array([s.camera.height / 2]))[0]
    assert np.allclose(d, [0, 0, -1])


# ---------------------------------------------------------------------------------------
# parameters, spellings, normals


def test_param_substitution_and_override():
    p = os.path.join(DATA, "box_snake.xml")
    s = load_scene(p)
    assert s.max_depth == 5 and (s.camera.width, s.camera.height) == (64, 48)
    assert s.params == {"spp": "16", "resx": "64", "resy": "48", "max_depth": "5", "vpls": "100", "light_r": "10"}
    s2 = load_scene(p, resx=32, max_depth="3", light_r=2.5, extra=True)
    assert s2.camera.width == 32 and s2.max_depth == 3
    assert s2.params["resx"] == "32" and s2.params["vpls"] == "100" and s2.params["extra"] == "true"
    assert np.any(np.all(np.isclose(s2.tri_emission, [2.5, 8, 6]), axis=1))


def test_undefined_param_is_an_error(tmp_path):
    p = write_xml(tmp_path, '<sensor type="perspective"><float name="fov" value="$myfov"/></sensor>')
    with pytest.raises(SceneError, match=r"scene\.xml.*<float name=\"fov\".*\$myfov"):
        load_scene(p)
    assert load_scene(p, myfov=30).camera.fov_x == 30


def test_camel_and_snake_case_identical():
    a = load_scene(os.path.join(DATA, "box_snake.xml"))
    b = load_scene(os.path.join(DATA, "box_camel.xml"))
    for k in ("positions", "normals", "uvs", "triangles", "tri_material", "tri_emission"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert np.allclose(a.camera.to_world, b.camera.to_world) and a.camera.fov_x == b.camera.fov_x
    assert (a.camera.near, a.camera.far, a.max_depth) == (b.camera.near, b.camera.far, b.max_depth)
    assert [m.reflectance.tolist() for m in a.materials] == [m.reflectance.tolist() for m in b.materials]
    assert [m.twosided for m in a.materials] == [m.twosided for m in b.materials]
    # roughplastic with diffuse_reflectance / diffuseReflectance
    assert any(np.allclose(m.reflectance, [0.2, 0.3, 0.4]) for m in b.materials)
    # roughplastic is simulated as Mitsuba defines it: no warning, the same parameters
    assert len(a.warnings) == len(b.warnings) == 0
    assert [repr(m) for m in a.materials] == [repr(m) for m in b.materials]
    assert any(m.kind == "roughplastic" for m in b.materials)


def test_flip_normals_flips_winding_and_normals(tmp_path):
    a = load_scene(write_xml(tmp_path, '<shape type="rectangle" id="R"/>', "a.xml"))
    b = load_scene(write_xml(tmp_path, '<shape type="rectangle" id="R"><boolean name="flip_normals" value="true"/></shape>', "b.xml"))
    _, ca = tri_areas(a, np.arange(2))
    _, cb = tri_areas(b, np.arange(2))
    assert np.all(ca[:, 2] > 0) and np.all(cb[:, 2] < 0)
    assert np.allclose(b.normals[b.triangles[:2]].reshape(-1, 3), [0, 0, -1])


def test_face_normals_and_smooth_normals(tmp_path):
    (tmp_path / "pyr.obj").write_text(
        obj_text([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)], [(1, 3, 2), (1, 2, 4), (1, 4, 3), (2, 3, 4)])
    )
    s = load_scene(write_xml(tmp_path, '<shape type="obj"><string name="filename" value="pyr.obj"/></shape>'))
    tet = slice(0, 4)
    tris = s.triangles[tet]
    assert len(np.unique(tris)) == 12  # no normals in the file -> flat, unshared
    _, c = tri_areas(s, np.arange(4))
    n = s.normals[tris[:, 0]]
    assert np.allclose(n, c / np.linalg.norm(c, axis=1, keepdims=True), atol=1e-6)


def test_mirror_transform_keeps_front_side_with_normals(tmp_path):
    s = load_scene(write_xml(tmp_path, '<shape type="rectangle"><transform name="to_world"><scale x="-1"/></transform></shape>'))
    _, c = tri_areas(s, np.arange(2))
    assert np.all(c[:, 2] > 0)
    assert np.allclose(s.normals[s.triangles[:2]].reshape(-1, 3), [0, 0, 1])


# ---------------------------------------------------------------------------------------
# spectra, bsdfs, textures


def test_spectra_conversion():
    assert np.allclose(uniform_to_srgb(0.5, emitter=False), 0.5)
    assert np.allclose(spectrum_list_to_srgb([360, 830], [0.5, 0.5], emitter=False), 0.5, atol=1e-3)
    # emitters: no D65 weighting (Mitsuba 3): a flat spectrum is the sRGB image of illuminant E
    e = spectrum_list_to_srgb([360, 830], [1, 1], emitter=True)
    assert np.allclose(e, uniform_to_srgb(1, emitter=True), atol=2e-3)
    assert e[0] > e[1] > e[2]


def test_spectrum_reflectance_in_scene(tmp_path):
    body = """<bsdf type="diffuse" id="a"><spectrum name="reflectance" value="0.5"/></bsdf>
      <bsdf type="diffuse" id="b"><spectrum name="reflectance" value="360:0.5, 830:0.5"/></bsdf>
      <bsdf type="diffuse" id="c"><float name="reflectance" value="0.25"/></bsdf>
      <shape type="cube"><ref id="a"/></shape><shape type="cube"><ref id="b"/></shape>
      <shape type="cube"><ref id="c"/></shape>"""
    s = load_scene(write_xml(tmp_path, body))
    r = {m.name: m.reflectance for m in s.materials}
    assert np.allclose(r["a"], 0.5, atol=1e-6)
    assert np.allclose(r["b"], 0.5, atol=1e-3)
    assert np.allclose(r["c"], 0.25)


def test_bsdf_types_warn_once_and_clamp(tmp_path, caplog):
    body = """<bsdf type="plastic" id="p1"><rgb name="diffuse_reflectance" value="0.1 0.2 0.3"/></bsdf>
      <bsdf type="plastic" id="p2"/>
      <bsdf type="conductor" id="metal"/>
      <bsdf type="diffuse" id="hot"><rgb name="reflectance" value="1.5 0.5 -0.1"/></bsdf>
      <shape type="cube"><ref id="p1"/></shape><shape type="cube"><ref id="p2"/></shape>
      <shape type="cube"><ref id="metal"/></shape><shape type="cube"><ref id="hot"/></shape>"""
    with caplog.at_level(logging.WARNING, logger="aic_cl.scene"):
        s = load_scene(write_xml(tmp_path, body))
    r = {m.name: m.reflectance for m in s.materials}
    assert np.allclose(r["p1"], [0.1, 0.2, 0.3]) and np.allclose(r["p2"], 0.5) and np.allclose(r["metal"], 0)
    assert np.allclose(r["hot"], [1.0, 0.5, 0.0])
    plastic = [w for w in s.warnings if "'plastic'" in w]
    assert len(plastic) == 1
    assert sum("'plastic'" in rec.getMessage() for rec in caplog.records) == 1
    assert any("'conductor'" in w and "delta lobe" in w for w in s.warnings)
    kinds = {m.name: m.kind for m in s.materials}
    assert kinds["p1"] == kinds["p2"] == "plastic" and kinds["metal"] == "conductor"
    assert any("clamped" in w for w in s.warnings)
    assert not any(m.twosided for m in s.materials)


def test_bitmap_texture_srgb_and_filter(tmp_path):
    import OpenImageIO as oiio

    img = np.array([[[128, 0, 255], [0, 0, 0]], [[255, 255, 255], [64, 64, 64]]], np.uint8)
    spec = oiio.ImageSpec(2, 2, 3, oiio.UINT8)
    out = oiio.ImageOutput.create(str(tmp_path / "t.png"))
    out.open(str(tmp_path / "t.png"), spec)
    out.write_image(img)
    out.close()
    body = """<bsdf type="twosided" id="tex"><bsdf type="diffuse"><texture name="reflectance" type="bitmap">
      <string name="filename" value="t.png"/><string name="filter_type" value="nearest"/></texture></bsdf></bsdf>
      <shape type="rectangle"><ref id="tex"/></shape>"""
    s = load_scene(write_xml(tmp_path, body))
    m = s.materials[s.tri_material[0]]
    assert m.texture is not None and m.texture.filter == "nearest" and m.twosided
    px = m.texture.image
    assert px.shape == (2, 2, 3)
    assert px[0, 0, 0] == pytest.approx(((128 / 255 + 0.055) / 1.055) ** 2.4, abs=1e-5)
    assert px[0, 0, 2] == pytest.approx(1.0) and px[1, 1, 0] == pytest.approx(((64 / 255 + 0.055) / 1.055) ** 2.4, abs=1e-5)
    # missing texture file -> error naming the texture
    bad = body.replace("t.png", "nope.png")
    with pytest.raises(SceneError, match="texture file 'nope.png' not found"):
        load_scene(write_xml(tmp_path, bad, "bad.xml"))


# ---------------------------------------------------------------------------------------
# mesh files


def test_gz_fallback_for_mesh(tmp_path):
    data = obj_text([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(1, 2, 3)]).encode()
    with gzip.open(tmp_path / "m.obj.gz", "wb") as fh:
        fh.write(data)
    s = load_scene(write_xml(tmp_path, '<shape type="obj" id="M"><string name="filename" value="m.obj"/></shape>'))
    assert s.triangle_count == 3
    assert np.allclose(s.positions[:3], [[0, 0, 0], [1, 0, 0], [0, 1, 0]])


def test_tab_pitfall_obj_fixture():
    s = load_scene(os.path.join(DATA, "meshes", "tab_box.obj"))
    lo, hi = s.bbox
    assert np.allclose(lo, [-1, 0, -1]) and np.allclose(hi, [1, 1.98, 1])
    assert s.triangle_count == 4
    names = {m.name: m for m in s.materials}
    assert np.allclose(names["floor"].reflectance, [0.123456, 0.654321, 0.5], atol=1e-7)  # full precision
    em = s.emissive_mask
    assert em.sum() == 2 and np.allclose(s.tri_emission[em], [17, 12, 4])
    _, c = tri_areas(s, em)
    assert np.all(c[:, 1] < 0)  # the light faces down
    assert any("no camera" in w for w in s.warnings)


def test_mcguire_tab_obj_bbox():
    s = load_scene(shared("cornell-box-mcguire/CornellBox-Original.obj"))
    n = load_scene(shared("cornell-box-mcguire/CornellBox-Original-normalized.obj"))
    assert s.bbox[1][0] == pytest.approx(1.0) and s.triangle_count == 36
    assert np.allclose(s.bbox[0], n.bbox[0]) and np.allclose(s.bbox[1], n.bbox[1])
    assert np.allclose(np.sort(s.tri_emission, axis=0), np.sort(n.tri_emission, axis=0))


def test_ply_in_xml_and_bare_ply(tmp_path):
    shutil.copy(os.path.join(DATA, "meshes", "tri.ply"), tmp_path / "tri.ply")
    s = load_scene(write_xml(tmp_path, '<shape type="ply"><string name="filename" value="tri.ply"/><emitter type="area"><rgb name="radiance" value="2"/></emitter></shape>', light=False))
    assert s.triangle_count == 1 and np.allclose(s.tri_emission, 2)
    with pytest.raises(SceneError, match="tri.ply: no light"):
        load_scene(str(tmp_path / "tri.ply"))


def test_bare_mesh_vertex_colours(tmp_path):
    (tmp_path / "c.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nelement face 2\n"
        "property list uchar int vertex_indices\nend_header\n"
        "0 0 0 255 0 0\n1 0 0 255 0 0\n0 1 0 255 0 0\n0 0 1 0 0 255\n1 0 1 0 0 255\n0 1 1 0 0 255\n3 0 1 2\n3 3 4 5\n"
    )
    import trimesh

    loaded = trimesh.load(str(tmp_path / "c.ply"), process=False)
    parts = meshfiles._trimesh_parts(loaded, "c.ply")
    assert parts[0].colors is not None and np.allclose(parts[0].colors[0], [1, 0, 0])


def test_glb_emissive_material(tmp_path):
    import trimesh

    mesh = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]], process=False)
    mat = trimesh.visual.material.PBRMaterial(baseColorFactor=[0.2, 0.4, 0.6, 1.0], emissiveFactor=[1.0, 0.5, 0.25])
    mesh.visual = trimesh.visual.TextureVisuals(material=mat)
    p = tmp_path / "m.glb"
    mesh.export(str(p))
    s = load_scene(str(p))
    assert s.triangle_count == 1
    assert np.allclose(s.tri_emission[0], [1.0, 0.5, 0.25])
    assert np.allclose(s.materials[0].reflectance, [0.2, 0.4, 0.6], atol=2e-3)


def _serialized_bytes(shapes):
    """A Mitsuba .serialized file (format v4) holding (positions, faces) pairs."""
    blob = b""
    offsets = []
    for pos, faces in shapes:
        pos = np.asarray(pos, np.float32)
        faces = np.asarray(faces, np.uint32)
        payload = struct.pack("<I", 0x1000) + b"shape\0" + struct.pack("<QQ", len(pos), len(faces))
        payload += pos.tobytes() + faces.tobytes()
        offsets.append(len(blob))
        blob += struct.pack("<HH", 0x041C, 4) + zlib.compress(payload)
    blob += struct.pack(f"<{len(offsets)}Q", *offsets) + struct.pack("<I", len(offsets))
    return blob


def test_serialized_shapes(tmp_path):
    a = ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    b = ([[0, 0, 2], [2, 0, 2], [2, 2, 2], [0, 2, 2]], [[0, 1, 2], [0, 2, 3]])
    (tmp_path / "m.serialized").write_bytes(_serialized_bytes([a, b]))
    body = """<shape type="serialized"><string name="filename" value="m.serialized"/><integer name="shape_index" value="1"/></shape>"""
    s = load_scene(write_xml(tmp_path, body))
    assert s.triangle_count == 2 + 2
    assert np.allclose(s.positions[:6].reshape(-1, 3).max(axis=0), [2, 2, 2])
    with pytest.raises(SceneError, match="shape_index 5 out of range"):
        load_scene(write_xml(tmp_path, body.replace('"1"', '"5"'), "bad.xml"))


# ---------------------------------------------------------------------------------------
# real scenes


def test_bitterli_cornell_box():
    s = load_scene(shared("cornell-box/scene.xml"))
    assert s.triangle_count == 36
    em = s.emissive_mask
    assert em.sum() == 2
    assert np.allclose(s.tri_emission[em], [17, 12, 4])
    a, c = tri_areas(s, em)
    assert a.sum() == pytest.approx(0.47 * 0.38, rel=1e-4)
    assert np.all(c[:, 1] < 0)  # light faces down
    assert np.allclose(s.camera.origin, [0, 1, 6.8])
    assert s.camera.fov_x == pytest.approx(19.5) and (s.camera.width, s.camera.height) == (1024, 1024)
    lo, hi = s.bbox
    assert np.allclose(lo, [-1, 0, -1], atol=1e-5) and np.allclose(hi, [1, 2, 1], atol=1e-5)
    left = [m for m in s.materials if m.name == "LeftWallBSDF"][0]
    assert np.allclose(left.reflectance, [0.63, 0.065, 0.05]) and left.twosided
    assert any("'aov'" in w for w in s.warnings)


def test_bundled_cornell_box():
    s = load_scene(BUNDLED)
    assert s.triangle_count == 36 and s.max_depth == 6 and not s.warnings
    assert s.params["vpls"] == "1024" and s.params["cache_points"] == "256"
    assert (s.camera.width, s.camera.height) == (256, 256)
    assert load_scene(BUNDLED, max_depth=2, resx=64).max_depth == 2


def test_cbox_mitsuba_spectral():
    s = load_scene(shared("cbox-mitsuba/cbox.xml"))
    assert s.triangle_count == 38
    em = s.emissive_mask
    expect = spectrum_list_to_srgb([400, 500, 600, 700], [0, 8, 15.6, 18.4], emitter=True)
    assert np.allclose(s.tri_emission[em], expect, rtol=1e-5)
    assert expect[0] > expect[1] > expect[2] > 0
    names = {m.name: m.reflectance for m in s.materials}
    assert set(names) == {"light", "white", "red", "green", "box"}
    assert names["red"][0] > 0.4 and names["red"][1] < 0.1
    assert names["green"][1] > 0.3 and names["green"][0] < 0.15
    assert np.all(np.abs(names["white"] - 0.74) < 0.03)
    assert np.allclose(s.camera.origin, [278, 273, -800]) and s.camera.fov_x == pytest.approx(39.3077)
    assert (s.camera.near, s.camera.far) == (10, 2800)


def test_veach_and_staircase_load():
    v = load_scene(shared("veach-mis/scene.xml"))
    assert v.max_depth == 10 and v.emissive_mask.sum() == 5 * shapes.sphere().face_count
    st = load_scene(shared("staircase2/scene.xml"))
    assert st.triangle_count > 30000 and any(m.texture is not None for m in st.materials)
    assert any("'dielectric' is approximated" in w for w in st.warnings)
    # FloorTiles' roughplastic alpha 0.01 is simulated as plastic (a mirror coat the camera chain follows)
    assert {m.kind for m in st.materials} == {"diffuse", "roughplastic", "roughconductor", "plastic"}
    tiles = next(m for m in st.materials if m.name == "FloorTiles")
    assert tiles.kind == "plastic" and tiles.delta_bsdf.kind == "coat" and tiles.texture is not None
    assert any(m.glossy for m in st.materials) and any(m.glossy for m in v.materials)


# ---------------------------------------------------------------------------------------
# errors


def test_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match="nothere.xml.*not found"):
        load_scene(str(tmp_path / "nothere.xml"))
    with pytest.raises(SceneError, match="unsupported scene file type"):
        load_scene(str(tmp_path / "x.fbx"))


def test_malformed_xml_reports_line(tmp_path):
    p = tmp_path / "broken.xml"
    p.write_text('<scene version="3.0.0">\n  <shape type="cube">\n  </shap>\n</scene>\n')
    with pytest.raises(SceneError, match=r"broken\.xml: malformed XML at line 3"):
        load_scene(str(p))


def test_missing_mesh_file(tmp_path):
    p = write_xml(tmp_path, '<shape type="obj" id="Floor"><string name="filename" value="meshes/floor.obj"/></shape>')
    with pytest.raises(SceneError, match=r"scene\.xml: <shape type=\"obj\" id=\"Floor\">.*mesh file 'meshes/floor.obj' not found"):
        load_scene(p)


def test_nan_vertex(tmp_path):
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")
    p = write_xml(tmp_path, '<shape type="obj" id="Bad"><string name="filename" value="nan.obj"/></shape>')
    with pytest.raises(SceneError, match=r"id=\"Bad\".*nan\.obj.*NaN"):
        load_scene(p)


def test_zero_area_light(tmp_path):
    body = """<shape type="rectangle" id="Flat"><transform name="to_world"><scale x="0"/></transform>
      <emitter type="area"><rgb name="radiance" value="1"/></emitter></shape>"""
    with pytest.raises(SceneError, match=r"id=\"Flat\".*zero total area"):
        load_scene(write_xml(tmp_path, body))


def test_no_light(tmp_path):
    with pytest.raises(SceneError, match=r"scene\.xml: no light"):
        load_scene(write_xml(tmp_path, '<shape type="cube"/>', light=False))


def test_bad_number_and_boolean(tmp_path):
    p = write_xml(tmp_path, '<shape type="sphere" id="S"><float name="radius" value="abc"/></shape>')
    with pytest.raises(SceneError, match=r"scene\.xml: <float name=\"radius\"> \(line \d+\): value 'abc' is not a number"):
        load_scene(p)
    p = write_xml(tmp_path, '<shape type="cube"><boolean name="flip_normals" value="maybe"/></shape>', "b.xml")
    with pytest.raises(SceneError, match="not a boolean"):
        load_scene(p)
    p = write_xml(tmp_path, '<shape type="cube"><transform name="to_world"><translate x="1,5"/></transform></shape>', "c.xml")
    with pytest.raises(SceneError, match=r"<translate x=|translate"):
        load_scene(p)


def test_negative_or_nan_radiance(tmp_path):
    body = '<shape type="cube" id="C"><emitter type="area"><rgb name="radiance" value="1 -1 1"/></emitter></shape>'
    with pytest.raises(SceneError, match="radiance"):
        load_scene(write_xml(tmp_path, body))
    body = '<shape type="cube" id="C"><bsdf type="diffuse"><rgb name="reflectance" value="nan"/></bsdf></shape>'
    with pytest.raises(SceneError, match="NaN"):
        load_scene(write_xml(tmp_path, body, "b.xml"))


def test_unknown_ref_and_unknown_elements(tmp_path):
    with pytest.raises(SceneError, match="unknown id 'nobsdf'"):
        load_scene(write_xml(tmp_path, '<shape type="cube"><ref id="nobsdf"/></shape>'))
    body = """<shape type="cylinder" id="Cyl"/><emitter type="sunsky"/><shape type="instance"/>
      <include filename="other.xml"/><shape type="cube"/>"""
    s = load_scene(write_xml(tmp_path, body, "w.xml"))
    text = "\n".join(s.warnings)
    assert "cylinder" in text and "sunsky" in text and "not simulated yet, ignored" in text
    assert "instance" in text and "include" in text
    assert s.triangle_count == 12 + 2


def test_integrator_rules(tmp_path):
    aov = """<integrator type="aov"><string name="aovs" value="albedo:albedo"/>
      <integrator type="path"><integer name="max_depth" value="7"/></integrator></integrator><shape type="cube"/>"""
    s = load_scene(write_xml(tmp_path, aov))
    assert s.max_depth == 7
    assert any("integrator 'aov' is not simulated; rendering global illumination with max_depth=7" in w for w in s.warnings)
    s = load_scene(write_xml(tmp_path, '<shape type="cube"/>', "n.xml"))
    assert s.max_depth == -1


def test_degenerate_triangles_counted(tmp_path):
    (tmp_path / "d.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n")
    s = load_scene(write_xml(tmp_path, '<shape type="obj"><string name="filename" value="d.obj"/></shape>'))
    assert any("1 degenerate" in w for w in s.warnings)


# ---------------------------------------------------------------------------------------
# spot, directional, constant and envmap emitters


def _write_exr(path, img):
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(img.shape[1], img.shape[0], 3, oiio.FLOAT))
    out.write_image(np.ascontiguousarray(img, np.float32))
    out.close()


def test_spot_emitter(tmp_path):
    body = """<shape type="rectangle"/>
      <emitter type="spot"><rgb name="intensity" value="1, 2, 3"/><float name="cutoff_angle" value="30"/>
        <transform name="to_world"><lookat origin="0, 0, 2" target="0, 1, 0" up="0, 1, 0"/></transform></emitter>
      <emitter type="spot"><point name="position" x="1" y="0" z="0"/><point name="target" x="1" y="0" z="-1"/></emitter>"""
    s = load_scene(write_xml(tmp_path, body, light=False))
    a, b = s.spot_lights
    assert np.allclose(a.position, [0, 0, 2]) and np.allclose(a.axis, np.array([0, 1, -2]) / np.sqrt(5))
    assert np.allclose(a.intensity, [1, 2, 3])
    assert a.cutoff == pytest.approx(math.radians(30)) and a.beam == pytest.approx(math.radians(22.5))
    # Mitsuba's defaults: cutoff 20 degrees, beam 3/4 of it, intensity 1
    assert b.cutoff == pytest.approx(math.radians(20)) and b.beam == pytest.approx(math.radians(15))
    assert np.allclose(b.axis, [0, 0, -1]) and np.allclose(b.position, [1, 0, 0]) and np.allclose(b.intensity, 1)
    assert not any("spot" in w for w in s.warnings)
    wide = '<shape type="rectangle"/><emitter type="spot"><float name="beamWidth" value="40"/></emitter>'
    s = load_scene(write_xml(tmp_path, wide, "w.xml", light=False))
    assert s.spot_lights[0].beam == s.spot_lights[0].cutoff and any("beam_width" in w for w in s.warnings)
    with pytest.raises(SceneError, match="cutoff_angle -1"):
        load_scene(write_xml(tmp_path, '<emitter type="spot"><float name="cutoff_angle" value="-1"/></emitter>'
                             '<shape type="rectangle"/>', "c.xml"))


def test_directional_emitter(tmp_path):
    body = """<shape type="rectangle"/>
      <emitter type="directional"><vector name="direction" x="1" y="0" z="-1"/><rgb name="irradiance" value="2"/></emitter>
      <emitter type="directional"><transform name="to_world"><rotate x="1" angle="90"/></transform></emitter>"""
    s = load_scene(write_xml(tmp_path, body, light=False))
    a, b = s.directional_lights
    assert np.allclose(a.direction, np.array([1, 0, -1]) / np.sqrt(2)) and np.allclose(a.irradiance, 2)
    assert np.allclose(b.direction, [0, -1, 0], atol=1e-12) and np.allclose(b.irradiance, 1)
    with pytest.raises(SceneError, match="direction is zero"):
        load_scene(write_xml(tmp_path, '<shape type="rectangle"/><emitter type="directional">'
                             '<vector name="direction" value="0"/></emitter>', "z.xml"))


def test_constant_and_envmap_emitters(tmp_path):
    s = load_scene(write_xml(tmp_path, '<shape type="rectangle"/><emitter type="constant">'
                             '<rgb name="radiance" value="0.5, 1, 2"/></emitter>', light=False))
    assert s.environment.constant and np.allclose(s.environment.radiance, [0.5, 1, 2])
    img = np.random.default_rng(0).random((4, 8, 3)).astype(np.float32)
    img[0] = (5, 6, 7)  # the map's +y row
    _write_exr(tmp_path / "sky.exr", img)
    body = """<shape type="rectangle"/><emitter type="envmap"><string name="filename" value="sky.exr"/>
      <float name="scale" value="3"/><transform name="to_world"><rotate x="1" angle="-90"/></transform></emitter>"""
    s = load_scene(write_xml(tmp_path, body, "e.xml", light=False))
    env = s.environment
    assert not env.constant and env.filename.endswith("sky.exr")
    np.testing.assert_allclose(env.image, 3 * img, rtol=1e-6)
    # the map's +y (row 0, the top) is world -z after rotating -90 degrees about x
    assert np.allclose(env.eval([[0, 0, -1]]), [15, 18, 21], rtol=1e-5)
    assert not np.allclose(env.eval([[0, 0, 1]]), [15, 18, 21], rtol=0.1)
    assert "environment=True" in repr(s)


def test_envmap_errors_name_the_problem(tmp_path):
    with pytest.raises(SceneError, match="envmap file 'nosuch.exr' not found"):
        load_scene(write_xml(tmp_path, '<shape type="rectangle"/><emitter type="envmap">'
                             '<string name="filename" value="nosuch.exr"/></emitter>'))
    with pytest.raises(SceneError, match="envmap without a 'filename'"):
        load_scene(write_xml(tmp_path, '<shape type="rectangle"/><emitter type="envmap"/>', "n.xml"))
    with pytest.raises(SceneError, match="a second environment emitter"):
        load_scene(write_xml(tmp_path, '<shape type="rectangle"/><emitter type="constant"/>'
                             '<emitter type="constant"/>', "t.xml"))
    with pytest.raises(SceneError, match="radiance .* must be finite and non-negative"):
        load_scene(write_xml(tmp_path, '<shape type="rectangle"/><emitter type="constant">'
                             '<rgb name="radiance" value="-1"/></emitter>', "m.xml"))


def test_lights_at_infinity_alone_light_a_scene(tmp_path):
    s = load_scene(write_xml(tmp_path, '<shape type="rectangle"/><emitter type="constant"/>', light=False))
    assert s.environment is not None and not s.emissive_mask.any()
    with pytest.raises(SceneError, match="no light"):
        load_scene(write_xml(tmp_path, '<shape type="rectangle"/>', "n.xml", light=False))


def test_bbox_is_the_float64_box_of_geometry_and_lights_once():
    """Scene.bbox (computed once per scene, per coordinate on the stored float32 positions)
    equals the float64 box of the widened positions and the point and spot lights."""
    from aic_cl.scene import PointLight, SpotLight

    from _scenes import closed_box
    rng = np.random.default_rng(2)
    base = closed_box()
    pos = (rng.standard_normal(base.positions.shape) * 1e3).astype(np.float32)
    s = base.replace(positions=pos, point_lights=(PointLight((5e3, 0, 0), (1, 1, 1)),),
                     spot_lights=(SpotLight((0, -7e3, 1), (0, 0, -1), (1, 1, 1), 0.5, 0.2),))
    p = np.concatenate([pos.astype(np.float64), [[5e3, 0, 0], [0, -7e3, 1]]])
    lo, hi = s.bbox
    assert np.array_equal(lo, p.min(axis=0)) and np.array_equal(hi, p.max(axis=0))
    assert lo.dtype == np.float64 and s.bbox is s.bbox  # one computation per scene
    assert s.extent == pytest.approx(float(np.linalg.norm(p.max(axis=0) - p.min(axis=0))))
    moved = s.replace(point_lights=())
    assert moved.bbox[1][0] == pos[:, 0].max()  # a replaced scene has its own box
