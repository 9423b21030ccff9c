/* A small seeded pseudo-random generator for the phantom (splitmix64):
 * self-contained so that the same seed gives the same bytes on every
 * platform, no rand(), no time, no global state. */
#ifndef SADDLE_PHANTOM_RNG_H
#define SADDLE_PHANTOM_RNG_H

#include <stdint.h>

typedef struct {
    uint64_t state;
} phantom_rng;

static inline uint64_t phantom_mix64(uint64_t z)
{
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* An independent stream per purpose (placement, noise, ...) so that one
 * option does not shift the random numbers of another. */
static inline phantom_rng phantom_rng_stream(uint64_t seed, uint64_t stream)
{
    phantom_rng r;
    r.state = phantom_mix64(seed * 0x9E3779B97F4A7C15ull + phantom_mix64(stream + 0x632BE59BD9B4E019ull));
    return r;
}

static inline uint64_t phantom_rng_next(phantom_rng *r)
{
    r->state += 0x9E3779B97F4A7C15ull;
    return phantom_mix64(r->state);
}

/* Uniform in [0, 1) with 53 random bits. */
static inline double phantom_rng_uniform(phantom_rng *r)
{
    return (double)(phantom_rng_next(r) >> 11) * (1.0 / 9007199254740992.0);
}

/* Uniform in [a, b). */
static inline double phantom_rng_range(phantom_rng *r, double a, double b)
{
    return a + (b - a) * phantom_rng_uniform(r);
}

#endif
