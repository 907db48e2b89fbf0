/* The paper's sliding-mode controller, one sample per call: the compiled twin of
 * controller.sliding.SlidingModeController.step (with controller.sensing and controller.laws).
 *
 * Every operation is the Python one, in the same order, on IEEE doubles (built with
 * -ffp-contract=off and without -ffast-math, so no operation is fused or reordered), and the
 * functions are the portable cbrt and pow of portable_math.h, which the Python controller calls
 * too (fmu_plant.portable), beside sqrt and floor (exact everywhere): the twin's outputs are the
 * same bits on every platform and bit-identical to the Python controller's
 * (tests/controller/test_controller_native.py checks it for every law and sensing chain).
 * Every constant (gains, bands, the nominal model's coefficients, the differentiator's
 * coefficients, the noise samples) is computed in Python (controller.constants) and copied into
 * smc_state, so no number is written twice; SlidingModeController.fmu computes them from its
 * parameters with C generated from the same Python. Equation numbers are the paper's; see the
 * Python docstrings for the law.
 *
 * sign(0) = 0 and |0|^0*sign(0) = 0 (docs/model.md §4); a NaN stays NaN (x*0.0), so a broken measurement
 * reaches the bench, which refuses it.
 */
#include <math.h>
#include <stddef.h>

#include "portable_math.h"

/* smc_state, MAX_LEVELS and the codes of the policy, the sensing mode and the differentiator's
 * powers: generated from the table controller.layout.SMC_STATE (and controller.constants' codes),
 * whose ctypes mirror controller.compiled.State is made from the same table */
#include "smc_state.h"

static double sign(double x) {
    if (x > 0.0) return 1.0;
    if (x < 0.0) return -1.0;
    return x * 0.0;
}

static double signed_power(double x, double p) {
    if (x > 0.0) return pm_pow(x, p);
    if (x < 0.0) return -pm_pow(-x, p);
    return x * 0.0;
}

/* eq. (8), with alpha = 0 (twisting) and alpha = 1 (linear) on their own exact branches */
static double homogeneous_omega(double sigma, double sigma_dot, double alpha, double k1, double k2) {
    if (alpha == 0.0) return -k1 * sign(sigma) - k2 * sign(sigma_dot);
    if (alpha == 1.0) return -k1 * sigma - k2 * sigma_dot;
    return -k1 * signed_power(sigma, alpha / (2.0 - alpha)) - k2 * signed_power(sigma_dot, alpha);
}

/* alpha_k of the exponent policy; advances the continuous one (eq. 15, a limited integrator) */
static double exponent(smc_state *c, double sigma, double sigma_dot) {
    double alpha, beta, next;
    switch (c->policy) {
    case TWISTING:
        return 0.0;
    case LINEAR:
        return 1.0;
    case SWITCHING: /* eq. (9) */
        return (fabs(sigma) < c->eps_s && fabs(sigma_dot) < c->eps_sd) ? 1.0 : 0.0;
    default: /* CONTINUOUS, eq. (15) */
        alpha = c->alpha;
        beta = c->k_alpha * (-1.0 + sign(c->eps_s - fabs(sigma)) + sign(c->eps_sd - fabs(sigma_dot)));
        next = alpha + c->Ts_alpha * beta;
        c->alpha = next < 0.0 ? 0.0 : (next > 1.0 ? 1.0 : next);
        return alpha;
    }
}

/* q*floor(x/q + 1/2); a non-finite x passes unchanged */
static double quantise(double x, double q) {
    double r;
    if (!isfinite(x)) return x;
    r = x / q + 0.5;
    if (!isfinite(r)) return q * r;
    return q * floor(r);
}

/* Levant's (filtering) differentiator in its recursive form, explicit Euler with the
 * Livne-Levant Taylor terms on the z levels: returns the estimates (z_1, z_2) of (y', y'') at
 * this sample and advances the state (controller.sensing.LevantDifferentiator). */
static void differentiate(smc_state *c, double y, double *v_hat, double *a_hat) {
    double s[MAX_LEVELS], v[MAX_LEVELS], e, mu, cj, d, x;
    int j, m, n = c->n_levels - 1, n_f = c->n_filter;
    if (!c->started) {
        c->s[n_f] = y;
        c->started = 1;
    }
    for (j = 0; j < MAX_LEVELS; j++) s[j] = c->s[j];
    e = n_f ? s[0] : s[0] - y;
    for (j = 0; j < n; j++) {
        cj = c->coefficient[j];
        switch (c->power[j]) {
        case POWER_CBRT2:
            mu = e > 0.0 ? cj * pm_cbrt(e * e) : -cj * pm_cbrt(e * e);
            break;
        case POWER_SQRT:
            mu = e > 0.0 ? cj * sqrt(e) : -cj * sqrt(-e);
            break;
        default:
            mu = e > 0.0 ? cj * pm_pow(e, c->exponent[j]) : -cj * pm_pow(-e, c->exponent[j]);
        }
        v[j] = s[j + 1] - mu;
        e = s[j + 1] - v[j];
    }
    cj = c->coefficient[n];
    d = e > 0.0 ? -cj : (e < 0.0 ? cj : 0.0);
    for (j = 0; j < n; j++) {
        if (j < n_f - 1) /* a filtering level */
            x = s[j] + c->Ts * v[j];
        else if (j == n_f - 1) /* the last filtering level, where y enters */
            x = s[j] + c->Ts * (v[j] - y);
        else {
            x = s[j] + c->Ts * v[j];
            for (m = 2; m <= n - j; m++) x = x + c->taylor[m] * s[j + m];
        }
        c->s[j] = x;
    }
    c->s[n] = s[n] + c->Ts * d;
    *v_hat = s[n_f + 1];
    *a_hat = s[n_f + 2];
}

/* The state-variable filter Y(s)/(s/w_f + 1)^3 (controller.sensing.StateVariableFilter):
 * replaces y by x1 and returns (x2, x3), the filtered y, y', y'', then advances the state. */
static void filter_linear(smc_state *c, double *y, double *v_hat, double *a_hat) {
    double x1, x2, x3;
    if (!c->started) {
        c->s[0] = *y;
        c->s[1] = 0.0;
        c->s[2] = 0.0;
        c->started = 1;
    }
    x1 = c->s[0];
    x2 = c->s[1];
    x3 = c->s[2];
    c->s[0] = x1 + c->Ts * x2 + c->half_Ts2 * x3;
    c->s[1] = x2 + c->Ts * x3;
    c->s[2] = x3 + c->Ts * (c->svf[0] * (*y - x1) - c->svf[1] * x2 - c->svf[2] * x3);
    *y = x1;
    *v_hat = x2;
    *a_hat = x3;
}

static double horner(const double *k, double x) {
    return ((((k[5] * x + k[4]) * x + k[3]) * x + k[2]) * x + k[1]) * x + k[0];
}

/* One sample: measured = the bench's true (y, v, a, p_P, p_N), reference = (y_ref, dy_ref,
 * ddy_ref, dddy_ref); out = (u, sigma, sigma_dot, alpha, v_hat, a_hat). Returns 0, or 1 when
 * the sensor noise of this sample was not drawn (see NativeSlidingMode.begin_chunk). */
int smc_step(void *state, double t, const double *measured, const double *reference, double *out) {
    smc_state *c = (smc_state *)state;
    double y = measured[0], v_hat = measured[1], a_hat = measured[2];
    double p_P = measured[3], p_N = measured[4];
    double y_ref = reference[0], dy_ref = reference[1], ddy_ref = reference[2], dddy_ref = reference[3];
    double ev, sigma, sigma_dot, alpha, omega, xP, xN, V_P, V_N, Psi_nom, nu, Phi_nom, u, held;
    size_t i;
    (void)t;

    if (c->corrupts) { /* sensor noise, then quantisation */
        if (c->i_noise >= c->n_noise) return 1; /* no noise drawn for this sample */
        i = c->i_noise++;
        y = y + c->noise_y[i];
        p_P = p_P + c->noise_pP[i];
        p_N = p_N + c->noise_pN[i];
        if (c->y_quant != 0.0) y = quantise(y, c->y_quant);
        if (c->p_quant != 0.0) {
            p_P = quantise(p_P, c->p_quant);
            p_N = quantise(p_N, c->p_quant);
        }
    }
    if (c->mode == DIFFERENTIATOR)
        differentiate(c, y, &v_hat, &a_hat);
    else if (c->mode == LINEAR_FILTER)
        filter_linear(c, &y, &v_hat, &a_hat);

    ev = v_hat - dy_ref; /* eq. (2) and its derivative */
    sigma = ev + c->lam * (y - y_ref);
    sigma_dot = a_hat - ddy_ref + c->lam * ev;
    alpha = exponent(c, sigma, sigma_dot);
    omega = homogeneous_omega(sigma, sigma_dot, alpha, c->k1, c->k2);

    xP = p_P * 1e-5; /* nominal model, pressures in bar */
    xN = p_N * 1e-5;
    V_P = c->V0 + c->S * y;
    V_N = c->V0 - c->S * y;
    out[1] = sigma;
    out[2] = sigma_dot;
    out[3] = alpha;
    out[4] = v_hat;
    out[5] = a_hat;
    if (V_P == 0.0 || V_N == 0.0) { /* a position beyond a chamber's end: the model has no value */
        u = NAN;
    } else {
        Psi_nom = horner(c->phi, xP) / V_P - horner(c->phi, xN) / V_N -
                  c->c_v * v_hat * (p_P / V_P + p_N / V_N) + c->c_f * (c->S * (p_P - p_N) - c->b_v * v_hat) -
                  dddy_ref - c->lam * ddy_ref;
        nu = omega - Psi_nom; /* eq. (5) */
        if (nu > 0.0 || nu < 0.0) {
            if (nu > 0.0)
                Phi_nom = horner(c->plus, xP) / V_P + horner(c->minus, xN) / V_N;
            else
                Phi_nom = horner(c->minus, xP) / V_P + horner(c->plus, xN) / V_N;
            if (Phi_nom == 0.0) { /* only for non-finite measurements (volumes of infinite size) */
                u = NAN;
            } else {
                u = nu / Phi_nom;
                if (u > c->u_max)
                    u = c->u_max;
                else if (u < -c->u_max)
                    u = -c->u_max;
            }
        } else {
            u = nu * 0.0; /* nu = 0 gives u = 0; a NaN stays NaN */
        }
    }
    if (c->delay) { /* the command computed now is applied at the next sample */
        held = c->u_held;
        c->u_held = u;
        u = held;
    }
    out[0] = u;
    return 0;
}

/* The same law for n samples in a row, for tests and the benchmark: measured is n x 5,
 * reference n x 4, out n x 6, row-major. */
int smc_steps(void *state, size_t n, const double *measured, const double *reference, double *out) {
    size_t k;
    int status;
    for (k = 0; k < n; k++)
        if ((status = smc_step(state, 0.0, measured + 5 * k, reference + 4 * k, out + 6 * k)) != 0) return status;
    return 0;
}
