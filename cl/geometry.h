// geometry.h: the bounded geometry term shared by every kernel that evaluates a VPL.
//
// Conventions (see aic_cl/contrib.py, which documents the same in Python):
//   p, n : receiver position and unit shading normal, oriented to the viewer's side
//   q, m : VPL position and unit normal, oriented to the side its light leaves from
//   d = q - p,  r2 = |d|^2
//   G = cos_x cos_y / r^2 = (n.d)(-m.d) / r^4       surface VPLs
//   G = cos_x / r^2       = (n.d) / r^3             omni VPLs (point lights), AIC_OMNI_VPLS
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

#endif
