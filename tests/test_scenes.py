"""The bundled scenes (scenes/*/scene.xml): they load as documented and render, and
textures land on the right triangles the right way up."""

from __future__ import annotations

import os
import re
import struct
import zlib

import numpy as np
import pytest

import aic_cl

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scenes")

# name: (triangles as loaded, of which light triangles, $vpls, $cache_points, expected warnings)
# Paper (Yoshida et al., Table 1): Sibenik 75,284 / 7,785 / 2,950, Sponza 66,450 / 6,479 / 1,728,
# Conference 331,179 / 5,133 / 2,478.  The two meshes the paper names by count keep their
# zero-area triangles (part of the paper's count); the loader reports them, and nothing else.
SCENES = {
    "cornell-box": (36, 2, 1024, 256, None),
    "two-rooms": (38, 2, 2048, 600, None),
    "sibenik": (75284 + 70, 70, 7785, 2950, 9),
    "sponza": (66445 + 2, 2, 6479, 1728, None),
    "conference": (331179 + 16, 16, 5133, 2478, 53627),
}


@pytest.fixture(scope="module", params=sorted(SCENES))
def bundled(request):
    name = request.param
    return name, aic_cl.load_scene(os.path.join(ROOT, name, "scene.xml"))


def test_loads_without_warnings(bundled):
    name, scene = bundled
    degenerate = SCENES[name][4]
    if degenerate is None:
        assert scene.warnings == ()
    else:
        # the only message: the source mesh's zero-area triangles, kept
        assert len(scene.warnings) == 1, scene.warnings
        m = re.fullmatch(r"scene\.xml: (\d+) degenerate \(zero-area\) triangle\(s\) out of (\d+); kept",
                         scene.warnings[0])
        assert m and int(m.group(1)) == degenerate and int(m.group(2)) == scene.triangle_count


def test_triangle_counts(bundled):
    name, scene = bundled
    total, lights, _, _, _ = SCENES[name]
    assert scene.triangle_count == total
    assert int(scene.emissive_mask.sum()) == lights
    if name in ("sibenik", "conference"):
        # the paper's mesh, exactly: everything but the added lights
        assert total - lights == {"sibenik": 75284, "conference": 331179}[name]


def test_paper_parameters(bundled):
    name, scene = bundled
    _, _, vpls, cache_points, _ = SCENES[name]
    assert int(scene.params["vpls"]) == vpls
    assert int(scene.params["cache_points"]) == cache_points
    if name in ("sibenik", "sponza", "conference"):
        assert (scene.camera.width, scene.camera.height) == (1024, 768)
        assert int(scene.params["resx"]) == 1024 and int(scene.params["resy"]) == 768
        assert scene.max_depth == -1


@pytest.mark.parametrize("method", ["reference", "ic"])
def test_small_render(bundled, method):
    name, scene = bundled
    kw = dict(width=64, height=48, vpls=300, quiet=True)
    if method == "ic":
        kw.update(cache_points=50, spp=4)
    img = aic_cl.render(scene, method=method, **kw).image
    assert img.shape == (48, 64, 3)
    assert np.all(np.isfinite(img))
    assert img.min() >= 0
    assert img.mean() > 1e-3


# ---------------------------------------------------------------------------------------
# textures: which texel lands where

# a 2 x 2 picture, row 0 at the top: red, green / blue, yellow
TEXELS = np.array([[[0.8, 0.05, 0.05], [0.05, 0.8, 0.05]],
                   [[0.05, 0.05, 0.8], [0.8, 0.8, 0.05]]], np.float32)

QUAD_OBJ = """v -1 -1 0
v 1 -1 0
v 1 1 0
v -1 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 1
f 1/1/1 2/2/1 3/3/1
f 1/1/1 3/3/1 4/4/1
"""


def _write_serialized(path, pos, uv, faces):
    """One shape in Mitsuba's serialized format (v4, single precision, with uvs)."""
    pos, uv, faces = np.asarray(pos, "<f4"), np.asarray(uv, "<f4"), np.asarray(faces, "<u4")
    body = struct.pack("<I", 0x0002 | 0x1000) + b"quad\0" + struct.pack("<QQ", len(pos), len(faces))
    body += pos.tobytes() + uv.tobytes() + faces.tobytes()
    with open(path, "wb") as fh:
        fh.write(struct.pack("<HH", 0x041C, 4) + zlib.compress(body) + struct.pack("<QI", 0, 1))


def _quadrants(img, half):
    """Mean colour of the (2 half) x (2 half) pixels at the centre of each image quadrant."""
    h, w = img.shape[:2]
    out = {}
    for name, (r, c) in {"top-left": (0, 0), "top-right": (0, 1), "bottom-left": (1, 0),
                         "bottom-right": (1, 1)}.items():
        cy, cx = (2 * r + 1) * h // 4, (2 * c + 1) * w // 4
        out[name] = img[cy - half:cy + half, cx - half:cx + half].reshape(-1, 3).mean(axis=0)
    return out


# Where each texel appears on the screen, for the camera looking at the quad's front with
# the quad's local +y up.  OBJ: vt (0, 0) at the corner (-1, -1), and (Mitsuba's
# flip_tex_coords, on by default) vt (0, 0) is the bottom-left of the picture: the picture
# shows upright.  Rectangle and serialized: Mitsuba's uv (0, 0) at the corner (-1, -1) is
# the top-left of the picture (Mitsuba's bitmap lookup does not flip v), so the picture
# shows upside down.  Mitsuba 3.9.1 (scalar_rgb) renders all three exactly so.
UPRIGHT = {"top-left": (0, 0), "top-right": (0, 1), "bottom-left": (1, 0), "bottom-right": (1, 1)}
FLIPPED = {"top-left": (1, 0), "top-right": (1, 1), "bottom-left": (0, 0), "bottom-right": (0, 1)}


@pytest.mark.parametrize("shape,expected", [("obj", UPRIGHT), ("rectangle", FLIPPED), ("serialized", FLIPPED)])
@pytest.mark.parametrize("filt", ["nearest", "bilinear"])
def test_textured_quad_orientation(tmp_path, shape, expected, filt):
    aic_cl.write_image(str(tmp_path / "tex.png"), TEXELS)
    if shape == "obj":
        (tmp_path / "quad.obj").write_text(QUAD_OBJ)
        src = '<string name="filename" value="quad.obj"/>'
    elif shape == "serialized":
        _write_serialized(tmp_path / "quad.serialized", [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]],
                          [[0, 0], [1, 0], [1, 1], [0, 1]], [[0, 1, 2], [0, 2, 3]])
        src = '<string name="filename" value="quad.serialized"/>'
    else:
        src = ""
    (tmp_path / "scene.xml").write_text(f"""<scene version="3.0.0">
    <integrator type="path"><integer name="max_depth" value="2"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="0, 0, 3" target="0, 0, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="40"/><integer name="height" value="40"/></film>
    </sensor>
    <shape type="{shape}">
        {src}
        <bsdf type="diffuse">
            <texture type="bitmap" name="reflectance">
                <string name="filename" value="tex.png"/>
                <string name="filter_type" value="{filt}"/>
            </texture>
        </bsdf>
    </shape>
    <emitter type="point"><point name="position" x="0" y="0" z="2"/><rgb name="intensity" value="5"/></emitter>
</scene>
""")
    scene = aic_cl.load_scene(str(tmp_path / "scene.xml"))
    assert scene.warnings == ()
    img = aic_cl.render(scene, method="reference", vpls=16, quiet=True).image
    # the quad covers the film's middle; the quadrants of the quad are the film's quadrants.
    # nearest: (almost) the whole quadrant; bilinear: around the texel's centre only (the
    # 2 x 2 picture repeats, so bilinear blends every texel with its neighbours elsewhere)
    got = _quadrants(img, 6 if filt == "nearest" else 2)
    for where, (r, c) in expected.items():
        texel = TEXELS[r, c].astype(np.float64)
        colour = got[where]
        assert colour.max() > 0, where
        # the same colour up to brightness (shading scales all channels alike)
        tol = 0.02 if filt == "nearest" else 0.15
        np.testing.assert_allclose(colour / colour.max(), texel / texel.max(), atol=tol,
                                   err_msg=f"{shape}, {filt}: the {where} quadrant has the wrong texel")
