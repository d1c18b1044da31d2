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

// Philox4x32-10 for 8 counters (pixel, sample + lane, stream, 0) at once, lane l of word k
// in w[k].sl: the words rng_words gives for each lane, bit for bit (Random123's rounds:
// mulhilo by the two multipliers, the first round with the key as given, the key bumped
// before each of the other nine).  A receiver's samples of one pass differ only in the
// sample counter, so they make one vector and the multiplies run side by side.
// The high 32 bits of a * m, from 16-bit halves in 32-bit lanes (exact; no builtin call)
inline uint8 mulhi8(const uint8 a, const uint m)
{
    const uint8 al = a & 0xFFFFu, ah = a >> 16;
    const uint ml = m & 0xFFFFu, mh = m >> 16;
    const uint8 ll = al * ml, hl = ah * ml, lh = al * mh, hh = ah * mh;
    const uint8 mid = (ll >> 16) + (hl & 0xFFFFu) + lh;  // at most 2 (2^16 - 1) + (2^16 - 1)^2 = 2^32 - 1
    return hh + (hl >> 16) + (mid >> 16);
}

inline void rng_words8(uint seed, uint pixel, uint8 sample, uint stream, uint8 w[4])
{
    uint8 c0 = (uint8)(pixel), c1 = sample, c2 = (uint8)(stream), c3 = (uint8)(0u);
    uint k0 = seed, k1 = AIC_RNG_SALT;
    for (int r = 0; r < 10; ++r) {
        if (r > 0) {
            k0 += 0x9E3779B9u;
            k1 += 0xBB67AE85u;
        }
        const uint8 hi0 = mulhi8(c0, 0xD2511F53u);
        const uint8 lo0 = (uint8)(0xD2511F53u) * c0;
        const uint8 hi1 = mulhi8(c2, 0xCD9E8D57u);
        const uint8 lo1 = (uint8)(0xCD9E8D57u) * c2;
        c0 = hi1 ^ c1 ^ (uint8)(k0);
        c1 = lo1;
        c2 = hi0 ^ c3 ^ (uint8)(k1);
        c3 = lo0;
    }
    w[0] = c0;
    w[1] = c1;
    w[2] = c2;
    w[3] = c3;
}

#endif
