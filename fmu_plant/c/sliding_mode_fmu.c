/* The model of SlidingModeController.fmu (fmu_plant.sampled): the compiled twin sliding_mode.c
 * (the law, bit-identical to the Python controller) with its constants computed from the FMU's
 * parameters by the operations of controller.sliding and controller.nominal, in the same order,
 * and the sensor noise drawn here. Included by fmi2_sampled_wrapper.c.
 *
 * The sensor noise is sensor_noise.h's generator (the one the native run draws from, through
 * fmu_plant.portable): the noise of a sample is drawn before the sample is evaluated, so
 * recomputing the outputs for new inputs at the same sample uses the same noise. */
#include <stdint.h>

#include "sensor_noise.h"
#include "sliding_mode.c"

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
    smc_state *c = &d->c;
    double M = p[P_nominal_M], S = p[P_nominal_S], T = p[P_nominal_T], b_v = p[P_nominal_b_v], lam = p[P_lam];
    double g, temp, phi_c, psi_c, Ts = p[P_Ts], L = p[P_L];
    int i;
    memset(d, 0, sizeof(*d));
    c->policy = (int)p[P_type];
    c->k1 = p[P_k1];
    c->k2 = p[P_k2];
    c->lam = lam;
    c->u_max = p[P_u_max];
    if (c->policy == SWITCHING || c->policy == CONTINUOUS) { /* the laws with bands */
        c->eps_s = p[P_eps_s];
        c->eps_sd = p[P_eps_sd];
    }
    if (c->policy == CONTINUOUS) {
        c->k_alpha = p[P_k_alpha];
        c->Ts_alpha = Ts;
    }
    /* controller.nominal.BenchModel: flow_gain and float_coefficients() */
    g = S * p[P_nominal_k] * p[P_nominal_r] * T / M;
    temp = sqrt(FIT_T0 / T);
    phi_c = p[P_nominal_phi_scale] * p[P_nominal_C_leak] * temp * g;
    psi_c = p[P_nominal_psi_scale] * p[P_nominal_C_max] / p[P_nominal_u_max] * temp * g;
    for (i = 0; i < 6; i++) {
        c->phi[i] = phi_c * (Q_IN[i] - Q_OUT[i]);
        c->plus[i] = psi_c * Q_IN[i];
        c->minus[i] = psi_c * Q_OUT[i];
    }
    /* controller.sliding.SlidingModeController._hoist */
    c->V0 = p[P_nominal_V0];
    c->S = S;
    c->c_v = S * S * p[P_nominal_k] / M;
    c->c_f = (M * lam - b_v) / (M * M);
    c->b_v = b_v;
    c->mode = (int)p[P_sensing];
    if (c->mode == DIFFERENTIATOR) { /* controller.sensing.LevantDifferentiator */
        int order = (int)p[P_order], n = order + (int)p[P_filter], j, m;
        double factorial = 1.0;
        c->n_levels = n + 1;
        c->n_filter = (int)p[P_filter];
        for (j = 0; j <= n; j++) {
            int r = n + 1 - j, e = n - j;
            c->coefficient[j] = LEVANT_LAMBDAS[e] * (r == 1 ? L : r == 2 ? sqrt(L) : pm_pow(L, 1.0 / r));
            c->exponent[j] = (double)e / (double)r;
            c->power[j] = e == 0 ? POWER_SIGN : (e == 1 && r == 2) ? POWER_SQRT : (e == 2 && r == 3) ? POWER_CBRT2 : POWER_POW;
        }
        for (m = 0; m <= order; m++) {
            if (m > 0) factorial *= m;
            c->taylor[m] = p[P_taylor] != 0.0 && m >= 2 ? pm_ipow(Ts, m) / factorial : 0.0;
        }
        c->Ts = Ts;
    } else if (c->mode == LINEAR_FILTER) { /* controller.sensing.StateVariableFilter */
        double w_f = p[P_w_f];
        c->svf[0] = pm_ipow(w_f, 3);
        c->svf[1] = 3.0 * pm_ipow(w_f, 2);
        c->svf[2] = 3.0 * w_f;
        c->Ts = Ts;
        c->half_Ts2 = 0.5 * Ts * Ts;
    }
    c->delay = (int)p[P_delay_samples];
    d->y_noise = p[P_y_noise];
    d->p_noise = p[P_p_noise];
    c->y_quant = p[P_y_quant];
    c->p_quant = p[P_p_quant];
    c->corrupts = d->y_noise > 0.0 || c->y_quant > 0.0 || d->p_noise > 0.0 || c->p_quant > 0.0;
    if (!(M > 0.0 && T > 0.0 && Ts > 0.0 && L > 0.0 && p[P_w_f] > 0.0 && c->u_max > 0.0 && lam > 0.0) || d->y_noise < 0.0 ||
        d->p_noise < 0.0 || c->y_quant < 0.0 || c->p_quant < 0.0)
        return 1;
    noise_seed(&d->rng, (uint64_t)p[P_seed]);
    draw_noise(d);
    return 0;
}

static int model_evaluate(ModelData *d, double t, const double *u, const double *p, double *y) {
    double measured[5], reference[4], out[6];
    smc_state *c = &d->c;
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
    if (smc_step(c, t, measured, reference, out)) return 1;
    y[Y_u] = out[0];
    y[Y_sigma] = out[1];
    y[Y_sigma_dot] = out[2];
    y[Y_alpha] = out[3];
    y[Y_v_hat] = out[4];
    y[Y_a_hat] = out[5];
    draw_noise(d);
    return 0;
}
