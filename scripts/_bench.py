"""Timing helpers the benchmark scripts share (importable because a script's own folder is
on ``sys.path`` when it runs)."""

import time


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
