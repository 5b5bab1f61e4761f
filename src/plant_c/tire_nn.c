/* Neural-network tyre model: evaluation, scaled forces and the braking peak (see tire.h). */
#include <math.h>

#include "tire.h"

#define NN_SAT_WIDTH 0.05 /* saturation width beyond the training range, share of the range */
#define NN_PEAK_GRID 48   /* cold start of the peak search */
#define NN_MIN_LK 0.5     /* the table covers u in [-1 / NN_MIN_LK, 0]: kappa = -1 at lk >= 0.5 */

/* tanh from one exp: the hidden layers' cost; |x| > 20 is +-1 to double precision */
static double nn_tanh(double x)
{
    double e;
    if (x > 20.0) return 1.0;
    if (x < -20.0) return -1.0;
    e = exp(2.0 * x);
    return (e - 1.0) / (e + 1.0);
}

/* identity on [lo, hi]; beyond, a C2 tanh approach to the edge plus NN_SAT_WIDTH of the range */
static double saturate(double x, double lo, double hi)
{
    const double w = NN_SAT_WIDTH * (hi - lo);
    if (x > hi) return hi + w * tanh((x - hi) / w);
    if (x < lo) return lo + w * tanh((x - lo) / w);
    return x;
}

/* the network on inputs already saturated */
static void nn_eval_sat(const TireNN *nn, const double xs[3], double *fxn, double *fyn)
{
    double h[TIRE_NN_MAXW], g[TIRE_NN_MAXW];
    int l, i, j;
    for (i = 0; i < 3; i++) h[i] = (xs[i] - nn->x_off[i]) / nn->x_scale[i];
    for (l = 0; l < nn->n_layers; l++) {
        const int n_in = nn->width[l], n_out = nn->width[l + 1];
        const double *W = nn->W[l];
        for (j = 0; j < n_out; j++) {
            double a = nn->b[l][j];
            for (i = 0; i < n_in; i++) a += W[j * n_in + i] * h[i];
            g[j] = l < nn->n_layers - 1 ? nn_tanh(a) : a;
        }
        for (j = 0; j < n_out; j++) h[j] = g[j];
    }
    *fxn = h[0] * nn->y_scale[0] + nn->y_off[0];
    *fyn = h[1] * nn->y_scale[1] + nn->y_off[1];
}

void tire_nn_eval(const TireNN *nn, double kappa, double tan_alpha, double Fz, double *fxn, double *fyn)
{
    const double x[3] = { kappa, tan_alpha, (Fz - nn->fnomin) / nn->fnomin };
    double xs[3];
    int i;
    for (i = 0; i < 3; i++) xs[i] = saturate(x[i], nn->x_lo[i], nn->x_hi[i]);
    nn_eval_sat(nn, xs, fxn, fyn);
}

/* lam = lmu mus scales the friction, lk = lam / k_scale the slip axis (tire.h) */
void tire_nn_forces(const TireModel *t, double kappa, double tan_alpha, double Fz, double mus, double k_scale,
                    double *Fx, double *Fy)
{
    const double lam = t->lmu * mus;
    double fxn, fyn, lk;
    *Fx = *Fy = 0.0;
    if (!(Fz > 0.0) || !(lam > 0.0) || !(k_scale > 0.0)) return;
    lk = lam / k_scale;
    tire_nn_eval(&t->nn, kappa / lk, tan_alpha / lk, Fz, &fxn, &fyn);
    *Fx = lam * fxn * Fz;
    *Fy = lam * fyn * Fz;
}

/* braking friction -Fx/Fz of the unscaled network at slip u and saturated load input dfz_s */
static double nn_mu(const TireNN *nn, double u, double dfz_s)
{
    double fxn, fyn;
    const double xs[3] = { saturate(u, nn->x_lo[0], nn->x_hi[0]), saturate(0.0, nn->x_lo[1], nn->x_hi[1]), dfz_s };
    nn_eval_sat(nn, xs, &fxn, &fyn);
    return -fxn;
}

static double dfz_sat(const TireNN *nn, double Fz)
{
    return saturate(Fz > 0.0 ? (Fz - nn->fnomin) / nn->fnomin : -1.0, nn->x_lo[2], nn->x_hi[2]);
}

/* Peak of the unscaled curve over u in [u_lo, 0]: successive parabolic steps around a start point
 * (u0 < 0: a warm start), a cold start scanning a grid first. Returns mu, *u_peak the slip. */
static double nn_search_peak(const TireNN *nn, double dfz_s, double u_lo, double u0, double *u_peak)
{
    double u, d, fu;
    int i, it;
    d = 0.01 * (nn->x_hi[0] - nn->x_lo[0]);
    if (u0 < 0.0 && u0 >= u_lo) {
        u = u0;
    } else {
        double best = -HUGE_VAL;
        u = 0.0;
        for (i = 0; i <= NN_PEAK_GRID; i++) {
            const double ui = u_lo * (double)i / NN_PEAK_GRID;
            const double f = nn_mu(nn, ui, dfz_s);
            if (f > best) {
                best = f;
                u = ui;
            }
        }
        d = -u_lo / NN_PEAK_GRID;
    }
    fu = nn_mu(nn, u, dfz_s);
    for (it = 0; it < 60 && d > 1e-5; it++) { /* slip error ~d^2 after the last parabola */
        const double a = u - d > u_lo ? u - d : u_lo, b = u + d < 0.0 ? u + d : 0.0;
        const double fa = nn_mu(nn, a, dfz_s), fb = nn_mu(nn, b, dfz_s);
        if (fa > fu || fb > fu) { /* climb towards the better side, same step */
            if (fa > fb) {
                u = a;
                fu = fa;
            } else {
                u = b;
                fu = fb;
            }
            if (u == u_lo || u == 0.0) d *= 0.5;
            continue;
        }
        { /* fu is the largest of three: the parabola's vertex lies within [a, b] */
            const double num = (u - a) * (u - a) * (fu - fb) - (u - b) * (u - b) * (fu - fa);
            const double den = (u - a) * (fu - fb) - (u - b) * (fu - fa);
            const double v = den != 0.0 ? u - 0.5 * num / den : u;
            if (v > a && v < b && v != u) {
                const double fv = nn_mu(nn, v, dfz_s);
                if (fv > fu) {
                    u = v;
                    fu = fv;
                }
            }
        }
        d *= 0.25;
    }
    *u_peak = u;
    return fu > 0.0 ? fu : 0.0;
}

void tire_nn_tabulate_peak(TireNN *nn)
{
    /* over the saturated load input, which spans the training range plus (almost) 5 % each side */
    const double w = 0.999 * NN_SAT_WIDTH * (nn->x_hi[2] - nn->x_lo[2]);
    const double lo = nn->x_lo[2] - w, hi = nn->x_hi[2] + w;
    double u;
    int i;
    nn->peak_dfz0 = lo;
    nn->peak_ddfz = (hi - lo) / (TIRE_NN_PEAK_N - 1);
    for (i = 0; i < TIRE_NN_PEAK_N; i++) {
        nn->peak_mu[i] = nn_search_peak(nn, lo + i * nn->peak_ddfz, -1.0 / NN_MIN_LK, 0.0, &u); /* cold: global */
        nn->peak_u[i] = u;
    }
}

/* Braking peak of the scaled curve: the tabulated base peak mapped by lam and lk (tire.h), or a
 * search when the mapped slip would lie beyond locked (lk above NN_MIN_LK's reach). */
void tire_nn_peak(const TireModel *t, double Fz, double mus, double k_scale, double slip_hint, double *mu_peak,
                  double *slip_peak)
{
    const TireNN *nn = &t->nn;
    const double lam = t->lmu * mus;
    double lk, x, mu, u;
    int i;
    *mu_peak = *slip_peak = 0.0;
    if (!(lam > 0.0) || !(k_scale > 0.0)) return;
    lk = lam / k_scale;
    x = (dfz_sat(nn, Fz) - nn->peak_dfz0) / nn->peak_ddfz;
    if (x <= 0.0) {
        i = 0;
        x = 0.0;
    } else if (x >= TIRE_NN_PEAK_N - 1) {
        i = TIRE_NN_PEAK_N - 2;
        x = 1.0;
    } else {
        i = (int)x;
        x -= i;
    }
    mu = nn->peak_mu[i] + x * (nn->peak_mu[i + 1] - nn->peak_mu[i]);
    u = nn->peak_u[i] + x * (nn->peak_u[i + 1] - nn->peak_u[i]);
    if (-u * lk > 1.0) /* the base peak lies beyond kappa = -1 at this scale: search the scaled range */
        mu = nn_search_peak(nn, dfz_sat(nn, Fz), -1.0 / lk, slip_hint > 0.0 ? -slip_hint / lk : 0.0, &u);
    *mu_peak = lam * mu;
    *slip_peak = -u * lk;
}
