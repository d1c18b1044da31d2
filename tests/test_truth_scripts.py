"""scripts/groundtruth.py (a Mitsuba truth of a scene) and scripts/truth_error.py (errors against it)."""

import importlib.util
import json
import os

import numpy as np
import pytest

import aic_cl

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _script(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(HERE, "scripts", f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_truth_error_per_pixel_and_in_blocks():
    te = _script("truth_error")
    truth = np.ones((32, 32, 3))
    img = truth.copy()
    img[::2, ::2] += 0.4  # a fine pattern: a quarter of the pixels, 0.1 on average in every block
    e = te.errors(img, truth, block=16)
    assert e["rmse"] == pytest.approx(0.2) and e["block_rmse"] == pytest.approx(0.1)
    assert e["mean_ratio"] == pytest.approx(1.1)
    assert te.box_ratio(img, truth, (0, 2, 0, 2)) == pytest.approx(1.1)
    assert te.box_ratio(img, truth, (1, 2, 0, 32)) == pytest.approx(1.0)
    assert te._box("pillar=3:9,0:12") == ("pillar", (3, 9, 0, 12))


def test_groundtruth_renders_the_scene_with_mitsuba(tmp_path, capsys):
    pytest.importorskip("mitsuba")
    gt = _script("groundtruth")
    out = str(tmp_path / "truth.exr")
    assert gt.main([aic_cl.bundled_scene(), "-o", out, "--width", "8", "--height", "8", "--max-depth", "2",
                    "--spp", "32", "--chunk", "16"]) == 0
    img = aic_cl.read_image(out)
    with open(str(tmp_path / "truth.json")) as fh:
        info = json.load(fh)
    assert img.shape[:2] == (8, 8) and info["spp"] == 32 and info["rounds"] == 2 and img.mean() > 0
    assert gt.main([aic_cl.bundled_scene(), "-o", str(tmp_path / "x.png")]) == 2
