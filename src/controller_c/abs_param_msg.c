/* Parameter error messages for the PC side (the FMU, tests, tools): the core reports a code and the
 * rows involved (abs_params_validate), this file words them. Not part of the ECU build: an ECU
 * reports the code and the row index. */
#include <stdio.h>

#include "abs_core.h"

static double val(const AbsParams *p, int k) { return (double)abs_param_value(p, k); }

static const char *name(int k) { return abs_param_row(k)->name; }

int abs_check_params(const AbsParams *p, char *msg, size_t n)
{
    AbsParamError e;
    const AbsParamRow *r;
    if (abs_params_validate(p, &e) == ABS_PERR_NONE) {
        if (msg && n) msg[0] = '\0';
        return 0;
    }
    r = abs_param_row(e.row);
    switch (e.code) {
    case ABS_PERR_RANGE:
        snprintf(msg, n, "%s = %g is out of range: allowed %s[%g, %g]", r->name, val(p, e.row),
                 r->kind == ABS_PARAM_REAL ? "" : "integers in ", (double)r->min, (double)r->max);
        break;
    case ABS_PERR_MF_ORDER:
        snprintf(msg, n, "%s = %g must be greater than %s = %g (membership peaks must increase NB < NS < ZE < PS < PB)",
                 r->name, val(p, e.row), name(e.other), val(p, e.other));
        break;
    case ABS_PERR_ACT_P_ORDER:
        snprintf(msg, n, "%s = %g Pa must not exceed %s = %g Pa (release below entry pressure)", r->name, val(p, e.row),
                 name(e.other), val(p, e.other));
        break;
    case ABS_PERR_THR_ACC_ORDER:
    case ABS_PERR_BIAS_FLOOR:
        snprintf(msg, n, "%s = %g %s must not exceed %s = %g %s", r->name, val(p, e.row), r->unit, name(e.other),
                 val(p, e.other), abs_param_row(e.other)->unit);
        break;
    case ABS_PERR_THR_DUMP_SLIP:
        snprintf(msg, n, "%s = %g makes the dump slip %s (1 + thr_slip_rel) + %s = %g non-positive", r->name,
                 val(p, e.row), name(e.other), r->name, (double)abs_thr_dump_slip(p, p->slip_target));
        break;
    default: snprintf(msg, n, "%s: parameter error %d", r->name, (int)e.code); break;
    }
    return 1;
}
