/* Outer loop: slip controllers that turn the slip estimate of one wheel into
 * a caliper pressure reference in [0, p_master]. All four share the
 * estimator, the inner pressure loop and the activation logic.
 */
#include <math.h>

#include "abs_core.h"

static abs_real clampd(abs_real x, abs_real lo, abs_real hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* The pressure memory's increment, as a compensated (Kahan) sum, clamped to [0, p_master]: in float
 * the increments of a few kPa per tick lose up to half an ulp of p_int (0.5 Pa at 80 bar) each, and in
 * an integrator that drifts by a few hundred Pa per second */
static void p_int_add(AbsWheelState *w, abs_real dp, abs_real p_master)
{
    const abs_real y = dp - w->p_lo;
    const abs_real t = w->p_int + y;
    w->p_lo = (t - w->p_int) - y;
    w->p_int = t;
    if (w->p_int < ABS_R(0.0) || w->p_int > p_master) {
        w->p_int = clampd(w->p_int, ABS_R(0.0), p_master);
        w->p_lo = ABS_R(0.0);
    }
}

/* Slip dynamics scale with 1/v, so fixed gains would get too aggressive at
 * low speed; scaling them with v keeps the loop gain roughly constant. */
static abs_real speed_scale(const AbsParams *p, abs_real v)
{
    if (p->sched_v <= ABS_R(0.0) || v >= p->sched_v) return ABS_R(1.0);
    return clampd(v / p->sched_v, p->sched_min, ABS_R(1.0));
}

/* Dump threshold: relative to the target, as the peak slip spans 0.04 (snow) to 0.2 */
abs_real abs_thr_dump_slip(const AbsParams *p, abs_real s_tgt)
{
    return s_tgt * (ABS_R(1.0) + p->thr_slip_rel) + p->thr_slip_offset;
}

void abs_slip_enter(const AbsParams *p, AbsWheelState *w, abs_real p_meas)
{
    w->smc_int = ABS_R(0.0);
    w->p_lo = ABS_R(0.0);
    w->p_filt = p_meas;
    w->n_full = 0;
    if (p->algorithm == ABS_ALG_THRESHOLD) {
        /* Entry means the wheel is already running into lock or about to: the first dump
         * has no floor (no balance pressure measured yet) */
        w->p_int = p_meas;
        w->p_flr = w->p_bon = ABS_R(0.0);
        w->phase = w->slip > abs_thr_dump_slip(p, w->s_tgt) ? THR_DUMP : THR_HOLD_DEC;
    } else {
        w->p_int = p_meas * (ABS_R(1.0) - p->act_p_drop);
        w->phase = -1;
    }
}

static abs_real fuzzy_pid(const AbsParams *p, AbsWheelState *w, abs_real sc, abs_real p_master)
{
    const abs_real e = w->s_tgt - w->slip;
    const abs_real E = clampd(p->fz_ke * e, -ABS_R(1.0), ABS_R(1.0));
    const abs_real dE = clampd(p->fz_kde * w->de, -ABS_R(1.0), ABS_R(1.0));
    const abs_real y = abs_tsk(p, E, dE);
    /* Incremental output integrates to a PI-like action, direct output adds PD-like action. */
    p_int_add(w, sc * p->fz_k_pi * y * p->Ts, p_master);
    return w->p_int + sc * p->fz_k_pd * y;
}

static abs_real pid(const AbsParams *p, AbsWheelState *w, abs_real sc, abs_real p_master)
{
    const abs_real e = w->s_tgt - w->slip;
    p_int_add(w, sc * p->pid_ki * e * p->Ts, p_master);
    return w->p_int + sc * (p->pid_kp * e + p->pid_kd * w->de);
}

#define THR_DEEP_DUMP ABS_R(4.0) /* dump-rate factor beyond twice the dump threshold */
#define THR_FLOOR_TAU ABS_R(0.1) /* time constant of a dump on below its floor [s] */

/* From the wheel's spin balance J a_w / r = r Fx - kb p: the caliper pressure that would keep the
 * slip where it is (the wheel decelerating with the car), p + J (a_w - a_car) / (r kb), with p
 * lagged like a_w. It stands for the tyre force the wheel carries now. */
static abs_real thr_balance(const AbsParams *p, const AbsWheelState *w, int wheel, abs_real a_car)
{
    return w->p_filt + p->smc_J * (w->a_w - a_car) / (p->r_wheel * abs_brake_gain(p, wheel));
}

/* A new dump cycle. Its floor is thr_dump_floor x the balance pressure at its onset: the wheel has
 * just passed the peak, so this is about the pressure the peak force carries; unlike the lock
 * pressure it does not include the overshoot the wheel's lag lets the build run into */
static void thr_start_dump(const AbsParams *p, AbsWheelState *w, int wheel, abs_real a_car)
{
    w->phase = THR_DUMP;
    w->p_bon = clampd(thr_balance(p, w, wheel, a_car), ABS_R(0.0), w->p_int);
    w->p_flr = p->thr_dump_floor * w->p_bon;
}

static abs_real threshold(const AbsParams *p, AbsWheelState *w, int wheel, abs_real a_car, abs_real p_meas,
                          abs_real p_master)
{
    const abs_real s_dump = abs_thr_dump_slip(p, w->s_tgt);
    const abs_real a = w->a_w;
    /* -a must lie beyond the car's own deceleration: on a high-grip road (an FS car stops at
     * about 2 g) a wheel rolling with the car would otherwise read as running into lock, and
     * its pressure would be held where it is instead of built up */
    const abs_real dec = p->thr_dec > p->thr_dec_margin - a_car ? p->thr_dec : p->thr_dec_margin - a_car;
    const int far = w->slip < p->thr_far * w->s_tgt;
    w->p_filt += p->k.a_wacc * (p_meas - w->p_filt); /* the caliper pressure lagged like a_w */
    switch (w->phase) {
    case THR_DUMP: {
        const int deep = w->slip > ABS_R(2.0) * s_dump;
        abs_real dp = -(deep ? THR_DEEP_DUMP : ABS_R(1.0)) * p->thr_rate_dump * p->Ts;
        /* the dump stops at its floor (the wheel's lag would otherwise carry it on to a
         * fraction of what the road carries); a wheel twice past the dump threshold (a friction
         * drop) is heading for lock: dump several times faster, below the floor, as an outlet
         * valve held open would */
        if (!deep && w->p_int + dp < w->p_flr) {
            /* ... unless the tyre carries clearly less than at the onset (the balance pressure is
             * the force it carries now): the wheel sits deep on a falling curve, which the floor
             * would keep it on. It then dumps on, gently (THR_FLOOR_TAU) */
            if (thr_balance(p, w, wheel, a_car) < p->thr_floor_hold * w->p_bon)
                dp = -w->p_int * p->Ts / THR_FLOOR_TAU;
            else
                dp = w->p_flr < w->p_int ? w->p_flr - w->p_int : ABS_R(0.0);
        }
        p_int_add(w, dp, p_master);
        /* Stop dumping once the wheel recovers: no longer decelerating hard and
         * back under the slip threshold, or clearly re-accelerating. */
        if ((a > -dec && w->slip < s_dump) || a > p->thr_acc) w->phase = THR_HOLD_REACC;
        break;
    }
    case THR_HOLD_REACC:
        if (a > p->thr_acc_high)
            w->phase = THR_BUILD_FAST;
        else if (w->slip > s_dump && a < p->thr_acc)
            /* past the threshold again before it re-accelerated: dump on, to the same floor (the
             * wheel's lag let the slip overshoot; holding where it is instead lets a noisy wheel
             * signal, whose re-acceleration never reads clearly, sit at deep slip) */
            w->phase = THR_DUMP;
        else if (a < p->thr_acc && w->slip < s_dump)
            w->phase = THR_BUILD_SLOW;
        break;
    case THR_BUILD_FAST:
        p_int_add(w, p->thr_rate_fast * p->Ts, p_master);
        if (a < p->thr_acc_high) w->phase = THR_HOLD_REACC;
        break;
    case THR_BUILD_SLOW:
        /* far below the target (after a deep dump, or a target the stability logic raised) the
         * wheel is nowhere near its peak: build fast, and hold only at twice -a (a wheel
         * decelerating that hard is running into lock on a low-friction road whatever its slip) */
        p_int_add(w, (far ? p->thr_rate_fast : p->thr_rate_slow) * p->Ts, p_master);
        if (w->slip > s_dump)
            thr_start_dump(p, w, wheel, a_car);
        else if (a < (far ? -ABS_R(2.0) * dec : -dec))
            w->phase = THR_HOLD_DEC;
        break;
    default: /* THR_HOLD_DEC */
        if (w->slip > s_dump)
            thr_start_dump(p, w, wheel, a_car);
        else if (a > (far ? -ABS_R(2.0) * dec : -dec))
            w->phase = THR_BUILD_SLOW;
        break;
    }
    p_int_add(w, ABS_R(0.0), p_master); /* hold phases too: p_master may have fallen */
    return w->p_int;
}

/* Sliding mode on slip with an integral sliding surface
 *   sigma = (s - s*) + lambda int (s - s*) dt,
 * reaching law sigma' = -k sat(sigma / phi), and the equivalent control taken
 * incrementally from the measured slip rate: ds/dt grows by r kb / (J v) per
 * Pa of caliper pressure, so no tyre force model is needed. */
static abs_real smc(const AbsParams *p, AbsWheelState *w, int wheel, abs_real v, abs_real p_meas)
{
    const abs_real err = w->slip - w->s_tgt;
    const abs_real kb = abs_brake_gain(p, wheel);
    const abs_real sdot = -w->de; /* e = s* - s */
    abs_real sigma, sdot_des, lim;
    w->smc_int += err * p->Ts;
    lim = p->smc_lambda > ABS_R(0.0) ? p->smc_phi / p->smc_lambda : ABS_R(0.0); /* anti-windup */
    w->smc_int = clampd(w->smc_int, -lim, lim);
    sigma = err + p->smc_lambda * w->smc_int;
    sdot_des = -p->smc_k * clampd(sigma / p->smc_phi, -ABS_R(1.0), ABS_R(1.0)) - p->smc_lambda * err;
    /* The slip rate is low-pass filtered; the pressure it responds to must be
     * filtered alike, or the increment chases a stale rate and limit-cycles. */
    w->p_filt = p->est_srate_tau > ABS_R(0.0) ? w->p_filt + (p_meas - w->p_filt) * p->k.a_srate : p_meas;
    return w->p_filt + (sdot_des - sdot) * p->smc_J * v / (p->r_wheel * kb);
}

abs_real abs_slip_control(const AbsParams *p, AbsWheelState *w, int wheel, abs_real v, abs_real a_car, abs_real p_meas,
                          abs_real p_master)
{
    const abs_real sc = speed_scale(p, v);
    abs_real pr;
    switch (p->algorithm) {
    case ABS_ALG_PID: pr = pid(p, w, sc, p_master); break;
    case ABS_ALG_THRESHOLD: pr = threshold(p, w, wheel, a_car, p_meas, p_master); break;
    case ABS_ALG_SMC: pr = smc(p, w, wheel, v, p_meas); break;
    default: pr = fuzzy_pid(p, w, sc, p_master); break;
    }
    if (!(pr > ABS_R(0.0))) pr = ABS_R(0.0); /* NaN-safe */
    return pr < p_master ? pr : p_master;
}
