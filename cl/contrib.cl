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
