/* Vehicle speed and slip estimation: complementary filter of the integrated
 * accelerometer (high frequencies) and a wheel-speed reference (low
 * frequencies). While braking every wheel reads low by its slip, so the
 * reference comes from the least-braked wheel, is rate-limited against the
 * accelerometer, and pulls the estimate down only weakly; wheels reading above
 * the estimate (a wheel recovering during a dump) pull it up strongly.
 *
 * While every wheel runs at controlled slip the wheel speeds no longer pin the
 * estimate (a slip-aware reference omega r / (1 - slip*) is circular: the
 * controller puts the wheel there whatever the estimate says), so an
 * accelerometer bias integrates unseen. The core therefore releases one rear
 * wheel now and then (abs_core.c); once unbraked it rolls at the car's speed
 * (up to est_anchor_slip) and re-anchors the estimate and the bias.
 */
#include <math.h>

#include "abs_core.h"

static double clampd(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* First-order low-pass step, exact for a constant input over the tick. */
static double lowpass(double y, double x, double tau, double Ts)
{
    if (tau <= 0.0) return x;
    return y + (x - y) * (1.0 - exp(-Ts / tau));
}

/* Slip of an unbraked wheel while the car decelerates at `decel` (> 0): the
 * tyre must decelerate the wheel's inertia, i.e. push it like a driven wheel,
 * so the wheel runs slightly faster than the car (negative slip). */
static double free_slip(const AbsParams *p, double decel)
{
    const double d = decel > 0.0 ? decel : 0.0;
    return p->est_anchor_slip - p->smc_J * d / (p->r_wheel * p->r_wheel * p->est_anchor_cx);
}

/* The released reference wheel: once its caliper is empty, follow how far it
 * reads above the estimate; when it has settled (spun up), it is the car's
 * speed. The correction also says how wrong the integrated accelerometer was
 * since the last anchor, i.e. the bias. */
static void anchor_measure(const AbsParams *p, AbsState *s, const AbsInputs *in, double decel)
{
    AbsAnchor *a = &s->anc;
    const int w = a->wheel;
    if (w < 0) return;
    a->t_run += p->Ts;
    if (in->p[w] < p->est_anchor_p) {
        const double m = in->omega[w] * p->r_wheel / (1.0 - free_slip(p, decel)) - s->v_hat;
        /* Settled: within est_anchor_eps of where the window began for
         * est_anchor_settle (spin-up and the tyre's overshoot are over). */
        if (!a->have || fabs(m - a->m_ref) > p->est_anchor_eps) {
            a->m_ref = a->best = m;
            a->n = 1;
            a->t_flat = 0.0;
            a->have = 1;
        } else {
            a->n++;
            a->best += (m - a->best) / a->n; /* running mean over the window */
            a->t_flat += p->Ts;
        }
        if (a->t_flat >= p->est_anchor_settle) {
            /* An unbraked wheel is the fastest one; if a braked wheel reads
             * higher, the released one has not recovered (e.g. residual
             * caliper pressure on ice): no measurement. */
            int j, plausible = 1;
            for (j = 0; j < ABS_NW; j++)
                if (j != w && in->omega[j] * p->r_wheel > in->omega[w] * p->r_wheel + p->est_anchor_eps) plausible = 0;
            /* Released at slip s (relative to the estimate), a free wheel gains
             * about s v over the estimate's trajectory, less the estimate's
             * error; gaining much less means it never came free (residual
             * caliper torque on ice), not that the estimate is that far off. */
            if (a->gap0 > 0.0 && a->best < -(1.0 - p->est_anchor_rise) * a->gap0) plausible = 0;
            if (!plausible) {
                a->wheel = -1;
                a->t_try = 0.0;
                return;
            }
            {
                const double T = a->t_since > p->est_anchor_period_min ? a->t_since : p->est_anchor_period_min;
                const double dv = a->best;
                s->v_hat += dv;
                if (s->v_hat < 0.0) s->v_hat = 0.0;
                /* A drift well beyond any bias we allow for (twice the bound,
                 * to leave room for noise) is not a bias (yaw, wheel not free
                 * after all): correct the speed, do not learn. */
                if (fabs(a->best) <= 2.0 * p->est_bias_unc * T) {
                    /* within the measurement band the correction is noise, not bias */
                    const double dv_b = dv > 0.0 ? (dv > p->est_anchor_eps ? dv - p->est_anchor_eps : 0.0)
                                                 : (dv < -p->est_anchor_eps ? dv + p->est_anchor_eps : 0.0);
                    s->b_hat -= clampd(p->est_anchor_gain * dv_b / T, -a->sig_b, a->sig_b);
                    a->sig_b *= 1.0 - p->est_anchor_gain;
                    if (a->sig_b < p->est_bias_floor) a->sig_b = p->est_bias_floor;
                }
            }
            a->wheel = -1;
            a->t_since = 0.0;
            a->t_try = 0.0;
            return;
        }
    }
    if (a->t_run >= p->est_anchor_tmax) { /* never spun up (or caliper never emptied): no measurement */
        a->wheel = -1;
        a->t_try = 0.0;
    }
}

void abs_estimator_step(const AbsParams *p, AbsState *s, const AbsInputs *in)
{
    const double Ts = p->Ts, r = p->r_wheel;
    const int braking = in->p_master > p->est_p_brake;
    double v_wheel = 0.0; /* road speed of the wheel reference */
    int i;

    /* Braked, the fastest wheel is the least braked one. Unbraked, the rear
     * wheels are driven (they spin under traction), and the mean of the two
     * undriven fronts is the axle-centre speed even in a corner. */
    if (braking) {
        /* The released reference wheel is measured on its own (anchor_measure):
         * chasing it here while it spins up would blur that measurement. */
        for (i = 0; i < ABS_NW; i++) {
            const double vw = in->omega[i] * r;
            if (vw > v_wheel && i != s->anc.wheel) v_wheel = vw;
        }
    } else {
        v_wheel = 0.5 * (in->omega[ABS_FL] + in->omega[ABS_FR]) * r;
    }

    {
        /* Plausibility: no tyre decelerates the car beyond mu_max g, and a
         * braked car does not speed up. */
        const double a = clampd(in->a_x - s->b_hat, -p->est_a_max, braking ? 0.0 : p->est_a_max);
        const double wc = 2.0 * ABS_PI * p->est_fc;
        double e, k;
        s->v_wref = clampd(v_wheel, s->v_wref + (a - p->est_a_tol_down) * Ts, s->v_wref + (a + p->est_a_tol_up) * Ts);
        if (s->v_wref < 0.0) s->v_wref = 0.0;
        e = s->v_wref - s->v_hat;
        k = wc;
        if (braking) {
            /* A wheel in ABS whose controller has asked for (nearly) no pressure,
             * caliper empty, for est_anchor_tmax is unbraked and spun up: it rolls
             * at the car's speed. An estimate above it is too high (e.g. lifted
             * by a wheel's overshoot on a friction jump) and, left alone, would
             * keep the brakes released, since every wheel then looks slipping. */
            double v_free = -1.0;
            for (i = 0; i < ABS_NW; i++) {
                const int empty = s->w[i].active && s->w[i].p_ref < p->est_anchor_p && in->p[i] < p->est_anchor_p;
                s->t_free[i] = empty ? s->t_free[i] + Ts : 0.0;
                if (s->t_free[i] >= p->est_anchor_tmax && i != s->anc.wheel) {
                    const double vf = in->omega[i] * r / (1.0 - free_slip(p, -a));
                    if (vf > v_free) v_free = vf;
                }
            }
            if (v_free >= 0.0 && v_free < s->v_hat) {
                s->v_hat += (1.0 - exp(-wc * p->est_up_gain * Ts)) * (v_free - s->v_hat);
                e = s->v_wref - s->v_hat;
            }
        }
        if (braking) {
            /* In ABS every wheel runs at target slip by design, so a low wheel
             * reference says nothing about the car: only wheels reading high
             * (recovering in a dump) may correct the integrated accelerometer. */
            int any_abs = 0;
            for (i = 0; i < ABS_NW; i++) any_abs |= s->w[i].active;
            k *= e > 0.0 ? p->est_up_gain : (any_abs ? p->est_down_gain_abs : p->est_down_gain);
        }
        /* Correction discretised exactly (pole exp(-k Ts)) so the measured
         * cut-off equals est_fc even when est_fc Ts is not small. */
        s->v_hat += Ts * a + (1.0 - exp(-k * Ts)) * e;
        if (s->v_hat < 0.0) s->v_hat = 0.0;
        /* Bias learning (PI observer) only while wheel speeds are trustworthy. */
        if (!braking && p->est_bias_tau > 0.0) {
            s->b_hat -= Ts * (wc / p->est_bias_tau) * e;
            if (s->t_learn < 100.0 * p->est_bias_tau) s->t_learn += Ts;
        }
    }
    anchor_measure(p, s, in, -clampd(in->a_x - s->b_hat, -p->est_a_max, 0.0));

    {
        const double vd = s->v_hat > p->est_v_eps ? s->v_hat : p->est_v_eps;
        for (i = 0; i < ABS_NW; i++) {
            AbsWheelState *w = &s->w[i];
            const double a_raw = r * (in->omega[i] - w->omega_prev) / Ts;
            double e, de_raw;
            w->a_w = lowpass(w->a_w, a_raw, p->est_wacc_tau, Ts);
            w->omega_prev = in->omega[i];
            w->slip = clampd((s->v_hat - in->omega[i] * r) / vd, -1.0, 1.0);
            e = p->slip_target - w->slip;
            de_raw = (e - w->e_prev) / Ts;
            w->de = lowpass(w->de, de_raw, p->est_srate_tau, Ts);
            w->e_prev = e;
        }
    }
}
