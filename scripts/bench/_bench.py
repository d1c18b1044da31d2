"""Helpers the benchmark scripts share (timing, scene names) (importable because a script's own folder is
on ``sys.path`` when it runs)."""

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


def best_interleaved(fns: dict, repeat: int) -> dict:
    """Best wall seconds of each callable, calling them in turn ``repeat`` times, so drifts
    of the machine's speed touch every one of them alike."""
    best = {k: float("inf") for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            best[k] = min(best[k], time.perf_counter() - t0)
    return best
