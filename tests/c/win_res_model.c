/* Test model for resource-location handling on both platforms: at
 * initialization it reads one number from a file in the FMU's resources/
 * folder (the path the framework derived from fmuResourceLocation), so a
 * wrongly decoded URI shows up as an initialization error naming the path. */
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu.h"

typedef struct {
    char file[FMU_STRLEN];
    double value, rate, y;
    int path_len;
} ResData;

static const FmuVar vars[] = {
    { "file", FMU_STRING, CAUS_PARAMETER, VAR_FIXED, offsetof(ResData, file), 0, 0, 0, 0, NULL, NULL,
      "file in resources/ holding one number", "value.txt" },
    { "value", FMU_REAL, CAUS_OUTPUT, VAR_DISCRETE, offsetof(ResData, value), 0, FMU_NO_MIN, FMU_NO_MAX, 0, "1", NULL,
      "number read from the file", NULL },
    { "rate", FMU_REAL, CAUS_INPUT, VAR_CONTINUOUS, offsetof(ResData, rate), 1.0, FMU_NO_MIN, FMU_NO_MAX, 0, "1", NULL,
      "input multiplying value", NULL },
    { "y", FMU_REAL, CAUS_OUTPUT, VAR_CONTINUOUS, offsetof(ResData, y), 0, FMU_NO_MIN, FMU_NO_MAX, 0, "1", NULL,
      "integral of value * rate", NULL },
    { "path_len", FMU_INTEGER, CAUS_OUTPUT, VAR_DISCRETE, offsetof(ResData, path_len), 0, FMU_NO_MIN, FMU_NO_MAX, 0,
      NULL, NULL, "length of the resolved resource path", NULL },
};

static FmuStatus exit_init(FmuInstance *inst)
{
    ResData *d = fmu_data(inst);
    const char *dir = fmu_view(inst)->resource_dir;
    char path[2 * FMU_STRLEN], line[256], *end;
    FILE *f;
    snprintf(path, sizeof path, "%s%s", dir, d->file);
    d->path_len = (int)strlen(path);
    f = fopen(path, "r");
    if (!f) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "cannot open '%s'", path);
        return FMU_ERROR;
    }
    if (!fgets(line, sizeof line, f)) line[0] = '\0';
    fclose(f);
    d->value = strtod(line, &end);
    if (end == line) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "'%s' holds no number", path);
        return FMU_ERROR;
    }
    return FMU_OK;
}

static FmuStatus do_step(FmuInstance *inst, double t, double h)
{
    ResData *d = fmu_data(inst);
    (void)t;
    d->y += d->value * d->rate * h;
    return FMU_OK;
}

/* Designated initializers: hooks added to FmuModel later stay NULL. */
const FmuModel fmu_model = {
    .identifier = "WinRes",
    .description = "resource-location test model",
    .author = "tests",
    .version = "1.0",
    .vars = vars,
    .nvars = sizeof vars / sizeof *vars,
    .data_size = sizeof(ResData),
    .can_handle_variable_step = 1,
    .default_step = 0.001,
    .default_stop = 1.0,
    .exit_init = exit_init,
    .do_step = do_step,
};
