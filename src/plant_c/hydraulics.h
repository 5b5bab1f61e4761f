/* Brake hydraulics of the vehicle plant: driver master cylinder feeding two
 * independent circuits (front, rear; FS rules), and a 4-channel ABS modulator
 * (per wheel a normally-open inlet valve and a normally-closed outlet valve to
 * the circuit's low-pressure accumulator, emptied by a return pump).
 *
 * Pure functions on flat structs, SI units, no global state. The right-hand
 * side is C1-smooth in the states (regularised orifice law, smooth max) so
 * an implicit BDF solver with Newton iteration converges; hyd_jacobian gives
 * its exact derivative.
 *
 * Equations (wheel i = 0..3 fl, fr, rl, rr; axle/circuit a = 0 front for
 * i < 2, 1 rear otherwise):
 *   circuit pressure  pc_f = ratio_f pm,
 *                     pc_r = ratio_r (pm - (1 - prop_slope) (smax(pm - p_prop_knee, dp_prop_smooth)
 *                                                            - smax(-p_prop_knee, dp_prop_smooth)))
 *   orifice           q(dp) = dp / (dp^2 + dp_lam^2)^(1/4)    (= sign(dp) sqrt|dp| for |dp| >> dp_lam)
 *                     K = Cd (pi d^2 / 4) sqrt(2 / rho)
 *   inlet, outlet     Q_in = K_in x_in q(pc - p),  Q_out = K_out x_out q(p - p_acc)
 *   caliper           dp/dt = (Q_in - Q_out) / C(p),  C(p) = Cinf + C0 / (1 + smax(p, HYD_P_EPS) / p_c)
 *   valves            dx/dt = (target - x) / tau
 *   accumulator       p_acc(V) = p_acc_pre V / sqrt(V^2 + V_acc_eps^2) + k_acc V
 *                              + k_acc_stop (smax(V - V_acc_max, V_acc_eps) - smax(-V_acc_max, V_acc_eps))
 *                     (p_acc(0) = 0: an empty accumulator sits on its stop and
 *                     the pump suction can draw the caliper to zero)
 *   pump              Q_pump = Q_pump_max V / sqrt(V^2 + V_pump_eps^2)
 *                     dV/dt = sum over the circuit's wheels of Q_out - Q_pump
 *   smax(a, e) = (a + sqrt(a^2 + e^2)) / 2
 * The pump returns fluid to the master-cylinder side, which the driver holds
 * at pm, so pumped fluid leaves the model.
 * p >= 0 and V >= 0 are invariant: at p = 0 the inlet can only fill and the
 * outlet only sees p_acc >= 0; at V = 0 both p_acc and Q_pump vanish.
 */
#ifndef HYDRAULICS_H
#define HYDRAULICS_H

#include <stddef.h>

#define HYD_NWHEELS 4
#define HYD_NSTATES 14

/* State layout. */
#define HYD_IX_P(i) (i)           /* caliper pressure of wheel i [Pa] */
#define HYD_IX_XIN(i) (4 + (i))   /* inlet valve opening of wheel i [1] */
#define HYD_IX_XOUT(i) (8 + (i))  /* outlet valve opening of wheel i [1] */
#define HYD_IX_VACC(c) (12 + (c)) /* accumulator volume of circuit c (0 front, 1 rear) [m3] */

/* Smoothing width of the max(p, 0) inside the compliance law [Pa]. */
#define HYD_P_EPS 1000.0

/* Axle (= circuit) of wheel i. */
#define HYD_AXLE(i) ((i) < 2 ? 0 : 1)

/* Defaults, ranges, units and FMU names of these fields: hyd_params.h (same order). */
typedef struct {
    /* fluid and orifice law */
    double rho;    /* brake fluid density [kg/m3] */
    double dp_lam; /* orifice turbulent/laminar transition pressure difference [Pa] */
    /* master cylinder -> circuits (brake balance, rear proportioning) */
    double ratio_f;        /* front circuit / master pressure [1] */
    double ratio_r;        /* rear circuit / master pressure below the knee [1] */
    double p_prop_knee;    /* rear proportioning valve knee pressure [Pa] */
    double prop_slope;     /* rear pressure slope above the knee [1]; 1 = no proportioning */
    double dp_prop_smooth; /* rounding width of the knee [Pa] */
    /* modulator valves */
    double Cd_in;   /* inlet discharge coefficient [1] */
    double Cd_out;  /* outlet discharge coefficient [1] */
    double d_in_f;  /* front inlet effective orifice diameter (valve + line) [m] */
    double d_in_r;  /* rear inlet effective orifice diameter [m] */
    double d_out_f; /* front outlet orifice diameter [m] */
    double d_out_r; /* rear outlet orifice diameter [m] */
    double tau_in;  /* inlet valve magnetic lag [s] */
    double tau_out; /* outlet valve magnetic lag [s] */
    int pwm_mode;   /* 0 averaged duty, 1 simulate PWM edges */
    double f_pwm;   /* PWM frequency [Hz] */
    /* calipers (incl. hose): C(p) = Cinf + C0 / (1 + p / p_c) */
    double C0_f, C0_r;     /* low-pressure compliance part [m3/Pa] */
    double Cinf_f, Cinf_r; /* pressure-independent compliance [m3/Pa] */
    double p_c_f, p_c_r;   /* compliance stiffening pressure [Pa] */
    /* brake torque = p * A_piston * 2 pads * mu_pad * r_eff */
    double A_piston_f, A_piston_r; /* piston area on one side of the disc [m2] */
    double mu_pad_f, mu_pad_r;     /* pad friction coefficient [1] */
    double r_eff_f, r_eff_r;       /* effective friction radius [m] */
    /* low-pressure accumulator (one per circuit) */
    double p_acc_pre;  /* spring preload pressure [Pa] */
    double k_acc;      /* spring rate [Pa/m3] */
    double V_acc_max;  /* capacity, end stop [m3] */
    double k_acc_stop; /* end-stop stiffness [Pa/m3] */
    double V_acc_eps;  /* smoothing volume of stop/preload [m3] */
    /* return pump (one per circuit) */
    double Q_pump_max; /* delivery when the accumulator holds fluid [m3/s] */
    double V_pump_eps; /* accumulator volume below which the pump flow fades [m3] */
} HydParams;

/* Static description of each parameter (for variable tables and checks). */
typedef struct {
    const char *name; /* field name in HydParams */
    size_t offset;    /* offsetof(HydParams, field) */
    int is_int;       /* 1: int field, else double */
    double min, max;  /* allowed range; min exclusive when min_open */
    int min_open;     /* 0: hyd_params.h has closed bounds only (modelDescription.xml has no open ones) */
    const char *unit; /* SI unit string ("" for 1) */
    const char *description;
    const char *message; /* error message naming field and range */
} HydParamInfo;

/* Table of all parameters; *n receives its length. */
const HydParamInfo *hyd_param_table(size_t *n);

void hyd_default_params(HydParams *p);
/* -1 when valid, else the index of the first row of hyd_param_table() out of its range,
 * or the table's length for a relation between rows (V_acc_eps < V_acc_max) or p NULL;
 * *msg (msg may be NULL) receives NULL or a static string naming the field(s) and what is
 * allowed (a row's message). */
int hyd_check_params(const HydParams *p, const char **msg);

/* Zero pressure, inlets open, outlets closed, accumulators empty. */
void hyd_init_states(const HydParams *p, double x[HYD_NSTATES]);

/* Valve targets from the command u_valve[i] in [-1, 1] (+1 apply, 0 hold,
 * -1 dump, between: PWM duty). Out-of-range values are clipped; NaN gives
 * the de-energised state (inlet open, outlet closed, i.e. apply).
 * PWM mode: each period (1/f_pwm, aligned to t = 0) starts with the
 * commanded valve (inlet for u > 0, outlet for u < 0) open for |u| of it,
 * then both closed (hold);
 * targets are right-continuous at edges. Evaluate at a time inside the
 * segment (e.g. its midpoint), keep them for the segment, and end segments
 * at hyd_next_pwm_edge. */
void hyd_valve_targets(const HydParams *p, const double u_valve[4], double t, double target_in[4],
                       double target_out[4]);
/* Next switching time strictly after t (+inf in averaged mode or when no
 * wheel is at a fractional duty). */
double hyd_next_pwm_edge(const HydParams *p, const double u_valve[4], double t);

/* Circuit pressures [Pa] (front, rear) for master pressure p_master (negative or NaN count as 0). */
void hyd_circuit_pressures(const HydParams *p, double p_master, double pc[2]);
/* Accumulator pressure [Pa] at volume V [m3]. */
double hyd_acc_pressure(const HydParams *p, double V);
/* Caliper compliance dV/dp [m3/Pa] of axle a at pressure pr. */
double hyd_compliance(const HydParams *p, int axle, double pr);
/* Flows [m3/s]: Q_in (circuit -> caliper), Q_out (caliper -> accumulator), Q_pump (accumulator -> master side). */
void hyd_flows(const HydParams *p, double p_master, const double x[HYD_NSTATES], double Q_in[4], double Q_out[4],
               double Q_pump[2]);

/* Right-hand side. p_master [Pa] >= 0 is the driver's master-cylinder pressure. */
void hyd_rhs(const HydParams *p, double p_master, const double target_in[4], const double target_out[4],
             const double x[HYD_NSTATES], double xdot[HYD_NSTATES]);
/* Exact Jacobian d xdot / d x of hyd_rhs, row-major: J[r * HYD_NSTATES + c] = d xdot[r] / d x[c]. */
void hyd_jacobian(const HydParams *p, double p_master, const double x[HYD_NSTATES],
                  double J[HYD_NSTATES * HYD_NSTATES]);

/* Brake gain dT/dp of wheel i [N.m/Pa]. */
double hyd_brake_gain(const HydParams *p, int wheel);
/* Clamping capacity [N.m] = max(p, 0) * gain, the Coulomb friction limit of each wheel. */
void hyd_brake_torque(const HydParams *p, const double x[HYD_NSTATES], double T_brake[4]);
double hyd_caliper_pressure(const double x[HYD_NSTATES], int wheel);

/* Absolute-tolerance scale (nominal magnitude) of each state, for CVODE. */
void hyd_state_nominal(const HydParams *p, double nominal[HYD_NSTATES]);

#endif
