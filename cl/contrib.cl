// contrib.cl: contributions of VPLs at receiver points (launchers in aic_cl/contrib.py).
//
// Index space of contrib_lum (2-D):
//   dim 0: j in [0, nv)  VPL       (fastest: consecutive work-items write consecutive entries)
//   dim 1: i in [0, np)  receiver
//   out[i * nv + j] = Y(W_j * f_i) * G(i, j)        (unoccluded luminance contribution)
// contrib_visible_sum (1-D over receivers) sums the RGB contribution times visibility:
//   out[i] = f_i * sum_j vis[i * nv + j] * W_j * G(i, j)
// with W_j the VPL's weight (flux times its BRDF, per path count) and f_i the receiver's
// diffuse BRDF (albedo / pi).  Positions and normals are structure-of-arrays, float32.
// With AIC_GLOSSY, W_j and f_i become the direction-dependent W'_j and F_i of geometry.h;
// with AIC_DEPTH_LIMIT, G is 0 where VPL j is deeper than receiver i's limit (DEPTH_CUT).
// Receivers and VPLs are the argument lists POINT_ARGS and VPL_ARGS of cl/args.h.
#include "args.h"
#include "geometry.h"

__kernel void contrib_lum(POINT_ARGS, VPL_ARGS, __global float *restrict out)
{
    const int j = get_global_id(0);
    const int i = get_global_id(1);
    if (j >= nv || i >= np)
        return;
    // Evaluate the geometry term (by components: the work-group loop vectorises, see
    // cl/fmath.h), then the luminance of the RGB product W_j * f_i
    float g = DEPTH_CUT(vpl_term_s(qx[j] - px[i], qy[j] - py[i], qz[j] - pz[i], nx[i], ny[i], nz[i], mx[j], my[j],
                                   mz[j], VPL_OMNI(j), VPL_CONE(j)), i, j);
#ifdef AIC_GLOSSY
    // g > 0 implies r2 > FLT_MIN for point-like VPLs, so dhat is finite
    float lum = 0.0f;
    if (g > 0.0f) {
        float3 dhat = vpl_dir((float3)(px[i], py[i], pz[i]), (float3)(qx[j], qy[j], qz[j]),
                              (float3)(mx[j], my[j], mz[j]), VPL_OMNI(j));
        float3 wv = VPL_WEIGHT(j, dhat);
        float3 fv = RECEIVER_BRDF(i, (float3)(nx[i], ny[i], nz[i]), dhat);
        lum = luminance(wv.x * fv.x, wv.y * fv.y, wv.z * fv.z);
    }
    out[(size_t)i * nv + j] = g * lum;
#else
    out[(size_t)i * nv + j] = g * luminance(wr[j] * fr[i], wg[j] * fg[i], wb[j] * fb[i]);
#endif
}

#ifdef AIC_GLOSSY
// The glossy form: out[i] = sum_j vis g W'_j F_i (both direction-dependent).  A receiver
// without a material row (diffuse) has F_i = f_i: its sum is f_i * sum_j vis g W'_j, in the
// diffuse kernel's order, so a diffuse scene renders bitwise as in the diffuse build.
__kernel void contrib_visible_sum(POINT_ARGS, VPL_ARGS,
                                  __global const uchar *restrict vis,
                                  __global float *restrict out)
{
    const int i = get_global_id(0);
    if (i >= np)
        return;
    const float3 p = (float3)(px[i], py[i], pz[i]);
    const float3 n = (float3)(nx[i], ny[i], nz[i]);
    __global const uchar *row = vis + (size_t)i * nv;
    // Accumulate in double: a row sums up to 1e5 terms spanning many magnitudes
    double sr = 0.0, sg = 0.0, sb = 0.0;
    double tr = 0.0, tg = 0.0, tb = 0.0;
    const int plain = pmat[i] < 0;
    for (int j = 0; j < nv; ++j) {
        if (!row[j])
            continue;
        float g = DEPTH_CUT(vpl_term(p, n, (float3)(qx[j], qy[j], qz[j]), (float3)(mx[j], my[j], mz[j]),
                                     VPL_OMNI(j), VPL_CONE(j)), i, j);
        if (!(g > 0.0f))
            continue;
        float3 dhat = vpl_dir(p, (float3)(qx[j], qy[j], qz[j]), (float3)(mx[j], my[j], mz[j]), VPL_OMNI(j));
        float3 wv = VPL_WEIGHT(j, dhat);
        if (plain) {
            sr += (double)(g * wv.x);
            sg += (double)(g * wv.y);
            sb += (double)(g * wv.z);
        } else {
            float3 fv = RECEIVER_BRDF(i, n, dhat);
            tr += (double)(g * wv.x * fv.x);
            tg += (double)(g * wv.y * fv.y);
            tb += (double)(g * wv.z * fv.z);
        }
    }
    out[3 * i + 0] = (float)(sr * fr[i] + tr);
    out[3 * i + 1] = (float)(sg * fg[i] + tg);
    out[3 * i + 2] = (float)(sb * fb[i] + tb);
}
#else
__kernel void contrib_visible_sum(POINT_ARGS, VPL_ARGS,
                                  __global const uchar *restrict vis,
                                  __global float *restrict out)
{
    // Every work-item of a group runs the loop over j (the ones past np on receiver np - 1,
    // writing nothing), so the barrier in it is met by all.  np >= 1: the launcher returns
    // before launching for no receivers.
    const int i0 = get_global_id(0);
    const int live = i0 < np;
    const int i = live ? i0 : np - 1;
    const float px_ = px[i], py_ = py[i], pz_ = pz[i], nx_ = nx[i], ny_ = ny[i], nz_ = nz[i];
    __global const uchar *row = vis + (size_t)i * nv;
    // Accumulate in double: a row sums up to 1e5 terms spanning many magnitudes
    double sr = 0.0, sg = 0.0, sb = 0.0;
    for (int j = 0; j < nv; ++j) {
        // A barrier per VPL: PoCL then runs the group's work-items in a loop inside this
        // one, which vectorises across receivers (each receiver's sums keep their order).
        barrier(CLK_LOCAL_MEM_FENCE);
        const float g = DEPTH_CUT(vpl_term_s(qx[j] - px_, qy[j] - py_, qz[j] - pz_, nx_, ny_, nz_, mx[j], my[j],
                                             mz[j], VPL_OMNI(j), VPL_CONE(j)), i, j);
        // an occluded pair adds +0 whatever its terms (even an infinite weight): the sums,
        // which start at +0, are those of skipping it
        const int seen = row[j] != 0;
        sr += (double)(seen ? g * wr[j] : 0.0f);
        sg += (double)(seen ? g * wg[j] : 0.0f);
        sb += (double)(seen ? g * wb[j] : 0.0f);
    }
    if (live) {
        out[3 * i + 0] = (float)(sr * fr[i]);
        out[3 * i + 1] = (float)(sg * fg[i]);
        out[3 * i + 2] = (float)(sb * fb[i]);
    }
}
#endif

// Upper bound of the unoccluded geometry term over a cache point's region: a sphere of
// radius rad[i] about p_i holding receivers whose normals lie within AIC_BOUND_CONE
// (radians) of n_i.  Both cosines are bounded by widening their angle by the sphere's
// half-angle (and the receiver's by the normal cone), the distance by dist - rad.
//   out[i * nv + j] = Y(W_j * f_i) * Gbound(i, j)
// With AIC_GLOSSY the factors are bounded too, each by its maximum over all directions
// (cl/bsdf.h: base TMAX + spec FMAX of its material row): the receiver's normal and view
// direction vary over the region, and a VPL's lobe may be sharper than the region.
#define AIC_BOUND_CONE 0.7853982f  // aic_cl.contrib.BOUND_CONE
// PoCL's cos and sin of AIC_BOUND_CONE, bit for bit (tests/test_contrib.py checks them
// against the builtins): literals, so that no call keeps the kernel from vectorising
#define AIC_BOUND_COS 0x1.6a09e6p-1f
#define AIC_BOUND_SIN 0x1.6a09e8p-1f

// cos(max(acos(c) - w, 0)) for c in [-1, 1] and a widening w in [0, pi] given by its
// cosine and sine, without inverse trigonometry: acos(c) <= w exactly when c >= cos w,
// and otherwise cos(acos(c) - w) = c cos w + sqrt(1 - c^2) sin w.
inline float widened_cos(float c, float cos_w, float sin_w)
{
    c = aic_clamp(c, -1.0f, 1.0f);
    return c >= cos_w ? 1.0f : c * cos_w + aic_sqrt(aic_fmax(1.0f - c * c, 0.0f)) * sin_w;
}

#if !defined(AIC_GLOSSY) && !defined(AIC_OMNI_VPLS) && !defined(AIC_DIRECTIONAL_VPLS) && !defined(AIC_DEPTH_LIMIT)
// {{{ contrib_lum4, contrib_bound_lum4: four VPLs per work-item

// contrib_lum and contrib_bound_lum over four consecutive VPLs j0 .. j0 + 3 per
// work-item, in float4 lanes, for the builds without per-VPL kinds or lobes (surface VPLs,
// diffuse receivers).  PoCL's work-group loop does not vectorise the scalar kernels on
// every CPU (on AMD EPYC with LLVM 14 its cost model keeps them scalar), and their
// divisions and square roots then run one at a time.  Each lane runs the scalar kernel's
// operations in its order, with the same expressions (so they contract where the scalar
// ones do); division and square root round per lane as in scalar code: the outputs are
// the scalar kernels' bits (tests/test_contrib.py).  Index space: dim 0 over ceil(nv / 4)
// VPL quads (a quad past the last VPL repeats it and stores only its own lanes), dim 1
// over receivers.

// square roots lane by lane: sqrt(float4) is a call under PoCL
inline float4 aic_sqrt4(float4 x)
{
    return (float4)(aic_sqrt(x.s0), aic_sqrt(x.s1), aic_sqrt(x.s2), aic_sqrt(x.s3));
}

inline float4 aic_fmax4(float4 a, float4 b)
{
    return ((a > b) | (b != b)) ? a : b;
}

inline float4 aic_fmin4(float4 a, float4 b)
{
    return ((a < b) | (b != b)) ? a : b;
}

inline float4 aic_dot3s4(float4 ax, float4 ay, float4 az, float4 bx, float4 by, float4 bz)
{
#pragma OPENCL FP_CONTRACT OFF
    return (ax * bx + ay * by) + az * bz;
}

inline float4 aic_length3s4(float4 x, float4 y, float4 z)
{
#pragma OPENCL FP_CONTRACT OFF
    const float4 l2 = aic_dot3s4(x, y, z, x, y, z);
    const int4 lo = l2 < FLT_MIN, hi = l2 == INFINITY;
    const float4 s = lo ? (float4)(0x1.0p+86f) : hi ? (float4)(0x1.0p-65f) : (float4)(1.0f);
    const float4 wx = x * s, wy = y * s, wz = z * s;
    return aic_sqrt4(aic_dot3s4(wx, wy, wz, wx, wy, wz)) * (lo ? (float4)(0x1.0p-86f) : hi ? (float4)(0x1.0p+65f)
                                                                                  : (float4)(1.0f));
}

inline float4 widened_cos4(float4 c, float4 cos_w, float4 sin_w)
{
    c = aic_fmin4(aic_fmax4(c, (float4)(-1.0f)), (float4)(1.0f));
    return c >= cos_w ? (float4)(1.0f) : c * cos_w + aic_sqrt4(aic_fmax4(1.0f - c * c, (float4)(0.0f))) * sin_w;
}

inline float4 luminance4(float4 r, float4 g, float4 b)
{
    return 0.2126f * r + 0.7152f * g + 0.0722f * b;
}

// geometry_term_s (cl/geometry.h) of surface VPLs, per lane
inline float4 geometry_term_s4(float4 dx, float4 dy, float4 dz, float nx, float ny, float nz, float4 mx, float4 my,
                               float4 mz)
{
    float4 r2 = aic_dot3s4(dx, dy, dz, dx, dy, dz);
    float4 cx = aic_dot3s4((float4)(nx), (float4)(ny), (float4)(nz), dx, dy, dz);
    float4 cy = -aic_dot3s4(mx, my, mz, dx, dy, dz);
#if defined(AIC_CLAMP_RMIN)
    float4 g = (cx / r2) * (cy / aic_fmax4(r2, (float4)((float)(AIC_CLAMP_RMIN))));
#elif defined(AIC_CLAMP_GMAX)
    float4 g = aic_fmin4((cx / r2) * (cy / r2), (float4)((float)(AIC_CLAMP_GMAX)));
#else
    float4 g = (cx / r2) * (cy / r2);
#endif
    return ((cx > 0.0f) & (r2 > FLT_MIN) & (cy > 0.0f)) ? g : (float4)(0.0f);
}

// the quad's VPLs (jj: their indices, past the last VPL repeating it) and its stores
#define VPL4(a) ((float4)(a[jj.s0], a[jj.s1], a[jj.s2], a[jj.s3]))
#define STORE4(row, v)                                                          \
    do {                                                                        \
        (row)[j0] = (v).s0;                                                     \
        if (j0 + 1 < nv)                                                        \
            (row)[j0 + 1] = (v).s1;                                             \
        if (j0 + 2 < nv)                                                        \
            (row)[j0 + 2] = (v).s2;                                             \
        if (j0 + 3 < nv)                                                        \
            (row)[j0 + 3] = (v).s3;                                             \
    } while (0)

// contrib_lum over four VPLs per work-item (as contrib_bound_lum4)
__kernel void contrib_lum4(POINT_ARGS, VPL_ARGS, __global float *restrict out)
{
    const int j0 = 4 * get_global_id(0);
    const int i = get_global_id(1);
    if (j0 >= nv || i >= np)
        return;
    const int4 jj = min((int4)(j0, j0 + 1, j0 + 2, j0 + 3), (int4)(nv - 1));
    const float4 g = geometry_term_s4(VPL4(qx) - px[i], VPL4(qy) - py[i], VPL4(qz) - pz[i], nx[i], ny[i], nz[i],
                                      VPL4(mx), VPL4(my), VPL4(mz));
    const float4 v = g * luminance4(VPL4(wr) * fr[i], VPL4(wg) * fg[i], VPL4(wb) * fb[i]);
    STORE4(out + (size_t)i * nv, v);
}

__kernel void contrib_bound_lum4(POINT_ARGS, VPL_ARGS, __global const float *restrict rad,
                                 const float r_floor2, __global float *restrict out)
{
    const int j0 = 4 * get_global_id(0);
    const int i = get_global_id(1);
    if (j0 >= nv || i >= np)
        return;
    // the quad's VPLs; past the last VPL a lane repeats it and is not stored
    const int4 jj = min((int4)(j0, j0 + 1, j0 + 2, j0 + 3), (int4)(nv - 1));
    const float4 dx = VPL4(qx) - px[i], dy = VPL4(qy) - py[i], dz = VPL4(qz) - pz[i];
    const float4 dist = aic_length3s4(dx, dy, dz);
    const float4 r = (float4)(rad[i]);
    const float4 sin_a = r / dist, cos_a = aic_sqrt4(aic_fmax4(1.0f - sin_a * sin_a, (float4)(0.0f)));
    const float cos_c = AIC_BOUND_COS, sin_c = AIC_BOUND_SIN;
    float4 cx = widened_cos4(aic_dot3s4((float4)(nx[i]), (float4)(ny[i]), (float4)(nz[i]), dx, dy, dz) / dist,
                             cos_a * cos_c - sin_a * sin_c, sin_a * cos_c + cos_a * sin_c);
    const float4 c_vpl = -aic_dot3s4(VPL4(mx), VPL4(my), VPL4(mz), dx, dy, dz) / dist;
    float4 cy = widened_cos4(c_vpl, cos_a, sin_a);
    float4 dm = dist - r;
    float4 g = ((cx > 0.0f) & (cy > 0.0f)) ? cx * cy / aic_fmax4(dm * dm, (float4)(r_floor2)) : (float4)(0.0f);
    g = dist <= r ? (float4)(1.0f / r_floor2) : g;
#ifdef AIC_CLAMP_GMAX
    g = aic_fmin4(g, (float4)((float)(AIC_CLAMP_GMAX)));
#endif
    const float4 v = g * luminance4(VPL4(wr) * fr[i], VPL4(wg) * fg[i], VPL4(wb) * fb[i]);
    STORE4(out + (size_t)i * nv, v);
}
#undef VPL4
#undef STORE4

// }}}
#endif

__kernel void contrib_bound_lum(POINT_ARGS, VPL_ARGS, __global const float *restrict rad,
                                const float r_floor2, __global float *restrict out)
{
    const int j = get_global_id(0);
    const int i = get_global_id(1);
    if (j >= nv || i >= np)
        return;
    // by components, no calls, no branches (but under the glossy and spot flags): the
    // work-group loop vectorises (cl/fmath.h)
    const float dx = qx[j] - px[i], dy = qy[j] - py[i], dz = qz[j] - pz[i];
    const float dist = aic_length3s(dx, dy, dz);
    const float r = rad[i];
    float g;
#ifdef AIC_DIRECTIONAL_VPLS
    // a VPL at infinity: one direction everywhere, so only the receiver's normal cone widens
    // the cosine; no bound
    const float g_dir = aic_fmax(widened_cos(aic_dot3s(nx[i], ny[i], nz[i], mx[j], my[j], mz[j]), AIC_BOUND_COS,
                                             AIC_BOUND_SIN), 0.0f);
#ifdef AIC_GLOSSY
    if (vomni[j] == AIC_VPL_DIRECTIONAL) {
        // emission VPLs are never glossy; the receiver's lobe is bounded by its maximum
        float3 fd = RECEIVER_BRDF_BOUND(i);
        out[(size_t)i * nv + j] = DEPTH_CUT(g_dir, i, j) * luminance(wr[j] * fd.x, wg[j] * fd.y, wb[j] * fd.z);
        return;
    }
#endif
#endif
    // Both cases are computed and one is selected (no branch).  dist <= r: the VPL lies
    // inside the region, and only the distance floor bounds G (the host passes
    // r_floor2 >= 1e-30, aic_cl.contrib.bound_floor2).  dist > r >= 0: the bound below,
    // whose divisions by dist are then safe (inside the region they may give inf or NaN,
    // which the selection drops).
    {
        // the sphere's half-angle alpha = asin(r / dist), widened by the normal cone for cx
        const float sin_a = r / dist, cos_a = aic_sqrt(aic_fmax(1.0f - sin_a * sin_a, 0.0f));
        const float cos_c = AIC_BOUND_COS, sin_c = AIC_BOUND_SIN;
        float cx = widened_cos(aic_dot3s(nx[i], ny[i], nz[i], dx, dy, dz) / dist, cos_a * cos_c - sin_a * sin_c,
                               sin_a * cos_c + cos_a * sin_c);
        const float c_vpl = -aic_dot3s(mx[j], my[j], mz[j], dx, dy, dz) / dist;
#ifdef AIC_OMNI_VPLS
        float cy = vomni[j] ? 1.0f : widened_cos(c_vpl, cos_a, sin_a);
#ifdef AIC_SPOT_VPLS
        // the falloff at the smallest angle from the axis the region can have
        if (vomni[j] == AIC_VPL_SPOT)
            cy = spot_falloff(widened_cos(c_vpl, cos_a, sin_a), vcone[j]);
#endif
#else
        float cy = widened_cos(c_vpl, cos_a, sin_a);
#endif
        float dm = dist - r;
        g = ((cx > 0.0f) & (cy > 0.0f)) ? cx * cy / aic_fmax(dm * dm, r_floor2) : 0.0f;
        g = dist <= r ? 1.0f / r_floor2 : g;
    }
#ifdef AIC_CLAMP_GMAX
    g = aic_fmin(g, (float)(AIC_CLAMP_GMAX));
#endif
#if defined(AIC_DIRECTIONAL_VPLS) && !defined(AIC_GLOSSY)
    g = vomni[j] == AIC_VPL_DIRECTIONAL ? g_dir : g;
#endif
#ifdef AIC_DEPTH_LIMIT
    g = DEPTH_CUT(g, i, j);  // a region's bound uses the cache point's own depth limit
#endif
#ifdef AIC_GLOSSY
    float3 wv = VPL_WEIGHT_BOUND(j);
    float3 fv = RECEIVER_BRDF_BOUND(i);
    out[(size_t)i * nv + j] = g * luminance(wv.x * fv.x, wv.y * fv.y, wv.z * fv.z);
#else
    out[(size_t)i * nv + j] = g * luminance(wr[j] * fr[i], wg[j] * fg[i], wb[j] * fb[i]);
#endif
}
