/* A C library that differs from the machine's in the last bit: loaded with LD_PRELOAD before libm,
 * it answers one call in about 1024 of each elementary function one ulp away from libm's answer
 * (which calls, chosen by a hash of the argument's bits: the same argument always gets the same
 * answer, as with a real libm). tests/portability/test_portability.py runs the goldens under it:
 * a result that still depends on the C library's last bits changes there.
 *
 * At exit it writes how many calls it answered and how many it moved to $LIBM_SHIM_REPORT. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static unsigned long long calls, moved;

static int moves(double x, double y) {
    uint64_t b, c;
    memcpy(&b, &x, sizeof b);
    memcpy(&c, &y, sizeof c);
    b ^= c * 0xbf58476d1ce4e5b9ull;
    b ^= b >> 31;
    b *= 0x9e3779b97f4a7c15ull;
    return (b >> 54) == 0; /* 1 in 1024 */
}

static double nudge(double x, double y, double r) {
    calls++;
    if (!isfinite(r) || !moves(x, y)) return r;
    moved++;
    return nextafter(r, (moves(y, x) ? INFINITY : -INFINITY));
}

#define ONE(name)                                                                 \
    double name(double x) {                                                       \
        static double (*real)(double);                                            \
        if (!real) real = (double (*)(double))dlsym(RTLD_NEXT, #name);            \
        return nudge(x, 0.0, real(x));                                            \
    }
#define TWO(name)                                                                 \
    double name(double x, double y) {                                             \
        static double (*real)(double, double);                                    \
        if (!real) real = (double (*)(double, double))dlsym(RTLD_NEXT, #name);    \
        return nudge(x, y, real(x, y));                                           \
    }

ONE(exp) ONE(exp2) ONE(expm1) ONE(log) ONE(log2) ONE(log10) ONE(log1p) ONE(tanh) ONE(sinh) ONE(cosh)
ONE(sin) ONE(cos) ONE(tan) ONE(asin) ONE(acos) ONE(atan) ONE(cbrt) ONE(erf) ONE(erfc)
TWO(pow) TWO(atan2) TWO(hypot)

__attribute__((destructor)) static void report(void) {
    const char *path = getenv("LIBM_SHIM_REPORT");
    FILE *f;
    if (!path || !(f = fopen(path, "w"))) return;
    fprintf(f, "%llu %llu\n", calls, moved);
    fclose(f);
}
