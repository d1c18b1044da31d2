// rng.h: counter-based random numbers (Philox4x32-10, Random123 via pyopencl).
//
// Every random number is a pure function of (seed, pixel, sample, stream): an image does
// not depend on how work is split into batches, tiles, passes or machines.
//   key     = (seed, AIC_RNG_SALT)
//   counter = (pixel, sample, stream, 0)     sample counts across passes
// One call gives four 32-bit words; uniform_from_bits maps a word to [0, 1 - 2^-24]
// exactly (24 bits, so every value is a float32 and 1 is never reached).
#ifndef AIC_RNG_H
#define AIC_RNG_H

#include <pyopencl-random123/philox.cl>

#define AIC_RNG_SALT 0x41494321u

inline float uniform_from_bits(uint x)
{
    return (float)(x >> 8) * 0x1.0p-24f;
}

inline uint4 rng_words(uint seed, uint pixel, uint sample, uint stream)
{
    philox4x32_ctr_t c = {{pixel, sample, stream, 0u}};
    philox4x32_key_t k = {{seed, AIC_RNG_SALT}};
    philox4x32_ctr_t r = philox4x32(c, k);
    return (uint4)(r.v[0], r.v[1], r.v[2], r.v[3]);
}

inline float4 rng_uniform4(uint seed, uint pixel, uint sample, uint stream)
{
    uint4 w = rng_words(seed, pixel, sample, stream);
    return (float4)(uniform_from_bits(w.x), uniform_from_bits(w.y), uniform_from_bits(w.z),
                    uniform_from_bits(w.w));
}

#endif
