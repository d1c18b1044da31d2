"""aic_cl.groundtruth without Mitsuba: scene editing and staging, the block statistics, and
the windows of ``compare`` on synthetic renders of known noise (fixed seeds)."""

from __future__ import annotations

import gzip
import os

import numpy as np
import pytest

from aic_cl import groundtruth as gt

OLD = """<scene version="0.5.0">
  <integrator type="path"><integer name="maxDepth" value="65"/></integrator>
  <sensor type="perspective">
    <sampler type="independent"><integer name="sampleCount" value="256"/></sampler>
    <film type="hdrfilm"><integer name="width" value="1280"/><integer name="height" value="720"/>
      <boolean name="high_quality_edges" value="true"/>
      <rfilter name="rfilter" type="tent"/></film>
  </sensor>
  <shape type="obj"><string name="filename" value="models/a.obj"/></shape>
</scene>
"""


def test_edit_xml_replaces_film_depth_and_filter():
    out = gt.edit_xml(OLD, width=160, height=90, max_depth=3, spp=16)
    assert '<integer name="maxDepth" value="3"/>' in out
    assert '<integer name="width" value="160"/>' in out and '<integer name="height" value="90"/>' in out
    assert '<integer name="sampleCount" value="16"/>' in out
    assert '<rfilter type="box"/>' in out and "tent" not in out and "high_quality_edges" not in out
    # an integrator without max_depth gets one; a film without a filter gets a box
    bare = '<scene version="3.0.0"><integrator type="path"/><sensor><film type="hdrfilm"></film></sensor></scene>'
    out = gt.edit_xml(bare, max_depth=2)
    assert '<integrator type="path"><integer name="max_depth" value="2"/></integrator>' in out
    assert '<film type="hdrfilm"><rfilter type="box"/>' in out
    with pytest.raises(ValueError, match="no <integrator>"):
        gt.edit_xml("<scene/>", max_depth=2)


def test_stage_scene_decompresses_models_and_links_the_rest(tmp_path):
    src = tmp_path / "src"
    (src / "models").mkdir(parents=True)
    (src / "textures").mkdir()
    (src / "textures" / "t.png").write_bytes(b"png")
    with gzip.open(src / "models" / "a.obj.gz", "wb") as f:
        f.write(b"v 0 0 0\n")
    (src / "scene.xml").write_text(OLD, encoding="utf-8")
    out = gt.stage_scene(str(src / "scene.xml"), str(tmp_path / "stage"), "md2.xml", max_depth=2)
    stage = tmp_path / "stage"
    assert (stage / "models" / "a.obj").read_bytes() == b"v 0 0 0\n"
    assert os.path.islink(stage / "textures") and (stage / "textures" / "t.png").read_bytes() == b"png"
    assert 'value="2"' in (stage / os.path.basename(out)).read_text(encoding="utf-8")
    # a second depth reuses the staged folder
    gt.stage_scene(str(src / "scene.xml"), str(stage), "md3.xml", max_depth=3)
    assert sorted(p.name for p in stage.iterdir()) == ["md2.xml", "md3.xml", "models", "textures"]


def test_block_sums_and_table_row():
    img = np.ones((10, 12, 3))
    keep = np.ones((10, 12), bool)
    keep[0, 0] = False
    s, cnt = gt.block_sums(img, keep, 8)
    assert s.shape == (2, 2) and cnt[0, 0] == 63 and cnt[1, 1] == 2 * 4
    np.testing.assert_allclose(s, cnt * float(gt.LUMINANCE.sum()))
    row = gt.table_row(2 * img, img, keep, 8)
    np.testing.assert_allclose(row["mean_ratio"], 2.0)
    np.testing.assert_allclose(row["block_pct"], 2.0)
    assert row["kept"] == 119 and row["blocks"] == 2  # blocks at least half kept: 8 x 8 and 8 x 4


def test_sd_upper_covers_the_true_sd_90_percent_of_the_time():
    rng = np.random.default_rng(11)
    x = rng.normal(size=(20000, 6))
    cover = (gt.sd_upper(x.std(axis=1, ddof=1), 6) >= 1.0).mean()
    assert abs(cover - 0.90) < 0.01, cover


def _synthetic(rng, seeds=6, scale=1.0, bias=0.0, vpl_sd=0.004, pix_sd=0.3):
    """A truth image; Mitsuba's = truth + independent pixel noise (its variance known);
    aic_cl's seeds = truth x (1 + a per-seed common error) x scale (1 - bias)."""
    h = w = 32
    truth = np.broadcast_to(np.linspace(0.2, 1.0, w)[None, :, None] * np.array([1.0, 0.8, 0.5]), (h, w, 3))
    var = (pix_sd * truth) ** 2 / 1024
    mit = truth + rng.normal(size=truth.shape) * np.sqrt(var)
    e = rng.normal(scale=vpl_sd, size=(seeds, 1, 1, 3))
    aic = truth[None] * (1 + e) * scale * (1 - bias)
    return aic, mit, var, np.ones((h, w), bool)


def test_compare_windows_pass_the_unbiased_and_catch_3_percent():
    """300 synthetic comparisons (seed 3): an unbiased aic_cl fails the mean check in at
    most 2 % (3 sigma with the s.d.'s upper bound: expected well under 1 %); x0.97 and
    x1.03 fail in every one; a clamp loss of 1 % that is declared passes, undeclared it
    fails more often than not."""
    rng = np.random.default_rng(3)
    fails = {"ok": 0, "low": 0, "high": 0, "loss_declared": 0, "loss_undeclared": 0}
    n = 300
    for _ in range(n):
        aic, mit, var, keep = _synthetic(rng)
        fails["ok"] += bool(gt.compare(aic, mit, var, keep)["failures"])
        fails["low"] += bool(gt.compare(0.97 * aic, mit, var, keep)["failures"])
        fails["high"] += bool(gt.compare(1.03 * aic, mit, var, keep)["failures"])
        lossy, mit2, var2, _ = _synthetic(rng, bias=0.01, vpl_sd=0.001)
        fails["loss_declared"] += bool(gt.compare(lossy, mit2, var2, keep, np.full(3, 0.01))["failures"])
        fails["loss_undeclared"] += bool(gt.compare(lossy, mit2, var2, keep)["failures"])
    assert fails["ok"] <= 0.02 * n, fails
    assert fails["low"] == n and fails["high"] == n, fails
    assert fails["loss_declared"] <= 0.02 * n and fails["loss_undeclared"] > 0.5 * n, fails


def test_compare_flags_one_wrong_block():
    rng = np.random.default_rng(4)
    aic, mit, var, keep = _synthetic(rng, vpl_sd=0.001)
    aic[:, 8:16, 16:24] *= 1.05  # +0.3 % on the mean: inside its window
    c = gt.compare(aic, mit, var, keep)
    assert len(c["failures"]) == 1 and "1 of 16 blocks" in c["failures"][0], c["failures"]
    with pytest.raises(ValueError, match="two VPL seeds"):
        gt.compare(aic[:1], mit, var, keep)


def test_find_llvm_rules_out_a_library_that_fails(monkeypatch, tmp_path):
    """A file that is no LLVM library is probed in a subprocess and ruled out: no variant
    crash in this process, and no LLVM means the scalar variant."""
    bogus = tmp_path / "libLLVM-19.so"
    bogus.write_bytes(b"not a library")
    monkeypatch.setattr(gt, "LLVM_GLOBS", ())
    monkeypatch.setattr(gt, "_llvm_found", {})
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", str(bogus))
    assert gt.find_llvm() is None
    assert gt._llvm_found == {"path": None}  # probed once per process


class _FakeMitsuba:
    """``mi.render`` stand-in: a constant image per seed, ``round_s`` seconds a call (a clock
    the test advances), so the round logic is tested without Mitsuba."""

    def __init__(self, round_s, clock):
        self.round_s, self.clock, self.seeds = round_s, clock, []

    def render(self, scene, spp, seed):
        self.seeds.append(seed)
        self.clock[0] += self.round_s
        return np.full((2, 3, 3), float(len(self.seeds)), np.float32)


def test_render_rounds_stops_at_the_samples_or_before_passing_the_budget(monkeypatch):
    clock = [0.0]
    monkeypatch.setattr(gt.time, "perf_counter", lambda: clock[0])
    mi = _FakeMitsuba(0.1, clock)
    img, info = gt.render_rounds(mi, None, chunk=4, spp=10, seed=2)
    assert info["rounds"] == 3 and info["spp"] == 12 and np.allclose(img, 2.0)  # mean of rounds 1, 2, 3
    assert mi.seeds == [2 * 1_000_003 + k for k in range(3)] and info["round_means"] == [1.0, 2.0, 3.0]
    clock[0] = 0.0
    mi = _FakeMitsuba(0.1, clock)
    img, info = gt.render_rounds(mi, None, chunk=1, time_budget=0.55)
    assert info["rounds"] == 5 and info["time_s"] == pytest.approx(0.5)  # a sixth round would end at 0.6
    clock[0] = 0.0
    img, info = gt.render_rounds(_FakeMitsuba(1.0, clock), None, chunk=1, time_budget=0.5)
    assert info["rounds"] == 1  # at least one round, even over the budget
    with pytest.raises(ValueError):
        gt.render_rounds(mi, None)


def test_aic_reference_camera_seed_decides_the_jitter():
    """Box-filtered passes: camera seed 0 is the default; another seed jitters other rays
    (the striped cut-out of the mask scene changes pixels), with the same VPL set."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "scenes", "mask.xml")
    kw = dict(vpls=64, vpl_seed=0, clamp_mode="none", passes=2, resx=8, resy=8, max_depth=2)
    default, _ = gt.aic_reference(path, **kw)
    seed0, _ = gt.aic_reference(path, camera_seed=0, **kw)
    seed1, _ = gt.aic_reference(path, camera_seed=1, **kw)
    assert np.array_equal(default, seed0)
    assert np.abs(seed1 - seed0).max() > 0.1 * seed0.max()
