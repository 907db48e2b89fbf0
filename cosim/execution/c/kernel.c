/* The macro steps of FMU slaves on a bus of doubles: the C stepper of cosim.execution.kernel.
 *
 * The step order is not written here: the Python master computes it once, as a list of
 * operations (cosim/execution/algorithm.py, step_plan), and this kernel carries them out in the
 * order given, as the Python reference loop (cosim/execution/stepper.py) does, with the same IEEE
 * operations and the same FMI calls with the same values, so its results are bit-identical:
 *
 *   OP_CONTROL  the compiled controller (if bound, ctx->control): measurements from the bus, the
 *               reference row of the chunk, its outputs onto the bus (contiguous from
 *               ctx->control_first); without it, Python called the controller before the step
 *   OP_SOURCES  each source copied from its values for the current chunk onto the bus
 *   OP_RECORD   the bus copied into the step's row (the inputs given to each slave follow it)
 *   OP_SET i    slave i's inputs gathered from the bus, recorded, fmi2SetReal
 *   OP_STEP i   fmi2DoStep(t_k, h)
 *   OP_GET i    fmi2GetReal into the bus
 *
 * Step k = k0 + row is at t_k = t0 + k*h (the Python master's operations, so the same bits). With
 * ctx->step_ns > 0 the communication points are whole nanoseconds instead, as libcosim computes
 * them: t_k = (start_ns + k*step_ns)/1e9 and the step size t_{k+1} - t_k, which differs from step
 * to step in its last bits.
 *
 * cosim_macro_step(ctx, row) does one step (the controller, if any, called by Python before it);
 * cosim_run_chunk(ctx, n, &done) does steps 0 .. n-1 of the chunk in one call, the compiled
 * controller included. Both return 0, or the failing FMI status with ctx->failed_slave and
 * ctx->failed_call set. With ctx->timing set, the time spent in the controller and in each
 * slave's calls is summed into ctx->ns (for the benchmark's split).
 *
 * Every call is noted in ctx->where before it is made (the slave, the call's code as in
 * failed_call, the step) and marked returned after (code -1): a supervising process reads there
 * which call a crashed process died in (cosim/execution/calls.py).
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
    size_t applied_first; /* its inputs sit in a recorded row from n_bus + applied_first */
} cosim_slave;

/* The operations of a step plan (cosim/execution/algorithm.py: CONTROL, SOURCES, ... in order). */
enum cosim_op_code { OP_CONTROL, OP_SOURCES, OP_RECORD, OP_SET, OP_STEP, OP_GET };

typedef struct {
    int code;
    int slave; /* for OP_SET, OP_STEP, OP_GET */
} cosim_op;

typedef struct {
    cosim_slave *slaves;
    size_t n_slaves;
    double *bus;
    size_t n_bus;
    double t0;
    double h;
    size_t k0; /* the step of row 0 of the current chunk */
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
    /* the step plan */
    const cosim_op *ops;
    size_t n_ops;
    /* the call under way: [0] slave (-1 the controller), [1] call (-1 none), [2] step */
    volatile long long *where;
} cosim_context;

enum { NO_CALL = -1 };

static void enter(cosim_context *ctx, long long slave, long long call) {
    ctx->where[0] = slave;
    ctx->where[1] = call;
}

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
    enter(ctx, (long long)i, 0);
    status = s->set_real(s->component, s->in_vr, s->n_in, s->in_values);
    ctx->where[1] = NO_CALL;
    if (ctx->timing) ctx->ns[1 + i] += now_ns() - t0;
    return status > FMI2_WARNING ? fail(ctx, i, 0, status) : 0;
}

static int get_outputs(cosim_context *ctx, size_t i) {
    cosim_slave *s = &ctx->slaves[i];
    double t0 = ctx->timing ? now_ns() : 0.0;
    int status;
    enter(ctx, (long long)i, 2);
    status = s->get_real(s->component, s->out_vr, s->n_out, ctx->bus + s->out_first);
    ctx->where[1] = NO_CALL;
    if (ctx->timing) ctx->ns[1 + i] += now_ns() - t0;
    return status > FMI2_WARNING ? fail(ctx, i, 2, status) : 0;
}

static int step(cosim_context *ctx, size_t i, double t, double h) {
    cosim_slave *s = &ctx->slaves[i];
    double t0 = ctx->timing ? now_ns() : 0.0;
    int status;
    enter(ctx, (long long)i, 1);
    status = s->do_step(s->component, t, h, 1);
    ctx->where[1] = NO_CALL;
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
    enter(ctx, -1, 3);
    status = ctx->control(ctx->control_state, t, measured, ctx->reference + 4 * row, ctx->bus + ctx->control_first);
    ctx->where[1] = NO_CALL;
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
    size_t j, i;
    int status = 0;
    ctx->where[2] = (long long)k;
    for (j = 0; j < ctx->n_ops; j++) {
        const cosim_op *op = &ctx->ops[j];
        switch (op->code) {
        case OP_CONTROL:
            if (with_control) status = control(ctx, row, t);
            break;
        case OP_SOURCES:
            for (i = 0; i < ctx->n_sources; i++)
                ctx->bus[ctx->source_index[i]] = ctx->source_values[i * ctx->chunk + row];
            break;
        case OP_RECORD:
            memcpy(record, ctx->bus, ctx->n_bus * sizeof(double));
            break;
        case OP_SET:
            status = set_inputs(ctx, (size_t)op->slave,
                                record + ctx->n_bus + ctx->slaves[op->slave].applied_first);
            break;
        case OP_STEP:
            status = step(ctx, (size_t)op->slave, t, h);
            break;
        case OP_GET:
            status = get_outputs(ctx, (size_t)op->slave);
            break;
        }
        if (status != 0) return status;
    }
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
