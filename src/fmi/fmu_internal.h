/* Framework-internal definitions shared by the fmu_*.c files. */
#ifndef FMU_INTERNAL_H
#define FMU_INTERNAL_H

#include "fmi2Functions.h"
#include "fmu.h"

/* Call-sequence states of FMI 2.0 co-simulation, one bit each so every entry
 * point can state the set of states it is legal in (as Reference-FMUs do). */
typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT_MODE = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,
    ST_STEP_FAILED = 1 << 3,
    ST_TERMINATED = 1 << 4,
    ST_ERROR = 1 << 5,
    ST_FATAL = 1 << 6
} FmuState;

struct FmuInstance {
    struct FmuInstanceView view;
    const FmuModel *model;
    fmi2CallbackFunctions cb;
    FmuState state;
    int logging_on;
    unsigned log_mask;
    char *name;
    char *resources;
    void *data;
    double last_successful_time;
    int init_outputs_stale; /* a value was set in initialization mode since init_outputs ran */
};

#define FMU_STATE_MAGIC 0x53554d4642534241ULL /* "ABSFMUS" */
#define FMU_STATE_FORMAT 1u

/* An FMU state snapshot: header + the model's data bytes. */
typedef struct {
    unsigned long long magic;
    unsigned format;
    unsigned state;
    char guid[40];
    unsigned long long data_size;
    double time, tolerance, start_time, stop_time, last_successful_time;
    int tolerance_defined, stop_time_defined;
} FmuSnapshotHeader;

int fmu_allowed(FmuInstance *inst, const char *fn, unsigned mask);
/* Every fmi2Error leaves the instance in the error state (FMI 2.0, 2.1.3):
 * from there only getters, state access, fmi2Reset and fmi2FreeInstance work. */
fmi2Status fmu_fail(FmuInstance *inst);
void fmu_apply_start_values(const FmuModel *m, void *data);

#endif
