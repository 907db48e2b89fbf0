/* A tiny FMI 2.0 CS driver for the valgrind test: dlopen an FMU binary and run
 * instantiate / setup / step / get / FMU state / serialize / refusals / reset / free cycles.
 * Usage: valgrind_driver LIBRARY.so GUID INPUT_VR N_REAL */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message;
}

#define LOAD(f) f##TYPE *f = (f##TYPE *)dlsym(lib, #f); if (!f) { fprintf(stderr, "missing %s\n", #f); return 2; }
#define CHECK(call, expected) if ((call) != (expected)) { fprintf(stderr, "line %d: %s\n", __LINE__, #call); return 3; }

int main(int argc, char **argv) {
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference input, vrs[64];
    size_t n_real, i;
    int cycle, k;
    if (argc != 5) return 1;
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    input = (fmi2ValueReference)atoi(argv[3]);
    n_real = (size_t)atoi(argv[4]);
    if (n_real > 64) return 1;
    for (i = 0; i < n_real; i++) vrs[i] = (fmi2ValueReference)i;
    {
        LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2SetReal) LOAD(fmi2GetReal)
        LOAD(fmi2GetFMUstate) LOAD(fmi2SetFMUstate) LOAD(fmi2FreeFMUstate) LOAD(fmi2SerializedFMUstateSize)
        LOAD(fmi2SerializeFMUstate) LOAD(fmi2DeSerializeFMUstate) LOAD(fmi2Reset) LOAD(fmi2Terminate)
        LOAD(fmi2FreeInstance)
        for (cycle = 0; cycle < 3; cycle++) {
            fmi2Real values[64], value, t = 0.0, nan = NAN;
            fmi2FMUstate state = NULL, restored = NULL;
            size_t size = 0;
            fmi2Byte *buffer;
            fmi2Component c = fmi2Instantiate("valgrind", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
            if (!c) { fprintf(stderr, "instantiate failed\n"); return 4; }
            CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK)
            CHECK(fmi2EnterInitializationMode(c), fmi2OK)
            CHECK(fmi2GetReal(c, vrs, n_real, values), fmi2OK)
            CHECK(fmi2ExitInitializationMode(c), fmi2OK)
            for (k = 0; k < 200; k++) {
                value = 3.0 * sin(0.01 * k);
                CHECK(fmi2SetReal(c, &input, 1, &value), fmi2OK)
                CHECK(fmi2DoStep(c, t, 2e-4, fmi2True), fmi2OK)
                t = (k + 1) * 2e-4;
                CHECK(fmi2GetReal(c, vrs, n_real, values), fmi2OK)
            }
            CHECK(fmi2GetFMUstate(c, &state), fmi2OK)
            CHECK(fmi2SerializedFMUstateSize(c, state, &size), fmi2OK)
            buffer = (fmi2Byte *)malloc(size);
            CHECK(fmi2SerializeFMUstate(c, state, buffer, size), fmi2OK)
            CHECK(fmi2DeSerializeFMUstate(c, buffer, size, &restored), fmi2OK)
            CHECK(fmi2DeSerializeFMUstate(c, buffer, size - 1, &restored), fmi2Error)
            CHECK(fmi2SetFMUstate(c, restored), fmi2OK)
            free(buffer);
            CHECK(fmi2SetReal(c, &input, 1, &nan), fmi2Error)
            CHECK(fmi2DoStep(c, t + 1.0, 2e-4, fmi2True), fmi2Error)
            CHECK(fmi2DoStep(c, t, 1e-3, fmi2True), fmi2OK)
            CHECK(fmi2FreeFMUstate(c, &state), fmi2OK)
            CHECK(fmi2FreeFMUstate(c, &restored), fmi2OK)
            CHECK(fmi2Reset(c), fmi2OK)
            CHECK(fmi2EnterInitializationMode(c), fmi2OK)
            CHECK(fmi2ExitInitializationMode(c), fmi2OK)
            CHECK(fmi2DoStep(c, 0.0, 2e-4, fmi2True), fmi2OK)
            CHECK(fmi2Terminate(c), fmi2OK)
            fmi2FreeInstance(c);
        }
    }
    dlclose(lib);
    printf("ok\n");
    return 0;
}
