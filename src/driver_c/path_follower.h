/* Lateral control on the track centre line: pure pursuit (rear-axle reference,
 * look-ahead growing with speed) or Stanley (front-axle reference with a
 * heading and cross-track terms), followed by a steering angle and rate limit. */
#ifndef DRIVER_PATH_FOLLOWER_H
#define DRIVER_PATH_FOLLOWER_H

#include "track.h"

enum { PF_PURE_PURSUIT = 1, PF_STANLEY = 2 };

typedef struct {
    int method;
    double wheelbase;      /* [m] */
    double l_rear;         /* CG to rear axle [m] */
    double preview_min;    /* look-ahead at standstill [m] */
    double preview_time;   /* look-ahead growth with speed [s] */
    double stanley_gain;   /* [1] */
    double steer_max;      /* [rad] */
    double steer_rate_max; /* [rad/s] */
} FollowerParams;

/* Look-ahead distance at speed v. */
double pf_preview(const FollowerParams *p, double v);

/* Unlimited front road-wheel angle for the car at CG (x, y), heading psi, speed
 * v, whose CG projects on station s_cg. `hint` is a segment near the car. */
double pf_command(const FollowerParams *p, const Track *t, double x, double y, double psi, double v, double s_cg,
                  int hint);

/* The command after the angle limit and a rate limit over dt from `prev`. */
double pf_limit(const FollowerParams *p, double prev, double cmd, double dt);

#endif
