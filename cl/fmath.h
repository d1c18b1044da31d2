// fmath.h: inline forms of the float builtins that PoCL 3.0 (LLVM 14) calls out of line.
//
// PoCL compiles dot, length, sqrt, fmin, fmax, clamp, fabs and min as calls into its kernel
// library.  A call in a kernel's body keeps LLVM from vectorising the work-group loop
// across work-items, so a dense kernel that calls one runs one work-item at a time
// (scalar code).  These forms inline to plain instructions and return the same bits as the
// builtins on this PoCL, zeros of either sign, infinities and NaN included (checked by
// tests/test_opencl.py::test_fmath_equals_builtins on special and random values):
//   aic_dot3(a, b)     (a.x b.x + a.y b.y) + a.z b.z, no fused multiply-add (aic_dot3s:
//                      the same from the components)
//   aic_length3s(x, y, z)  sqrt of the squared length, rescaled by 2^86 / 2^-65 where it
//                      underflows (< FLT_MIN) or overflows (inf), as PoCL's length
//   aic_sqrt(x)        the correctly rounded square root (LLVM's sqrt intrinsic)
//   aic_fmax(a, b)     a when a > b or b is NaN, else b (ties give b: fmax(0, -0) = -0)
//   aic_fmin(a, b)     a when a < b or b is NaN, else b
//   aic_clamp(x, l, h) aic_fmin(aic_fmax(x, l), h)
//   aic_fabs(x)        |x| (the sign bit cleared)
//   aic_min(a, b)      the smaller int
// Kernels use these where they run per pair or per sample; the builtins stay where a
// transcendental call (acos, atan2, pow) would keep the loop scalar anyway.
#ifndef AIC_FMATH_H
#define AIC_FMATH_H

// The dot product of vectors given by their components (aic_dot3s) or as float3, and the
// length from the components: dense kernels use the component forms, since LLVM 14 does not vectorise the work-group
// loop over float3 values ("instruction return type cannot be vectorized").
inline float aic_dot3s(float ax, float ay, float az, float bx, float by, float bz)
{
#pragma OPENCL FP_CONTRACT OFF
    return (ax * bx + ay * by) + az * bz;
}

inline float aic_dot3(float3 a, float3 b)
{
    return aic_dot3s(a.x, a.y, a.z, b.x, b.y, b.z);
}

inline float aic_sqrt(float x)
{
    return __builtin_sqrtf(x);
}

inline float aic_length3s(float x, float y, float z)
{
#pragma OPENCL FP_CONTRACT OFF
    const float l2 = aic_dot3s(x, y, z, x, y, z);
    const int lo = l2 < FLT_MIN, hi = l2 == INFINITY;
    const float s = lo ? 0x1.0p+86f : hi ? 0x1.0p-65f : 1.0f;
    const float wx = x * s, wy = y * s, wz = z * s;
    return aic_sqrt(aic_dot3s(wx, wy, wz, wx, wy, wz)) * (lo ? 0x1.0p-86f : hi ? 0x1.0p+65f : 1.0f);
}

inline float aic_fmax(float a, float b)
{
    return (a > b || b != b) ? a : b;
}

inline float aic_fmin(float a, float b)
{
    return (a < b || b != b) ? a : b;
}

inline float aic_clamp(float x, float lo, float hi)
{
    return aic_fmin(aic_fmax(x, lo), hi);
}

inline float aic_fabs(float x)
{
    return __builtin_fabsf(x);
}

inline int aic_min(int a, int b)
{
    return a < b ? a : b;
}

#endif
