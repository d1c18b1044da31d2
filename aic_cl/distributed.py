"""Rendering on a Dask cluster (``dask.distributed``): the only module that imports Dask.

It plugs into the driver from above: :class:`DaskExecutor` is the executor seam's
(:mod:`aic_cl.executor`) Dask side, handed to :func:`aic_cl.driver.render` by
``aic_cl.render(..., client=client)`` and by the CLI; no module below imports this one.

One image (``aic_cl.render(..., client=client)``, ``aic-render --scheduler ADDRESS`` or
``--workers N``):

1. The driver runs every stage that needs all shading points at once: the BVH, the
   shading points, the VPLs and the method's cache (cache points, distributions, CDFs, each
   receiver's mixture).
2. What a tile reads (the scene's triangles, the receivers, the VPLs and the mixture) is
   scattered to every worker once (``client.scatter(..., broadcast=True)``).
3. Image tiles (receiver ranges) are tasks running :func:`aic_cl.tiles.sampled_tile` or
   :func:`aic_cl.tiles.reference_tile`, the functions the local driver calls; the driver
   assembles their float64 / float32 sums.  Random numbers are keyed by pixel and sample,
   so the image is bitwise the local one whatever the tile split, worker or order.
4. A worker builds its OpenCL queue once per process and its Embree BVH once per scene
   geometry (memoised below, never per task), and uploads a render's arrays to its device
   on the first tile of that render.  A worker process renders one tile at a time; its
   tracer uses as many threads as the worker has.

Faults: a worker lost mid-render is Dask's to recover: the scheduler re-runs its tasks
elsewhere (the scattered data lives on every worker), and the image stays the same.

Time budget: with a client, a fixed ``spp`` renders in one round of tile tasks; a
``time_budget`` renders round by round as the local driver does (one pass per round, the
pass growing while it is short), so it is as deterministic as the local budget is (not at
all; give ``spp`` for a reproducible image).

Many renders (frames, sweeps, ``aic-compare --scheduler``): :func:`render_many` submits
whole renders as tasks, each rendered on one worker by the local driver.
"""

from __future__ import annotations

import contextlib
import hashlib
import threading
import time
import uuid
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .errors import SettingsError

__all__ = ["INSTALL_HINT", "require", "connect", "check_client", "DaskExecutor", "render_many", "scatter_nbytes",
           "cache_scatter_nbytes"]

INSTALL_HINT = "pip install 'aic_cl[distributed]'"
#: image tasks per worker thread and round: enough to balance the load and to survive a lost worker
TASKS_PER_THREAD = 4
#: renders (and scene geometries) whose worker-side state a worker keeps
_KEEP = 2


def _dask(what: str = "distributed rendering"):
    try:
        import distributed
    except ImportError:
        raise SettingsError(f"{what} needs Dask's distributed scheduler, which is not installed: "
                            f"{INSTALL_HINT}") from None
    return distributed


def require(what: str = "distributed rendering"):
    """A :class:`SettingsError` saying what to install unless ``dask.distributed`` imports."""
    _dask(what)


# {{{ connecting

@contextlib.contextmanager
def connect(scheduler: str | None = None, workers: int | None = None, timeout: float = 5.0):
    """A ``Client`` of the scheduler at ``scheduler``, or of a new local cluster of
    ``workers`` processes (one thread each); closed (with the local cluster) on exit.

    An unreachable scheduler is a :class:`SettingsError` after ``timeout`` seconds."""
    d = _dask()
    if scheduler is not None:
        try:
            client = d.Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SettingsError(f"--scheduler {scheduler!r}: no Dask scheduler reachable there within "
                                f"{timeout:g} s ({type(exc).__name__})") from None
        with client:
            check_client(client, timeout)
            yield client
        return
    if workers is None or workers < 1:
        raise SettingsError(f"--workers {workers!r} must be at least 1")
    with d.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            d.Client(cluster) as client:
        yield client


def check_client(client, timeout: float = 5.0):
    """A :class:`SettingsError` unless ``client`` is a Dask client with at least one worker."""
    d = _dask()
    if not isinstance(client, d.Client):
        raise SettingsError(f"client must be a dask.distributed.Client, not {type(client).__name__}")
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise SettingsError(f"the Dask scheduler {client.scheduler.address} has no workers "
                            f"({type(exc).__name__} after {timeout:g} s)") from None

# }}}


# {{{ what travels to the workers

@dataclass(frozen=True, repr=False)
class _Shared:
    """One render's worker-side inputs, scattered to every worker once (one Dask key)."""

    token: str
    geometry: str          # digest of positions and triangles: the key of a worker's BVH
    positions: np.ndarray
    triangles: np.ndarray
    receivers: object
    vpls: object
    clamp: object
    features: dict         # the render's kernel features (aic_cl.features): the same builds as locally
    mixture: object        # sampled methods: the Mixture, its table in the host form; None: the reference
    seed: int
    tile_entries: int
    mask: object = None    # the tracer's aic_cl.mask.SurfaceMask (scenes with cut-outs); in the geometry key

    def __repr__(self):
        return f"_Shared({self.token}, receivers={len(self.receivers)}, vpls={len(self.vpls)})"


def _arrays_nbytes(obj) -> int:
    n = sum(int(v.nbytes) for v in vars(obj).values() if isinstance(v, np.ndarray))
    lobes = getattr(obj, "glossy", None)  # receivers' and VPLs' Phong lobes (glossy scenes)
    return n + (_arrays_nbytes(lobes) if lobes is not None and not isinstance(lobes, bool) else 0)


def scatter_nbytes(shared: _Shared) -> int:
    """Bytes of the arrays in ``shared`` (what one worker receives)."""
    n = shared.positions.nbytes + shared.triangles.nbytes + _arrays_nbytes(shared.receivers) \
        + _arrays_nbytes(shared.vpls)
    if shared.mixture is not None:
        m = shared.mixture
        n += m.table.nbytes + _arrays_nbytes(m)
    return int(n)


def cache_scatter_nbytes(cache_points: int, vpls: int, receivers: int, techniques: int = 4, neighbours: int = 3) -> int:
    """Bytes of a sampled method's cache as scattered here, without building it: the CDF
    table (float32 CDFs, ``(cache points + 1) * techniques`` rows of ``vpls``, with guide tables,
    row flags and masses; :class:`aic_cl.cdf_table.CdfTable`) and each receiver's mixture
    (``neighbours`` int32 cache points and float32 weights).  The receivers and VPLs themselves
    are not counted."""
    from .cdf import guide_size

    rows = (cache_points + 1) * techniques  # + the fallback cache point
    table = rows * vpls * 4 + rows * guide_size(vpls) * 4 + rows + rows * 8
    return int(table + receivers * neighbours * (4 + 4) + 2 * techniques * 4)


def _geometry_digest(scene) -> str:
    h = hashlib.sha1(np.ascontiguousarray(scene.positions, np.float32).tobytes())
    h.update(np.ascontiguousarray(scene.triangles, np.int32).tobytes())
    return h.hexdigest()


def _scatter(ex, frame, mixture=None, receivers=None):
    """Scatter ``frame``'s tile inputs to every worker once (``receivers``: the frame's, or
    the same in the order the passes take them); the future."""
    from .sample import mixture_to_host

    client = ex.client
    mask = frame.tracer.mask
    shared = _Shared(token=uuid.uuid4().hex, geometry=_geometry_digest(frame.scene) + ("+mask" if mask is not None else ""),
                     positions=np.ascontiguousarray(frame.scene.positions, np.float32),
                     triangles=np.ascontiguousarray(frame.scene.triangles, np.int32),
                     receivers=frame.receivers if receivers is None else receivers,
                     vpls=frame.vpls, clamp=frame.clamp,
                     features=dict(frame.device_vpls.features), mixture=None if mixture is None else mixture_to_host(mixture),
                     seed=frame.settings.seed, tile_entries=frame.settings.tile_entries, mask=mask)
    with frame.stage("scatter"):
        t0 = time.perf_counter()
        fut = client.scatter(shared, broadcast=True, hash=False)
        seconds = time.perf_counter() - t0
    nthreads = client.nthreads()
    ex.info = {"scheduler": client.scheduler.address, "workers": len(nthreads), "threads": sum(nthreads.values()),
               "scatter_bytes": scatter_nbytes(shared), "scatter_s": seconds, "tasks": 0, "worker_stages": {}}
    ex.state = (shared.token, fut)
    return fut


# }}}


# {{{ worker side

_LOCK = threading.Lock()
_TRACERS: OrderedDict = OrderedDict()   # geometry digest -> Tracer
_WORKS: OrderedDict = OrderedDict()     # render token -> TileWork


def _threads() -> int:
    try:
        return max(1, int(_dask().get_worker().state.nthreads))
    except ValueError:  # not inside a worker (a task run in the driver's process)
        return 1


def _work(shared: _Shared):
    """This process's :class:`aic_cl.tiles.TileWork` of a render (call with ``_LOCK`` held)."""
    from . import opencl
    from .contrib import DeviceVPLs
    from .embree import Tracer
    from .tiles import TileWork

    if shared.token in _WORKS:
        _WORKS.move_to_end(shared.token)
        return _WORKS[shared.token]
    tracer = _TRACERS.pop(shared.geometry, None)
    if tracer is None:
        tracer = Tracer(shared.positions, shared.triangles, threads=_threads(), mask=shared.mask)
    _TRACERS[shared.geometry] = tracer
    while len(_TRACERS) > _KEEP:
        old = _TRACERS.popitem(last=False)[1]
        for token in [t for t, w in _WORKS.items() if w.tracer is old]:
            del _WORKS[token]  # rebuilt, with a new tracer, if a task of that render comes again
        old.close()
    queue = opencl.get_queue(opencl.get_context())
    w = TileWork(queue=queue, tracer=tracer, receivers=shared.receivers, vpls=shared.vpls,
                 device_vpls=DeviceVPLs(queue, shared.vpls, shared.clamp, shared.features), seed=shared.seed,
                 tile_entries=shared.tile_entries)
    if shared.mixture is not None:
        w.upload_mixture(shared.mixture)
    _WORKS[shared.token] = w
    while len(_WORKS) > _KEEP:
        _WORKS.popitem(last=False)
    return w


def _timed(fn, shared: _Shared, *args):
    from .instruments import Instruments

    inst = Instruments()
    with _LOCK:
        with inst.stage("setup"):
            w = _work(shared)
        w.instruments = inst
        sums, rays, *peak = fn(w, *args)  # sampled tiles add each receiver's largest estimate
    return sums, rays, inst.seconds, (peak[0] if peak else None)


def _sampled_task(shared: _Shared, i0: int, count: int, passes):
    from .tiles import sampled_tile
    return _timed(sampled_tile, shared, i0, count, passes)


def _reference_task(shared: _Shared, i0: int, count: int):
    from .tiles import reference_tile
    return _timed(reference_tile, shared, i0, count)


def _forget(token: str):
    with _LOCK:
        _WORKS.pop(token, None)

# }}}


# {{{ driver side

def _on_tile_done(done: int, total: int):
    """Called by the driver after each finished tile task (a seam for the fault tests)."""


def _tiles(ex, n: int) -> list[tuple[int, int]]:
    threads = max(1, ex.info["threads"])
    rows = max(1, -(-n // (TASKS_PER_THREAD * threads)))
    return [(i0, min(rows, n - i0)) for i0 in range(0, n, rows)]


def _run(ex, frame, task, fut, n: int, width: int, dtype, args=(), name="tiles"):
    """Submit ``task(shared, i0, count, *args)`` per tile and assemble the (n, width) sums
    and, from sampled tiles, the (n,) largest estimates (None from the reference's)."""
    d = _dask()
    client, info = ex.client, ex.info
    tiles = _tiles(ex, n)
    rnd = info.setdefault("rounds", 0)
    info["rounds"] = rnd + 1
    token = ex.state[0]
    out = np.zeros((n, width), dtype)
    peaks = None
    with frame.stage("tiles"):
        futures = {client.submit(task, fut, i0, cnt, *args, key=f"aic-{name}-{token}-{rnd}-{i0}"): (i0, cnt)
                   for i0, cnt in tiles}
        for k, f in enumerate(d.as_completed(list(futures))):
            sums, rays, stages, peak = f.result()
            i0, cnt = futures.pop(f)
            out[i0:i0 + cnt] = sums
            if peak is not None:
                peaks = np.zeros(n, np.float32) if peaks is None else peaks
                peaks[i0:i0 + cnt] = peak
            ex.remote_rays["shadow"] = ex.remote_rays.get("shadow", 0) + rays
            ws = info["worker_stages"]
            for s, v in stages.items():
                ws[s] = ws.get(s, 0.0) + v
            f.release()
            _on_tile_done(k + 1, len(tiles))
    info["tasks"] += len(tiles)
    return out, peaks


class DaskExecutor:
    """A render's tiles as tasks of ``client`` (a ``dask.distributed.Client`` with workers,
    checked here): the executor seam's Dask side (:mod:`aic_cl.executor`).

    With a fixed ``spp`` the passes render in one round of tile tasks (``whole_plan``);
    its ``stats()`` is the sidecar's ``distributed`` entry.  One executor serves one
    render at a time."""

    whole_plan = True

    def __init__(self, client, timeout: float = 5.0):
        check_client(client, timeout)
        self.client = client
        self.state = None        # (token, future) of the scattered inputs of the render in hand
        self.info = None         # the sidecar's "distributed" entry of that render
        self.remote_rays: dict = {}

    def __repr__(self):
        return f"DaskExecutor({self.client.scheduler.address})"

    def reference(self, frame) -> np.ndarray:
        """The all-VPL reference with its tiles as tasks: (n, 3) float32."""
        self.remote_rays = {}
        fut = _scatter(self, frame)
        return _run(self, frame, _reference_task, fut, len(frame.receivers), 3, np.float32, (), "reference")[0]

    def sampled_rounds(self, frame, mix, receivers):
        """Scatter the render's inputs (``receivers`` and ``mix`` in the passes' order); a
        function ``passes -> ((n, 3) float64 sums, (n,) largest estimates)`` that runs one
        round of tile tasks."""
        self.remote_rays = {}
        fut = _scatter(self, frame, mix, receivers)
        n = len(frame.receivers)
        def run_round(passes):
            sums, peak = _run(self, frame, _sampled_task, fut, n, 3, np.float64, (list(passes),), "sampled")
            return sums, (np.zeros(n, np.float32) if peak is None else peak)
        return run_round

    def release(self, frame=None):
        """Forget the render's scattered inputs, here and on the workers."""
        if self.state is None:
            return
        (token, fut), self.state = self.state, None
        fut.release()
        self.client.run(_forget, token, on_error="ignore")

    def rays(self) -> dict:
        return dict(self.remote_rays)

    def stats(self) -> dict:
        return {} if self.info is None else {"distributed": self.info}


def _render_task(scene, method, settings):
    from .driver import render
    return render(scene, method=method, settings=settings)


def render_many(client, scene, runs) -> list:
    """Render ``runs`` (``(method, RenderSettings)`` pairs; frames, seeds or a parameter sweep)
    as Dask tasks, one whole render per task on one worker; the :class:`RenderResult` s in order.

    The scene is scattered once; each worker builds its kernels on its first render."""
    check_client(client)
    runs = list(runs)
    fut = client.scatter(scene, broadcast=True, hash=False)
    try:
        futures = [client.submit(_render_task, fut, m, s, pure=False) for m, s in runs]
        return client.gather(futures)
    finally:
        fut.release()

# }}}
