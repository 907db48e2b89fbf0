/* The model of SlidingModeController.fmu (controller.fmus): the compiled twin sliding_mode.c (the
 * law, bit-identical to the Python controller) on the smc_state of smc_state.h (generated from the
 * table controller.layout.SMC_STATE), with its constants computed from the FMU's parameters by
 * smc_derive of smc_constants.h, C generated from the Python derivation (controller.constants):
 * the same operations in the same order, so the Python bits for whatever values an importing
 * tool set. This file only copies; it draws the sensor noise and checks a restored state.
 * Included by fmi2_sampled_wrapper.c.
 *
 * The sensor noise is sensor_noise.h's generator (the one the native run draws from, through
 * fmu_plant.portable): the noise of a sample is drawn before the sample is evaluated, so
 * recomputing the outputs for new inputs at the same sample uses the same noise. */
#include <stdint.h>

#include "sensor_noise.h"
#include "sliding_mode.c"
#include "smc_constants.h"

/* |a normal sample of the polar method| < sqrt(-2 ln r) with r >= 2^-104 (uniforms are multiples
 * of 2^-53): 12.01; a restored sample beyond this bound was not drawn. */
#define NOISE_BOUND 12.1

typedef struct {
    smc_state c;
    noise_stream rng;
    double noise[3]; /* this sample's noise of y, p_P, p_N */
    double y_noise, p_noise;
} ModelData;

static void draw_noise(ModelData *d) {
    if (d->c.corrupts) noise_sample(&d->rng, d->y_noise, d->p_noise, d->noise);
}

static int model_start(ModelData *d, const double *p) {
    memset(d, 0, sizeof(*d));
    if (smc_derive(&d->c, p)) return 1;
    d->y_noise = p[P_y_noise];
    d->p_noise = p[P_p_noise];
    noise_seed(&d->rng, (uint64_t)p[P_seed]);
    draw_noise(d);
    return 0;
}

/* What is wrong with a restored ModelData for the parameters p (already in their ranges), or NULL:
 * before initialisation it is all zeros; after, its constants are those p gives, bit for bit, its
 * state within its ranges (smc_state_problem), the generator not in the all-zero state it cannot
 * leave, its samples within NOISE_BOUND standard deviations. */
static const char *model_restored_problem(const ModelData *d, const double *p, int initialised) {
    static const ModelData zero;
    ModelData derived;
    const char *field;
    int i;
    if (!initialised) return memcmp(d, &zero, sizeof(*d)) ? "model state before initialisation (not zeros)" : NULL;
    if (model_start(&derived, p)) return "set of parameters";
    if ((field = smc_state_problem(&d->c, &derived.c)) != NULL) return field;
    if (memcmp(&d->y_noise, &derived.y_noise, sizeof(double)) || memcmp(&d->p_noise, &derived.p_noise, sizeof(double)))
        return "noise standard deviation";
    if (!(d->rng.s[0] | d->rng.s[1] | d->rng.s[2] | d->rng.s[3])) return "noise generator state (all zero)";
    if ((d->rng.has_spare != 0 && d->rng.has_spare != 1) || !(fabs(d->rng.spare) <= NOISE_BOUND))
        return "noise generator's spare sample";
    for (i = 0; i < 3; i++)
        if (!(fabs(d->noise[i]) <= NOISE_BOUND * (i == 0 ? d->y_noise : d->p_noise))) return "noise sample";
    return NULL;
}

static int model_evaluate(ModelData *d, double t, const double *u, const double *p, double *y) {
    double measured[5], reference[4], out[6];
    smc_state *c = &d->c;
    int status;
    (void)p;
    measured[0] = u[U_y];
    measured[1] = u[U_v];
    measured[2] = u[U_a];
    measured[3] = u[U_p_P];
    measured[4] = u[U_p_N];
    reference[0] = u[U_y_ref];
    reference[1] = u[U_dy_ref];
    reference[2] = u[U_ddy_ref];
    reference[3] = u[U_dddy_ref];
    /* this sample's noise, where sliding_mode.c reads it (the struct may have been copied) */
    c->noise_y = &d->noise[0];
    c->noise_pP = &d->noise[1];
    c->noise_pN = &d->noise[2];
    c->i_noise = 0;
    c->n_noise = 1;
    status = smc_step(c, t, measured, reference, out);
    /* the scratch fields (controller.layout) cleared: a saved state holds no pointer */
    c->noise_y = c->noise_pP = c->noise_pN = NULL;
    c->i_noise = c->n_noise = 0;
    if (status) return 1;
    if (smc_state_out_of_range(c)) return 2; /* not finite, or |u_held| > u_max (controller.layout) */
    y[Y_u] = out[0];
    y[Y_sigma] = out[1];
    y[Y_sigma_dot] = out[2];
    y[Y_alpha] = out[3];
    y[Y_v_hat] = out[4];
    y[Y_a_hat] = out[5];
    draw_noise(d);
    return 0;
}
