/* The pose stage's own pseudo-random numbers: xoshiro256** (Blackman and
 * Vigna 2018) seeded through splitmix64, so a (seed, stream) pair gives the
 * same sequence on every platform (no rand(), no global state). Each run of
 * saddle-pose draws from its own stream. */
#ifndef SADDLE_POSE_RNG_H
#define SADDLE_POSE_RNG_H

#include <stdint.h>

typedef struct {
    uint64_t s[4];
} pose_rng;

static inline uint64_t pose_splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

/* Independent streams of one seed: the stream number is mixed in first. */
static inline void pose_rng_seed(pose_rng *r, uint64_t seed, uint64_t stream)
{
    uint64_t x = seed ^ (0xd1b54a32d192ed03ULL * (stream + 1));
    for (int i = 0; i < 4; i++)
        r->s[i] = pose_splitmix64(&x);
}

static inline uint64_t pose_rng_rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static inline uint64_t pose_rng_next(pose_rng *r)
{
    uint64_t *s = r->s;
    uint64_t out = pose_rng_rotl(s[1] * 5, 7) * 9;
    uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = pose_rng_rotl(s[3], 45);
    return out;
}

/* Uniform in [0, 1) with 53 random bits. */
static inline double pose_rng_uniform(pose_rng *r) { return (double)(pose_rng_next(r) >> 11) * 0x1.0p-53; }

/* Uniform integer in [0, n), n >= 1 (Lemire's multiply-shift with
 * rejection, so exactly uniform). */
static inline uint32_t pose_rng_below(pose_rng *r, uint32_t n)
{
    uint64_t m = (uint64_t)(uint32_t)(pose_rng_next(r) >> 32) * n;
    uint32_t lo = (uint32_t)m;
    if (lo < n) {
        uint32_t t = (uint32_t)(-n) % n;
        while (lo < t) {
            m = (uint64_t)(uint32_t)(pose_rng_next(r) >> 32) * n;
            lo = (uint32_t)m;
        }
    }
    return (uint32_t)(m >> 32);
}

#endif
