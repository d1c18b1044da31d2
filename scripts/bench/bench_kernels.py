#!/usr/bin/env python
"""Every OpenCL stage against its numpy twin on the same data, and against memory bandwidth.

    python scripts/bench/bench_kernels.py [SCENE] [--res 256x192] [--vpls N] [--cache-points N]
        [--repeat 3] [--copy-mib 256]

The data are a real job's: the scene's shading points and VPLs, and the ``ic`` cache
(its cache points, one tile of their weights, its CDF table, the receivers' mixtures).  Each
stage runs on the same inputs as OpenCL (the launcher, host transfers included: what a
render pays) and as its numpy twin, best of ``--repeat`` each, interleaved.  Twins that
loop in Python per sample (``sample_vpls``) are timed on a slice and scaled to the full
count; the table says so.

Where the build takes four VPLs per work-item (``aic_cl.contrib.quad_build``), the scalar
contribution kernels are timed beside them (note "the scalar kernel").

Printed per stage: size, OpenCL ms, numpy ms, speed-up (numpy / OpenCL, target >= 1),
the bytes the stage must move at least (inputs read + outputs written, once) over the
OpenCL time, and that as a fraction of this machine's copy bandwidth measured in the same
run (``np.copyto`` of ``--copy-mib`` MiB: bytes read + written per second).  Kernels that
gather at random (``sample_vpls``) or compute more than they move sit far from the
bandwidth line by nature; the column says how far.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

import aic_cl
from aic_cl import contrib, opencl, rays as rays_mod
from aic_cl.cache import alpha_max_premultiply, alpha_max_premultiply_np, nearest_cache_points
from aic_cl.cache.distributions import technique_weight_tiles
from aic_cl.cache.weights import clarberg_weights, clarberg_weights_np, interpolation_l1, interpolation_l1_np
from aic_cl.cdf import CdfTable, build_cdfs, build_cdfs_np, guide_np
from aic_cl.methods import get_method
from aic_cl.frame import prepare_frame
from aic_cl.sample import (DeviceMixture, DeviceReceivers, accumulate, accumulate_np, sample_pass, sample_vpls,
                           sample_vpls_np)
from aic_cl.settings import RenderSettings
from _bench import best, parse_res, scene_path, smoke


def copy_bandwidth(mib: int, repeat=5) -> float:
    """Bytes read + written per second by ``np.copyto`` of ``mib`` MiB."""
    a = np.ones(mib << 18, np.float32)
    b = np.empty_like(a)
    np.copyto(b, a)
    return 2 * a.nbytes / best(lambda: np.copyto(b, a), repeat)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default=None)
    ap.add_argument("--res", default="256x192")
    ap.add_argument("--vpls", type=int, default=None)
    ap.add_argument("--cache-points", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--copy-mib", type=int, default=256, help="array size of the copy-bandwidth yardstick")
    args = ap.parse_args(argv)

    path = scene_path(args.scene)
    scene = aic_cl.load_scene(path)
    w, h = parse_res(args.res)
    over = {"width": w, "height": h, "quiet": True, "spp": 8}
    if args.vpls:
        over["vpls"] = args.vpls
    if args.cache_points:
        over["cache_points"] = args.cache_points
    job = prepare_frame(scene, RenderSettings(**over))
    q, rec, vpls, dv, clamp = job.queue, job.receivers, job.vpls, job.device_vpls, job.clamp
    n, m = len(rec), len(vpls)
    cache = get_method("ic").cache(job)
    cache_points, mix = cache.cache_points, cache.mixture
    R = len(cache_points)
    tile_rows = max(1, job.settings.tile_entries // m)
    tile = rec.take(slice(0, min(tile_rows, n)))
    nt = len(tile)
    bw = copy_bandwidth(args.copy_mib)
    rows = []

    def add(name, size, f_cl, f_np, nbytes, np_scale=1.0, note=""):
        f_cl()  # build and warm
        t_cl = best(f_cl, args.repeat)
        t_np = best(f_np, max(1, min(args.repeat, 2))) * np_scale if callable(f_np) else f_np
        rows.append((name, size, t_cl, t_np, nbytes, note))
        return t_np

    quad = contrib.quad_build(dv)  # four VPLs per work-item; the scalar kernels timed beside them

    # contributions (a reference tile: tile_entries pairs)
    t_np = add("contrib_lum", f"{nt}x{m}", lambda: contrib.contrib_lum(q, tile, dv),
               lambda: contrib.contrib_lum_np(tile, vpls, clamp), 4 * nt * m, note="contrib_lum4" if quad else "")
    if quad:
        add("contrib_lum", f"{nt}x{m}", lambda: contrib.contrib_lum(q, tile, dv, quad=False), t_np, 4 * nt * m,
            note="the scalar kernel")
    vis = (np.random.default_rng(0).random((nt, m)) < 0.7).astype(np.uint8)
    add("contrib_visible_sum", f"{nt}x{m}", lambda: contrib.contrib_visible_sum(q, tile, dv, vis),
        lambda: contrib.contrib_visible_sum_np(tile, vpls, clamp, vis), nt * m)
    rad = np.full(nt, 0.05 * scene.extent, np.float32)
    t_np = add("contrib_bound_lum", f"{nt}x{m}", lambda: contrib.contrib_bound_lum(q, tile, rad, dv),
               lambda: contrib.contrib_bound_lum_np(tile, rad, vpls, clamp), 4 * nt * m,
               note="contrib_bound_lum4" if quad else "")
    if quad:
        add("contrib_bound_lum", f"{nt}x{m}", lambda: contrib.contrib_bound_lum(q, tile, rad, dv, quad=False), t_np,
            4 * nt * m, note="the scalar kernel")

    # shadow-ray batches
    lum = contrib.contrib_lum(q, tile, dv)
    add("pair_rays", f"{nt}x{m}", lambda: job.rays.pairs(tile.ray_origin, lum),
        lambda: rays_mod.pair_rays_np(tile.ray_origin, vpls.ray_target, lum, job.tracer.eps), 32 * nt * m)
    dr, dm = DeviceReceivers(q, rec), DeviceMixture(q, mix)
    job.rays.set_origins(rec.ray_origin)
    spp = 8
    cnt = min(n, max(1, job.settings.tile_entries // spp))
    j, est = sample_vpls(q, dr, dv, dm, 0, cnt, spp, 0, 1)
    add("sample_rays", f"{cnt}x{spp}", lambda: job.rays.samples(0, j),
        lambda: rays_mod.sample_rays_np(rec.ray_origin, vpls.ray_target, 0, j, job.tracer.eps), 32 * cnt * spp)

    # cache distributions: one tile of cache points
    r0, wt = next(technique_weight_tiles(job, cache_points))
    rt = len(wt)
    alpha = np.asarray(job.settings.alpha) * np.asarray(job.settings.technique_fractions)
    add("alpha_max_premultiply", f"{rt}x4x{m}", lambda: alpha_max_premultiply(q, wt, alpha).get(),
        lambda: alpha_max_premultiply_np(wt, alpha), 2 * wt.nbytes)
    part = alpha_max_premultiply_np(wt, alpha).reshape(rt * 4, m)
    add("build_cdfs", f"{rt * 4}x{m}", lambda: build_cdfs(q, part), lambda: build_cdfs_np(part), 3 * part.nbytes)
    table = build_cdfs(q, part)
    cdf_host = table.cdf.get()
    add("cdf_guide", f"{rt * 4}x{table.guide_size}",
        lambda: opencl.run(q, "cdf", "cdf_guide", rt * 4, rt * 4, m, table.guide_size, table.cdf, table.guide).wait(),
        lambda: guide_np(cdf_host, table.guide_size), part.nbytes + 4 * rt * 4 * table.guide_size)
    big = CdfTable.allocate(q, rt, 4, m)
    add("interleave_into", f"{rt}x4x{m}", lambda: (big.set_cache_points(q, 0, table), q.finish()),
        lambda: np.ascontiguousarray(part.reshape(rt, 4, m).transpose(0, 2, 1)), 2 * part.nbytes)

    # sampling and accumulation (one pass of spp samples over a tile of receivers)
    sub = min(cnt, 64)
    cdf_rows = mix.table.get()[1]
    add("sample_vpls", f"{cnt}x{spp}", lambda: sample_vpls(q, dr, dv, dm, 0, cnt, spp, 0, 1),
        lambda: sample_vpls_np(rec, vpls, mix, cdf_rows, clamp, 0, sub, spp, 0, 1), 16 * cnt * spp,
        np_scale=cnt / sub, note=f"twin timed on {sub} receivers, scaled")
    add("sample_pass", f"{cnt}x{spp}", lambda: sample_pass(q, dr, dv, dm, job.rays, 0, cnt, spp, 0, 1).release(),
        lambda: rays_mod.sample_rays_np(rec.ray_origin, vpls.ray_target, 0,
                                        sample_vpls_np(rec, vpls, mix, cdf_rows, clamp, 0, sub, spp, 0, 1)[0], job.tracer.eps),
        44 * cnt * spp, np_scale=cnt / sub, note=f"sample_vpls with its rays; twin timed on {sub} receivers, scaled")
    visb = j >= 0
    add("accumulate", f"{cnt}x{spp}", lambda: accumulate(q, visb, est), lambda: accumulate_np(visb, est),
        13 * cnt * spp + 12 * cnt)

    # interpolation weights and the insertion criterion
    nb, dist = nearest_cache_points(rec, cache_points.receivers, job.settings.neighbours, scene.extent)
    d_max = 2.0 * float(np.median(cache_points.radius))
    add("clarberg_weights", f"{n}x{nb.shape[1]}", lambda: clarberg_weights(q, rec, cache_points.receivers, nb, d_max),
        lambda: clarberg_weights_np(rec, cache_points.receivers, nb, d_max), n * nb.shape[1] * 8 + 24 * n)
    f_rows = wt[:, 0] / np.maximum(wt[:, 0].sum(axis=1, keepdims=True), 1e-30)
    rnb, _ = nearest_cache_points(cache_points.receivers.take(slice(0, rt)), cache_points.receivers.take(slice(0, rt)),
                             job.settings.neighbours, scene.extent)
    rnw = np.full(rnb.shape, 1.0 / rnb.shape[1], np.float32)
    add("interpolation_l1", f"{rt}x{m}", lambda: interpolation_l1(q, f_rows, rnb, rnw),
        lambda: interpolation_l1_np(f_rows, rnb, rnw), f_rows.nbytes)
    job.close()

    print(f"scene {path}: {w}x{h}, {m:,} VPLs, {R:,} cache points; copy bandwidth {bw / 1e9:.1f} GB/s "
          f"(read + write); {os.cpu_count()} cores")
    print(f"  {'stage':<22}{'size':>16}{'OpenCL ms':>11}{'numpy ms':>11}{'speed-up':>10}{'GB/s':>8}{'of bw':>7}")
    slow = []
    for name, size, t_cl, t_np, nbytes, note in rows:
        print(f"  {name:<22}{size:>16}{t_cl * 1e3:11.2f}{t_np * 1e3:11.2f}{t_np / t_cl:10.1f}"
              f"{nbytes / t_cl / 1e9:8.2f}{nbytes / t_cl / bw:7.1%}" + (f"   ({note})" if note else ""))
        if t_np < t_cl:
            slow.append(name)
    print(f"  target: every stage at least as fast as its twin: {'met' if not slow else 'not met: ' + ', '.join(slow)}")
    return 0


def test_smoke(capsys):
    smoke(main, ["--res", "32x24", "--vpls", "64", "--cache-points", "16", "--repeat", "1", "--copy-mib", "16"],
          capsys, "copy bandwidth", "contrib_lum", "sample_pass", "interpolation_l1", "target: every stage")


if __name__ == "__main__":
    sys.exit(main())
