// bsdf.h: the BSDF lobes of glossy builds (AIC_GLOSSY), Mitsuba 3's models as aic_cl/bsdf.py
// defines them (that module's numpy code is the twin).
//
// A point (receiver or VPL) has a diffuse part base (its BRDF towards its own direction w,
// the coating's transmittance on that side included), a specular colour spec and a row mat
// of the scene's material table tab (-1: diffuse).  Its BRDF towards the unit direction v is
//   f(w, v) = base * T(cos_v) + spec * lobe(w, v)
// T: 1 (no coating), 1 - F(cos_v, eta) (plastic) or the tabulated transmittance
// (roughplastic); lobe: the normalised Phong lobe, or the microfacet lobe
//   D(h) G1(w, h) G1(v, h) Fr(w.h) / (4 cos_w cos_v),  h = normalize(w + v)
// with GGX or Beckmann D, Smith G1 and the dielectric or conductor Fresnel Fr (per channel).
// Row layout (floats, aic_cl/bsdf.py): the offsets below.  The coatings, microfacet lobes
// and conductor Fresnel are compiled only with AIC_MICROFACET (scenes with Mitsuba 3's
// plastic / conductor families); without it a row is a Phong lobe or nothing.
// Anisotropic roughconductors (AIC_ANISOTROPIC, implies AIC_MICROFACET): rows with alpha_v > 0
// (PARAM holds alpha_u) evaluate the anisotropic D and G1 in the point's shading frame
// (s, n x s, n), s the point's unit tangent (bsdf_f_t); every other row as bsdf_f.
#ifndef AIC_BSDF_H
#define AIC_BSDF_H

#include "fmath.h"

#define AIC_MAT_ROW 80       // aic_cl.bsdf.ROW
#define AIC_MAT_LOBE 0       // 0 none, 1 Phong, 2 GGX, 3 Beckmann
#define AIC_MAT_PARAM 1      // Phong exponent or alpha
#define AIC_MAT_FRESNEL 2    // 0 one, 1 dielectric, 2 conductor
#define AIC_MAT_ETA 3        // dielectric relative ior
#define AIC_MAT_CETA 4       // conductor eta (3)
#define AIC_MAT_CK 7         // conductor k (3)
#define AIC_MAT_COAT 10      // 0 none, 1 smooth (1 - F), 2 table
#define AIC_MAT_FMAX 11      // bound of the lobe over all direction pairs
#define AIC_MAT_TMAX 12      // bound of T
#define AIC_MAT_ALPHA_V 15   // alpha_v of an anisotropic row, else 0
#define AIC_MAT_TABLE 16     // the transmittance table
#define AIC_TRANSMITTANCE_RES 64

#ifdef AIC_MICROFACET
// {{{ Mitsuba 3 models (plastic, roughplastic, conductor, roughconductor)
// Unpolarised Fresnel reflectance of a dielectric from outside (cos_i >= 0), Mitsuba's fresnel
inline float fresnel_dielectric(float cos_i, float eta)
{
    const float eta_ti = 1.0f / eta;
    const float ct2 = 1.0f - (1.0f - cos_i * cos_i) * eta_ti * eta_ti;
    if (!(ct2 > 0.0f))
        return 1.0f;
    if (cos_i == 0.0f)
        return 1.0f;
    const float ct = sqrt(ct2);
    const float a_s = (cos_i - eta * ct) / (cos_i + eta * ct);
    const float a_p = (ct - eta * cos_i) / (ct + eta * cos_i);
    return 0.5f * (a_s * a_s + a_p * a_p);
}

// Unpolarised Fresnel reflectance of a conductor of complex ior eta + i k (one channel)
inline float fresnel_conductor(float c, float eta, float k)
{
    const float c2 = c * c, s2 = 1.0f - c2, s4 = s2 * s2;
    const float t1 = eta * eta - k * k - s2;
    const float a2b2 = sqrt(fmax(t1 * t1 + 4.0f * k * k * eta * eta, 0.0f));
    const float a = sqrt(fmax(0.5f * (a2b2 + t1), 0.0f));
    const float term1 = a2b2 + c2, term2 = 2.0f * c * a;
    const float rs = (term1 - term2) / (term1 + term2);
    const float term3 = a2b2 * c2 + s4, term4 = term2 * s2;
    const float rp = rs * (term3 - term4) / (term3 + term4);
    const float r = 0.5f * (rs + rp);
    return isnan(r) ? 1.0f : r;
}

// Smith G1 of a direction (cosine c to the normal, cvh to the microfacet normal)
inline float smith_g1(float c, float cvh, float alpha, int beckmann)
{
    if (!(cvh * c > 0.0f))
        return 0.0f;
    const float s2 = fmax(1.0f - c * c, 0.0f);
    if (s2 == 0.0f)
        return 1.0f;
    const float tan2a2 = alpha * alpha * s2 / (c * c);
    if (beckmann) {
        const float x = rsqrt(tan2a2);
        return x >= 1.6f ? 1.0f : (3.535f * x + 2.181f * x * x) / (1.0f + 2.276f * x + 2.577f * x * x);
    }
    return 2.0f / (1.0f + sqrt(1.0f + tan2a2));
}

// Microfacet distribution D at the half-vector's cosine ch
inline float microfacet_d(float ch, float alpha, int beckmann)
{
    if (!(ch > 0.0f))
        return 0.0f;
    const float a2 = alpha * alpha, c2 = ch * ch, s2 = fmax(1.0f - c2, 0.0f);
    float d;
    if (beckmann) {
        d = exp(-s2 / c2 / a2) / (M_PI_F * a2 * c2 * c2);
    } else {
        const float t = s2 / a2 + c2;
        d = 1.0f / (M_PI_F * a2 * t * t);
    }
    return (d * ch > 1e-20f && isfinite(d)) ? d : 0.0f;
}

// T(c) of row r (1 without a coating, 0 below the surface)
inline float coat_transmittance(__global const float *r, float c)
{
    const int coat = (int)r[AIC_MAT_COAT];
    if (coat == 0)
        return 1.0f;
    if (!(c > 0.0f))
        return 0.0f;
    if (coat == 1)
        return 1.0f - fresnel_dielectric(fmin(c, 1.0f), r[AIC_MAT_ETA]);
    const float x = fmin(c, 1.0f) * (float)(AIC_TRANSMITTANCE_RES - 1);
    const int i = min((int)x, AIC_TRANSMITTANCE_RES - 2);
    const float w1 = x - (float)i;
    return (1.0f - w1) * r[AIC_MAT_TABLE + i] + w1 * r[AIC_MAT_TABLE + i + 1];
}

// The microfacet lobe's half-vector h of own direction w and other v, and their cosines cw, cv
// to the normal n; 0 where the lobe is 0 (w or v not above the surface, or v = -w)
inline int microfacet_half(float3 n, float3 w, float3 v, float *cw, float *cv, float3 *h)
{
    *cw = dot(w, n);
    *cv = dot(v, n);
    *h = w + v;
    const float hl = length(*h);
    if (!(*cw > 0.0f && *cv > 0.0f && hl > 0.0f))
        return 0;
    *h = *h / hl;
    return 1;
}

// The microfacet lobe mf = D G1 G1 / (4 cos_w cos_v) of row r times its Fresnel reflectance Fr
// at wh, the cosine of the own direction to the half-vector (dielectric, conductor per channel,
// or one)
inline float3 microfacet_fresnel(__global const float *r, float mf, float wh)
{
    const int fres = (int)r[AIC_MAT_FRESNEL];
    if (fres == 1)
        return (float3)(mf * fresnel_dielectric(fmax(wh, 0.0f), r[AIC_MAT_ETA]));
    if (fres == 2)
        return mf * (float3)(fresnel_conductor(wh, r[AIC_MAT_CETA], r[AIC_MAT_CK]),
                             fresnel_conductor(wh, r[AIC_MAT_CETA + 1], r[AIC_MAT_CK + 1]),
                             fresnel_conductor(wh, r[AIC_MAT_CETA + 2], r[AIC_MAT_CK + 2]));
    return (float3)(mf);
}

// }}}
#endif

// The lobe of row r (without the specular colour) for normal n, own direction w, other v
inline float3 bsdf_lobe(__global const float *r, float3 n, float3 w, float3 v)
{
    const int lobe = (int)r[AIC_MAT_LOBE];
    const float par = r[AIC_MAT_PARAM];
    if (lobe == 1) {
        float3 m = 2.0f * dot(w, n) * n - w;
        // pow(x, 0) = 1 for every x, also pow(0, 0)
        return (float3)((par + 2.0f) * (0.5f * M_1_PI_F) * pow(fmax(dot(m, v), 0.0f), par));
    }
#ifdef AIC_MICROFACET
    float cw, cv;
    float3 h;
    if (lobe < 2 || !microfacet_half(n, w, v, &cw, &cv, &h))
        return (float3)(0.0f);
    const int beck = lobe == 3;
    const float wh = dot(w, h);
    const float d = microfacet_d(dot(h, n), par, beck);
    const float g = smith_g1(cw, wh, par, beck) * smith_g1(cv, dot(v, h), par, beck);
    return microfacet_fresnel(r, d * g / (4.0f * cw * cv), wh);
#else
    return (float3)(0.0f);
#endif
}

// f(w, v) = base T(cos_v) + spec lobe(w, v) of a point with row mat of tab; base itself for
// diffuse points (mat < 0) and uncoated points without a lobe weight
inline float3 bsdf_f(__global const float *tab, int mat, float3 base, float3 spec, float3 w, float3 n, float3 v)
{
    if (mat < 0)
        return base;
    __global const float *r = tab + (size_t)mat * AIC_MAT_ROW;
#ifdef AIC_MICROFACET
    float3 f = ((int)r[AIC_MAT_COAT] == 0) ? base : base * coat_transmittance(r, dot(v, n));
#else
    float3 f = base;
#endif
    if (!(spec.x > 0.0f || spec.y > 0.0f || spec.z > 0.0f))
        return f;
    return f + spec * bsdf_lobe(r, n, w, v);
}

// Bound of f over all directions: base TMAX + spec FMAX
inline float3 bsdf_f_bound(__global const float *tab, int mat, float3 base, float3 spec)
{
    if (mat < 0)
        return base;
    __global const float *r = tab + (size_t)mat * AIC_MAT_ROW;
    return base * r[AIC_MAT_TMAX] + spec * r[AIC_MAT_FMAX];
}

#ifdef AIC_ANISOTROPIC
// {{{ anisotropic microfacet lobes (aic_cl/bsdf.py: microfacet_d_aniso, smith_g1_aniso)
// D at the microfacet normal m given in the shading frame (x along s, y along t, z along n)
inline float microfacet_d_aniso(float3 m, float au, float av, int beckmann)
{
    if (!(m.z > 0.0f))
        return 0.0f;
    const float x = m.x / au, y = m.y / av, e = x * x + y * y, z2 = m.z * m.z;
    float d;
    if (beckmann) {
        d = exp(-e / z2) / (M_PI_F * au * av * z2 * z2);
    } else {
        const float t = e + z2;
        d = 1.0f / (M_PI_F * au * av * t * t);
    }
    return (d * m.z > 1e-20f && isfinite(d)) ? d : 0.0f;
}

// Smith G1 of the local direction v (cvm: its cosine to the microfacet normal), projected roughness
inline float smith_g1_aniso(float3 v, float cvm, float au, float av, int beckmann)
{
    if (!(cvm * v.z > 0.0f))
        return 0.0f;
    const float xy = au * v.x * au * v.x + av * v.y * av * v.y;
    if (xy == 0.0f)
        return 1.0f;
    const float tan2a2 = xy / (v.z * v.z);
    if (beckmann) {
        const float a = rsqrt(tan2a2);
        return a >= 1.6f ? 1.0f : (3.535f * a + 2.181f * a * a) / (1.0f + 2.276f * a + 2.577f * a * a);
    }
    return 2.0f / (1.0f + sqrt(1.0f + tan2a2));
}

// The lobe of row r at a point with normal n and tangent s (bsdf_lobe for isotropic rows)
inline float3 bsdf_lobe_t(__global const float *r, float3 n, float3 s, float3 w, float3 v)
{
    const float av = r[AIC_MAT_ALPHA_V];
    if (!(av > 0.0f) || (int)r[AIC_MAT_LOBE] < 2)
        return bsdf_lobe(r, n, w, v);
    float cw, cv;
    float3 h;
    if (!microfacet_half(n, w, v, &cw, &cv, &h))
        return (float3)(0.0f);
    // Shading frame: s made orthogonal to n, t = n x s
    s = normalize(s - n * dot(n, s));
    const float3 t = cross(n, s);
    const float au = r[AIC_MAT_PARAM];
    const int beck = (int)r[AIC_MAT_LOBE] == 3;
    const float wh = dot(w, h);
    const float d = microfacet_d_aniso((float3)(dot(h, s), dot(h, t), dot(h, n)), au, av, beck);
    const float g = smith_g1_aniso((float3)(dot(w, s), dot(w, t), cw), wh, au, av, beck)
                    * smith_g1_aniso((float3)(dot(v, s), dot(v, t), cv), dot(v, h), au, av, beck);
    return microfacet_fresnel(r, d * g / (4.0f * cw * cv), wh);
}

// bsdf_f of a point with tangent s
inline float3 bsdf_f_t(__global const float *tab, int mat, float3 base, float3 spec, float3 w, float3 n, float3 s,
                       float3 v)
{
    if (mat < 0)
        return base;
    __global const float *r = tab + (size_t)mat * AIC_MAT_ROW;
    float3 f = ((int)r[AIC_MAT_COAT] == 0) ? base : base * coat_transmittance(r, dot(v, n));
    if (!(spec.x > 0.0f || spec.y > 0.0f || spec.z > 0.0f))
        return f;
    return f + spec * bsdf_lobe_t(r, n, s, w, v);
}
// }}}
#endif

#endif
