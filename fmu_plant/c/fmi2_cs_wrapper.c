/* Generic FMI 2.0 wrapper around CasADi-generated model functions: Co-Simulation, and Model Exchange
 * for a model whose "model_config.h" defines MODEL_EXCHANGE (one binary, both interfaces).
 *
 * Hand-written and shared by every FMU of fmu_plant. Everything model-specific comes from the
 * generated "model_config.h": sizes N_X, N_U, N_P, N_Y, the value-reference tables, the start
 * values and the table MODEL_FUNCTION_ROWS of the CasADi functions
 *
 *   FN_RK4_SUBSTEP(x, u, p, dt) -> x_next     one classical RK4 step, inputs held
 *   FN_OUTPUTS(x, u, p)         -> y          outputs, then calculated locals
 *   FN_INITIAL(p, u)            -> x0         state at the end of initialisation
 *   FN_H_LIM(p)                 -> h_lim      internal step limit
 *   FN_LIMITS(x, p)             -> l          the LIMITS rows' values, lower and upper bounds
 *   FN_RHS(x, u, p)             -> dx         the state derivative (Model Exchange)
 *   FN_DIRECTIONAL(x, u, p, sx, su) -> (d_dx, d_y)  forward AD along the seed (directional derivatives)
 *
 * called through CasADi's core API fname(arg, res, iw, w, mem) with per-instance work arrays.
 * The table has N_VARIANTS rows: a model with selectors (N_SELECTORS Integer parameters,
 * p[SELECTOR_INDEX[k]]) has one row per combination of their values, each with the functions
 * specialised for those values, and the instance points at the row of its current values; a model
 * without selectors has a single row.
 *
 * fmi2DoStep splits the communication step h into n = ceil(h/h_lim) equal RK4 substeps; h_lim
 * depends on fixed parameters only and is evaluated once, at the end of initialisation (and when
 * an FMU state is restored). There is no global mutable state: each instance owns its values and
 * work arrays.
 *
 * Values are checked where they enter: every Real parameter and input against its min/max of
 * modelDescription.xml when it is set, a restored FMU state value by value, and the state against
 * the model's LIMITS at the end of initialisation (which refuses a start state outside the
 * validity, e.g. |y_start| >= V0/S) and after every step: leaving a validity limit is fmi2Error,
 * leaving the operating domain one warning per variable and side (docs/model.md §2.2). Every entry point checks the instance's magic number,
 * so that a call with a freed instance (still mapped) returns fmi2Error instead of using it.
 *
 * What does not depend on the model (logging, the state machine, the values other than Real ones,
 * the FMU state's copy and serialization, the status) is fmi2_wrapper_core.h, shared with
 * fmi2_sampled_wrapper.c; this file defines the core's hooks and what calls the CasADi functions.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

/* Where a variable's value lives: u, p, the outputs y, the constants, the state x, the derivative dx. */
typedef enum { KIND_INPUT, KIND_PARAMETER, KIND_CALCULATED, KIND_CONSTANT, KIND_STATE, KIND_DERIVATIVE } VariableKind;

typedef struct {
    VariableKind kind;
    int index;
    const char *name;
    const char *unit;
    double min, max; /* allowed values of a parameter or input: min <= value <= max ... */
    int open_min;    /* ... or min < value */
} VariableInfo;

typedef enum { LIMIT_VALIDITY, LIMIT_DOMAIN } LimitKind;

/* One row of limits(x, p): lower <= value <= upper (lower < value < upper if strict). */
typedef struct {
    const char *name;
    const char *unit;
    LimitKind kind;
    int strict;
} LimitInfo;

#include "model_config.h"

/* A CasADi-generated function: the evaluation and the query of its work-array sizes. */
typedef int (*CasadiEval)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
typedef int (*CasadiWork)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);
typedef struct {
    CasadiEval eval;
    CasadiWork work;
} CasadiFunction;
#define CASADI_FUNCTION(f) {f, f##_work}

/* The columns of MODEL_FUNCTION_ROWS. */
enum { FN_RK4_SUBSTEP, FN_OUTPUTS, FN_INITIAL, FN_H_LIM, FN_LIMITS, FN_RHS, FN_DIRECTIONAL, N_FUNCTIONS };
static const CasadiFunction MODEL_FUNCTIONS[N_VARIANTS][N_FUNCTIONS] = {MODEL_FUNCTION_ROWS};

#define SNAPSHOT_MAGIC "FMUPLNT"
#define SNAPSHOT_VERSION 2u
/* Tolerance on h/h_lim before rounding up, so that h = 4*h_lim is 4 substeps, not 5. */
#define SUBSTEP_ROUNDING 1e-12
#define MAX_SUBSTEPS 100000000.0

/* The part of an instance that an FMU state saves and restores, and serialization writes. */
typedef struct {
    char magic[8];
    uint32_t version;
    uint32_t size;
    char guid[48];
    int32_t n_x, n_u, n_p;
    int32_t model_state;
    double start_time;
    double time;
    double x[N_X];
    double u[N_U];
    double p[N_P];
} Snapshot;

typedef struct {
    uint32_t magic;           /* INSTANCE_MAGIC while the instance lives */
    fmi2Type type;            /* Co-Simulation or Model Exchange */
    char *instance_name;
    fmi2CallbackFunctions callbacks;
    fmi2Boolean logging_on;
    Snapshot s;               /* time, model state, state vector, inputs, parameters */
    /* Derived from the parameters when they are set, reset or restored, not in every step: */
    const CasadiFunction *fn; /* the row of MODEL_FUNCTIONS of the selector's value */
    double h_lim;             /* the internal step limit (at the end of initialisation) */
    double x_next[N_X];
    double y[N_Y];
    int y_valid;              /* y holds outputs(x, u, p) of the current values */
    /* warned[i][side]: the domain limit i was left below (side 0) or above (1), warned once */
    unsigned char warned[N_LIMITS > 0 ? N_LIMITS : 1][2];
    const casadi_real **arg;  /* CasADi work arrays, sized by the largest fname_work() */
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
} Instance;

#include "fmi2_wrapper_core.h"

/* ------------------------------------------------------------------------------------------ */
/* Calling the CasADi functions                                                                 */
/* ------------------------------------------------------------------------------------------ */

/* The variant of the parameters p: the row of MODEL_FUNCTIONS for the selectors' values. The
 * values are always in range: fmi2SetInteger refuses others and snapshot_ok checks restored states. */
static const CasadiFunction *functions_for(const double *p) {
    int row = 0;
#ifdef N_SELECTORS
    int k;
    for (k = 0; k < N_SELECTORS; k++) row = row * SELECTOR_COUNT[k] + ((int)p[SELECTOR_INDEX[k]] - SELECTOR_MIN[k]);
#else
    (void)p;
#endif
    return MODEL_FUNCTIONS[row];
}

/* Call function f of the instance's variant with the arguments and results already in m->arg, m->res. */
static int call(Instance *m, int f) { return m->fn[f].eval(m->arg, m->res, m->iw, m->w, 0); }

static int call_rk4(Instance *m, const double *x, double dt, double *x_next) {
    m->arg[0] = x; m->arg[1] = m->s.u; m->arg[2] = m->s.p; m->arg[3] = &dt;
    m->res[0] = x_next;
    return call(m, FN_RK4_SUBSTEP);
}

static int call_initial(Instance *m, double *x0) {
    m->arg[0] = m->s.p; m->arg[1] = m->s.u;
    m->res[0] = x0;
    return call(m, FN_INITIAL);
}

static int call_outputs(Instance *m, const double *x, double *y) {
    m->arg[0] = x; m->arg[1] = m->s.u; m->arg[2] = m->s.p;
    m->res[0] = y;
    return call(m, FN_OUTPUTS);
}

static double step_limit(Instance *m) {
    double h = NAN;
    m->arg[0] = m->s.p;
    m->res[0] = &h;
    if (call(m, FN_H_LIM)) return NAN;
    return h;
}

/* Check the state x at time t against the model's LIMITS (docs/model.md §2.2): log every validity
 * limit left (fmi2Error) and the first exit of each side of a domain limit (fmi2Warning). The
 * message prefixes "model validity left:" and "operating domain left:" are what a master parses. */
static fmi2Status check_limits(Instance *m, const double *x, double t) {
#ifdef NO_LIMITS
    (void)m; (void)x; (void)t;
    return fmi2OK;
#else
    double l[3 * N_LIMITS];
    fmi2Status status = fmi2OK;
    int i, pass;
    m->arg[0] = x; m->arg[1] = m->s.p;
    m->res[0] = l;
    if (call(m, FN_LIMITS)) {
        LOG_ERROR(m, "The model's limits could not be evaluated at t = %.9g s.", t);
        return fmi2Error;
    }
    /* the domain first, so that a validity error is the last message (the one a master shows) */
    for (pass = 0; pass < 2; pass++) {
        for (i = 0; i < N_LIMITS; i++) {
            const LimitInfo *lim = &LIMITS[i];
            double value = l[i], lower = l[N_LIMITS + i], upper = l[2 * N_LIMITS + i];
            int below = lim->strict ? !(value > lower) : !(value >= lower);
            int above = lim->strict ? !(value < upper) : !(value <= upper);
            const char *relation = below ? (lim->strict ? "<=" : "<") : (lim->strict ? ">=" : ">");
            double bound = below ? lower : upper;
            if ((!below && !above) || (lim->kind == LIMIT_DOMAIN) != (pass == 0)) continue;
            if (lim->kind == LIMIT_VALIDITY) {
                LOG_ERROR(m, "model validity left: %s = %.6g %s %s %.6g at t = %.9g s (docs/model.md §2.2)",
                          lim->name, value, lim->unit, relation, bound, t);
                status = fmi2Error;
            } else if (!m->warned[i][above]) {
                m->warned[i][above] = 1;
                LOG_WARNING(m, "operating domain left: %s = %.6g %s %s %.6g at t = %.9g s (docs/model.md §2.2)",
                            lim->name, value, lim->unit, relation, bound, t);
                status = fmi2Warning;
            }
        }
    }
    return status;
#endif
}

/* Write into why (size n) why value is not allowed for the parameter or input v; 0 if it is. */
static int out_of_range(const VariableInfo *v, double value, char *why, size_t n) {
    if (!isfinite(value)) {
        snprintf(why, n, "non-finite");
        return 1;
    }
    if (value < v->min || (v->open_min && value == v->min)) {
        snprintf(why, n, "outside its range: must be %s %.9g %s", v->open_min ? ">" : ">=", v->min, v->unit);
        return 1;
    }
    if (value > v->max) {
        snprintf(why, n, "outside its range: must be <= %.9g %s", v->max, v->unit);
        return 1;
    }
    return 0;
}

/* Check every parameter and input of p and u against its range; log the first refused. */
static int values_in_range(Instance *m, const char *function, const double *p, const double *u) {
    char why[160];
    int k;
    for (k = 0; k < N_REAL; k++) {
        const VariableInfo *v = &REAL_VARIABLES[k];
        double value;
        if (v->kind == KIND_INPUT) value = u[v->index];
        else if (v->kind == KIND_PARAMETER) value = p[v->index];
        else continue;
        if (out_of_range(v, value, why, sizeof(why))) {
            LOG_ERROR(m, "%s: %s = %.9g %s is %s (docs/model.md §2.2).", function, v->name, value, v->unit, why);
            return 0;
        }
    }
    return 1;
}

static int all_finite(const double *v, int n) {
    int i;
    for (i = 0; i < n; i++) if (!isfinite(v[i])) return 0;
    return 1;
}

static int first_non_finite(const double *v, int n) {
    int i;
    for (i = 0; i < n; i++) if (!isfinite(v[i])) return i;
    return 0;
}

/* The state of the current values: before initialisation is complete, the one that
 * fmi2ExitInitializationMode would compute (written into x0); NULL if it cannot be evaluated. */
static const double *current_state(Instance *m, double *x0) {
    if (!(m->s.model_state & (STATE_INSTANTIATED | STATE_INITIALIZATION))) return m->s.x;
    if (call_initial(m, x0)) {
        LOG_ERROR(m, "The initial state could not be evaluated.");
        return NULL;
    }
    return x0;
}

/* The state derivative dx of the current values; logs and fails if it is not finite. */
static fmi2Status derivatives(Instance *m, double *dx) {
    double x0[N_X];
    const double *x = current_state(m, x0);
    if (!x) return fmi2Error;
    m->arg[0] = x; m->arg[1] = m->s.u; m->arg[2] = m->s.p;
    m->res[0] = dx;
    if (call(m, FN_RHS) || !all_finite(dx, N_X)) {
        LOG_ERROR(m, "The derivative of the state %s is not finite at t = %.16g.", STATE_NAMES[first_non_finite(dx, N_X)],
                  m->s.time);
        return fmi2Error;
    }
    return fmi2OK;
}

/* The calculated variables of the current values (at the state of current_state). */
static fmi2Status update_outputs(Instance *m) {
    double x0[N_X];
    const double *x;
    if (m->y_valid) return fmi2OK;
    if (!(x = current_state(m, x0))) return fmi2Error;
    if (call_outputs(m, x, m->y)) {
        LOG_ERROR(m, "The outputs could not be evaluated.");
        return fmi2Error;
    }
    if (!all_finite(m->y, N_Y)) {
        int i = first_non_finite(m->y, N_Y), k;
        const char *name = "?";
        for (k = 0; k < N_REAL; k++)
            if (REAL_VARIABLES[k].kind == KIND_CALCULATED && REAL_VARIABLES[k].index == i) name = REAL_VARIABLES[k].name;
        LOG_ERROR(m, "The calculated variable %s is not finite (%g) at t = %.16g.", name, m->y[i], m->s.time);
        return fmi2Error;
    }
    m->y_valid = 1;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------ */
/* The hooks of fmi2_wrapper_core.h                                                            */
/* ------------------------------------------------------------------------------------------ */

static void set_defaults(Instance *m) {
    default_snapshot(m);
    m->s.n_x = N_X; m->s.n_u = N_U; m->s.n_p = N_P;
    m->fn = functions_for(m->s.p);
    m->h_lim = NAN;
    m->y_valid = 0;
    memset(m->warned, 0, sizeof(m->warned));
}

/* Work arrays large enough for every function of every variant. */
static int allocate_work(Instance *m) {
    casadi_int n_arg = 0, n_res = 0, n_iw = 0, n_w = 0;
    int i, j;
    for (i = 0; i < N_VARIANTS; i++) {
        for (j = 0; j < N_FUNCTIONS; j++) {
            casadi_int a = 0, r = 0, iw = 0, w = 0;
            MODEL_FUNCTIONS[i][j].work(&a, &r, &iw, &w);
            if (a > n_arg) n_arg = a;
            if (r > n_res) n_res = r;
            if (iw > n_iw) n_iw = iw;
            if (w > n_w) n_w = w;
        }
    }
    m->arg = (const casadi_real **)allocate(&m->callbacks, (size_t)n_arg, sizeof(casadi_real *));
    m->res = (casadi_real **)allocate(&m->callbacks, (size_t)n_res, sizeof(casadi_real *));
    m->iw = (casadi_int *)allocate(&m->callbacks, (size_t)n_iw, sizeof(casadi_int));
    m->w = (casadi_real *)allocate(&m->callbacks, (size_t)n_w, sizeof(casadi_real));
    return m->arg && m->res && m->iw && m->w;
}

static void release_work(Instance *m) {
    release(&m->callbacks, (void *)m->arg);
    release(&m->callbacks, m->res);
    release(&m->callbacks, m->iw);
    release(&m->callbacks, m->w);
}

static void set_start_time(Instance *m, double start_time) {
    m->s.start_time = start_time;
    m->s.time = start_time;
}

/* The outputs are of other values; a selector may have changed. */
static void values_changed(Instance *m) {
    m->y_valid = 0;
    m->fn = functions_for(m->s.p);
}

/* The parameters may be another instance's: derive what depends on them again. */
static void restored(Instance *m) {
    m->fn = functions_for(m->s.p);
    m->h_lim = step_limit(m);
    m->y_valid = 0;
}

/* ------------------------------------------------------------------------------------------ */
/* Initialisation                                                                              */
/* ------------------------------------------------------------------------------------------ */

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    double h_lim;
    fmi2Status status;
    ENTER("fmi2ExitInitializationMode", STATE_INITIALIZATION);
    h_lim = step_limit(m);
    if (!(h_lim > 0.0) || !isfinite(h_lim)) {
        LOG_ERROR(m, "The internal step limit h_lim = %g is not a positive number: check h_max and the parameters.",
                  h_lim);
        return fmi2Error;
    }
    if (call_initial(m, m->s.x) || !all_finite(m->s.x, N_X)) {
        LOG_ERROR(m, "The initial state %s is not finite.", STATE_NAMES[first_non_finite(m->s.x, N_X)]);
        return fmi2Error;
    }
    status = check_limits(m, m->s.x, m->s.time);
    if (status == fmi2Error) return fmi2Error;
    m->h_lim = h_lim;
    m->s.model_state = STATE_STEP_COMPLETE;
    m->y_valid = 0;
    LOG_EVENT(m, "Initialised at t = %.16g, h_lim = %g s.", m->s.time, h_lim);
    return status;
}

/* ------------------------------------------------------------------------------------------ */
/* Values                                                                                      */
/* ------------------------------------------------------------------------------------------ */

/* The value of the Real variable v at the current values. */
static fmi2Status model_value(Instance *m, const VariableInfo *v, double *value) {
    switch (v->kind) {
    case KIND_INPUT: *value = m->s.u[v->index]; break;
    case KIND_PARAMETER: *value = m->s.p[v->index]; break;
    case KIND_CALCULATED:
        if (update_outputs(m) != fmi2OK) return fmi2Error;
        *value = m->y[v->index];
        break;
    case KIND_CONSTANT:
#ifndef NO_CONSTANTS
        *value = CONSTANTS[v->index];
#endif
        break;
    case KIND_STATE: {
        double x0[N_X];
        const double *x = current_state(m, x0);
        if (!x) return fmi2Error;
        *value = x[v->index];
        break;
    }
    case KIND_DERIVATIVE: {
        double dx[N_X];
        if (derivatives(m, dx) != fmi2OK) return fmi2Error;
        *value = dx[v->index];
        break;
    }
    }
    return fmi2OK;
}

/* Check that variable v may take value now; log why not. */
static int settable(Instance *m, const char *function, const VariableInfo *v, double value) {
    char why[160];
    if (v->kind != KIND_INPUT && v->kind != KIND_PARAMETER) {
        LOG_ERROR(m, "%s: %s is %s and cannot be set.", function, v->name,
                  v->kind == KIND_CONSTANT ? "a constant of the build" : "calculated");
        return 0;
    }
    if (!settable_now(m, function, v, value)) return 0;
    if (out_of_range(v, value, why, sizeof(why))) {
        LOG_ERROR(m, "%s: %s = %.9g %s is %s (docs/model.md §2.2).", function, v->name, value, v->unit, why);
        return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------------------------------ */
/* FMU state: the checks of a restored one                                                    */
/* ------------------------------------------------------------------------------------------ */

/* Check a snapshot, header and values, before it replaces the instance's values; log what is wrong. */
static int snapshot_ok(Instance *m, const char *function, const Snapshot *s) {
    int i;
#ifdef N_SELECTORS
    int k;
#endif
    if (!snapshot_header_ok(m, function, s)) return 0;
    if (s->n_x != N_X || s->n_u != N_U || s->n_p != N_P) {
        LOG_ERROR(m, "%s: the FMU state is not one of this FMU: %d states, %d inputs, %d parameters, expected %d, %d, %d.",
                  function, (int)s->n_x, (int)s->n_u, (int)s->n_p, N_X, N_U, N_P);
        return 0;
    }
    if (!snapshot_model_state_ok(m, function, s)) return 0;
    /* the time: finite, not before the experiment's start, at the start before the first step */
    if (!isfinite(s->time) || !isfinite(s->start_time) || s->time < s->start_time ||
        ((s->model_state & (STATE_INSTANTIATED | STATE_INITIALIZATION)) && s->time != s->start_time)) {
        LOG_ERROR(m, "%s: the FMU state holds the time %.17g with the start time %.17g in state %s.", function, s->time,
                  s->start_time, state_name(s->model_state));
        return 0;
    }
    for (i = 0; i < N_X; i++) {
        if (!isfinite(s->x[i])) {
            LOG_ERROR(m, "%s: the FMU state holds the non-finite state %s = %g.", function, STATE_NAMES[i], s->x[i]);
            return 0;
        }
    }
    if (!values_in_range(m, function, s->p, s->u)) return 0;
#ifdef N_SELECTORS
    for (k = 0; k < N_SELECTORS; k++) {
        double value = s->p[SELECTOR_INDEX[k]];
        if (!(value >= SELECTOR_MIN[k] && value < SELECTOR_MIN[k] + SELECTOR_COUNT[k]) || value != (double)(int)value) {
            LOG_ERROR(m, "%s: the FMU state holds an invalid selector value %g.", function, value);
            return 0;
        }
    }
#endif
    return 1;
}

/* ------------------------------------------------------------------------------------------ */
/* Co-Simulation                                                                               */
/* ------------------------------------------------------------------------------------------ */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    double h = communicationStepSize, h_lim, dt, ratio;
    long n, k;
    double *x_now, *x_new, *swap;
    double x_work[N_X];
    fmi2Status status;
    ENTER("fmi2DoStep", STATE_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m->type != fmi2CoSimulation) {
        LOG_ERROR(m, "fmi2DoStep belongs to Co-Simulation; this instance is Model Exchange.");
        return fmi2Error;
    }
    if (!step_arguments_ok(m, currentCommunicationPoint, h)) return fmi2Error;
    h_lim = m->h_lim;
    ratio = h / h_lim;
    if (!(h_lim > 0.0) || !isfinite(ratio) || ratio > MAX_SUBSTEPS) {
        LOG_ERROR(m, "fmi2DoStep: cannot split h = %.16g into substeps of h_lim = %g.", h, h_lim);
        return fmi2Error;
    }
    n = (long)ceil(ratio * (1.0 - SUBSTEP_ROUNDING));
    if (n < 1) n = 1;
    dt = h / (double)n;
    x_now = m->s.x;
    x_new = m->x_next;
    for (k = 0; k < n; k++) {
        if (call_rk4(m, x_now, dt, x_new) || !all_finite(x_new, N_X)) {
            LOG_ERROR(m, "model validity left: the state %s became non-finite in substep %ld of %ld from t = %.9g s "
                      "(h = %.9g s); the state before the step is kept (docs/model.md §2.2)",
                      STATE_NAMES[first_non_finite(x_new, N_X)], k + 1, n, m->s.time, h);
            m->s.model_state = STATE_ERROR;
            m->y_valid = 0;
            return fmi2Error;
        }
        /* alternate between the two buffers without touching m->s.x until the step is complete */
        swap = (x_now == m->s.x) ? x_work : x_now;
        x_now = x_new;
        x_new = swap;
    }
    if (x_now != m->s.x) memcpy(m->s.x, x_now, sizeof(m->s.x));
    m->s.time = currentCommunicationPoint + h;
    m->y_valid = 0;
    /* a state outside the validity is kept (its outputs say how far out) but ends the simulation */
    status = check_limits(m, m->s.x, m->s.time);
    if (status == fmi2Error) m->s.model_state = STATE_ERROR;
    return status;
}

/* Forward AD (CasADi's, generated as FN_DIRECTIONAL) of the derivatives and calculated variables
 * along the seed dvKnown of inputs and states, at the current values. */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    double x0[N_X], sx[N_X], su[N_U > 0 ? N_U : 1], d_dx[N_X], d_y[N_Y];
    const double *x;
    size_t i;
    ENTER("fmi2GetDirectionalDerivative", STATE_INITIALIZATION | STATE_STEP_COMPLETE | STATE_TERMINATED | STATE_ERROR);
    if ((nKnown > 0 && (!vKnown_ref || !dvKnown)) || (nUnknown > 0 && (!vUnknown_ref || !dvUnknown))) return fmi2Error;
    memset(sx, 0, sizeof(sx));
    memset(su, 0, sizeof(su));
    for (i = 0; i < nKnown; i++) {
        const VariableInfo *v = vKnown_ref[i] < N_REAL ? &REAL_VARIABLES[vKnown_ref[i]] : NULL;
        if (v && v->kind == KIND_INPUT) su[v->index] += dvKnown[i];
        else if (v && STATE_OF_REAL[vKnown_ref[i]] >= 0) sx[STATE_OF_REAL[vKnown_ref[i]]] += dvKnown[i];
        else {
            LOG_ERROR(m, "fmi2GetDirectionalDerivative: the known %s is neither an input nor a state.",
                      v ? v->name : "(unknown value reference)");
            return fmi2Error;
        }
    }
    if (!(x = current_state(m, x0))) return fmi2Error;
    m->arg[0] = x; m->arg[1] = m->s.u; m->arg[2] = m->s.p; m->arg[3] = sx; m->arg[4] = su;
    m->res[0] = d_dx; m->res[1] = d_y;
    if (call(m, FN_DIRECTIONAL)) {
        LOG_ERROR(m, "fmi2GetDirectionalDerivative: the derivatives could not be evaluated.");
        return fmi2Error;
    }
    for (i = 0; i < nUnknown; i++) {
        const VariableInfo *v = vUnknown_ref[i] < N_REAL ? &REAL_VARIABLES[vUnknown_ref[i]] : NULL;
        if (v && v->kind == KIND_CALCULATED) dvUnknown[i] = d_y[v->index];
        else if (v && v->kind == KIND_DERIVATIVE) dvUnknown[i] = d_dx[v->index];
        else if (v && v->kind == KIND_STATE) dvUnknown[i] = sx[v->index];
        else {
            LOG_ERROR(m, "fmi2GetDirectionalDerivative: the unknown %s is not an output, a derivative or a state.",
                      v ? v->name : "(unknown value reference)");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------ */
/* Model Exchange: the integrator owns the time and the state. Without events, event mode and      */
/* continuous-time mode differ only in name: both are STATE_STEP_COMPLETE here.                   */
/* ------------------------------------------------------------------------------------------ */

#ifdef MODEL_EXCHANGE

#define ENTER_ME(function, states)                                                                  \
    ENTER(function, states);                                                                      \
    if (m->type != fmi2ModelExchange) {                                                           \
        LOG_ERROR(m, function " belongs to Model Exchange; this instance is Co-Simulation.");      \
        return fmi2Error;                                                                         \
    }

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ENTER_ME("fmi2EnterEventMode", STATE_STEP_COMPLETE);
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    ENTER_ME("fmi2NewDiscreteStates", STATE_STEP_COMPLETE);
    if (!eventInfo) return fmi2Error;
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ENTER_ME("fmi2EnterContinuousTimeMode", STATE_STEP_COMPLETE);
    return fmi2OK;
}

/* The integrator accepted a step: the state is checked against the LIMITS, as after fmi2DoStep. */
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    fmi2Status status;
    ENTER_ME("fmi2CompletedIntegratorStep", STATE_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    status = check_limits(m, m->s.x, m->s.time);
    if (status == fmi2Error) m->s.model_state = STATE_ERROR;
    return status;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ENTER_ME("fmi2SetTime", STATE_INITIALIZATION | STATE_STEP_COMPLETE);
    if (!isfinite(time)) {
        LOG_ERROR(m, "fmi2SetTime: the time %g is not finite.", time);
        return fmi2Error;
    }
    m->s.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    ENTER_ME("fmi2SetContinuousStates", STATE_STEP_COMPLETE);
    if (nx != N_X || !x) {
        LOG_ERROR(m, "fmi2SetContinuousStates: %lu states given, the model has %d.", (unsigned long)nx, N_X);
        return fmi2Error;
    }
    if (!all_finite(x, N_X)) {
        LOG_ERROR(m, "fmi2SetContinuousStates: refused the non-finite value %g for the state %s.",
                  x[first_non_finite(x, N_X)], STATE_NAMES[first_non_finite(x, N_X)]);
        return fmi2Error;
    }
    memcpy(m->s.x, x, sizeof(m->s.x));
    m->y_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    ENTER_ME("fmi2GetDerivatives", STATE_INITIALIZATION | STATE_STEP_COMPLETE | STATE_TERMINATED | STATE_ERROR);
    if (nx != N_X || !dx) {
        LOG_ERROR(m, "fmi2GetDerivatives: room for %lu derivatives, the model has %d.", (unsigned long)nx, N_X);
        return fmi2Error;
    }
    return derivatives(m, dx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    ENTER_ME("fmi2GetEventIndicators", ANY_STATE);
    (void)eventIndicators;
    if (ni == 0) return fmi2OK;
    LOG_ERROR(m, "fmi2GetEventIndicators: the model has no event indicators (%lu asked).", (unsigned long)ni);
    return fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    double x0[N_X];
    const double *state;
    ENTER_ME("fmi2GetContinuousStates", STATE_INITIALIZATION | STATE_STEP_COMPLETE | STATE_TERMINATED | STATE_ERROR);
    if (nx != N_X || !x) {
        LOG_ERROR(m, "fmi2GetContinuousStates: room for %lu states, the model has %d.", (unsigned long)nx, N_X);
        return fmi2Error;
    }
    if (!(state = current_state(m, x0))) return fmi2Error;
    memcpy(x, state, sizeof(double) * N_X);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    ENTER_ME("fmi2GetNominalsOfContinuousStates", ANY_STATE);
    if (nx != N_X || !x_nominal) {
        LOG_ERROR(m, "fmi2GetNominalsOfContinuousStates: room for %lu states, the model has %d.", (unsigned long)nx, N_X);
        return fmi2Error;
    }
    memcpy(x_nominal, STATE_NOMINALS, sizeof(STATE_NOMINALS));
    return fmi2OK;
}

#endif /* MODEL_EXCHANGE */
