/* FMI glue of the VehiclePlant FMU: the flat data struct, its variable table
 * and the framework hooks. Physics lives in vehicle.c, tire.c, hydraulics.c;
 * the CVODE driver in plant_solver.c. */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmu.h"
#include "hyd_params.h"
#include "hydraulics.h"
#include "plant_solver.h"
#include "tire.h"
#include "veh_params.h"
#include "vehicle.h"

/* Default relative tolerance (no tolerance in fmi2SetupExperiment): the global error
 * against a 1e-9 reference in an ABS-like test is about 50 rtol (0.5 % of the peak
 * pressures and slips at 1e-4, 5 % at 1e-3), at about 2 internal steps per 1 ms. */
#define DEFAULT_RTOL 1e-4
#define PEAK_DFZ 2.5e-3 /* relative load change that triggers a new mu_peak search */

typedef struct {
    PlantSys sys; /* parameters, inputs, modes, states (see plant_solver.h) */
    /* parameters handled here */
    double v0;
    double mu_scale_tire;
    double mu_stiffness_exp;
    int tire_model;
    int mf_offsets;
    int surface;
    int max_steps;
    int analytic_jac;
    int fast_kernels;
    char tire_file[FMU_STRLEN];
    char burckhardt_file[FMU_STRLEN];
    char nn_file[FMU_STRLEN];
    /* outputs */
    double v_x, v_y, yaw_rate, a_x, a_y, x, y, psi, s;
    double heave, pitch, roll;
    double omega[4], slip[4], p[4], Fx[4], Fy[4], Fz[4], T_brake[4];
    double mu_peak[4], slip_peak[4], px[4], py[4];
    PlantStats stats;
    double peak_Fz[4], peak_mu[4]; /* load and road scale at which mu_peak/slip_peak were computed */
    int initialized;               /* exit_init done: the solver can be rebuilt from this data */
} PlantData;

#define OFF(f) offsetof(PlantData, f)
#define NOMIN FMU_NO_MIN
#define NOMAX FMU_NO_MAX

/* Rows by field of PlantData (fmu.h's argument order; PAR and IPAR as in the driver's model.c). */
#define PAR(n, f, d, lo, hi, u, du, desc) FMU_PAR_REAL(n, OFF(f), d, lo, hi, u, du, desc)
#define IPAR(n, f, d, lo, hi, desc) FMU_PAR_INT(n, OFF(f), d, lo, hi, desc)
#define SPAR(n, f, d, desc) FMU_PAR_STRING(n, OFF(f), d, desc)
#define IN(n, f, st, lo, hi, nom, u, du, d) FMU_IN_REAL(n, OFF(f), st, lo, hi, nom, u, du, d)
#define OUT(n, f, lo, hi, u, du, d) FMU_OUT_REAL(n, OFF(f), VAR_CONTINUOUS, lo, hi, 0.0, u, du, d)
#define IOUT(n, f, d) FMU_OUT_INT(n, OFF(f), NOMIN, NOMAX, d)
#define BOUT(n, f, d) FMU_OUT_BOOL(n, OFF(f), d)

#define VEH_PAR(n, f, d, lo, hi, u, du, desc) PAR(n, sys.vp.f, d, lo, hi, u, du, desc),
#define HYD_PAR(n, f, d, lo, hi, u, du, desc) PAR(n, sys.hp.f, d, lo, hi, u, du, desc),
#define HYD_IPAR(n, f, d, lo, hi, desc) IPAR(n, sys.hp.f, d, lo, hi, desc),

#define WHEEL_OUT(base, field, lo, hi, u, du, d)                      \
    OUT(base "_fl", field[0], lo, hi, u, du, d " (front left)"),      \
        OUT(base "_fr", field[1], lo, hi, u, du, d " (front right)"), \
        OUT(base "_rl", field[2], lo, hi, u, du, d " (rear left)"),   \
        OUT(base "_rr", field[3], lo, hi, u, du, d " (rear right)")

static const FmuVar VARS[] = {
    /* ---- inputs ---- */
    IN("p_master", sys.p_master, 0.0, 0.0, 3e7, 1e6, "Pa", "bar", "Driver master-cylinder pressure"),
    IN("steer", sys.vin.steer, 0.0, -0.7, 0.7, 0, "rad", "deg", "Front road-wheel steering angle (positive left)"),
    IN("T_drive_rl", sys.vin.T_drive[2], 0.0, -2000.0, 2000.0, 0, "N.m", NULL, "Drive torque at the rear left wheel"),
    IN("T_drive_rr", sys.vin.T_drive[3], 0.0, -2000.0, 2000.0, 0, "N.m", NULL, "Drive torque at the rear right wheel"),
    IN("u_valve_fl", sys.u_valve[0], 1.0, -1.0, 1.0, 0, "1", NULL,
       "ABS valve command front left: +1 apply, 0 hold, -1 dump, between: PWM duty"),
    IN("u_valve_fr", sys.u_valve[1], 1.0, -1.0, 1.0, 0, "1", NULL,
       "ABS valve command front right: +1 apply, 0 hold, -1 dump, between: PWM duty"),
    IN("u_valve_rl", sys.u_valve[2], 1.0, -1.0, 1.0, 0, "1", NULL,
       "ABS valve command rear left: +1 apply, 0 hold, -1 dump, between: PWM duty"),
    IN("u_valve_rr", sys.u_valve[3], 1.0, -1.0, 1.0, 0, "1", NULL,
       "ABS valve command rear right: +1 apply, 0 hold, -1 dump, between: PWM duty"),
    IN("mu_fl", sys.vin.mu[0], 1.0, 0.0, 3.0, 0, "1", NULL,
       "Road friction scale at the front left tyre (1 = reference surface)"),
    IN("mu_fr", sys.vin.mu[1], 1.0, 0.0, 3.0, 0, "1", NULL,
       "Road friction scale at the front right tyre (1 = reference surface)"),
    IN("mu_rl", sys.vin.mu[2], 1.0, 0.0, 3.0, 0, "1", NULL,
       "Road friction scale at the rear left tyre (1 = reference surface)"),
    IN("mu_rr", sys.vin.mu[3], 1.0, 0.0, 3.0, 0, "1", NULL,
       "Road friction scale at the rear right tyre (1 = reference surface)"),

    /* ---- outputs ---- */
    OUT("v_x", v_x, NOMIN, NOMAX, "m/s", "km/h", "Forward speed (body frame)"),
    OUT("v_y", v_y, NOMIN, NOMAX, "m/s", "km/h", "Lateral speed (body frame, positive left)"),
    OUT("yaw_rate", yaw_rate, NOMIN, NOMAX, "rad/s", "deg/s", "Yaw rate (positive left)"),
    OUT("a_x", a_x, NOMIN, NOMAX, "m/s2", "g", "Longitudinal acceleration at the CG (body frame)"),
    OUT("a_y", a_y, NOMIN, NOMAX, "m/s2", "g", "Lateral acceleration at the CG (body frame)"),
    OUT("x", x, NOMIN, NOMAX, "m", NULL, "World X position of the CG"),
    OUT("y", y, NOMIN, NOMAX, "m", NULL, "World Y position of the CG"),
    OUT("psi", psi, NOMIN, NOMAX, "rad", "deg", "Heading (yaw angle)"),
    OUT("s", s, 0.0, NOMAX, "m", NULL, "Distance travelled by the CG"),
    OUT("heave", heave, NOMIN, NOMAX, "m", "mm", "Sprung-mass heave from static equilibrium at rest (up)"),
    OUT("pitch", pitch, NOMIN, NOMAX, "rad", "deg", "Sprung-mass pitch (positive nose down)"),
    OUT("roll", roll, NOMIN, NOMAX, "rad", "deg", "Sprung-mass roll (positive left side up)"),
    WHEEL_OUT("omega", omega, 0.0, NOMAX, "rad/s", "rpm", "Wheel spin speed"),
    WHEEL_OUT("slip", slip, NOMIN, NOMAX, "1", NULL, "Longitudinal slip (v - omega R)/|v|: positive braking, 1 locked"),
    WHEEL_OUT("p", p, 0.0, NOMAX, "Pa", "bar", "Caliper pressure"),
    WHEEL_OUT("Fx", Fx, NOMIN, NOMAX, "N", NULL, "Longitudinal tyre force (tyre frame, positive forward)"),
    WHEEL_OUT("Fy", Fy, NOMIN, NOMAX, "N", NULL, "Lateral tyre force (tyre frame, positive left)"),
    WHEEL_OUT("Fz", Fz, 0.0, NOMAX, "N", NULL, "Vertical tyre force"),
    WHEEL_OUT("T_brake", T_brake, 0.0, NOMAX, "N.m", NULL, "Brake friction torque capacity"),
    WHEEL_OUT("mu_peak", mu_peak, 0.0, NOMAX, "1", NULL,
              "Peak longitudinal braking friction coefficient at the current load and surface"),
    WHEEL_OUT("slip_peak", slip_peak, 0.0, 1.0, "1", NULL, "Braking slip at which mu_peak occurs"),
    OUT("x_fl", px[0], NOMIN, NOMAX, "m", NULL, "World X of the front left contact patch"),
    OUT("y_fl", py[0], NOMIN, NOMAX, "m", NULL, "World Y of the front left contact patch"),
    OUT("x_fr", px[1], NOMIN, NOMAX, "m", NULL, "World X of the front right contact patch"),
    OUT("y_fr", py[1], NOMIN, NOMAX, "m", NULL, "World Y of the front right contact patch"),
    OUT("x_rl", px[2], NOMIN, NOMAX, "m", NULL, "World X of the rear left contact patch"),
    OUT("y_rl", py[2], NOMIN, NOMAX, "m", NULL, "World Y of the rear left contact patch"),
    OUT("x_rr", px[3], NOMIN, NOMAX, "m", NULL, "World X of the rear right contact patch"),
    OUT("y_rr", py[3], NOMIN, NOMAX, "m", NULL, "World Y of the rear right contact patch"),
    BOUT("locked_fl", sys.locked[0], "Front left wheel held by the brake at omega = 0"),
    BOUT("locked_fr", sys.locked[1], "Front right wheel held by the brake at omega = 0"),
    BOUT("locked_rl", sys.locked[2], "Rear left wheel held by the brake at omega = 0"),
    BOUT("locked_rr", sys.locked[3], "Rear right wheel held by the brake at omega = 0"),
    IOUT("n_steps", stats.n_steps, "CVODE internal steps (cumulative)"),
    IOUT("n_rhs", stats.n_rhs, "Right-hand-side evaluations incl. Jacobian difference quotients (cumulative)"),
    IOUT("n_jac", stats.n_jac, "Jacobian evaluations (cumulative)"),
    IOUT("n_reinit", stats.n_reinit, "CVodeReInit calls (cumulative)"),
    IOUT("n_roots", stats.n_roots, "Wheel lock/unlock events (cumulative)"),
    IOUT("n_lsetups", stats.n_lsetups, "Newton matrix factorisations (cumulative)"),
    IOUT("n_nliters", stats.n_nliters, "Newton iterations (cumulative)"),
    IOUT("n_errfails", stats.n_errfails, "Local error test failures (cumulative)"),
    IOUT("n_convfails", stats.n_convfails, "Newton convergence failures (cumulative)"),

    /* ---- run parameters ---- */
    PAR("v0", v0, 100.0 / 3.6, 0.0, 60.0, "m/s", "km/h",
        "Initial forward speed, wheels rolling freely, ride in equilibrium"),
    IPAR("tire_model", tire_model, 1, 1, 3,
         "Tyre force model: 1 Magic Formula (tire_file: MF 5.2, PAC2002, MF 6.1, MF 6.2 .tir), 2 Burckhardt (surface, "
         "or burckhardt_file), 3 neural network (nn_file)"),
    IPAR("surface", surface, 1, 1, 7,
         "Burckhardt road: 1 dry asphalt, 2 wet asphalt, 3 dry concrete, 4 dry cobblestone, 5 wet cobblestone, 6 snow, "
         "7 ice"),
    SPAR("tire_file", tire_file, "Hoosier_18x7.5-10_R25B.tir",
         "MF .tir file (tire_model 1: MF 5.2, PAC2002, MF 6.1, MF 6.2); a relative name is looked up in the FMU's "
         "resources"),
    SPAR("nn_file", nn_file, "Hoosier_18x7.5-10_R25B_nn.toml",
         "tire_model 3: neural-network weights (.toml from python -m co_sim tire fit --model nn); the shipped one is "
         "trained on synthetic runs of the R25B"),
    SPAR("burckhardt_file", burckhardt_file, "",
         "tire_model 2: fitted Burckhardt coefficients (.toml from python -m co_sim tire fit --model burckhardt), "
         "scaled by mu_scale_tire like the MF; empty: the surface table"),
    IPAR("mf_offsets", mf_offsets, 0, 0, 1,
         "1: keep the fitted MF offsets SHx, SVx, SHy, SVy; 0: zero them (a tyre at zero slip gives no force; rolling "
         "resistance is modelled separately)"),
    PAR("mu_scale_tire", mu_scale_tire, 0.65, 0.01, 2.0, "1", NULL,
        "Friction scale LMUX = LMUY applied to the MF tyre (belt-rig to road), and in the same way to the fitted NN "
        "and Burckhardt-file tyres"),
    PAR("mu_stiffness_exp", mu_stiffness_exp, 0.44, 0.0, 1.0, "1", NULL,
        "MF tyre: exponent q of the slip stiffness on a road of friction scale mu, K = K_ref mu^q, so the peak slip "
        "scales as mu^(1-q); 0.44 fits Burckhardt's dry/wet asphalt and snow, 0 = friction scaling alone, 1 = "
        "Pacejka's similarity"),
    IPAR("max_steps", max_steps, 5000, 10, 10000000, "Maximum CVODE internal steps per communication step"),
    IPAR("analytic_jac", analytic_jac, 1, 0, 1,
         "1: structured Jacobian (exact hydraulics block, column differences) solved by block elimination, 0: CVODE "
         "difference quotients and SUNDIALS' dense LU"),
    IPAR("fast_kernels", fast_kernels, 1, 0, 1,
         "1: hand-written vector operations (and dense LU with analytic_jac 0), 0: SUNDIALS' own"),
    PAR("reinit_du", sys.thr.du, 1.5, 0.0, 3.0, "1", NULL,
        "Valve command jump that re-initialises the solver (smaller changes are smoothed by the valve lag)"),
    PAR("reinit_dp", sys.thr.dp, 1e6, 0.0, 1e8, "Pa", "bar", "Master pressure jump that re-initialises the solver"),
    PAR("reinit_dsteer", sys.thr.dsteer, 0.02, 0.0, 10.0, "rad", "deg", "Steering jump that re-initialises the solver"),
    PAR("reinit_dT", sys.thr.dT, 20.0, 0.0, 1e5, "N.m", NULL, "Drive torque jump that re-initialises the solver"),
    PAR("reinit_dmu", sys.thr.dmu, 0.05, 0.0, 10.0, "1", NULL,
        "Road friction scale jump that re-initialises the solver"),

    /* ---- vehicle parameters (veh_params.h) ---- */
    VEH_PARAM_LIST(VEH_PAR)

    /* ---- hydraulics parameters (hyd_params.h) ---- */
    HYD_PARAM_LIST(HYD_PAR, HYD_IPAR)
};

/* ---- outputs -------------------------------------------------------------- */

static void update_outputs(PlantData *d)
{
    PlantSys *s = &d->sys;
    const double *x = s->x;
    double xdot[PLANT_NX];
    VehOut o;
    int i;
    veh_update_mu_k(&s->tire, &s->vin, 0); /* the inputs may have changed since the step */
    /* the vehicle part of plant_rhs only: the outputs need no hydraulic derivatives */
    hyd_brake_torque(&s->hp, x + PLANT_IX_HYD, d->T_brake);
    veh_rhs(&s->vp, &s->vd, &s->tire, &s->vin, s->locked, d->T_brake, x, xdot, &o);
    d->v_x = x[VX_VX];
    d->v_y = x[VX_VY];
    d->yaw_rate = x[VX_R];
    d->a_x = o.a_x;
    d->a_y = o.a_y;
    d->x = x[VX_X];
    d->y = x[VX_Y];
    d->psi = x[VX_PSI];
    d->s = x[VX_S];
    d->heave = x[VX_Z];
    d->pitch = x[VX_TH];
    d->roll = x[VX_PH];
    veh_patch_positions(&s->vd, x, d->px, d->py);
    for (i = 0; i < VEH_NWHEELS; i++) {
        /* the mode defines a locked wheel's speed; the solver's state may carry ~1e-25 of Newton noise */
        d->omega[i] = s->locked[i] ? 0.0 : x[VX_OM0 + i];
        d->slip[i] = o.slip[i];
        d->p[i] = hyd_caliper_pressure(x + PLANT_IX_HYD, i);
        d->Fx[i] = o.Fx[i];
        d->Fy[i] = o.Fy[i];
        d->Fz[i] = o.Fz[i];
        /* The peak search costs several tyre evaluations: redo it only when the load moved by
         * more than PEAK_DFZ (the peak's load sensitivity makes that < 0.1 % in mu_peak) or the
         * road scale changed. The cache is part of the data, so FMU states reproduce it. */
        if (!(fabs(o.Fz[i] - d->peak_Fz[i]) <= PEAK_DFZ * d->peak_Fz[i]) || s->vin.mu[i] != d->peak_mu[i]) {
            tire_peak_long(&s->tire, o.Fz[i], s->vin.mu[i], &d->mu_peak[i], &d->slip_peak[i]);
            d->peak_Fz[i] = o.Fz[i];
            d->peak_mu[i] = s->vin.mu[i];
        }
    }
}

/* ---- hooks ---------------------------------------------------------------- */

static FmuStatus plant_instantiate(FmuInstance *inst)
{
    void *ps = fmu_calloc(inst, 1, ps_sizeof());
    if (!ps) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "out of memory for the solver workspace");
        return FMU_ERROR;
    }
    fmu_set_priv(inst, ps);
    return FMU_OK;
}

static void plant_free_priv(FmuInstance *inst)
{
    PlantSolver *ps = (PlantSolver *)fmu_priv(inst);
    if (!ps) return;
    ps_free(ps);
    fmu_free(inst, ps);
    fmu_set_priv(inst, NULL);
}

static double solver_rtol(FmuInstance *inst)
{
    const struct FmuInstanceView *v = fmu_view(inst);
    return (v->tolerance_defined && v->tolerance > 0.0) ? v->tolerance : DEFAULT_RTOL;
}

static FmuStatus setup_solver(FmuInstance *inst)
{
    PlantData *d = (PlantData *)fmu_data(inst);
    PlantSolver *ps = (PlantSolver *)fmu_priv(inst);
    PlantSolverOpts o;
    char err[600];
    if (!ps) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "no solver workspace");
        return FMU_ERROR;
    }
    o.rtol = solver_rtol(inst);
    o.max_steps = d->max_steps;
    o.analytic_jac = d->analytic_jac;
    o.fast_kernels = d->fast_kernels;
    if (ps_setup(ps, &d->sys, &o, err, sizeof err) != 0) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "%s", err);
        return FMU_ERROR;
    }
    ps_set_stats_base(ps, &d->stats);
    fmu_log(inst, FMU_OK, LOG_SOLVER, "CVODE BDF/Newton/dense, %d states, rtol %g (%s), %s Jacobian", PLANT_NX, o.rtol,
            fmu_view(inst)->tolerance_defined ? "fmi2SetupExperiment" : "default",
            o.analytic_jac ? "structured" : "difference-quotient");
    return FMU_OK;
}

/* A relative file name is looked up in the FMU's resources. */
static void resource_path(FmuInstance *inst, const char *name, char *path, size_t n)
{
    const char *rd = fmu_view(inst)->resource_dir;
    if (name[0] == '/' || !rd || !rd[0])
        snprintf(path, n, "%s", name);
    else
        snprintf(path, n, "%s%s", rd, name);
}

static FmuStatus load_tire(FmuInstance *inst, PlantData *d)
{
    PlantSys *s = &d->sys;
    char err[1200];
    char path[2 * FMU_STRLEN];
    s->tire.lmu = d->mu_scale_tire;
    s->tire.fitted = 0;
    s->tire.surface = d->surface;
    s->tire.mu_stiffness_exp = d->mu_stiffness_exp;
    if (d->tire_model == TIRE_MF || d->tire_model == TIRE_NN) {
        const int mf = d->tire_model == TIRE_MF;
        const char *name = mf ? d->tire_file : d->nn_file;
        if (name[0] == '\0') {
            fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "%s: empty file name (tire_model = %d needs %s)",
                    mf ? "tire_file" : "nn_file", d->tire_model, mf ? "a .tir file" : "an NN weights file");
            return FMU_ERROR;
        }
        resource_path(inst, name, path, sizeof path);
        if (mf) {
            MfCoeffs c;
            tire_mf_defaults(&c);
            if (tire_load_tir(path, &c, err, sizeof err) != 0) {
                fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "tire_file: %s", err);
                return FMU_ERROR;
            }
            tire_mf_scale_friction(&c, d->mu_scale_tire, d->mu_scale_tire);
            if (!d->mf_offsets) tire_mf_remove_offsets(&c);
            tire_set_mf(&s->tire, &c);
            fmu_log(inst, FMU_OK, LOG_EVENTS, "tyre: %s from %s, LMUX = LMUY = %g, slip stiffness x mu^%g",
                    tire_tir_format_name(c.FITTYP), path, d->mu_scale_tire, d->mu_stiffness_exp);
        } else {
            if (tire_load_nn(path, &s->tire, err, sizeof err) != 0) {
                fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "nn_file: %s", err);
                return FMU_ERROR;
            }
            fmu_log(inst, FMU_OK, LOG_EVENTS, "tyre: neural network from %s, friction x %g, slip stiffness x mu^%g",
                    path, d->mu_scale_tire, d->mu_stiffness_exp);
        }
    } else if (d->burckhardt_file[0] != '\0') {
        resource_path(inst, d->burckhardt_file, path, sizeof path);
        if (tire_load_burckhardt_file(path, &s->tire, err, sizeof err) != 0) {
            fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "burckhardt_file: %s", err);
            return FMU_ERROR;
        }
        fmu_log(inst, FMU_OK, LOG_EVENTS, "tyre: Burckhardt fit from %s, friction x %g", path, d->mu_scale_tire);
    } else {
        if (tire_set_burckhardt(&s->tire, d->surface) != 0) {
            fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "surface: %d is not a Burckhardt surface (allowed 1..7)",
                    d->surface);
            return FMU_ERROR;
        }
        fmu_log(inst, FMU_OK, LOG_EVENTS, "tyre: Burckhardt, %s", tire_surface_name(d->surface));
    }
    return FMU_OK;
}

/* The FMU variable of a hydraulics row whose name differs from its HydParams field
 * (rho_fluid), which the check's message quotes; else NULL. */
#define HYD_NAME_R(n, f, d, lo, hi, u, du, desc) { #f, n },
#define HYD_NAME_I(n, f, d, lo, hi, desc) { #f, n },
static const char *const HYD_NAMES[][2] = { HYD_PARAM_LIST(HYD_NAME_R, HYD_NAME_I) };

static const char *hyd_renamed(int row)
{
    if (row < 0 || (size_t)row >= sizeof HYD_NAMES / sizeof HYD_NAMES[0]) return NULL;
    return strcmp(HYD_NAMES[row][0], HYD_NAMES[row][1]) != 0 ? HYD_NAMES[row][1] : NULL;
}

/* Checks parameters, loads the tyre and sets the initial state and outputs:
 * shared by initialization-mode getters and fmi2ExitInitializationMode. */
static FmuStatus prepare_initial_state(FmuInstance *inst)
{
    PlantData *d = (PlantData *)fmu_data(inst);
    PlantSys *s = &d->sys;
    const char *msg;
    size_t i;
    int row;
    FmuStatus st;
    /* every Real parameter once more (start values, or set before init) */
    for (i = 0; i < sizeof VARS / sizeof VARS[0]; i++) {
        const FmuVar *v = &VARS[i];
        if (v->type == FMU_REAL && (v->causality == CAUS_PARAMETER || v->causality == CAUS_INPUT) &&
            fmu_check_real(inst, v, *(const double *)((const char *)d + v->offset)) != FMU_OK)
            return FMU_ERROR;
    }
    if ((msg = veh_check_params(&s->vp)) != NULL) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "inconsistent vehicle parameters: %s", msg);
        return FMU_ERROR;
    }
    if ((row = hyd_check_params(&s->hp, &msg)) >= 0) {
        const char *var = hyd_renamed(row);
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "hydraulics parameter: %s%s%s%s", msg, var ? " (variable " : "",
                var ? var : "", var ? ")" : "");
        return FMU_ERROR;
    }
    if ((st = load_tire(inst, d)) != FMU_OK) return st;
    veh_update_mu_k(&s->tire, &s->vin, 1);
    veh_derive(&s->vp, &s->vd);
    s->vin.T_drive[0] = s->vin.T_drive[1] = 0.0;
    s->t = fmu_time(inst);
    plant_initial_state(s, d->v0);
    memset(&d->stats, 0, sizeof d->stats);
    for (i = 0; i < VEH_NWHEELS; i++) d->peak_Fz[i] = -1.0; /* force the first search */
    update_outputs(d);
    return FMU_OK;
}

static FmuStatus plant_init_outputs(FmuInstance *inst) { return prepare_initial_state(inst); }

/* What the initial outputs read of the inputs: the steering the front slips, the road
 * friction each tyre's peak; everything else comes from the initial state
 * (tests/fmu/test_model_structure.py perturbs every input in initialization mode). */
static const char *const plant_init_dependencies[] = {
    "slip_fl steer",
    "slip_fr steer",
    "mu_peak_fl mu_fl",
    "slip_peak_fl mu_fl",
    "mu_peak_fr mu_fr",
    "slip_peak_fr mu_fr",
    "mu_peak_rl mu_rl",
    "slip_peak_rl mu_rl",
    "mu_peak_rr mu_rr",
    "slip_peak_rr mu_rr",
    NULL,
};

static FmuStatus plant_exit_init(FmuInstance *inst)
{
    PlantData *d = (PlantData *)fmu_data(inst);
    FmuStatus st;
    if ((st = prepare_initial_state(inst)) != FMU_OK) return st;
    if ((st = setup_solver(inst)) != FMU_OK) return st;
    d->initialized = 1;
    update_outputs(d);
    return FMU_OK;
}

static FmuStatus plant_do_step(FmuInstance *inst, double t, double h)
{
    PlantData *d = (PlantData *)fmu_data(inst);
    PlantSolver *ps = (PlantSolver *)fmu_priv(inst);
    char err[800];
    (void)t;
    if (!ps || !d->initialized) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2DoStep: plant not initialised");
        return FMU_ERROR;
    }
    if (ps_advance(ps, &d->sys, t + h, &d->stats, err, sizeof err) != 0) {
        fmu_log(inst, FMU_DISCARD, LOG_STATUS_ERROR, "%s", err);
        return FMU_DISCARD;
    }
    update_outputs(d);
    return FMU_OK;
}

static void plant_reset(FmuInstance *inst)
{
    PlantSolver *ps = (PlantSolver *)fmu_priv(inst);
    if (ps) ps_free(ps);
}

static void plant_state_saved(FmuInstance *inst)
{
    /* see plant_solver.h: both the saving and any restoring instance restart
     * the solver history at the next step, so they continue bit-identically */
    PlantData *d = (PlantData *)fmu_data(inst);
    ps_request_reinit(&d->sys);
}

static FmuStatus plant_state_restored(FmuInstance *inst)
{
    PlantData *d = (PlantData *)fmu_data(inst);
    PlantSolver *ps = (PlantSolver *)fmu_priv(inst);
    if (!d->initialized) {
        if (ps) ps_free(ps);
        return FMU_OK;
    }
    return setup_solver(inst);
}

const FmuModel fmu_model = {
    .identifier = "VehiclePlant",
    .description = "FS electric car: body, ride, wheels, Magic Formula / Burckhardt / neural-network tyres, ABS brake "
                   "hydraulics; CVODE inside",
    .author = FMU_AUTHOR,
    .version = "1.0",
    .vars = VARS,
    .nvars = sizeof VARS / sizeof VARS[0],
    .data_size = sizeof(PlantData),
    .can_handle_variable_step = 1,
    .default_step = 1e-3,
    .default_stop = 3.0,
    .default_tolerance = DEFAULT_RTOL,
    .instantiate = plant_instantiate,
    .free_priv = plant_free_priv,
    .exit_init = plant_exit_init,
    .do_step = plant_do_step,
    .reset = plant_reset,
    .state_saved = plant_state_saved,
    .state_restored = plant_state_restored,
    .init_outputs = plant_init_outputs,
    .init_dependencies = plant_init_dependencies,
    .log_events_description = "Discrete events: mode switches, wheel lock/unlock, ABS activation",
    .log_solver_description = "Solver set-up, re-initialisations and statistics",
};
