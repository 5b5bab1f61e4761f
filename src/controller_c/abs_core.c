/* ABS core: parameter table, activation logic, inner pressure loop and the
 * per-tick sequence estimator -> slip controller -> pressure PD -> valve.
 */
#include <string.h>

#include "abs_core.h"
#include "abs_params.h"

/* Rows in the order of ABS_PARAM_LIST. The casts make the float build's table exact compile-time
 * constants (no conversion at run time, no -Wfloat-conversion on the literals). */
#define ROW_R(n, f, d, lo, hi, u, du, desc) \
    { n, offsetof(AbsParams, f), ABS_PARAM_REAL, (abs_real)(d), (abs_real)(lo), (abs_real)(hi), u },
#define ROW_I(n, f, d, lo, hi, desc) \
    { n, offsetof(AbsParams, f), ABS_PARAM_INT, (abs_real)(d), (abs_real)(lo), (abs_real)(hi), NULL },
#define ROW_B(n, f, d, tun, desc) \
    { n, offsetof(AbsParams, f), ABS_PARAM_BOOL, (abs_real)(d), ABS_R(0.0), ABS_R(1.0), NULL },
static const AbsParamRow param_rows[] = { ABS_PARAM_LIST(ROW_R, ROW_I, ROW_B) };
#define NROWS ((int)(sizeof param_rows / sizeof param_rows[0]))

static abs_real clampd(abs_real x, abs_real lo, abs_real hi) { return x < lo ? lo : (x > hi ? hi : x); }

int abs_param_count(void) { return NROWS; }

const AbsParamRow *abs_param_row(int k) { return k >= 0 && k < NROWS ? &param_rows[k] : NULL; }

static abs_real row_get(const AbsParams *p, const AbsParamRow *r)
{
    const char *base = (const char *)p + r->offset;
    if (r->kind == ABS_PARAM_REAL) {
        abs_real v;
        memcpy(&v, base, sizeof v);
        return v;
    } else {
        int v;
        memcpy(&v, base, sizeof v);
        return (abs_real)v;
    }
}

abs_real abs_param_value(const AbsParams *p, int k) { return row_get(p, &param_rows[k]); }

static void row_set(AbsParams *p, const AbsParamRow *r, abs_real v)
{
    char *base = (char *)p + r->offset;
    if (r->kind == ABS_PARAM_REAL) {
        memcpy(base, &v, sizeof v);
    } else {
        const int iv = (int)v;
        memcpy(base, &iv, sizeof iv);
    }
}

/* 1 - exp(-Ts / tau): the gain of a first-order low-pass exact for an input constant over the tick
 * (1 without a lag, where the filters pass their input through) */
static abs_real lag_gain(abs_real Ts, abs_real tau)
{
    return tau > ABS_R(0.0) ? ABS_R(1.0) - abs_exp(-Ts / tau) : ABS_R(1.0);
}

/* Whole ticks of a duration, rounded up; within 1e-3 of a tick counts as reached (as the sum of
 * ticks in double did) */
static int ticks(abs_real T, abs_real Ts)
{
    const abs_real n = T / Ts - ABS_R(1e-3);
    const int k = (int)n;
    return n > (abs_real)k ? k + 1 : (k > 0 ? k : 0);
}

void abs_derive_params(AbsParams *p)
{
    AbsDerived *k = &p->k;
    const abs_real wc = ABS_R(2.0) * ABS_PI * p->est_fc;
    const abs_real gains[ABS_CF_N] = { ABS_R(1.0), p->est_up_gain, p->est_down_gain, p->est_down_gain_abs };
    int i;
    k->a_pd = lag_gain(p->Ts, p->pd_tau_d);
    k->a_wacc = lag_gain(p->Ts, p->est_wacc_tau);
    k->a_srate = lag_gain(p->Ts, p->est_srate_tau);
    k->a_mu = lag_gain(p->Ts, p->tgt_mu_tau);
    /* the same expression the estimator evaluated per tick before: (1 - exp(-(wc g) Ts)) */
    for (i = 0; i < ABS_CF_N; i++) {
        const abs_real kk = wc * gains[i];
        k->a_cf[i] = ABS_R(1.0) - abs_exp(-kk * p->Ts);
    }
    k->d_stab = p->stab_tau > ABS_R(0.0) ? abs_exp(-p->Ts / p->stab_tau) : ABS_R(0.0);
    k->d_psi = p->stab_psi_tau > ABS_R(0.0) ? abs_exp(-p->Ts / p->stab_psi_tau) : ABS_R(0.0);
    k->d_vy = p->est_vy_tau > ABS_R(0.0) ? abs_exp(-p->Ts / p->est_vy_tau) : ABS_R(0.0);
    k->d_learn = p->est_bias_tau > ABS_R(0.0) ? abs_exp(-p->Ts / p->est_bias_tau) : ABS_R(0.0);
    k->n_settle = ticks(p->est_anchor_settle, p->Ts);
    /* the window spans n_settle ticks, n_settle + 1 samples at full rate */
    k->anc_stride = (k->n_settle + ABS_ANCHOR_WIN) / ABS_ANCHOR_WIN;
    k->anc_nwin = (k->n_settle + k->anc_stride) / k->anc_stride;
    k->n_tmax = ticks(p->est_anchor_tmax, p->Ts);
    k->n_period_min = ticks(p->est_anchor_period_min, p->Ts);
    k->n_free = ticks(p->est_free_time, p->Ts);
    k->n_flt = ticks(p->flt_time, p->Ts);
    k->n_exit = ticks(p->act_exit_time, p->Ts);
    k->a_pk = lag_gain(p->Ts, p->pk_tau);
    k->n_pk_settle = ticks(p->pk_settle, p->Ts);
    k->n_pk_valid = ticks(ABS_R(0.5) * p->pk_tau, p->Ts);
    k->n_pk_dith = ticks(p->pk_dither_T, p->Ts);
    if (k->n_pk_dith < 2) k->n_pk_dith = 2;
}

void abs_default_params(AbsParams *p)
{
    int k;
    memset(p, 0, sizeof *p);
    for (k = 0; k < NROWS; k++) row_set(p, &param_rows[k], param_rows[k].dflt);
    abs_derive_params(p);
}

/* Name lookup: a linear search of the table, at parameter-setting time only (not in the tick). */
static const AbsParamRow *find_row(const char *name)
{
    int k;
    for (k = 0; k < NROWS; k++)
        if (strcmp(param_rows[k].name, name) == 0) return &param_rows[k];
    return NULL;
}

static int in_range(const AbsParamRow *r, abs_real v)
{
    if (!(v >= r->min && v <= r->max)) return 0; /* NaN fails too */
    return r->kind == ABS_PARAM_REAL || v == abs_floor(v);
}

int abs_param_set(AbsParams *p, const char *name, abs_real value)
{
    const AbsParamRow *r = find_row(name);
    if (!r) return -1;
    if (!in_range(r, value)) return -2;
    row_set(p, r, value);
    abs_derive_params(p);
    return 0;
}

int abs_param_get(const AbsParams *p, const char *name, abs_real *value)
{
    const AbsParamRow *r = find_row(name);
    if (!r) return -1;
    *value = row_get(p, r);
    return 0;
}

/* Row of a field (by its offset): names the parameters of a failed cross-check. */
static int row_of(const AbsParams *p, const void *field)
{
    const size_t off = (size_t)((const char *)field - (const char *)p);
    int k;
    for (k = 0; k < NROWS; k++)
        if (param_rows[k].offset == off) return k;
    return -1;
}

static AbsParamErrorCode fail(AbsParamError *err, AbsParamErrorCode code, int row, int other)
{
    if (err) {
        err->code = code;
        err->row = row;
        err->other = other;
    }
    return code;
}

AbsParamErrorCode abs_params_validate(const AbsParams *p, AbsParamError *err)
{
    int k;
    for (k = 0; k < NROWS; k++)
        if (!in_range(&param_rows[k], row_get(p, &param_rows[k]))) return fail(err, ABS_PERR_RANGE, k, -1);
    for (k = 1; k < ABS_NT; k++) {
        if (!(p->fz_e_c[k] > p->fz_e_c[k - 1]))
            return fail(err, ABS_PERR_MF_ORDER, row_of(p, &p->fz_e_c[k]), row_of(p, &p->fz_e_c[k - 1]));
    }
    for (k = 1; k < ABS_NT; k++) {
        if (!(p->fz_de_c[k] > p->fz_de_c[k - 1]))
            return fail(err, ABS_PERR_MF_ORDER, row_of(p, &p->fz_de_c[k]), row_of(p, &p->fz_de_c[k - 1]));
    }
    if (p->act_p_off > p->act_p_on)
        return fail(err, ABS_PERR_ACT_P_ORDER, row_of(p, &p->act_p_off), row_of(p, &p->act_p_on));
    if (p->thr_acc > p->thr_acc_high)
        return fail(err, ABS_PERR_THR_ACC_ORDER, row_of(p, &p->thr_acc), row_of(p, &p->thr_acc_high));
    if (abs_thr_dump_slip(p, p->slip_target) <= ABS_R(0.0))
        return fail(err, ABS_PERR_THR_DUMP_SLIP, row_of(p, &p->thr_slip_offset), row_of(p, &p->slip_target));
    if (p->est_bias_floor > p->est_bias_unc)
        return fail(err, ABS_PERR_BIAS_FLOOR, row_of(p, &p->est_bias_floor), row_of(p, &p->est_bias_unc));
    return fail(err, ABS_PERR_NONE, -1, -1);
}

static void seed(const AbsParams *p, AbsState *s, const AbsInputs *in)
{
    abs_real v = ABS_R(0.0);
    int i;
    for (i = 0; i < ABS_NW; i++) {
        const abs_real om = abs_isfinite(in->omega[i]) ? in->omega[i] : ABS_R(0.0);
        const abs_real vw = om * p->r_wheel;
        if (vw > v) v = vw;
        s->w[i].omega_prev = om;
        s->w[i].slip = ABS_R(0.0);
        s->w[i].s_tgt = p->slip_target;
        s->w[i].e_prev = p->slip_target;
    }
    s->v_hat = s->v_wref = v;
    s->seeded = 1;
}

static void write_outputs(const AbsParams *p, const AbsState *s, const AbsInputs *in, const abs_real *u,
                          AbsOutputs *out)
{
    int i;
    out->v_ref = s->v_hat;
    out->ax_bias = s->b_hat;
    out->anchor_wheel = s->anc.wheel;
    out->gma_dp = s->gma_dp;
    out->v_y = s->v_y;
    out->stab_ds = s->stab_ds;
    out->fault = s->fault;
    out->mu_hat = s->mu_hat;
    for (i = 0; i < ABS_NW; i++) {
        const AbsWheelState *w = &s->w[i];
        out->u_valve[i] = u ? u[i] : ABS_R(1.0);
        out->slip[i] = w->slip;
        out->s_tgt[i] = w->s_tgt;
        out->p_ref[i] = w->active ? w->p_ref : (in ? in->p_master : ABS_R(0.0));
        out->active[i] = w->active;
        out->a_wheel[i] = w->a_w;
        out->phase[i] = w->active && p->algorithm == ABS_ALG_THRESHOLD ? w->phase : -1;
    }
}

void abs_init(const AbsParams *p, AbsState *s, const AbsInputs *in, AbsOutputs *out)
{
    int i;
    memset(s, 0, sizeof *s);
    for (i = 0; i < ABS_NW; i++) {
        s->w[i].phase = -1;
        s->w[i].s_tgt = p->slip_target;
        abs_peak_reset(p, &s->w[i].pk, 0);
    }
    for (i = 0; i < ABS_RL; i++) abs_sweep_restart(&s->sweep[i]);
    s->anc.wheel = -1;
    s->anc.next = ABS_RL;
    s->anc.sig_b = p->est_bias_unc;
    s->gma_dp = p->gma_dp0;
    s->mu_hat = -ABS_R(1.0);
    s->learn_f = ABS_R(1.0);
    /* Importers that initialise all FMUs at once show the controller zero wheel
     * speeds here; seeding then would start the estimate at 0 and rate-limit it
     * up. Without a wheel signal, abs_step seeds on the first real sample. */
    if (in) {
        for (i = 0; i < ABS_NW; i++)
            if (abs_isfinite(in->omega[i]) && in->omega[i] > ABS_R(0.0)) break;
        if (i < ABS_NW) seed(p, s, in);
    }
    if (out) write_outputs(p, s, in, NULL, out);
}

abs_real abs_inner_step(const AbsParams *p, AbsInnerState *s, abs_real p_ref, abs_real p_meas, abs_real p_master)
{
    const abs_real e = p_ref - p_meas;
    abs_real u, v, d_raw;
    /* A reference at driver pressure means "no modulation": pass through. */
    if (p_ref >= p_master) {
        s->e_prev = e;
        s->d_filt = ABS_R(0.0);
        return ABS_R(1.0);
    }
    d_raw = s->fresh ? ABS_R(0.0) : (e - s->e_prev) / p->Ts; /* no derivative kick at entry */
    s->fresh = 0;
    s->e_prev = e;
    s->d_filt = p->pd_tau_d > ABS_R(0.0) ? s->d_filt + (d_raw - s->d_filt) * p->k.a_pd : d_raw;
    /* Dead zone on the PD signal, continuous at its edge: the valve holds inside, and outside the
     * command grows from 0 rather than jumping to pd_kp pd_hold_band (1 % duty), so a reference a
     * few Pa off (a float ECU against the double build) moves the command by pd_kp times that,
     * not from hold to 1 %. A fast-closing error holds a little early (the derivative predicts). */
    v = e + p->pd_td * s->d_filt;
    if (!(abs_fabs(v) > p->pd_hold_band)) return ABS_R(0.0); /* NaN too */
    u = p->pd_kp * (v > ABS_R(0.0) ? v - p->pd_hold_band : v + p->pd_hold_band);
    /* Skip the valve dead-band so small corrections still move fluid. */
    if (u > ABS_R(0.0))
        u = p->pd_deadband + (ABS_R(1.0) - p->pd_deadband) * (u < ABS_R(1.0) ? u : ABS_R(1.0));
    else if (u < ABS_R(0.0))
        u = -(p->pd_deadband + (ABS_R(1.0) - p->pd_deadband) * (u > -ABS_R(1.0) ? -u : ABS_R(1.0)));
    return clampd(u, -ABS_R(1.0), ABS_R(1.0));
}

/* Speed the hand-back decides on: an upper bound of the car's speed, so a
 * low-reading estimate cannot hand a still-fast car back to the driver (who
 * would lock the wheels above v_min): the largest of v_ref (1 + v_min_margin),
 * v_ref plus the drift the bias uncertainty allows since the estimate was
 * last anchored, and the fastest wheel. */
static abs_real v_handback(const AbsParams *p, const AbsState *s)
{
    abs_real v = s->v_hat * (ABS_R(1.0) + p->v_min_margin);
    int i, any_free = 0;
    for (i = 0; i < ABS_NW; i++) any_free |= s->n_free[i] >= p->k.n_free;
    /* The drift the bias uncertainty allows since the last re-anchoring covers an
     * estimate reading low. An unbraked wheel in ABS says it reads high instead;
     * keeping ABS on for the drift then would keep the brakes off for good. */
    if (!any_free && s->v_hat + s->anc.sig_b * s->anc.t_since > v) v = s->v_hat + s->anc.sig_b * s->anc.t_since;
    for (i = 0; i < ABS_NW; i++)
        if (s->v_cg[i] > v) v = s->v_cg[i];
    return v;
}

static int wants_entry(const AbsParams *p, abs_real v_hb, const AbsWheelState *w, abs_real p_master)
{
    if (!(p_master > p->act_p_on) || !(v_hb > p->v_min)) return 0;
    return w->slip > p->act_slip || (w->a_w < -p->act_decel && w->slip > p->act_slip_decel);
}

/* A front wheel's run up the curve has ended (ABS begins on it, or a threshold dump): where it peaked */
static void sweep_end(const AbsParams *p, AbsState *s, int wheel)
{
    if (wheel < ABS_RL && p->algorithm == ABS_ALG_THRESHOLD) abs_sweep_end(p, &s->sweep[wheel], &s->w[wheel].pk);
}

static void enter(const AbsParams *p, AbsState *s, int wheel, abs_real p_meas)
{
    AbsWheelState *w = &s->w[wheel];
    w->active = 1;
    sweep_end(p, s, wheel);
    abs_slip_enter(p, w, p_meas);
    w->inner.e_prev = ABS_R(0.0);
    w->inner.d_filt = ABS_R(0.0);
    w->inner.fresh = 1;
}

/* A failed sensor reading must not poison filter states for good: hold the
 * last wheel speed, trust no acceleration, and treat an unknown driver
 * pressure as released (the valves then pass the driver's pressure through). */
static void sanitize(const AbsState *s, const AbsInputs *raw, AbsInputs *in)
{
    int i;
    *in = *raw;
    if (!abs_isfinite(in->p_master)) in->p_master = ABS_R(0.0);
    if (!abs_isfinite(in->a_x)) in->a_x = ABS_R(0.0);
    if (!abs_isfinite(in->a_y)) in->a_y = ABS_R(0.0);
    if (!abs_isfinite(in->yaw_rate)) in->yaw_rate = ABS_R(0.0);
    if (!abs_isfinite(in->steer)) in->steer = ABS_R(0.0);
    for (i = 0; i < ABS_NW; i++) {
        if (!abs_isfinite(in->omega[i])) in->omega[i] = s->seeded ? s->w[i].omega_prev : ABS_R(0.0);
        if (!abs_isfinite(in->p[i])) in->p[i] = in->p_master;
    }
}

/* Yaw rate the steering did not ask for (neutral steer: v steer / wheelbase) [rad/s] */
static abs_real yaw_rate_error(const AbsParams *p, const AbsState *s, const AbsInputs *in)
{
    return in->yaw_rate - s->v_hat * in->steer / p->wheelbase;
}

/* Yaw-moment build-up limitation (GMA) on the front axle: on split friction
 * the high-mu wheel's reference may exceed the low-mu wheel's by an amount
 * that only grows at gma_rate, so the yaw moment builds gradually (a driver
 * can counter-steer) instead of at once. The allowed difference follows the
 * actual one down at once, so on a checkerboard a flipped split starts over.
 * Heading cap (gma_k_psi > 0): with the steering held straight nobody
 * counter-steers, and what the yaw moment has done is the heading it has turned
 * the car by; once that heading towards the high side, predicted gma_t_psi ahead,
 * exceeds gma_psi_lim the rate turns negative and the allowed difference shrinks,
 * below gma_dp0 down to select-low. On a checkerboard the heading averages out. */
static void gma_limit(const AbsParams *p, AbsState *s, const AbsInputs *in)
{
    AbsWheelState *fl = &s->w[ABS_FL], *fr = &s->w[ABS_FR];
    AbsWheelState *lo, *hi;
    abs_real allow, rate = p->gma_rate;
    if (!(fl->active && fr->active)) {
        s->gma_dp = p->gma_dp0;
        return;
    }
    lo = fl->p_ref <= fr->p_ref ? fl : fr;
    hi = lo == fl ? fr : fl;
    if (p->gma_k_psi > ABS_R(0.0)) {
        /* more pressure on the left yaws the car left (r > 0, ISO 8855) */
        const abs_real side = hi == fl ? ABS_R(1.0) : -ABS_R(1.0);
        const abs_real r_e = yaw_rate_error(p, s, in);
        const abs_real psi_p = side * (s->psi_e + p->gma_t_psi * r_e);
        rate -= p->gma_k_psi * clampd(psi_p - p->gma_psi_lim, ABS_R(0.0), p->gma_psi_lim);
    }
    allow = s->gma_dp + rate * p->Ts;
    if (allow < ABS_R(0.0)) allow = ABS_R(0.0);
    if (hi->p_ref > lo->p_ref + allow) {
        hi->p_ref = lo->p_ref + allow;
        if (hi->p_int > hi->p_ref) { /* anti-windup */
            hi->p_int = hi->p_ref;
            hi->p_lo = ABS_R(0.0);
        }
    }
    /* at least gma_dp0, unless the heading cap has taken the allowance below it */
    {
        const abs_real floor = allow < p->gma_dp0 ? allow : p->gma_dp0;
        s->gma_dp = hi->p_ref - lo->p_ref > floor ? hi->p_ref - lo->p_ref : floor;
    }
}

/* Heading deviation since braking began (the yaw the steering did not ask for, neutral steer):
 * GMA's heading cap and the rear slip-target reduction. Not integrated in a turn, where GMA is off. */
static void heading_step(const AbsParams *p, AbsState *s, const AbsInputs *in, int braking, int turning)
{
    if (!braking || turning)
        s->psi_e = ABS_R(0.0);
    else
        s->psi_e += yaw_rate_error(p, s, in) * p->Ts;
}

int abs_anchor_released(const AbsParams *p, const AbsState *s, int i)
{
    const int w = s->anc.wheel;
    if (w < 0) return 0;
    return i == w || (p->est_anchor_axle && w >= ABS_RL && i == (w ^ 1) && s->w[i].active);
}

/* Schedule a release of one rear wheel: the estimate has had no free-rolling
 * wheel since t_since, and the bias it may have integrated meanwhile
 * (sig_b t_since) has reached est_anchor_dv of the speed. */
static void anchor_schedule(const AbsParams *p, AbsState *s, const AbsInputs *in, int braking, int any_active)
{
    AbsAnchor *a = &s->anc;
    int k;
    if (!braking) {
        a->wheel = -1;
        a->t_since = ABS_R(0.0);
        a->dv_corr = ABS_R(0.0);
        a->fails = 0;
        a->n_ok = 0;
        /* the bias observer converges with est_bias_tau while cruising */
        a->sig_b = p->est_bias_tau > ABS_R(0.0) ? p->est_bias_unc * s->learn_f : p->est_bias_unc;
        if (a->sig_b < p->est_bias_floor) a->sig_b = p->est_bias_floor;
        return;
    }
    if (any_active) a->t_since += p->Ts;
    if (a->wheel >= 0) {
        if (!s->w[a->wheel].active) a->wheel = -1; /* its ABS ended (hand-back, release) */
        return;
    }
    a->n_try++;
    if (!p->est_anchor || !p->abs_enabled || !any_active || s->v_hat < p->est_anchor_vmin) return;
    /* Once anchored in this stop, skip a release that would come with less than est_anchor_trem of
     * the stop left (v / decel): it costs the rear axle's braking for about 0.1 s, and the drift it
     * would correct has little time left to matter. Never the first: a biased accelerometer has
     * drifted the estimate by then, and only a release shows it. */
    if (a->n_ok > 0 && s->v_hat < -p->est_anchor_trem * s->a_cg) return;
    if (a->n_try < p->k.n_period_min || a->sig_b * a->t_since < p->est_anchor_dv * s->v_hat) return;
    for (k = 0; k < 2; k++) {
        const int w = k == 0 ? a->next : (a->next == ABS_RL ? ABS_RR : ABS_RL);
        if (s->w[w].active) {
            a->wheel = w;
            a->next = w == ABS_RL ? ABS_RR : ABS_RL; /* alternate: no steady yaw moment */
            a->p_hold = s->w[ABS_RL].p_ref < s->w[ABS_RR].p_ref ? s->w[ABS_RL].p_ref : s->w[ABS_RR].p_ref;
            /* a wheel already unbraked cannot gain speed: no rise expected */
            a->gap0 = in->p[w] < p->est_anchor_p ? ABS_R(0.0) : s->v_hat - s->v_cg[w];
            a->emptied = 0;
            a->n_run = a->n = 0;
            return;
        }
    }
}

/* Each wheel's slip target: slip_target, scaled on low friction
 * (tgt_mu_sched, abs_friction_step), and the stability logic on top.
 * Stability while braking in a turn: a car rotating faster than its path (yaw
 * rate above a_y / v, the sideslip growing) is oversteering: braking has
 * moved load off the rear, whose tyres saturate. The outer front wheel then
 * gets a higher slip target (less lateral force there, more braking force on
 * the side that turns the car back), by at most stab_slip_max (still
 * modulated: a locked wheel would steer nothing), and the rear a lower one at high lateral acceleration (more
 * lateral force at the rear). Fast attack, decay with stab_tau. */
/* Share of stab_ay_turn the steering alone must ask for (v^2 steer / wheelbase) to count as a turn */
#define STAB_STEER_AY_FRAC ABS_R(0.5)
/* Lateral acceleration above which its sign gives the turn's direction [m/s2] */
#define STAB_AY_DIR ABS_R(1.0)

/* The peak search is on, and the slip it learns from can be trusted: a re-anchoring release that
 * could not empty its caliper leaves the estimate unverifiable (the plausibility monitor's case),
 * and a slip read against a drifting estimate would steer the search anywhere. */
static int peak_on(const AbsParams *p, const AbsState *s)
{
    return p->tgt_peak && !(p->est_anchor && s->anc.fails > 0);
}

static void stability(const AbsParams *p, AbsState *s, const AbsInputs *in, int braking)
{
    const abs_real v = s->v_hat > p->est_v_eps ? s->v_hat : p->est_v_eps;
    const abs_real r = in->yaw_rate;
    /* the turn's direction is the path's (a_y), not the body's: a car swinging back
     * from oversteer yaws against its turn, and is recovering, not oversteering the other way */
    const abs_real c = abs_fabs(in->a_y) > STAB_AY_DIR
                           ? (in->a_y > ABS_R(0.0) ? ABS_R(1.0) : -ABS_R(1.0))
                           : (r > ABS_R(0.0) ? ABS_R(1.0) : (r < ABS_R(0.0) ? -ABS_R(1.0) : ABS_R(0.0)));
    const abs_real e_path = c * (r - in->a_y / v); /* > 0: rotating faster than the path */
    abs_real ds = ABS_R(0.0), e_b, s_rear, s_base = p->slip_target;
    int i;
    if (p->stab && braking && c != ABS_R(0.0)) {
        e_b = -c * s->v_y / v - p->stab_beta0; /* sideslip on the oversteer side */
        if (e_path > p->stab_r0) ds += p->stab_k_r * (e_path - p->stab_r0);
        if (e_b > ABS_R(0.0)) ds += p->stab_k_beta * e_b;
    }
    {
        const abs_real decay = p->k.d_stab;
        s->stab_ds = ds > s->stab_ds * decay ? ds : s->stab_ds * decay;
        /* rotating slower than the path: the yaw moment back has done its work; holding it on
         * (decaying) would swing the car past straight into the other direction */
        if (!braking || !p->stab || (e_path < ABS_R(0.0) && ds == ABS_R(0.0))) s->stab_ds = ABS_R(0.0);
    }
    /* the outer front of the turn: braking it harder turns the car back */
    if (c != ABS_R(0.0)) s->stab_outer = c > ABS_R(0.0) ? ABS_FR : ABS_FL;
    s_rear = p->stab ? ABS_R(1.0) - p->stab_ay_rear * clampd(abs_fabs(in->a_y) / p->stab_ay_ref, ABS_R(0.0), ABS_R(1.0))
                     : ABS_R(1.0);
    if (p->stab && braking && p->stab_psi_rear > ABS_R(0.0)) {
        /* steering held straight and the car turns anyway (split friction): braked rear tyres lose their
         * lateral force first and the car spins up; less rear slip gives the rear back its grip while the
         * heading deviation grows beyond stab_psi0 (not once the yaw has stopped: the heading is a memory).
         * Fast attack, decay with stab_psi_tau: following the yaw rate's every swing, the rear targets
         * halved and doubled within 15 ms and the end of a split stop hinged on perturbations of 1e-7 */
        const abs_real r_e = yaw_rate_error(p, s, in);
        const abs_real away = s->psi_e > ABS_R(0.0) ? r_e : -r_e; /* > 0: turning further away */
        const abs_real red = p->stab_psi_rear *
                             clampd((abs_fabs(s->psi_e) - p->stab_psi0) / p->stab_psi_ref, ABS_R(0.0), ABS_R(1.0)) *
                             clampd(away / p->stab_psi_r, ABS_R(0.0), ABS_R(1.0));
        s->psi_red = red > s->psi_red * p->k.d_psi ? red : s->psi_red * p->k.d_psi;
        if (ABS_R(1.0) - s->psi_red < s_rear) s_rear = ABS_R(1.0) - s->psi_red;
    } else {
        s->psi_red = ABS_R(0.0);
    }
    if (p->tgt_mu_sched && s->mu_hat >= ABS_R(0.0) && s->mu_hat < p->tgt_mu_ref) {
        const abs_real r_mu = s->mu_hat > ABS_R(0.01) * p->tgt_mu_ref ? s->mu_hat / p->tgt_mu_ref : ABS_R(0.01);
        s_base = clampd(p->slip_target * abs_exp(p->tgt_mu_exp * abs_log(r_mu)), p->tgt_min, p->slip_target);
    }
    for (i = 0; i < ABS_NW; i++)
        s->w[i].s_tgt =
            (peak_on(p, s) && s->w[i].active ? abs_peak_target(p, &s->w[i].pk, i, s->v_hat) : s_base) *
                (i < ABS_RL ? ABS_R(1.0) : s_rear) +
            (i == s->stab_outer ? (s->stab_ds < p->stab_slip_max ? s->stab_ds : p->stab_slip_max) : ABS_R(0.0));
}

/* The peak search learns only from a wheel the slip controller modulates: a wheel released for
 * re-anchoring runs up the linear part of the curve and would blur the slope. A new stop (pedal
 * released) starts again from slip_target; a wheel leaving ABS keeps what it found. */
static void peak_search(const AbsParams *p, AbsState *s, const AbsInputs *in, int braking)
{
    int i;
    for (i = 0; i < ABS_NW; i++) {
        AbsWheelState *w = &s->w[i];
        /* the threshold algorithm's runs up the curve: a front wheel's before ABS and between its
         * dumps, not while it recovers from one (its spin-up runs the curve backwards). Not the
         * rears: their first run mixes in the load moving off them */
        if (i < ABS_RL && p->algorithm == ABS_ALG_THRESHOLD) {
            if (!braking || abs_anchor_released(p, s, i) ||
                (w->active && (w->phase == THR_DUMP || w->phase == THR_HOLD_REACC)))
                abs_sweep_restart(&s->sweep[i]);
            else
                abs_sweep_step(p, &s->sweep[i], i, w->slip, w->a_w, in->p[i]);
        }
        if (!braking || !peak_on(p, s))
            abs_peak_reset(p, &w->pk, 0);
        else if (!w->active)
            abs_peak_reset(p, &w->pk, 1);
        else if (abs_anchor_released(p, s, i))
            abs_peak_pause(p, &w->pk);
        else
            abs_peak_step(p, &w->pk, i, w->slip, w->a_w, in->p[i]);
    }
}

/* Plausibility monitor: a wheel whose controller asks for far less than the
 * driver's pressure and whose caliper holds little is hardly braked; if every
 * wheel in ABS is like that and still reads slipping without recovering for
 * flt_time, the speed estimate is too
 * high (a biased accelerometer with no wheel to re-anchor on, a sliding car),
 * and the brakes would stay released. Fall back to plain braking until the
 * driver releases the pedal. */
static void monitor(const AbsParams *p, AbsState *s, const AbsInputs *in, int released)
{
    const abs_real p_low = p->flt_p * in->p_master;
    int i, n = 0, bad = 0;
    if (released) {
        s->fault = 0;
        s->n_flt = 0;
        return;
    }
    if (!p->flt || !p->abs_enabled || s->fault) return;
    /* With re-anchoring on, a healthy estimate is confirmed by the released rear wheel; only when
     * a release has failed to empty its caliper is the estimate unverifiable (a plant or rig that
     * cannot release a rear wheel; on ice a released wheel that never comes free is no such case) */
    if (p->est_anchor && s->anc.fails == 0) {
        s->n_flt = 0;
        return;
    }
    for (i = 0; i < ABS_NW; i++) {
        const AbsWheelState *w = &s->w[i];
        if (!w->active || abs_anchor_released(p, s, i)) continue;
        n++;
        /* a released wheel that really slips spins up (its slip falls); one that only
         * reads slipping against a drifting estimate does not */
        bad += w->p_ref < p_low && in->p[i] < p_low && w->slip > p->flt_slip * w->s_tgt && w->de < p->flt_rate;
    }
    s->n_flt = n > 0 && bad == n ? s->n_flt + 1 : 0;
    if (s->n_flt >= p->k.n_flt) s->fault = 1;
}

/* turning: the driver steers into a turn the car follows. Lateral acceleration alone is
 * no proof: on split friction with the wheel held straight, the brake forces yaw the car,
 * and GMA must stay on then */
static int is_turning(const AbsParams *p, const AbsState *s, const AbsInputs *in)
{
    const abs_real ay_steer = s->v_hat * s->v_hat * in->steer / p->wheelbase; /* neutral steer */
    return p->stab && abs_fabs(in->a_y) > p->stab_ay_turn && ay_steer * in->a_y > ABS_R(0.0) &&
           abs_fabs(ay_steer) > STAB_STEER_AY_FRAC * p->stab_ay_turn;
}

/* Which wheels ABS regulates this tick: entry and exit per wheel, then the axle partners. */
static void activation(const AbsParams *p, AbsState *s, const AbsInputs *in, int released, abs_real v_hb)
{
    int i;
    for (i = 0; i < ABS_NW; i++) {
        AbsWheelState *w = &s->w[i];
        if (!p->abs_enabled || s->fault) {
            w->active = 0;
        } else if (w->active) {
            if (released || v_hb < p->v_min ||
                (p->act_exit_time > ABS_R(0.0) && w->n_full >= p->k.n_exit && s->anc.wheel != i))
                w->active = 0;
        } else if (wants_entry(p, v_hb, w, in->p_master)) {
            enter(p, s, i, in->p[i]);
        }
    }
    /* Axle partners: select-low needs both rear wheels modulated, GMA both
     * fronts. A wheel taken along leaves with the wheel that took it. */
    for (i = 0; i < ABS_NW; i++) {
        const int mate = i ^ 1, on = i < ABS_RL ? p->gma : p->select_low_rear;
        if (!s->w[i].active) {
            s->partner[i] = 0;
        } else if (s->partner[i] && (!on || !s->w[mate].active || s->partner[mate])) {
            s->w[i].active = 0;
            s->partner[i] = 0;
        }
    }
    if (p->abs_enabled && !s->fault && !released && v_hb >= p->v_min) {
        for (i = 0; i < ABS_NW; i++) {
            const int mate = i ^ 1, on = i < ABS_RL ? p->gma : p->select_low_rear;
            if (on && s->w[i].active && !s->partner[i] && !s->w[mate].active) {
                enter(p, s, mate, in->p[mate]);
                s->partner[mate] = 1;
            }
        }
    }
}

/* Each wheel's pressure reference: 0 while released for re-anchoring, its slip controller's
 * while in ABS, the driver's otherwise. */
static void pressure_refs(const AbsParams *p, AbsState *s, const AbsInputs *in)
{
    int i;
    for (i = 0; i < ABS_NW; i++) {
        AbsWheelState *w = &s->w[i];
        if (abs_anchor_released(p, s, i)) {
            /* Released for re-anchoring: its controller holds its memory and
             * picks up where it was afterwards. */
            w->p_ref = ABS_R(0.0);
        } else if (w->active) {
            const int phase = w->phase;
            w->p_ref = abs_slip_control(p, w, i, s->v_hat, s->a_cg, in->p[i], in->p_master);
            if (w->phase == THR_DUMP && phase != THR_DUMP) sweep_end(p, s, i);
            w->n_full = w->p_ref >= in->p_master ? w->n_full + 1 : 0;
        } else {
            w->p_ref = in->p_master;
            w->phase = -1;
        }
    }
}

/* Rear select-low: both rear wheels at the lower reference (not in a turn, where it would leave
 * the loaded outer wheel unbraked; not while one is released for re-anchoring, when its partner
 * keeps the pressure of before). */
static void rear_select_low(const AbsParams *p, AbsState *s, int turning)
{
    int i;
    if (!p->select_low_rear) return;
    if (s->anc.wheel >= ABS_RL && !p->est_anchor_axle) {
        /* a high-mu rear wheel at its own pressure next to the released one would yaw the car */
        AbsWheelState *o = &s->w[s->anc.wheel ^ 1];
        if (o->active && o->p_ref > s->anc.p_hold) {
            o->p_ref = s->anc.p_hold;
            if (o->p_int > o->p_ref) {
                o->p_int = o->p_ref;
                o->p_lo = ABS_R(0.0);
            }
        }
    } else if (s->w[ABS_RL].active && s->w[ABS_RR].active && !turning && s->anc.wheel < 0) {
        /* in a turn the inner rear wheel is nearly unloaded: each rear wheel then runs at its own,
         * lowered target */
        const int low = s->w[ABS_RL].p_ref < s->w[ABS_RR].p_ref ? ABS_RL : ABS_RR;
        const abs_real lo = s->w[low].p_ref;
        s->w[ABS_RL].p_ref = s->w[ABS_RR].p_ref = lo;
        /* anti-windup: the high-mu wheel's memory must not climb above what it gets. Not the
         * low wheel's: it gets what it asks for, and clamping its memory to its reference folded
         * a negative PD term into the memory each tick (an integral gain of fz_k_pd per tick,
         * 25 fz_k_pi), which made the split stops hinge on perturbations of 1e-7 */
        for (i = ABS_RL; i <= ABS_RR; i++)
            if (i != low && s->w[i].p_int > lo) {
                s->w[i].p_int = lo;
                s->w[i].p_lo = ABS_R(0.0);
            }
    }
}

/* Valve commands: empty a released caliper, the inner pressure loop in ABS, else apply. */
static void valve_commands(const AbsParams *p, AbsState *s, const AbsInputs *in, abs_real u[ABS_NW])
{
    int i;
    for (i = 0; i < ABS_NW; i++) {
        AbsWheelState *w = &s->w[i];
        if (abs_anchor_released(p, s, i)) {
            u[i] = -ABS_R(1.0); /* empty the caliper as fast as the valve can */
            w->inner.fresh = 1;
        } else if (w->active) {
            u[i] = abs_inner_step(p, &w->inner, w->p_ref, in->p[i], in->p_master);
        } else {
            u[i] = ABS_R(1.0);
            w->inner.e_prev = ABS_R(0.0);
            w->inner.d_filt = ABS_R(0.0);
        }
    }
}

void abs_step(const AbsParams *p, AbsState *s, const AbsInputs *raw, AbsOutputs *out)
{
    abs_real u[ABS_NW], v_hb;
    AbsInputs in_ok;
    const AbsInputs *in = &in_ok;
    int released, braking, turning, any_active = 0, i;

    sanitize(s, raw, &in_ok);
    turning = is_turning(p, s, in);
    released = in->p_master < p->act_p_off;
    braking = in->p_master > p->est_p_brake;

    if (!s->seeded) seed(p, s, in);
    heading_step(p, s, in, braking, turning);
    stability(p, s, in, braking);
    abs_estimator_step(p, s, in);
    peak_search(p, s, in, braking);
    abs_friction_step(p, s, braking);
    v_hb = v_handback(p, s);

    activation(p, s, in, released, v_hb);
    for (i = 0; i < ABS_NW; i++) any_active |= s->w[i].active;
    anchor_schedule(p, s, in, braking, any_active);
    pressure_refs(p, s, in);
    rear_select_low(p, s, turning);
    /* GMA is for split friction; in a turn the load difference is why the fronts differ */
    if (p->gma && !turning)
        gma_limit(p, s, in);
    else
        s->gma_dp = p->gma_dp0;
    monitor(p, s, in, released);
    valve_commands(p, s, in, u);
    write_outputs(p, s, in, u, out);
}
