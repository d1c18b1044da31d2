#!/usr/bin/env python
"""Peak memory of cache generation against the cache table's size, up to 10^5 VPLs x 10^4 cache points.

    python scripts/bench_memory.py [--sizes 10000x1000,100000x1000,100000x10000] [--method ic]

Each size ``VPLSxCACHE_POINTS`` runs in a fresh process (so peaks do not carry over):
the bundled Cornell box at 128 x 96 (12,288 shading points, enough for 10^4 records),
``--method`` with 1 sample per pixel.  Printed per size: the table's bytes (16 per
(record, VPL): four techniques' float32 CDFs, :class:`aic_cl.cdf_table.CdfTable`) and its
device buffers, the process's peak resident memory, the peak over the table (the working
set the tiles bound: ray batches, one tile of weights, the scene, the pyopencl pools),
cache-generation seconds and rays.  The OpenCL device is the CPU, so device buffers are
resident host memory and are in the peak.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time


def child(vpls: int, cache_points: int, method: str):
    import aic_cl
    from aic_cl.methods import get_method
    from aic_cl.render import start_job
    from aic_cl.settings import RenderSettings

    scene = aic_cl.load_scene(aic_cl.bundled_scene())
    s = RenderSettings(width=128, height=96, vpls=vpls, cache_points=cache_points, spp=1, quiet=True)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    job = start_job(scene, s)
    mix = get_method(method).prepare(job)
    secs = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t = mix.table
    out = {"vpls": len(job.vpls), "records": t.records, "table_bytes": t.nbytes, "banks": len(t.banks),
           "peak_bytes": peak * 1024, "start_bytes": base * 1024, "seconds": secs, "rays": dict(job.tracer.rays),
           "stages": job.stages}
    job.tracer.close()
    print(json.dumps(out))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="10000x1000,100000x1000,100000x10000")
    ap.add_argument("--method", default="ic")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        v, c = (int(x) for x in args.child.split("x"))
        child(v, c, args.method)
        return 0
    GiB = 2.0**30
    print(f"{'VPLs':>8} {'records':>8} {'table GiB':>10} {'banks':>6} {'peak GiB':>9} {'peak - table':>13} "
          f"{'cache s':>8} {'cache rays':>12}")
    for size in args.sizes.split(","):
        r = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", size, "--method", args.method],
                           capture_output=True, text=True)
        if r.returncode:
            print(f"{size}: failed: {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else r.returncode}")
            continue
        d = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"{d['vpls']:>8,} {d['records']:>8,} {d['table_bytes'] / GiB:>10.2f} {d['banks']:>6} "
              f"{d['peak_bytes'] / GiB:>9.2f} {(d['peak_bytes'] - d['table_bytes']) / GiB:>13.2f} "
              f"{d['seconds']:>8.1f} {d['rays'].get('cache', 0):>12,}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
