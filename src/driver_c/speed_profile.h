/* Quasi-steady target-speed profile over a track with a g-g limit.
 *
 * Limits at speed v on a point of curvature kappa (all accelerations in m/s2):
 *   a_tot(v)   = mu (g + c_l v^2),  c_l = rho ClA / (2 m)   lateral grip (circle radius)
 *   a_y        = v^2 |kappa|                                 lateral demand
 *   d(v)       = rho CdA v^2 / (2 m)                         drag deceleration
 * The tyres' longitudinal share a_t = a_x + d(v) (vehicle acceleration plus drag) obeys
 *   braking:  -a_t <= min(k_b sqrt(a_tot^2 - a_y^2), a_brake_max)
 *   driving:   a_t <= min((1 - wf) sqrt(a_tot^2 - a_y^2), F_drive(v) / m),
 *              F_drive(v) = min(2 T_drive_max / r, P_max / v)   (rear drive; rear axle
 *              carries (1 - wf) of the load and of the lateral force)
 * and a_y <= a_tot. k_b = brake_factor (the driver's aggressiveness): 1 is the
 * friction circle; above 1 the g-g limit is an ellipse stretched in braking (a
 * driver who brakes later and harder than the lateral grip suggests). Between two
 * points the acceleration is constant, a_x = (v1^2 - v0^2) / (2 ds), and must
 * satisfy the limits at BOTH ends, so the profile never asks for more than the
 * g-g limit allows anywhere. The
 * curvature used at a point is the largest |kappa| within two points either
 * side, which keeps the profile safe where a straight meets an arc.
 */
#ifndef DRIVER_SPEED_PROFILE_H
#define DRIVER_SPEED_PROFILE_H

#include "track.h"

typedef struct {
    double mu;           /* friction level the driver plans with [1] */
    double g;            /* [m/s2] */
    double mass;         /* [kg] */
    double ClA, CdA;     /* downforce and drag areas [m2] */
    double rho;          /* air density [kg/m3] */
    double weight_front; /* static front load fraction [1] */
    double T_drive_max;  /* per rear wheel [N.m] */
    double P_max;        /* total drive power [W] */
    double r_wheel;      /* [m] */
    double a_brake_max;  /* brake hardware limit on a_t [m/s2] */
    double brake_factor; /* braking semi-axis of the g-g ellipse over mu [1] */
    double v_max;        /* top speed the driver aims for [m/s] */
} SpeedLimits;

double sp_a_total(const SpeedLimits *l, double v);
double sp_drag(const SpeedLimits *l, double v);
/* Largest tyre acceleration a_t for driving / braking (as a positive number) at
 * speed v and |curvature| k; negative when the lateral demand alone exceeds a_tot. */
double sp_drive_max(const SpeedLimits *l, double v, double k);
double sp_brake_max(const SpeedLimits *l, double v, double k);
/* Highest speed at which a_y <= a_tot on curvature k (v_max when not limiting). */
double sp_v_lateral(const SpeedLimits *l, double k);

/* Computes v[i] at every track point. Open tracks start at v_start (<= the
 * lateral limit there); closed tracks are periodic. k_eff receives the curvature
 * used per point. */
void sp_compute(const SpeedLimits *l, const Track *t, double v_start, double *v, double *k_eff);

/* Target speed and its along-track acceleration v dv/ds at station s. */
void sp_at(const Track *t, const double *v, double s, double *v_target, double *a_target);

/* Speed at the end of the decreasing stretch of the profile that contains
 * station s (the apex the braking branch leads to; the next point's speed where
 * the profile does not fall there). */
double sp_apex(const Track *t, const double *v, double s);

#endif
