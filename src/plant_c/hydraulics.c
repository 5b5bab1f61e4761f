/* Brake hydraulics: master cylinder, two circuits, 4-channel ABS modulator.
 * Equations and state layout: see hydraulics.h. */
#include "hydraulics.h"

#include <math.h>

#define PI 3.14159265358979323846

/* Parameter table. PO: lower bound exclusive, PC: inclusive. The message is
 * built by the preprocessor so hyd_check_params can return a static string. */
#define PO(f, lo, hi, u, d) \
    { #f, offsetof(HydParams, f), 0, lo, hi, 1, u, d, #f " must be a finite number in (" #lo ", " #hi "] " u }
#define PC(f, lo, hi, u, d) \
    { #f, offsetof(HydParams, f), 0, lo, hi, 0, u, d, #f " must be a finite number in [" #lo ", " #hi "] " u }

static const HydParamInfo PARAMS[] = {
    PO(rho, 500.0, 2000.0, "kg/m3", "Brake fluid density"),
    PO(dp_lam, 1.0, 1e6, "Pa", "Orifice turbulent/laminar transition pressure difference"),
    PC(ratio_f, 0.0, 5.0, "1", "Front circuit pressure / master pressure"),
    PC(ratio_r, 0.0, 5.0, "1", "Rear circuit pressure / master pressure below the proportioning knee"),
    PC(p_prop_knee, 0.0, 1e8, "Pa", "Rear proportioning valve knee pressure"),
    PC(prop_slope, 0.0, 1.0, "1", "Rear pressure slope above the knee (1 = no proportioning)"),
    PO(dp_prop_smooth, 0.0, 1e7, "Pa", "Rounding width of the proportioning knee"),
    PO(Cd_in, 0.0, 1.0, "1", "Inlet valve discharge coefficient"),
    PO(Cd_out, 0.0, 1.0, "1", "Outlet valve discharge coefficient"),
    PO(d_in_f, 0.0, 0.01, "m", "Front inlet effective orifice diameter (valve and line)"),
    PO(d_in_r, 0.0, 0.01, "m", "Rear inlet effective orifice diameter (valve and line)"),
    PO(d_out_f, 0.0, 0.01, "m", "Front outlet valve orifice diameter"),
    PO(d_out_r, 0.0, 0.01, "m", "Rear outlet valve orifice diameter"),
    PO(tau_in, 1e-5, 0.1, "s", "Inlet valve magnetic lag time constant"),
    PO(tau_out, 1e-5, 0.1, "s", "Outlet valve magnetic lag time constant"),
    { "pwm_mode", offsetof(HydParams, pwm_mode), 1, 0.0, 1.0, 0, "1",
      "Valve duty: 0 averaged opening, 1 simulate PWM switching edges",
      "pwm_mode must be 0 (averaged duty) or 1 (PWM edges)" },
    PO(f_pwm, 0.0, 1e5, "Hz", "Valve PWM frequency (pwm_mode 1)"),
    PO(C0_f, 0.0, 1e-10, "m3/Pa", "Front caliper low-pressure compliance part"),
    PO(C0_r, 0.0, 1e-10, "m3/Pa", "Rear caliper low-pressure compliance part"),
    PC(Cinf_f, 0.0, 1e-10, "m3/Pa", "Front caliper/hose pressure-independent compliance"),
    PC(Cinf_r, 0.0, 1e-10, "m3/Pa", "Rear caliper/hose pressure-independent compliance"),
    PO(p_c_f, 0.0, 1e8, "Pa", "Front compliance stiffening pressure"),
    PO(p_c_r, 0.0, 1e8, "Pa", "Rear compliance stiffening pressure"),
    PO(A_piston_f, 0.0, 0.01, "m2", "Front piston area on one side of the disc"),
    PO(A_piston_r, 0.0, 0.01, "m2", "Rear piston area on one side of the disc"),
    PC(mu_pad_f, 0.0, 2.0, "1", "Front pad friction coefficient"),
    PC(mu_pad_r, 0.0, 2.0, "1", "Rear pad friction coefficient"),
    PO(r_eff_f, 0.0, 0.5, "m", "Front effective friction radius"),
    PO(r_eff_r, 0.0, 0.5, "m", "Rear effective friction radius"),
    PC(p_acc_pre, 0.0, 5e6, "Pa", "Low-pressure accumulator spring preload pressure"),
    PC(k_acc, 0.0, 1e16, "Pa/m3", "Low-pressure accumulator spring rate"),
    PO(V_acc_max, 0.0, 1e-4, "m3", "Low-pressure accumulator capacity (end stop)"),
    PC(k_acc_stop, 0.0, 1e18, "Pa/m3", "Low-pressure accumulator end-stop stiffness"),
    PO(V_acc_eps, 0.0, 1e-6, "m3", "Smoothing volume of accumulator preload and end stop"),
    PC(Q_pump_max, 0.0, 1e-3, "m3/s", "Return pump delivery per circuit"),
    PO(V_pump_eps, 0.0, 1e-5, "m3", "Accumulator volume below which the pump delivery fades"),
};

#undef PO
#undef PC

const HydParamInfo *hyd_param_table(size_t *n)
{
    if (n) *n = sizeof PARAMS / sizeof PARAMS[0];
    return PARAMS;
}

void hyd_default_params(HydParams *p)
{
    p->rho = 1050.0;          /* DOT 4 */
    p->dp_lam = 1e4;          /* 0.1 bar: well below working pressures */
    p->ratio_f = 1.0;
    p->ratio_r = 1.0;
    p->p_prop_knee = 3e6;
    p->prop_slope = 1.0;      /* proportioning off by default */
    p->dp_prop_smooth = 2e5;
    p->Cd_in = 0.65;
    p->Cd_out = 0.65;
    /* Diameters sized for a 0 -> 100 bar t90 of about 20 ms on both axles. */
    p->d_in_f = 0.68e-3;
    p->d_in_r = 0.56e-3;
    p->d_out_f = 0.70e-3;
    p->d_out_r = 0.60e-3;
    p->tau_in = 3e-3;
    p->tau_out = 3e-3;
    p->pwm_mode = 0;
    p->f_pwm = 200.0;
    /* About 0.50 cm3 (front) and 0.34 cm3 (rear) per caliper at 100 bar,
     * rear scaled by piston area. */
    p->C0_f = 1.31e-13;
    p->C0_r = 0.89e-13;
    p->Cinf_f = 1.0e-14;
    p->Cinf_r = 0.7e-14;
    p->p_c_f = 1.5e6;
    p->p_c_r = 1.5e6;
    /* Gains 6.55e-4 * 2 * 0.45 * 0.090 = 5.31e-5 N.m/Pa (5.31 N.m/bar) front,
     * 4.45e-4 * 2 * 0.45 * 0.080 = 3.20e-5 (3.20 N.m/bar) rear. */
    p->A_piston_f = 6.55e-4;
    p->A_piston_r = 4.45e-4;
    p->mu_pad_f = 0.45;
    p->mu_pad_r = 0.45;
    p->r_eff_f = 0.090;
    p->r_eff_r = 0.080;
    p->p_acc_pre = 2e5;
    p->k_acc = 1e11;          /* +3 bar at full */
    p->V_acc_max = 3e-6;
    p->k_acc_stop = 1e14;
    p->V_acc_eps = 1e-8;
    p->Q_pump_max = 4e-6;
    p->V_pump_eps = 2e-8;
}

const char *hyd_check_params(const HydParams *p)
{
    size_t i, n = sizeof PARAMS / sizeof PARAMS[0];
    if (!p) return "HydParams pointer is NULL";
    for (i = 0; i < n; i++) {
        const HydParamInfo *e = &PARAMS[i];
        const char *base = (const char *)p + e->offset;
        double v;
        if (e->is_int) {
            v = (double)*(const int *)(const void *)base;
        } else {
            v = *(const double *)(const void *)base;
        }
        if (!isfinite(v) || v > e->max || v < e->min || (e->min_open && v <= e->min)) return e->message;
    }
    if (p->V_acc_eps >= p->V_acc_max) return "V_acc_eps must be smaller than V_acc_max";
    return NULL;
}

void hyd_init_states(const HydParams *p, double x[HYD_NSTATES])
{
    int i;
    (void)p;
    for (i = 0; i < 4; i++) {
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

void hyd_valve_targets(const HydParams *p, const double u_valve[4], double t,
                       double target_in[4], double target_out[4])
{
    int i;
    double s = t * p->f_pwm, k = floor(s + PWM_EPS), phase = s - k;
    for (i = 0; i < 4; i++) {
        double u = clip_u(u_valve[i]), d = fabs(u), on;
        if (p->pwm_mode == 1) {
            if (d >= 1.0 - PWM_EPS) on = 1.0;
            else if (d <= PWM_EPS) on = 0.0;
            else on = phase < d - PWM_EPS ? 1.0 : 0.0;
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
    for (i = 0; i < 4; i++) {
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

static double orifice_K(double Cd, double d, double rho)
{
    return Cd * (0.25 * PI * d * d) * sqrt(2.0 / rho);
}

void hyd_circuit_pressures(const HydParams *p, double p_master, double pc[2])
{
    double pm = (p_master > 0.0) ? p_master : 0.0; /* also maps NaN to 0 */
    pc[0] = p->ratio_f * pm;
    /* Offset so that pc_r(0) = 0 exactly; slope stays >= prop_slope >= 0. */
    pc[1] = p->ratio_r * (pm - (1.0 - p->prop_slope) * (smax(pm - p->p_prop_knee, p->dp_prop_smooth)
                                                         - smax(-p->p_prop_knee, p->dp_prop_smooth)));
}

double hyd_acc_pressure(const HydParams *p, double V)
{
    double e = p->V_acc_eps;
    return p->p_acc_pre * V / sqrt(V * V + e * e) + p->k_acc * V
           + p->k_acc_stop * (smax(V - p->V_acc_max, e) - smax(-p->V_acc_max, e));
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

void hyd_flows(const HydParams *p, double p_master, const double x[HYD_NSTATES],
               double Q_in[4], double Q_out[4], double Q_pump[2])
{
    int i;
    double pc[2], pacc[2], e2 = p->dp_lam * p->dp_lam;
    Orifices o;
    orifices(p, &o);
    hyd_circuit_pressures(p, p_master, pc);
    pacc[0] = hyd_acc_pressure(p, x[HYD_IX_VACC(0)]);
    pacc[1] = hyd_acc_pressure(p, x[HYD_IX_VACC(1)]);
    for (i = 0; i < 4; i++) {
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
    for (i = 0; i < 4; i++) {
        xdot[HYD_IX_P(i)] = (Qin[i] - Qout[i]) / hyd_compliance(p, HYD_AXLE(i), x[HYD_IX_P(i)]);
        xdot[HYD_IX_XIN(i)] = (target_in[i] - x[HYD_IX_XIN(i)]) / p->tau_in;
        xdot[HYD_IX_XOUT(i)] = (target_out[i] - x[HYD_IX_XOUT(i)]) / p->tau_out;
    }
    xdot[HYD_IX_VACC(0)] = Qout[0] + Qout[1] - Qp[0];
    xdot[HYD_IX_VACC(1)] = Qout[2] + Qout[3] - Qp[1];
}

void hyd_jacobian(const HydParams *p, double p_master, const double x[HYD_NSTATES],
                  double J[HYD_NSTATES * HYD_NSTATES])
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
    for (i = 0; i < 4; i++) {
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
    for (i = 0; i < 4; i++) {
        double pr = x[HYD_IX_P(i)];
        T_brake[i] = (pr > 0.0 ? pr : 0.0) * hyd_brake_gain(p, i);
    }
}

double hyd_caliper_pressure(const double x[HYD_NSTATES], int wheel)
{
    return x[HYD_IX_P(wheel)];
}

void hyd_state_nominal(const HydParams *p, double nominal[HYD_NSTATES])
{
    int i;
    for (i = 0; i < 4; i++) {
        nominal[HYD_IX_P(i)] = 1e7; /* 100 bar */
        nominal[HYD_IX_XIN(i)] = 1.0;
        nominal[HYD_IX_XOUT(i)] = 1.0;
    }
    nominal[HYD_IX_VACC(0)] = p->V_acc_max;
    nominal[HYD_IX_VACC(1)] = p->V_acc_max;
}
