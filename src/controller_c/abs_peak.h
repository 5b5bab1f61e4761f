/* Online search for the peak of the tyre's mu-slip curve, per wheel. */
#ifndef ABS_PEAK_H
#define ABS_PEAK_H

#include "abs_real.h"

typedef struct {
    abs_real t_f, s_f; /* brake torque [N m] and slip, low-passed like the wheel acceleration */
    abs_real ms, mf;   /* weighted means of slip and tyre force [1, N] */
    abs_real f_ref;    /* the window's force when it last restarted, 0 if none [N] */
    abs_real vss, vsf; /* weighted variance of slip, covariance of slip and force */
    abs_real s_pk;     /* this wheel's slip target from the search [1] */
    abs_real elast;    /* d ln Fx / d ln slip measured now (1 linear, 0 at the peak) */
    int n_on;          /* ticks the window has been filling */
    int n_gap;         /* settling ticks left before samples enter the window again */
    int n_dith;        /* dither clock [ticks] */
    int fresh;         /* next sample restarts the filters */
    int valid;         /* enough slip excitation for a slope */
} AbsPeakWheel;

/* The threshold algorithm's run of a front wheel up its mu-slip curve (the build before a dump, the
 * first one before ABS): where the tyre force peaked. Its cycles cross the peak every time, so a
 * target far above it can drop at once instead of at the window's pace. */
typedef struct {
    abs_real t_f, s_f; /* brake torque [N m] and slip, low-passed like the wheel acceleration */
    abs_real f, f_max; /* tyre force now and the run's highest, 0 none yet [N] */
    abs_real s_max;    /* the slip of the highest force [1] */
    int fresh;         /* next sample restarts the filters */
} AbsPeakSweep;

#endif
