// rays.cl: shadow-ray batches for Embree, built on the device (launchers in aic_cl/rays.py).
// The rays, their arithmetic and the VPLs at infinity are described in cl/rays.h.

#pragma OPENCL FP_CONTRACT OFF  // no fused multiply-add: the rays must equal the host's, bit for bit

#include "args.h"
#include "rays.h"

// Index space (m, n): VPL j = get_global_id(0), receiver i = get_global_id(1) of a tile;
// ray (i * m + j) is wanted where lum[i * m + j] > 0.
__kernel void pair_rays(const int n, const int m, const float eps,
                        __global const float *restrict origin, __global const float *restrict target,
                        __global const float *restrict lum,
                        __global float *restrict org, __global float *restrict dir, __global float *restrict tfar
                        RAY_END_ARGS)
{
    const int j = get_global_id(0);
    const int i = get_global_id(1);
    if (j >= m || i >= n)
        return;
    const size_t o = (size_t)i * m + j;
    // by components: the work-group loop vectorises (cl/fmath.h)
    const float ax = origin[3 * (size_t)i + 0], ay = origin[3 * (size_t)i + 1], az = origin[3 * (size_t)i + 2];
    write_ray_s(o, ax, ay, az, RAY_END_C(j, 0, ax), RAY_END_C(j, 1, ay), RAY_END_C(j, 2, az), eps, lum[o] > 0.0f,
                org, dir, tfar);
}

// Index space (count * samples): sample o of receiver i0 + o / samples drew VPL vpl[o] (-1: none).
__kernel void sample_rays(const int i0, const int count, const int samples, const float eps,
                          __global const float *restrict origin, __global const float *restrict target,
                          __global const int *restrict vpl,
                          __global float *restrict org, __global float *restrict dir, __global float *restrict tfar
                          RAY_END_ARGS)
{
    const int o = get_global_id(0);
    if (o >= count * samples)
        return;
    const int j = vpl[o];
    const size_t i = (size_t)(i0 + o / samples), jj = (size_t)(j >= 0 ? j : 0);
    const float ax = origin[3 * i + 0], ay = origin[3 * i + 1], az = origin[3 * i + 2];
    write_ray_s((size_t)o, ax, ay, az, RAY_END_C(jj, 0, ax), RAY_END_C(jj, 1, ay), RAY_END_C(jj, 2, az), eps, j >= 0,
                org, dir, tfar);
}
