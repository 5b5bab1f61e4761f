/* A test FMU that is slow or hangs on purpose: from time `after` on, every
 * fmi2DoStep sleeps `delay` seconds (a huge delay is a hang inside the FMU call,
 * which no Python-side timeout can interrupt). Used by the sweep timeout tests. */
#define _POSIX_C_SOURCE 199309L
#include <stddef.h>
#include <time.h>

#include "fmu.h"

typedef struct {
    double after, delay, u, y;
} SleepData;

static const FmuVar vars[] = {
    { "after", FMU_REAL, CAUS_PARAMETER, VAR_FIXED, offsetof(SleepData, after), 0.0, 0, 1e6, 0, "s", NULL,
      "time from which each step sleeps", NULL },
    { "delay", FMU_REAL, CAUS_PARAMETER, VAR_FIXED, offsetof(SleepData, delay), 0.0, 0, 1e6, 0, "s", NULL,
      "wall time each step sleeps", NULL },
    { "u", FMU_REAL, CAUS_INPUT, VAR_CONTINUOUS, offsetof(SleepData, u), 0.0, FMU_NO_MIN, FMU_NO_MAX, 0, "m/s", NULL,
      "any signal", NULL },
    { "y", FMU_REAL, CAUS_OUTPUT, VAR_CONTINUOUS, offsetof(SleepData, y), 0.0, FMU_NO_MIN, FMU_NO_MAX, 0, "m/s", NULL,
      "u passed through", NULL },
};

static FmuStatus init_outputs(FmuInstance *inst)
{
    SleepData *d = fmu_data(inst);
    d->y = d->u;
    return FMU_OK;
}

static FmuStatus do_step(FmuInstance *inst, double t, double h)
{
    SleepData *d = fmu_data(inst);
    (void)h;
    if (t >= d->after && d->delay > 0) {
        struct timespec ts;
        ts.tv_sec = (time_t)d->delay;
        ts.tv_nsec = (long)((d->delay - (double)ts.tv_sec) * 1e9);
        while (nanosleep(&ts, &ts) != 0) {}
    }
    d->y = d->u;
    return FMU_OK;
}

/* y is u from initialization on */
static const char *const init_deps[] = { "y u", NULL };

const FmuModel fmu_model = {
    .identifier = "Sleeper",
    .description = "test FMU: sleeps in fmi2DoStep",
    .author = "tests",
    .version = "1.0",
    .vars = vars,
    .nvars = sizeof vars / sizeof *vars,
    .data_size = sizeof(SleepData),
    .can_handle_variable_step = 1,
    .default_step = 0.001,
    .default_stop = 1.0,
    .do_step = do_step,
    .init_outputs = init_outputs,
    .init_dependencies = init_deps,
};
