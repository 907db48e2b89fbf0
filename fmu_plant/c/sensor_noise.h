/* The sensor noise of the controller's sensing chain (docs/model.md §4): one generator, used by
 * SlidingModeController.fmu and, through fmu_plant.portable, by the Python and compiled
 * controllers of the native run, so that every path draws the same samples from the same seed.
 *
 * xoshiro256** 1.0 (Blackman and Vigna's algorithm) whose four words are four outputs of
 * splitmix64 started at `seed`; a uniform double in [0, 1) is the top 53 bits times 2^-53; normal
 * samples come from Marsaglia's polar method (pairs, the second kept for the next draw), with the
 * portable log, so the samples are the same bits on every platform. At each sample the three
 * sensors y, p_P, p_N draw in that order, each sample times its sensor's standard deviation. */
#ifndef SENSOR_NOISE_H
#define SENSOR_NOISE_H

#include <stdint.h>

#include "portable_math.h"

typedef struct {
    uint64_t s[4];
    double spare;
    int32_t has_spare;
} noise_stream;

static inline uint64_t noise_splitmix64(uint64_t *x) {
    uint64_t z = (*x += 0x9e3779b97f4a7c15u);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9u;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebu;
    return z ^ (z >> 31);
}

static inline uint64_t noise_rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static inline uint64_t noise_next(noise_stream *g) {
    uint64_t *s = g->s;
    uint64_t result = noise_rotl(s[1] * 5, 7) * 9, t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = noise_rotl(s[3], 45);
    return result;
}

static inline void noise_seed(noise_stream *g, uint64_t seed) {
    int i;
    for (i = 0; i < 4; i++) g->s[i] = noise_splitmix64(&seed);
    g->spare = 0.0;
    g->has_spare = 0;
}

static inline double noise_uniform(noise_stream *g) { return (double)(noise_next(g) >> 11) * 0x1.0p-53; }

static inline double noise_normal(noise_stream *g) {
    double x, y, r;
    if (g->has_spare) {
        g->has_spare = 0;
        return g->spare;
    }
    do {
        x = 2.0 * noise_uniform(g) - 1.0;
        y = 2.0 * noise_uniform(g) - 1.0;
        r = x * x + y * y;
    } while (r >= 1.0 || r == 0.0);
    r = sqrt(-2.0 * pm_log(r) / r);
    g->spare = y * r;
    g->has_spare = 1;
    return x * r;
}

/* One sample's noise of y, p_P, p_N (m, Pa, Pa) */
static inline void noise_sample(noise_stream *g, double y_std, double p_std, double out[3]) {
    out[0] = y_std * noise_normal(g);
    out[1] = p_std * noise_normal(g);
    out[2] = p_std * noise_normal(g);
}

#endif /* SENSOR_NOISE_H */
