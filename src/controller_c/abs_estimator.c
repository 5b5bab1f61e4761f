/* Vehicle speed and slip estimation: complementary filter of the integrated
 * accelerometer (high frequencies) and a wheel-speed reference (low
 * frequencies). While braking every wheel reads low by its slip, so the
 * reference comes from the least-braked wheel, is rate-limited against the
 * accelerometer, and pulls the estimate down only weakly; wheels reading above
 * the estimate (a wheel recovering during a dump) pull it up strongly.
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
        for (i = 0; i < ABS_NW; i++) {
            const double vw = in->omega[i] * r;
            if (vw > v_wheel) v_wheel = vw;
        }
    } else {
        v_wheel = 0.5 * (in->omega[ABS_FL] + in->omega[ABS_FR]) * r;
    }

    {
        const double a = in->a_x - s->b_hat;
        const double wc = 2.0 * ABS_PI * p->est_fc;
        double e, k;
        s->v_wref = clampd(v_wheel, s->v_wref + (a - p->est_a_tol_down) * Ts, s->v_wref + (a + p->est_a_tol_up) * Ts);
        if (s->v_wref < 0.0) s->v_wref = 0.0;
        e = s->v_wref - s->v_hat;
        k = wc;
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
        if (!braking && p->est_bias_tau > 0.0) s->b_hat -= Ts * (wc / p->est_bias_tau) * e;
    }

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
