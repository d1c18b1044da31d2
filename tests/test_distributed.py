"""Rendering on a Dask cluster (aic_cl.distributed): the same bits as a local render, a lost
worker recovered by Dask, clear errors for an unreachable scheduler or a missing install.

One local cluster of 2 worker processes (one thread each) serves the module."""

import os
import sys
import time

import numpy as np
import pytest

import aic_cl
from aic_cl import cli
from aic_cl import distributed as ad
from aic_cl.settings import RenderSettings
from _scenes import plane_with_point_light

KW = dict(vpls=160, spp=13, cache_points=40, seed=7)


@pytest.fixture(scope="module")
def cornell():
    return aic_cl.load_scene(aic_cl.bundled_scene(), resx=28, resy=24)


@pytest.fixture(scope="module")
def cluster():
    d = pytest.importorskip("distributed")
    with d.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            d.Client(cl) as client:
        yield cl, client


@pytest.fixture
def client(cluster):
    cl, client = cluster
    client.wait_for_workers(2, timeout=60)
    return client


@pytest.mark.parametrize("method", ["reference", "uniform", "ic", "aic"])
def test_distributed_image_is_bitwise_the_local_one(cornell, client, method):
    a = aic_cl.render(cornell, method, **KW)
    b = aic_cl.render(cornell, method, client=client, **KW)
    assert np.array_equal(a.image, b.image)
    assert a.image.max() > 0
    assert b.stats["rays"] == a.stats["rays"] and b.stats["spp"] == a.stats["spp"]
    d = b.stats["distributed"]
    assert d["workers"] == 2 and d["tasks"] >= 8 and d["scatter_bytes"] > 0
    assert "distributed" not in a.stats


def test_point_lights_and_another_seed(client):
    scene = plane_with_point_light(res=15)
    for seed in (0, 3):
        a = aic_cl.render(scene, "aic", vpls=64, spp=10, cache_points=12, seed=seed)
        b = aic_cl.render(scene, "aic", vpls=64, spp=10, cache_points=12, seed=seed, client=client)
        assert np.array_equal(a.image, b.image) and a.image.max() > 0


@pytest.mark.parametrize("case", ["masked_leaf", "glass_box", "depth_limited_glass", "anisotropic_extremes"])
def test_masks_and_glass_render_the_local_bits(client, case):
    """The workers' tracers pass the same cut-outs (the mask travels with the scattered
    inputs), several shading points per pixel assemble as locally, and the receivers' VPL
    depth limits and the points' tangents (anisotropic lobes) travel with them."""
    from test_hard_cases import CASES
    scene = CASES[case]()
    a = aic_cl.render(scene, "aic", vpls=64, spp=10, cache_points=12, seed=2)
    b = aic_cl.render(scene, "aic", vpls=64, spp=10, cache_points=12, seed=2, client=client)
    assert np.array_equal(a.image, b.image) and a.image.max() > 0


def test_time_budget_runs_rounds(cornell, client):
    r = aic_cl.render(cornell, "ic", vpls=100, cache_points=20, time_budget=1.0, client=client)
    assert r.stats["spp"] >= 1 and r.stats["passes"] == r.stats["distributed"]["rounds"]
    assert np.isfinite(r.image).all() and r.image.max() > 0


def test_render_many_submits_whole_renders(cornell, client):
    runs = [("ic", RenderSettings(**{**KW, "seed": s})) for s in (0, 1)] + [("reference", RenderSettings(vpls=90))]
    got = ad.render_many(client, cornell, runs)
    for (m, s), r in zip(runs, got):
        assert np.array_equal(r.image, aic_cl.render(cornell, m, settings=s).image)
    assert not np.array_equal(got[0].image, got[1].image)  # the seeds differ, as they should


def test_cli_scheduler_writes_the_local_image(cornell, cluster, tmp_path):
    cl, _ = cluster
    args = ["--width", "28", "--height", "24", "--vpls", "160", "--method", "ic", "--spp", "13",
            "--cache-points", "40", "--seed", "7", "-q"]
    assert cli.render_main(args + ["-o", str(tmp_path / "d.exr"), "--scheduler", cl.scheduler_address]) == 0
    assert cli.render_main(args + ["-o", str(tmp_path / "l.exr")]) == 0
    assert np.array_equal(aic_cl.read_image(str(tmp_path / "d.exr")), aic_cl.read_image(str(tmp_path / "l.exr")))


def test_not_a_client(cornell):
    pytest.importorskip("distributed")
    with pytest.raises(aic_cl.SettingsError, match="Client"):
        aic_cl.render(cornell, "ic", client=object(), **KW)


def test_unreachable_scheduler_is_one_line_exit_2(tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "x.exr"
    t0 = time.perf_counter()
    rc = cli.render_main(["--scheduler", "tcp://127.0.0.1:1", "-o", str(out), "--width", "8", "--height", "8",
                          "--vpls", "16", "-q"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("aic-render: error: --scheduler 'tcp://127.0.0.1:1'")
    assert "Traceback" not in err
    assert os.listdir(tmp_path) == []
    assert time.perf_counter() - t0 < 20


@pytest.mark.parametrize("flag", [["--scheduler", "tcp://127.0.0.1:8786"], ["--workers", "2"]])
def test_without_dask_the_flags_say_what_to_install(monkeypatch, tmp_path, capsys, flag):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    rc = cli.render_main(flag + ["-o", str(tmp_path / "x.exr"), "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert "pip install 'aic_cl[distributed]'" in err
    assert os.listdir(tmp_path) == []
    rc = cli.compare_main(flag + ["--out", str(tmp_path / "cmp"), "-q"])
    assert rc == 2 and "pip install 'aic_cl[distributed]'" in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def test_without_dask_local_rendering_works(monkeypatch, cornell):
    monkeypatch.setitem(sys.modules, "distributed", None)
    r = aic_cl.render(cornell, "ic", vpls=40, spp=2, cache_points=8)
    assert r.image.max() > 0
    with pytest.raises(aic_cl.SettingsError, match=r"pip install 'aic_cl\[distributed\]'"):
        aic_cl.render(cornell, "ic", client=object(), vpls=40)


def test_scatter_estimate_matches_the_scattered_table(cornell, client):
    """The paper-size estimate uses the layout actually scattered: check it on a real cache."""
    job = aic_cl.render(cornell, "ic", client=client, **KW)
    d = job.stats["distributed"]
    n, m, c = 28 * 24, len(job.vpls), job.stats["cache_points_used"]
    pts = n * (4 * 3 * 4 + 8)  # receivers: position, normal, ray origin, BRDF (float32 xyz), int64 pixel
    vpls = sum(a.nbytes for a in vars(job.vpls).values() if isinstance(a, np.ndarray))
    scene = cornell.positions.nbytes + cornell.triangles.nbytes
    t = {"mixture": 1, "techniques": 4}[job.stats["sampler"]]  # rows per cache point
    assert d["scatter_bytes"] == scene + pts + vpls + ad.cache_scatter_nbytes(c, m, n, techniques=t)
    assert ad.cache_scatter_nbytes(c, m, n, techniques=t) > 4 * t * c * m  # the CDFs dominate


def test_lost_worker_is_recovered_and_the_image_is_the_same(cornell, client, monkeypatch):
    """Kill a worker process once the first tile is in: Dask re-runs its tasks elsewhere.

    Every tile but the first waits in its worker on a gate (a Dask Event) until the kill is
    done, so a worker surely holds tiles when it dies, however loaded the machine."""
    import distributed as d

    a = aic_cl.render(cornell, "reference", vpls=300)
    gate = f"aic-test-gate-{os.getpid()}-{time.time_ns()}"

    def close_the_gate():
        from aic_cl import distributed as wd
        original = wd._timed

        def gated(fn, shared, i0, *args):
            if i0 != 0:
                d.Event(gate).wait(timeout=120)
            return original(fn, shared, i0, *args)

        gated.original = original
        wd._timed = gated

    def open_the_gate():
        from aic_cl import distributed as wd
        wd._timed = getattr(wd._timed, "original", wd._timed)

    pids = client.run(os.getpid)
    client.run(close_the_gate)
    killed = []

    def kill_one(done, total):
        if done == 1 and not killed:
            busy = [w for w, keys in client.processing().items() if keys]
            assert busy, "no worker holds a tile: nothing to lose"
            pid = pids[busy[0]]
            os.kill(pid, 9)
            killed.append((pid, done, total))
            d.Event(gate, client=client).set()

    monkeypatch.setattr(ad, "_on_tile_done", kill_one)
    try:
        b = aic_cl.render(cornell, "reference", vpls=300, client=client)
    finally:
        d.Event(gate, client=client).set()
        client.wait_for_workers(2, timeout=60)  # the nanny starts a new worker process
        client.run(open_the_gate)
    assert killed and killed[0][1] < killed[0][2]  # killed mid-render, with tiles still to come
    assert np.array_equal(a.image, b.image)
    assert killed[0][0] not in client.run(os.getpid).values()


def test_compare_on_the_cluster(cluster, tmp_path):
    """aic-compare --scheduler: the reference's tiles and the timed renders (a grid and a
    knob sweep) run as tasks; the cached reference is bitwise the local one."""
    import json

    cl, _ = cluster
    out = tmp_path / "cmp"
    rc = cli.compare_main(["--out", str(out), "--methods", "uniform,ic", "--budgets", "0.3", "--seeds", "1",
                           "--sweep-cache-points", "16", "--sweep-spp", "4", "--sweep-delta", "0.25",
                           "--width", "20", "--height", "16", "--vpls", "90", "--cache-points", "32", "-q",
                           "--scheduler", cl.scheduler_address])
    assert rc == 0
    with open(out / "results.json") as fh:
        res = json.load(fh)
    assert [(r["method"], r["seed"]) for r in res["runs"]] == [("uniform", 0), ("ic", 0)]
    assert all(r["spp"] >= 1 and r["rmse"] > 0 for r in res["runs"])
    knobs = res["sweep"]["knobs"]
    assert [r["spp"] for r in knobs["spp"]["rows"]["ic"][0]["runs"]] == [4]
    assert knobs["cache_points"]["rows"]["ic"][0]["runs"][0]["cache_points_used"] == 16
    ref = aic_cl.read_image(str(out / res["reference"]["path"]))[..., :3]
    local = aic_cl.render(aic_cl.load_scene(aic_cl.bundled_scene()), "reference", width=20, height=16, vpls=90)
    assert np.array_equal(ref, local.image)


def test_only_the_distributed_module_imports_dask():
    import re

    import aic_cl as pkg

    root = os.path.dirname(pkg.__file__)
    owners = []
    for folder, _, files in os.walk(root):
        for f in files:
            if f.endswith(".py"):
                with open(os.path.join(folder, f), encoding="utf-8") as fh:
                    text = fh.read()
                if re.search(r"^\s*(import|from)\s+(dask|distributed)\b", text, re.M):
                    owners.append(os.path.relpath(os.path.join(folder, f), root))
    assert owners == ["distributed.py"]
