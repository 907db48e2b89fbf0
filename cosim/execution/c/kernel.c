/* One macro step of FMU slaves on a bus of doubles: the per-step part of cosim.execution.master, in C.
 *
 * The Python master computes the controller's command at t_k, writes it on the bus, then calls
 * cosim_macro_step(ctx, row) for step k = k0 + row, at t_k = t0 + k*h (the same IEEE operations
 * as the Python master's, so the same bits). With ctx->step_ns > 0 the communication points are
 * whole nanoseconds instead, as libcosim computes them: t_k = (start_ns + k*step_ns)/1e9 and the
 * step size t_{k+1} - t_k, which differs from step to step in its last bits. This function does exactly what Master._loop does for FMU
 * slaves, in the same order and with the same values, so its results are bit-identical:
 *
 *   Gauss-Seidel: row <- bus (the bus at t_k); for each slave in order: gather its inputs from
 *                 the bus, fmi2SetReal, fmi2DoStep(t, h), fmi2GetReal into the bus.
 *   Jacobi:       for each slave: gather, fmi2SetReal, fmi2GetReal (outputs at t_k with direct
 *                 feedthrough); row <- bus; every slave fmi2DoStep; every slave fmi2GetReal.
 *
 * Before that, each source (a signal given per sample, such as F_ref) is copied from its values
 * for the current chunk onto the bus. The recorded row is the bus at t_k followed by the inputs
 * given to each slave (flattened).
 * It returns 0, or the failing FMI status with ctx->failed_slave and ctx->failed_call set.
 *
 * cosim_run_chunk(ctx, n, &done) does steps 0 .. n-1 of the chunk in one call and,
 * when the controller is compiled (ctx->control set, see controller/native.py), calls it at each
 * step between the sources and the slaves, as the Python master calls Controller.step: it reads
 * the measurements from the bus and the reference row of the chunk, and writes its outputs on
 * the bus (contiguous from ctx->control_first). With ctx->timing set, the time spent in the
 * controller and in each slave's calls is summed into ctx->ns (for the benchmark's split).
 */
#define _POSIX_C_SOURCE 199309L
#include <stddef.h>
#include <string.h>
#include <time.h>

typedef int (*set_real_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*get_real_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*do_step_fn)(void *, double, double, int);
typedef int (*control_fn)(void *, double, const double *, const double *, double *);

typedef struct {
    void *component;
    set_real_fn set_real;
    get_real_fn get_real;
    do_step_fn do_step;
    size_t n_in;
    const unsigned int *in_vr;
    const size_t *in_src; /* bus index feeding each input */
    double *in_values;    /* n_in scratch values */
    size_t n_out;
    const unsigned int *out_vr;
    size_t out_first; /* the outputs sit contiguously on the bus from here */
} cosim_slave;

typedef struct {
    cosim_slave *slaves;
    size_t n_slaves;
    double *bus;
    size_t n_bus;
    double t0;
    double h;
    size_t k0; /* the step of row 0 of the current chunk */
    int jacobi;
    double *rows;   /* recorded rows, row_len doubles each */
    size_t row_len; /* n_bus + total number of inputs */
    size_t n_sources;
    const size_t *source_index;  /* bus index of each source */
    const double *source_values; /* n_sources x chunk values, one row per source */
    size_t chunk;
    int failed_slave;
    int failed_call; /* 0 set, 1 step, 2 get, 3 the controller (failed_slave = -1) */
    /* the compiled controller, or NULL */
    control_fn control;
    void *control_state;
    const size_t *measured_index; /* bus index of y, v, a, p_P, p_N */
    const double *reference;      /* chunk x 4 values: y_ref and its derivatives, row by row */
    size_t control_first;         /* the controller's 6 outputs sit on the bus from here */
    /* timing: if set, nanoseconds summed per part: [0] controller, [1 + i] slave i */
    int timing;
    double *ns;
    /* the nanosecond time grid, when step_ns > 0 */
    long long start_ns;
    long long step_ns;
} cosim_context;

enum { FMI2_WARNING = 1 };

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int fail(cosim_context *ctx, size_t slave, int call, int status) {
    ctx->failed_slave = (int)slave;
    ctx->failed_call = call;
    return status;
}

static int set_inputs(cosim_context *ctx, size_t i, double *applied) {
    cosim_slave *s = &ctx->slaves[i];
    size_t j;
    int status;
    double t0 = ctx->timing ? now_ns() : 0.0;
    for (j = 0; j < s->n_in; j++) {
        s->in_values[j] = ctx->bus[s->in_src[j]];
        applied[j] = s->in_values[j];
    }
    status = s->set_real(s->component, s->in_vr, s->n_in, s->in_values);
    if (ctx->timing) ctx->ns[1 + i] += now_ns() - t0;
    return status > FMI2_WARNING ? fail(ctx, i, 0, status) : 0;
}

static int get_outputs(cosim_context *ctx, size_t i) {
    cosim_slave *s = &ctx->slaves[i];
    double t0 = ctx->timing ? now_ns() : 0.0;
    int status = s->get_real(s->component, s->out_vr, s->n_out, ctx->bus + s->out_first);
    if (ctx->timing) ctx->ns[1 + i] += now_ns() - t0;
    return status > FMI2_WARNING ? fail(ctx, i, 2, status) : 0;
}

static int step(cosim_context *ctx, size_t i, double t, double h) {
    cosim_slave *s = &ctx->slaves[i];
    double t0 = ctx->timing ? now_ns() : 0.0;
    int status = s->do_step(s->component, t, h, 1);
    if (ctx->timing) ctx->ns[1 + i] += now_ns() - t0;
    return status > FMI2_WARNING ? fail(ctx, i, 1, status) : 0;
}

/* The compiled controller at step `row` of the chunk: measurements from the bus, outputs onto it.
 * A non-zero status from it stops the run (failed_slave = -1, failed_call = 3). */
static int control(cosim_context *ctx, size_t row, double t) {
    double measured[5];
    size_t j;
    int status;
    double t0 = ctx->timing ? now_ns() : 0.0;
    for (j = 0; j < 5; j++) measured[j] = ctx->bus[ctx->measured_index[j]];
    status = ctx->control(ctx->control_state, t, measured, ctx->reference + 4 * row, ctx->bus + ctx->control_first);
    if (ctx->timing) ctx->ns[0] += now_ns() - t0;
    if (status != 0) {
        ctx->failed_slave = -1;
        ctx->failed_call = 3;
    }
    return status;
}

/* The communication point t_k (see the top of the file). */
static double time_of(const cosim_context *ctx, size_t k) {
    if (ctx->step_ns > 0) return (double)(ctx->start_ns + (long long)k * ctx->step_ns) / 1e9;
    return ctx->t0 + (double)k * ctx->h;
}

static int macro_step(cosim_context *ctx, size_t row, int with_control) {
    size_t k = ctx->k0 + row;
    double t = time_of(ctx, k);
    double h = ctx->step_ns > 0 ? time_of(ctx, k + 1) - t : ctx->h;
    double *record = ctx->rows + row * ctx->row_len;
    double *applied = record + ctx->n_bus;
    size_t i;
    int status;
    for (i = 0; i < ctx->n_sources; i++)
        ctx->bus[ctx->source_index[i]] = ctx->source_values[i * ctx->chunk + row];
    if (with_control && (status = control(ctx, row, t)) != 0) return status;
    if (!ctx->jacobi) {
        memcpy(record, ctx->bus, ctx->n_bus * sizeof(double));
        for (i = 0; i < ctx->n_slaves; i++) {
            if ((status = set_inputs(ctx, i, applied)) != 0) return status;
            applied += ctx->slaves[i].n_in;
            if ((status = step(ctx, i, t, h)) != 0) return status;
            if ((status = get_outputs(ctx, i)) != 0) return status;
        }
        return 0;
    }
    for (i = 0; i < ctx->n_slaves; i++) {
        if ((status = set_inputs(ctx, i, applied)) != 0) return status;
        applied += ctx->slaves[i].n_in;
        if ((status = get_outputs(ctx, i)) != 0) return status;
    }
    memcpy(record, ctx->bus, ctx->n_bus * sizeof(double));
    for (i = 0; i < ctx->n_slaves; i++)
        if ((status = step(ctx, i, t, h)) != 0) return status;
    for (i = 0; i < ctx->n_slaves; i++)
        if ((status = get_outputs(ctx, i)) != 0) return status;
    return 0;
}

/* One macro step; the controller (if any) was called by Python and its command is on the bus. */
int cosim_macro_step(cosim_context *ctx, size_t row) { return macro_step(ctx, row, 0); }

/* Steps 0 .. n-1 of the chunk with the compiled controller (if ctx->control is set); *done
 * receives the number of steps completed. Returns 0 or the failing status. */
int cosim_run_chunk(cosim_context *ctx, size_t n, size_t *done) {
    size_t row;
    int status;
    for (row = 0; row < n; row++) {
        if ((status = macro_step(ctx, row, ctx->control != NULL)) != 0) {
            *done = row;
            return status;
        }
    }
    *done = n;
    return 0;
}
