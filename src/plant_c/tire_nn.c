/* Neural-network tyre model: evaluation, scaled forces and the braking peak (see tire.h). */
#include <math.h>

#include "tire.h"

#define NN_SAT_WIDTH 0.05 /* saturation width beyond the training range, share of the range */
#define NN_PEAK_GRID 48   /* cold start of the peak search */

/* identity on [lo, hi]; beyond, a C2 tanh approach to the edge plus NN_SAT_WIDTH of the range */
static double saturate(double x, double lo, double hi)
{
    const double w = NN_SAT_WIDTH * (hi - lo);
    if (x > hi) return hi + w * tanh((x - hi) / w);
    if (x < lo) return lo + w * tanh((x - lo) / w);
    return x;
}

void tire_nn_eval(const TireNN *nn, double kappa, double tan_alpha, double Fz, double *fxn, double *fyn)
{
    double h[TIRE_NN_MAXW], g[TIRE_NN_MAXW];
    const double x[3] = {kappa, tan_alpha, (Fz - nn->fnomin) / nn->fnomin};
    int l, i, j;
    for (i = 0; i < 3; i++) h[i] = (saturate(x[i], nn->x_lo[i], nn->x_hi[i]) - nn->x_off[i]) / nn->x_scale[i];
    for (l = 0; l < nn->n_layers; l++) {
        const int n_in = nn->width[l], n_out = nn->width[l + 1];
        const double *W = nn->W[l];
        for (j = 0; j < n_out; j++) {
            double a = nn->b[l][j];
            for (i = 0; i < n_in; i++) a += W[j * n_in + i] * h[i];
            g[j] = l < nn->n_layers - 1 ? tanh(a) : a;
        }
        for (j = 0; j < n_out; j++) h[j] = g[j];
    }
    *fxn = h[0] * nn->y_scale[0] + nn->y_off[0];
    *fyn = h[1] * nn->y_scale[1] + nn->y_off[1];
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

/* braking friction -Fx/Fz of the unscaled network at slip u */
static double nn_mu(const TireNN *nn, double u, double Fz)
{
    double fxn, fyn;
    tire_nn_eval(nn, u, 0.0, Fz, &fxn, &fyn);
    return -fxn;
}

/* Successive parabolic steps around a start point: from a warm start (the previous peak, the load
 * having moved by little) a handful of evaluations; a cold start scans a grid first. */
void tire_nn_peak(const TireModel *t, double Fz, double mus, double k_scale, double slip_hint, double *mu_peak,
                  double *slip_peak)
{
    const TireNN *nn = &t->nn;
    const double lam = t->lmu * mus;
    const double fz = Fz > 0.0 ? Fz : 0.0;
    double lk, u_lo, u, d, fu;
    int i, it;
    *mu_peak = *slip_peak = 0.0;
    if (!(lam > 0.0) || !(k_scale > 0.0)) return;
    lk = lam / k_scale;
    u_lo = -1.0 / lk; /* kappa = -1 */
    d = 0.01 * (nn->x_hi[0] - nn->x_lo[0]);
    if (slip_hint > 0.0 && slip_hint <= 1.0) {
        u = -slip_hint / lk;
    } else {
        double best = -HUGE_VAL;
        u = 0.0;
        for (i = 0; i <= NN_PEAK_GRID; i++) {
            const double ui = u_lo * (double)i / NN_PEAK_GRID;
            const double f = nn_mu(nn, ui, fz);
            if (f > best) { best = f; u = ui; }
        }
        d = -u_lo / NN_PEAK_GRID;
    }
    fu = nn_mu(nn, u, fz);
    for (it = 0; it < 60 && d > 1e-5; it++) { /* slip error ~d^2 after the last parabola */
        const double a = u - d > u_lo ? u - d : u_lo, b = u + d < 0.0 ? u + d : 0.0;
        const double fa = nn_mu(nn, a, fz), fb = nn_mu(nn, b, fz);
        if (fa > fu || fb > fu) { /* climb towards the better side, same step */
            if (fa > fb) { u = a; fu = fa; } else { u = b; fu = fb; }
            if (u == u_lo || u == 0.0) d *= 0.5;
            continue;
        }
        {   /* fu is the largest of three: the parabola's vertex lies within [a, b] */
            const double num = (u - a) * (u - a) * (fu - fb) - (u - b) * (u - b) * (fu - fa);
            const double den = (u - a) * (fu - fb) - (u - b) * (fu - fa);
            const double v = den != 0.0 ? u - 0.5 * num / den : u;
            if (v > a && v < b && v != u) {
                const double fv = nn_mu(nn, v, fz);
                if (fv > fu) { u = v; fu = fv; }
            }
        }
        d *= 0.25;
    }
    *mu_peak = lam * (fu > 0.0 ? fu : 0.0);
    *slip_peak = -u * lk;
    if (*slip_peak > 1.0) *slip_peak = 1.0;
}
