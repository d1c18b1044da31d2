"""Image output: EXR round trip, sRGB preview, all-or-nothing writes."""

import json
import os

import numpy as np
import pytest

from aic_cl import film
from aic_cl.errors import AicError


def test_exr_round_trip_is_exact(tmp_path):
    img = np.random.default_rng(0).random((7, 5, 3)).astype(np.float32) * 100
    film.write_image(str(tmp_path / "a.exr"), img)
    back = film.read_image(str(tmp_path / "a.exr"))
    assert back.shape == (7, 5, 3) and np.array_equal(back, img)


def test_srgb_encode_known_values():
    np.testing.assert_allclose(film.srgb_encode(np.array([0.0, 0.0031308, 0.5, 1.0, 2.0, np.nan])),
                               [0.0, 0.04045, 0.735356983, 1.0, 1.0, 0.0], atol=1e-6)


def test_png_preview_decodes_back(tmp_path):
    img = np.full((4, 4, 3), 0.2, np.float32)
    film.write_image(str(tmp_path / "a.png"), img)
    back = film.read_image(str(tmp_path / "a.png"))
    np.testing.assert_allclose(back, 0.2, atol=0.003)  # 8-bit quantisation in sRGB


def test_write_outputs_writes_three_files_and_no_temporaries(tmp_path):
    out = str(tmp_path / "r.exr")
    paths = film.write_outputs(out, np.ones((2, 3, 3), np.float32), {"method": "reference"})
    assert sorted(os.listdir(tmp_path)) == ["r.exr", "r.json", "r.png"]
    with open(paths["json"]) as fh:
        assert json.load(fh)["method"] == "reference"


def test_failed_write_leaves_nothing(tmp_path):
    out = str(tmp_path / "r.exr")
    with pytest.raises(TypeError):
        film.write_outputs(out, np.ones((2, 3, 3), np.float32), {"bad": object()})  # JSON fails last
    assert os.listdir(tmp_path) == []


def test_output_name_must_be_exr():
    with pytest.raises(AicError, match="must end in .exr"):
        film.output_paths("out.png")


def test_outputs_get_the_usual_file_mode(tmp_path):
    out = str(tmp_path / "r.exr")
    paths = film.write_outputs(out, np.ones((2, 3, 3), np.float32), {})
    film.write_image(str(tmp_path / "a.png"), np.ones((2, 2, 3), np.float32))
    mask = os.umask(0)
    os.umask(mask)
    for p in [*paths.values(), str(tmp_path / "a.png")]:
        assert os.stat(p).st_mode & 0o777 == 0o666 & ~mask


def test_an_image_that_cannot_be_read_is_one_clear_error(tmp_path):
    with pytest.raises(AicError, match=r"nope\.png: cannot read image \(no such file\)$"):
        film.read_image(str(tmp_path / "nope.png"))
    with pytest.raises(AicError, match=r"cannot read image \(not a file\)$"):
        film.read_image(str(tmp_path))
    (tmp_path / "bad.png").write_bytes(b"not a png at all")
    with pytest.raises(AicError, match="bad.png: cannot read image"):
        film.read_image(str(tmp_path / "bad.png"))


# {{{ pixel filters and the film

def test_pixel_filters_are_mitsubas():
    """Mitsuba 3's definitions (src/rfilters): box 1 on |x| < 1/2; tent 1 - |x| / r (r = 1);
    gaussian exp(-x^2 / (2 s^2)) minus its value at 4 s (s = 0.5), zero beyond."""
    x = np.linspace(-3, 3, 601)
    box, tent, gauss = film.PixelFilter("box"), film.PixelFilter("tent"), film.PixelFilter("gaussian")
    assert (box.radius, tent.radius, gauss.radius) == (0.5, 1.0, 2.0)
    np.testing.assert_array_equal(box.eval(x), (np.abs(x) < 0.5).astype(float))
    np.testing.assert_allclose(tent.eval(x), np.maximum(0, 1 - np.abs(x)), atol=1e-15)
    g = np.exp(-2 * x * x) - np.exp(-8.0)
    np.testing.assert_allclose(gauss.eval(x), np.maximum(g, 0), atol=1e-15)
    assert gauss.eval(np.array([2.0, 2.5]))[0] == 0 and gauss.eval(np.array([2.5]))[0] == 0
    assert film.PixelFilter("tent", 2.0).radius == 2.0 and film.PixelFilter("gaussian", 0.25).radius == 1.0
    with pytest.raises(ValueError):
        film.PixelFilter("lanczos")


def test_pixel_filters_match_mitsuba_itself():
    """The same values from Mitsuba's own plugins, where Mitsuba is installed (to 5e-4: its
    gaussian evaluates exp with a fast approximation; measured difference 4.2e-4 at most)."""
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    x = np.linspace(-2.2, 2.2, 89) + 0.013  # off the box edge, where float32 rounding decides
    for name in ("box", "tent", "gaussian"):
        rf = mi.load_dict({"type": name})
        ours = film.PixelFilter(name)
        assert rf.radius() == pytest.approx(ours.radius)
        theirs = np.array([rf.eval(float(v)) for v in x])
        np.testing.assert_allclose(ours.eval(x), theirs, atol=5e-4)


@pytest.mark.parametrize("name", ["box", "tent", "gaussian"])
def test_film_is_normalised_by_the_summed_weights(name):
    """A constant signal splatted at random positions gives that constant in every pixel the
    filter reached (the weights divide out), also at the borders; a box-filtered film of
    samples at pixel centres is the average of each pixel's samples."""
    rng = np.random.default_rng(0)
    f = film.Film(7, 5, film.PixelFilter(name))
    pos = rng.random((4000, 2)) * [7, 5]
    f.splat(pos, np.tile([0.25, 1.0, 3.0], (4000, 1)))
    np.testing.assert_allclose(f.image(), np.broadcast_to([0.25, 1.0, 3.0], (5, 7, 3)), rtol=1e-6)
    b = film.Film(3, 2, film.PixelFilter("box"))
    centres = np.array([[0.5, 0.5], [1.5, 0.5], [0.5, 0.5], [2.5, 1.5]])
    b.splat(centres, np.array([[1, 1, 1], [2, 2, 2], [3, 3, 3], [4, 4, 4]], float))
    img = b.image()[..., 0]
    np.testing.assert_allclose(img, [[2, 2, 0], [0, 0, 4]])


def test_film_splats_a_sample_into_every_pixel_its_filter_covers():
    f = film.Film(6, 6, film.PixelFilter("gaussian"))
    f.splat(np.array([[3.0, 3.0]]), np.ones((1, 3)))  # on the corner of four pixels
    reached = f.weight.reshape(6, 6) > 0
    # centres within 2 pixels per axis: x_c in {1.5, 2.5, 3.5, 4.5}
    assert reached[1:5, 1:5].all() and reached.sum() == 16
    w = f.weight.reshape(6, 6)
    g = film.PixelFilter("gaussian").eval
    assert w[2, 2] == pytest.approx(g(0.5) ** 2) and w[1, 2] == pytest.approx(g(1.5) * g(0.5))

# }}}
