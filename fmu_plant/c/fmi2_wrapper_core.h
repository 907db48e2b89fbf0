/* The part of an FMI 2.0 wrapper that does not depend on how the model computes: included once, by
 * fmi2_cs_wrapper.c (CasADi models) and by fmi2_sampled_wrapper.c (hand-written sampled models).
 *
 * It holds logging, memory, the state machine, instantiation, the experiment's start, termination
 * and reset, getting and setting values, the FMU state's get/set/free/serialize, the status
 * queries and, for a Co-Simulation-only FMU (MODEL_EXCHANGE not defined), the refusal of the Model
 * Exchange functions. The including wrapper defines first (the C standard headers included)
 *
 *   VariableInfo (kind, index, name, unit, ...; KIND_INPUT, KIND_PARAMETER among its kinds),
 *   Snapshot     (magic[8], version, size, guid[48], model_state, time, u[], p[]: what an FMU
 *                 state saves and serialization writes),
 *   Instance     (magic, type, instance_name, callbacks, logging_on, s: the Snapshot),
 *   SNAPSHOT_MAGIC, SNAPSHOT_VERSION and the generated "model_config.h",
 *
 * and, after this file, the functions below marked "defined by the wrapper", then the entry points
 * whose work is the model's: fmi2ExitInitializationMode, fmi2DoStep, fmi2GetDirectionalDerivative
 * (and the Model Exchange functions, if MODEL_EXCHANGE).
 *
 * A snapshot's layout is the wrapper's, with its own SNAPSHOT_MAGIC and SNAPSHOT_VERSION; the core
 * copies it whole and checks its header (magic, version, size, GUID) and model state.
 */
#ifndef FMI2_WRAPPER_CORE_H
#define FMI2_WRAPPER_CORE_H

#define STRINGIFY_(x) #x
#define STRINGIFY(x) STRINGIFY_(x)
/* "FMUP": the first field of a live instance; fmi2FreeInstance clears it. */
#define INSTANCE_MAGIC 0x464d5550u

typedef enum {
    STATE_INSTANTIATED = 1 << 0,
    STATE_INITIALIZATION = 1 << 1,
    STATE_STEP_COMPLETE = 1 << 2,
    STATE_TERMINATED = 1 << 3,
    STATE_ERROR = 1 << 4
} ModelState;

#define ANY_STATE (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP_COMPLETE | STATE_TERMINATED | STATE_ERROR)

/* Defined by the wrapper: the instantiated state's values (calls default_snapshot), the work
 * memory of an instance beside its values (allocate_work: 0 if out of memory), the start time of
 * the experiment, what follows from a change of the inputs or parameters (values_changed) or from a
 * restored FMU state (restored), the value of a Real variable at the current values (model_value:
 * an input, a parameter or what the model computes from them) and the checks of a value to set
 * and of an FMU state to restore (0 and a logged error when refused). */
static void set_defaults(Instance *m);
static int allocate_work(Instance *m);
static void release_work(Instance *m);
static void set_start_time(Instance *m, double start_time);
static void values_changed(Instance *m);
static void restored(Instance *m);
static fmi2Status model_value(Instance *m, const VariableInfo *v, double *value);
static int settable(Instance *m, const char *function, const VariableInfo *v, double value);
static int snapshot_ok(Instance *m, const char *function, const Snapshot *s);

/* ------------------------------------------------------------------------------------------ */
/* Logging and memory                                                                          */
/* ------------------------------------------------------------------------------------------ */

static void log_message(const Instance *m, fmi2Status status, const char *category, const char *fmt, ...) {
    char text[1024];
    char escaped[2048];
    size_t i, j = 0;
    va_list args;
    if (!m->callbacks.logger) return;
    if (status == fmi2OK && !m->logging_on) return;
    va_start(args, fmt);
    vsnprintf(text, sizeof(text), fmt, args);
    va_end(args);
    /* The logger treats the message as a format string: double every '%'. */
    for (i = 0; text[i] != '\0' && j + 2 < sizeof(escaped); i++) {
        escaped[j++] = text[i];
        if (text[i] == '%') escaped[j++] = '%';
    }
    escaped[j] = '\0';
    m->callbacks.logger(m->callbacks.componentEnvironment, m->instance_name, status, category, escaped);
}

#define LOG_ERROR(m, ...) log_message((m), fmi2Error, "logStatusError", __VA_ARGS__)
#define LOG_WARNING(m, ...) log_message((m), fmi2Warning, "logStatusWarning", __VA_ARGS__)
#define LOG_EVENT(m, ...) log_message((m), fmi2OK, "logEvents", __VA_ARGS__)

static void *allocate(const fmi2CallbackFunctions *cb, size_t n, size_t size) {
    if (n == 0) n = 1;
    return cb->allocateMemory ? cb->allocateMemory(n, size) : calloc(n, size);
}

static void release(const fmi2CallbackFunctions *cb, void *ptr) {
    if (!ptr) return;
    if (cb->freeMemory) cb->freeMemory(ptr);
    else free(ptr);
}

/* ------------------------------------------------------------------------------------------ */
/* The state machine                                                                           */
/* ------------------------------------------------------------------------------------------ */

static const char *state_name(int state) {
    switch (state) {
    case STATE_INSTANTIATED: return "instantiated";
    case STATE_INITIALIZATION: return "initialization mode";
    case STATE_STEP_COMPLETE: return "step complete";
    case STATE_TERMINATED: return "terminated";
    case STATE_ERROR: return "error";
    default: return "unknown";
    }
}

/* Refuse a call in a state where FMI 2.0 does not allow it. */
static int allowed(Instance *m, const char *function, int states) {
    if (!m || m->magic != INSTANCE_MAGIC) return 0; /* not an instance, or a freed one: nothing to log to */
    if (m->s.model_state & states) return 1;
    LOG_ERROR(m, "%s must not be called in state %s.", function, state_name(m->s.model_state));
    return 0;
}

#define ENTER(function, states)  \
    Instance *m = (Instance *)c; \
    if (!allowed(m, function, states)) return fmi2Error

#define GETTABLE ANY_STATE
#define SETTABLE (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP_COMPLETE)

/* The arguments of fmi2DoStep: a positive finite step from the FMU's current time. */
static int step_arguments_ok(Instance *m, double currentCommunicationPoint, double h) {
    if (!(h > 0.0) || !isfinite(h)) {
        LOG_ERROR(m, "fmi2DoStep: communicationStepSize = %.16g must be positive and finite.", h);
        return 0;
    }
    if (!isfinite(currentCommunicationPoint) || fabs(currentCommunicationPoint - m->s.time) > 1e-6 * h) {
        LOG_ERROR(m, "fmi2DoStep: currentCommunicationPoint = %.16g differs from the FMU's time %.16g by more than 1e-6*h.",
                  currentCommunicationPoint, m->s.time);
        return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------------------------------ */
/* Inquire platform and version, logging                                                       */
/* ------------------------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

/* The categories are the LogCategories of modelDescription.xml (fmu_plant.codegen.LOG_CATEGORIES). */
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[]) {
    size_t i;
    ENTER("fmi2SetDebugLogging", ANY_STATE);
    for (i = 0; i < nCategories; i++) {
        if (!categories[i] || (strcmp(categories[i], "logStatusWarning") && strcmp(categories[i], "logStatusError") &&
                               strcmp(categories[i], "logEvents"))) {
            LOG_ERROR(m, "fmi2SetDebugLogging: unknown log category \"%s\".", categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
    }
    m->logging_on = loggingOn;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------ */
/* Creation and destruction                                                                    */
/* ------------------------------------------------------------------------------------------ */

/* The instantiated state's snapshot: header, start values, no time; what else is zero. */
static void default_snapshot(Instance *m) {
    memset(&m->s, 0, sizeof(m->s));
    memcpy(m->s.magic, SNAPSHOT_MAGIC, sizeof(SNAPSHOT_MAGIC));
    m->s.version = SNAPSHOT_VERSION;
    m->s.size = (uint32_t)sizeof(Snapshot);
    strncpy(m->s.guid, MODEL_GUID, sizeof(m->s.guid) - 1);
    m->s.model_state = STATE_INSTANTIATED;
    memcpy(m->s.u, U_START, sizeof(U_START));
    memcpy(m->s.p, P_START, sizeof(P_START));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *m;
    size_t len;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    if (!instanceName || !instanceName[0]) {
        functions->logger(functions->componentEnvironment, "?", fmi2Error, "logStatusError",
                          "fmi2Instantiate: instanceName must be a non-empty string.");
        return NULL;
    }
#ifdef MODEL_EXCHANGE
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: " STRINGIFY(MODEL_IDENTIFIER) " does not support this FMU type.");
        return NULL;
    }
#else
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: " STRINGIFY(MODEL_IDENTIFIER) " supports Co-Simulation only.");
        return NULL;
    }
#endif
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID)) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: wrong GUID (expected " MODEL_GUID ").");
        return NULL;
    }
    m = (Instance *)allocate(functions, 1, sizeof(Instance));
    if (!m) return NULL;
    memset(m, 0, sizeof(*m));
    m->magic = INSTANCE_MAGIC;
    m->type = fmuType;
    m->callbacks = *functions;
    m->logging_on = loggingOn;
    len = strlen(instanceName) + 1;
    m->instance_name = (char *)allocate(functions, len, 1);
    if (m->instance_name) memcpy(m->instance_name, instanceName, len);
    if (!allocate_work(m) || !m->instance_name) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: out of memory.");
        fmi2FreeInstance(m);
        return NULL;
    }
    set_defaults(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *m = (Instance *)c;
    fmi2CallbackFunctions cb;
    if (!m || m->magic != INSTANCE_MAGIC) return; /* NULL, or freed already */
    m->magic = 0;
    cb = m->callbacks;
    release_work(m);
    release(&cb, m->instance_name);
    release(&cb, m);
}

/* ------------------------------------------------------------------------------------------ */
/* Initialisation, termination, reset                                                          */
/* ------------------------------------------------------------------------------------------ */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER("fmi2SetupExperiment", STATE_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!isfinite(startTime)) {
        LOG_ERROR(m, "fmi2SetupExperiment: startTime is not finite.");
        return fmi2Error;
    }
    set_start_time(m, startTime);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ENTER("fmi2EnterInitializationMode", STATE_INSTANTIATED);
    m->s.model_state = STATE_INITIALIZATION;
    values_changed(m);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ENTER("fmi2Terminate", STATE_STEP_COMPLETE | STATE_ERROR);
    m->s.model_state = STATE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ENTER("fmi2Reset", ANY_STATE);
    set_defaults(m);
    LOG_EVENT(m, "Reset to the instantiated state with default values.");
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------ */
/* Getting and setting variable values                                                         */
/* ------------------------------------------------------------------------------------------ */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    size_t i;
    ENTER("fmi2GetReal", GETTABLE);
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= N_REAL) {
            LOG_ERROR(m, "fmi2GetReal: unknown Real value reference %u.", (unsigned)vr[i]);
            return fmi2Error;
        }
        if (model_value(m, &REAL_VARIABLES[vr[i]], &value[i]) != fmi2OK) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    size_t i;
    ENTER("fmi2GetInteger", GETTABLE);
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
#ifdef NO_INTEGER_VARIABLES
        LOG_ERROR(m, "fmi2GetInteger: unknown Integer value reference %u.", (unsigned)vr[i]);
        return fmi2Error;
#else
        if (vr[i] >= N_INTEGER) {
            LOG_ERROR(m, "fmi2GetInteger: unknown Integer value reference %u.", (unsigned)vr[i]);
            return fmi2Error;
        }
        value[i] = (fmi2Integer)m->s.p[INTEGER_VARIABLES[vr[i]].index];
#endif
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    ENTER("fmi2GetBoolean", GETTABLE);
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR(m, "fmi2GetBoolean: " STRINGIFY(MODEL_IDENTIFIER) " has no Boolean variables.");
    return fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    ENTER("fmi2GetString", GETTABLE);
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR(m, "fmi2GetString: " STRINGIFY(MODEL_IDENTIFIER) " has no String variables.");
    return fmi2Error;
}

/* The checks of settable that do not depend on the variable's range: a parameter is fixed after
 * initialisation, a value must be finite. */
static int settable_now(Instance *m, const char *function, const VariableInfo *v, double value) {
    if (v->kind == KIND_PARAMETER && !(m->s.model_state & (STATE_INSTANTIATED | STATE_INITIALIZATION))) {
        LOG_ERROR(m, "%s: %s is a fixed parameter and cannot be set after initialisation.", function, v->name);
        return 0;
    }
    if (!isfinite(value)) {
        LOG_ERROR(m, "%s: refused the non-finite value %g for %s.", function, value, v->name);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    size_t i;
    ENTER("fmi2SetReal", SETTABLE);
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; i++) { /* check all before changing any */
        if (vr[i] >= N_REAL) {
            LOG_ERROR(m, "fmi2SetReal: unknown Real value reference %u.", (unsigned)vr[i]);
            return fmi2Error;
        }
        if (!settable(m, "fmi2SetReal", &REAL_VARIABLES[vr[i]], value[i])) return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v = &REAL_VARIABLES[vr[i]];
        if (v->kind == KIND_INPUT) m->s.u[v->index] = value[i];
        else m->s.p[v->index] = value[i];
    }
    if (nvr > 0) values_changed(m);
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    size_t i;
    ENTER("fmi2SetInteger", SETTABLE);
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
#ifdef NO_INTEGER_VARIABLES
        LOG_ERROR(m, "fmi2SetInteger: unknown Integer value reference %u.", (unsigned)vr[i]);
        return fmi2Error;
#else
        const VariableInfo *v;
        if (vr[i] >= N_INTEGER) {
            LOG_ERROR(m, "fmi2SetInteger: unknown Integer value reference %u.", (unsigned)vr[i]);
            return fmi2Error;
        }
        v = &INTEGER_VARIABLES[vr[i]];
        if (!settable(m, "fmi2SetInteger", v, (double)value[i])) return fmi2Error;
        if (value[i] < INTEGER_MIN[vr[i]] || value[i] > INTEGER_MAX[vr[i]]) {
            LOG_ERROR(m, "fmi2SetInteger: %s = %d is outside its allowed range %d..%d.", v->name, (int)value[i],
                      INTEGER_MIN[vr[i]], INTEGER_MAX[vr[i]]);
            return fmi2Error;
        }
#endif
    }
#ifndef NO_INTEGER_VARIABLES
    for (i = 0; i < nvr; i++) m->s.p[INTEGER_VARIABLES[vr[i]].index] = (double)value[i];
    if (nvr > 0) values_changed(m);
#endif
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    ENTER("fmi2SetBoolean", SETTABLE);
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR(m, "fmi2SetBoolean: " STRINGIFY(MODEL_IDENTIFIER) " has no Boolean variables.");
    return fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    ENTER("fmi2SetString", SETTABLE);
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR(m, "fmi2SetString: " STRINGIFY(MODEL_IDENTIFIER) " has no String variables.");
    return fmi2Error;
}

/* ------------------------------------------------------------------------------------------ */
/* FMU state: get, set, serialize                                                              */
/* ------------------------------------------------------------------------------------------ */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER("fmi2GetFMUstate", ANY_STATE);
    if (!FMUstate) return fmi2Error;
    if (!*FMUstate) {
        *FMUstate = allocate(&m->callbacks, 1, sizeof(Snapshot));
        if (!*FMUstate) {
            LOG_ERROR(m, "fmi2GetFMUstate: out of memory.");
            return fmi2Error;
        }
    }
    memcpy(*FMUstate, &m->s, sizeof(Snapshot));
    return fmi2OK;
}

/* The first checks of snapshot_ok: a snapshot of this FMU, of this layout. */
static int snapshot_header_ok(Instance *m, const char *function, const Snapshot *s) {
    char guid[sizeof(s->guid) + 1];
    if (memcmp(s->magic, SNAPSHOT_MAGIC, sizeof(SNAPSHOT_MAGIC))) {
        LOG_ERROR(m, "%s: the FMU state is not one of this FMU: it does not start with \"" SNAPSHOT_MAGIC "\".", function);
        return 0;
    }
    if (s->version != SNAPSHOT_VERSION || s->size != sizeof(Snapshot)) {
        LOG_ERROR(m, "%s: the FMU state is not one of this FMU: version %u and size %u bytes, expected version %u "
                  "and size %u.", function, (unsigned)s->version, (unsigned)s->size, SNAPSHOT_VERSION,
                  (unsigned)sizeof(Snapshot));
        return 0;
    }
    if (strncmp(s->guid, MODEL_GUID, sizeof(s->guid))) {
        size_t i;
        memcpy(guid, s->guid, sizeof(s->guid));
        guid[sizeof(s->guid)] = '\0';
        for (i = 0; guid[i] != '\0'; i++) /* the bytes of a corrupted state are not text: not echoed */
            if (guid[i] < 0x20 || guid[i] > 0x7e) guid[i] = '?';
        LOG_ERROR(m, "%s: the FMU state is not one of this FMU: its GUID is \"%s\", expected " MODEL_GUID ".", function,
                  guid);
        return 0;
    }
    return 1;
}

static int snapshot_model_state_ok(Instance *m, const char *function, const Snapshot *s) {
    if (s->model_state != STATE_INSTANTIATED && s->model_state != STATE_INITIALIZATION &&
        s->model_state != STATE_STEP_COMPLETE && s->model_state != STATE_TERMINATED && s->model_state != STATE_ERROR) {
        LOG_ERROR(m, "%s: the FMU state holds an invalid model state %d.", function, (int)s->model_state);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ENTER("fmi2SetFMUstate", ANY_STATE);
    if (!FMUstate || !snapshot_ok(m, "fmi2SetFMUstate", (const Snapshot *)FMUstate)) return fmi2Error;
    memcpy(&m->s, FMUstate, sizeof(Snapshot));
    restored(m);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER("fmi2FreeFMUstate", ANY_STATE);
    if (!FMUstate) return fmi2OK;
    release(&m->callbacks, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    ENTER("fmi2SerializedFMUstateSize", ANY_STATE);
    (void)FMUstate;
    if (!size) return fmi2Error;
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    ENTER("fmi2SerializeFMUstate", ANY_STATE);
    if (!FMUstate || !serializedState) return fmi2Error;
    if (size < sizeof(Snapshot)) {
        LOG_ERROR(m, "fmi2SerializeFMUstate: buffer of %lu bytes, %lu needed.", (unsigned long)size,
                  (unsigned long)sizeof(Snapshot));
        return fmi2Error;
    }
    memcpy(serializedState, FMUstate, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Snapshot s;
    ENTER("fmi2DeSerializeFMUstate", ANY_STATE);
    if (!serializedState || !FMUstate) return fmi2Error;
    if (size != sizeof(Snapshot)) {
        LOG_ERROR(m, "fmi2DeSerializeFMUstate: %lu bytes given, a serialized state of this FMU has %lu.",
                  (unsigned long)size, (unsigned long)sizeof(Snapshot));
        return fmi2Error;
    }
    memcpy(&s, serializedState, sizeof(Snapshot));
    if (!snapshot_ok(m, "fmi2DeSerializeFMUstate", &s)) return fmi2Error;
    if (!*FMUstate) {
        *FMUstate = allocate(&m->callbacks, 1, sizeof(Snapshot));
        if (!*FMUstate) {
            LOG_ERROR(m, "fmi2DeSerializeFMUstate: out of memory.");
            return fmi2Error;
        }
    }
    memcpy(*FMUstate, &s, sizeof(Snapshot));
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------ */
/* Co-Simulation: what is not supported, the status (fmi2DoStep is the wrapper's)              */
/* ------------------------------------------------------------------------------------------ */

fmi2Status fmi2CancelStep(fmi2Component c) {
    ENTER("fmi2CancelStep", ANY_STATE);
    LOG_ERROR(m, "fmi2CancelStep: fmi2DoStep always completes synchronously; nothing to cancel.");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    ENTER("fmi2SetRealInputDerivatives", ANY_STATE);
    (void)vr; (void)nvr; (void)order; (void)value;
    LOG_ERROR(m, "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs = false).");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    ENTER("fmi2GetRealOutputDerivatives", ANY_STATE);
    (void)vr; (void)nvr; (void)order; (void)value;
    LOG_ERROR(m, "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder = 0).");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    ENTER("fmi2GetStatus", ANY_STATE);
    (void)s; (void)value;
    LOG_ERROR(m, "fmi2GetStatus is not supported: fmi2DoStep never returns fmi2Pending.");
    return fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ENTER("fmi2GetRealStatus", ANY_STATE);
    if (s == fmi2LastSuccessfulTime && value) {
        *value = m->s.time;
        return fmi2OK;
    }
    LOG_ERROR(m, "fmi2GetRealStatus supports fmi2LastSuccessfulTime only.");
    return fmi2Error;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    ENTER("fmi2GetIntegerStatus", ANY_STATE);
    (void)s; (void)value;
    LOG_ERROR(m, "fmi2GetIntegerStatus is not supported.");
    return fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ENTER("fmi2GetBooleanStatus", ANY_STATE);
    if (s == fmi2Terminated && value) {
        *value = fmi2False;
        return fmi2OK;
    }
    LOG_ERROR(m, "fmi2GetBooleanStatus supports fmi2Terminated only.");
    return fmi2Error;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    ENTER("fmi2GetStringStatus", ANY_STATE);
    (void)s; (void)value;
    LOG_ERROR(m, "fmi2GetStringStatus is not supported.");
    return fmi2Error;
}

/* ------------------------------------------------------------------------------------------ */
/* Model Exchange, refused by a Co-Simulation FMU (a MODEL_EXCHANGE wrapper defines its own)   */
/* ------------------------------------------------------------------------------------------ */

#ifndef MODEL_EXCHANGE

#define NOT_MODEL_EXCHANGE(function)                                                                               \
    ENTER(function, ANY_STATE);                                                                                    \
    LOG_ERROR(m, function " belongs to Model Exchange; " STRINGIFY(MODEL_IDENTIFIER) " is a Co-Simulation FMU."); \
    return fmi2Error

fmi2Status fmi2EnterEventMode(fmi2Component c) { NOT_MODEL_EXCHANGE("fmi2EnterEventMode"); }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    (void)eventInfo;
    NOT_MODEL_EXCHANGE("fmi2NewDiscreteStates");
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { NOT_MODEL_EXCHANGE("fmi2EnterContinuousTimeMode"); }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    NOT_MODEL_EXCHANGE("fmi2CompletedIntegratorStep");
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    (void)time;
    NOT_MODEL_EXCHANGE("fmi2SetTime");
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    (void)x; (void)nx;
    NOT_MODEL_EXCHANGE("fmi2SetContinuousStates");
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    (void)derivatives; (void)nx;
    NOT_MODEL_EXCHANGE("fmi2GetDerivatives");
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators; (void)ni;
    NOT_MODEL_EXCHANGE("fmi2GetEventIndicators");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)x; (void)nx;
    NOT_MODEL_EXCHANGE("fmi2GetContinuousStates");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    (void)x_nominal; (void)nx;
    NOT_MODEL_EXCHANGE("fmi2GetNominalsOfContinuousStates");
}

#endif /* MODEL_EXCHANGE */

#endif /* FMI2_WRAPPER_CORE_H */
