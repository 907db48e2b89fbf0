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
 *        the calculated variables at t from the inputs u, advancing d by one sample
 *
 * Time is t = t_base + n*h for the n-th communication step of a run of equal steps h (the
 * master's t_k = t0 + k*h, bit for bit), not a sum of steps.
 *
 * A sampled model (SAMPLE_INDEX defined: p[SAMPLE_INDEX] is its period Ts) samples its inputs at
 * the start of each period: fmi2DoStep(t, h) needs h = n*Ts (relative tolerance 1e-9) and
 * evaluates the n samples t, t + Ts, ..., with the inputs held; the outputs after the step are
 * those of the last sample, held until an input is set again. Setting an input recomputes the
 * outputs at the current time from a copy of the state (direct feedthrough); the state advances
 * only in fmi2DoStep. A model without a period is evaluated at the current time on demand.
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

/* The outputs at the current time from the current inputs, the state left as it is. Before the
 * end of initialisation the state is the one fmi2ExitInitializationMode would start from. */
static fmi2Status update_outputs(Instance *m) {
    ModelData copy = m->s.d;
    if (m->s.y_valid) return fmi2OK;
    if ((m->s.model_state & (STATE_INSTANTIATED | STATE_INITIALIZATION)) && model_start(&copy, m->s.p)) {
        LOG_ERROR(m, "The parameters give no valid start state.");
        return fmi2Error;
    }
    if (model_evaluate(&copy, m->s.time, m->s.u, m->s.p, m->s.y)) {
        LOG_ERROR(m, "The outputs could not be evaluated at t = %.16g.", m->s.time);
        return fmi2Error;
    }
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

static int snapshot_ok(Instance *m, const char *function, const Snapshot *s) {
    return snapshot_header_ok(m, function, s) && snapshot_model_state_ok(m, function, s);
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
        if (n < 1.0 || fabs(ratio - n) > SAMPLE_TOLERANCE * n) {
            LOG_ERROR(m, "fmi2DoStep: communicationStepSize = %.16g is not a multiple of the sample period %s = %.16g.",
                      h, REAL_VARIABLES[SAMPLE_VR].name, Ts);
            return fmi2Error;
        }
        for (k = 0.0; k < n; k += 1.0) {
            if (model_evaluate(&d, k == 0.0 ? m->s.time : m->s.time + k * Ts, m->s.u, m->s.p, y)) {
                LOG_ERROR(m, "fmi2DoStep: the model could not be evaluated at t = %.16g.", m->s.time + k * Ts);
                return fmi2Error;
            }
        }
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
