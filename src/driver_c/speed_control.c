#include "speed_control.h"

void lc_command(const LongParams *p, double v, double v_target, double a_target, double p_prev, double dt,
                double f_drive_cap, LongCmd *out)
{
    double a_cmd = a_target + p->kp * (v_target - v);
    double vv = v > 0.0 ? v : 0.0;
    double resist = 0.5 * p->rho * p->CdA * vv * vv + p->Crr * p->mass * p->g;
    double f = p->mass * a_cmd + resist; /* force the tyres must produce, + forward */
    double p_cmd = 0.0, t = 0.0, dp;
    if (f >= 0.0) {
        if (f > f_drive_cap) f = f_drive_cap > 0.0 ? f_drive_cap : 0.0;
        t = 0.5 * f * p->r_wheel;
        if (t > p->T_drive_max) t = p->T_drive_max;
        if (vv > 0.1 && t * 2.0 * vv / p->r_wheel > p->P_max) t = 0.5 * p->P_max * p->r_wheel / vv;
    } else if (-f > p->coast_band * p->mass) {
        /* f is shared by both axles through the car's brake balance, so the total
         * brake torque over the four wheels is -f r. */
        p_cmd = p->brake_ff_gain * (-f) * p->r_wheel / (2.0 * (p->brake_gain_front + p->brake_gain_rear));
        if (p_cmd > p->p_max) p_cmd = p->p_max;
    }
    dp = p->p_rate_max * dt;
    if (p_cmd > p_prev + dp) p_cmd = p_prev + dp;
    if (p_cmd < p_prev - dp) p_cmd = p_prev - dp;
    if (p_cmd < 0.0) p_cmd = 0.0;
    /* no throttle while the brake pedal is still pressed */
    if (p_cmd > 0.0) t = 0.0;
    out->p_master = p_cmd;
    out->T_drive = t;
}
