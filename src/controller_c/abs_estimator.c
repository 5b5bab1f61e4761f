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

static abs_real clampd(abs_real x, abs_real lo, abs_real hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* Contact point of wheel i relative to the CG: x ahead, y to the left. */
static void wheel_pos(const AbsParams *p, int i, abs_real *x, abs_real *y)
{
    const abs_real t = i < ABS_RL ? p->track_f : p->track_r;
    *x = i < ABS_RL ? p->l_front : p->l_front - p->wheelbase;
    *y = (i == ABS_FL || i == ABS_RL) ? ABS_R(0.5) * t : -ABS_R(0.5) * t;
}

/* A wheel hub moves at (v_x - r y, v_y + r x) in the body frame; a front wheel
 * rolls along its steered direction. In a turn the inner wheels roll slower
 * than the CG and the outer ones faster (yaw rate times half-track), so each
 * wheel speed is referred to the CG's longitudinal speed before it enters the
 * estimator, and the estimate is referred back to each hub for its slip. */
static void refer_wheels(const AbsParams *p, AbsState *s, const AbsInputs *in, int to_cg)
{
    const abs_real r = in->yaw_rate;
    /* cos and sin of the road-wheel angle by their Taylor series (|d| <= 0.7 rad: errors
     * below 2e-6): no libm trigonometry in the tick */
    const abs_real d = clampd(in->steer, -ABS_R(0.7), ABS_R(0.7)), d2 = d * d;
    const abs_real c =
        ABS_R(1.0) -
        d2 / ABS_R(2.0) *
            (ABS_R(1.0) - d2 / ABS_R(12.0) * (ABS_R(1.0) - d2 / ABS_R(30.0) * (ABS_R(1.0) - d2 / ABS_R(56.0))));
    const abs_real sn =
        d * (ABS_R(1.0) -
             d2 / ABS_R(6.0) *
                 (ABS_R(1.0) - d2 / ABS_R(20.0) * (ABS_R(1.0) - d2 / ABS_R(42.0) * (ABS_R(1.0) - d2 / ABS_R(72.0)))));
    int i;
    for (i = 0; i < ABS_NW; i++) {
        const abs_real ci = i < ABS_RL ? c : ABS_R(1.0), si = i < ABS_RL ? sn : ABS_R(0.0);
        abs_real x, y;
        wheel_pos(p, i, &x, &y);
        if (to_cg)
            s->v_cg[i] = (in->omega[i] * p->r_wheel - (s->v_y + r * x) * si) / ci + r * y;
        else
            s->v_hub[i] = (s->v_hat - r * y) * ci + (s->v_y + r * x) * si;
    }
}

/* First-order low-pass step, exact for a constant input over the tick: gain a = 1 - exp(-Ts / tau)
 * (abs_derive_params); no lag (tau 0) passes x through. */
static abs_real lowpass(abs_real y, abs_real x, abs_real tau, abs_real a)
{
    if (tau <= ABS_R(0.0)) return x;
    return y + (x - y) * a;
}

/* Slip of a (nearly) unbraked wheel while the car decelerates at `decel` (> 0):
 * the tyre must decelerate the wheel's inertia, i.e. push it like a driven
 * wheel (negative slip), and carry the residual caliper torque kb p_cal (a
 * caliper emptying to its last bar or two drains slowly; the wheel has long
 * spun up by then). From J a_w / r = r Fx - kb p with a_w = -decel, Fx = cx s. */
static abs_real free_slip(const AbsParams *p, int wheel, abs_real decel, abs_real p_cal)
{
    const abs_real d = decel > ABS_R(0.0) ? decel : ABS_R(0.0);
    const abs_real kb = abs_brake_gain(p, wheel);
    const abs_real pc = p_cal > ABS_R(0.0) ? p_cal : ABS_R(0.0);
    return p->est_anchor_slip + (kb * pc * p->r_wheel - p->smc_J * d) / (p->r_wheel * p->r_wheel * p->est_anchor_cx);
}

/* A quarter of the car's braking force: mass times the estimator's deceleration (in ABS, at the
 * friction limit) over four wheels [N]. */
static abs_real quarter_brake_force(const AbsParams *p, const AbsState *s)
{
    return ABS_R(0.25) * p->mass * (s->a_cg < ABS_R(0.0) ? -s->a_cg : ABS_R(0.0));
}

/* Share of that force a residual caliper force must reach to possibly hold a released wheel below
 * the car's speed: a rear wheel carries about half a quarter of it, and holding it spun down takes
 * about half of that. */
#define ANCHOR_HOLD_SHARE ABS_R(0.25)

/* Could the caliper's residual pressure p_res keep the released wheel from spinning up? Only where
 * its brake force is a fair share of what the tyres carry (ice), not on a road that brakes the car
 * hard: there a wheel that gains less than its slip said means the estimate was high. */
static int residual_may_hold(const AbsParams *p, const AbsState *s, int w, abs_real p_res)
{
    return abs_brake_gain(p, w) * p_res / p->r_wheel > ANCHOR_HOLD_SHARE * quarter_brake_force(p, s);
}

/* Caliper pressure below which the released wheel counts as free: est_anchor_p, or more where the
 * car brakes hard, as long as the residual brake force stays a small share (est_anchor_free) of
 * the wheel's part of the braking force (its slip, est_anchor_cx, is then small and free_slip
 * accounts for it). The caliper drains its last bars slowly, and the wheel has spun up long before. */
static abs_real anchor_free_p(const AbsParams *p, const AbsState *s, int w)
{
    const abs_real p_free = p->est_anchor_free * quarter_brake_force(p, s) * p->r_wheel / abs_brake_gain(p, w);
    return p_free > p->est_anchor_p ? p_free : p->est_anchor_p;
}

/* Settled: the released wheel's samples over the last est_anchor_settle lie within
 * est_anchor_eps (spin-up and the tyre's overshoot are over); their mean is the measurement. A
 * sliding window: one restarted at each excursion ended a whole window later when an excursion
 * fell near its end, which a change of 1e-7 in any parameter decided. `last`: the newest sample's
 * index (samples are kept every anc_stride ticks). */
static int window_settled(const AbsParams *p, AbsAnchor *a, int last)
{
    const int n = p->k.anc_nwin;
    abs_real lo = a->win[last % ABS_ANCHOR_WIN], hi = lo, sum = ABS_R(0.0);
    int j;
    for (j = 0; j < n; j++) {
        const abs_real x = a->win[(last - j) % ABS_ANCHOR_WIN];
        lo = x < lo ? x : lo;
        hi = x > hi ? x : hi;
        sum += x;
    }
    if (hi - lo > p->est_anchor_eps) return 0;
    a->best = sum / (abs_real)n;
    return 1;
}

/* The released reference wheel: once its caliper is empty, follow how far it
 * reads above the estimate; when it has settled (spun up), it is the car's
 * speed. The correction also says how wrong the integrated accelerometer was
 * since the last anchor, i.e. the bias. */
static void anchor_measure(const AbsParams *p, AbsState *s, const AbsInputs *in, abs_real decel)
{
    AbsAnchor *a = &s->anc;
    const int w = a->wheel;
    if (w < 0) return;
    a->n_run++;
    if (in->p[w] < anchor_free_p(p, s, w)) {
        const abs_real m = s->v_cg[w] / (ABS_R(1.0) - free_slip(p, w, decel, in->p[w])) - s->v_hat;
        a->emptied = 1;
        if (a->n == 0) a->p_win = in->p[w];
        if (a->n % p->k.anc_stride == 0) a->win[(a->n / p->k.anc_stride) % ABS_ANCHOR_WIN] = m;
        a->n++;
        if (a->n - 1 >= p->k.n_settle && window_settled(p, a, (a->n - 1) / p->k.anc_stride)) {
            /* An unbraked wheel is the fastest one; if a braked wheel reads
             * higher, the released one has not recovered (e.g. residual
             * caliper pressure on ice): no measurement. */
            int j, plausible = 1;
            for (j = 0; j < ABS_NW; j++)
                if (j != w && !abs_anchor_released(p, s, j) && s->v_cg[j] > s->v_cg[w] + p->est_anchor_eps)
                    plausible = 0;
            /* Released at slip s (relative to the estimate), a free wheel gains
             * about s v over the estimate's trajectory, less the estimate's
             * error; gaining much less means it never came free (residual
             * caliper torque on ice), not that the estimate is that far off. */
            if (a->gap0 > ABS_R(0.0) && a->best < -(ABS_R(1.0) - p->est_anchor_rise) * a->gap0 &&
                residual_may_hold(p, s, w, a->p_win))
                plausible = 0;
            if (!plausible) {
                a->wheel = -1;
                a->n_try = 0;
                return;
            }
            {
                const abs_real T = a->t_since > p->est_anchor_period_min ? a->t_since : p->est_anchor_period_min;
                /* the accelerometer's own error since the last anchor: the measured correction plus
                 * what the wheel speeds corrected meanwhile (a friction drop pulls the estimate down
                 * through the wheels, and that is no accelerometer bias) */
                const abs_real dv = a->best + a->dv_corr;
                s->v_hat += a->best;
                if (s->v_hat < ABS_R(0.0)) s->v_hat = ABS_R(0.0);
                /* A drift well beyond any bias we allow for (twice the bound,
                 * to leave room for noise) is not a bias (yaw, wheel not free
                 * after all): correct the speed, do not learn. */
                if (abs_fabs(dv) <= ABS_R(2.0) * p->est_bias_unc * T) {
                    /* within the measurement band the correction is noise, not bias */
                    const abs_real dv_b = dv > ABS_R(0.0)
                                              ? (dv > p->est_anchor_eps ? dv - p->est_anchor_eps : ABS_R(0.0))
                                              : (dv < -p->est_anchor_eps ? dv + p->est_anchor_eps : ABS_R(0.0));
                    s->b_hat -= clampd(p->est_anchor_gain * dv_b / T, -a->sig_b, a->sig_b);
                    a->sig_b *= ABS_R(1.0) - p->est_anchor_gain;
                    if (a->sig_b < p->est_bias_floor) a->sig_b = p->est_bias_floor;
                }
            }
            a->wheel = -1;
            a->t_since = ABS_R(0.0);
            a->dv_corr = ABS_R(0.0);
            a->n_try = 0;
            a->fails = 0;
            a->n_ok++;
            return;
        }
    }
    if (a->n_run >= p->k.n_tmax) { /* never spun up (or caliper never emptied): no measurement */
        a->wheel = -1;
        a->n_try = 0;
        if (!a->emptied) a->fails++; /* dumped for est_anchor_tmax and still braked: no release possible */
    }
}

/* Seeded from zeros (every wheel and the estimate exactly 0), then wheel speeds
 * that no acceleration reaches in one tick: the zeros were no measurement (a
 * master such as fmpy's simulate_ssp feeds 0 on the first step). Seed again
 * from the wheels; rate-limited up from 0 the estimate read 17.6 m/s after 1 s
 * at a true 27.8 m/s. A car pulling away from rest stays below the bound. */
static void reseed_after_zeros(const AbsParams *p, AbsState *s, const AbsInputs *in)
{
    abs_real v = ABS_R(0.0);
    int i;
    if (s->v_hat != ABS_R(0.0) || s->v_wref != ABS_R(0.0)) return;
    for (i = 0; i < ABS_NW; i++)
        if (s->w[i].omega_prev != ABS_R(0.0)) return;
    /* the wheel reference of abs_estimator_step: a driven rear wheel spinning up
     * at launch is no measure of the car's speed */
    if (in->p_master > p->est_p_brake) {
        for (i = 0; i < ABS_NW; i++)
            if (in->omega[i] * p->r_wheel > v) v = in->omega[i] * p->r_wheel;
    } else {
        v = ABS_R(0.5) * (in->omega[ABS_FL] + in->omega[ABS_FR]) * p->r_wheel;
    }
    if (!(v > (p->est_a_max + p->est_a_tol_up) * p->Ts)) return;
    s->v_hat = s->v_wref = v;
    s->v_lo = ABS_R(0.0);
    for (i = 0; i < ABS_NW; i++) s->w[i].omega_prev = in->omega[i];
}

/* The wheels' speed reference: braked, the fastest wheel is the least braked one. Unbraked, the
 * rear wheels are driven (they spin under traction), and the mean of the two undriven fronts is
 * the axle-centre speed even in a corner. */
static abs_real wheel_reference(const AbsState *s, int braking)
{
    abs_real v_wheel = ABS_R(0.0);
    int i;
    if (!braking) return ABS_R(0.5) * (s->v_cg[ABS_FL] + s->v_cg[ABS_FR]);
    /* The released reference wheel is measured on its own (anchor_measure):
     * chasing it here while it spins up would blur that measurement. */
    for (i = 0; i < ABS_NW; i++)
        if (s->v_cg[i] > v_wheel && i != s->anc.wheel) v_wheel = s->v_cg[i];
    return v_wheel;
}

/* A wheel in ABS whose controller has asked for (nearly) no pressure, caliper empty, for
 * est_free_time is unbraked and spun up: it rolls at the car's speed. An estimate above it is
 * too high (e.g. lifted by a wheel's overshoot on a friction jump) and, left alone, would keep
 * the brakes released, since every wheel then looks slipping. `a`: the car's dv_x/dt. */
static void free_wheel_correction(const AbsParams *p, AbsState *s, const AbsInputs *in, abs_real a)
{
    abs_real v_free = -ABS_R(1.0);
    int i;
    for (i = 0; i < ABS_NW; i++) {
        const int empty = s->w[i].active && s->w[i].p_ref < p->est_anchor_p && in->p[i] < p->est_anchor_p;
        s->n_free[i] = empty ? s->n_free[i] + 1 : 0;
        if (s->n_free[i] >= p->k.n_free && i != s->anc.wheel) {
            const abs_real vf = s->v_cg[i] / (ABS_R(1.0) - free_slip(p, i, -a, in->p[i]));
            if (vf > v_free) v_free = vf;
        }
    }
    if (v_free >= ABS_R(0.0) && v_free < s->v_hat) {
        const abs_real c = p->k.a_cf[ABS_CF_UP] * (v_free - s->v_hat);
        s->v_hat += c;
        s->anc.dv_corr += c;
    }
}

/* The complementary filter's correction gain for the wheel reference's error e. In ABS every
 * wheel runs at target slip by design, so a low wheel reference says nothing about the car:
 * only wheels reading high (recovering in a dump) may correct the integrated accelerometer. */
static int correction_gain(const AbsState *s, abs_real e, int braking)
{
    int i, any_abs = 0;
    if (!braking) return ABS_CF_BASE;
    for (i = 0; i < ABS_NW; i++) any_abs |= s->w[i].active;
    return e > ABS_R(0.0) ? ABS_CF_UP : (any_abs ? ABS_CF_DOWN_ABS : ABS_CF_DOWN);
}

/* The estimate's step: the accelerometer integrated plus the correction towards the wheel
 * reference (discretised exactly, pole exp(-k Ts), so the measured cut-off equals est_fc even
 * when est_fc Ts is not small), as a compensated (Kahan) sum: in float each 1 ms increment
 * (1e-3 of v) loses up to half an ulp of v, and over a stop that adds up to mm/s; v_lo carries
 * what the sum dropped. */
static void integrate(const AbsParams *p, AbsState *s, abs_real a, abs_real e, int cf, int braking)
{
    abs_real corr = p->k.a_cf[cf] * e, y, t;
    /* Anchored in this stop, the accelerometer's error since is within the bias uncertainty's
     * drift (sig_b t_since): the wheels may lift the estimate no further above the integrated
     * accelerometer. A braked wheel can overshoot the car's speed as it spins back up (the
     * tyre's force lags by its relaxation length, most at low speed), and chasing it would
     * read slip that is not there and release the brakes. */
    if (braking && s->anc.n_ok > 0 && corr > ABS_R(0.0)) {
        const abs_real room = s->anc.sig_b * s->anc.t_since + p->est_anchor_eps - s->anc.dv_corr;
        if (corr > room) corr = room > ABS_R(0.0) ? room : ABS_R(0.0);
    }
    y = p->Ts * a + corr - s->v_lo;
    t = s->v_hat + y;
    if (braking) s->anc.dv_corr += corr;
    s->v_lo = (t - s->v_hat) - y;
    s->v_hat = t;
    if (s->v_hat < ABS_R(0.0)) s->v_hat = s->v_lo = ABS_R(0.0);
}

/* Lateral speed from the kinematics v_y' = a_y - r v_x, with a leak against sensor drift; it
 * couples into dv_x/dt. */
static void lateral_speed(const AbsParams *p, AbsState *s, const AbsInputs *in)
{
    if (p->est_vy_tau > ABS_R(0.0)) {
        s->v_y = (s->v_y + p->Ts * (in->a_y - in->yaw_rate * s->v_hat)) * p->k.d_vy;
        s->v_y = clampd(s->v_y, -s->v_hat, s->v_hat);
    } else {
        s->v_y = ABS_R(0.0);
    }
}

/* Bias learning (PI observer) only while wheel speeds are trustworthy (not braking). */
static void learn_bias(const AbsParams *p, AbsState *s, abs_real e)
{
    const abs_real wc = ABS_R(2.0) * ABS_PI * p->est_fc;
    if (p->est_bias_tau <= ABS_R(0.0)) return;
    s->b_hat -= p->Ts * (wc / p->est_bias_tau) * e;
    if (s->t_learn < ABS_R(100.0) * p->est_bias_tau) {
        s->t_learn += p->Ts;
        s->learn_f *= p->k.d_learn; /* exp(-t_learn / est_bias_tau) */
    }
}

/* Each wheel's acceleration, slip against the estimate at its hub, and slip-error rate. */
static void wheel_slips(const AbsParams *p, AbsState *s, const AbsInputs *in)
{
    const abs_real Ts = p->Ts, r = p->r_wheel;
    int i;
    for (i = 0; i < ABS_NW; i++) {
        AbsWheelState *w = &s->w[i];
        const abs_real vd = s->v_hub[i] > p->est_v_eps ? s->v_hub[i] : p->est_v_eps;
        const abs_real a_raw = r * (in->omega[i] - w->omega_prev) / Ts;
        abs_real e, de_raw;
        w->a_w = lowpass(w->a_w, a_raw, p->est_wacc_tau, p->k.a_wacc);
        w->omega_prev = in->omega[i];
        w->slip = clampd((s->v_hub[i] - in->omega[i] * r) / vd, -ABS_R(1.0), ABS_R(1.0));
        e = w->s_tgt - w->slip;
        de_raw = (e - w->e_prev) / Ts;
        w->de = lowpass(w->de, de_raw, p->est_srate_tau, p->k.a_srate);
        w->e_prev = e;
    }
}

void abs_estimator_step(const AbsParams *p, AbsState *s, const AbsInputs *in)
{
    const int braking = in->p_master > p->est_p_brake;
    /* Plausibility: no tyre decelerates the car beyond mu_max g, and a braked car does not
     * speed up. dv_x/dt = a_x + r v_y */
    const abs_real a =
        clampd(in->a_x - s->b_hat + in->yaw_rate * s->v_y, -p->est_a_max, braking ? ABS_R(0.0) : p->est_a_max);
    abs_real v_wheel, e;

    reseed_after_zeros(p, s, in);
    refer_wheels(p, s, in, 1);
    v_wheel = wheel_reference(s, braking);
    s->v_wref = clampd(v_wheel, s->v_wref + (a - p->est_a_tol_down) * p->Ts, s->v_wref + (a + p->est_a_tol_up) * p->Ts);
    if (s->v_wref < ABS_R(0.0)) s->v_wref = ABS_R(0.0);
    if (braking) free_wheel_correction(p, s, in, a);
    e = s->v_wref - s->v_hat;
    s->a_cg = a;
    integrate(p, s, a, e, correction_gain(s, e, braking), braking);
    lateral_speed(p, s, in);
    if (!braking) learn_bias(p, s, e);
    anchor_measure(p, s, in, -clampd(in->a_x - s->b_hat, -p->est_a_max, ABS_R(0.0)));
    refer_wheels(p, s, in, 0);
    wheel_slips(p, s, in);
}

/* Friction in use, for the slip target on low friction (tgt_mu_sched; the
 * schedule itself is in abs_core.c). Burckhardt's measured mu-slip curves peak
 * at a slip that falls with the road's friction, as peak slip ~ mu^0.56 (dry
 * asphalt 0.17 at mu 1.17, wet 0.13 at 0.80, snow 0.06 at 0.19: the fit behind
 * the plant's mu_stiffness_exp); a fixed target tuned on dry runs far beyond
 * the peak on snow. While a wheel is in ABS the car brakes at the friction
 * limit, so the friction in use follows from the car's deceleration less the
 * aerodynamic drag, over gravity plus downforce:
 *   mu_hat = (-dv_x/dt - k_d v^2) / (g + k_l v^2),  k_d = rho CdA / (2 m), k_l = rho ClA / (2 m). */
void abs_friction_step(const AbsParams *p, AbsState *s, int braking)
{
    int i, any = 0;
    for (i = 0; i < ABS_NW; i++) any |= s->w[i].active;
    if (!braking || !p->tgt_mu_sched) {
        s->mu_hat = -ABS_R(1.0);
    } else if (any && s->v_hat > p->est_v_eps) {
        const abs_real v2 = s->v_hat * s->v_hat, k = ABS_R(0.5) * p->rho_air / p->mass;
        const abs_real mu = (-s->a_cg - k * p->CdA * v2) / (ABS_R(9.81) + k * p->ClA * v2);
        const abs_real a = p->tgt_mu_tau > ABS_R(0.0) ? p->k.a_mu : ABS_R(1.0);
        s->mu_hat =
            s->mu_hat < ABS_R(0.0) ? p->tgt_mu_ref : s->mu_hat + a * (clampd(mu, ABS_R(0.0), ABS_R(3.0)) - s->mu_hat);
    }
}
