// geometry.h: the bounded geometry term shared by every kernel that evaluates a VPL.
//
// Conventions (see aic_cl/contrib.py, which documents the same in Python):
//   p, n : receiver position and unit shading normal, oriented to the viewer's side
//   q, m : VPL position and unit normal, oriented to the side its light leaves from
//   d = q - p,  r2 = |d|^2
//   G = cos_x cos_y / r^2 = (n.d)(-m.d) / r^4       surface VPLs
//   G = cos_x / r^2       = (n.d) / r^3             omni VPLs (point lights), AIC_OMNI_VPLS
//   G = cos_x / r^2 * falloff(-d/r . m)             spot VPLs (m: the axis), AIC_SPOT_VPLS
//   G = max(0, n.m)                                 directional VPLs (m: towards the light,
//                                                   at infinity; no distance, no bound),
//                                                   AIC_DIRECTIONAL_VPLS
// vpl_term() dispatches on a VPL's kind (AIC_VPL_*, aic_cl/points.py KIND_*); each kind's
// branch is compiled only under its flag (spot VPLs also set AIC_OMNI_VPLS).
// Bounding (one of, chosen at build time):
//   AIC_CLAMP_RMIN=r_min^2 : the squared distance in the 1/r^2 factor is at least r_min^2
//   AIC_CLAMP_GMAX=g_max   : G is at most g_max
//   neither                : unbounded
// Glossy points (AIC_GLOSSY, only for scenes with non-diffuse materials): see the block at the end.
#ifndef AIC_GEOMETRY_H
#define AIC_GEOMETRY_H

#include "args.h"
#include "fmath.h"

// Luminance of linear RGB (DESIGN.md).
inline float luminance(float r, float g, float b)
{
    return 0.2126f * r + 0.7152f * g + 0.0722f * b;
}

// Bounded geometry term between a receiver and a VPL; 0 when either faces away.  It takes
// d = q - p, n and m by components (the dense kernels' form: see fmath.h).
inline float geometry_term_s(float dx, float dy, float dz, float nx, float ny, float nz, float mx, float my,
                             float mz, int omni)
{
    float r2 = aic_dot3s(dx, dy, dz, dx, dy, dz);
    float cx = aic_dot3s(nx, ny, nz, dx, dy, dz);
#ifdef AIC_OMNI_VPLS
    float cy = omni ? aic_sqrt(r2) : -aic_dot3s(mx, my, mz, dx, dy, dz);
#else
    float cy = -aic_dot3s(mx, my, mz, dx, dy, dz);
#endif
#if defined(AIC_CLAMP_RMIN)
    float g = (cx / r2) * (cy / aic_fmax(r2, (float)(AIC_CLAMP_RMIN)));
#elif defined(AIC_CLAMP_GMAX)
    float g = aic_fmin((cx / r2) * (cy / r2), (float)(AIC_CLAMP_GMAX));
#else
    float g = (cx / r2) * (cy / r2);
#endif
    // The term is computed for every pair and kept only where both sides face each other
    // (a selection, not a branch: the work-group loop vectorises).  The facing test also
    // rejects coincident points (d = 0 gives cx = 0), so a kept term has r2 > 0; r2 > FLT_MIN
    // keeps r2 * r2 from underflowing.  Dropped terms may be inf or NaN.
    return ((cx > 0.0f) & (r2 > FLT_MIN) & (cy > 0.0f)) ? g : 0.0f;
}

// {{{ VPL kinds beyond surface / omni (compiled only when the scene has them)
#define AIC_VPL_SURFACE 0
#define AIC_VPL_OMNI 1
#define AIC_VPL_SPOT 2
#define AIC_VPL_DIRECTIONAL 3

// For kernels with the arguments VPL_ARGS (cl/args.h), vomni (kind byte) and vcone (spot cone):
// VPL_OMNI(j) is VPL j's kind (AIC_VPL_*), the constant AIC_VPL_SURFACE in a build without
// point, spot or directional VPLs; VPL_CONE(j) its spot cone, zeros without spot VPLs.
#if defined(AIC_OMNI_VPLS) || defined(AIC_DIRECTIONAL_VPLS)
#define VPL_OMNI(j) (vomni[j])
#else
#define VPL_OMNI(j) 0
#endif
#ifdef AIC_SPOT_VPLS
#define VPL_CONE(j) (vcone[j])
#else
#define VPL_CONE(j) ((float4)(0.0f))
#endif

#ifdef AIC_SPOT_VPLS
// Mitsuba 3's spot falloff at cos_t = cos(angle from the axis); cone = (cos cutoff,
// cos beam, cutoff, 1 / (cutoff - beam)): 1 inside the beam, linear in the angle down to 0
// at the cutoff, 0 outside.
inline float spot_falloff(float cos_t, float4 cone)
{
    if (!(cos_t > cone.x))
        return 0.0f;
    if (cos_t >= cone.y)
        return 1.0f;
    return clamp((cone.z - acos(fmin(cos_t, 1.0f))) * cone.w, 0.0f, 1.0f);
}
#endif

// G of any VPL: the surface / omni term, or the kind's own (a selection for directional
// VPLs; spot VPLs take a branch, whose acos keeps the loop scalar anyway).  The s form
// takes d = q - p, n and m by components; p - q = -d exactly, so the spot factor's
// -d . m / |d| is dot(p - q, m) / length(p - q) bit for bit.
inline float vpl_term_s(float dx, float dy, float dz, float nx, float ny, float nz, float mx, float my, float mz,
                        int kind, float4 cone)
{
    float g = geometry_term_s(dx, dy, dz, nx, ny, nz, mx, my, mz, kind == AIC_VPL_OMNI);
#ifdef AIC_SPOT_VPLS
    if (kind == AIC_VPL_SPOT) {
        g = geometry_term_s(dx, dy, dz, nx, ny, nz, mx, my, mz, 1);
        // g > 0 implies r2 > FLT_MIN, so the division is safe
        g = g > 0.0f ? g * spot_falloff(aic_dot3s(-dx, -dy, -dz, mx, my, mz) / aic_length3s(-dx, -dy, -dz), cone)
                     : 0.0f;
    }
#endif
#ifdef AIC_DIRECTIONAL_VPLS
    g = kind == AIC_VPL_DIRECTIONAL ? aic_fmax(aic_dot3s(nx, ny, nz, mx, my, mz), 0.0f) : g;
#endif
    return g;
}

inline float vpl_term(float3 p, float3 n, float3 q, float3 m, int kind, float4 cone)
{
    const float3 d = q - p;
    return vpl_term_s(d.x, d.y, d.z, n.x, n.y, n.z, m.x, m.y, m.z, kind, cone);
}

// Unit direction dhat from receiver p towards VPL j: towards q, or the VPL's normal m
// (towards the light) for a VPL at infinity.  Called only where G > 0, so q != p.
inline float3 vpl_dir(float3 p, float3 q, float3 m, int kind)
{
#ifdef AIC_DIRECTIONAL_VPLS
    if (kind == AIC_VPL_DIRECTIONAL)
        return m;
#endif
    float3 d = q - p;
    return d * rsqrt(dot(d, d));
}

// For kernels with the arguments POINT_ARGS and VPL_ARGS (cl/args.h): whether VPL j may light
// receiver i, i.e. its depth is within the receiver's limit (a receiver behind a specular
// chain of k segments takes VPLs of depth <= max_depth - k - 1).  Kernels keep G where it
// holds and 0 elsewhere (a selection); the constant 1 without AIC_DEPTH_LIMIT.
// DEPTH_CUT(g, i, j): G of VPL j at receiver i, or 0 past the receiver's limit.
#ifdef AIC_DEPTH_LIMIT
#define DEPTH_OK(i, j) ((int)vdepth[j] <= pdmax[i])
#define DEPTH_CUT(g, i, j) (DEPTH_OK(i, j) ? (g) : 0.0f)
#else
#define DEPTH_OK(i, j) 1
#define DEPTH_CUT(g, i, j) (g)
#endif
// }}}
#ifdef AIC_GLOSSY
#include "bsdf.h"
// BSDF lobes (cl/bsdf.h, docs/DESIGN.md "Materials").  A receiver's BRDF towards a VPL in
// unit direction dhat, and the radiant intensity per unit cosine a VPL sends towards the
// receiver (direction -dhat), are
//   F_i  = f_i(wo_i, dhat)       = fr_i T_i(n_i . dhat)   + ks_i lobe_i(wo_i, dhat)
//   W'_j = W_j f_j(wi_j, -dhat)  = W_j T_j(-m_j . dhat)   + S_j lobe_j(wi_j, -dhat)
// (wo_i: towards the viewer, wi_j: towards the light's previous vertex).  Diffuse points
// have material row -1, so F_i = f_i and W'_j = W_j exactly; a general build renders a
// diffuse scene as the diffuse build does.

// F_i and W'_j for a unit direction dhat from receiver i (normal n) to VPL j, for kernels
// with the arguments POINT_ARGS and VPL_ARGS (cl/args.h)
// (anisotropic builds: with each point's tangent, bsdf_f_t)
#ifdef AIC_ANISOTROPIC
#define RECEIVER_BRDF(i, n, dhat)                                                              \
    bsdf_f_t(ptab, pmat[i], (float3)(fr[i], fg[i], fb[i]), (float3)(psr[i], psg[i], psb[i]),   \
             (float3)(pwx[i], pwy[i], pwz[i]), (n), (float3)(ptx[i], pty[i], ptz[i]), (dhat))
#define VPL_WEIGHT(j, dhat)                                                                    \
    bsdf_f_t(vtab, vmat[j], (float3)(wr[j], wg[j], wb[j]), (float3)(vsr[j], vsg[j], vsb[j]),   \
             (float3)(vwx[j], vwy[j], vwz[j]), (float3)(mx[j], my[j], mz[j]),                 \
             (float3)(vtx[j], vty[j], vtz[j]), -(dhat))
#else
#define RECEIVER_BRDF(i, n, dhat)                                                              \
    bsdf_f(ptab, pmat[i], (float3)(fr[i], fg[i], fb[i]), (float3)(psr[i], psg[i], psb[i]),     \
           (float3)(pwx[i], pwy[i], pwz[i]), (n), (dhat))
#define VPL_WEIGHT(j, dhat)                                                                    \
    bsdf_f(vtab, vmat[j], (float3)(wr[j], wg[j], wb[j]), (float3)(vsr[j], vsg[j], vsb[j]),     \
           (float3)(vwx[j], vwy[j], vwz[j]), (float3)(mx[j], my[j], mz[j]), -(dhat))
#endif
// Their bounds over every direction (the bound kernel)
#define RECEIVER_BRDF_BOUND(i) \
    bsdf_f_bound(ptab, pmat[i], (float3)(fr[i], fg[i], fb[i]), (float3)(psr[i], psg[i], psb[i]))
#define VPL_WEIGHT_BOUND(j) \
    bsdf_f_bound(vtab, vmat[j], (float3)(wr[j], wg[j], wb[j]), (float3)(vsr[j], vsg[j], vsb[j]))
#endif

#endif
