/* Longitudinal driver: tracks a target speed with rear drive torque or
 * master-cylinder pressure. Feed-forward from the target acceleration through
 * the car's mass, drag, rolling resistance and brake gains, plus proportional
 * speed feedback. The brake feed-forward has its own gain: above 1 the driver
 * presses harder than the profile needs. */
#ifndef DRIVER_SPEED_CONTROL_H
#define DRIVER_SPEED_CONTROL_H

typedef struct {
    double mass, r_wheel, CdA, rho, Crr, g;
    double brake_gain_front, brake_gain_rear; /* per wheel [N.m/Pa] */
    double T_drive_max;                       /* per rear wheel [N.m] */
    double P_max;                             /* total [W] */
    double p_max;                             /* [Pa] */
    double p_rate_max;                        /* pedal apply/release rate [Pa/s] */
    double kp;                                /* speed feedback [1/s] */
    double brake_ff_gain;                     /* brake feed-forward factor [1] */
    double coast_band;                        /* tyre deceleration demand below which the driver only lifts [m/s2] */
} LongParams;

typedef struct {
    double p_master; /* [Pa] */
    double T_drive;  /* per rear wheel [N.m] */
} LongCmd;

/* New command at speed v for target v_target with target acceleration a_target,
 * from the previous pressure p_prev over dt (rate limit). The drive force is
 * capped at f_drive_cap [N]: the traction the driver plans with at this point,
 * so speed feedback never floors the throttle mid-corner. */
void lc_command(const LongParams *p, double v, double v_target, double a_target, double p_prev, double dt,
                double f_drive_cap, LongCmd *out);

#endif
