/* Framework-internal definitions shared by the fmu_*.c files. */
#ifndef FMU_INTERNAL_H
#define FMU_INTERNAL_H

#include <stdint.h>

#include "fmi2Functions.h"
#include "fmu.h"

/* Where an instance is in the FMI 2.0 co-simulation call sequence (the standard's
 * "states"; "phase" here, so as not to be confused with FMU states, the snapshots of
 * fmu_snapshot.c), one bit each so every entry point can state the set of phases it
 * is legal in (as Reference-FMUs do). */
typedef enum {
    PHASE_INSTANTIATED = 1 << 0,
    PHASE_INIT_MODE = 1 << 1,
    PHASE_STEP_COMPLETE = 1 << 2,
    PHASE_STEP_FAILED = 1 << 3,
    PHASE_TERMINATED = 1 << 4,
    PHASE_ERROR = 1 << 5,
    PHASE_FATAL = 1 << 6
} FmuPhase;

/* Every phase but fatal: where getters, FMU-state access, fmi2Reset and fmi2FreeInstance work. */
#define PHASE_USABLE \
    (PHASE_INSTANTIATED | PHASE_INIT_MODE | PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_TERMINATED | PHASE_ERROR)

struct FmuInstance {
    struct FmuInstanceView view;
    const FmuModel *model;
    fmi2CallbackFunctions cb;
    FmuPhase phase;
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
    unsigned phase;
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

/* 64-bit FNV-1a of n bytes continued from h (FMU_FNV_BASIS to start): the GUID's hash of
 * the variable table and the checksum of a serialized FMU state. */
#define FMU_FNV_BASIS 1469598103934665603ULL
uint64_t fmu_fnv1a(uint64_t h, const void *p, size_t n);

#endif
