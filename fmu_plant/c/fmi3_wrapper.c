/* The FMI 3.0 entry layer of the project's FMUs: the FMI 3.0 API on the one FMI 2.0 wrapper core.
 *
 * An FMI 3.0 archive compiles this file alone. It includes the very FMI 2.0 implementation its
 * FMI 2.0 twin ships (FMI2_WRAPPER of the generated "fmi3_config.h": fmi2_cs_wrapper.c for a
 * CasADi model, fmi2_sampled_wrapper.c for a hand-written one, each with fmi2_wrapper_core.h),
 * with the FMI 2.0 functions declared static here instead of exported: the state machine, the
 * checks of every value set, the FMU state's copy and the validation of a restored one, the
 * stepping and the Model Exchange functions are that code, not a copy of it. What is FMI 3.0's
 * is only the mapping, function by function:
 *
 *   instantiation      fmi3InstantiateCoSimulation/ModelExchange -> fmi2Instantiate of that type
 *                      (refused, as in FMI 2.0, for an interface the archive does not offer;
 *                      fmi3InstantiateScheduledExecution and eventModeUsed always refused); the
 *                      FMI 3.0 logger is called through a bridge (Bridge) that expands the
 *                      core's message and names the FMI 3.0 function called instead of the FMI
 *                      2.0 function that logged it.
 *   value references   unique across types (FMI 3.0): Float64 k is the FMI 2.0 Real k; the
 *                      independent variable time is TIME_VR; the FMI 2.0 Integer k is
 *                      INTEGER_VR_BASE + k, read and set with fmi3GetInt32/SetInt32 if an Int32,
 *                      with fmi3GetInt64/SetInt64 if an Enumeration (INTEGER_IS_ENUMERATION).
 *   initialisation     fmi3EnterInitializationMode -> fmi2SetupExperiment, fmi2EnterInitializationMode
 *   stepping           fmi3DoStep -> fmi2DoStep (no events, never an early return; lastSuccessfulTime
 *                      is the FMU's time after the call)
 *   Model Exchange     fmi3UpdateDiscreteStates -> fmi2NewDiscreteStates,
 *                      fmi3GetContinuousStateDerivatives -> fmi2GetDerivatives, the others by name
 *   FMU state          fmi3Get/Set/Free/Serialize/DeserializeFMUState -> their FMI 2.0 functions
 *
 * What FMI 3.0 adds and these FMUs do not have (other value types, clocks, structural parameters,
 * adjoint derivatives, scheduled execution) is refused with a logged error.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2TypesPlatform.h"
#include "fmi2FunctionTypes.h"
#include "fmi3Functions.h"

/* The FMI 2.0 functions are this file's own (internal linkage: the FMI 3.0 binary exports the
 * FMI 3.0 API only): declared static here, defined by the FMI 2.0 wrapper included below, whose
 * "fmi2Functions.h" is then skipped. */
#define fmi2Functions_h
#define fmi2Version "2.0"
static fmi2GetTypesPlatformTYPE fmi2GetTypesPlatform;
static fmi2GetVersionTYPE fmi2GetVersion;
static fmi2SetDebugLoggingTYPE fmi2SetDebugLogging;
static fmi2InstantiateTYPE fmi2Instantiate;
static fmi2FreeInstanceTYPE fmi2FreeInstance;
static fmi2SetupExperimentTYPE fmi2SetupExperiment;
static fmi2EnterInitializationModeTYPE fmi2EnterInitializationMode;
static fmi2ExitInitializationModeTYPE fmi2ExitInitializationMode;
static fmi2TerminateTYPE fmi2Terminate;
static fmi2ResetTYPE fmi2Reset;
static fmi2GetRealTYPE fmi2GetReal;
static fmi2GetIntegerTYPE fmi2GetInteger;
static fmi2GetBooleanTYPE fmi2GetBoolean;
static fmi2GetStringTYPE fmi2GetString;
static fmi2SetRealTYPE fmi2SetReal;
static fmi2SetIntegerTYPE fmi2SetInteger;
static fmi2SetBooleanTYPE fmi2SetBoolean;
static fmi2SetStringTYPE fmi2SetString;
static fmi2GetFMUstateTYPE fmi2GetFMUstate;
static fmi2SetFMUstateTYPE fmi2SetFMUstate;
static fmi2FreeFMUstateTYPE fmi2FreeFMUstate;
static fmi2SerializedFMUstateSizeTYPE fmi2SerializedFMUstateSize;
static fmi2SerializeFMUstateTYPE fmi2SerializeFMUstate;
static fmi2DeSerializeFMUstateTYPE fmi2DeSerializeFMUstate;
static fmi2GetDirectionalDerivativeTYPE fmi2GetDirectionalDerivative;
static fmi2EnterEventModeTYPE fmi2EnterEventMode;
static fmi2NewDiscreteStatesTYPE fmi2NewDiscreteStates;
static fmi2EnterContinuousTimeModeTYPE fmi2EnterContinuousTimeMode;
static fmi2CompletedIntegratorStepTYPE fmi2CompletedIntegratorStep;
static fmi2SetTimeTYPE fmi2SetTime;
static fmi2SetContinuousStatesTYPE fmi2SetContinuousStates;
static fmi2GetDerivativesTYPE fmi2GetDerivatives;
static fmi2GetEventIndicatorsTYPE fmi2GetEventIndicators;
static fmi2GetContinuousStatesTYPE fmi2GetContinuousStates;
static fmi2GetNominalsOfContinuousStatesTYPE fmi2GetNominalsOfContinuousStates;
static fmi2SetRealInputDerivativesTYPE fmi2SetRealInputDerivatives;
static fmi2GetRealOutputDerivativesTYPE fmi2GetRealOutputDerivatives;
static fmi2DoStepTYPE fmi2DoStep;
static fmi2CancelStepTYPE fmi2CancelStep;
static fmi2GetStatusTYPE fmi2GetStatus;
static fmi2GetRealStatusTYPE fmi2GetRealStatus;
static fmi2GetIntegerStatusTYPE fmi2GetIntegerStatus;
static fmi2GetBooleanStatusTYPE fmi2GetBooleanStatus;
static fmi2GetStringStatusTYPE fmi2GetStringStatus;

#include "fmi3_config.h"
#include FMI2_WRAPPER

#ifndef NO_INTEGER_VARIABLES
static const int INTEGER_IS_ENUMERATION[N_INTEGER] = INTEGER_IS_ENUMERATION_VALUES;
#endif

/* ------------------------------------------------------------------------------------------ */
/* The logger's bridge                                                                         */
/* ------------------------------------------------------------------------------------------ */

/* What an FMI 3.0 instance adds to the FMI 2.0 one: its logger, and the FMI 3.0 function being
 * called (named in the messages). The FMI 2.0 instance holds it as its componentEnvironment. */
typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
    const char *function;
} Bridge;

/* text with every FMI 2.0 function name ("fmi2" and a capital) replaced by function. */
static void rename_functions(const char *text, const char *function, char *out, size_t n) {
    size_t i = 0, j = 0, k;
    while (text[i] != '\0' && j + 1 < n) {
        if (!strncmp(text + i, "fmi2", 4) && text[i + 4] >= 'A' && text[i + 4] <= 'Z') {
            for (k = 0; function[k] != '\0' && j + 1 < n; k++) out[j++] = function[k];
            for (i += 4; (text[i] >= 'A' && text[i] <= 'Z') || (text[i] >= 'a' && text[i] <= 'z'); i++) {}
            continue;
        }
        out[j++] = text[i++];
    }
    out[j] = '\0';
}

/* The FMI 2.0 logger of the core (a printf format: the core doubles every '%'), passed on to the
 * FMI 3.0 one (plain text, no instance name: the environment says which instance). */
static void bridge_logger(fmi2ComponentEnvironment environment, fmi2String instanceName, fmi2Status status,
                          fmi2String category, fmi2String message, ...) {
    const Bridge *b = (const Bridge *)environment;
    char text[1024], renamed[1024];
    va_list args;
    (void)instanceName;
    if (!b || !b->log_message) return;
    va_start(args, message);
    vsnprintf(text, sizeof(text), message, args);
    va_end(args);
    rename_functions(text, b->function, renamed, sizeof(renamed));
    b->log_message(b->environment, (fmi3Status)status, category, renamed);
}

/* The instance, named the caller of what follows; NULL if it is not a live instance. */
static Instance *calling(fmi3Instance instance, const char *function) {
    Instance *m = (Instance *)instance;
    if (!m || m->magic != INSTANCE_MAGIC) return NULL;
    ((Bridge *)m->callbacks.componentEnvironment)->function = function;
    return m;
}

#define CALL(function) (void)calling(instance, function)
/* For what this layer does itself: the instance must be a live one. */
#define ENTER3(function)                        \
    Instance *m = calling(instance, function); \
    if (!m) return fmi3Error

/* ------------------------------------------------------------------------------------------ */
/* Inquire version, logging, creation and destruction                                          */
/* ------------------------------------------------------------------------------------------ */

const char *fmi3GetVersion(void) {
    /* the FMI 2.0 inquiries, which FMI 3.0 does not have */
    (void)fmi2GetTypesPlatform;
    (void)fmi2GetVersion;
    return fmi3Version;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    CALL("fmi3SetDebugLogging");
    return (fmi3Status)fmi2SetDebugLogging(instance, loggingOn ? fmi2True : fmi2False, nCategories, categories);
}

static fmi3Instance instantiate(const char *function, fmi2Type type, fmi3String instanceName,
                                fmi3String instantiationToken, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage) {
    fmi2CallbackFunctions callbacks;
    fmi2Component c;
    Bridge *b;
    if (!logMessage) return NULL;
    b = (Bridge *)calloc(1, sizeof(Bridge));
    if (!b) return NULL;
    b->environment = environment;
    b->log_message = logMessage;
    b->function = function;
    memset(&callbacks, 0, sizeof(callbacks)); /* no memory callbacks in FMI 3.0: the core's calloc and free */
    callbacks.logger = bridge_logger;
    callbacks.componentEnvironment = b;
    c = fmi2Instantiate(instanceName, type, instantiationToken, NULL, &callbacks, fmi2False,
                        loggingOn ? fmi2True : fmi2False);
    if (!c) free(b);
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    (void)visible;
    return instantiate("fmi3InstantiateModelExchange", fmi2ModelExchange, instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed; /* allowed or not, fmi3DoStep never returns early */
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate; /* providesIntermediateUpdate = false: never called */
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: " STRINGIFY(MODEL_IDENTIFIER)
                       " has no event mode (hasEventMode = false): instantiate it with eventModeUsed = false.");
        return NULL;
    }
    return instantiate("fmi3InstantiateCoSimulation", fmi2CoSimulation, instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: " STRINGIFY(MODEL_IDENTIFIER)
                   " does not offer Scheduled Execution.");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *m = calling(instance, "fmi3FreeInstance");
    Bridge *b;
    if (!m) return; /* NULL, or freed already */
    b = (Bridge *)m->callbacks.componentEnvironment;
    fmi2FreeInstance(instance);
    free(b);
}

/* ------------------------------------------------------------------------------------------ */
/* Initialisation, termination, reset                                                          */
/* ------------------------------------------------------------------------------------------ */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    fmi2Status status;
    CALL("fmi3EnterInitializationMode");
    status = fmi2SetupExperiment(instance, toleranceDefined ? fmi2True : fmi2False, tolerance, startTime,
                                 stopTimeDefined ? fmi2True : fmi2False, stopTime);
    if (status > fmi2Warning) return (fmi3Status)status;
    return (fmi3Status)fmi2EnterInitializationMode(instance);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CALL("fmi3ExitInitializationMode");
    return (fmi3Status)fmi2ExitInitializationMode(instance);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    CALL("fmi3EnterEventMode"); /* Model Exchange only: the core refuses it to a Co-Simulation instance */
    return (fmi3Status)fmi2EnterEventMode(instance);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    CALL("fmi3Terminate");
    return (fmi3Status)fmi2Terminate(instance);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    CALL("fmi3Reset");
    return (fmi3Status)fmi2Reset(instance);
}

/* ------------------------------------------------------------------------------------------ */
/* Getting and setting values                                                                  */
/* ------------------------------------------------------------------------------------------ */

/* FMI 3.0 passes the number of values beside the number of value references; for scalars they are equal. */
static int counts_ok(Instance *m, const char *function, size_t nValueReferences, size_t nValues) {
    if (nValues == nValueReferences) return 1;
    LOG_ERROR(m, "%s: %lu values for %lu value references (the variables are scalars).", function,
              (unsigned long)nValues, (unsigned long)nValueReferences);
    return 0;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    size_t i;
    fmi2Status status;
    ENTER3("fmi3GetFloat64");
    if (!counts_ok(m, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences > 0 && (!valueReferences || !values)) return fmi3Error;
    for (i = 0; i < nValueReferences && valueReferences[i] != TIME_VR; i++) {}
    if (i == nValueReferences) return (fmi3Status)fmi2GetReal(instance, valueReferences, nValueReferences, values);
    for (i = 0; i < nValueReferences; i++) { /* the time among them: one by one */
        if (valueReferences[i] == TIME_VR) {
            if ((status = fmi2GetReal(instance, NULL, 0, NULL)) > fmi2Warning) return (fmi3Status)status;
            values[i] = m->s.time;
        } else if ((status = fmi2GetReal(instance, &valueReferences[i], 1, &values[i])) > fmi2Warning) {
            return (fmi3Status)status;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    size_t i;
    ENTER3("fmi3SetFloat64");
    if (!counts_ok(m, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    for (i = 0; valueReferences && i < nValueReferences; i++) {
        if (valueReferences[i] == TIME_VR) {
            LOG_ERROR(m, "fmi3SetFloat64: time is the independent variable and cannot be set.");
            return fmi3Error;
        }
    }
    return (fmi3Status)fmi2SetReal(instance, valueReferences, nValueReferences, values);
}

/* The FMI 2.0 Integer value references of the FMI 3.0 ones, all of them Int32 variables
 * (enumeration 0) or all Enumerations (1); 0 and a logged error for another. */
static int integer_references(Instance *m, const char *function, int enumeration, const fmi3ValueReference vr[],
                              size_t n, fmi2ValueReference *out) {
    size_t i;
    for (i = 0; i < n; i++) {
#ifdef NO_INTEGER_VARIABLES
        (void)enumeration;
        (void)out;
        LOG_ERROR(m, "%s: unknown %s value reference %u.", function, enumeration ? "Enumeration" : "Int32",
                  (unsigned)vr[i]);
        return 0;
#else
        fmi3ValueReference k = vr[i] - INTEGER_VR_BASE;
        if (vr[i] < INTEGER_VR_BASE || k >= N_INTEGER || INTEGER_IS_ENUMERATION[k] != enumeration) {
            LOG_ERROR(m, "%s: unknown %s value reference %u.", function, enumeration ? "Enumeration" : "Int32",
                      (unsigned)vr[i]);
            return 0;
        }
        out[i] = (fmi2ValueReference)k;
#endif
    }
    return 1;
}

/* fmi3GetInt32 and fmi3GetInt64 (Enumerations): the core's fmi2GetInteger on the translated references. */
static fmi3Status get_integers(fmi3Instance instance, const char *function, int enumeration,
                               const fmi3ValueReference vr[], size_t n, fmi3Int32 *v32, fmi3Int64 *v64, size_t nValues) {
    fmi2ValueReference *refs;
    fmi2Integer *values;
    fmi2Status status;
    size_t i;
    ENTER3(function);
    if (!counts_ok(m, function, n, nValues)) return fmi3Error;
    if (n > 0 && (!vr || (!v32 && !v64))) return fmi3Error;
    refs = (fmi2ValueReference *)calloc(n ? n : 1, sizeof(*refs));
    values = (fmi2Integer *)calloc(n ? n : 1, sizeof(*values));
    status = fmi2Error;
    if (!refs || !values) LOG_ERROR(m, "%s: out of memory.", function);
    else if (integer_references(m, function, enumeration, vr, n, refs)) {
        status = fmi2GetInteger(instance, refs, n, values);
        for (i = 0; status <= fmi2Warning && i < n; i++) {
            if (v32) v32[i] = (fmi3Int32)values[i];
            else v64[i] = (fmi3Int64)values[i];
        }
    }
    free(refs);
    free(values);
    return (fmi3Status)status;
}

/* fmi3SetInt32 and fmi3SetInt64 (Enumerations): all checked by the core's fmi2SetInteger before any is set. */
static fmi3Status set_integers(fmi3Instance instance, const char *function, int enumeration,
                               const fmi3ValueReference vr[], size_t n, const fmi3Int32 *v32, const fmi3Int64 *v64,
                               size_t nValues) {
    fmi2ValueReference *refs;
    fmi2Integer *values;
    fmi2Status status;
    size_t i;
    ENTER3(function);
    if (!counts_ok(m, function, n, nValues)) return fmi3Error;
    if (n > 0 && (!vr || (!v32 && !v64))) return fmi3Error;
    refs = (fmi2ValueReference *)calloc(n ? n : 1, sizeof(*refs));
    values = (fmi2Integer *)calloc(n ? n : 1, sizeof(*values));
    status = fmi2Error;
    if (!refs || !values) LOG_ERROR(m, "%s: out of memory.", function);
    else if (integer_references(m, function, enumeration, vr, n, refs)) {
        status = fmi2OK;
        for (i = 0; i < n; i++) {
            if (v64 && (v64[i] < INT32_MIN || v64[i] > INT32_MAX)) {
                LOG_ERROR(m, "%s: the value %lld is not a value of the Enumeration (value reference %u).", function,
                          (long long)v64[i], (unsigned)vr[i]);
                status = fmi2Error;
                break;
            }
            values[i] = v32 ? (fmi2Integer)v32[i] : (fmi2Integer)v64[i];
        }
        if (status == fmi2OK) status = fmi2SetInteger(instance, refs, n, values);
    }
    free(refs);
    free(values);
    return (fmi3Status)status;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    return get_integers(instance, "fmi3GetInt32", 0, valueReferences, nValueReferences, values, NULL, nValues);
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int64 values[], size_t nValues) {
    return get_integers(instance, "fmi3GetInt64", 1, valueReferences, nValueReferences, NULL, values, nValues);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    return set_integers(instance, "fmi3SetInt32", 0, valueReferences, nValueReferences, values, NULL, nValues);
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int64 values[], size_t nValues) {
    return set_integers(instance, "fmi3SetInt64", 1, valueReferences, nValueReferences, NULL, values, nValues);
}

/* The value types these FMUs have no variable of: nothing to get or set, an error for any value reference. */
static fmi3Status no_variables(fmi3Instance instance, const char *function, const char *type, size_t n) {
    ENTER3(function);
    if (n == 0) return fmi3OK;
    LOG_ERROR(m, "%s: " STRINGIFY(MODEL_IDENTIFIER) " has no %s variables.", function, type);
    return fmi3Error;
}

#define NO_VARIABLES(Type, CType, Const)                                                                        \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference valueReferences[],                \
                             size_t nValueReferences, CType values[], size_t nValues) {                        \
        (void)valueReferences; (void)values; (void)nValues;                                                    \
        return no_variables(instance, "fmi3Get" #Type, #Type, nValueReferences);                               \
    }                                                                                                          \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference valueReferences[],                \
                             size_t nValueReferences, Const CType values[], size_t nValues) {                  \
        (void)valueReferences; (void)values; (void)nValues;                                                    \
        return no_variables(instance, "fmi3Set" #Type, #Type, nValueReferences);                               \
    }

NO_VARIABLES(Float32, fmi3Float32, const)
NO_VARIABLES(Int8, fmi3Int8, const)
NO_VARIABLES(UInt8, fmi3UInt8, const)
NO_VARIABLES(Int16, fmi3Int16, const)
NO_VARIABLES(UInt16, fmi3UInt16, const)
NO_VARIABLES(UInt32, fmi3UInt32, const)
NO_VARIABLES(UInt64, fmi3UInt64, const)
NO_VARIABLES(Boolean, fmi3Boolean, const)
NO_VARIABLES(String, fmi3String, const)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    (void)fmi2GetBoolean; (void)fmi2GetString; /* the FMI 2.0 types that are not FMI 3.0's */
    return no_variables(instance, "fmi3GetBinary", "Binary", nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    (void)fmi2SetBoolean; (void)fmi2SetString;
    return no_variables(instance, "fmi3SetBinary", "Binary", nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)valueReferences; (void)values;
    return no_variables(instance, "fmi3GetClock", "Clock", nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)valueReferences; (void)values;
    return no_variables(instance, "fmi3SetClock", "Clock", nValueReferences);
}

/* ------------------------------------------------------------------------------------------ */
/* What these FMUs do not offer                                                                */
/* ------------------------------------------------------------------------------------------ */

static fmi3Status not_offered(fmi3Instance instance, const char *function, const char *why) {
    ENTER3(function);
    LOG_ERROR(m, "%s is not supported: %s.", function, why);
    return fmi3Error;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return not_offered(instance, "fmi3GetNumberOfVariableDependencies",
                       "providesPerElementDependencies = false (the ModelStructure gives the dependencies)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return not_offered(instance, "fmi3GetVariableDependencies",
                       "providesPerElementDependencies = false (the ModelStructure gives the dependencies)");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return not_offered(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives = false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return not_offered(instance, "fmi3EnterConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return not_offered(instance, "fmi3ExitConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return not_offered(instance, "fmi3GetIntervalDecimal", "the FMU has no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return not_offered(instance, "fmi3GetIntervalFraction", "the FMU has no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return not_offered(instance, "fmi3GetShiftDecimal", "the FMU has no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_offered(instance, "fmi3GetShiftFraction", "the FMU has no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return not_offered(instance, "fmi3SetIntervalDecimal", "the FMU has no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_offered(instance, "fmi3SetIntervalFraction", "the FMU has no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return not_offered(instance, "fmi3SetShiftDecimal", "the FMU has no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_offered(instance, "fmi3SetShiftFraction", "the FMU has no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return not_offered(instance, "fmi3EvaluateDiscreteStates", "the FMU has no clocks");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return not_offered(instance, "fmi3ActivateModelPartition", "the FMU does not offer Scheduled Execution");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    /* the FMI 2.0 functions of Co-Simulation that FMI 3.0 does not have */
    (void)fmi2CancelStep; (void)fmi2GetStatus; (void)fmi2GetIntegerStatus; (void)fmi2GetBooleanStatus;
    (void)fmi2GetStringStatus; (void)fmi2SetRealInputDerivatives; (void)fmi2GetRealStatus;
    return not_offered(instance, "fmi3EnterStepMode", "hasEventMode = false: the instance is in step mode after "
                       "fmi3ExitInitializationMode");
}

/* ------------------------------------------------------------------------------------------ */
/* FMU state                                                                                   */
/* ------------------------------------------------------------------------------------------ */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    CALL("fmi3GetFMUState");
    return (fmi3Status)fmi2GetFMUstate(instance, FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    CALL("fmi3SetFMUState");
    return (fmi3Status)fmi2SetFMUstate(instance, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    CALL("fmi3FreeFMUState");
    return (fmi3Status)fmi2FreeFMUstate(instance, FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    CALL("fmi3SerializedFMUStateSize");
    return (fmi3Status)fmi2SerializedFMUstateSize(instance, FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    CALL("fmi3SerializeFMUState");
    return (fmi3Status)fmi2SerializeFMUstate(instance, FMUState, (fmi2Byte *)serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    CALL("fmi3DeserializeFMUState");
    return (fmi3Status)fmi2DeSerializeFMUstate(instance, (const fmi2Byte *)serializedState, size, FMUState);
}

/* ------------------------------------------------------------------------------------------ */
/* Directional derivatives, Co-Simulation                                                      */
/* ------------------------------------------------------------------------------------------ */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    ENTER3("fmi3GetDirectionalDerivative");
    if (nSeed != nKnowns || nSensitivity != nUnknowns) {
        LOG_ERROR(m, "fmi3GetDirectionalDerivative: %lu seeds for %lu knowns, %lu sensitivities for %lu unknowns "
                  "(the variables are scalars).", (unsigned long)nSeed, (unsigned long)nKnowns,
                  (unsigned long)nSensitivity, (unsigned long)nUnknowns);
        return fmi3Error;
    }
    return (fmi3Status)fmi2GetDirectionalDerivative(instance, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    (void)fmi2GetRealOutputDerivatives;
    return not_offered(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *m = calling(instance, "fmi3DoStep");
    fmi2Status status = fmi2DoStep(instance, currentCommunicationPoint, communicationStepSize,
                                   noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime && m) *lastSuccessfulTime = m->s.time;
    return (fmi3Status)status;
}

/* ------------------------------------------------------------------------------------------ */
/* Model Exchange (the core refuses each to a Co-Simulation instance or FMU)                  */
/* ------------------------------------------------------------------------------------------ */

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    fmi2EventInfo info;
    fmi2Status status;
    CALL("fmi3UpdateDiscreteStates");
    memset(&info, 0, sizeof(info));
    status = fmi2NewDiscreteStates(instance, &info);
    if (status > fmi2Warning) return (fmi3Status)status;
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = info.newDiscreteStatesNeeded ? fmi3True : fmi3False;
    if (terminateSimulation) *terminateSimulation = info.terminateSimulation ? fmi3True : fmi3False;
    if (nominalsOfContinuousStatesChanged)
        *nominalsOfContinuousStatesChanged = info.nominalsOfContinuousStatesChanged ? fmi3True : fmi3False;
    if (valuesOfContinuousStatesChanged)
        *valuesOfContinuousStatesChanged = info.valuesOfContinuousStatesChanged ? fmi3True : fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = info.nextEventTimeDefined ? fmi3True : fmi3False;
    if (nextEventTime) *nextEventTime = info.nextEventTime;
    return (fmi3Status)status;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    CALL("fmi3EnterContinuousTimeMode");
    return (fmi3Status)fmi2EnterContinuousTimeMode(instance);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    fmi2Boolean event = fmi2False, terminate = fmi2False;
    fmi2Status status;
    CALL("fmi3CompletedIntegratorStep");
    status = fmi2CompletedIntegratorStep(instance, noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False, &event,
                                         &terminate);
    if (enterEventMode) *enterEventMode = event ? fmi3True : fmi3False;
    if (terminateSimulation) *terminateSimulation = terminate ? fmi3True : fmi3False;
    return (fmi3Status)status;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    CALL("fmi3SetTime");
    return (fmi3Status)fmi2SetTime(instance, time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    CALL("fmi3SetContinuousStates");
    return (fmi3Status)fmi2SetContinuousStates(instance, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    CALL("fmi3GetContinuousStateDerivatives");
    return (fmi3Status)fmi2GetDerivatives(instance, derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    CALL("fmi3GetEventIndicators");
    return (fmi3Status)fmi2GetEventIndicators(instance, eventIndicators, nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    CALL("fmi3GetContinuousStates");
    return (fmi3Status)fmi2GetContinuousStates(instance, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    CALL("fmi3GetNominalsOfContinuousStates");
    return (fmi3Status)fmi2GetNominalsOfContinuousStates(instance, nominals, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    fmi2Status status;
    CALL("fmi3GetNumberOfEventIndicators");
    status = fmi2GetEventIndicators(instance, NULL, 0); /* the core's checks: a Model Exchange instance */
    if (status <= fmi2Warning && nEventIndicators) *nEventIndicators = 0;
    return (fmi3Status)status;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
#ifdef MODEL_EXCHANGE
    double nominals[N_X];
    fmi2Status status;
    CALL("fmi3GetNumberOfContinuousStates");
    status = fmi2GetNominalsOfContinuousStates(instance, nominals, N_X); /* the core's checks */
    if (status <= fmi2Warning && nContinuousStates) *nContinuousStates = N_X;
    return (fmi3Status)status;
#else
    CALL("fmi3GetNumberOfContinuousStates");
    (void)nContinuousStates;
    return (fmi3Status)fmi2GetNominalsOfContinuousStates(instance, NULL, 0); /* refused: not Model Exchange */
#endif
}
