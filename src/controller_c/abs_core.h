/* ABS controller core: estimator, slip controllers, inner pressure loop and
 * activation logic on plain flat structs. No FMI, no allocation, no I/O:
 * the same code compiles for an ECU or a HIL rig. The FMU glue is model.c.
 *
 * Conventions: wheel index 0 fl, 1 fr, 2 rl, 3 rr. SI units. a_x is the
 * longitudinal accelerometer = dv_x/dt (negative while braking). Slip is
 * (v - omega r)/v, positive while braking, 1 = locked.
 */
#ifndef ABS_CORE_H
#define ABS_CORE_H

#include <stddef.h>

#include "abs_real.h"
#include "abs_peak.h"

#define ABS_NW 4 /* wheels */
/* Samples the re-anchoring measurement window holds (a longer est_anchor_settle keeps every k-th tick) */
#define ABS_ANCHOR_WIN 16
#define ABS_NT 5 /* linguistic terms per fuzzy input: NB NS ZE PS PB */
#define ABS_PI ABS_R(3.14159265358979323846)

enum { ABS_FL = 0, ABS_FR = 1, ABS_RL = 2, ABS_RR = 3 };
enum { ABS_ALG_FUZZY = 1, ABS_ALG_PID = 2, ABS_ALG_THRESHOLD = 3, ABS_ALG_SMC = 4 };

/* Phases of the threshold algorithm. */
enum { THR_HOLD_DEC = 0, THR_DUMP = 1, THR_HOLD_REACC = 2, THR_BUILD_FAST = 3, THR_BUILD_SLOW = 4 };

/* Parameter fields with R their real type: the core uses abs_real, an FMU built on a float core keeps
 * a double copy of the same fields for its variable table (model.c). */
#define ABS_PARAMS_FIELDS(R)                                                                                           \
    int abs_enabled, algorithm, select_low_rear, gma, est_anchor, est_anchor_axle, stab, flt, tgt_mu_sched, tgt_peak;  \
    R pk_tau, pk_settle, pk_e_ref, pk_rate, pk_ds_min, pk_jump, pk_max, pk_dv, pk_dither, pk_dither_rear, pk_dither_T; \
    R gma_dp0, gma_rate, gma_psi_lim, gma_k_psi, gma_t_psi;                                                            \
    R wheelbase, l_front, track_f, track_r, est_vy_tau, est_free_time;                                                 \
    R stab_ay_rear, stab_ay_ref, stab_beta0, stab_k_beta, stab_r0, stab_k_r, stab_slip_max, stab_tau, stab_ay_turn;    \
    R stab_psi_rear, stab_psi0, stab_psi_ref, stab_psi_r, stab_psi_tau;                                                \
    R flt_time, flt_p, flt_slip, flt_rate;                                                                             \
    R tgt_mu_ref, tgt_mu_exp, tgt_mu_tau, tgt_min, mass, CdA, ClA, rho_air;                                            \
    R slip_target, Ts, r_wheel, v_min, v_min_margin;                                                                   \
    R est_fc, est_up_gain, est_down_gain, est_down_gain_abs, est_a_tol_down, est_a_tol_up, est_bias_tau;               \
    R est_a_max, est_anchor_dv, est_bias_unc, est_bias_floor, est_anchor_gain, est_anchor_period_min;                  \
    R est_anchor_vmin, est_anchor_trem, est_anchor_p, est_anchor_free, est_anchor_slip, est_anchor_cx,                 \
        est_anchor_rise, est_anchor_eps, est_anchor_settle, est_anchor_tmax;                                           \
    R est_p_brake, est_v_eps, est_wacc_tau, est_srate_tau;                                                             \
    R act_p_on, act_p_off, act_slip, act_decel, act_slip_decel, act_exit_time, act_p_drop;                             \
    R pd_kp, pd_td, pd_tau_d, pd_hold_band, pd_deadband;                                                               \
    R sched_v, sched_min;                                                                                              \
    R fz_ke, fz_kde, fz_k_pi, fz_k_pd;                                                                                 \
    R fz_e_c[ABS_NT], fz_de_c[ABS_NT];                                                                                 \
    R tsk_r[ABS_NT][ABS_NT], tsk_p[ABS_NT][ABS_NT], tsk_q[ABS_NT][ABS_NT]; /* [e term][de term] */                     \
    R pid_kp, pid_ki, pid_kd;                                                                                          \
    R thr_slip_offset, thr_dec, thr_dec_margin, thr_far, thr_acc, thr_acc_high, thr_rate_fast, thr_rate_slow,          \
        thr_rate_dump, thr_slip_rel, thr_dump_floor, thr_floor_hold, thr_sweep;                                        \
    R smc_k, smc_phi, smc_lambda, smc_J, smc_kb_front, smc_kb_rear;

/* Gain factors of the complementary filter's correction: 1, est_up_gain, est_down_gain, est_down_gain_abs */
enum { ABS_CF_BASE = 0, ABS_CF_UP = 1, ABS_CF_DOWN = 2, ABS_CF_DOWN_ABS = 3, ABS_CF_N = 4 };

/* Coefficients that depend on parameters only (the filters' exp() terms), computed by
 * abs_derive_params when parameters change, so that the tick evaluates no exp(). */
typedef struct {
    abs_real a_pd;           /* inner loop derivative low-pass: 1 - exp(-Ts / pd_tau_d) */
    abs_real a_wacc;         /* wheel acceleration low-pass: 1 - exp(-Ts / est_wacc_tau) */
    abs_real a_srate;        /* slip rate low-pass: 1 - exp(-Ts / est_srate_tau) */
    abs_real a_mu;           /* friction estimate low-pass: 1 - exp(-Ts / tgt_mu_tau), 1 without */
    abs_real a_cf[ABS_CF_N]; /* complementary filter 1 - exp(-k Ts), k = 2 pi est_fc x the gain factor ABS_CF_* */
    abs_real d_stab;         /* stability slip-target decay per tick: exp(-Ts / stab_tau), 0 without */
    abs_real d_psi;          /* heading rear-reduction decay per tick: exp(-Ts / stab_psi_tau), 0 without */
    abs_real d_vy;           /* lateral speed leak per tick: exp(-Ts / est_vy_tau) */
    abs_real d_learn;        /* bias uncertainty decay per learning tick: exp(-Ts / est_bias_tau) */
    /* Durations in whole ticks: timers count ticks, so that they expire at the same tick in the float
     * and the double build (a float sum of 15 x 0.001 is below 0.015) */
    int anc_stride, anc_nwin; /* re-anchoring window: a sample every anc_stride ticks, anc_nwin of them */
    int n_settle, n_tmax, n_period_min, n_free, n_flt,
        n_exit;                             /* est_anchor_settle, est_anchor_tmax,
                                               est_anchor_period_min, est_free_time, flt_time, act_exit_time */
    abs_real a_pk;                          /* peak search window weight: 1 - exp(-Ts / pk_tau) */
    int n_pk_settle, n_pk_valid, n_pk_dith; /* pk_settle, pk_tau / 2 (first slope), pk_dither_T */
} AbsDerived;

typedef struct {
    ABS_PARAMS_FIELDS(abs_real)
    AbsDerived k; /* not a parameter: abs_derive_params fills it */
} AbsParams;

/* Sensor inputs of one tick (R as in ABS_PARAMS_FIELDS). */
#define ABS_INPUTS_FIELDS(R)                                                            \
    R omega[ABS_NW]; /* wheel speeds [rad/s] */                                         \
    R a_x;           /* longitudinal accelerometer [m/s2] */                            \
    R p[ABS_NW];     /* caliper pressures [Pa] */                                       \
    R p_master;      /* driver master-cylinder pressure [Pa] */                         \
    R yaw_rate;      /* yaw rate gyro [rad/s], positive left (0 if the car has none) */ \
    R a_y;           /* lateral accelerometer [m/s2], positive left (0 if none) */      \
    R steer;         /* front road-wheel angle [rad], positive left (0 if unknown) */

typedef struct {
    ABS_INPUTS_FIELDS(abs_real)
} AbsInputs;

/* Outputs of one tick (R as in ABS_PARAMS_FIELDS). */
#define ABS_OUTPUTS_FIELDS(R)                                                                            \
    R u_valve[ABS_NW];  /* modulator command [-1, 1]: +1 apply, 0 hold, -1 dump */                       \
    R v_ref;            /* estimated vehicle speed [m/s] */                                              \
    R slip[ABS_NW];     /* slip estimates [1] */                                                         \
    R p_ref[ABS_NW];    /* pressure references [Pa] (p_master when inactive) */                          \
    int active[ABS_NW]; /* ABS active on the wheel (0/1) */                                              \
    R a_wheel[ABS_NW];  /* filtered wheel circumferential acceleration [m/s2] */                         \
    R ax_bias;          /* learned accelerometer bias [m/s2] */                                          \
    int phase[ABS_NW];  /* threshold algorithm phase (THR_*), -1 when not in use */                      \
    int anchor_wheel;   /* rear wheel released for re-anchoring (ABS_RL, ABS_RR), -1 none */             \
    R gma_dp;           /* front pressure-reference difference GMA allows now [Pa] */                    \
    R v_y;              /* estimated lateral speed at the CG [m/s] */                                    \
    R stab_ds;          /* front slip-target increase the stability logic asks for now [1] */            \
    R s_tgt[ABS_NW];    /* each wheel's slip target now (friction schedule, stability, low speed) [1] */ \
    R mu_hat;           /* friction in use the target schedule estimates, -1 before ABS acts [1] */      \
    int fault;          /* plausibility monitor tripped: driver pressure passed through (0/1) */

typedef struct {
    ABS_OUTPUTS_FIELDS(abs_real)
} AbsOutputs;

/* Inner loop (pressure PD) memory of one wheel. */
typedef struct {
    abs_real e_prev, d_filt;
    int fresh; /* first tick after entry: no derivative sample yet */
} AbsInnerState;

typedef struct {
    abs_real omega_prev, a_w;  /* wheel acceleration estimate */
    abs_real slip, e_prev, de; /* slip, slip error, its filtered rate */
    abs_real s_tgt;            /* this wheel's slip target now (slip_target after the stability logic) */
    int active, phase;
    int n_full;       /* ticks the reference has asked for full driver pressure */
    abs_real p_int;   /* integrator / pressure memory of the slip controller [Pa] */
    abs_real p_lo;    /* what the compensated sum of p_int's increments has not added yet [Pa] */
    abs_real smc_int; /* integral of slip error (sliding surface) [s] */
    abs_real p_filt;  /* caliper pressure filtered like the slip rate (sliding mode), like a_w (threshold) [Pa] */
    abs_real p_ref;
    abs_real p_flr; /* threshold: where the current dump stops (thr_dump_floor) [Pa] */
    AbsInnerState inner;
    AbsPeakWheel pk; /* online peak search (tgt_peak) */
    abs_real p_bon;  /* threshold: the balance pressure at the current dump's onset [Pa] */
} AbsWheelState;

/* Reference-wheel re-anchoring (one rear wheel released briefly while the
 * others are in ABS, so the estimate gets a free-rolling wheel again). */
typedef struct {
    int wheel;                    /* released wheel, -1 when none */
    int next;                     /* rear wheel to release next (alternates) */
    int n;                        /* samples since the released wheel counted as free */
    abs_real t_since;             /* time since the estimate was last anchored (or ABS began) [s] */
    int n_run;                    /* ticks into the current release */
    int n_try;                    /* ticks since the last release ended */
    abs_real win[ABS_ANCHOR_WIN]; /* released wheel's speed over the estimate, last samples (ring) [m/s] */
    abs_real best;                /* its mean over the settled window [m/s] */
    abs_real p_win;               /* the released caliper's pressure where that window began [Pa] */
    abs_real sig_b;               /* accelerometer bias uncertainty [m/s2] */
    abs_real p_hold;              /* rear select-low reference when the release began [Pa] */
    abs_real gap0;    /* how far the wheel read below the estimate when released, 0 if unbraked then [m/s] */
    abs_real dv_corr; /* what the wheel speeds have corrected the estimate by since the last anchor [m/s] */
    int emptied;      /* the released wheel's caliper has emptied in this release */
    int n_ok;         /* measurements taken in this stop */
    int fails;        /* releases whose caliper never emptied, since the last measurement: the plant does not release */
} AbsAnchor;

typedef struct {
    AbsWheelState w[ABS_NW];
    abs_real v_hat, v_wref, b_hat;
    abs_real v_lo; /* what the compensated sum of v_hat's increments has not added yet [m/s] */
    int seeded;
    int was_braking;
    AbsAnchor anc;
    AbsPeakSweep sweep[ABS_RL]; /* threshold: the front wheels' current runs up the curve (thr_sweep) */
    abs_real gma_dp;            /* front pressure-reference difference allowed now [Pa] */
    abs_real psi_e;             /* heading deviation since braking began: integral of r - v steer / L [rad] */
    abs_real psi_red;           /* rear slip-target reduction of the heading logic (stab_psi_rear) [1] */
    abs_real t_learn;           /* time the bias observer has been learning (not braking) [s] */
    abs_real learn_f;           /* exp(-t_learn / est_bias_tau), kept by multiplication (no exp() in the tick) */
    int n_free[ABS_NW];         /* ticks each caliper has been empty (unbraked wheel) */
    int partner[ABS_NW];        /* in ABS only as the axle partner (select-low, GMA) of the other wheel */
    abs_real v_y;               /* lateral speed estimate at the CG [m/s] */
    abs_real v_cg[ABS_NW];      /* each wheel's speed referred to the CG's longitudinal speed [m/s] */
    abs_real v_hub[ABS_NW];     /* the estimate referred to each wheel hub's rolling direction [m/s] */
    abs_real stab_ds;           /* outer-front slip-target increase of the stability logic [1] */
    int stab_outer;             /* the outer front wheel (opposite the rotation) */
    int n_flt;                  /* ticks the plausibility monitor's condition has held */
    abs_real mu_hat;            /* friction in use estimated from the deceleration while in ABS, -1 before [1] */
    abs_real a_cg;              /* the estimator's dv_x/dt [m/s2] */
    int fault;                  /* monitor tripped: plain braking until the driver releases */
} AbsState;

/* Parameter table access (defaults, ranges; names as in the FMU). */
enum { ABS_PARAM_REAL, ABS_PARAM_INT, ABS_PARAM_BOOL };
typedef struct {
    const char *name;
    size_t offset; /* in AbsParams */
    int kind;      /* ABS_PARAM_* */
    abs_real dflt, min, max;
    const char *unit; /* SI unit, "1" when dimensionless (NULL for integers and booleans) */
} AbsParamRow;
int abs_param_count(void);
const AbsParamRow *abs_param_row(int k); /* NULL outside 0 .. abs_param_count() - 1 */
abs_real abs_param_value(const AbsParams *p, int k);

/* Defaults, with the derived coefficients. */
void abs_default_params(AbsParams *p);
/* Recompute the coefficients that depend on parameters only (p->k). abs_default_params and
 * abs_param_set do it; call it after writing AbsParams fields directly, before abs_init/abs_step. */
void abs_derive_params(AbsParams *p);

/* Parameter errors as codes (no formatted output in the core): the check names the offending
 * row (and, for a cross-check, the row it conflicts with); abs_param_msg.c makes the message. */
typedef enum {
    ABS_PERR_NONE = 0,
    ABS_PERR_RANGE,         /* row outside [min, max], NaN, or an integer row not whole */
    ABS_PERR_MF_ORDER,      /* membership peak row not above the previous peak, other */
    ABS_PERR_ACT_P_ORDER,   /* act_p_off above act_p_on */
    ABS_PERR_THR_ACC_ORDER, /* thr_acc above thr_acc_high */
    ABS_PERR_THR_DUMP_SLIP, /* slip_target + thr_slip_offset not positive */
    ABS_PERR_BIAS_FLOOR     /* est_bias_floor above est_bias_unc */
} AbsParamErrorCode;
typedef struct {
    AbsParamErrorCode code;
    int row;   /* offending parameter (abs_param_row index), -1 with ABS_PERR_NONE */
    int other; /* the parameter it conflicts with, -1 for a range error */
} AbsParamError;
/* ABS_PERR_NONE when valid; else the first error found (err may be NULL). */
AbsParamErrorCode abs_params_validate(const AbsParams *p, AbsParamError *err);
/* The same check with a message naming the parameter (abs_param_msg.c: FMU, tests, PC tools;
 * not part of the ECU build). 0 when valid; else writes msg and returns nonzero. */
int abs_check_params(const AbsParams *p, char *msg, size_t msg_len);
/* Set/get by FMU variable name; 0 ok, -1 unknown name, -2 outside range or NaN. */
int abs_param_set(AbsParams *p, const char *name, abs_real value);
int abs_param_get(const AbsParams *p, const char *name, abs_real *value);

/* Reset state; seed the estimator from `in` and write idle outputs (in, out may be NULL). */
void abs_init(const AbsParams *p, AbsState *s, const AbsInputs *in, AbsOutputs *out);
/* One controller tick of length p->Ts. */
void abs_step(const AbsParams *p, AbsState *s, const AbsInputs *in, AbsOutputs *out);

/* Wheel i is released for re-anchoring now (the measured rear wheel, with
 * est_anchor_axle also its partner). */
int abs_anchor_released(const AbsParams *p, const AbsState *s, int i);
/* Brake torque per caliper pressure the models assume for a wheel (smc_kb_front / smc_kb_rear) [N.m/Pa];
 * inline: it sits in the tick's deepest paths */
static inline abs_real abs_brake_gain(const AbsParams *p, int wheel)
{
    return wheel < ABS_RL ? p->smc_kb_front : p->smc_kb_rear;
}

/* Building blocks (used by abs_step, exposed for tests and reuse). */
void abs_estimator_step(const AbsParams *p, AbsState *s, const AbsInputs *in);
void abs_friction_step(const AbsParams *p, AbsState *s, int braking);
void abs_memberships(const abs_real c[ABS_NT], abs_real x, abs_real mu[ABS_NT]);
abs_real abs_tsk(const AbsParams *p, abs_real E, abs_real dE);
abs_real abs_inner_step(const AbsParams *p, AbsInnerState *s, abs_real p_ref, abs_real p_meas, abs_real p_master);
void abs_slip_enter(const AbsParams *p, AbsWheelState *w, abs_real p_meas);
/* The threshold algorithm's dump slip for slip target s_tgt: s_tgt (1 + thr_slip_rel) + thr_slip_offset */
abs_real abs_thr_dump_slip(const AbsParams *p, abs_real s_tgt);
/* Online peak search (abs_peak.c): reset at activation, update each tick in ABS, the target it asks for */
void abs_peak_reset(const AbsParams *p, AbsPeakWheel *k, int keep_target);
void abs_peak_pause(const AbsParams *p, AbsPeakWheel *k);
void abs_peak_step(const AbsParams *p, AbsPeakWheel *k, int wheel, abs_real slip, abs_real a_w, abs_real p_cal);
abs_real abs_peak_target(const AbsParams *p, const AbsPeakWheel *k, int wheel, abs_real v);
/* ... and the threshold algorithm's runs up the curve (thr_sweep) */
void abs_sweep_step(const AbsParams *p, AbsPeakSweep *w, int wheel, abs_real slip, abs_real a_w, abs_real p_cal);
void abs_sweep_restart(AbsPeakSweep *w);
void abs_sweep_end(const AbsParams *p, AbsPeakSweep *w, AbsPeakWheel *k);
/* v, a_car: the estimator's speed and dv_x/dt (the threshold algorithm's -a is beyond the car's own deceleration) */
abs_real abs_slip_control(const AbsParams *p, AbsWheelState *w, int wheel, abs_real v, abs_real a_car, abs_real p_meas,
                          abs_real p_master);

#endif
