#include "path_follower.h"

#include <math.h>

#define PF_PI 3.14159265358979323846

static double wrap_pi(double a)
{
    a = fmod(a + PF_PI, 2.0 * PF_PI);
    if (a < 0.0) a += 2.0 * PF_PI;
    return a - PF_PI;
}

double pf_preview(const FollowerParams *p, double v) { return p->preview_min + p->preview_time * (v > 0.0 ? v : 0.0); }

static double pure_pursuit(const FollowerParams *p, const Track *t, double x, double y, double psi, double v,
                           double s_cg)
{
    double c = cos(psi), sn = sin(psi);
    double xr = x - p->l_rear * c, yr = y - p->l_rear * sn;
    double tx, ty, dx, dy, lx, ly, d2;
    /* Geometric look-ahead from the rear axle: the steering that puts the rear
     * axle on a circle through the target point (exact for a kinematic car). */
    track_at(t, s_cg - p->l_rear + pf_preview(p, v), &tx, &ty, NULL);
    dx = tx - xr;
    dy = ty - yr;
    lx = c * dx + sn * dy;
    ly = -sn * dx + c * dy;
    d2 = lx * lx + ly * ly;
    if (d2 < 1e-9) return 0.0;
    if (lx < 0.0) return ly >= 0.0 ? p->steer_max : -p->steer_max; /* target behind: turn hard towards it */
    return atan(p->wheelbase * 2.0 * ly / d2);
}

static double stanley(const FollowerParams *p, const Track *t, double x, double y, double psi, double v, int hint)
{
    double lf = p->wheelbase - p->l_rear;
    double xf = x + lf * cos(psi), yf = y + lf * sin(psi), sf, lat, tx, ty, tpsi;
    track_project(t, xf, yf, hint, 8, &sf, &lat);
    track_at(t, sf, &tx, &ty, &tpsi);
    /* Heading error plus cross-track term (a front axle on the path needs a heading
     * error equal to the steering angle, so no curvature feed-forward is added).
     * The 1 m/s keeps the gain finite at rest. */
    return wrap_pi(tpsi - psi) + atan2(-p->stanley_gain * lat, v + 1.0);
}

double pf_command(const FollowerParams *p, const Track *t, double x, double y, double psi, double v, double s_cg,
                  int hint)
{
    return p->method == PF_STANLEY ? stanley(p, t, x, y, psi, v, hint) : pure_pursuit(p, t, x, y, psi, v, s_cg);
}

double pf_limit(const FollowerParams *p, double prev, double cmd, double dt)
{
    double dmax = p->steer_rate_max * dt;
    if (cmd > p->steer_max) cmd = p->steer_max;
    if (cmd < -p->steer_max) cmd = -p->steer_max;
    if (cmd > prev + dmax) cmd = prev + dmax;
    if (cmd < prev - dmax) cmd = prev - dmax;
    return cmd;
}
