/* Generic FMI 2.0 Co-Simulation wrapper around a hand-written discrete-time model.
 *
 * The sibling of fmi2_cs_wrapper.c for models that are not continuous CasADi models: the
 * reference signals (a function of time) and the sampled controller (a function of its inputs
 * and of a state advanced once per sample). Everything model-specific comes from the generated
 * "model_config.h" (sizes, value-reference tables, start values, SAMPLE_INDEX) and from the
 * model's C file it names (MODEL_SOURCE), which defines
 *
 *   ModelData                                        the model's state (plain data)
 *   int  model_start(ModelData *d, const double *p)  the state at the end of initialisation
 *   int  model_evaluate(ModelData *d, double t, const double *u, const double *p, double *y)
 *        the calculated variables at t from the inputs u, advancing d by one sample: 0, or 2
 *        when the state would leave its range (not finite), 1 on another failure
 *   const char *model_restored_problem(const ModelData *d, const double *p, int initialised)
 *        what is wrong with a restored d for the parameters p (in their ranges), or NULL
 *
 * Time is t = t_base + n*h for the n-th communication step of a run of equal steps h (the
 * master's t_k = t0 + k*h, bit for bit), not a sum of steps.
 *
 * A sampled model (SAMPLE_INDEX defined: p[SAMPLE_INDEX] is its period Ts) samples its inputs at
 * the start of each period: fmi2DoStep(t, h) needs h = n*Ts (relative tolerance 1e-9) and
 * evaluates the n samples t, t + Ts, ..., with the inputs held; the outputs after the step are
 * those of the last sample, held until an input is set again. A step of more than MAX_SAMPLES
 * samples is refused, as the bench refuses 1e8 substeps. Setting an input recomputes the
 * outputs at the current time from a copy of the state (direct feedthrough); the state advances
 * only in fmi2DoStep. A model without a period is evaluated at the current time on demand.
 * Outputs are never returned non-finite: a sample that gives one is fmi2Error, the state before
 * the step kept. A restored FMU state is checked field by field (snapshot_ok) before it is used.
 *
 * What does not depend on the model (logging, the state machine, the values other than Real
 * outputs, the FMU state, the status) is fmi2_wrapper_core.h, shared with fmi2_cs_wrapper.c; this
 * file defines the core's hooks, initialisation and fmi2DoStep.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef enum { KIND_INPUT, KIND_PARAMETER, KIND_CALCULATED } VariableKind;

typedef struct {
    VariableKind kind;
    int index;
    const char *name;
    const char *unit;
    double min, max;  /* allowed values of a parameter or input: min <= value <= max */
    int open_min;     /* min < value */
} VariableInfo;

#include "model_config.h"
#include MODEL_SOURCE

#define SNAPSHOT_MAGIC "FMUSMPL"
#define SNAPSHOT_VERSION 1u
/* How far h/Ts may be from an integer and still count as that many samples. */
#define SAMPLE_TOLERANCE 1e-9
/* The samples one fmi2DoStep may take at most (the bench's MAX_SUBSTEPS). */
#define MAX_SAMPLES 1e8

/* What an FMU state saves and restores. */
typedef struct {
    char magic[8];
    uint32_t version;
    uint32_t size;
    char guid[48];
    int32_t model_state;
    double time, t_base, h_base;
    int64_t n_steps;  /* communication steps of length h_base since t_base */
    double u[U_SIZE]; /* N_U, at least 1 (C has no empty arrays) */
    double p[N_P];
    double y[N_Y];
    int32_t y_valid; /* y holds the outputs of the current inputs (or the held outputs) */
    ModelData d;
} Snapshot;

typedef struct {
    uint32_t magic; /* INSTANCE_MAGIC while the instance lives */
    fmi2Type type;  /* Co-Simulation */
    char *instance_name;
    fmi2CallbackFunctions callbacks;
    fmi2Boolean logging_on;
    Snapshot s;
} Instance;

#include "fmi2_wrapper_core.h"

/* The name of the calculated variable y[i]. */
static const char *output_name(int i) {
    int k;
    for (k = 0; k < N_REAL; k++)
        if (REAL_VARIABLES[k].kind == KIND_CALCULATED && REAL_VARIABLES[k].index == i) return REAL_VARIABLES[k].name;
    return "?";
}

/* One sample of the model at t into y; 0, or 1 and a logged message naming the function: the
 * model failed, its state would leave its range, or an output is not finite. */
static int evaluate(Instance *m, const char *function, ModelData *d, double t, double *y) {
    int i, status = model_evaluate(d, t, m->s.u, m->s.p, y);
    if (status) {
        if (status == 2)
            LOG_ERROR(m, "%s: the sample at t = %.16g takes the model's state out of its range (not finite); "
                      "the state before is kept.", function, t);
        else
            LOG_ERROR(m, "%s: the model could not be evaluated at t = %.16g.", function, t);
        return 1;
    }
    for (i = 0; i < N_Y; i++) {
        if (!isfinite(y[i])) {
            LOG_ERROR(m, "%s: the output %s = %g is not finite at t = %.16g; the state before is kept.", function,
                      output_name(i), y[i], t);
            return 1;
        }
    }
    return 0;
}

/* The outputs at the current time from the current inputs, the state left as it is. Before the
 * end of initialisation the state is the one fmi2ExitInitializationMode would start from. */
static fmi2Status update_outputs(Instance *m) {
    ModelData copy = m->s.d;
    if (m->s.y_valid) return fmi2OK;
    if ((m->s.model_state & (STATE_INSTANTIATED | STATE_INITIALIZATION)) && model_start(&copy, m->s.p)) {
        LOG_ERROR(m, "The parameters give no valid start state.");
        return fmi2Error;
    }
    if (evaluate(m, "fmi2GetReal", &copy, m->s.time, m->s.y)) return fmi2Error;
    m->s.y_valid = 1;
    return fmi2OK;
}

/* The hooks of fmi2_wrapper_core.h: the snapshot is all there is to an instance. */

static void set_defaults(Instance *m) { default_snapshot(m); }

static int allocate_work(Instance *m) {
    (void)m;
    return 1;
}

static void release_work(Instance *m) { (void)m; }

static void set_start_time(Instance *m, double start_time) { m->s.time = m->s.t_base = start_time; }

static void values_changed(Instance *m) { m->s.y_valid = 0; }

/* The held outputs and their validity are part of the snapshot: nothing to derive again. */
static void restored(Instance *m) { (void)m; }

/* Whether the Real parameters and inputs p, u and the Integer parameters are finite and in their
 * ranges (the variable table's min/max: controller.settings, fmu_plant.physics); log the first that
 * is not. */
static int values_in_range(Instance *m, const char *function, const double *p, const double *u) {
    int i;
    for (i = 0; i < N_REAL; i++) {
        const VariableInfo *v = &REAL_VARIABLES[i];
        double value;
        if (v->kind == KIND_CALCULATED) continue;
        value = v->kind == KIND_INPUT ? u[v->index] : p[v->index];
        if (!isfinite(value) || value < v->min || value > v->max || (v->open_min && value == v->min)) {
            LOG_ERROR(m, "%s: %s = %.17g %s is outside its allowed range [%g, %g].", function, v->name, value, v->unit,
                      v->min, v->max);
            return 0;
        }
    }
#ifndef NO_INTEGER_VARIABLES
    for (i = 0; i < N_INTEGER; i++) {
        double value = p[INTEGER_VARIABLES[i].index];
        if (!(value >= INTEGER_MIN[i] && value <= INTEGER_MAX[i]) || value != floor(value)) {
            LOG_ERROR(m, "%s: %s = %.17g is not a whole number in its allowed range %d..%d.", function,
                      INTEGER_VARIABLES[i].name, value, INTEGER_MIN[i], INTEGER_MAX[i]);
            return 0;
        }
    }
#endif
    return 1;
}

/* Check a restored snapshot field by field before it replaces the instance's values; log what is
 * wrong: the header and model state, the time (t = t_base + n*h, and 0 steps before
 * initialisation), the inputs and parameters in their ranges, the held outputs finite, and the
 * model's data (model_restored_problem). */
static int snapshot_ok(Instance *m, const char *function, const Snapshot *s) {
    const char *problem;
    int i, initialised;
    if (!snapshot_header_ok(m, function, s) || !snapshot_model_state_ok(m, function, s)) return 0;
    initialised = !(s->model_state & (STATE_INSTANTIATED | STATE_INITIALIZATION));
    if (!isfinite(s->time) || !isfinite(s->t_base) || !(s->h_base >= 0.0 && isfinite(s->h_base)) ||
        s->n_steps < 0 || s->time != s->t_base + (double)s->n_steps * s->h_base ||
        (!initialised && (s->n_steps != 0 || s->h_base != 0.0))) {
        LOG_ERROR(m, "%s: the FMU state holds the time %.17g, which is not t_base + n*h = %.17g + %lld*%.17g in state %s.",
                  function, s->time, s->t_base, (long long)s->n_steps, s->h_base, state_name(s->model_state));
        return 0;
    }
    if (!values_in_range(m, function, s->p, s->u)) return 0;
    if (s->y_valid != 0 && s->y_valid != 1) {
        LOG_ERROR(m, "%s: the FMU state holds the flag y_valid = %d, not 0 or 1.", function, (int)s->y_valid);
        return 0;
    }
    for (i = 0; s->y_valid && i < N_Y; i++) {
        if (!isfinite(s->y[i])) {
            LOG_ERROR(m, "%s: the FMU state holds the non-finite output %s = %g.", function, output_name(i), s->y[i]);
            return 0;
        }
    }
    if ((problem = model_restored_problem(&s->d, s->p, initialised)) != NULL) {
        LOG_ERROR(m, "%s: the FMU state holds an invalid %s.", function, problem);
        return 0;
    }
    return 1;
}

/* Check that variable v may take value now; log why not. */
static int settable(Instance *m, const char *function, const VariableInfo *v, double value) {
    if (v->kind == KIND_CALCULATED) {
        LOG_ERROR(m, "%s: %s is calculated and cannot be set.", function, v->name);
        return 0;
    }
    if (!settable_now(m, function, v, value)) return 0;
    if (value < v->min || value > v->max || (v->open_min && value == v->min)) {
        LOG_ERROR(m, "%s: %s = %.17g %s is outside its allowed range [%g, %g].", function, v->name, value, v->unit,
                  v->min, v->max);
        return 0;
    }
    return 1;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ENTER("fmi2ExitInitializationMode", STATE_INITIALIZATION);
#ifdef SAMPLE_INDEX
    if (!(m->s.p[SAMPLE_INDEX] > 0.0)) {
        LOG_ERROR(m, "The sample period %s = %g must be > 0.", REAL_VARIABLES[SAMPLE_VR].name, m->s.p[SAMPLE_INDEX]);
        return fmi2Error;
    }
#endif
    if (!values_in_range(m, "fmi2ExitInitializationMode", m->s.p, m->s.u)) return fmi2Error;
    if (model_start(&m->s.d, m->s.p)) {
        LOG_ERROR(m, "The parameters give no valid start state.");
        return fmi2Error;
    }
    m->s.t_base = m->s.time;
    m->s.h_base = 0.0;
    m->s.n_steps = 0;
    m->s.model_state = STATE_STEP_COMPLETE;
    m->s.y_valid = 0;
    LOG_EVENT(m, "Initialised at t = %.16g.", m->s.time);
    return fmi2OK;
}

/* The value of the Real variable v at the current values. */
static fmi2Status model_value(Instance *m, const VariableInfo *v, double *value) {
    if (v->kind == KIND_INPUT) *value = m->s.u[v->index];
    else if (v->kind == KIND_PARAMETER) *value = m->s.p[v->index];
    else {
        if (update_outputs(m) != fmi2OK) return fmi2Error;
        *value = m->s.y[v->index];
    }
    return fmi2OK;
}

/* The time at the end of a step of length h from the current time: t_base + n*h over a run of
 * equal steps (a new run starts when h changes). */
static double next_time(Instance *m, double h) {
    if (h != m->s.h_base) {
        m->s.t_base = m->s.time;
        m->s.h_base = h;
        m->s.n_steps = 0;
    }
    m->s.n_steps++;
    return m->s.t_base + (double)m->s.n_steps * h;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    double h = communicationStepSize;
    ENTER("fmi2DoStep", STATE_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!step_arguments_ok(m, currentCommunicationPoint, h)) return fmi2Error;
#ifdef SAMPLE_INDEX
    {
        double Ts = m->s.p[SAMPLE_INDEX], ratio = h / Ts, n = floor(ratio + 0.5), k;
        ModelData d = m->s.d;
        double y[N_Y];
        if (!(n <= MAX_SAMPLES)) {
            LOG_ERROR(m, "fmi2DoStep: communicationStepSize = %.16g would need %.3g samples of %s = %.16g, more than %g.",
                      h, ratio, REAL_VARIABLES[SAMPLE_VR].name, Ts, MAX_SAMPLES);
            return fmi2Error;
        }
        if (n < 1.0 || fabs(ratio - n) > SAMPLE_TOLERANCE * n) {
            LOG_ERROR(m, "fmi2DoStep: communicationStepSize = %.16g is not a multiple of the sample period %s = %.16g.",
                      h, REAL_VARIABLES[SAMPLE_VR].name, Ts);
            return fmi2Error;
        }
        for (k = 0.0; k < n; k += 1.0)
            if (evaluate(m, "fmi2DoStep", &d, k == 0.0 ? m->s.time : m->s.time + k * Ts, y)) return fmi2Error;
        m->s.d = d;
        memcpy(m->s.y, y, sizeof(y));
        m->s.y_valid = 1; /* the last sample's outputs, held until an input changes */
    }
#else
    m->s.y_valid = 0;
#endif
    m->s.time = next_time(m, h);
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    ENTER("fmi2GetDirectionalDerivative", ANY_STATE);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    LOG_ERROR(m, "fmi2GetDirectionalDerivative is not supported (providesDirectionalDerivative = false).");
    return fmi2Error;
}
