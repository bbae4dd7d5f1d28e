/* xoshiro256** with splitmix64 seeding and ziggurat normals; see qbilateral/prng.h. */
#include "qbilateral/prng.h"

#include <math.h>

#include "prng_ziggurat_tables.h"

static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

uint64_t qb_splitmix64(uint64_t *x)
{
    uint64_t z = (*x += UINT64_C(0x9e3779b97f4a7c15));
    z = (z ^ (z >> 30)) * UINT64_C(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94d049bb133111eb);
    return z ^ (z >> 31);
}

/* One xoshiro256** step.  File-local, so that the calls below are inlined even in the shared
 * library (a call of the exported qb_rng_next would go through the PLT there). */
static uint64_t rng_next(qb_rng *rng)
{
    uint64_t *s = rng->s;
    const uint64_t result = rotl(s[1] * 5, 7) * 9;
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

uint64_t qb_rng_next(qb_rng *rng) { return rng_next(rng); }

/* The reference jump polynomial: equivalent to 2^128 calls of qb_rng_next. */
static void rng_jump(qb_rng *rng)
{
    static const uint64_t JUMP[4] = {UINT64_C(0x180ec6d33cfd0aba), UINT64_C(0xd5a61266f0c9392c),
                                     UINT64_C(0xa9582618e03fc9aa), UINT64_C(0x39abdc4529b1661c)};
    uint64_t s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    int i, b;
    for (i = 0; i < 4; ++i) {
        for (b = 0; b < 64; ++b) {
            if (JUMP[i] & (UINT64_C(1) << b)) {
                s0 ^= rng->s[0];
                s1 ^= rng->s[1];
                s2 ^= rng->s[2];
                s3 ^= rng->s[3];
            }
            (void)rng_next(rng);
        }
    }
    rng->s[0] = s0;
    rng->s[1] = s1;
    rng->s[2] = s2;
    rng->s[3] = s3;
}

void qb_rng_seed(qb_rng *rng, uint64_t seed, unsigned stream)
{
    uint64_t x = seed;
    unsigned j;
    rng->s[0] = qb_splitmix64(&x);
    rng->s[1] = qb_splitmix64(&x);
    rng->s[2] = qb_splitmix64(&x);
    rng->s[3] = qb_splitmix64(&x);
    for (j = 0; j < stream; ++j)
        rng_jump(rng);
}

/* (x >> 11) 2^-53, in [0, 1) */
static double uniform(qb_rng *rng) { return (double)(rng_next(rng) >> 11) * 0x1.0p-53; }

double qb_rng_uniform(qb_rng *rng) { return uniform(rng); }

/* (x >> 11) 2^-53 + 2^-53, in (0, 1]: its logarithm is finite. */
static double uniform_pos(qb_rng *rng) { return (double)((rng_next(rng) >> 11) + 1) * 0x1.0p-53; }

/* The ziggurat (prng.h); its tables: K[i] (fast-path bound), W[i] (magnitude scale),
 * F[i] = f(x_i) and R = r, generated into prng_ziggurat_tables.h. */

/* One attempt on the 64-bit output b, *z set when it is accepted (prng.h steps 1-3). */
static int zig_attempt(qb_rng *rng, uint64_t b, double *z)
{
    const unsigned i = (unsigned)(b & 0xff);
    const int neg = (int)((b >> 8) & 1);
    const uint64_t m = (b >> 9) & ((UINT64_C(1) << 52) - 1);
    const double x = (double)(int64_t)m * QB_ZIG_W[i]; /* m < 2^52: exact conversion */
    if (m < QB_ZIG_K[i]) {
        *z = neg ? -x : x; /* 1. the fast path */
        return 1;
    }
    if (i == 0) { /* 2. the tail beyond r: Marsaglia's exponential method */
        for (;;) {
            const double t = -log(uniform_pos(rng)) / QB_ZIG_R;
            const double y = -log(uniform_pos(rng));
            if (y + y > t * t) {
                *z = neg ? -(QB_ZIG_R + t) : QB_ZIG_R + t;
                return 1;
            }
        }
    } else { /* 3. the wedge; product and sum rounded separately (no FMA) */
        const double dy = uniform(rng) * (QB_ZIG_F[i - 1] - QB_ZIG_F[i]);
        const double y = QB_ZIG_F[i] + dy;
        if (y < exp(-0.5 * x * x)) {
            *z = neg ? -x : x;
            return 1;
        }
    }
    return 0;
}

/* +x or -x by the sign bit */
static const double SIGN[2] = {1.0, -1.0};

/* The rare paths: the attempt on b went past the fast path (kept out of line, so that the
 * fast path needs no saved registers). */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static double zig_slow(qb_rng *rng, uint64_t b)
{
    double z;
    while (!zig_attempt(rng, b, &z))
        b = rng_next(rng);
    return z;
}

double qb_rng_normal(qb_rng *rng)
{
    /* the fast path inline (99.2 % of the calls), the rest in zig_slow */
    const uint64_t b = rng_next(rng);
    const unsigned i = (unsigned)(b & 0xff);
    const uint64_t m = (b >> 9) & ((UINT64_C(1) << 52) - 1);
    if (m < QB_ZIG_K[i]) /* the sign by a multiplication (exact), not a 50 % branch */
        return (double)(int64_t)m * QB_ZIG_W[i] * SIGN[(b >> 8) & 1];
    return zig_slow(rng, b);
}
