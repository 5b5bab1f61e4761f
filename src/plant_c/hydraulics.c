/* Brake hydraulics: master cylinder, two circuits, 4-channel ABS modulator.
 * Equations and state layout: see hydraulics.h. */
#include "hydraulics.h"
#include "hyd_params.h"

#include <math.h>

#define PI 3.14159265358979323846

/* Parameter table and defaults, both from hyd_params.h. The message is built
 * by the preprocessor so hyd_check_params can return a static string. */
#define ROW_R(n, f, d, lo, hi, u, du, desc) \
    { #f, offsetof(HydParams, f), 0, lo, hi, 0, u, desc, #f " must be a finite number in [" #lo ", " #hi "] " u },
#define ROW_I(n, f, d, lo, hi, desc) \
    { #f, offsetof(HydParams, f), 1, lo, hi, 0, "1", desc, #f " must be an integer in [" #lo ", " #hi "]: " desc },

static const HydParamInfo PARAMS[] = { HYD_PARAM_LIST(ROW_R, ROW_I) };

#undef ROW_R
#undef ROW_I

const HydParamInfo *hyd_param_table(size_t *n)
{
    if (n) *n = sizeof PARAMS / sizeof PARAMS[0];
    return PARAMS;
}

#define DEF_R(n, f, d, lo, hi, u, du, desc) p->f = d;
#define DEF_I(n, f, d, lo, hi, desc) p->f = d;

void hyd_default_params(HydParams *p) { HYD_PARAM_LIST(DEF_R, DEF_I) }

#undef DEF_R
#undef DEF_I

int hyd_check_params(const HydParams *p, const char **msg)
{
    size_t i, n = sizeof PARAMS / sizeof PARAMS[0];
    const char *why = NULL;
    if (!p) {
        why = "HydParams pointer is NULL";
    } else {
        for (i = 0; i < n; i++) {
            const HydParamInfo *e = &PARAMS[i];
            const char *base = (const char *)p + e->offset;
            double v;
            if (e->is_int) {
                v = (double)*(const int *)(const void *)base;
            } else {
                v = *(const double *)(const void *)base;
            }
            if (!isfinite(v) || v > e->max || v < e->min || (e->min_open && v <= e->min)) {
                if (msg) *msg = e->message;
                return (int)i;
            }
        }
        if (p->V_acc_eps >= p->V_acc_max) why = "V_acc_eps must be smaller than V_acc_max";
    }
    if (msg) *msg = why;
    return why ? (int)n : -1;
}

void hyd_init_states(const HydParams *p, double x[HYD_NSTATES])
{
    int i;
    (void)p;
    for (i = 0; i < HYD_NWHEELS; i++) {
        x[HYD_IX_P(i)] = 0.0;
        x[HYD_IX_XIN(i)] = 1.0;
        x[HYD_IX_XOUT(i)] = 0.0;
    }
    x[HYD_IX_VACC(0)] = 0.0;
    x[HYD_IX_VACC(1)] = 0.0;
}

/* ---- PWM -------------------------------------------------------------- */

/* Phase tolerance in periods: a time within it of an edge counts as after
 * the edge, so a solver stopped at an edge sees the new state and the next
 * edge is strictly later. */
#define PWM_EPS 1e-7

static double clip_u(double u)
{
    if (isnan(u)) return 1.0;
    if (u > 1.0) return 1.0;
    if (u < -1.0) return -1.0;
    return u;
}

void hyd_valve_targets(const HydParams *p, const double u_valve[4], double t, double target_in[4], double target_out[4])
{
    int i;
    double s = t * p->f_pwm, k = floor(s + PWM_EPS), phase = s - k;
    for (i = 0; i < HYD_NWHEELS; i++) {
        double u = clip_u(u_valve[i]), d = fabs(u), on;
        if (p->pwm_mode == 1) {
            if (d >= 1.0 - PWM_EPS)
                on = 1.0;
            else if (d <= PWM_EPS)
                on = 0.0;
            else
                on = phase < d - PWM_EPS ? 1.0 : 0.0;
        } else {
            on = d;
        }
        if (u > 0.0) {
            target_in[i] = on;
            target_out[i] = 0.0;
        } else if (u < 0.0) {
            target_in[i] = 0.0;
            target_out[i] = on;
        } else {
            target_in[i] = 0.0;
            target_out[i] = 0.0;
        }
    }
}

double hyd_next_pwm_edge(const HydParams *p, const double u_valve[4], double t)
{
    int i;
    double s, k, phase, best = INFINITY;
    if (p->pwm_mode != 1) return INFINITY;
    s = t * p->f_pwm;
    k = floor(s + PWM_EPS);
    phase = s - k;
    for (i = 0; i < HYD_NWHEELS; i++) {
        double d = fabs(clip_u(u_valve[i])), next;
        if (d >= 1.0 - PWM_EPS || d <= PWM_EPS) continue;
        next = phase < d - PWM_EPS ? k + d : k + 1.0;
        if (next < best) best = next;
    }
    return isinf(best) ? best : best / p->f_pwm;
}

/* ---- smooth elementary laws -------------------------------------------- */

static double smax(double a, double e) { return 0.5 * (a + sqrt(a * a + e * e)); }
static double dsmax(double a, double e) { return 0.5 * (1.0 + a / sqrt(a * a + e * e)); }

/* Regularised orifice law q(dp) = dp / (dp^2 + e^2)^(1/4) and its derivative. */
static double orif(double dp, double e2) { return dp / sqrt(sqrt(dp * dp + e2)); }
static double dorif(double dp, double e2)
{
    double r = dp * dp + e2, qr = sqrt(sqrt(r));
    return (0.5 * dp * dp + e2) / (r * qr);
}

static double orifice_K(double Cd, double d, double rho) { return Cd * (0.25 * PI * d * d) * sqrt(2.0 / rho); }

void hyd_circuit_pressures(const HydParams *p, double p_master, double pc[2])
{
    double pm = (p_master > 0.0) ? p_master : 0.0; /* also maps NaN to 0 */
    pc[0] = p->ratio_f * pm;
    /* Offset so that pc_r(0) = 0 exactly; slope stays >= prop_slope >= 0. */
    pc[1] = p->ratio_r * (pm - (1.0 - p->prop_slope) * (smax(pm - p->p_prop_knee, p->dp_prop_smooth) -
                                                        smax(-p->p_prop_knee, p->dp_prop_smooth)));
}

double hyd_acc_pressure(const HydParams *p, double V)
{
    double e = p->V_acc_eps;
    return p->p_acc_pre * V / sqrt(V * V + e * e) + p->k_acc * V +
           p->k_acc_stop * (smax(V - p->V_acc_max, e) - smax(-p->V_acc_max, e));
}

static double dacc_pressure(const HydParams *p, double V)
{
    double e = p->V_acc_eps, r = V * V + e * e;
    return p->p_acc_pre * e * e / (r * sqrt(r)) + p->k_acc + p->k_acc_stop * dsmax(V - p->V_acc_max, e);
}

static double pump_flow(const HydParams *p, double V)
{
    return p->Q_pump_max * V / sqrt(V * V + p->V_pump_eps * p->V_pump_eps);
}

static double dpump_flow(const HydParams *p, double V)
{
    double e2 = p->V_pump_eps * p->V_pump_eps, r = V * V + e2;
    return p->Q_pump_max * e2 / (r * sqrt(r));
}

double hyd_compliance(const HydParams *p, int axle, double pr)
{
    double C0 = axle ? p->C0_r : p->C0_f, Ci = axle ? p->Cinf_r : p->Cinf_f, pc = axle ? p->p_c_r : p->p_c_f;
    return Ci + C0 / (1.0 + smax(pr, HYD_P_EPS) / pc);
}

static double dcompliance(const HydParams *p, int axle, double pr)
{
    double C0 = axle ? p->C0_r : p->C0_f, pc = axle ? p->p_c_r : p->p_c_f;
    double den = 1.0 + smax(pr, HYD_P_EPS) / pc;
    return -C0 / pc * dsmax(pr, HYD_P_EPS) / (den * den);
}

/* Per-axle orifice constants. */
typedef struct {
    double Kin[2], Kout[2];
} Orifices;

static void orifices(const HydParams *p, Orifices *o)
{
    o->Kin[0] = orifice_K(p->Cd_in, p->d_in_f, p->rho);
    o->Kin[1] = orifice_K(p->Cd_in, p->d_in_r, p->rho);
    o->Kout[0] = orifice_K(p->Cd_out, p->d_out_f, p->rho);
    o->Kout[1] = orifice_K(p->Cd_out, p->d_out_r, p->rho);
}

void hyd_flows(const HydParams *p, double p_master, const double x[HYD_NSTATES], double Q_in[4], double Q_out[4],
               double Q_pump[2])
{
    int i;
    double pc[2], pacc[2], e2 = p->dp_lam * p->dp_lam;
    Orifices o;
    orifices(p, &o);
    hyd_circuit_pressures(p, p_master, pc);
    pacc[0] = hyd_acc_pressure(p, x[HYD_IX_VACC(0)]);
    pacc[1] = hyd_acc_pressure(p, x[HYD_IX_VACC(1)]);
    for (i = 0; i < HYD_NWHEELS; i++) {
        int a = HYD_AXLE(i);
        double pr = x[HYD_IX_P(i)];
        Q_in[i] = o.Kin[a] * x[HYD_IX_XIN(i)] * orif(pc[a] - pr, e2);
        Q_out[i] = o.Kout[a] * x[HYD_IX_XOUT(i)] * orif(pr - pacc[a], e2);
    }
    Q_pump[0] = pump_flow(p, x[HYD_IX_VACC(0)]);
    Q_pump[1] = pump_flow(p, x[HYD_IX_VACC(1)]);
}

void hyd_rhs(const HydParams *p, double p_master, const double target_in[4], const double target_out[4],
             const double x[HYD_NSTATES], double xdot[HYD_NSTATES])
{
    int i;
    double Qin[4], Qout[4], Qp[2];
    hyd_flows(p, p_master, x, Qin, Qout, Qp);
    for (i = 0; i < HYD_NWHEELS; i++) {
        xdot[HYD_IX_P(i)] = (Qin[i] - Qout[i]) / hyd_compliance(p, HYD_AXLE(i), x[HYD_IX_P(i)]);
        xdot[HYD_IX_XIN(i)] = (target_in[i] - x[HYD_IX_XIN(i)]) / p->tau_in;
        xdot[HYD_IX_XOUT(i)] = (target_out[i] - x[HYD_IX_XOUT(i)]) / p->tau_out;
    }
    xdot[HYD_IX_VACC(0)] = Qout[0] + Qout[1] - Qp[0];
    xdot[HYD_IX_VACC(1)] = Qout[2] + Qout[3] - Qp[1];
}

void hyd_jacobian(const HydParams *p, double p_master, const double x[HYD_NSTATES], double J[HYD_NSTATES * HYD_NSTATES])
{
    int i, k;
    double pc[2], pacc[2], dpacc[2], e2 = p->dp_lam * p->dp_lam;
    Orifices o;
    orifices(p, &o);
    hyd_circuit_pressures(p, p_master, pc);
    for (k = 0; k < HYD_NSTATES * HYD_NSTATES; k++) J[k] = 0.0;
    for (k = 0; k < 2; k++) {
        double V = x[HYD_IX_VACC(k)];
        pacc[k] = hyd_acc_pressure(p, V);
        dpacc[k] = dacc_pressure(p, V);
        J[HYD_IX_VACC(k) * HYD_NSTATES + HYD_IX_VACC(k)] = -dpump_flow(p, V);
    }
    for (i = 0; i < HYD_NWHEELS; i++) {
        int a = HYD_AXLE(i), rp = HYD_IX_P(i) * HYD_NSTATES, rv = HYD_IX_VACC(a) * HYD_NSTATES;
        double pr = x[HYD_IX_P(i)], xin = x[HYD_IX_XIN(i)], xout = x[HYD_IX_XOUT(i)];
        double din = pc[a] - pr, dout = pr - pacc[a];
        double qin = orif(din, e2), qout = orif(dout, e2);
        double gin = o.Kin[a] * xin * dorif(din, e2), gout = o.Kout[a] * xout * dorif(dout, e2);
        double C = hyd_compliance(p, a, pr), dC = dcompliance(p, a, pr);
        double Qnet = o.Kin[a] * xin * qin - o.Kout[a] * xout * qout;
        J[rp + HYD_IX_P(i)] = (-gin - gout) / C - Qnet * dC / (C * C);
        J[rp + HYD_IX_XIN(i)] = o.Kin[a] * qin / C;
        J[rp + HYD_IX_XOUT(i)] = -o.Kout[a] * qout / C;
        J[rp + HYD_IX_VACC(a)] = gout * dpacc[a] / C;
        J[HYD_IX_XIN(i) * HYD_NSTATES + HYD_IX_XIN(i)] = -1.0 / p->tau_in;
        J[HYD_IX_XOUT(i) * HYD_NSTATES + HYD_IX_XOUT(i)] = -1.0 / p->tau_out;
        J[rv + HYD_IX_P(i)] = gout;
        J[rv + HYD_IX_XOUT(i)] = o.Kout[a] * qout;
        J[rv + HYD_IX_VACC(a)] -= gout * dpacc[a];
    }
}

double hyd_brake_gain(const HydParams *p, int wheel)
{
    if (HYD_AXLE(wheel) == 0) return p->A_piston_f * 2.0 * p->mu_pad_f * p->r_eff_f;
    return p->A_piston_r * 2.0 * p->mu_pad_r * p->r_eff_r;
}

void hyd_brake_torque(const HydParams *p, const double x[HYD_NSTATES], double T_brake[4])
{
    int i;
    for (i = 0; i < HYD_NWHEELS; i++) {
        double pr = x[HYD_IX_P(i)];
        T_brake[i] = (pr > 0.0 ? pr : 0.0) * hyd_brake_gain(p, i);
    }
}

double hyd_caliper_pressure(const double x[HYD_NSTATES], int wheel) { return x[HYD_IX_P(wheel)]; }

void hyd_state_nominal(const HydParams *p, double nominal[HYD_NSTATES])
{
    int i;
    for (i = 0; i < HYD_NWHEELS; i++) {
        nominal[HYD_IX_P(i)] = 1e7; /* 100 bar */
        nominal[HYD_IX_XIN(i)] = 1.0;
        nominal[HYD_IX_XOUT(i)] = 1.0;
    }
    nominal[HYD_IX_VACC(0)] = p->V_acc_max;
    nominal[HYD_IX_VACC(1)] = p->V_acc_max;
}
