// rays.cl: shadow-ray batches for Embree, built on the device (launchers in aic_cl/rays.py).
//
// A shadow ray runs from a receiver's ray_origin a to a VPL's ray_target b (both already
// pushed off their surfaces, see aic_cl/embree.py), stopping eps short of b:
//   d = b - a, dist = |d|, dir = d / dist, tfar = dist - eps
// in float32 with the same operations, in the same order, as Tracer.visible, so a batch
// built here traces exactly the rays Tracer.visible would trace.  Pairs that need no ray
// get tfar = -1: Embree rejects a ray with tfar < tnear = 0 before traversal and reports
// it free.  Ends closer than eps (dist <= eps) count as visible, as in Tracer.visible, so
// they also get tfar = -1.  Outputs are (n, 3) origins and directions and (n,) tfar, the
// layout embreex takes without a copy.
//
// AIC_DIRECTIONAL_VPLS: a VPL at infinity (vdir[j] != 0) has no position; its ray ends at
// b = a + far * n_j (n_j its unit normal, pointing at the light; far = VPLs.far).

#pragma OPENCL FP_CONTRACT OFF  // no fused multiply-add: the rays must equal the host's, bit for bit

inline void write_ray(const size_t o, const float3 a, const float3 b, const float eps, const int wanted,
                      __global float *restrict org, __global float *restrict dir, __global float *restrict tfar)
{
    float3 d = b - a;
    float dd = d.x * d.x + d.y * d.y;
    dd = dd + d.z * d.z;
    const float dist = sqrt(dd);
    const int ok = wanted && dist > eps;
    const float inv = ok ? dist : 1.0f;
    org[3 * o + 0] = a.x;
    org[3 * o + 1] = a.y;
    org[3 * o + 2] = a.z;
    dir[3 * o + 0] = d.x / inv;
    dir[3 * o + 1] = d.y / inv;
    dir[3 * o + 2] = d.z / inv;
    tfar[o] = ok ? dist - eps : -1.0f;
}

inline float3 load3(__global const float *restrict p, const size_t i)
{
    return (float3)(p[3 * i + 0], p[3 * i + 1], p[3 * i + 2]);
}

#ifdef AIC_DIRECTIONAL_VPLS
#define RAY_END_ARGS , __global const uchar *restrict vdir, __global const float *restrict vnormal, const float far
inline float3 ray_end(__global const float *restrict target, const size_t j, const float3 a,
                      __global const uchar *restrict vdir, __global const float *restrict vnormal, const float far)
{
    return vdir[j] ? a + far * load3(vnormal, j) : load3(target, j);
}
#define RAY_END(j, a) ray_end(target, (j), (a), vdir, vnormal, far)
#else
#define RAY_END_ARGS
#define RAY_END(j, a) load3(target, (j))
#endif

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
    const float3 a = load3(origin, i);
    write_ray(o, a, RAY_END(j, a), eps, lum[o] > 0.0f, org, dir, tfar);
}

// Index space (count * spp): sample o of receiver i0 + o / spp drew VPL vpl[o] (-1: none).
__kernel void sample_rays(const int i0, const int count, const int spp, const float eps,
                          __global const float *restrict origin, __global const float *restrict target,
                          __global const int *restrict vpl,
                          __global float *restrict org, __global float *restrict dir, __global float *restrict tfar
                          RAY_END_ARGS)
{
    const int o = get_global_id(0);
    if (o >= count * spp)
        return;
    const int j = vpl[o];
    const float3 a = load3(origin, (size_t)(i0 + o / spp));
    write_ray((size_t)o, a, RAY_END((size_t)(j >= 0 ? j : 0), a), eps, j >= 0, org, dir, tfar);
}
