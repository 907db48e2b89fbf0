/* A small FMI 2.0 Co-Simulation driver, as a Windows or Linux FMI tool loads an FMU: the same C
 * compiled natively for linux64 (dlopen) and cross-compiled for win64 (LoadLibrary, run under
 * Wine), so that tests/fmu/test_win64.py compares the FMU's two binaries driven the same way.
 *
 * Usage: fmi2_driver LIBRARY GUID RESOURCE_URI PLAN [LIBRARY GUID RESOURCE_URI PLAN ...]
 *
 * For each quadruple: load LIBRARY, fmi2Instantiate (Co-Simulation, GUID, RESOURCE_URI), then run
 * the commands of the text file PLAN, one per line (values as the 16 hex digits of their IEEE 754
 * bits, so that no C library's number parser is involved):
 *   real VR BITS      fmi2SetReal          int VR VALUE     fmi2SetInteger
 *   setup T0_BITS     fmi2SetupExperiment  init             fmi2Enter/ExitInitializationMode
 *   step T_BITS H_BITS  fmi2DoStep         get VR...        fmi2GetReal, printed "o V..."
 *   save / restore    fmi2GetFMUstate / fmi2SetFMUstate (one saved state, freed at the end)
 * and at the end fmi2Terminate, fmi2FreeInstance and unload. It prints "fmu PLAN" first, "s STATUS"
 * after a step that did not return fmi2OK, and every value with %a (exact hexadecimal floats).
 * Exit status: 0 when every plan ran, 1 on a bad command line or plan, 2 when a library or a
 * function cannot be loaded, 3 when an FMI call fails (fmi2Error or worse). */
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
typedef HMODULE library_t;
#define LOAD_LIBRARY(path) LoadLibraryA(path)
#define FREE_LIBRARY(lib) FreeLibrary(lib)
static void (*find_symbol(library_t lib, const char *name))(void) {
    FARPROC p = GetProcAddress(lib, name);
    return (void (*)(void))p;
}
#else
#include <dlfcn.h>
typedef void *library_t;
#define LOAD_LIBRARY(path) dlopen(path, RTLD_NOW | RTLD_LOCAL)
#define FREE_LIBRARY(lib) dlclose(lib)
static void (*find_symbol(library_t lib, const char *name))(void) {
    void *p = dlsym(lib, name);
    void (*f)(void) = NULL;
    if (p) memcpy(&f, &p, sizeof f); /* POSIX: a function's address as a data pointer */
    return f;
}
#endif

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list args;
    (void)env;
    va_start(args, message);
    fprintf(stderr, "log %s %d %s: ", name, (int)status, category);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

static double from_bits(const char *hex) {
    uint64_t bits = (uint64_t)strtoull(hex, NULL, 16);
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

#define LOAD(f)                                                                  \
    f##TYPE *f;                                                                  \
    {                                                                            \
        void (*p_)(void) = find_symbol(lib, #f);                                 \
        if (!p_) { fprintf(stderr, "%s: missing %s\n", library, #f); return 2; } \
        f = (f##TYPE *)p_;                                                       \
    }
#define CALL(call)                                                                          \
    do {                                                                                    \
        fmi2Status s_ = (call);                                                             \
        if (s_ > fmi2Warning) { fprintf(stderr, "%s: %s returned %d\n", plan, #call, s_); return 3; } \
    } while (0)

#define MAX_WORDS 64

static int run(const char *library, const char *guid, const char *resources, const char *plan) {
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2FMUstate state = NULL;
    fmi2Component c;
    char line[4096];
    FILE *f;
    library_t lib = LOAD_LIBRARY(library);
    if (!lib) { fprintf(stderr, "cannot load %s\n", library); return 2; }
    {
        LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2SetReal) LOAD(fmi2SetInteger)
        LOAD(fmi2GetReal) LOAD(fmi2GetFMUstate) LOAD(fmi2SetFMUstate) LOAD(fmi2FreeFMUstate)
        LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
        f = fopen(plan, "r");
        if (!f) { fprintf(stderr, "cannot open %s\n", plan); return 1; }
        c = fmi2Instantiate("driver", fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2False);
        if (!c) { fprintf(stderr, "%s: fmi2Instantiate failed\n", plan); return 3; }
        printf("fmu %s\n", plan);
        while (fgets(line, sizeof line, f)) {
            char *tok[MAX_WORDS];
            int n = 0, k;
            for (tok[0] = strtok(line, " \n"); tok[n] && n < MAX_WORDS - 1; tok[n] = strtok(NULL, " \n")) n++;
            if (n == 0) continue;
            if (tok[n]) { fprintf(stderr, "%s: more than %d words on a line\n", plan, MAX_WORDS - 1); return 1; }
            if (!strcmp(tok[0], "real") && n == 3) {
                fmi2ValueReference vr = (fmi2ValueReference)strtoul(tok[1], NULL, 10);
                fmi2Real x = from_bits(tok[2]);
                CALL(fmi2SetReal(c, &vr, 1, &x));
            } else if (!strcmp(tok[0], "int") && n == 3) {
                fmi2ValueReference vr = (fmi2ValueReference)strtoul(tok[1], NULL, 10);
                fmi2Integer i = (fmi2Integer)strtol(tok[2], NULL, 10);
                CALL(fmi2SetInteger(c, &vr, 1, &i));
            } else if (!strcmp(tok[0], "setup") && n == 2) {
                CALL(fmi2SetupExperiment(c, fmi2False, 0.0, from_bits(tok[1]), fmi2False, 0.0));
            } else if (!strcmp(tok[0], "init") && n == 1) {
                CALL(fmi2EnterInitializationMode(c));
                CALL(fmi2ExitInitializationMode(c));
            } else if (!strcmp(tok[0], "step") && n == 3) {
                fmi2Status s = fmi2DoStep(c, from_bits(tok[1]), from_bits(tok[2]), fmi2True);
                if (s != fmi2OK) printf("s %d\n", (int)s);
                if (s > fmi2Warning) { fprintf(stderr, "%s: fmi2DoStep returned %d\n", plan, (int)s); return 3; }
            } else if (!strcmp(tok[0], "get") && n > 1) {
                fmi2ValueReference vrs[MAX_WORDS];
                fmi2Real values[MAX_WORDS];
                for (k = 1; k < n; k++) vrs[k - 1] = (fmi2ValueReference)strtoul(tok[k], NULL, 10);
                CALL(fmi2GetReal(c, vrs, (size_t)(n - 1), values));
                printf("o");
                for (k = 0; k < n - 1; k++) printf(" %a", values[k]);
                printf("\n");
            } else if (!strcmp(tok[0], "save") && n == 1) {
                CALL(fmi2GetFMUstate(c, &state));
            } else if (!strcmp(tok[0], "restore") && n == 1 && state) {
                CALL(fmi2SetFMUstate(c, state));
            } else {
                fprintf(stderr, "%s: bad command %s\n", plan, tok[0]);
                return 1;
            }
        }
        fclose(f);
        if (state) CALL(fmi2FreeFMUstate(c, &state));
        CALL(fmi2Terminate(c));
        fmi2FreeInstance(c);
    }
    FREE_LIBRARY(lib);
    return 0;
}

int main(int argc, char **argv) {
    int i, status;
    if (argc < 5 || (argc - 1) % 4 != 0) {
        fprintf(stderr, "usage: %s LIBRARY GUID RESOURCE_URI PLAN [LIBRARY GUID RESOURCE_URI PLAN ...]\n", argv[0]);
        return 1;
    }
    for (i = 1; i < argc; i += 4) {
        status = run(argv[i], argv[i + 1], argv[i + 2], argv[i + 3]);
        if (status) return status;
    }
    return 0;
}
