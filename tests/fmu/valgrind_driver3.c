/* The FMI 3.0 twin of valgrind_driver.c: dlopen an FMI 3.0 FMU binary and run instantiate /
 * initialise / step / get / FMU state / serialize / refusals / reset / free cycles through the FMI
 * 3.0 entry layer (fmu_plant/c/fmi3_wrapper.c) and, where the FMU offers it, Model Exchange.
 * FMI 3.0 has no memory callbacks: the memory of a freed instance is given back at once, so,
 * unlike the FMI 2.0 driver, this one does not call a freed instance (that would be a read of freed
 * memory, the importer's error). Usage: valgrind_driver3 LIBRARY.so TOKEN INPUT_VR N_FLOAT64
 * (value references 0 .. N_FLOAT64-1 are the Float64 variables, N_FLOAT64 is time). */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi3Functions.h"

static int n_messages;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)status; (void)category;
    if (message && message[0]) n_messages++;
}

#define LOAD(f) f##TYPE *f = (f##TYPE *)dlsym(lib, #f); if (!f) { fprintf(stderr, "missing %s\n", #f); return 2; }
#define CHECK(call, expected) if ((call) != (expected)) { fprintf(stderr, "line %d: %s\n", __LINE__, #call); return 3; }
#define CHECK_OK(call) if ((call) > fmi3Warning) { fprintf(stderr, "line %d: %s\n", __LINE__, #call); return 3; }

int main(int argc, char **argv) {
    void *lib;
    fmi3ValueReference input, vrs[65], time_vr;
    size_t n_real, i;
    int cycle, k;
    if (argc != 5) return 1;
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    input = (fmi3ValueReference)atoi(argv[3]);
    n_real = (size_t)atoi(argv[4]);
    if (n_real > 64) return 1;
    for (i = 0; i <= n_real; i++) vrs[i] = (fmi3ValueReference)i; /* the Float64 variables and time */
    time_vr = (fmi3ValueReference)n_real;
    {
        LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3InstantiateModelExchange) LOAD(fmi3EnterInitializationMode)
        LOAD(fmi3ExitInitializationMode) LOAD(fmi3DoStep) LOAD(fmi3SetFloat64) LOAD(fmi3GetFloat64)
        LOAD(fmi3GetInt32) LOAD(fmi3GetInt64) LOAD(fmi3GetBoolean)
        LOAD(fmi3GetFMUState) LOAD(fmi3SetFMUState) LOAD(fmi3FreeFMUState) LOAD(fmi3SerializedFMUStateSize)
        LOAD(fmi3SerializeFMUState) LOAD(fmi3DeserializeFMUState) LOAD(fmi3Reset) LOAD(fmi3Terminate)
        LOAD(fmi3FreeInstance) LOAD(fmi3EnterContinuousTimeMode) LOAD(fmi3SetContinuousStates)
        LOAD(fmi3GetContinuousStates) LOAD(fmi3GetContinuousStateDerivatives) LOAD(fmi3CompletedIntegratorStep)
        LOAD(fmi3SetTime) LOAD(fmi3GetDirectionalDerivative) LOAD(fmi3UpdateDiscreteStates)
        LOAD(fmi3GetNumberOfContinuousStates) LOAD(fmi3EnterConfigurationMode)
        for (cycle = 0; cycle < 3; cycle++) {
            fmi3Float64 values[65], value = 0.0, t = 0.0, nan = NAN, last = -1.0;
            fmi3Int32 i32;
            fmi3Int64 i64;
            fmi3Boolean b, event, stop, early;
            fmi3FMUState state = NULL, restored = NULL;
            size_t size = 0;
            fmi3Byte *buffer;
            fmi3Instance c = fmi3InstantiateCoSimulation("valgrind", argv[2], "", fmi3False, fmi3False, fmi3False,
                                                         fmi3False, NULL, 0, NULL, logger, NULL);
            if (!c) { fprintf(stderr, "instantiate failed\n"); return 4; }
            CHECK(fmi3DoStep(c, 0.0, 2e-4, fmi3True, &event, &stop, &early, &last), fmi3Error) /* not initialised */
            CHECK(fmi3EnterConfigurationMode(c), fmi3Error)
            CHECK(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK)
            CHECK(fmi3GetFloat64(c, vrs, n_real + 1, values, n_real + 1), fmi3OK)
            CHECK(fmi3GetFloat64(c, vrs, n_real, values, n_real + 1), fmi3Error) /* values and references differ */
            CHECK_OK(fmi3ExitInitializationMode(c))
            for (k = 0; k < 200; k++) {
                value = 3.0 * sin(0.01 * k);
                CHECK(fmi3SetFloat64(c, &input, 1, &value, 1), fmi3OK)
                CHECK_OK(fmi3DoStep(c, t, 2e-4, fmi3True, &event, &stop, &early, &last))
                t = (k + 1) * 2e-4;
                CHECK(fmi3GetFloat64(c, vrs, n_real + 1, values, n_real + 1), fmi3OK)
                if (values[n_real] != last || fabs(last - t) > 1e-12) { /* time: the FMU's, t0 + n*h or a sum */
                    fprintf(stderr, "time %.17g, lastSuccessfulTime %.17g, expected %.17g\n", values[n_real], last, t);
                    return 3;
                }
            }
            CHECK(fmi3SetFloat64(c, &time_vr, 1, &value, 1), fmi3Error)
            CHECK(fmi3GetInt32(c, &time_vr, 1, &i32, 1), fmi3Error)
            CHECK(fmi3GetInt64(c, &input, 1, &i64, 1), fmi3Error)
            CHECK(fmi3GetBoolean(c, &input, 1, &b, 1), fmi3Error)
            CHECK(fmi3GetFMUState(c, &state), fmi3OK)
            CHECK(fmi3SerializedFMUStateSize(c, state, &size), fmi3OK)
            buffer = (fmi3Byte *)malloc(size);
            CHECK(fmi3SerializeFMUState(c, state, buffer, size), fmi3OK)
            CHECK(fmi3DeserializeFMUState(c, buffer, size, &restored), fmi3OK)
            CHECK(fmi3DeserializeFMUState(c, buffer, size - 1, &restored), fmi3Error)
            buffer[0] ^= 1; /* not a state of this FMU */
            CHECK(fmi3DeserializeFMUState(c, buffer, size, &restored), fmi3Error)
            CHECK(fmi3SetFMUState(c, restored), fmi3OK)
            free(buffer);
            CHECK(fmi3SetFloat64(c, &input, 1, &nan, 1), fmi3Error)
            CHECK(fmi3DoStep(c, t + 1.0, 2e-4, fmi3True, &event, &stop, &early, &last), fmi3Error)
            CHECK_OK(fmi3DoStep(c, t, 1e-3, fmi3True, &event, &stop, &early, &last))
            CHECK(fmi3UpdateDiscreteStates(c, &b, &b, &b, &b, &b, &value), fmi3Error) /* Model Exchange's */
            CHECK(fmi3FreeFMUState(c, &state), fmi3OK)
            CHECK(fmi3FreeFMUState(c, &restored), fmi3OK)
            CHECK(fmi3Reset(c), fmi3OK)
            CHECK(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK)
            CHECK_OK(fmi3ExitInitializationMode(c))
            CHECK_OK(fmi3DoStep(c, 0.0, 2e-4, fmi3True, &event, &stop, &early, &last))
            CHECK(fmi3Terminate(c), fmi3OK)
            CHECK(fmi3DoStep(c, 2e-4, 2e-4, fmi3True, &event, &stop, &early, &last), fmi3Error) /* terminated */
            fmi3FreeInstance(c);
        }
        if (fmi3InstantiateCoSimulation("valgrind", "{wrong token}", "", fmi3False, fmi3False, fmi3False, fmi3False,
                                        NULL, 0, NULL, logger, NULL) != NULL) {
            fprintf(stderr, "a wrong token was accepted\n");
            return 3;
        }
        /* Model Exchange, where the FMU offers it: explicit Euler over the FMU's derivatives */
        {
            fmi3Float64 x[64], dx[64], dd[64], seed = 1.0, next_time;
            fmi3Boolean event, stop, b1, b2, b3, defined;
            size_t nx = 0;
            fmi3Instance c = fmi3InstantiateModelExchange("valgrind-me", argv[2], "", fmi3False, fmi3False, NULL,
                                                          logger);
            if (c) {
                fmi3Float64 last;
                CHECK(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK)
                CHECK_OK(fmi3ExitInitializationMode(c))
                CHECK(fmi3UpdateDiscreteStates(c, &b1, &stop, &b2, &b3, &defined, &next_time), fmi3OK)
                CHECK(fmi3EnterContinuousTimeMode(c), fmi3OK)
                CHECK(fmi3GetNumberOfContinuousStates(c, &nx), fmi3OK)
                if (nx == 0 || nx > 64) { fprintf(stderr, "%lu states\n", (unsigned long)nx); return 5; }
                CHECK(fmi3GetContinuousStates(c, x, nx), fmi3OK)
                for (k = 0; k < 100; k++) {
                    CHECK(fmi3SetTime(c, k * 1e-5), fmi3OK)
                    CHECK(fmi3GetContinuousStateDerivatives(c, dx, nx), fmi3OK)
                    for (i = 0; i < nx; i++) x[i] += 1e-5 * dx[i];
                    CHECK(fmi3SetContinuousStates(c, x, nx), fmi3OK)
                    CHECK_OK(fmi3CompletedIntegratorStep(c, fmi3True, &event, &stop))
                }
                CHECK(fmi3GetContinuousStateDerivatives(c, dx, nx + 1), fmi3Error)
                /* the unknowns include parameters, which have no derivative: refused */
                CHECK(fmi3GetDirectionalDerivative(c, vrs, n_real, &input, 1, &seed, 1, dd, n_real), fmi3Error)
                CHECK(fmi3GetDirectionalDerivative(c, vrs, 1, &input, 1, &seed, 2, dd, 1), fmi3Error)
                CHECK(fmi3DoStep(c, 0.0, 1e-3, fmi3True, &event, &stop, &b1, &last), fmi3Error) /* Co-Simulation's */
                CHECK(fmi3Terminate(c), fmi3OK)
                fmi3FreeInstance(c);
                printf("model exchange ");
            }
        }
    }
    dlclose(lib);
    if (n_messages == 0) { fprintf(stderr, "the refusals logged nothing\n"); return 6; }
    printf("ok\n");
    return 0;
}
