/* Vehicle body, ride, wheel-spin and transient tyre-slip dynamics of the plant.
 *
 * Frames and signs: ISO body frame (x forward, y left, z up), yaw positive to the
 * left, pitch theta positive nose down, roll phi positive left side up. Wheels
 * i = 0..3 are fl, fr, rl, rr. Tyre kappa/alpha follow tire.h (SAE/MF: kappa < 0
 * braking).
 *
 * Ride model (linearised Lagrange equations, small angles, constant mass matrix):
 * a sprung mass with heave z, pitch theta, roll phi on four corner springs,
 * dampers and two anti-roll bars; four unsprung masses on the tyre vertical
 * stiffness. z, theta, phi and the unsprung heights zu are deviations from the
 * static equilibrium at rest (the corner preloads carry gravity), so the static
 * state is all zeros. Tyre and suspension forces act on the vehicle at ground
 * level (pitch/roll centres at the ground, no anti-geometry); the unsprung
 * masses ride at wheel-centre height R. With m, h_cg, weight_front describing the
 * whole car, the steady pitch balance then gives exactly the textbook load
 * transfer m a_x h_cg / wheelbase (plus h_cp D / wheelbase from drag).
 *
 * Wheels: J domega/dt = T_drive - T_brake - Fx R - Crr Fz R. The brake is
 * Coulomb friction of capacity T_cap: while rolling (omega > 0) it is T_cap;
 * a locked wheel (mode set by the solver's root finding) has domega/dt = 0 and
 * stays locked while T_drive - Fx R - Crr Fz R <= T_cap (veh_unlock_margin).
 * Wheels never turn backwards: a car moving backwards slides
 * on held wheels; reversing under power is not modelled.
 *
 * Transient slip (Pacejka, Tire and Vehicle Dynamics: first-order relaxation of
 * the slips with relaxation lengths, plus a low-speed damping term):
 *   sigma_k dkappa'/dt = (omega R - v_cx) - V kappa',
 *   sigma_a dalpha'/dt = v_cy - V alpha',  V = sqrt(v_cx^2 + v_low^2),
 * so the slips are defined (and decay) at standstill. The relaxation lengths shrink
 * with the slip, sigma = sigma0 / (1 + (slip / slip_half)^2): a sliding contact patch
 * cannot store the deflection a linear carcass would (in the brush model the
 * relaxation length falls with the slope of the force curve), and without this a locked
 * wheel would keep kappa' = -1, i.e. its full sliding force, for sigma / v_low after the
 * car has stopped and drive it backwards. The force model sees kappa' and alpha'
 * (= tan alpha, handed to it as such) plus a low-speed damping term (slip velocity /
 * v_sd, fading in below v_damp) that damps the tyre-spring / vehicle-mass oscillation
 * near rest.
 */
#ifndef VEHICLE_H
#define VEHICLE_H

#include "tire.h"

#define VEH_NWHEELS 4 /* fl, fr, rl, rr */

/* Vehicle state layout (the plant appends the hydraulic states after these). */
enum {
    VX_VX = 0,
    VX_VY,
    VX_R,
    VX_X,
    VX_Y,
    VX_PSI,
    VX_S,
    VX_Z,
    VX_TH,
    VX_PH,
    VX_VZ,
    VX_VTH,
    VX_VPH,
    VX_ZU0,               /* 4 unsprung heights [m] */
    VX_VZU0 = VX_ZU0 + 4, /* 4 unsprung vertical speeds [m/s] */
    VX_OM0 = VX_VZU0 + 4, /* 4 wheel spin speeds [rad/s] */
    VX_KA0 = VX_OM0 + 4,  /* 4 transient longitudinal slips [1] */
    VX_AL0 = VX_KA0 + 4,  /* 4 transient lateral slips (tan alpha) [1] */
    VEH_NSTATES = VX_AL0 + 4
};

typedef struct {
    /* mass and geometry of the whole car */
    double m;                /* total mass with driver [kg] */
    double h_cg;             /* total CG height [m] */
    double wheelbase;        /* [m] */
    double weight_front;     /* static front axle load fraction [1] */
    double track_f, track_r; /* [m] */
    double Izz;              /* total yaw inertia [kg.m2] */
    double Iyy_s, Ixx_s;     /* sprung-mass pitch and roll inertia [kg.m2] */
    double m_u_f, m_u_r;     /* unsprung mass per corner [kg] */
    /* wheels and tyres */
    double R;                      /* effective rolling radius = wheel-centre height [m] */
    double J_f, J_r;               /* wheel spin inertia per wheel, rear incl. drivetrain [kg.m2] */
    double k_t, c_t;               /* tyre vertical stiffness [N/m] and damping [N.s/m] */
    double Crr;                    /* rolling resistance coefficient [1] */
    double sigma_k, sigma_a;       /* relaxation lengths at small slip [m] */
    double kappa_half, alpha_half; /* slip (kappa, tan alpha) at which they have halved [1] */
    double v_low;                  /* slip regularisation speed [m/s] */
    double v_sd;                   /* low-speed slip damping: slip added = slip velocity / v_sd [m/s] */
    double v_damp;                 /* speed below which the low-speed damping fades in [m/s] */
    /* suspension (wheel rates) */
    double k_s_f, k_s_r;     /* [N/m] */
    double c_s_f, c_s_r;     /* [N.s/m] */
    double k_arb_f, k_arb_r; /* anti-roll bar roll stiffness per axle [N.m/rad] */
    /* aero */
    double rho_air;  /* [kg/m3] */
    double CdA, ClA; /* drag and downforce areas [m2] */
    double aero_bal; /* front fraction of downforce [1] */
    double h_cp;     /* height of the drag force [m] */
    double g;        /* [m/s2] */
} VehParams;

/* Derived constants (computed once by veh_derive, flat). */
typedef struct {
    double ms, hs;                            /* sprung mass, its CG height */
    double m_u_tot;                           /* sum of unsprung masses */
    double lf, lr;                            /* total CG to front / rear axle */
    double a[4], b[4];                        /* corner x, y relative to the sprung CG */
    double xw[4], yw[4];                      /* contact patch x, y relative to the total CG */
    double m_u[4], J[4], ks[4], cs[4], kb[4]; /* per corner: unsprung mass, inertia, rates */
    double Fs0[4], Fz0[4];                    /* static spring preloads and tyre loads at rest */
    double m_eff;                             /* m + sum J / R^2 (for reference only) */
} VehDerived;

typedef struct {
    double steer;      /* front road-wheel angle [rad] */
    double T_drive[4]; /* drive torque per wheel [N.m] (front 0) */
    double mu[4];      /* road friction scale per wheel [1] */
    /* tire_mu_stiffness_factor(tire, mu[i]) for the mu_k_of[i] == mu[i] it was computed at
     * (veh_update_mu_k: at initialisation, at the start of every step and before the outputs,
     * the only places where mu can have changed since the last RHS) */
    double mu_k_of[4], mu_k[4];
} VehInputs;

/* Everything the RHS computes that outputs and events need. */
typedef struct {
    double Fx[4], Fy[4], Fz[4]; /* tyre frame forces [N] */
    double slip[4];             /* kinematic slip, positive braking, 1 locked */
    double a_x, a_y;            /* CG acceleration in the body frame [m/s2] */
    double unlock[4];           /* T_drive - Fx R - Crr Fz R - T_cap [N.m] */
} VehOut;

/* Kinematics and forces of one tyre (what the force model was called with and gave). */
typedef struct {
    double vwx, vwy;   /* contact point velocity in the wheel frame [m/s] */
    double vs;         /* longitudinal slip velocity omega R - v_wx (negative braking) [m/s] */
    double V;          /* regularised speed of the slip decay [m/s] */
    double Fz, Fx, Fy; /* [N] */
} VehWheel;

void veh_default_params(VehParams *p);
/* NULL when consistent, else a static message naming the parameter(s). */
const char *veh_check_params(const VehParams *p);
void veh_derive(const VehParams *p, VehDerived *d);
/* Initial state: straight run at v0 with wheels rolling freely (omega = v0/R), ride
 * in the quasi-static equilibrium under the aero loads at v0 (zero accelerations). */
void veh_initial_state(const VehParams *p, const VehDerived *d, double v0, double x[VEH_NSTATES]);
/* Refreshes in->mu_k for the wheels whose mu changed (all of them with force, which a new tyre
 * model or mu_stiffness_exp needs). */
void veh_update_mu_k(const TireModel *tire, VehInputs *in, int force);

/* Right-hand side. locked[i] != 0: wheel i held at omega = 0. T_cap: brake capacity.
 * out may be NULL. */
void veh_rhs(const VehParams *p, const VehDerived *d, const TireModel *tire, const VehInputs *in, const int locked[4],
             const double T_cap[4], const double x[VEH_NSTATES], double xdot[VEH_NSTATES], VehOut *out);
/* Tyre results shared between right-hand sides: a difference-quotient Jacobian column of one
 * wheel's state changes only that wheel's tyre. */
typedef struct {
    VehWheel wheel[VEH_NWHEELS];
    unsigned reuse; /* bit i set: wheel i takes wheel[i] instead of the force model */
    int record;     /* 1: the call writes all its tyre results to wheel[] */
} VehTyreCache;
/* As veh_rhs, the tyres through cache (NULL: as veh_rhs). */
void veh_rhs_cached(const VehParams *p, const VehDerived *d, const TireModel *tire, const VehInputs *in,
                    const int locked[4], const double T_cap[4], const double x[VEH_NSTATES], double xdot[VEH_NSTATES],
                    VehOut *out, VehTyreCache *cache);
/* out->unlock[i] of veh_rhs for one wheel only (root function of a locked wheel). */
double veh_unlock_margin(const VehParams *p, const VehDerived *d, const TireModel *tire, const VehInputs *in,
                         double T_cap, const double x[VEH_NSTATES], int i);
/* Absolute-tolerance scales. */
void veh_state_nominal(const VehParams *p, double nominal[VEH_NSTATES]);
/* Contact patch world positions. */
void veh_patch_positions(const VehDerived *d, const double x[VEH_NSTATES], double px[4], double py[4]);

#endif
