/* co_sim's compiled stepping loop: the Gauss-Seidel exchange of one run, on FMI 2.0
 * function pointers loaded by fmpy. The Python reference loop (co_sim/stepping.py) is the
 * same algorithm, operation for operation; both fill the same record buffer. */
#ifndef CO_SIM_STEP_LOOP_H
#define CO_SIM_STEP_LOOP_H

#include <stdint.h>

#include "fmi2FunctionTypes.h"

#if defined(__GNUC__)
#define CS_EXPORT __attribute__((visibility("default")))
#else
#define CS_EXPORT
#endif

/* A block of n record columns copied from column src to column dst. */
typedef struct {
    int32_t dst, src, n;
} cs_copy;

/* One component's step: inputs from the record, fmi2DoStep, outputs into the record. */
typedef struct {
    fmi2Component inst;
    fmi2SetRealTYPE *set_real;
    fmi2DoStepTYPE *do_step;
    fmi2GetRealTYPE *get_real;
    fmi2GetBooleanTYPE *get_bool;
    fmi2GetIntegerTYPE *get_int;
    const fmi2ValueReference *vr_in, *vr_out, *vr_bool, *vr_int;
    int32_t n_in, n_out, n_bool, n_int;
    int32_t col_in, col_out; /* first record column of the Real inputs / outputs */
    int32_t disc_col;        /* first column of the Boolean then Integer outputs in the int32 buffer */
    const cs_copy *copies;   /* inputs from outputs of the same row */
    int32_t n_copies;
    const cs_copy *late; /* inputs from row k - delay (the plant's controller commands) */
    int32_t n_late;
    int32_t sensors; /* apply the sensor model to this component's inputs */
} cs_stage;

enum { CS_ROAD_UNIFORM = 0, CS_ROAD_SEGMENTS = 1, CS_ROAD_CHECKERBOARD = 2 };
enum { CS_CALL_SET_REAL = 0, CS_CALL_DO_STEP, CS_CALL_GET_REAL, CS_CALL_GET_BOOLEAN, CS_CALL_GET_INTEGER };
enum { CS_FULL = 0, CS_END = 1, CS_FAILED = -1 };

typedef struct {
    /* record: rows x ncol doubles; row `hist` holds step k_base; rows before it the last `hist` steps */
    double *rec;
    int32_t *disc; /* rows x ndisc Boolean/Integer outputs */
    int64_t ncol, ndisc, rows, hist, k_base;
    double t0, h;
    int64_t k_last;         /* the last step index (t_max) */
    const cs_stage *stages; /* the components other than the plant, in stepping order */
    int32_t n_stages;
    const cs_stage *plant;
    /* sensor model (controller inputs) */
    int32_t col_ax;          /* accelerometer column or -1 */
    const double *accel_err; /* per record row: bias + noise, or NULL */
    double quant;            /* wheel-speed resolution, 0 = ideal */
    int32_t col_w0, n_w;     /* contiguous wheel-speed input columns */
    /* road friction map at the contact patches */
    int32_t road_kind;
    const double *edges, *left, *right;
    int32_t n_edges;
    double cb_x0, cb_cell, cb_a, cb_b;
    int32_t cb_split;
    int32_t xcol[4], ycol[4], mucol[4];
    /* stop conditions */
    int32_t col_vx, col_vy; /* -1: no speed stop */
    double v_min2;
    int32_t laps, disc_lap; /* laps 0: no lap stop */
    /* out: the step reached; on failure the stage (n_stages = the plant), call, status, time */
    int64_t k;
    int32_t err_stage, err_call, err_status;
    double err_time;
} cs_loop;

/* Run steps from L->k until the record buffer is full (CS_FULL: L->k is the next step, row
 * rows - 1 holds its plant outputs), a stop condition or the last step (CS_END: L->k is the
 * last recorded step), or an FMI call fails (CS_FAILED). */
CS_EXPORT int cs_run(cs_loop *L);

/* Size of cs_loop and cs_stage, for the Python side to check its mirror of the structs. */
CS_EXPORT int64_t cs_sizeof_loop(void);
CS_EXPORT int64_t cs_sizeof_stage(void);

#endif
