// rays.h: writing one shadow ray for Embree (used by cl/rays.cl and by the sampling kernel,
// cl/sample.cl, which writes each sample's ray as it draws it).
//
// A shadow ray runs from a receiver's ray_origin a to a VPL's ray_target b (both already
// pushed off their surfaces, see aic_cl/embree.py), stopping eps short of b:
//   d = b - a, dist = |d|, dir = d / dist, tfar = dist - eps
// in float32 with the same operations, in the same order, as Tracer.visible, so a batch
// built here traces exactly the rays Tracer.visible would trace; contraction into fused
// multiply-adds is off inside these functions whatever the including file says.  Pairs that
// need no ray get tfar = -1: Embree rejects a ray with tfar < tnear = 0 before traversal and
// reports it free.  Ends closer than eps (dist <= eps) count as visible, as in
// Tracer.visible, so they also get tfar = -1.  Outputs are (n, 3) origins and directions and
// (n,) tfar, the layout embreex takes without a copy.
//
// AIC_DIRECTIONAL_VPLS: a VPL at infinity (vdir[j] != 0) has no position; its ray ends at
// b = a + far * n_j (n_j its unit normal, pointing at the light; far = VPLs.far).
#ifndef AIC_RAYS_H
#define AIC_RAYS_H

inline void write_ray(const size_t o, const float3 a, const float3 b, const float eps, const int wanted,
                      __global float *restrict org, __global float *restrict dir, __global float *restrict tfar)
{
#pragma OPENCL FP_CONTRACT OFF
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
#pragma OPENCL FP_CONTRACT OFF
    return vdir[j] ? a + far * load3(vnormal, j) : load3(target, j);
}
#define RAY_END(j, a) ray_end(target, (j), (a), vdir, vnormal, far)
#else
#define RAY_END_ARGS
#define RAY_END(j, a) load3(target, (j))
#endif

#endif
