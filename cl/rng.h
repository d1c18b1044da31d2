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

// Philox4x32-10 for the 8 counters (pixel, sample0 + l, stream, 0), l = 0 .. 7, at once:
// word k of lane l in w[k][l], the words rng_words gives for each lane, bit for bit
// (Random123's rounds: mulhilo by the two multipliers, the first round with the key as
// given, the key bumped before each of the other nine).  A receiver's samples of one pass
// differ only in the sample counter, so their rounds run side by side.  The lanes are
// scalars in arrays with fixed trip counts and the high words come from 64-bit products:
// no call and no vector type (a uint8 would change the calling convention on CPUs without
// AVX), and LLVM vectorises the lanes to the CPU's own width.
inline void rng_words8(uint seed, uint pixel, uint sample0, uint stream, uint w[4][8])
{
    uint c0[8], c1[8], c2[8], c3[8];
    for (int l = 0; l < 8; ++l) {
        c0[l] = pixel;
        c1[l] = sample0 + (uint)l;
        c2[l] = stream;
        c3[l] = 0u;
    }
    uint k0 = seed, k1 = AIC_RNG_SALT;
    for (int r = 0; r < 10; ++r) {
        if (r > 0) {
            k0 += 0x9E3779B9u;
            k1 += 0xBB67AE85u;
        }
        for (int l = 0; l < 8; ++l) {
            const ulong p0 = (ulong)c0[l] * 0xD2511F53u, p1 = (ulong)c2[l] * 0xCD9E8D57u;
            const uint n0 = (uint)(p1 >> 32) ^ c1[l] ^ k0, n2 = (uint)(p0 >> 32) ^ c3[l] ^ k1;
            c1[l] = (uint)p1;
            c3[l] = (uint)p0;
            c0[l] = n0;
            c2[l] = n2;
        }
    }
    for (int l = 0; l < 8; ++l) {
        w[0][l] = c0[l];
        w[1][l] = c1[l];
        w[2][l] = c2[l];
        w[3][l] = c3[l];
    }
}

#endif
