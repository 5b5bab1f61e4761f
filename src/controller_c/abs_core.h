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

#include "abs_peak.h"

#define ABS_NW 4 /* wheels */
#define ABS_NT 5 /* linguistic terms per fuzzy input: NB NS ZE PS PB */
#define ABS_PI 3.14159265358979323846

enum { ABS_FL = 0, ABS_FR = 1, ABS_RL = 2, ABS_RR = 3 };
enum { ABS_ALG_FUZZY = 1, ABS_ALG_PID = 2, ABS_ALG_THRESHOLD = 3, ABS_ALG_SMC = 4 };

/* Phases of the threshold algorithm. */
enum { THR_HOLD_DEC = 0, THR_DUMP = 1, THR_HOLD_REACC = 2, THR_BUILD_FAST = 3, THR_BUILD_SLOW = 4 };

typedef struct {
    int abs_enabled, algorithm, select_low_rear, gma, est_anchor, est_anchor_axle, stab, flt, tgt_mu_sched, tgt_peak;
    double pk_tau, pk_settle, pk_e_ref, pk_rate, pk_ds_min, pk_jump, pk_max, pk_dv, pk_dither, pk_dither_rear, pk_dither_T;
    double gma_dp0, gma_rate;
    double wheelbase, l_front, track_f, track_r, est_vy_tau, est_free_time;
    double stab_ay_rear, stab_ay_ref, stab_beta0, stab_k_beta, stab_r0, stab_k_r, stab_slip_max, stab_tau, stab_ay_turn;
    double flt_time, flt_p, flt_slip, flt_rate;
    double tgt_mu_ref, tgt_mu_exp, tgt_mu_tau, tgt_min, mass, CdA, ClA, rho_air;
    double slip_target, Ts, r_wheel, v_min, v_min_margin;
    double est_fc, est_up_gain, est_down_gain, est_down_gain_abs, est_a_tol_down, est_a_tol_up, est_bias_tau;
    double est_a_max, est_anchor_dv, est_bias_unc, est_bias_floor, est_anchor_gain, est_anchor_period_min;
    double est_anchor_vmin, est_anchor_p, est_anchor_slip, est_anchor_cx, est_anchor_rise, est_anchor_eps, est_anchor_settle, est_anchor_tmax;
    double est_p_brake, est_v_eps, est_wacc_tau, est_srate_tau;
    double act_p_on, act_p_off, act_slip, act_decel, act_slip_decel, act_exit_time, act_p_drop;
    double pd_kp, pd_td, pd_tau_d, pd_hold_band, pd_deadband;
    double sched_v, sched_min;
    double fz_ke, fz_kde, fz_k_pi, fz_k_pd;
    double fz_e_c[ABS_NT], fz_de_c[ABS_NT];
    double tsk_r[ABS_NT][ABS_NT], tsk_p[ABS_NT][ABS_NT], tsk_q[ABS_NT][ABS_NT]; /* [e term][de term] */
    double pid_kp, pid_ki, pid_kd;
    double thr_slip_offset, thr_dec, thr_dec_margin, thr_far, thr_acc, thr_acc_high, thr_rate_fast, thr_rate_slow, thr_rate_dump;
    double smc_k, smc_phi, smc_lambda, smc_J, smc_kb_front, smc_kb_rear;
} AbsParams;

typedef struct {
    double omega[ABS_NW]; /* wheel speeds [rad/s] */
    double a_x;           /* longitudinal accelerometer [m/s2] */
    double p[ABS_NW];     /* caliper pressures [Pa] */
    double p_master;      /* driver master-cylinder pressure [Pa] */
    double yaw_rate;      /* yaw rate gyro [rad/s], positive left (0 if the car has none) */
    double a_y;           /* lateral accelerometer [m/s2], positive left (0 if none) */
    double steer;         /* front road-wheel angle [rad], positive left (0 if unknown) */
} AbsInputs;

typedef struct {
    double u_valve[ABS_NW]; /* modulator command [-1, 1]: +1 apply, 0 hold, -1 dump */
    double v_ref;           /* estimated vehicle speed [m/s] */
    double slip[ABS_NW];    /* slip estimates [1] */
    double p_ref[ABS_NW];   /* pressure references [Pa] (p_master when inactive) */
    int active[ABS_NW];     /* ABS active on the wheel (0/1) */
    double a_wheel[ABS_NW]; /* filtered wheel circumferential acceleration [m/s2] */
    double ax_bias;         /* learned accelerometer bias [m/s2] */
    int phase[ABS_NW];      /* threshold algorithm phase (THR_*), -1 when not in use */
    int anchor_wheel;       /* rear wheel released for re-anchoring (ABS_RL, ABS_RR), -1 none */
    double gma_dp;          /* front pressure-reference difference GMA allows now [Pa] */
    double v_y;             /* estimated lateral speed at the CG [m/s] */
    double stab_ds;         /* front slip-target increase the stability logic asks for now [1] */
    double s_tgt[ABS_NW];   /* each wheel's slip target now (friction schedule, stability, low speed) [1] */
    double mu_hat;          /* friction in use the target schedule estimates, -1 before ABS acts [1] */
    int fault;              /* plausibility monitor tripped: driver pressure passed through (0/1) */
} AbsOutputs;

/* Inner loop (pressure PD) memory of one wheel. */
typedef struct {
    double e_prev, d_filt;
    int fresh; /* first tick after entry: no derivative sample yet */
} AbsInnerState;

typedef struct {
    double omega_prev, a_w;  /* wheel acceleration estimate */
    double slip, e_prev, de; /* slip, slip error, its filtered rate */
    double s_tgt;            /* this wheel's slip target now (slip_target after the stability logic) */
    int active, phase;
    double t_full;           /* time the reference has asked for full driver pressure */
    double p_int;            /* integrator / pressure memory of the slip controller [Pa] */
    double smc_int;          /* integral of slip error (sliding surface) [s] */
    double p_filt;           /* caliper pressure filtered like the slip rate (sliding mode) [Pa] */
    double p_ref;
    AbsInnerState inner;
    AbsPeakWheel pk;         /* online peak search (tgt_peak) */
} AbsWheelState;

/* Reference-wheel re-anchoring (one rear wheel released briefly while the
 * others are in ABS, so the estimate gets a free-rolling wheel again). */
typedef struct {
    int wheel;         /* released wheel, -1 when none */
    int next;          /* rear wheel to release next (alternates) */
    int have;          /* a candidate measurement exists */
    int n;             /* samples in the settled window */
    double t_since;    /* time since the estimate was last anchored (or ABS began) [s] */
    double t_run;      /* time into the current release [s] */
    double t_try;      /* time since the last release ended [s] */
    double m_ref;      /* released wheel's speed over the estimate where the flat window began [m/s] */
    double best;       /* its mean over the settled window [m/s] */
    double t_flat;     /* time the released wheel has stayed inside the settling band [s] */
    double sig_b;      /* accelerometer bias uncertainty [m/s2] */
    double p_hold;     /* rear select-low reference when the release began [Pa] */
    double gap0;       /* how far the wheel read below the estimate when released, 0 if unbraked then [m/s] */
    int emptied;       /* the released wheel's caliper has emptied in this release */
    int fails;         /* releases whose caliper never emptied, since the last measurement: the plant does not release */
} AbsAnchor;

typedef struct {
    AbsWheelState w[ABS_NW];
    double v_hat, v_wref, b_hat;
    int seeded;
    int was_braking;
    AbsAnchor anc;
    double gma_dp;     /* front pressure-reference difference allowed now [Pa] */
    double t_learn;    /* time the bias observer has been learning (not braking) [s] */
    double t_free[ABS_NW]; /* time each caliper has been empty (unbraked wheel) [s] */
    int partner[ABS_NW]; /* in ABS only as the axle partner (select-low, GMA) of the other wheel */
    double v_y;        /* lateral speed estimate at the CG [m/s] */
    double v_cg[ABS_NW]; /* each wheel's speed referred to the CG's longitudinal speed [m/s] */
    double v_hub[ABS_NW]; /* the estimate referred to each wheel hub's rolling direction [m/s] */
    double stab_ds;    /* outer-front slip-target increase of the stability logic [1] */
    int stab_outer;    /* the outer front wheel (opposite the rotation) */
    double t_flt;      /* time the plausibility monitor's condition has held [s] */
    double mu_hat;     /* friction in use estimated from the deceleration while in ABS, -1 before [1] */
    double a_cg;       /* the estimator's dv_x/dt [m/s2] */
    int fault;         /* monitor tripped: plain braking until the driver releases */
} AbsState;

/* Parameter table access (defaults, ranges; names as in the FMU). */
void abs_default_params(AbsParams *p);
/* 0 when valid; else writes a message naming the parameter into msg and returns nonzero. */
int abs_check_params(const AbsParams *p, char *msg, size_t msg_len);
/* Set/get by FMU variable name; 0 ok, -1 unknown name, -2 outside range or NaN. */
int abs_param_set(AbsParams *p, const char *name, double value);
int abs_param_get(const AbsParams *p, const char *name, double *value);

/* Reset state; seed the estimator from `in` and write idle outputs (in, out may be NULL). */
void abs_init(const AbsParams *p, AbsState *s, const AbsInputs *in, AbsOutputs *out);
/* One controller tick of length p->Ts. */
void abs_step(const AbsParams *p, AbsState *s, const AbsInputs *in, AbsOutputs *out);

/* Wheel i is released for re-anchoring now (the measured rear wheel, with
 * est_anchor_axle also its partner). */
int abs_anchor_released(const AbsParams *p, const AbsState *s, int i);

/* Building blocks (used by abs_step, exposed for tests and reuse). */
void abs_estimator_step(const AbsParams *p, AbsState *s, const AbsInputs *in);
void abs_friction_step(const AbsParams *p, AbsState *s, int braking);
void abs_memberships(const double c[ABS_NT], double x, double mu[ABS_NT]);
double abs_tsk(const AbsParams *p, double E, double dE);
double abs_inner_step(const AbsParams *p, AbsInnerState *s, double p_ref, double p_meas, double p_master);
void abs_slip_enter(const AbsParams *p, AbsWheelState *w, double p_meas);
/* Online peak search (abs_peak.c): reset at activation, update each tick in ABS, the target it asks for */
void abs_peak_reset(const AbsParams *p, AbsPeakWheel *k, int keep_target);
void abs_peak_pause(const AbsParams *p, AbsPeakWheel *k);
void abs_peak_step(const AbsParams *p, AbsPeakWheel *k, int wheel, abs_real slip, abs_real a_w, abs_real p_cal);
abs_real abs_peak_target(const AbsParams *p, const AbsPeakWheel *k, int wheel, abs_real v);
/* v, a_car: the estimator's speed and dv_x/dt (the threshold algorithm's -a is beyond the car's own deceleration) */
double abs_slip_control(const AbsParams *p, AbsWheelState *w, int wheel, double v, double a_car, double p_meas,
                        double p_master);

#endif
