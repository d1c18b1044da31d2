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
