/* Takagi-Sugeno-Kang fuzzy inference over the normalised slip error E and
 * its rate dE: triangular memberships forming a strong partition (peaks at
 * the parameter points, shoulders at the outer terms), product t-norm,
 * first-order consequents y_ij = r_ij + p_ij E + q_ij dE, weighted average.
 */
#include "abs_core.h"

void abs_memberships(const abs_real c[ABS_NT], abs_real x, abs_real mu[ABS_NT])
{
    int k;
    for (k = 0; k < ABS_NT; k++) mu[k] = ABS_R(0.0);
    if (!(x > c[0])) { /* also catches NaN: falls on the left shoulder */
        mu[0] = ABS_R(1.0);
        return;
    }
    if (x >= c[ABS_NT - 1]) {
        mu[ABS_NT - 1] = ABS_R(1.0);
        return;
    }
    for (k = 0; k < ABS_NT - 1; k++) {
        if (x < c[k + 1]) {
            const abs_real t = (x - c[k]) / (c[k + 1] - c[k]);
            mu[k] = ABS_R(1.0) - t;
            mu[k + 1] = t;
            return;
        }
    }
}

abs_real abs_tsk(const AbsParams *p, abs_real E, abs_real dE)
{
    abs_real me[ABS_NT], md[ABS_NT], num = ABS_R(0.0), den = ABS_R(0.0);
    int i, j;
    abs_memberships(p->fz_e_c, E, me);
    abs_memberships(p->fz_de_c, dE, md);
    for (i = 0; i < ABS_NT; i++) {
        if (me[i] == ABS_R(0.0)) continue;
        for (j = 0; j < ABS_NT; j++) {
            const abs_real w = me[i] * md[j];
            if (w == ABS_R(0.0)) continue;
            num += w * (p->tsk_r[i][j] + p->tsk_p[i][j] * E + p->tsk_q[i][j] * dE);
            den += w;
        }
    }
    return den > ABS_R(0.0) ? num / den : ABS_R(0.0);
}
