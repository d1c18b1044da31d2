"""What the benchmarks share: scene names, sizes, best-of timing and the smoke run.

Importable as ``_bench`` because a script's own folder is on ``sys.path``, both when it
runs (``python scripts/bench/bench_kernels.py``) and when pytest collects it (setup.cfg's
``testpaths`` and ``python_files``; pytest's default ``prepend`` import mode puts the
folder of a test file without ``__init__.py`` on ``sys.path``).
"""

import os
import time

#: the checkout's root (this file is in scripts/bench/)
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def scene_path(name: str | None = None) -> str:
    """A scene file for a benchmark's argument: a path as given, else the checkout's
    ``scenes/NAME/scene.xml``, else a scene shipped in the package (``None``: the bundled
    Cornell box).  A name found nowhere is returned as it is, for the loader to report."""
    import aic_cl
    from aic_cl.errors import SceneError

    if name is None:
        return aic_cl.bundled_scene()
    if os.path.isfile(name):
        return name
    here = os.path.join(ROOT, "scenes", name, "scene.xml")
    if os.path.isfile(here):
        return here
    try:
        return aic_cl.bundled_scene(name)
    except SceneError:
        return name


def parse_res(text: str) -> tuple[int, int]:
    """``"WxH"`` as ``(W, H)``."""
    w, h = (int(x) for x in text.lower().split("x"))
    return w, h


def best(fn, repeat: int) -> float:
    """Best wall seconds of ``repeat`` calls of ``fn``."""
    t = float("inf")
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        fn()
        t = min(t, time.perf_counter() - t0)
    return t


def best_interleaved(fns: dict, repeat: int) -> dict:
    """Best wall seconds of each callable, calling them in turn ``repeat`` times, so drifts
    of the machine's speed touch every one of them alike."""
    out = {k: float("inf") for k in fns}
    for _ in range(max(1, repeat)):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            out[k] = min(out[k], time.perf_counter() - t0)
    return out


def smoke(main, argv: list, capsys, *expected: str) -> str:
    """Run a benchmark's ``main(argv)`` (tiny arguments) as a test: it must return 0 (or
    None) and print every string of ``expected``; returns what it printed."""
    rc = main(argv)
    out = capsys.readouterr().out
    assert rc in (0, None), out
    for text in expected:
        assert text in out, f"{text!r} not printed:\n{out}"
    return out
