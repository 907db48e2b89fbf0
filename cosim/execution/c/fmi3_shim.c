/* The FMI 3.0 Co-Simulation calls in the shape of the C kernel's FMI 2.0 ones (kernel.c's set_real,
 * get_real and do_step function pointers), for cosim.execution.fmi3.FMI3Slave.
 *
 * fmi3SetFloat64/GetFloat64 take the number of values beside the number of value references and
 * fmi3DoStep four output arguments more than fmi2DoStep: each function here is one call of the FMI
 * 3.0 function through the pointers of an Fmi3Slave, which the kernel takes as its "component".
 * The cost is that one extra direct call per FMI call (benchmarks: docs/performance.md). A step that
 * asks for event handling, ends early or asks to terminate, which these FMUs never do and the
 * fixed-step master cannot honour, is an error (3), as a failed fmi2DoStep is. */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef int (*Fmi3SetFloat64)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*Fmi3GetFloat64)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*Fmi3DoStep)(void *, double, double, bool, bool *, bool *, bool *, double *);

typedef struct {
    void *instance;
    Fmi3SetFloat64 set_float64;
    Fmi3GetFloat64 get_float64;
    Fmi3DoStep do_step;
} Fmi3Slave;

int fmi3_shim_set_real(void *slave, const unsigned int *vr, size_t n, const double *values) {
    const Fmi3Slave *s = (const Fmi3Slave *)slave;
    return s->set_float64(s->instance, (const uint32_t *)vr, n, values, n);
}

int fmi3_shim_get_real(void *slave, const unsigned int *vr, size_t n, double *values) {
    const Fmi3Slave *s = (const Fmi3Slave *)slave;
    return s->get_float64(s->instance, (const uint32_t *)vr, n, values, n);
}

int fmi3_shim_do_step(void *slave, double t, double h, int no_set_prior) {
    const Fmi3Slave *s = (const Fmi3Slave *)slave;
    bool event = false, terminate = false, early = false;
    double last = t;
    int status = s->do_step(s->instance, t, h, no_set_prior != 0, &event, &terminate, &early, &last);
    if (status <= 1 && (event || terminate || early)) return 3;
    return status;
}
