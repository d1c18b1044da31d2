#!/usr/bin/env python
"""Peak memory of cache generation against the cache table's size, up to 10^5 VPLs x 10^4 cache points.

    python scripts/bench/bench_memory.py [--sizes 10000x1000,100000x1000,100000x10000] [--method ic]
        [--res 128x96] [--sampler techniques|mixture]

Each size ``VPLSxCACHE_POINTS`` runs in a fresh process (so peaks do not carry over):
the bundled Cornell box at ``--res`` (128 x 96: 12,288 shading points, enough for 10^4
cache points), the shared stages and ``--method``'s cache.  Printed per size: the table's bytes
(with ``--sampler techniques``, 16 per (cache point, VPL): four techniques' float32 CDFs;
with ``mixture``, 4: one, :class:`aic_cl.cdf_table.CdfTable`; plus the guide tables)
and its device buffers, the process's peak resident memory, the peak over the table (the
working set the tiles bound: ray batches, one tile of weights, the scene, the pyopencl
pools) and peak / table, the seconds and rays of the cache stages
(:data:`aic_cl.stages.CACHE`, from the frame's :class:`aic_cl.instruments.Instruments`).
The OpenCL device is the CPU, so device buffers are resident host memory and are in the
peak.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys

from _bench import parse_res, smoke


def child(vpls: int, cache_points: int, method: str, width: int, height: int, sampler: str = "techniques"):
    """One size in this process: a JSON line of the table's size, the peak and the cache's cost."""
    import aic_cl
    from aic_cl.frame import prepare_frame
    from aic_cl.instruments import Instruments
    from aic_cl.methods import get_method
    from aic_cl.settings import RenderSettings
    from aic_cl.stages import CACHE

    scene = aic_cl.load_scene(aic_cl.bundled_scene())
    s = RenderSettings(width=width, height=height, vpls=vpls, cache_points=cache_points, spp=1, quiet=True,
                       sampler=sampler)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    inst = Instruments()
    job = prepare_frame(scene, s, instruments=inst)
    try:
        t = get_method(method).cache(job).mixture.table
    finally:
        job.close()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out = {"vpls": len(job.vpls), "cache_points": t.cache_points, "table_bytes": t.nbytes, "banks": len(t.banks),
           "peak_bytes": peak * 1024, "start_bytes": base * 1024,
           "cache_s": sum(inst.seconds.get(k, 0.0) for k in CACHE),
           "cache_rays": sum(inst.rays.get(k, 0) for k in CACHE), "stages": inst.seconds}
    print(json.dumps(out))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="10000x1000,100000x1000,100000x10000")
    ap.add_argument("--method", default="ic")
    ap.add_argument("--res", default="128x96")
    ap.add_argument("--sampler", default="techniques", choices=("techniques", "mixture"))
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    w, h = parse_res(args.res)
    if args.child:
        v, c = parse_res(args.child)
        child(v, c, args.method, w, h, args.sampler)
        return 0
    GiB = 2.0**30
    print(f"bundled Cornell box at {w}x{h}, {args.method}, sampler {args.sampler}, each size in a fresh process")
    print(f"{'VPLs':>8} {'cache_points':>8} {'table GiB':>10} {'banks':>6} {'peak GiB':>9} {'peak - table':>13} "
          f"{'peak/table':>11} {'cache s':>8} {'cache rays':>12}")
    for size in args.sizes.split(","):
        r = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", size, "--method", args.method,
                            "--res", args.res, "--sampler", args.sampler], capture_output=True, text=True)
        if r.returncode:
            print(f"{size}: failed: {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else r.returncode}")
            continue
        d = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"{d['vpls']:>8,} {d['cache_points']:>8,} {d['table_bytes'] / GiB:>10.2f} {d['banks']:>6} "
              f"{d['peak_bytes'] / GiB:>9.2f} {(d['peak_bytes'] - d['table_bytes']) / GiB:>13.2f} "
              f"{d['peak_bytes'] / d['table_bytes']:>11.2f} {d['cache_s']:>8.1f} {d['cache_rays']:>12,}")
    return 0


def test_smoke(capsys):
    for sampler in ("techniques", "mixture"):
        out = smoke(main, ["--sizes", "64x8", "--res", "16x16", "--sampler", sampler], capsys, "peak GiB", "peak/table",
                    f"sampler {sampler}")
        assert "failed" not in out, out


if __name__ == "__main__":
    sys.exit(main())
