/* Online peak search: each wheel's slip target follows the peak of the
 * mu-slip curve of the road and tyre at hand, whatever the tyre file.
 *
 * The wheel's spin balance gives the tyre's braking force from signals the
 * controller has: J omega' = r Fx - T_b, so Fx = (T_b + J a_w / r) / r with
 * T_b = kb p (caliper pressure, the brake gains smc_kb_*) and a_w = r omega'
 * (the estimator's filtered wheel acceleration). Regressing Fx on slip over a
 * sliding window (exponential weights, pk_tau) gives the local slope of the
 * curve; its elasticity e = d ln Fx / d ln s is 1 on the linear part, 0 at the
 * peak and negative beyond it, and does not depend on the brake gain's or the
 * load's scale. The target moves by pk_rate (e - pk_e_ref) per second
 * (relative) so that it settles just before the peak. A small square dither
 * on the target (pk_dither, period pk_dither_T) keeps the slip moving enough
 * for a slope when the slip controller holds it tight. */
#include "abs_core.h"

static abs_real clampr(abs_real x, abs_real lo, abs_real hi) { return x < lo ? lo : (x > hi ? hi : x); }

void abs_peak_reset(const AbsParams *p, AbsPeakWheel *k, int keep_target)
{
    const abs_real s_pk = keep_target ? k->s_pk : p->slip_target;
    k->t_f = k->s_f = k->ms = k->mf = k->f_ref = k->vss = k->vsf = k->elast = ABS_R(0.0);
    k->n_on = k->n_dith = 0;
    k->n_gap = p->k.n_pk_settle;
    k->fresh = 1;
    k->valid = 0;
    k->s_pk = s_pk;
}

/* A wheel released for re-anchoring: its samples stay out of the window until it has been
 * back under slip control for pk_settle (it runs up the linear part of the curve meanwhile);
 * the window keeps what it had. */
void abs_peak_pause(const AbsParams *p, AbsPeakWheel *k)
{
    if (k->valid && k->n_gap <= 0) k->f_ref = k->mf;
    k->n_gap = p->k.n_pk_settle;
    k->fresh = 1;
}

/* The tyre force from the wheel's spin balance, with the brake torque and the slip through the same
 * lag as a_w, so the three line up in time; the filters start at the first sample (a start from zero
 * would be a step of the whole slip and force that outweighs the window's real variation for
 * seconds) */
static abs_real lagged_force(const AbsParams *p, abs_real *t_f, abs_real *s_f, int *fresh, int wheel, abs_real slip,
                             abs_real a_w, abs_real p_cal)
{
    const abs_real kb = abs_brake_gain(p, wheel), a_f = p->k.a_wacc;
    if (*fresh) {
        *t_f = kb * p_cal;
        *s_f = slip;
        *fresh = 0;
    }
    *t_f += a_f * (kb * p_cal - *t_f);
    *s_f += a_f * (slip - *s_f);
    return (*t_f + p->smc_J * a_w / p->r_wheel) / p->r_wheel;
}

void abs_peak_step(const AbsParams *p, AbsPeakWheel *k, int wheel, abs_real slip, abs_real a_w, abs_real p_cal)
{
    const abs_real a = p->k.a_pk;
    const abs_real fx = lagged_force(p, &k->t_f, &k->s_f, &k->fresh, wheel, slip, a_w, p_cal);
    abs_real ds, df;
    k->n_dith = k->n_dith + 1 < p->k.n_pk_dith ? k->n_dith + 1 : 0;
    /* the wheel's entry into ABS (or its return from a release) runs up the linear part of the
     * curve: samples enter the window after pk_settle */
    if (k->n_gap > 0) {
        k->n_gap--;
        return;
    }
    if (k->n_on == 0) {
        /* more friction than before the restart (the force may have dipped first: load moves
         * off the rear when the fronts reach the grippier road) */
        if (k->f_ref > ABS_R(0.0) && fx > (ABS_R(1.0) + p->pk_jump) * k->f_ref && k->s_pk < p->slip_target)
            k->s_pk = p->slip_target;
        k->ms = k->s_f;
        k->mf = fx;
        k->vss = k->vsf = ABS_R(0.0);
    }
    /* a force far from the window's: the road has changed. The jump itself reads as a falling
     * curve either way (more friction: the wheel spins up while the force rises; less: it
     * slips deeper while the force falls), so the window restarts after it. More friction may
     * put the peak far above the slip the search had settled at: restart from slip_target or
     * higher */
    if (k->valid && (fx > (ABS_R(1.0) + p->pk_jump) * k->mf || fx < (ABS_R(1.0) - p->pk_jump) * k->mf)) {
        if (fx > k->mf && k->s_pk < p->slip_target) k->s_pk = p->slip_target;
        k->f_ref = k->mf;
        k->n_on = 0;
        k->n_gap = p->k.n_pk_settle;
        k->valid = 0;
        return;
    }
    ds = k->s_f - k->ms;
    df = fx - k->mf;
    k->ms += a * ds;
    k->mf += a * df;
    k->vss = (ABS_R(1.0) - a) * (k->vss + a * ds * ds);
    k->vsf = (ABS_R(1.0) - a) * (k->vsf + a * ds * df);
    k->n_on++;
    k->valid =
        k->n_on >= p->k.n_pk_valid && k->vss > p->pk_ds_min * p->pk_ds_min && k->mf > ABS_R(0.0) && k->ms > p->tgt_min;
    if (!k->valid) return;
    k->elast = k->vsf / k->vss * k->ms / k->mf;
    /* the relative step added, not 1 + step multiplied: in float 1 + 1e-4 keeps only 3 digits of the
     * step, and its rounding (up to 6e-8 of s_pk a tick, the same sign tick after tick) adds up */
    k->s_pk += k->s_pk * (p->pk_rate * p->Ts * clampr(k->elast - p->pk_e_ref, ABS_R(-1.0), ABS_R(1.0)));
    k->s_pk = clampr(k->s_pk, p->tgt_min, p->pk_max);
}

abs_real abs_peak_target(const AbsParams *p, const AbsPeakWheel *k, int wheel, abs_real v)
{
    /* at low speed a small slip is a speed difference below what the estimate resolves */
    const abs_real s_lo = v > p->pk_dv / p->pk_max ? p->pk_dv / v : p->pk_max;
    const abs_real s_pk = k->s_pk > s_lo ? k->s_pk : s_lo;
    /* square dither, in phase on every wheel */
    const abs_real amp = wheel < ABS_RL ? p->pk_dither : p->pk_dither_rear;
    return s_pk * (ABS_R(1.0) + (2 * k->n_dith < p->k.n_pk_dith ? amp : -amp));
}

/* One sample of a run up the curve: the window's spin balance, through the same lag */
void abs_sweep_step(const AbsParams *p, AbsPeakSweep *w, int wheel, abs_real slip, abs_real a_w, abs_real p_cal)
{
    w->f = lagged_force(p, &w->t_f, &w->s_f, &w->fresh, wheel, slip, a_w, p_cal);
    if (w->f > w->f_max) {
        w->f_max = w->f;
        w->s_max = w->s_f;
    }
}

void abs_sweep_restart(AbsPeakSweep *w)
{
    w->f_max = ABS_R(0.0);
    w->fresh = 1;
}

#define SWEEP_PAST ABS_R(1.3) /* a run crossed its peak once the slip went this far beyond it */

/* The run ends (a dump begins): a force that has fallen thr_sweep below the run's highest while the
 * slip went on to 1.3 times the slip there has crossed the peak at that slip. Only lowers the target:
 * a run the dump cut short of the peak shows where the peak is not. */
void abs_sweep_end(const AbsParams *p, AbsPeakSweep *w, AbsPeakWheel *k)
{
    if (p->thr_sweep > ABS_R(0.0) && w->f_max > ABS_R(0.0) && w->f < (ABS_R(1.0) - p->thr_sweep) * w->f_max &&
        w->s_f > SWEEP_PAST * w->s_max && w->s_max < k->s_pk && w->s_max > p->tgt_min)
        k->s_pk = w->s_max;
    w->f_max = ABS_R(0.0);
}
