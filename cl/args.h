// args.h: the kernel argument lists that several kernels share, one macro per device object.
// A kernel's parameters spell each object's list by its macro, and the host passes the same
// object's arguments in the same order (aic_cl/opencl.py: run):
//   POINT_ARGS     receivers at some points            aic_cl/contrib.py: point_args
//   VPL_ARGS       VPLs                                aic_cl/contrib.py: vpl_args, DeviceVPLs.args
//   RECEIVER_ARGS  the sampler's receivers             aic_cl/sample.py: DeviceReceivers.args
//   TABLE_ARGS     a CDF table as the sampler reads it aic_cl/cdf_table.py: CdfTable.args
//   MIXTURE_ARGS   each receiver's cache points and table   aic_cl/sample.py: DeviceMixture.args
//   RAY_END_ARGS   ray ends of VPLs at infinity        aic_cl/rays.py: RayBuilder.end_args
// Points and VPLs are structure-of-arrays, float32 (x, y, z and r, g, b columns).
#ifndef AIC_ARGS_H
#define AIC_ARGS_H

// Glossy builds (AIC_GLOSSY): the BSDF lobes of receivers (p*) and VPLs (v*), cl/bsdf.h:
// w (the receiver's direction to the viewer, the VPL's to the light's previous vertex),
// spec (the specular colour; VPLs: flux x it), the material row and the material table
#ifdef AIC_GLOSSY
#define GLOSSY_POINT_ARGS                                                      \
    , __global const float *restrict pwx, __global const float *restrict pwy,  \
    __global const float *restrict pwz,                                        \
    __global const float *restrict psr, __global const float *restrict psg,    \
    __global const float *restrict psb, __global const int *restrict pmat,     \
    __global const float *restrict ptab
#define GLOSSY_VPL_ARGS                                                        \
    , __global const float *restrict vwx, __global const float *restrict vwy,  \
    __global const float *restrict vwz,                                        \
    __global const float *restrict vsr, __global const float *restrict vsg,    \
    __global const float *restrict vsb, __global const int *restrict vmat,     \
    __global const float *restrict vtab
#else
#define GLOSSY_POINT_ARGS
#define GLOSSY_VPL_ARGS
#endif

// Anisotropic builds (AIC_ANISOTROPIC, scenes with an anisotropic roughconductor): each
// receiver's (pt*) and VPL's (vt*) unit tangent, the shading frame's s (cl/bsdf.h: bsdf_f_t)
#ifdef AIC_ANISOTROPIC
#define ANISO_POINT_ARGS                                                       \
    , __global const float *restrict ptx, __global const float *restrict pty,  \
    __global const float *restrict ptz
#define ANISO_VPL_ARGS                                                         \
    , __global const float *restrict vtx, __global const float *restrict vty,  \
    __global const float *restrict vtz
#else
#define ANISO_POINT_ARGS
#define ANISO_VPL_ARGS
#endif

// Per-receiver VPL depth limit (AIC_DEPTH_LIMIT, only for scenes with a specular camera chain
// and a bounded max_depth): each receiver's largest VPL depth pdmax, each VPL's depth vdepth
// (0: emission, k: k-th bounce); cl/geometry.h: DEPTH_OK
#ifdef AIC_DEPTH_LIMIT
#define DEPTH_POINT_ARGS , __global const int *restrict pdmax
#define DEPTH_VPL_ARGS , __global const char *restrict vdepth
#else
#define DEPTH_POINT_ARGS
#define DEPTH_VPL_ARGS
#endif

// np receivers: position p, unit normal n, diffuse BRDF f (then the lobes, the tangents and the
// depth limit)
#define POINT_ARGS                                                             \
    const int np,                                                              \
    __global const float *restrict px, __global const float *restrict py,      \
    __global const float *restrict pz,                                         \
    __global const float *restrict nx, __global const float *restrict ny,      \
    __global const float *restrict nz,                                         \
    __global const float *restrict fr, __global const float *restrict fg,      \
    __global const float *restrict fb GLOSSY_POINT_ARGS ANISO_POINT_ARGS DEPTH_POINT_ARGS

// nv VPLs: position q, unit normal m, weight W, kind byte (AIC_VPL_*), spot cone (then the
// lobes, the tangents and the depths)
#define VPL_ARGS                                                               \
    const int nv,                                                              \
    __global const float *restrict qx, __global const float *restrict qy,      \
    __global const float *restrict qz,                                         \
    __global const float *restrict mx, __global const float *restrict my,      \
    __global const float *restrict mz,                                         \
    __global const float *restrict wr, __global const float *restrict wg,      \
    __global const float *restrict wb,                                         \
    __global const uchar *restrict vomni,                                      \
    __global const float4 *restrict vcone GLOSSY_VPL_ARGS ANISO_VPL_ARGS DEPTH_VPL_ARGS

// The sampler's receivers: the points and each one's pixel (its random numbers' key)
#define RECEIVER_ARGS POINT_ARGS, __global const uint *restrict pixel

// A CDF table of cache points x AIC_T techniques over the nv VPLs, interleaved (cl/sample.cl):
// cache point r in bank r / bank_cache_points, each row's guide table of gsize entries, row flags.
// AIC_TABLE16 (aic_cl/cdf_table.py: Table16, AIC_T = 1): the banks hold the fine uint16 CDFs
// (nblocks * CDF16_BLOCK per row), coarse the uint32 block CDFs (nblocks per row)
#ifdef AIC_TABLE16
#define TABLE_ARGS                                                             \
    __global const ushort *restrict bank0, __global const ushort *restrict bank1, \
    __global const ushort *restrict bank2, __global const ushort *restrict bank3, \
    const int bank_cache_points,                                               \
    __global const uint *restrict coarse, const int nblocks,                   \
    __global const uchar *restrict row_flags
#else
#define TABLE_ARGS                                                             \
    __global const float *restrict bank0, __global const float *restrict bank1, \
    __global const float *restrict bank2, __global const float *restrict bank3, \
    const int bank_cache_points,                                                    \
    __global const int *restrict guide, const int gsize,                       \
    __global const uchar *restrict row_flags
#endif

// Each receiver's AIC_M cache points and their weights, the table, and per technique its
// fraction and alpha-max confidence
#define MIXTURE_ARGS                                                           \
    __global const int *restrict rec, __global const float *restrict recw,    \
    TABLE_ARGS,                                                                \
    __constant float *tech_frac, __constant float *alpha

// VPLs at infinity (AIC_DIRECTIONAL_VPLS): which VPLs, their directions towards the light,
// and the ray length (cl/rays.h)
#ifdef AIC_DIRECTIONAL_VPLS
#define RAY_END_ARGS , __global const uchar *restrict vdir, __global const float *restrict vnormal, const float far
#else
#define RAY_END_ARGS
#endif

#endif
