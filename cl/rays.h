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

#include "args.h"
#include "fmath.h"

inline void write_ray_s(const size_t o, const float ax, const float ay, const float az, const float bx,
                        const float by, const float bz, const float eps, const int wanted,
                        __global float *restrict org, __global float *restrict dir, __global float *restrict tfar)
{
#pragma OPENCL FP_CONTRACT OFF
    const float dx = bx - ax, dy = by - ay, dz = bz - az;
    float dd = dx * dx + dy * dy;
    dd = dd + dz * dz;
    const float dist = aic_sqrt(dd);
    const int ok = wanted && dist > eps;
    const float inv = ok ? dist : 1.0f;
    org[3 * o + 0] = ax;
    org[3 * o + 1] = ay;
    org[3 * o + 2] = az;
    dir[3 * o + 0] = dx / inv;
    dir[3 * o + 1] = dy / inv;
    dir[3 * o + 2] = dz / inv;
    tfar[o] = ok ? dist - eps : -1.0f;
}

// The same from float3 ends (write_ray_s takes the components: the form of the dense
// kernels, whose work-group loop does not vectorise over float3 values, cl/fmath.h)
inline void write_ray(const size_t o, const float3 a, const float3 b, const float eps, const int wanted,
                      __global float *restrict org, __global float *restrict dir, __global float *restrict tfar)
{
    write_ray_s(o, a.x, a.y, a.z, b.x, b.y, b.z, eps, wanted, org, dir, tfar);
}

inline float3 load3(__global const float *restrict p, const size_t i)
{
    return (float3)(p[3 * i + 0], p[3 * i + 1], p[3 * i + 2]);
}

#ifdef AIC_DIRECTIONAL_VPLS
// (the arguments RAY_END_ARGS, cl/args.h) component c of ray j's end, from component a_c of its origin a (write_ray_s's form)
inline float ray_end_c(__global const float *restrict target, const size_t j, const int c, const float a_c,
                       __global const uchar *restrict vdir, __global const float *restrict vnormal, const float far)
{
#pragma OPENCL FP_CONTRACT OFF
    return vdir[j] ? a_c + far * vnormal[3 * j + c] : target[3 * j + c];
}
#define RAY_END_C(j, c, a_c) ray_end_c(target, (j), (c), (a_c), vdir, vnormal, far)
// the whole end as a float3 (write_ray's form)
#define RAY_END(j, a) ((float3)(RAY_END_C((j), 0, (a).x), RAY_END_C((j), 1, (a).y), RAY_END_C((j), 2, (a).z)))
#else
#define RAY_END(j, a) load3(target, (j))
#define RAY_END_C(j, c, a_c) (target[3 * (size_t)(j) + (c)])
#endif

#endif
