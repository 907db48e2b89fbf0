/* The model of PaperReference.fmu (fmu_plant.sampled): the paper's position reference with its
 * exact derivatives and the load reference, at time t, with the operations of
 * cosim.execution.reference.SineSegment.derivatives in the same order (so the same bits as the
 * master's references at the same t: both call portable_math.h). Included by fmi2_sampled_wrapper.c. */
#include "portable_math.h"

typedef struct {
    int unused; /* the references have no state */
} ModelData;

static int model_start(ModelData *d, const double *p) {
    (void)d;
    (void)p;
    return 0;
}

/* What is wrong with a restored ModelData, or NULL: it is never written, so all zeros. */
static const char *model_restored_problem(const ModelData *d, const double *p, int initialised) {
    (void)p;
    (void)initialised;
    return d->unused ? "model state (not zeros)" : NULL;
}

/* d^n/dt^n of offset + A sin(w t + phase) = A w^n sin(w t + phase + n pi/2) (+ offset for n = 0) */
static double sine_derivative(double A, double f, double phase, double offset, double t, int n) {
    double w = 2.0 * PI * f;
    double arg = w * t + phase;
    double value = A * pm_ipow(w, n) * pm_sin(arg + (double)n * PI / 2.0);
    return n == 0 ? value + offset : value;
}

static int model_evaluate(ModelData *d, double t, const double *u, const double *p, double *y) {
    int i, n;
    (void)d;
    (void)u;
    for (n = 0; n < 4; n++) y[Y_y_ref + n] = 0.0;
    for (i = 0; i < N_SEGMENTS; i++) { /* the last segment containing t wins, as in PiecewiseSine */
        const double *s = SEGMENTS[i];
        if (t >= s[0] && t < s[1])
            for (n = 0; n < 4; n++) y[Y_y_ref + n] = sine_derivative(s[2], s[3], s[4], s[5], t, n);
    }
    y[Y_F_ref] = t >= 0.0 ? sine_derivative(p[P_F_amplitude], p[P_F_frequency], p[P_F_phase], p[P_F_offset], t, 0)
                          : 0.0;
    return 0;
}
