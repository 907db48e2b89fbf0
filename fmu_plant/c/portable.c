/* The portable functions (portable_math.h) and the sensor noise (sensor_noise.h) for Python:
 * fmu_plant.portable loads this library with ctypes, so that the Python side of a run computes
 * with the very code the FMUs and the compiled controller compile in. */
#include <stddef.h>

#include "sensor_noise.h"

#define PM_ARRAY(name, f)                                                        \
    void name(const double *x, double *out, size_t n) {                         \
        size_t i;                                                                \
        for (i = 0; i < n; i++) out[i] = f(x[i]);                                \
    }

double pm_exp_1(double x) { return pm_exp(x); }
double pm_log_1(double x) { return pm_log(x); }
double pm_tanh_1(double x) { return pm_tanh(x); }
double pm_cbrt_1(double x) { return pm_cbrt(x); }
double pm_sin_1(double x) { return pm_sin(x); }
double pm_cos_1(double x) { return pm_cos(x); }
double pm_pow_1(double x, double y) { return pm_pow(x, y); }
double pm_ipow_1(double x, int n) { return pm_ipow(x, n); }
PM_ARRAY(pm_exp_n, pm_exp)
PM_ARRAY(pm_log_n, pm_log)
PM_ARRAY(pm_tanh_n, pm_tanh)
PM_ARRAY(pm_cbrt_n, pm_cbrt)
PM_ARRAY(pm_sin_n, pm_sin)
PM_ARRAY(pm_cos_n, pm_cos)

void pm_pow_n(const double *x, const double *y, double *out, size_t n) {
    size_t i;
    for (i = 0; i < n; i++) out[i] = pm_pow(x[i], y[i]);
}

size_t noise_stream_size(void) { return sizeof(noise_stream); }
void noise_stream_seed(noise_stream *g, unsigned long long seed) { noise_seed(g, (uint64_t)seed); }

/* n samples' noise into out[3 n], sample by sample (y, p_P, p_N) */
void noise_stream_fill(noise_stream *g, double y_std, double p_std, double *out, size_t n) {
    size_t i;
    for (i = 0; i < n; i++) noise_sample(g, y_std, p_std, out + 3 * i);
}
