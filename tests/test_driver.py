"""The driver's shape: stage names from one registry, the instrumentation hook, the executor
seam, and an import graph without circles in which only the API layer knows Dask."""

import ast
import os

import numpy as np
import pytest

import aic_cl
from aic_cl.executor import LocalExecutor
from aic_cl.instruments import Instruments
from aic_cl.stages import CACHE, SHARED, STAGES, stage_names


@pytest.fixture(scope="module")
def cornell():
    return aic_cl.load_scene(aic_cl.bundled_scene(), resx=20, resy=20)


def test_the_timer_takes_registered_stages_only():
    inst = Instruments()
    with inst.stage("bvh"):
        with inst.stage("vpls"):
            assert inst.current == "vpls"
        assert inst.current == "bvh"
    assert inst.current is None and set(inst.seconds) == {"bvh", "vpls"}
    with pytest.raises(KeyError, match="not in aic_cl.stages"):
        with inst.stage("vpl"):
            pass
    assert stage_names("shared") == SHARED == ("bvh", "shading_points", "vpls", "vpl_importance")
    assert set(CACHE) < set(STAGES) and "cache_insertion" in CACHE


def test_own_seconds_leave_nested_stages_out_and_sum():
    """``own`` gives each stage its seconds outside the stages nested in it, so the own
    seconds of a nest add up to its outer stage's seconds; rays and bytes go to the
    innermost stage."""
    import time

    inst = Instruments()
    with inst.stage("lookup"):
        time.sleep(0.02)
        inst.count_bytes(np.zeros(10, np.float64), 7)
        with inst.stage("weights"):
            time.sleep(0.03)
            inst.count_rays(5)
            inst.count_bytes(np.zeros((4, 3), np.float32), None)
    assert inst.bytes == {"lookup": 87, "weights": 48} and inst.rays == {"weights": 5}
    assert inst.own["weights"] == inst.seconds["weights"] >= 0.03
    assert abs(inst.own["lookup"] + inst.own["weights"] - inst.seconds["lookup"]) < 1e-9
    assert inst.own["lookup"] >= 0.02 and inst.own["lookup"] < inst.seconds["lookup"] - 0.02


@pytest.mark.parametrize("sampler", ["mixture", "techniques"])
@pytest.mark.parametrize("method", ["ic", "aic"])
def test_the_stages_count_the_bytes_they_move(cornell, method, sampler):
    """The bytes a stage counts are its arrays: the receivers and the emission it writes, the
    VPLs, the four techniques' weights of every cache point, their table rows (four per cache
    point with the techniques sampler, one with the mixture sampler), the lookups."""
    inst = Instruments()
    r = aic_cl.render(cornell, method, vpls=64, cache_points=12, spp=3, instruments=inst, sampler=sampler)
    n, m, R = 20 * 20, r.stats["vpls"], r.stats["cache_points_used"]
    rec_bytes = n * (4 * 3 * 4 + 8)  # position, normal, ray origin, brdf (float32 x 3), pixel (int64)
    assert inst.bytes["shading_points"] == rec_bytes + n * 3 * 4
    assert inst.bytes["vpls"] == 2 * r.vpls.nbytes
    # cache distributions: the weights read (4 x 4 B per (cache point, VPL), and the fallback's) and the table rows
    # written (4 or 1 rows of 4 B)
    rows = 4 if sampler == "techniques" else 1
    assert inst.bytes["cache_distributions"] == (R + 1) * 4 * m * 4 + (R + 1) * rows * m * 4
    # U written by its kernel, then F and U read and F, U, B, C written: 4 B each per (cache point, VPL)
    assert inst.bytes["cache_contributions"] == R * m * 4 * 7
    assert inst.bytes["cache_shadow_rays"] == R * m * 4 * 2  # U read, F written
    assert inst.bytes["lookup"] == n * 3 * 8 + n * 3 * (4 + 8 + 4)  # keys read; rec, distance, weight written
    assert inst.bytes["upload"] == rec_bytes + n * 3 * (4 + 4)
    assert set(inst.own) == set(inst.seconds)


class Counting(Instruments):
    def __init__(self):
        super().__init__()
        self.batches, self.drawn = {}, 0

    def traced(self, query, origins, directions, tfar, count, seconds):
        assert self.current in STAGES and seconds >= 0 and len(origins) >= count
        self.batches[query] = self.batches.get(query, 0) + count

    def sampled(self, samples):
        self.drawn += samples


@pytest.mark.parametrize("method", ["reference", "aic"])
def test_the_hook_hears_every_ray_and_sample(cornell, method):
    inst = Counting()
    r = aic_cl.render(cornell, method, vpls=64, cache_points=12, spp=11, instruments=inst)
    assert sum(inst.batches.values()) == sum(r.stats["rays"].values()) == sum(inst.rays.values())
    assert inst.rays["shading_points"] == r.stats["rays"]["closest"] - inst.rays.get("vpls", 0)
    assert set(r.stats["stages"]) <= set(STAGES) and r.stats["stages"] == {
        k: round(v, 6) for k, v in inst.seconds.items()}
    assert inst.drawn == (20 * 20 * 11 if method == "aic" else 0)


def test_an_executor_is_handed_to_the_driver(cornell):
    """The driver runs the per-pixel work on the executor it is given: a spy that counts its
    calls gives the image of the default one."""
    calls = []

    class Spy(LocalExecutor):
        def reference(self, frame):
            calls.append("reference")
            return super().reference(frame)

        def sampled_rounds(self, frame, mix, receivers):
            calls.append("sampled")
            return super().sampled_rounds(frame, mix, receivers)

    for method in ("reference", "ic"):
        a = aic_cl.render(cornell, method, vpls=48, cache_points=10, spp=5)
        b = aic_cl.render(cornell, method, vpls=48, cache_points=10, spp=5, executor=Spy())
        assert np.array_equal(a.image, b.image) and a.image.max() > 0
    assert calls == ["reference", "sampled"]
    with pytest.raises(aic_cl.SettingsError, match="not both"):
        aic_cl.render(cornell, "ic", client=object(), executor=LocalExecutor())


def _imports(root=None):
    """{module: set of aic_cl modules it imports anywhere (function bodies included, blocks
    under ``if TYPE_CHECKING`` left out)}."""
    root = root or os.path.dirname(aic_cl.__file__)
    mods = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            if f.endswith(".py"):
                rel = os.path.relpath(os.path.join(dirpath, f), root)[:-3].replace(os.sep, ".")
                name = "aic_cl" + ("" if rel == "__init__" else "." + rel.removesuffix(".__init__"))
                mods[name] = os.path.join(dirpath, f)
    graph = {}
    for name, path in mods.items():
        with open(path, encoding="utf-8") as fh:
            tree = ast.parse(fh.read())
        pkg = name if path.endswith("__init__.py") else name.rpartition(".")[0]
        typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
                       and "TYPE_CHECKING" in ast.unparse(block.test) for b in block.body for n in ast.walk(b)}
        out = set()
        for node in ast.walk(tree):
            if id(node) in typing_only:  # annotations only: not imported when the program runs
                continue
            if isinstance(node, ast.ImportFrom):
                base = pkg
                for _ in range(max(node.level - 1, 0)):
                    base = base.rpartition(".")[0]
                target = (base + "." + node.module if node.module else base) if node.level else node.module or ""
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    out.add(sub if sub in mods else target)
            elif isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
        graph[name] = {m for m in out if m in mods and m != name}
    return graph


def import_circles(graph):
    """The circles of ``graph`` below the top package (each as a path back to its start)."""
    # the top package re-exports the API (and holds __version__): the circles that matter run below it
    inner = {m: {t for t in ts if t != "aic_cl"} for m, ts in graph.items() if m != "aic_cl"}
    seen, stack, cycle = {}, [], []

    def visit(m):
        seen[m] = "open"
        stack.append(m)
        for t in sorted(inner[m]):
            if seen.get(t) == "open":
                cycle.append(stack[stack.index(t):] + [t])
            elif t not in seen:
                visit(t)
        stack.pop()
        seen[m] = "done"

    for m in sorted(inner):
        if m not in seen:
            visit(m)
    return cycle


def test_no_import_circles_and_dask_only_from_above():
    graph = _imports()
    assert not import_circles(graph), f"import circles: {import_circles(graph)}"
    # the check sees a circle through imports inside functions (the driver's old one, in miniature)
    assert import_circles({"aic_cl.a": {"aic_cl.b"}, "aic_cl.b": {"aic_cl.a"}})
    importers = sorted(m for m, ts in graph.items() if "aic_cl.distributed" in ts)
    assert set(importers) <= {"aic_cl", "aic_cl.cli", "aic_cl.compare"} | {m for m in graph if m.startswith("aic_cl.report")}, importers


def test_the_largest_sample_weight(cornell):
    """max_sample_weight: the largest single sample's luminance over its pixel's mean.  With
    direct light from one point light every VPL sits at the light with the same power, so
    every sample of a pixel is the same estimate and the weight is 1; with VPLs that differ
    it is above 1 (a maximum is never below the mean of samples that include it)."""
    from _scenes import plane_with_point_light

    one = aic_cl.render(plane_with_point_light(res=10), "uniform", vpls=8, spp=16)
    assert one.stats["max_sample_weight"] == pytest.approx(1.0, rel=1e-5)
    many = aic_cl.render(cornell, "ic", vpls=64, cache_points=12, spp=16)
    assert 1.0 < many.stats["max_sample_weight"] < float("inf")
    assert "max_sample_weight" not in aic_cl.render(cornell, "reference", vpls=16).stats
