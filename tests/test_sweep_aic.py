"""scripts/sweep_aic.py: its reference cache is reused only for the same key, and a broken
cache file is rendered again."""

import importlib.util
import json
import os

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _sweep():
    spec = importlib.util.spec_from_file_location("sweep_aic", os.path.join(HERE, "scripts", "sweep_aic.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(mod, tmp_path, name, *extra):
    out = tmp_path / f"{name}.json"
    argv = ["cornell-box", "--width", "16", "--height", "16", "--vpls", "32", "--cache-points", "8", "--spp", "1",
            "--seeds", "2", "--methods", "aic", "--reference-cache", str(tmp_path / "refs"), "--json", str(out), *extra]
    assert mod.main(argv) == 0
    return json.loads(out.read_text())["rows"]


def test_the_reference_cache_is_reused_for_the_same_key_only(tmp_path):
    mod = _sweep()
    first = _run(mod, tmp_path, "a")
    files = sorted(os.listdir(tmp_path / "refs"))
    assert len(files) == 2 and files[0].endswith(".json") and files[1].endswith(".npy")
    npy = tmp_path / "refs" / files[1]
    again = _run(mod, tmp_path, "b")
    # read back: the seconds are the first render's, and so are the errors (same reference, same seeds)
    assert again[0]["reference_s"] == first[0]["reference_s"]
    assert [r["mse_seeds"] for r in again] == [r["mse_seeds"] for r in first]
    other = _run(mod, tmp_path, "c", "--clamps", "0.01")  # another clamp: another key, another file
    assert len(os.listdir(tmp_path / "refs")) == 4 and other[0]["clamp"] == 0.01
    # a truncated array is rendered again, not an error
    npy.write_bytes(npy.read_bytes()[:40])
    redone = _run(mod, tmp_path, "d")
    assert redone[0]["reference_s"] != first[0]["reference_s"]  # rendered again (its own seconds) ...
    assert [r["mse_seeds"] for r in redone] == [r["mse_seeds"] for r in first]  # ... to the same image
