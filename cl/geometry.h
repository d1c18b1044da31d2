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
#ifndef AIC_GEOMETRY_H
#define AIC_GEOMETRY_H

// Luminance of linear RGB (DESIGN.md).
inline float luminance(float r, float g, float b)
{
    return 0.2126f * r + 0.7152f * g + 0.0722f * b;
}

// Bounded geometry term between a receiver and a VPL; 0 when either faces away.
inline float geometry_term(float3 p, float3 n, float3 q, float3 m, int omni)
{
    float3 d = q - p;
    float r2 = dot(d, d);
    float cx = dot(n, d);
    // Facing tests first: they also reject coincident points (d = 0 gives cx = 0), so
    // every division below has r2 > 0.  r2 > FLT_MIN keeps r2 * r2 from underflowing.
    if (!(cx > 0.0f) || !(r2 > FLT_MIN))
        return 0.0f;
#ifdef AIC_OMNI_VPLS
    float cy = omni ? sqrt(r2) : -dot(m, d);
#else
    float cy = -dot(m, d);
#endif
    if (!(cy > 0.0f))
        return 0.0f;
#if defined(AIC_CLAMP_RMIN)
    return (cx / r2) * (cy / fmax(r2, (float)(AIC_CLAMP_RMIN)));
#elif defined(AIC_CLAMP_GMAX)
    return fmin((cx / r2) * (cy / r2), (float)(AIC_CLAMP_GMAX));
#else
    return (cx / r2) * (cy / r2);
#endif
}

// {{{ VPL kinds beyond surface / omni (compiled only when the scene has them)
#define AIC_VPL_SURFACE 0
#define AIC_VPL_OMNI 1
#define AIC_VPL_SPOT 2
#define AIC_VPL_DIRECTIONAL 3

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

// G of any VPL: the kind's branch, else the surface / omni term.
inline float vpl_term(float3 p, float3 n, float3 q, float3 m, int kind, float4 cone)
{
#ifdef AIC_DIRECTIONAL_VPLS
    if (kind == AIC_VPL_DIRECTIONAL)
        return fmax(dot(n, m), 0.0f);
#endif
#ifdef AIC_SPOT_VPLS
    if (kind == AIC_VPL_SPOT) {
        float g = geometry_term(p, n, q, m, 1);
        // g > 0 implies r2 > FLT_MIN, so the division is safe
        return g > 0.0f ? g * spot_falloff(dot(p - q, m) / length(p - q), cone) : 0.0f;
    }
#endif
    return geometry_term(p, n, q, m, kind == AIC_VPL_OMNI);
}
// }}}

#endif
