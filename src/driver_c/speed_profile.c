#include "speed_profile.h"

#include <math.h>

/* The circle through a point and its neighbours underestimates the curvature for
 * two points after a straight meets an arc: look that far either side. */
#define KAPPA_REACH 2

double sp_a_total(const SpeedLimits *l, double v) { return l->mu * (l->g + l->rho * l->ClA * v * v / (2.0 * l->mass)); }

double sp_drag(const SpeedLimits *l, double v) { return l->rho * l->CdA * v * v / (2.0 * l->mass); }

static double remaining(const SpeedLimits *l, double v, double k)
{
    double a = sp_a_total(l, v), ay = v * v * k, r = a * a - ay * ay;
    return r > 0.0 ? sqrt(r) : -sqrt(-r);
}

double sp_drive_max(const SpeedLimits *l, double v, double k)
{
    double grip = (1.0 - l->weight_front) * remaining(l, v, k);
    double f = 2.0 * l->T_drive_max / l->r_wheel;
    if (v > 0.0 && l->P_max / v < f) f = l->P_max / v;
    f /= l->mass;
    return grip < f ? grip : f;
}

double sp_brake_max(const SpeedLimits *l, double v, double k)
{
    double r = remaining(l, v, k), grip = r > 0.0 ? l->brake_factor * r : r;
    return grip < l->a_brake_max ? grip : l->a_brake_max;
}

double sp_v_lateral(const SpeedLimits *l, double k)
{
    double c = l->mu * l->rho * l->ClA / (2.0 * l->mass), v2;
    k = fabs(k);
    if (k <= c) return l->v_max;
    v2 = l->mu * l->g / (k - c);
    return sqrt(v2) < l->v_max ? sqrt(v2) : l->v_max;
}

/* Largest u1 = v1^2 reachable from u0 over ds when accelerating, with the limit
 * holding at both ends: u1 = u0 + 2 ds min(A(u0, k0), A(u1, k1)) - drag. The right
 * side changes slowly with u1 (ds is ~1 m), so bisection on u1 is safe. */
static double step_limit(const SpeedLimits *l, double u0, double k0, double k1, double ds, int braking)
{
    double v0 = sqrt(u0);
    double a0 = braking ? sp_brake_max(l, v0, k0) + sp_drag(l, v0) : sp_drive_max(l, v0, k0) - sp_drag(l, v0);
    double lo = 0.0, hi = u0 + 2.0 * ds * (a0 > 0.0 ? a0 : 0.0) + 1e-9;
    int it;
    for (it = 0; it < 60; it++) {
        double u = 0.5 * (lo + hi), v = sqrt(u);
        double a1 = braking ? sp_brake_max(l, v, k1) + sp_drag(l, v) : sp_drive_max(l, v, k1) - sp_drag(l, v);
        double a = a0 < a1 ? a0 : a1;
        if (u0 + 2.0 * ds * a - u >= 0.0)
            lo = u;
        else
            hi = u;
    }
    return lo;
}

static double seg_ds(const Track *t, int i)
{
    int j = (i + 1) % t->n;
    return hypot(t->x[j] - t->x[i], t->y[j] - t->y[i]);
}

void sp_compute(const SpeedLimits *l, const Track *t, double v_start, double *v, double *k_eff)
{
    int n = t->n, nseg = t->closed ? n : n - 1, i, start = 0, round;
    double *u = v; /* work in v^2 in place */
    for (i = 0; i < n; i++) {
        double k = 0.0;
        int j;
        for (j = i - KAPPA_REACH; j <= i + KAPPA_REACH; j++) {
            int q = t->closed ? ((j % n) + n) % n : (j < 0 ? 0 : j >= n ? n - 1 : j);
            if (fabs(t->kappa[q]) > k) k = fabs(t->kappa[q]);
        }
        k_eff[i] = k;
        u[i] = sp_v_lateral(l, k);
        u[i] *= u[i];
        if (u[i] < u[start]) start = i;
    }
    if (!t->closed) {
        start = 0;
        if (v_start * v_start < u[0]) u[0] = v_start * v_start;
    }
    /* In-place forward (drive) and backward (brake) sweeps only ever lower speeds, so
     * repeating them converges; closed tracks sweep from the slowest point around. */
    for (round = 0; round < 3; round++) {
        int m;
        for (m = 0; m < nseg; m++) {
            int a = t->closed ? (start + m) % n : m, b = (a + 1) % n;
            double lim = step_limit(l, u[a], k_eff[a], k_eff[b], seg_ds(t, a), 0);
            if (lim < u[b]) u[b] = lim;
        }
        for (m = 0; m < nseg; m++) {
            int b = t->closed ? ((start - m) % n + n) % n : n - 1 - m, a = (b - 1 + n) % n;
            double lim;
            if (!t->closed && b == 0) break;
            lim = step_limit(l, u[b], k_eff[b], k_eff[a], seg_ds(t, a), 1);
            if (lim < u[a]) u[a] = lim;
        }
    }
    for (i = 0; i < n; i++) v[i] = sqrt(u[i]);
}

/* Index of the point that starts the segment holding station s (wrapped, clamped). */
static int seg_index(const Track *t, double *s)
{
    int n = t->n, lo = 0, hi = n - 1;
    *s = track_wrap(t, *s);
    if (*s <= t->s[0]) *s = t->s[0];
    if (*s >= t->s[n - 1]) return n - 1;
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (t->s[mid] <= *s)
            lo = mid;
        else
            hi = mid;
    }
    return lo;
}

void sp_at(const Track *t, const double *v, double s, double *v_target, double *a_target)
{
    int n = t->n, lo, j;
    double ds, w, u0, u1;
    if (!t->closed && track_wrap(t, s) >= t->s[n - 1]) {
        *v_target = v[n - 1];
        *a_target = 0.0;
        return;
    }
    lo = seg_index(t, &s);
    j = (lo + 1) % n;
    ds = (lo == n - 1) ? t->length - t->s[lo] : t->s[j] - t->s[lo];
    w = (s - t->s[lo]) / ds;
    u0 = v[lo] * v[lo];
    u1 = v[j] * v[j];
    /* constant acceleration between points: v^2 is linear in s */
    *v_target = sqrt(u0 + w * (u1 - u0));
    *a_target = (u1 - u0) / (2.0 * ds);
}

double sp_apex(const Track *t, const double *v, double s)
{
    int n = t->n, j = seg_index(t, &s) + 1, k;
    if (j == n) j = t->closed ? 0 : n - 1; /* past the end of an open track: its last point */
    /* at most one lap of points: a closed profile always rises again somewhere */
    for (k = 0; k < n; k++) {
        int nx = (j + 1) % n;
        if ((!t->closed && nx == 0) || v[nx] > v[j]) break;
        j = nx;
    }
    return v[j];
}
