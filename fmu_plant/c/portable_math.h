/* Elementary functions from IEEE 754 double arithmetic alone: the same bits on every CPU, libm and
 * operating system (docs/model.md §5.1).
 *
 * A C library picks its exp, pow, tanh, sin, ... by CPU (glibc has FMA variants, other systems
 * other algorithms), and each is free to differ from the others in the last bit. The bench's
 * closed loops are chaotic, so one such bit grows to a different trajectory within seconds. The
 * functions here use only +, -, *, / and sqrt (correctly rounded by IEEE 754 on every platform),
 * comparisons, and the exact operations floor, fabs, copysign, ldexp and frexp; compiled without
 * contraction into fused multiply-adds (-ffp-contract=off, the default of ISO C modes and of MSVC),
 * they give one result per argument everywhere. tests/fmu/test_portable_math.py measures their
 * distance from glibc's answers on the ranges the models use and beyond (1 ulp for exp, log, cos
 * and pow, 2 for sin, 3 for tanh and cbrt), and tests/portability proves the bits do not depend
 * on the C library.
 *
 * Every function is static inline: each file that includes the header gets its own copy, and an
 * unused one costs nothing. Methods (all textbook): exp and expm1 by reduction x = k ln2 + r,
 * |r| <= ln2/2, with a two-part ln2 (k*LN2_HI exact) and Taylor's series to r^14; log by
 * x = 2^e m, sqrt(1/2) <= m < sqrt(2), s = (m-1)/(m+1) and the series of 2 atanh(s) to s^23; pow
 * as exp(y log x) with log x carried in two doubles and the product split by Dekker's method;
 * cbrt by Newton's iteration on [1/2, 4); sin and cos by reduction modulo pi/2 with a three-part
 * pi/2 (accurate for |x| < 1.6e6) and Taylor's series to x^19. */
#ifndef PORTABLE_MATH_H
#define PORTABLE_MATH_H

#include <math.h>
#include <stdint.h>
#include <string.h>

#define PM_LN2_HI 0x1.62e42ffp-1              /* ln 2 to 32 bits: k*PM_LN2_HI is exact for |k| < 2^21 */
#define PM_LN2_LO (-0x1.718432a1b0e26p-35)    /* ln 2 - PM_LN2_HI */
#define PM_INV_LN2 0x1.71547652b82fep+0
#define PM_HALF_LN2 0x1.62e42fefa39efp-2
#define PM_SQRT1_2 0x1.6a09e667f3bcdp-1
#define PM_PIO2_1 0x1.921fb544p+0             /* pi/2 to 33 bits */
#define PM_PIO2_2 0x1.0b4611a6p-34            /* the next 33 bits */
#define PM_PIO2_3 0x1.3198a2e037073p-69       /* the rest */
#define PM_TWO_OVER_PI 0x1.45f306dc9c883p-1
#define PM_EXP_MAX 709.782712893384           /* above: exp overflows */
#define PM_EXP_MIN (-745.1332191019412)       /* below: exp is 0 */

/* x * 2^k, exactly as ldexp gives it; without its call where 2^k is a normal double (then the
 * product is exact unless it leaves the normal range, where ldexp's answer is taken) */
static inline double pm_scale2(double x, int k) {
    uint64_t bits;
    double two_k, y;
    if (k < -1021 || k > 1023) return ldexp(x, k);
    bits = (uint64_t)(k + 1023) << 52;
    memcpy(&two_k, &bits, sizeof two_k);
    y = x * two_k;
    return fabs(y) >= 0x1p-1022 && fabs(y) <= 0x1.fffffffffffffp+1023 ? y : ldexp(x, k);
}

/* floor(t), exact, without the C library's call where |t| < 2^30 (a conversion to int instead) */
static inline double pm_floor(double t) {
    int i;
    if (!(fabs(t) < 0x1p30)) return floor(t);
    i = (int)t; /* truncates towards 0 */
    return (double)(t < (double)i ? i - 1 : i);
}

/* e^r - 1 for |r| <= ln2/2: sum of r^n/n!, n = 1..14, by Horner's rule (1/n! rounded to nearest) */
static inline double pm_expm1_reduced(double r) {
    double p = 0x1.93974a8c07c9dp-37;
    p = p * r + 0x1.6124613a86d09p-33;
    p = p * r + 0x1.1eed8eff8d898p-29;
    p = p * r + 0x1.ae64567f544e4p-26;
    p = p * r + 0x1.27e4fb7789f5cp-22;
    p = p * r + 0x1.71de3a556c734p-19;
    p = p * r + 0x1.a01a01a01a01ap-16;
    p = p * r + 0x1.a01a01a01a01ap-13;
    p = p * r + 0x1.6c16c16c16c17p-10;
    p = p * r + 0x1.1111111111111p-7;
    p = p * r + 0x1.5555555555555p-5;
    p = p * r + 0x1.5555555555555p-3;
    p = p * r + 0.5;
    return r + r * (r * p);
}

static inline double pm_exp(double x) {
    double k, r;
    if (x != x) return x;
    if (x > PM_EXP_MAX) return HUGE_VAL;
    if (x < PM_EXP_MIN) return 0.0;
    k = pm_floor(x * PM_INV_LN2 + 0.5);
    r = (x - k * PM_LN2_HI) - k * PM_LN2_LO;
    return pm_scale2(1.0 + pm_expm1_reduced(r), (int)k);
}

static inline double pm_expm1(double x) {
    double k, r, em, two_k;
    if (x != x) return x;
    if (fabs(x) <= PM_HALF_LN2) return pm_expm1_reduced(x);
    if (x > 40.0) return pm_exp(x) - 1.0; /* e^40 > 2^53: the -1 is below the last bit */
    if (x < -40.0) return -1.0;           /* e^-40 < 2^-54 */
    k = pm_floor(x * PM_INV_LN2 + 0.5);
    r = (x - k * PM_LN2_HI) - k * PM_LN2_LO;
    em = pm_expm1_reduced(r);
    two_k = pm_scale2(1.0, (int)k);
    return two_k * em + (two_k - 1.0); /* 2^k (1 + em) - 1, both terms exact or nearly */
}

/* tanh x = em / (em + 2) with em = e^(2|x|) - 1: no cancellation near 0 */
static inline double pm_tanh(double x) {
    double a = fabs(x), em, t;
    if (x != x) return x;
    if (a > 22.0) {
        t = 1.0; /* 1 - tanh 22 < 2^-54 */
    } else {
        em = pm_expm1(2.0 * a);
        t = em / (em + 2.0);
    }
    return copysign(t, x);
}

/* log(1 + f) for m = 1 + f in [sqrt(1/2), sqrt(2)): f - s (f - R) with s = f / (2 + f) and
 * R = sum 2 s^(2j) / (2j + 1), j = 1..11 (it is 2 atanh(s) = 2s + s R, and 2s = f - s f) */
static inline double pm_log1p_reduced(double f, double *s_out) {
    double s = f / (2.0 + f), z = s * s;
    double R = 0x1.642c8590b2164p-4;
    R = R * z + 0x1.8618618618618p-4;
    R = R * z + 0x1.af286bca1af28p-4;
    R = R * z + 0x1.e1e1e1e1e1e1ep-4;
    R = R * z + 0x1.1111111111111p-3;
    R = R * z + 0x1.3b13b13b13b14p-3;
    R = R * z + 0x1.745d1745d1746p-3;
    R = R * z + 0x1.c71c71c71c71cp-3;
    R = R * z + 0x1.2492492492492p-2;
    R = R * z + 0x1.999999999999ap-2;
    R = R * z + 0x1.5555555555555p-1;
    R = R * z;
    *s_out = s;
    return s * (f - R); /* log(1 + f) = f - this */
}

/* x = 2^e (1 + f), 1 + f in [sqrt(1/2), sqrt(2)); f is exact */
static inline double pm_reduce_log(double x, int *e) {
    double m = frexp(x, e);
    if (m < PM_SQRT1_2) {
        m *= 2.0;
        *e -= 1;
    }
    return m - 1.0;
}

static inline double pm_log(double x) {
    int e;
    double f, s, c;
    if (x != x) return x;
    if (x < 0.0) return NAN;
    if (x == 0.0) return -HUGE_VAL;
    if (x == HUGE_VAL) return x;
    f = pm_reduce_log(x, &e);
    c = pm_log1p_reduced(f, &s);
    return (double)e * PM_LN2_HI + ((f - c) + (double)e * PM_LN2_LO);
}

/* a*b = hi + lo exactly (Dekker's product, no fused multiply-add needed); |a|, |b| < 2^996 */
static inline void pm_two_product(double a, double b, double *hi, double *lo) {
    const double split = 134217729.0; /* 2^27 + 1 */
    double ta = split * a, tb = split * b;
    double a_hi = ta - (ta - a), a_lo = a - a_hi;
    double b_hi = tb - (tb - b), b_lo = b - b_hi;
    *hi = a * b;
    *lo = ((a_hi * b_hi - *hi) + a_hi * b_lo + a_lo * b_hi) + a_lo * b_lo;
}

/* x^y for x >= 0 (the laws need no negative base: they take |x|^y and the sign apart) */
static inline double pm_pow(double x, double y) {
    int e;
    double f, s, c, L1, hi, bb, lo, ph, pl, k, r;
    if (x != x || y != y) return x + y;
    if (y == 0.0 || x == 1.0) return 1.0;
    if (x < 0.0) return NAN;
    if (x == 0.0) return y > 0.0 ? 0.0 : HUGE_VAL;
    if (x == HUGE_VAL) return y > 0.0 ? HUGE_VAL : 0.0;
    if (fabs(y) > 0x1p60) return (x > 1.0) == (y > 0.0) ? HUGE_VAL : 0.0;
    /* log x = hi + lo: e ln2 (two parts) + log(1 + f), its large part f exact */
    f = pm_reduce_log(x, &e);
    c = pm_log1p_reduced(f, &s);
    L1 = (double)e * PM_LN2_HI;
    hi = L1 + f;
    bb = hi - L1;
    lo = (L1 - (hi - bb)) + (f - bb); /* the rounding error of hi, exactly (Knuth's two-sum) */
    lo += (double)e * PM_LN2_LO - c;
    /* y log x = ph + pl */
    pm_two_product(y, hi, &ph, &pl);
    pl += y * lo;
    if (ph > PM_EXP_MAX) return HUGE_VAL;
    if (ph < PM_EXP_MIN) return 0.0;
    k = pm_floor(ph * PM_INV_LN2 + 0.5);
    r = ((ph - k * PM_LN2_HI) + pl) - k * PM_LN2_LO;
    return pm_scale2(1.0 + pm_expm1_reduced(r), (int)k);
}

/* x^n for a whole n >= 0 by repeated products (the order the Python twin uses) */
static inline double pm_ipow(double x, int n) {
    double p = 1.0;
    int i;
    for (i = 0; i < n; i++) p = i == 0 ? x : p * x;
    return p;
}

static inline double pm_cbrt(double x) {
    int e, rem, i;
    double a, m, y;
    if (x != x || x == 0.0 || fabs(x) == HUGE_VAL) return x;
    a = fabs(x);
    m = frexp(a, &e); /* a = m 2^e, 1/2 <= m < 1 */
    rem = e % 3;
    if (rem < 0) rem += 3;
    m = pm_scale2(m, rem); /* m in [1/2, 4), e - rem a multiple of 3 */
    e -= rem;
    y = 0.6 + 0.3 * m; /* within 14 % of cbrt(m) on [1/2, 4) */
    for (i = 0; i < 6; i++) y = y - (y - m / (y * y)) / 3.0; /* Newton: quadratic, 14 % -> 1e-16 in 5 */
    return copysign(pm_scale2(y, e / 3), x);
}

/* sin and cos of |r| <= pi/4: Taylor's series to r^19 and r^18 */
static inline double pm_sin_reduced(double r) {
    double z = r * r;
    double p = 0x1.2f49b46814157p-57;
    p = -p * z + 0x1.952c77030ad4ap-49;
    p = -p * z + 0x1.ae7f3e733b81fp-41;
    p = -p * z + 0x1.6124613a86d09p-33;
    p = -p * z + 0x1.ae64567f544e4p-26;
    p = -p * z + 0x1.71de3a556c734p-19;
    p = -p * z + 0x1.a01a01a01a01ap-13;
    p = -p * z + 0x1.1111111111111p-7;
    p = -p * z + 0x1.5555555555555p-3;
    return r - r * (z * p);
}

static inline double pm_cos_reduced(double r) {
    double z = r * r;
    double p = 0x1.6827863b97d97p-53;
    p = -p * z + 0x1.ae7f3e733b81fp-45;
    p = -p * z + 0x1.93974a8c07c9dp-37;
    p = -p * z + 0x1.1eed8eff8d898p-29;
    p = -p * z + 0x1.27e4fb7789f5cp-22;
    p = -p * z + 0x1.a01a01a01a01ap-16;
    p = -p * z + 0x1.6c16c16c16c17p-10;
    p = -p * z + 0x1.5555555555555p-5;
    p = -p * z + 0.5;
    return 1.0 - z * p;
}

/* x = k pi/2 + r, |r| <= pi/4 (about), q = k mod 4 */
static inline double pm_reduce_pio2(double x, int *q) {
    double k = pm_floor(x * PM_TWO_OVER_PI + 0.5);
    *q = (int)(k - 4.0 * pm_floor(k * 0.25));
    return ((x - k * PM_PIO2_1) - k * PM_PIO2_2) - k * PM_PIO2_3;
}

/* sin(r + q pi/2) for |r| <= pi/4, q in 0..3 */
static inline double pm_sin_quadrant(double r, int q) {
    switch (q & 3) {
    case 0: return pm_sin_reduced(r);
    case 1: return pm_cos_reduced(r);
    case 2: return -pm_sin_reduced(r);
    default: return -pm_cos_reduced(r);
    }
}

static inline double pm_sin(double x) {
    int q;
    double r;
    if (x != x || fabs(x) == HUGE_VAL) return x - x;
    if (x == 0.0) return x; /* keeps the sign of -0 */
    r = pm_reduce_pio2(x, &q);
    return pm_sin_quadrant(r, q);
}

/* cos x = sin(x + pi/2): one quadrant on */
static inline double pm_cos(double x) {
    int q;
    double r;
    if (x != x || fabs(x) == HUGE_VAL) return x - x;
    r = pm_reduce_pio2(x, &q);
    return pm_sin_quadrant(r, q + 1);
}

#endif /* PORTABLE_MATH_H */
