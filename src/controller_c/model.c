/* FMU glue of the ABS controller (model identifier AbsController): the core's
 * flat structs form the FMU data, the variable table is expanded from the
 * core's parameter list, and each communication step runs whole controller
 * ticks of length Ts.
 */
#include <float.h>
#include <math.h>
#include <stddef.h>

#include "abs_core.h"
#include "abs_params.h"
#include "fmu.h"

/* The FMU's variables are doubles (FMI Real). A double core works on them in place; a float core
 * (ABS_REAL_FLOAT, the ECU's arithmetic, built to compare with the double one) gets copies. */
#ifdef ABS_REAL_FLOAT
typedef struct {
    ABS_PARAMS_FIELDS(double)
} WireParams;
typedef struct {
    ABS_INPUTS_FIELDS(double)
} WireInputs;
typedef struct {
    ABS_OUTPUTS_FIELDS(double)
} WireOutputs;
#else
typedef AbsParams WireParams;
typedef AbsInputs WireInputs;
typedef AbsOutputs WireOutputs;
#endif

typedef struct {
    WireParams par;
    WireInputs in;
    WireOutputs out;
    AbsState st;
    double t_carry; /* communication time not yet run as ticks: the master's round-off, |t_carry| << Ts */
#ifdef ABS_REAL_FLOAT
    AbsParams cpar;
    AbsInputs cin;
    AbsOutputs cout;
#endif
} ControllerData;

#ifdef ABS_REAL_FLOAT
/* Every field converted: the copies are generated from the lists that define the structs, and the
 * sizes below fail to compile when a field is added to a struct but not to its list. */
#define CP_R(n, f, d, lo, hi, u, du, desc) c->f = (abs_real)w->f;
#define CP_I(n, f, d, lo, hi, desc) c->f = w->f;
#define CP_B(n, f, d, tun, desc) c->f = w->f;
#define CNT(...) +1
typedef char params_listed[offsetof(AbsParams, k) == (0 ABS_PARAM_LIST(CNT, CNT, CNT)) * 4 ? 1 : -1];
static void params_in(const WireParams *w, AbsParams *c) { ABS_PARAM_LIST(CP_R, CP_I, CP_B) }

#define IN_FIELDS(A, S) A(omega) S(a_x) A(p) S(p_master) S(yaw_rate) S(a_y) S(steer)
/* clang-format re-wraps this list differently on every pass */
/* clang-format off */
#define OUT_FIELDS(A, S, AI, SI)                                                                    \
    A(u_valve) S(v_ref) A(slip) A(p_ref) AI(active) A(a_wheel) S(ax_bias) AI(phase) SI(anchor_wheel) \
    S(gma_dp) S(v_y) S(stab_ds) A(s_tgt) S(mu_hat) SI(fault)
/* clang-format on */
#define N_A(f) +ABS_NW
#define N_S(f) +1
typedef char inputs_listed[sizeof(AbsInputs) == (0 IN_FIELDS(N_A, N_S)) * 4 ? 1 : -1];
typedef char outputs_listed[sizeof(AbsOutputs) == (0 OUT_FIELDS(N_A, N_S, N_A, N_S)) * 4 ? 1 : -1];
#define IN_A(f) \
    for (i = 0; i < ABS_NW; i++) c->f[i] = (abs_real)w->f[i];
#define IN_S(f) c->f = (abs_real)w->f;
#define OUT_A(f) \
    for (i = 0; i < ABS_NW; i++) w->f[i] = (double)c->f[i];
#define OUT_S(f) w->f = (double)c->f;
#define OUT_AI(f) \
    for (i = 0; i < ABS_NW; i++) w->f[i] = c->f[i];
#define OUT_SI(f) w->f = c->f;
static void inputs_in(const WireInputs *w, AbsInputs *c)
{
    int i;
    IN_FIELDS(IN_A, IN_S)
}
static void outputs_out(const AbsOutputs *c, WireOutputs *w)
{
    int i;
    OUT_FIELDS(OUT_A, OUT_S, OUT_AI, OUT_SI)
}
#define CORE_PAR(d) (&(d)->cpar)
#define CORE_IN(d) (&(d)->cin)
#define CORE_OUT(d) (&(d)->cout)
#else
#define CORE_PAR(d) (&(d)->par)
#define CORE_IN(d) (&(d)->in)
#define CORE_OUT(d) (&(d)->out)
#endif

#define OFF(f) offsetof(ControllerData, f)

/* Rows by field of ControllerData (fmu.h's argument order, as in the plant's and driver's model.c). */
#define IN_REAL(n, f, nom, u, du, desc) FMU_IN_REAL(n, OFF(in.f), 0.0, FMU_NO_MIN, FMU_NO_MAX, nom, u, du, desc)
#define OUT_REAL(n, f, lo, hi, nom, u, du, desc) FMU_OUT_REAL(n, OFF(out.f), VAR_DISCRETE, lo, hi, nom, u, du, desc)
#define OUT_INT(n, f, lo, hi, desc) FMU_OUT_INT(n, OFF(out.f), lo, hi, desc)
#define OUT_BOOL(n, f, desc) FMU_OUT_BOOL(n, OFF(out.f), desc)
/* abs_params.h's list has no separators: its rows bring their own comma */
#define P_REAL(n, f, d, lo, hi, u, du, desc) FMU_PAR_REAL(n, OFF(par.f), d, lo, hi, u, du, desc),
#define P_INT(n, f, d, lo, hi, desc) FMU_PAR_INT(n, OFF(par.f), d, lo, hi, desc),
#define P_BOOL(n, f, d, tun, desc) FMU_PAR_BOOL(n, OFF(par.f), d, tun, desc),

/* One row per wheel, separated by commas: M(suffix, index, the row's own text). */
#define PER_WHEEL(M, d) M(fl, 0, d), M(fr, 1, d), M(rl, 2, d), M(rr, 3, d)

#define W_OMEGA(w, i, _) IN_REAL("omega_" #w, omega[i], 100.0, "rad/s", "rpm", "Wheel speed sensor " #w)
#define W_P(w, i, _) IN_REAL("p_" #w, p[i], 5e6, "Pa", "bar", "Caliper pressure sensor " #w)
#define W_U(w, i, _)                                               \
    OUT_REAL("u_valve_" #w, u_valve[i], -1.0, 1.0, 0.0, "1", NULL, \
             "Modulator valve command " #w ": +1 apply, 0 hold, -1 dump, PWM duty between")
#define W_SLIP(w, i, _) OUT_REAL("slip_est_" #w, slip[i], -1.0, 1.0, 0.0, "1", NULL, "Estimated longitudinal slip " #w)
#define W_STGT(w, i, _)                                                           \
    OUT_REAL("slip_target_" #w, s_tgt[i], FMU_NO_MIN, FMU_NO_MAX, 0.1, "1", NULL, \
             "Slip target of wheel " #w " now (friction schedule, stability logic, low-speed margin)")
#define W_PREF(w, i, _)                                                       \
    OUT_REAL("p_ref_" #w, p_ref[i], FMU_NO_MIN, FMU_NO_MAX, 5e6, "Pa", "bar", \
             "Caliper pressure reference " #w " (p_master when ABS is inactive)")
#define W_ACT(w, i, _) OUT_BOOL("abs_active_" #w, active[i], "ABS regulating wheel " #w)
#define W_AW(w, i, _)                                                              \
    OUT_REAL("a_wheel_" #w, a_wheel[i], FMU_NO_MIN, FMU_NO_MAX, 0.0, "m/s2", NULL, \
             "Filtered wheel circumferential acceleration " #w)
#define W_PH(w, i, _)                         \
    OUT_INT("thr_phase_" #w, phase[i], -1, 4, \
            "Threshold algorithm phase " #w   \
            ": 0 hold (decel), 1 dump, 2 hold (reaccel), 3 fast build, 4 slow build; -1 none")

static const FmuVar vars[] = {
    PER_WHEEL(W_OMEGA, 0),
    IN_REAL("a_x", a_x, 10.0, "m/s2", "g", "Longitudinal accelerometer, dv_x/dt (negative while braking)"),
    PER_WHEEL(W_P, 0),
    IN_REAL("p_master", p_master, 5e6, "Pa", "bar", "Driver master-cylinder pressure sensor"),
    IN_REAL("yaw_rate", yaw_rate, 1.0, "rad/s", "deg/s",
            "Yaw rate gyro, positive turning left (IMU); leave at 0 without one: wheel speeds are then not referred "
            "to the CG"),
    IN_REAL("a_y", a_y, 10.0, "m/s2", "g",
            "Lateral accelerometer at the CG, positive left (IMU); leave at 0 without one (no lateral-speed "
            "estimate, no rear slip reduction)"),
    IN_REAL("steer", steer, 0.1, "rad", "deg",
            "Front road-wheel steering angle, positive left (steering sensor); leave at 0 without one"),
    PER_WHEEL(W_U, 0),
    OUT_REAL("v_ref", v_ref, 0.0, FMU_NO_MAX, 10.0, "m/s", "km/h", "Estimated vehicle speed"),
    PER_WHEEL(W_SLIP, 0),
    PER_WHEEL(W_PREF, 0),
    PER_WHEEL(W_STGT, 0),
    PER_WHEEL(W_ACT, 0),
    PER_WHEEL(W_AW, 0),
    OUT_REAL("ax_bias_est", ax_bias, FMU_NO_MIN, FMU_NO_MAX, 0.0, "m/s2", NULL, "Learned accelerometer bias"),
    PER_WHEEL(W_PH, 0),
    OUT_INT("anchor_wheel", anchor_wheel, -1, 3,
            "Rear wheel released to re-anchor the speed estimate: 2 rl, 3 rr; -1 none"),
    OUT_REAL("gma_dp", gma_dp, 0.0, FMU_NO_MAX, 1e6, "Pa", "bar",
             "Front pressure-reference difference the yaw-moment build-up limitation allows now"),
    OUT_REAL("v_y_est", v_y, FMU_NO_MIN, FMU_NO_MAX, 1.0, "m/s", "km/h",
             "Estimated lateral speed at the CG (positive left)"),
    OUT_REAL("stab_ds", stab_ds, 0.0, FMU_NO_MAX, 0.1, "1", NULL,
             "Outer-front slip-target increase the stability logic asks for now (oversteer; applied up to "
             "stab_slip_max)"),
    OUT_REAL("mu_est", mu_hat, FMU_NO_MIN, FMU_NO_MAX, 1.0, "1", NULL,
             "Friction in use the slip-target schedule estimates from the deceleration while in ABS (-1 before)"),
    OUT_BOOL("abs_fault", fault,
             "Plausibility monitor tripped: the speed estimate is implausible, ABS falls back to plain braking "
             "(driver's pressure) until the brake is released"),
    ABS_PARAM_LIST(P_REAL, P_INT, P_BOOL)
};

static const char *const source_files[] = {
    "fmu_core.c",    "fmu_md.c",        "fmu_snapshot.c", "abs_core.c", "abs_estimator.c", "abs_fuzzy.c", "abs_peak.c",
    "abs_slipctl.c", "abs_param_msg.c", "model.c",        NULL,
};

static const char *const wheel_name[ABS_NW] = { "fl", "fr", "rl", "rr" };

static FmuStatus exit_init(FmuInstance *inst)
{
    ControllerData *d = fmu_data(inst);
    char msg[512];
#ifdef ABS_REAL_FLOAT
    params_in(&d->par, &d->cpar);
    inputs_in(&d->in, &d->cin);
#endif
    if (abs_check_params(CORE_PAR(d), msg, sizeof msg) != 0) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "AbsController: invalid parameter: %s", msg);
        return FMU_ERROR;
    }
    /* the filters' coefficients for these parameters (no tunable parameter enters them) */
    abs_derive_params(CORE_PAR(d));
    abs_init(CORE_PAR(d), &d->st, CORE_IN(d), CORE_OUT(d));
#ifdef ABS_REAL_FLOAT
    outputs_out(&d->cout, &d->out);
#endif
    d->t_carry = 0.0;
    return FMU_OK;
}

/* After initialization (abs_init) the estimate is seeded from the wheel speeds and the
 * pressure references pass the driver's pressure; the other outputs start from parameters. */
static const char *const init_dependencies[] = {
    "v_ref omega_fl omega_fr omega_rl omega_rr",
    "p_ref_fl p_master",
    "p_ref_fr p_master",
    "p_ref_rl p_master",
    "p_ref_rr p_master",
    NULL,
};

#define ABS_MAX_TICKS_PER_STEP 10000000

static FmuStatus do_step(FmuInstance *inst, double t, double h)
{
    ControllerData *d = fmu_data(inst);
    const double Ts = d->par.Ts;
    const double total = d->t_carry + h;
    const double ticks = floor(total / Ts + 0.5);
    /* Masters that add up their steps in floating point miss a whole number of
     * ticks by round-off, up to about an ulp of t per step so far (2.2e-13 s
     * left over at t = 3 s after 3000 steps of 1 ms): such a step runs the
     * whole ticks it covers, possibly none, and the rest is carried. */
    const double tol = fmin(1e-9 * h + DBL_EPSILON * fabs(t) * fmax(1.0, fabs(t) / Ts), 1e-3 * Ts);
    int was[ABS_NW], i;
    long k, n;
    if (!(ticks >= 0.0) || fabs(total - ticks * Ts) > tol) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR,
                "fmi2DoStep: communication step size %.17g s at t = %g is not a whole multiple of the controller "
                "sample period Ts = %g s (beyond the round-off of %.3g s a master's time can carry); use a step "
                "of k * Ts",
                h, t, Ts, tol);
        return FMU_ERROR;
    }
    /* Bounded work per call, and the count stays within a 32-bit long (win64). */
    if (ticks > ABS_MAX_TICKS_PER_STEP) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR,
                "fmi2DoStep: communication step size %.17g s at t = %g is %.0f controller ticks; at most %d ticks "
                "(%g s at Ts = %g s) per step are allowed",
                h, t, ticks, ABS_MAX_TICKS_PER_STEP, ABS_MAX_TICKS_PER_STEP * Ts, Ts);
        return FMU_ERROR;
    }
    n = (long)ticks;
    d->t_carry = total - ticks * Ts;
    for (i = 0; i < ABS_NW; i++) was[i] = d->out.active[i];
#ifdef ABS_REAL_FLOAT
    params_in(&d->par, &d->cpar); /* tunable parameters (abs_enabled) may have changed */
    inputs_in(&d->in, &d->cin);
#endif
    for (k = 0; k < n; k++) abs_step(CORE_PAR(d), &d->st, CORE_IN(d), CORE_OUT(d));
#ifdef ABS_REAL_FLOAT
    outputs_out(&d->cout, &d->out);
#endif
    for (i = 0; i < ABS_NW; i++)
        if (d->out.active[i] != was[i])
            fmu_log(inst, FMU_OK, LOG_EVENTS, "t = %.6f s: ABS %s on wheel %s (v_ref %.2f m/s, slip %.3f)", t + h,
                    d->out.active[i] ? "entered" : "left", wheel_name[i], d->out.v_ref, d->out.slip[i]);
    return FMU_OK;
}

const FmuModel fmu_model = {
    .identifier = "AbsController",
    .description = "ABS controller for a Formula Student car: complementary-filter speed and slip estimation, "
                   "per-wheel slip control (fuzzy PID-type TSK, PID, threshold rules or sliding mode) "
                   "cascaded with a PD caliper pressure loop",
    .author = FMU_AUTHOR,
    .version = "1.0",
    .vars = vars,
    .nvars = sizeof vars / sizeof vars[0],
    .data_size = sizeof(ControllerData),
    .can_handle_variable_step = 1,
    .default_step = 0.001,
    .default_stop = 3.0,
    .source_files = source_files,
    .exit_init = exit_init,
    .do_step = do_step,
    .init_dependencies = init_dependencies,
    .log_events_description = "A wheel entering or leaving ABS control",
};
