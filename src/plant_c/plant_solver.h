/* The plant's ODE system (vehicle + brake hydraulics, plant_system.c) and its CVODE driver
 * (plant_solver.c, with the linear solvers of plant_block.c and plant_kernels.c).
 *
 * PlantSys is flat (part of the FMU state): parameters, inputs, wheel modes,
 * the continuous state and the bookkeeping that decides re-initialisations.
 * PlantSolver is private memory (CVODE workspaces), rebuilt from a PlantSys.
 *
 * Re-initialisation policy: CVodeReInit (solver history discarded) happens
 * only when
 *   - a wheel mode switched at a root (lock / unlock) or a PWM edge passed,
 *   - an input jumped by more than its threshold from one step to the next
 *     (p_master, steer, T_drive, mu, or a valve command change beyond
 *     reinit_du; smaller valve changes are smoothed by the valve lag states),
 *   - an FMU state was saved or restored (ps_request_reinit): a restored
 *     instance has no CVODE history, so the saving instance drops its history
 *     too at the next step; both then continue from identical solver states
 *     and produce bit-identical results.
 * Statistics are cumulative over re-initialisations and part of the FMU state.
 *
 * Valve lag: within a segment (a communication step, or the part of it between
 * PWM edges / events) the valve targets are constant, so the first-order valve
 * lag is integrated exactly, x_v(t) = target + (x_v(t0) - target) exp(-(t - t0)/tau),
 * and CVODE integrates the remaining PLANT_NY states (vehicle, caliper pressures,
 * accumulator volumes). A new valve command every 1 ms then changes only the
 * second derivative of the caliper pressures, the valve openings stay continuous
 * and the solver history need not be thrown away.
 */
#ifndef PLANT_SOLVER_H
#define PLANT_SOLVER_H

#include <stddef.h>

#include "hydraulics.h"
#include "tire.h"
#include "vehicle.h"

/* One wheel count for both modules (a negative array size fails the build otherwise). */
typedef char plant_wheel_counts_agree[HYD_NWHEELS == VEH_NWHEELS ? 1 : -1];

#define PLANT_IX_HYD VEH_NSTATES
#define PLANT_NX (VEH_NSTATES + HYD_NSTATES)     /* full state (FMU state) */
#define PLANT_NY (VEH_NSTATES + HYD_NSTATES - 8) /* states integrated by CVODE (no valve openings) */

/* Thresholds of input jumps that trigger a re-initialisation. */
typedef struct {
    double du;     /* valve command change [1] */
    double dp;     /* master pressure change [Pa] */
    double dsteer; /* [rad] */
    double dT;     /* drive torque [N.m] */
    double dmu;    /* road friction scale [1] */
} PlantReinitThresholds;

typedef struct {
    VehParams vp;
    VehDerived vd;
    HydParams hp;
    TireModel tire;
    PlantReinitThresholds thr;
    /* inputs for the current step */
    VehInputs vin;
    double p_master;
    double u_valve[4];
    /* inputs of the previous step (for the jump thresholds) */
    VehInputs vin_ref;
    double p_master_ref;
    double u_valve_ref[4];
    /* valve targets of the current segment */
    double target_in[4], target_out[4];
    double tv0;    /* start of the current valve segment */
    double xv0[8]; /* valve openings (in, out) at tv0 */
    int locked[4];
    int need_reinit;
    double t; /* time of x */
    double x[PLANT_NX];
} PlantSys;

typedef struct {
    int n_steps, n_rhs, n_jac, n_reinit, n_roots, n_lsetups, n_nliters, n_errfails, n_convfails;
} PlantStats;

typedef struct {
    double rtol;
    long max_steps;   /* internal steps per communication step */
    int analytic_jac; /* 1: structured Jacobian (exact hydraulics block, difference quotients of the
                       * vehicle columns that re-evaluate only the tyres a column touches) and the
                       * block-elimination linear solver (plant_block.c), 0: CVODE's own difference
                       * quotients and SUNDIALS' dense LU */
    int fast_kernels; /* 1: hand-written vector operations and dense LU (plant_kernels.c) */
} PlantSolverOpts;

typedef struct PlantSolver PlantSolver;

/* Combined right-hand side of the full state with the current inputs, targets and modes. */
void plant_rhs(const PlantSys *s, const double x[PLANT_NX], double xdot[PLANT_NX], VehOut *out);
/* Initial state at speed v0 and modes (locked when omega = 0). */
void plant_initial_state(PlantSys *s, double v0);
/* Forces wheel modes consistent with the current state and inputs (after a jump). */
int plant_fix_modes(PlantSys *s);

size_t ps_sizeof(void);
/* Sets up CVODE in caller-provided zeroed memory of ps_sizeof() bytes. 0 ok, -1 with err. */
int ps_setup(PlantSolver *ps, PlantSys *s, const PlantSolverOpts *o, char *err, size_t errlen);
void ps_free(PlantSolver *ps);
/* Next solver step rebuilds its history from s->x (e.g. after a state save/restore). */
void ps_request_reinit(PlantSys *s);
/* Sets the cumulative statistics base (after a restore). */
void ps_set_stats_base(PlantSolver *ps, const PlantStats *st);
/* Integrates from s->t to t_end. 0 ok; -1 solver failure: s is left at its state
 * at entry and err holds the reason. st receives cumulative statistics. */
int ps_advance(PlantSolver *ps, PlantSys *s, double t_end, PlantStats *st, char *err, size_t errlen);

#endif
