/* A small FMI 2.0 Co-Simulation FMU for the tests of the master (tests/fmu/toys.py).
 *
 * The variables are four arrays by type, indexed by value reference: r (Real), i (Integer and
 * Enumeration), b (Boolean), s (String). What a model computes is two functions of toy_model.c,
 * which tests/fmu/toys.py writes with toy_config.h (the sizes, the GUID, the start values):
 *
 *   calc(m)          the outputs at the current time from the inputs and the state (the direct
 *                    feedthrough), called after every fmi2Set* and before every fmi2Get*
 *   step(m, t, h)    the state from t to t + h; returns an fmi2Status; fmi2Discard with
 *                    m->terminated set is "the model ended itself"
 */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "toy_config.h"

#define STRING_LEN 64

typedef struct {
    double r[NR + 1];
    int i[NI + 1];
    int b[NB + 1];
    char s[NS + 1][STRING_LEN];
    double time;
    int terminated;
    long steps;
    const fmi2CallbackFunctions *cb;
} Model;

#include "toy_model.c"

static void start(Model *m) {
    size_t k;
    for (k = 0; k < NR; k++) m->r[k] = R_START[k];
    for (k = 0; k < NI; k++) m->i[k] = I_START[k];
    for (k = 0; k < NB; k++) m->b[k] = B_START[k];
    for (k = 0; k < NS; k++) {
        strncpy(m->s[k], S_START[k], STRING_LEN - 1);
        m->s[k][STRING_LEN - 1] = 0;
    }
    m->time = 0.0;
    m->terminated = 0;
    m->steps = 0;
}

#define BAD_VR(n) for (k = 0; k < nvr; k++) if (vr[k] >= (n)) return fmi2Error

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    Model *m;
    (void)name; (void)location; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || strcmp(guid, GUID) != 0) return NULL;
    m = calloc(1, sizeof(Model));
    if (m == NULL) return NULL;
    m->cb = cb;
    start(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_on, fmi2Real tol, fmi2Real t0, fmi2Boolean stop_on,
                               fmi2Real stop) {
    (void)tol_on; (void)tol; (void)stop_on; (void)stop;
    ((Model *)c)->time = t0;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { calc((Model *)c); return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { start((Model *)c); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real v[]) {
    Model *m = c; size_t k;
    BAD_VR(NR);
    calc(m);
    for (k = 0; k < nvr; k++) v[k] = m->r[vr[k]];
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer v[]) {
    Model *m = c; size_t k;
    BAD_VR(NI);
    calc(m);
    for (k = 0; k < nvr; k++) v[k] = m->i[vr[k]];
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean v[]) {
    Model *m = c; size_t k;
    BAD_VR(NB);
    calc(m);
    for (k = 0; k < nvr; k++) v[k] = m->b[vr[k]];
    return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String v[]) {
    Model *m = c; size_t k;
    BAD_VR(NS);
    calc(m);
    for (k = 0; k < nvr; k++) v[k] = m->s[vr[k]];
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real v[]) {
    Model *m = c; size_t k;
    BAD_VR(NR);
    for (k = 0; k < nvr; k++) m->r[vr[k]] = v[k];
    calc(m);
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer v[]) {
    Model *m = c; size_t k;
    BAD_VR(NI);
    for (k = 0; k < nvr; k++) m->i[vr[k]] = v[k];
    calc(m);
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean v[]) {
    Model *m = c; size_t k;
    BAD_VR(NB);
    for (k = 0; k < nvr; k++) m->b[vr[k]] = v[k] ? 1 : 0;
    calc(m);
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String v[]) {
    Model *m = c; size_t k;
    BAD_VR(NS);
    for (k = 0; k < nvr; k++) {
        strncpy(m->s[vr[k]], v[k] ? v[k] : "", STRING_LEN - 1);
        m->s[vr[k]][STRING_LEN - 1] = 0;
    }
    calc(m);
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s; (void)n; return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)v; return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real v[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)v; return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    Model *m = c;
    fmi2Status status;
    (void)no_set_prior;
    if (m->terminated) return fmi2Error;
    status = (fmi2Status)step(m, t, h);
    if (status == fmi2OK || status == fmi2Warning) {
        m->time = t + h;
        m->steps++;
    }
    calc(m);
    return status;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((Model *)c)->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (s != fmi2Terminated) return fmi2Discard;
    *v = ((Model *)c)->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
