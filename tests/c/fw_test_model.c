/* A tiny model used only to test the shared FMI framework in isolation:
 * y' = k u (so y(t) has a closed form), a step counter, a flag and a string. */
#include <stddef.h>

#include "fmu.h"

typedef struct {
    double k, u, y;
    int n, on;
    char label[FMU_STRLEN];
    double tunable_gain;
} TestData;

static const FmuVar vars[] = {
    { "k", FMU_REAL, CAUS_PARAMETER, VAR_FIXED, offsetof(TestData, k), 2.0, 0, 10, 0, "Pa", "bar", "gain", NULL },
    { "u", FMU_REAL, CAUS_INPUT, VAR_CONTINUOUS, offsetof(TestData, u), 0.0, -100, 100, 0, "m/s", "km/h", "input",
      NULL },
    { "y", FMU_REAL, CAUS_OUTPUT, VAR_CONTINUOUS, offsetof(TestData, y), 0, FMU_NO_MIN, FMU_NO_MAX, 0, "1", NULL,
      "integral of k u", NULL },
    { "n", FMU_INTEGER, CAUS_OUTPUT, VAR_DISCRETE, offsetof(TestData, n), 0, FMU_NO_MIN, FMU_NO_MAX, 0, NULL, NULL,
      "steps taken", NULL },
    { "on", FMU_BOOLEAN, CAUS_PARAMETER, VAR_FIXED, offsetof(TestData, on), 1, 0, 1, 0, NULL, NULL, "integrate", NULL },
    { "label", FMU_STRING, CAUS_PARAMETER, VAR_FIXED, offsetof(TestData, label), 0, 0, 0, 0, NULL, NULL, "a label",
      "a 100% label" },
    { "g", FMU_REAL, CAUS_PARAMETER, VAR_TUNABLE, offsetof(TestData, tunable_gain), 1.0, 0, 5, 0, "1", NULL,
      "tunable output gain", NULL },
};

/* The initial output y(0) = k u(0), visible already in initialization mode. */
static FmuStatus init_outputs(FmuInstance *inst)
{
    TestData *d = fmu_data(inst);
    d->y = d->k * d->u;
    d->n = -1; /* marks that outputs were computed during initialization */
    return FMU_OK;
}

static FmuStatus exit_init(FmuInstance *inst)
{
    TestData *d = fmu_data(inst);
    init_outputs(inst);
    d->n = 0;
    fmu_log(inst, FMU_OK, LOG_EVENTS, "label is '%s'", d->label);
    return FMU_OK;
}

static FmuStatus do_step(FmuInstance *inst, double t, double h)
{
    TestData *d = fmu_data(inst);
    (void)t;
    if (d->on) d->y += d->tunable_gain * d->k * d->u * h;
    d->n++;
    if (d->u > 50) {
        fmu_log(inst, FMU_DISCARD, LOG_STATUS_WARNING, "u = %g > 50: step discarded", d->u);
        return FMU_DISCARD;
    }
    return FMU_OK;
}

const FmuModel fmu_model = {
    .identifier = "FwTest",
    .description = "framework test model",
    .author = "tests",
    .version = "1.0",
    .vars = vars,
    .nvars = sizeof vars / sizeof *vars,
    .data_size = sizeof(TestData),
    .can_handle_variable_step = 1,
    .default_step = 0.001,
    .default_stop = 1.0,
    .exit_init = exit_init,
    .do_step = do_step,
    .init_outputs = init_outputs,
};
