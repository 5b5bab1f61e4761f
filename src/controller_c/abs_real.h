/* The controller core's arithmetic type. Double for the FMU (default);
 * define ABS_REAL_FLOAT for an ECU whose FPU is single precision only, so
 * that no double arithmetic (and no soft-float helper) is compiled in.
 * ABS_R() types a literal, the abs_* math names pick the matching libm call. */
#ifndef ABS_REAL_H
#define ABS_REAL_H

#include <math.h>

#ifdef ABS_REAL_FLOAT
typedef float abs_real;
#define ABS_R(x) (x##f)
#define abs_fabs fabsf
#define abs_exp expf
#define abs_log logf
#define abs_sqrt sqrtf
#define abs_floor floorf
#else
typedef double abs_real;
#define ABS_R(x) (x)
#define abs_fabs fabs
#define abs_exp exp
#define abs_log log
#define abs_sqrt sqrt
#define abs_floor floor
#endif

/* isfinite for either type: mingw-w64's macro dispatches by sizeof through calls that -Wfloat-conversion
 * flags even where they are dead; GCC's builtin is type-generic. */
#ifdef __GNUC__
#define abs_isfinite(x) __builtin_isfinite(x)
#else
#define abs_isfinite(x) isfinite(x)
#endif

#endif
