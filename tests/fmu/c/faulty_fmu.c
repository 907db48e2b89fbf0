/* A minimal FMI 2.0 Co-Simulation FMU that misbehaves where it is told to, for the tests of the
 * supervised run (tests/fmu/test_foreign_fmus.py): y = x + t, one Real input and one Real output.
 *
 * Compiled with -DFAULT=<n> and -DFAULT_STEP=<k>:
 *   0 none
 *   1 abort() in fmi2Instantiate
 *   2 a NULL pointer written in fmi2DoStep at step k
 *   3 an endless loop in fmi2DoStep at step k (signals blocked, as a binary's busy loop is deaf to them)
 *   4 abort() in fmi2Terminate
 *   5 a NULL pointer written in fmi2FreeInstance
 *   6 exit(3) in fmi2DoStep at step k
 * and, for tools/adversarial_pass.py:
 *   7 abort() in fmi2DoStep at step k       8 SIGFPE raised in fmi2DoStep at step k
 *   9 fmi2DoStep returns fmi2Error at k    10 fmi2DoStep returns fmi2Fatal at k
 *  11 y = NaN from step k on               12 a NULL pointer written in fmi2SetupExperiment
 *  13 abort() in fmi2EnterInitializationMode 14 abort() in fmi2ExitInitializationMode
 *  15 fmi2Instantiate returns NULL         16 a NULL pointer written in fmi2GetReal at step k
 *  17 a NULL pointer written in fmi2SetReal at step k  18 endless recursion in fmi2DoStep at step k
 *  19 SIGKILL to itself in fmi2DoStep at k 20 exit(0) in fmi2DoStep at step k
 *  21 every file descriptor above 2 closed in fmi2DoStep at step k
 *  22 text on stdout and stderr in every fmi2DoStep  23 fmi2DoStep returns fmi2Discard at k
 *  24 an endless loop in fmi2Terminate (signals blocked)  25 an endless loop in fmi2Instantiate
 *  26 fmi2DoStep returns fmi2Pending at k
 * The FMI types are spelled out here: the test needs no FMI headers.
 */
#include <signal.h>
#include <stdio.h>
#include <unistd.h>
#include <stdlib.h>
#include <string.h>

#ifndef FAULT
#define FAULT 0
#endif
#ifndef FAULT_STEP
#define FAULT_STEP 0
#endif

#define EXPORT __attribute__((visibility("default")))
typedef void *C;
typedef unsigned int VR;

typedef struct {
    double x, y, t;
    long step;
} Instance;

static void hang(void) {
    sigset_t all;
    sigfillset(&all);
    sigprocmask(SIG_BLOCK, &all, NULL);
    for (;;) {
    }
}

static long recurse(long n) {
    volatile char pad[4096];
    pad[0] = (char)n;
    return recurse(n + 1) + pad[0];
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT int fmi2SetDebugLogging(C c, int on, size_t n, const char *const *cats) { return 0; }

EXPORT C fmi2Instantiate(const char *name, int type, const char *guid, const char *location, const void *functions,
                         int visible, int logging) {
    Instance *inst;
    if (FAULT == 1) abort();
    if (FAULT == 15) return NULL;
    if (FAULT == 25) hang();
    inst = calloc(1, sizeof(Instance));
    return inst;
}

EXPORT void fmi2FreeInstance(C c) {
    if (FAULT == 5) *(volatile int *)0 = 1;
    free(c);
}

EXPORT int fmi2SetupExperiment(C c, int tol_defined, double tol, double start, int stop_defined, double stop) {
    if (FAULT == 12) *(volatile int *)0 = 1;
    ((Instance *)c)->t = start;
    return 0;
}
EXPORT int fmi2EnterInitializationMode(C c) {
    if (FAULT == 13) abort();
    return 0;
}
EXPORT int fmi2ExitInitializationMode(C c) {
    if (FAULT == 14) abort();
    return 0;
}
EXPORT int fmi2Terminate(C c) {
    if (FAULT == 4) abort();
    if (FAULT == 24) hang();
    return 0;
}
EXPORT int fmi2Reset(C c) {
    memset(c, 0, sizeof(Instance));
    return 0;
}

EXPORT int fmi2GetReal(C c, const VR *vr, size_t n, double *v) {
    Instance *inst = c;
    size_t i;
    if (FAULT == 16 && inst->step == FAULT_STEP) *(volatile int *)0 = 1;
    for (i = 0; i < n; i++) {
        if (vr[i] == 0) v[i] = inst->x;
        else if (vr[i] == 1) v[i] = inst->y;
        else return 3;
    }
    return 0;
}
EXPORT int fmi2SetReal(C c, const VR *vr, size_t n, const double *v) {
    Instance *inst = c;
    size_t i;
    if (FAULT == 17 && inst->step == FAULT_STEP) *(volatile int *)0 = 1;
    for (i = 0; i < n; i++) {
        if (vr[i] != 0) return 3;
        inst->x = v[i];
    }
    return 0;
}
EXPORT int fmi2GetInteger(C c, const VR *vr, size_t n, int *v) { return n ? 3 : 0; }
EXPORT int fmi2SetInteger(C c, const VR *vr, size_t n, const int *v) { return n ? 3 : 0; }
EXPORT int fmi2GetBoolean(C c, const VR *vr, size_t n, int *v) { return n ? 3 : 0; }
EXPORT int fmi2SetBoolean(C c, const VR *vr, size_t n, const int *v) { return n ? 3 : 0; }
EXPORT int fmi2GetString(C c, const VR *vr, size_t n, const char **v) { return n ? 3 : 0; }
EXPORT int fmi2SetString(C c, const VR *vr, size_t n, const char *const *v) { return n ? 3 : 0; }
EXPORT int fmi2GetFMUstate(C c, void **s) { return 3; }
EXPORT int fmi2SetFMUstate(C c, void *s) { return 3; }
EXPORT int fmi2FreeFMUstate(C c, void **s) { return 3; }
EXPORT int fmi2SerializedFMUstateSize(C c, void *s, size_t *n) { return 3; }
EXPORT int fmi2SerializeFMUstate(C c, void *s, char *b, size_t n) { return 3; }
EXPORT int fmi2DeSerializeFMUstate(C c, const char *b, size_t n, void **s) { return 3; }
EXPORT int fmi2GetDirectionalDerivative(C c, const VR *u, size_t nu, const VR *z, size_t nz, const double *dv,
                                        double *df) { return 3; }
EXPORT int fmi2SetRealInputDerivatives(C c, const VR *vr, size_t n, const int *order, const double *v) { return 3; }
EXPORT int fmi2GetRealOutputDerivatives(C c, const VR *vr, size_t n, const int *order, double *v) { return 3; }

EXPORT int fmi2DoStep(C c, double t, double h, int no_prior) {
    Instance *inst = c;
    if (inst->step == FAULT_STEP) {
        if (FAULT == 2) *(volatile int *)0 = 1;
        if (FAULT == 3) {
            sigset_t all;
            sigfillset(&all);
            sigprocmask(SIG_BLOCK, &all, NULL);
            for (;;) {
            }
        }
        if (FAULT == 6) exit(3);
        if (FAULT == 7) abort();
        if (FAULT == 8) raise(SIGFPE);
        if (FAULT == 9) return 3;
        if (FAULT == 10) return 4;
        if (FAULT == 18) return (int)recurse(0);
        if (FAULT == 19) kill(getpid(), SIGKILL);
        if (FAULT == 20) exit(0);
        if (FAULT == 21) {
            int fd;
            for (fd = 3; fd < 4096; fd++) close(fd);
        }
        if (FAULT == 23) return 2;
        if (FAULT == 26) return 5;
    }
    if (FAULT == 22) {
        printf("faulty: stepping at %g\n", t);
        fprintf(stderr, "faulty: a line of its own on stderr\n");
    }
    inst->step++;
    inst->t = t + h;
    inst->y = inst->x + inst->t;
    if (FAULT == 11 && inst->step > FAULT_STEP) inst->y = 0.0 / 0.0;
    return 0;
}
EXPORT int fmi2CancelStep(C c) { return 3; }
EXPORT int fmi2GetStatus(C c, int kind, int *v) { return 3; }
EXPORT int fmi2GetRealStatus(C c, int kind, double *v) { return 3; }
EXPORT int fmi2GetIntegerStatus(C c, int kind, int *v) { return 3; }
EXPORT int fmi2GetBooleanStatus(C c, int kind, int *v) { return 3; }
EXPORT int fmi2GetStringStatus(C c, int kind, const char **v) { return 3; }
