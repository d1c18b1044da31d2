"""aic-render: a good run writes EXR + PNG + JSON; every user mistake is one line, exit 2, no output."""

import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

import aic_cl
from aic_cl.cli import render_main

PLANE = """<scene version="3.0.0">
  <default name="res" value="8"/>
  <sensor type="perspective">
    <float name="fov" value="60"/>
    <transform name="to_world"><lookat origin="0, 0, 3" target="0, 0, 0" up="0, 1, 0"/></transform>
    <film type="hdrfilm"><integer name="width" value="$res"/><integer name="height" value="$res"/></film>
  </sensor>
  <shape type="rectangle"><bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf></shape>
  {light}
</scene>"""
POINT = '<emitter type="point"><point name="position" x="0" y="0" z="1"/><rgb name="intensity" value="1"/></emitter>'


def _write(tmp_path, text, name="scene.xml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _run(capsys, *argv):
    code = render_main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_good_run_writes_three_files_with_the_sidecar(tmp_path, capsys):
    scene = _write(tmp_path, PLANE.format(light=POINT))
    out = str(tmp_path / "r.exr")
    code, stdout, err = _run(capsys, scene, "-o", out, "--vpls", "3", "--set", "res=6", "--quiet")
    assert code == 0, err
    assert sorted(os.listdir(tmp_path)) == ["r.exr", "r.json", "r.png", "scene.xml"]
    with open(tmp_path / "r.json") as fh:
        stats = json.load(fh)
    for key in ("method", "scene", "width", "height", "vpls", "cache_points", "spp", "seed", "vpl_seed",
                "features", "time_s", "stages", "rays", "version"):
        assert key in stats
    assert (stats["width"], stats["height"], stats["vpls"]) == (6, 6, 3)
    assert stats["features"]["point_lights"] and "-DAIC_OMNI_VPLS" in stats["features"]["kernel_flags"]
    img = aic_cl.read_image(out)
    assert img.shape == (6, 6, 3) and img.max() > 0


def test_cluster_stop_reaches_the_render(tmp_path, capsys):
    scene = _write(tmp_path, PLANE.format(light=POINT))
    out = str(tmp_path / "r.exr")
    code, _, err = _run(capsys, scene, "-o", out, "--vpls", "20", "--set", "res=16", "--method", "aic",
                        "--cache-points", "10", "--spp", "1", "--cluster-stop", "thresholds", "--quiet")
    assert code == 0, err
    with open(tmp_path / "r.json") as fh:
        stats = json.load(fh)
    # the target rule makes 6 clusters here (0.6 x 10); the thresholds another number, each with a cache point
    assert stats["aic_clusters"] != 6 and stats["aic_initial"] == min(stats["aic_clusters"], 10)


def test_width_height_override_the_film(tmp_path, capsys):
    scene = _write(tmp_path, PLANE.format(light=POINT))
    out = str(tmp_path / "r.exr")
    assert _run(capsys, scene, "-o", out, "--width", "5", "--height", "3", "--vpls", "1", "-q")[0] == 0
    assert aic_cl.read_image(out).shape == (3, 5, 3)


BAD_SCENES = {
    "missing_file": (None, "nope.xml"),
    "malformed_xml": ("<scene version='3.0.0'><shape type='rectangle'>\n</scene>", "scene.xml"),
    "missing_mesh": (PLANE.format(light=POINT).replace('<shape type="rectangle">', '<shape type="obj"><string name="filename" value="gone.obj"/>'), "gone.obj"),
    "no_light": (PLANE.format(light=""), "light"),
    "zero_area_light": (PLANE.format(light='<shape type="rectangle"><transform name="to_world"><scale value="0"/></transform><emitter type="area"><rgb name="radiance" value="1"/></emitter></shape>'), "area"),
    "undefined_param": (PLANE.format(light=POINT).replace('value="60"', 'value="$fov"'), "fov"),
    "missing_envmap": (PLANE.format(light='<emitter type="envmap"><string name="filename" value="sky.exr"/></emitter>'),
                       "envmap file 'sky.exr' not found"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
def test_bad_scene_is_one_clear_line(tmp_path, capsys, case):
    text, needle = BAD_SCENES[case]
    scene = str(tmp_path / "nope.xml") if text is None else _write(tmp_path, text)
    before = set(os.listdir(tmp_path))
    code, out, err = _run(capsys, scene, "-o", str(tmp_path / "r.exr"), "-q")
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aic-render: error:"), err
    assert needle.lower() in lines[0].lower()
    assert set(os.listdir(tmp_path)) == before  # nothing written


def test_nan_vertex_in_a_mesh(tmp_path, capsys):
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n")
    scene = _write(tmp_path, PLANE.format(light=POINT).replace(
        '<shape type="rectangle">', '<shape type="obj"><string name="filename" value="m.obj"/>'))
    code, _, err = _run(capsys, scene, "-o", str(tmp_path / "r.exr"), "-q")
    assert code == 2 and "m.obj" in err and "Traceback" not in err


BAD_SETTINGS = [
    (["--vpls", "0"], "vpls"),
    (["--width", "-4"], "width"),
    (["--method", "magic"], "reference"),  # lists the known methods
    (["--clamp-mode", "gmax"], "clamp"),
    (["--clamp", "-1"], "clamp"),
    (["--spp", "4", "--time-budget", "2"], "time-budget"),
    (["--set", "novalue"], "name=value"),
    (["--vpls", "many"], "vpls"),
    (["--cluster-stop", "median"], "cluster-stop"),
]


@pytest.mark.parametrize("extra, needle", BAD_SETTINGS, ids=[" ".join(e) for e, _ in BAD_SETTINGS])
def test_bad_setting_is_one_clear_line(tmp_path, capsys, extra, needle):
    scene = _write(tmp_path, PLANE.format(light=POINT))
    try:
        code, out, err = _run(capsys, scene, "-o", str(tmp_path / "r.exr"), "-q", *extra)
    except SystemExit as exc:  # argparse's own errors
        code, err = exc.code, capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err, err
    assert os.listdir(tmp_path) == ["scene.xml"]


@pytest.mark.parametrize("out, needle", [("missing/dir/r.exr", "does not exist"), ("r.png", ".exr")])
def test_bad_output_path(tmp_path, capsys, out, needle):
    scene = _write(tmp_path, PLANE.format(light=POINT))
    code, _, err = _run(capsys, scene, "-o", str(tmp_path / out), "-q")
    assert code == 2 and needle in err


def test_console_script_and_module_entry_points(tmp_path):
    """The installed ``aic-render`` and ``python -m aic_cl`` run, and a user error has no traceback."""
    scene = _write(tmp_path, PLANE.format(light=POINT))
    exe = shutil.which("aic-render", path=os.path.dirname(sys.executable)) or shutil.which("aic-render")
    assert exe, "the aic-render console script is not installed"
    ok = subprocess.run([exe, scene, "-o", str(tmp_path / "a.exr"), "--vpls", "2", "-q"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    bad = subprocess.run([sys.executable, "-m", "aic_cl", str(tmp_path / "none.xml"), "-o", str(tmp_path / "b.exr")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and "none.xml" in bad.stderr
    assert not os.path.exists(tmp_path / "b.exr")
    np.testing.assert_array_equal(aic_cl.read_image(str(tmp_path / "a.exr")).shape, (8, 8, 3))


def test_cache_viz_writes_the_picture(tmp_path, capsys):
    scene = _write(tmp_path, PLANE.format(light=POINT))
    viz = tmp_path / "viz.png"
    code, _, err = _run(capsys, scene, "-o", str(tmp_path / "r.exr"), "--method", "aic", "--cache-points", "12",
                        "--spp", "2", "--vpls", "4", "--cache-viz", str(viz), "-q")
    assert code == 0, err
    pic = aic_cl.read_image(str(viz))
    assert pic.shape == (8, 8, 3)
    code, _, err = _run(capsys, scene, "-o", str(tmp_path / "s.exr"), "--cache-viz", str(tmp_path / "v.png"), "-q")
    assert code == 2 and "cache points" in err and not os.path.exists(tmp_path / "s.exr")


def test_ctrl_c_finishes_the_pass_and_writes_the_image(tmp_path):
    """SIGINT during the render passes: the pass in hand ends, the image so far is written."""
    import signal
    import time

    scene = _write(tmp_path, PLANE.format(light=POINT).replace('value="8"', 'value="64"'))
    out = tmp_path / "r.exr"
    # wait until the passes run (reached within seconds on an idle machine), then interrupt;
    # on a busy machine the signal may come before the passes: wait longer and try again
    for wait in (6, 20, 45):
        proc = subprocess.Popen([sys.executable, "-m", "aic_cl", scene, "-o", str(out), "--method", "uniform",
                                 "--vpls", "64", "--time-budget", "120", "-q"], stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + wait + 60
        time.sleep(wait)
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=max(1, deadline - time.monotonic()))
        finally:
            proc.kill()
        if proc.returncode == 0 or out.exists():
            break
        assert not out.exists() and not (tmp_path / "r.json").exists()  # an early interrupt writes nothing
    assert proc.returncode == 0, err
    with open(tmp_path / "r.json") as fh:
        stats = json.load(fh)
    assert stats["interrupted"] is True and stats["spp"] >= 1 and stats["time_s"] < 100
    assert aic_cl.read_image(str(out)).max() > 0


def test_a_clean_render_prints_the_summary_and_nothing_else(tmp_path):
    """No compiler chatter reaches the terminal: a render that builds every kernel it uses
    afresh (its own PoCL cache) prints the summary line on stdout and at most the progress
    bar on stderr, even with pyopencl asked to show compiler output."""
    exe = shutil.which("aic-render", path=os.path.dirname(sys.executable)) or shutil.which("aic-render")
    env = {**os.environ, "POCL_CACHE_DIR": str(tmp_path / "pocl"), "PYOPENCL_COMPILER_OUTPUT": "1"}
    for method in ("aic", "uniform"):
        r = subprocess.run([exe, "--method", method, "--width", "24", "--height", "24", "--vpls", "48",
                            "--cache-points", "12", "--spp", "16", "-o", str(tmp_path / f"{method}.exr")],
                           capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr
        lines = r.stdout.splitlines()
        assert len(lines) == 1 and lines[0].startswith(str(tmp_path / f"{method}.exr")), r.stdout
        pieces = [p.strip() for p in re.split(r"[\r\n]", r.stderr) if p.strip()]
        assert all(re.match(r"^[\w-]+:\s+\d+%\|", p) for p in pieces), r.stderr


def test_a_kernel_that_does_not_build_is_an_internal_error(tmp_path, capsys, monkeypatch):
    """A kernel build failure is the project's fault: the kernel file and the compiler's
    log, exit status 70 (not a user error's 2), no output written."""
    from aic_cl import opencl
    from aic_cl.cli import EX_SOFTWARE
    from aic_cl.errors import KernelBuildError

    def broken(ctx, stem, flags=()):
        raise KernelBuildError(f"/somewhere/cl/{stem}.cl", flags, "error: expected expression")

    monkeypatch.setattr(opencl, "build_program", broken)
    monkeypatch.setattr(opencl, "_kernels", {})  # kernels fetched by earlier tests are built already
    scene = _write(tmp_path, PLANE.format(light=POINT))
    code, out, err = _run(capsys, scene, "-o", str(tmp_path / "r.exr"), "--vpls", "4", "-q")
    assert code == EX_SOFTWARE == 70
    assert err.startswith("aic-render: internal error: kernel /somewhere/cl/")
    assert ".cl failed to build" in err and "error: expected expression" in err and "Traceback" not in err
    assert not any(tmp_path.glob("r.*"))


def test_max_depth_overrides_the_scenes_integrator(tmp_path, capsys):
    """--max-depth N replaces the scene's max_depth (Mitsuba's meaning) whatever the file
    says, and renders what the Python API renders with that depth."""
    text = PLANE.format(light=POINT).replace("</sensor>", '</sensor>\n  <integrator type="path"><integer '
                                                          'name="max_depth" value="65"/></integrator>')
    scene = _write(tmp_path, text)
    for depth, light_paths in ((2, True), (1, False)):
        out = tmp_path / f"d{depth}.exr"
        code, _, err = _run(capsys, scene, "-o", str(out), "--vpls", "8", "--max-depth", str(depth), "-q")
        assert code == 0, err
        with open(tmp_path / f"d{depth}.json") as fh:
            stats = json.load(fh)
        assert stats["max_depth"] == depth and stats["features"]["vpl_stage"] is light_paths
        want = aic_cl.render(aic_cl.load_scene(scene).replace(max_depth=depth), "reference", vpls=8).image
        np.testing.assert_array_equal(aic_cl.read_image(str(out)), want)
    code, _, err = _run(capsys, scene, "-o", str(tmp_path / "bad.exr"), "--max-depth", "-2", "-q")
    assert code == 2 and "--max-depth -2" in err and not any(tmp_path.glob("bad.*"))


def test_an_unknown_set_name_is_an_error_listing_the_scenes_parameters(tmp_path, capsys):
    """--set of a name the scene neither defines nor uses would change nothing: exit 2, the
    scene's parameters listed, no output.  Names the file uses, and $vpls / $cache_points
    (read by the settings), are taken."""
    scene = _write(tmp_path, PLANE.format(light=POINT))
    code, _, err = _run(capsys, scene, "-o", str(tmp_path / "r.exr"), "--set", "max_depth=3", "-q")
    assert code == 2 and "--set max_depth: scene.xml has no such parameter" in err
    assert "it defines cache_points, res, vpls" in err and "--max-depth" in err
    assert not any(tmp_path.glob("r.*"))
    code, _, err = _run(capsys, scene, "-o", str(tmp_path / "r.exr"), "--set", "res=5", "--set", "vpls=3", "-q")
    assert code == 0, err
    code, _, err = compare_main_quiet(capsys, [scene, "--out", str(tmp_path / "cmp"), "--set", "nope=1", "-q"])
    assert code == 2 and "--set nope" in err and not os.path.exists(tmp_path / "cmp")


def compare_main_quiet(capsys, argv):
    from aic_cl.cli import compare_main
    code = compare_main(argv)
    out, err = capsys.readouterr()
    return code, out, err
