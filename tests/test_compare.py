"""aic-compare: every output file, results.json agreeing with report.md, the reference cache
reused, and every user mistake one line, exit 2, no output folder."""

import importlib.util
import json
import os
import re

import numpy as np
import pytest

import aic_cl
from aic_cl import report as compare
from aic_cl.cli import compare_main
from aic_cl.errors import SettingsError
from aic_cl.report.figures import _choose_crops

SCENE = aic_cl.bundled_scene("cornell-box")
COMMON = ["--width", "24", "--height", "24", "--vpls", "100", "--cache-points", "32", "-q"]
METHODS = ["uniform", "ic", "aic"]
HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _run(capsys, argv):
    try:
        code = compare_main(list(argv))
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """One comparison with every part on: 3 methods, 2 budgets, 2 seeds, a tiny sweep, a ground truth."""
    root = tmp_path_factory.mktemp("compare")
    gt = aic_cl.render(aic_cl.load_scene(SCENE), method="reference", width=24, height=24, vpls=300,
                       clamp_mode="none")  # another VPL set, unclamped: a stand-in for a converged image
    gt_path = str(root / "gt.exr")
    aic_cl.write_image(gt_path, gt.image)
    out = str(root / "cmp")
    before = compare.REFERENCE_RENDERS
    code = compare_main([SCENE, "--out", out, "--methods", ",".join(METHODS), "--budgets", "0.3,0.6", "--seeds", "2",
                         "--sweep-cache-points", "16,32", "--sweep-spp", "4,16", "--sweep-delta", "0.25,0.5",
                         "--ground-truth", gt_path] + COMMON)
    assert code == 0
    assert compare.REFERENCE_RENDERS == before + 1
    with open(os.path.join(out, "results.json")) as fh:
        results = json.load(fh)
    with open(os.path.join(out, "report.md")) as fh:
        md = fh.read()
    return {"out": out, "results": results, "md": md, "gt": gt_path, "root": root}


def test_every_file_is_written(report):
    out = report["out"]
    names = ["report.md", "report.html", "results.json", "accuracy_time.png", "reference.png", "overview.png",
             "crops.png", "ground_truth.png", "knob_cache_points.png", "knob_spp.png", "knob_delta.png"]
    names += [f"image_{m}.png" for m in METHODS] + [f"error_{m}.png" for m in METHODS]
    for n in names:
        assert os.path.getsize(os.path.join(out, n)) > 0, n
    cache = os.listdir(os.path.join(out, "cache"))
    assert sorted(os.path.splitext(n)[1] for n in cache) == [".exr", ".json", ".png"]
    assert not [n for n in os.listdir(out) if n.startswith(".")]  # no temporary files left
    # every picture either report names exists, and both reports show the same pictures
    with open(os.path.join(out, "report.html")) as fh:
        page = fh.read()
    html_imgs = re.findall(r'<img class="pic" src="([^"]+)"', page)
    md_imgs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report["md"])
    assert html_imgs == md_imgs and set(md_imgs) >= set(names) - {"report.md", "report.html", "results.json"}
    for src in md_imgs:
        assert os.path.isfile(os.path.join(out, src)), src
    assert page.startswith("<!DOCTYPE html>") and "Equal-time ratio" in page


def _table_after(md: str, heading: str) -> list[list[str]]:
    """The first Markdown table after ``heading``: rows of cells (header first)."""
    text = md[md.index(heading) + len(heading):]
    rows = []
    for line in text.splitlines():
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif rows:
            break
    return [rows[0]] + rows[2:]


def _pm(cell: str):
    mean, std = cell.split("±")
    return float(mean), float(std)


def test_results_json_agrees_with_the_report(report):
    res, md = report["results"], report["md"]
    assert res["settings"]["budgets"] == [0.3, 0.6] and res["settings"]["methods"] == METHODS
    assert res["settings"]["seeds"] == [0, 1] and len(res["runs"]) == 2 * 2 * 3

    stats = _table_after(md, "## Statistics")
    assert stats[0] == ["Scene", "N_T", "N", "N_c"]
    assert stats[1][1:] == [f"{res['statistics'][k]:,}" for k in ("triangles", "vpls", "cache_points")]
    assert res["statistics"] == {"triangles": 36, "vpls": 100, "cache_points": 32}

    for heading, key in (("### RMSE against the reference", "rmse"), ("### Relative MSE against the reference", "relmse"),
                         ("### RMSE against the ground truth", "rmse_gt")):
        table = _table_after(md, heading)
        assert table[0] == ["method", "0.3 s", "0.6 s"]
        body = {r[0]: r[1:] for r in table[1:]}
        for m in METHODS:
            for cell, row in zip(body[m], res["summary"][m]):
                mean, std = _pm(cell)
                assert mean == pytest.approx(row[key]["mean"], rel=1e-5)
                assert std == pytest.approx(row[key]["std"], rel=0.06, abs=1e-12)
                runs = [r[key] for r in res["runs"] if r["method"] == m and r["budget"] == row["budget"]]
                assert row[key]["mean"] == pytest.approx(np.mean(runs))
    bias = next(r for r in _table_after(md, "### RMSE against the ground truth") if r[0] == "reference (bias)")
    assert float(bias[1]) == pytest.approx(res["ground_truth"]["reference_rmse"],
                                                                            rel=1e-5)

    ratios = {r[0]: r[1:] for r in _table_after(md, "### Equal-time ratio")[1:]}
    for m in METHODS:
        for cell, row, ic in zip(ratios[m], res["summary"][m], res["summary"]["ic"]):
            assert float(cell) == pytest.approx(row["ratio"], rel=1e-3)
            assert row["ratio"] == pytest.approx(row["rmse"]["mean"] / ic["rmse"]["mean"])
    assert all(float(c) == 1 for c in ratios["ic"])

    split = _table_after(md, "## Time split")
    assert split[0][:5] == ["method", "budget s", "total s", "cache generation s", "rendering s"]
    for r in split[1:]:
        row = next(x for x in res["summary"][r[0]] if x["budget"] == float(r[1]))
        assert float(r[2]) == pytest.approx(row["time_s"]["mean"], abs=6e-4)
        assert float(r[3]) == pytest.approx(row["cache_s"]["mean"], abs=6e-4)
        assert float(r[4]) == pytest.approx(row["render_s"]["mean"], abs=6e-4)
        assert row["time_s"]["mean"] == pytest.approx(row["cache_s"]["mean"] + row["render_s"]["mean"])
    for run in res["runs"]:  # the split is by stage name
        cache = sum(v for k, v in run["stages"].items() if k in compare.CACHE_STAGES)
        assert run["cache_s"] == pytest.approx(cache)
        assert (run["cache_s"] > 0) == (run["method"] != "uniform" or "cache_distributions" in run["stages"])


MITSUBA = importlib.util.find_spec("mitsuba") is not None


@pytest.mark.skipif(not MITSUBA, reason="Mitsuba 3 is not installed (the test extra installs it)")
def test_mitsuba_curve_at_every_budget_and_seed(report):
    """With a ground truth and Mitsuba installed the comparison also times Mitsuba's path tracer
    at each budget and seed: one run each, more samples for a larger budget, and its means in
    report.md's tables as in results.json."""
    res, md = report["results"], report["md"]
    mit = res["mitsuba"]
    assert mit is not None and mit["chunk"] >= 1
    assert sorted((r["budget"], r["seed"]) for r in mit["runs"]) == [(0.3, 0), (0.3, 1), (0.6, 0), (0.6, 1)]
    for r in mit["runs"]:
        assert r["spp"] == r["rounds"] * mit["chunk"] and r["rmse_gt"] > 0
        assert r["time_s"] <= r["budget"] + 2 * r["time_s"] / r["rounds"] + 0.05  # stops before passing it
    s = {row["budget"]: row for row in mit["summary"]}
    assert s[0.6]["spp"]["mean"] > s[0.3]["spp"]["mean"]
    for heading, key in (("### RMSE against the ground truth", "rmse_gt"),
                         ("### Relative MSE against the ground truth", "relmse_gt")):
        row = next(r for r in _table_after(md, heading) if r[0].startswith("Mitsuba 3 path tracer"))
        for cell, b in zip(row[1:], (0.3, 0.6)):
            assert _pm(cell)[0] == pytest.approx(s[b][key]["mean"], rel=1e-5)
            runs = [r[key] for r in mit["runs"] if r["budget"] == b]
            assert s[b][key]["mean"] == pytest.approx(np.mean(runs))


def test_mitsuba_curve_is_off_when_asked_or_without_a_truth(tmp_path, capsys):
    gt_path = str(tmp_path / "gt.exr")
    aic_cl.write_image(gt_path, np.full((24, 24, 3), 0.5, np.float32))
    base = dict(scene=SCENE, out=str(tmp_path / "cmp"), width=24, height=24, vpls=100, quiet=True)
    assert compare.prepare(compare.CompareConfig(**base, ground_truth=gt_path, mitsuba=False)).mitsuba is None
    assert compare.prepare(compare.CompareConfig(**base)).mitsuba is None
    code, out, err = _run(capsys, [SCENE, "--out", str(tmp_path / "cmp"), "--mitsuba"] + COMMON)
    assert code == 2 and err.count("\n") == 1 and "--ground-truth" in err and out == ""
    assert not (tmp_path / "cmp").exists()


def test_ground_truth_and_reference_numbers(report):
    res = report["results"]
    ref = aic_cl.read_image(os.path.join(report["out"], res["reference"]["path"]))
    gt = aic_cl.read_image(report["gt"])
    from aic_cl.metrics import rel_mse, rmse
    assert res["ground_truth"]["reference_rmse"] == pytest.approx(rmse(ref, gt), rel=1e-9)
    assert res["ground_truth"]["reference_relmse"] == pytest.approx(rel_mse(ref, gt), rel=1e-9)
    assert res["ground_truth"]["reference_rmse"] > 0  # unclamped, other VPLs: a visible bias
    assert ref.shape == (24, 24, 3) and res["reference"]["cached"] is False


def test_sweep_and_pictures(report):
    res = report["results"]
    knobs = res["sweep"]["knobs"]
    assert res["sweep"]["budget"] == 0.3
    assert knobs["cache_points"]["values"] == [16, 32] and knobs["cache_points"]["methods"] == ["ic", "aic"]
    assert knobs["spp"]["values"] == [4, 16] and knobs["spp"]["methods"] == METHODS
    assert knobs["delta"]["values"] == [0.25, 0.5] and knobs["delta"]["methods"] == ["aic"]
    # the value the main runs used is not rendered again: the same runs
    main = {(r["method"], r["seed"]): r["rmse"] for r in res["runs"] if r["budget"] == 0.3}
    for m in ("ic", "aic"):
        assert [r["rmse"] for r in knobs["cache_points"]["rows"][m][1]["runs"]] == [main[(m, 0)], main[(m, 1)]]
    for row in knobs["spp"]["rows"]["ic"]:
        assert {r["spp"] for r in row["runs"]} == {row["value"]}
    md_cp = {r[0]: r[1:] for r in _table_after(report["md"], "### cache points")[1:]}
    for m in ("ic", "aic"):
        for cell, row in zip(md_cp[m], knobs["cache_points"]["rows"][m]):
            assert _pm(cell)[0] == pytest.approx(row["rmse"]["mean"], rel=1e-5)
    pic = res["pictures"]
    assert pic["budget"] == 0.3 and pic["error_scale_max"] > 0 and len(pic["crops"]) == 2
    for c in pic["crops"]:
        x, y, w, h = c["box"]
        assert 0 <= x and x + w <= 24 and 0 <= y and y + h <= 24
    a, b = (c["box"] for c in pic["crops"])
    assert a[0] + a[2] <= b[0] or b[0] + b[2] <= a[0] or a[1] + a[3] <= b[1] or b[1] + b[3] <= a[1]


def test_reference_cache_is_reused(report, capsys):
    out = report["out"]
    ref_path = os.path.join(out, report["results"]["reference"]["path"])
    mtime = os.stat(ref_path).st_mtime_ns
    before = compare.REFERENCE_RENDERS
    code, _, err = _run(capsys, [SCENE, "--out", out, "--methods", "uniform,aic", "--budgets", "0.2", "--seeds", "1",
                                 "--no-sweep", "--crops", "0,0,6,6;10,10,8,4"] + COMMON)
    assert code == 0, err
    assert compare.REFERENCE_RENDERS == before  # not rendered again
    assert os.stat(ref_path).st_mtime_ns == mtime
    with open(os.path.join(out, "results.json")) as fh:
        res = json.load(fh)
    assert res["reference"]["cached"] is True and res["reference"]["path"] == report["results"]["reference"]["path"]
    assert res["sweep"] is None and res["settings"]["baseline"] == "uniform"  # no ic: the first method
    assert [c["box"] for c in res["pictures"]["crops"]] == [[0, 0, 6, 6], [10, 10, 8, 4]]
    assert len(os.listdir(os.path.join(out, "cache"))) == 3
    # another VPL count is another reference
    code, _, err = _run(capsys, [SCENE, "--out", out, "--methods", "uniform", "--budgets", "0.2", "--seeds", "1",
                                 "--no-sweep"] + COMMON + ["--vpls", "60"])
    assert code == 0, err
    assert compare.REFERENCE_RENDERS == before + 1
    assert len(os.listdir(os.path.join(out, "cache"))) == 6


def _bad_cases(tmp):
    small = str(tmp / "small.exr")
    aic_cl.write_image(small, np.zeros((5, 7, 3), np.float32))
    return {
        "unknown_method": (["--methods", "uniform,nope"], "nope"),
        "reference_as_method": (["--methods", "reference"], "reference"),
        "budget_not_a_number": (["--budgets", "0.3,fast"], "fast"),
        "empty_budgets": (["--budgets", ""], "--budgets"),
        "zero_budget": (["--budgets", "0,1"], "--budgets"),
        "missing_scene": ([str(tmp / "gone.xml")], "gone.xml"),
        "ground_truth_size": (["--ground-truth", small], "7x5"),
        "ground_truth_missing": (["--ground-truth", str(tmp / "no.exr")], "no.exr"),
        "crop_budget_not_a_budget": (["--budgets", "1,2", "--crop-budget", "3"], "--crop-budget"),
        "crop_outside": (["--crops", "20,20,8,8"], "--crops"),
        "bad_seeds": (["--seeds", "zero"], "--seeds"),
        "bad_sweep_values": (["--sweep-delta", "0.1,5"], "--sweep-delta"),
        "compensate_too_deep": (["--compensate", "9"], "compensate=9"),
        "compensate_without_bound": (["--compensate", "1", "--clamp-mode", "none"], "compensate needs a bound"),
        "compensate_samples_zero": (["--compensate", "1", "--compensate-samples", "0"], "compensate_samples"),
        "reference_compensate_passes": (["--compensate", "1", "--reference-compensate-passes", "0"],
                                        "--reference-compensate-passes"),
        "importance_factor": (["--vpl-importance", "1"], "vpl_importance"),
        "rounds_without_importance": (["--vpl-importance-rounds", "2"], "vpl_importance_rounds needs vpl_importance"),
        "too_many_rounds": (["--vpl-importance", "2", "--vpl-importance-rounds", "17"], "vpl_importance_rounds"),
    }


BAD_CASES = ["unknown_method", "reference_as_method", "budget_not_a_number", "empty_budgets", "zero_budget",
             "missing_scene", "ground_truth_size", "ground_truth_missing", "crop_budget_not_a_budget", "crop_outside",
             "bad_seeds", "bad_sweep_values", "compensate_too_deep", "compensate_without_bound",
             "compensate_samples_zero", "reference_compensate_passes", "importance_factor",
             "rounds_without_importance", "too_many_rounds"]


@pytest.mark.parametrize("case", BAD_CASES)
def test_bad_input_is_one_line_exit_2_and_no_folder(tmp_path, capsys, case):
    args, needle = _bad_cases(tmp_path)[case]
    out = tmp_path / "cmp"
    argv = ([] if args and args[0].endswith(".xml") else [SCENE]) + args + ["--out", str(out)] + COMMON
    code, stdout, err = _run(capsys, argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aic-compare: error: ") and needle in lines[0], err
    assert stdout == ""
    assert not out.exists()


def test_parsers():
    assert compare.parse_number_list("4, 2,2", "--budgets") == (2.0, 4.0)
    assert compare.parse_number_list("8,16", "x", int) == (8, 16)
    with pytest.raises(SettingsError, match="whole"):
        compare.parse_number_list("1.5", "x", int)
    assert compare.parse_crops("1,2,3,4; 5,6,7,8") == ((1, 2, 3, 4), (5, 6, 7, 8))
    with pytest.raises(SettingsError, match="x,y,w,h"):
        compare.parse_crops("1,2,3,4;5,6")
    with pytest.raises(SettingsError):
        compare.parse_crops("1,2,0,4")


def test_crops_go_where_the_methods_differ():
    maps = {"a": np.zeros((40, 50)), "b": np.zeros((40, 50))}
    maps["b"][30:38, 5:13] = 1.0   # the largest difference
    maps["a"][2:6, 40:44] = 0.5    # a smaller one elsewhere
    boxes = _choose_crops(maps, 2, 50, 40)
    (x, y, w, h), (x2, y2, w2, h2) = boxes
    assert w == h == 8  # a fifth of the shorter side
    overlap = max(0, min(x + w, 13) - max(x, 5)) * max(0, min(y + h, 38) - max(y, 30))
    assert overlap >= 0.75 * 64  # on the stride grid (a quarter window) nearest the region
    assert x2 <= 40 and x2 + w2 >= 44 and y2 <= 2 and y2 + h2 >= 6


def test_reproduce_script_reports_a_missing_scene(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("reproduce_paper", os.path.join(HERE, "scripts", "reproduce_paper.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    code = mod.main(["--quick", "--scenes", "no-such-scene", "--out", str(tmp_path / "rp"), "-q"])
    out, err = capsys.readouterr()
    assert code == 1
    assert "no-such-scene" in err and "not found" in err
    assert "missing" in (tmp_path / "rp" / "paper_table.md").read_text()
    assert set(mod.PAPER) == {"sibenik", "sponza", "conference"}
    assert mod.PAPER["sibenik"]["ratio"] == pytest.approx(0.0486773 / 0.0662813, abs=1e-3)


def test_report_picture_helpers(tmp_path):
    from aic_cl.report import figures
    img = np.arange(5 * 6 * 3, dtype=np.float64).reshape(5, 6, 3)
    assert np.array_equal(figures.crop(img, (1, 2, 3, 2)), img[2:4, 1:4])
    with pytest.raises(ValueError, match="inside"):
        figures.crop(img, (4, 0, 3, 2))
    assert figures.upscale_nearest(img[:1, :1], 3).shape == (3, 3, 3)
    pic = figures.outline_boxes(np.zeros((10, 10, 3)), [(2, 2, 4, 4)], colours=[(1.0, 0.0, 0.0)])
    assert pic[1, 1:7, 0].min() == 1.0 and pic[3:6, 3:6].max() == 0.0  # outline outside the region only
    fc = figures.false_colour(np.array([[0.0, 0.5, 2.0]]), vmax=1.0)
    assert fc.shape == (1, 3, 3) and np.array_equal(fc[0, 2], figures.false_colour(np.array([[1.0]]), 1.0)[0, 0])
    path = str(tmp_path / "err.png")
    figures.write_error_image(path, np.random.default_rng(0).random((8, 12)), vmax=0.5, title="t")
    assert aic_cl.read_image(path).shape[2] in (3, 4)


def test_ratio_intervals_tail_and_difference_maps(report):
    """The protocol's parts in the report: each method's MSE ratio to the baseline with its
    bootstrap interval (the baseline's own is exactly 1), the error's tail share, and a
    difference map per method against the baseline."""
    res, out, md = report["results"], report["out"], report["md"]
    base = res["settings"]["baseline"]
    for m in METHODS:
        for row in res["summary"][m]:
            c = row["mse_ratio"]
            assert c["lo"] <= c["ratio"] <= c["hi"] and c["level"] == 0.95
            mean_mse = np.mean(row["mse_values"])
            base_row = next(r for r in res["summary"][base] if r["budget"] == row["budget"])
            assert c["ratio"] == pytest.approx(mean_mse / np.mean(base_row["mse_values"]))
            assert 0 < row["tail_share"]["mean"] <= 1
            if m == base:
                assert c["ratio"] == pytest.approx(1.0) and not c["decided"]
    diffs = res["pictures"]["differences"]
    assert set(diffs) == set(METHODS) - {base}
    for m, v in diffs.items():
        assert os.path.getsize(os.path.join(out, v["image"])) > 0 and 0 <= v["wins"] + v["losses"] <= 1
    assert "with its 95 % interval" in md and "Only 2 seeds" in md and "worst 0.1 %" in md


def test_equal_samples_ratios(report):
    """The fixed-spp sweep compares quality per sample: each method's MSE ratio to the
    baseline at the same spp, with its interval, in results.json and the report."""
    res = report["results"]
    kn = res["sweep"]["knobs"]["spp"]
    base = res["settings"]["baseline"]
    for m in kn["methods"]:
        for row, b in zip(kn["rows"][m], kn["rows"][base]):
            c = row["mse_ratio"]
            assert c["ratio"] == pytest.approx(np.mean(row["mse_values"]) / np.mean(b["mse_values"]))
            assert c["lo"] <= c["ratio"] <= c["hi"]
    assert "Equal samples (quality per sample" in report["md"]


def test_accuracy_bands_are_intervals_of_the_mean(report):
    for m in METHODS:
        for row in report["results"]["summary"][m]:
            lo, hi = row["rmse_interval"]
            assert row["rmse"]["min"] <= lo <= row["rmse"]["mean"] <= hi <= row["rmse"]["max"]
    assert "band: 95 % bootstrap interval of the mean" in report["md"]


def test_largest_sample_weight_is_reported(report):
    res = report["results"]
    for m in METHODS:
        for row in res["summary"][m]:
            w = row["max_sample_weight"]
            assert w["mean"] >= 1.0 and w["max"] >= w["mean"]
    for r in res["runs"]:
        assert r["max_sample_weight"] >= 1.0
    assert "Largest sample weight" in report["md"]


def test_consistent_comparison_keeps_the_fixed_set_reference(tmp_path, capsys):
    """--consistent: the timed renders draw VPL sets per pass, the reference stays one set's
    (the same cached reference the fixed-set comparison reads)."""
    out = str(tmp_path / "cons")
    code, _, err = _run(capsys, [SCENE, "--out", out, "--methods", "uniform,ic", "--budgets", "0.6", "--seeds", "2",
                                 "--no-sweep", "--consistent"] + COMMON)
    assert code == 0, err
    with open(os.path.join(out, "results.json")) as fh:
        results = json.load(fh)
    assert results["settings"]["consistent"] is True
    ref_stats = results["reference"]
    assert ref_stats["key"]
    refs = [f for f in os.listdir(os.path.join(out, "cache")) if f.endswith(".json")]
    with open(os.path.join(out, "cache", refs[0])) as fh:
        assert "vpl_sets" not in json.load(fh)["stats"]  # the fixed path rendered it


def test_convergence_options_reach_every_render_and_the_reference(tmp_path, capsys):
    """--compensate and --vpl-importance (with rounds): results.json records them, every timed
    run's sidecar features list them, and the reference (its own cache key, its sidecar)
    carries the same VPL selection and a compensation averaged over its own passes; that
    compensation adds light a reference without it lacks."""
    out = str(tmp_path / "conv")
    argv = [SCENE, "--out", out, "--methods", "uniform,ic", "--budgets", "0.3", "--seeds", "2", "--no-sweep",
            "--compensate", "1", "--compensate-samples", "2", "--reference-compensate-passes", "4",
            "--vpl-importance", "2", "--vpl-importance-rounds", "2"] + COMMON
    code, _, err = _run(capsys, argv)
    assert code == 0, err
    with open(os.path.join(out, "results.json")) as fh:
        res = json.load(fh)
    st = res["settings"]
    assert st["compensate"] == {"levels": 1, "samples": 2, "vpls": 1024, "reference_passes": 4}
    assert st["vpl_importance"] == {"factor": 2.0, "rounds": 2}
    assert len(res["runs"]) == 4
    for run in res["runs"]:
        assert run["features"]["compensation"] == 1 and run["features"]["vpl_importance"] == 2.0
        assert run["compensation"]["levels"] == 1 and run["compensation"]["samples"] == 2
        assert run["compensation"]["rays"] > 0
        assert run["vpl_importance"]["rounds"] == 2 and run["vpl_importance"]["kept"] == 100
    ref = res["reference"]
    assert ref["key"]["compensate"]["passes"] == 4 and ref["key"]["vpl_importance"] == {"factor": 2.0, "rounds": 2}
    assert ref["features"]["compensation"] == 1 and ref["features"]["vpl_importance"] == 2.0
    assert ref["compensation"]["passes"] == 4 and ref["compensation"]["seed"] == compare.REFERENCE_COMPENSATE_SEED
    assert ref["compensation"]["rays"] > 0 and "compensation" in ref["measured_against"]
    assert all(run["vpl_importance"] == ref["vpl_importance"] for run in res["runs"])  # the same kept set
    with open(os.path.join(out, ref["path"][:-4] + ".json")) as fh:
        sidecar = json.load(fh)["stats"]
    assert sidecar["compensation"]["passes"] == 4 and sidecar["vpl_importance"]["rounds"] == 2
    assert "compensate_gather" in sidecar["stages"]
    with open(os.path.join(out, "report.md")) as fh:
        assert "compensate 1 (2 sample(s)" in fh.read()
    # the same comparison without the options has another reference, with less light
    code, _, err = _run(capsys, [SCENE, "--out", out, "--methods", "uniform", "--budgets", "0.3", "--seeds", "1",
                                 "--no-sweep", "--vpl-importance", "2", "--vpl-importance-rounds", "2"] + COMMON)
    assert code == 0, err
    with open(os.path.join(out, "results.json")) as fh:
        plain = json.load(fh)["reference"]
    assert plain["key_hash"] != ref["key_hash"] and "compensate" not in plain["key"]
    a = aic_cl.read_image(os.path.join(out, ref["path"]))[..., :3]
    b = aic_cl.read_image(os.path.join(out, plain["path"]))[..., :3]
    assert np.all(a >= b - 1e-6) and a.mean() > b.mean() * 1.001
