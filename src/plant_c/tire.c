/* Tyre force models: MF 6.1 subset and Burckhardt (see tire.h for conventions). */
#include "tire.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* Epsilon of B = K / (C D + eps) (4.E16, 4.E26), relative to Fz so that the normalised
 * characteristic Fx0/Fz depends on dfz only (tire_peak_long relies on that). */
#define TIRE_EPS_B 1e-9

/* ------------------------------------------------------------------ Burckhardt table */

typedef struct {
    const char *name;
    double c1, c2, c3;
} BurckhardtRow;

/* Kiencke & Nielsen, Automotive Control Systems (see data/PROVENANCE-tires.md), from
 * resources/burckhardt_surfaces.csv through the generated burckhardt_table.h. */
#define BURCKHARDT_ROW(id, NAME, label, c1, c2, c3) { label, c1, c2, c3 },
static const BurckhardtRow burckhardt_table[SURF_COUNT] = { BURCKHARDT_SURFACES(BURCKHARDT_ROW) };
#undef BURCKHARDT_ROW

int tire_burckhardt_coeffs(int surface, double *c1, double *c2, double *c3)
{
    if (surface < 1 || surface > SURF_COUNT) return -1;
    *c1 = burckhardt_table[surface - 1].c1;
    *c2 = burckhardt_table[surface - 1].c2;
    *c3 = burckhardt_table[surface - 1].c3;
    return 0;
}

const char *tire_surface_name(int surface)
{
    if (surface < 1 || surface > SURF_COUNT) return NULL;
    return burckhardt_table[surface - 1].name;
}

int tire_set_burckhardt(TireModel *t, int surface)
{
    double c1, c2, c3;
    if (tire_burckhardt_coeffs(surface, &c1, &c2, &c3) != 0) return -1;
    t->model = TIRE_BURCKHARDT;
    t->c1 = c1;
    t->c2 = c2;
    t->c3 = c3;
    t->surface = surface;
    return 0;
}

/* mu(s)/s = c1 (1 - exp(-c2 s))/s - c3, finite at s = 0 (limit c1 c2 - c3). */
static double burckhardt_mu_over_s(double c1, double c2, double c3, double s)
{
    const double x = c2 * s;
    double g; /* (1 - exp(-x)) / x */
    if (x < 1e-6)
        g = 1.0 - x * (0.5 - x / 6.0);
    else
        g = -expm1(-x) / x;
    return c1 * c2 * g - c3;
}

/* sa = sin(alpha) */
static void burckhardt_forces(const TireModel *t, double kappa, double sa, double Fz, double mus, double *Fx,
                              double *Fy)
{
    const double s = sqrt(kappa * kappa + sa * sa);
    double f = mus * burckhardt_mu_over_s(t->c1, t->c2, t->c3, s);
    /* mu < 0 would push along the slip; only far beyond the fitted range (s > 1) */
    if (f < 0.0) f = 0.0;
    *Fx = f * kappa * Fz;
    *Fy = -f * sa * Fz;
}

/* Load factor of a fitted curve, on the plant's saturated load increment, floored at 0. */
static double dfz_used(double dfz);
static double burckhardt_load_factor(const TireModel *t, double Fz)
{
    const double f = 1.0 + t->c4 * dfz_used((Fz - t->fnomin) / t->fnomin);
    return f > 0.0 ? f : 0.0;
}

/* mu at slip s of a fitted curve, s saturating beyond s_max (C2 tanh, 5 % of s_max) */
static double burckhardt_mu_sat(const TireModel *t, double s)
{
    const double w = 0.05 * t->s_max;
    if (s > t->s_max) s = t->s_max + w * tanh((s - t->s_max) / w);
    return t->c1 * (1.0 - exp(-t->c2 * s)) - t->c3 * s;
}

/* A fitted curve (tire.h): lam F(kappa / lk); the slip magnitude s scales as kappa does. */
static void burckhardt_fitted_forces(const TireModel *t, double kappa, double sa, double Fz, double mus, double ks,
                                     double *Fx, double *Fy)
{
    const double lam = t->lmu * mus;
    double lk, s, f;
    *Fx = *Fy = 0.0;
    if (!(lam > 0.0) || !(ks > 0.0)) return;
    lk = lam / ks;
    s = sqrt(kappa * kappa + sa * sa) / lk;
    /* beyond the measured slip: mu(s_sat) / s */
    f = s <= t->s_max ? burckhardt_mu_over_s(t->c1, t->c2, t->c3, s) : burckhardt_mu_sat(t, s) / s;
    f *= burckhardt_load_factor(t, Fz);
    if (f < 0.0) f = 0.0;
    *Fx = lam * f * kappa / lk * Fz;
    *Fy = -lam * f * sa / lk * Fz;
}

static void burckhardt_peak(const TireModel *t, double mus, double *mu_peak, double *slip_peak)
{
    const double c1 = t->c1, c2 = t->c2, c3 = t->c3;
    double s = 1.0; /* monotone curve (ice, c3 = 0): supremum on (0, 1] at s = 1 */
    double mu;
    if (c3 > 0.0 && c2 > 0.0 && c1 * c2 > c3) {
        s = log(c1 * c2 / c3) / c2;
        if (s > 1.0) s = 1.0;
    } else if (c3 > 0.0) {
        s = 0.0; /* mu'(0) <= 0: never rises */
    }
    mu = c1 * (1.0 - exp(-c2 * s)) - c3 * s;
    *mu_peak = mus * (mu > 0.0 ? mu : 0.0);
    *slip_peak = s;
}

/* ------------------------------------------------------------------ Magic Formula */

void tire_mf_defaults(MfCoeffs *mf)
{
    memset(mf, 0, sizeof *mf);
    mf->FITTYP = 61.0;
    mf->TYRESIDE = TIRE_SIDE_LEFT;
    mf->LFZO = mf->LCX = mf->LMUX = mf->LEX = mf->LKX = mf->LHX = mf->LVX = 1.0;
    mf->LCY = mf->LMUY = mf->LEY = mf->LKY = mf->LHY = mf->LVY = 1.0;
    mf->LXAL = mf->LYKA = mf->LVYKA = 1.0;
}

void tire_mf_scale_friction(MfCoeffs *mf, double lmux, double lmuy)
{
    mf->LMUX = lmux;
    mf->LMUY = lmuy;
}

void tire_mf_remove_offsets(MfCoeffs *mf) { mf->LHX = mf->LVX = mf->LHY = mf->LVY = 0.0; }

void tire_set_mf(TireModel *t, const MfCoeffs *mf)
{
    t->model = TIRE_MF;
    t->mf = *mf;
}

/* Load increment used in the coefficient polynomials: identity up to the knee, then a C2
 * tanh saturation towards the cap (value, slope and curvature continuous at the knee). */
static double dfz_used(double dfz)
{
    const double w = TIRE_DFZ_CAP - TIRE_DFZ_KNEE;
    if (dfz <= TIRE_DFZ_KNEE) return dfz;
    return TIRE_DFZ_KNEE + w * tanh((dfz - TIRE_DFZ_KNEE) / w);
}

/* min(e, 1) for the curvature factors E <= 1 (as fmin: a NaN gives 1), inlined */
static double cap1(double e) { return e < 1.0 ? e : 1.0; }

/* Normalised pure longitudinal characteristic at one load: Fx0/Fz = f(kappa). */
typedef struct {
    double C, mu, B, SH, SVn, E_drive, E_brake;
} LongShape;

/* ks: the road's slip stiffness factor mus^q (tire_mu_stiffness_factor); 1 multiplies exactly. */
static void long_shape(const MfCoeffs *m, double dfz, double lmux, double ks, LongShape *L)
{
    const double e0 = (m->PEX1 + m->PEX2 * dfz + m->PEX3 * dfz * dfz) * m->LEX;
    const double Kn = (m->PKX1 + m->PKX2 * dfz) * exp(m->PKX3 * dfz) * m->LKX * ks; /* Kxk/Fz 4.E15 */
    L->C = m->PCX1 * m->LCX;                                                        /* 4.E11 */
    L->mu = (m->PDX1 + m->PDX2 * dfz) * lmux;                                       /* 4.E13 */
    L->B = Kn / (L->C * L->mu + TIRE_EPS_B);                                        /* 4.E16 */
    L->SH = (m->PHX1 + m->PHX2 * dfz) * m->LHX;                                     /* 4.E17 */
    L->SVn = (m->PVX1 + m->PVX2 * dfz) * m->LVX * lmux;                             /* 4.E18, A_mu=1 */
    L->E_drive = cap1(e0 * (1.0 - m->PEX4));                                        /* 4.E14 */
    L->E_brake = cap1(e0 * (1.0 + m->PEX4));
}

/* atan for the MF hot path (four calls per tyre evaluation, the plant's largest single
 * cost): Cephes' atan (S. L. Moshier, public domain), range reduction to |x| <= 0.66 and a
 * (4, 5) rational approximation: within 1 ulp of glibc's atan (tests/c_units/test_tire.py allows
 * 2), about 7 % of the plant's step time cheaper, and the same on every platform's libm. */
static const double ATAN_P[5] = { -8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
                                  -1.228866684490136173410e2, -6.485021904942025371773e1 };
static const double ATAN_Q[5] = { 2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
                                  4.853903996359136964868e2, 1.945506571482613964425e2 };
#define ATAN_MOREBITS 6.123233995736765886130e-17 /* pi/2 - (double)(pi/2) */

double tire_atan(double x)
{
    double y, z, ax = fabs(x), extra;
    if (!(ax <= 1e300)) return atan(x); /* inf, nan, and where -1/x would underflow */
    if (ax > 2.41421356237309504880) {  /* tan(3 pi / 8) */
        y = M_PI / 2.0;
        extra = ATAN_MOREBITS;
        ax = -1.0 / ax;
    } else if (ax <= 0.66) {
        y = 0.0;
        extra = 0.0;
    } else {
        y = M_PI / 4.0;
        extra = 0.5 * ATAN_MOREBITS;
        ax = (ax - 1.0) / (ax + 1.0);
    }
    z = ax * ax;
    z = z * ((((ATAN_P[0] * z + ATAN_P[1]) * z + ATAN_P[2]) * z + ATAN_P[3]) * z + ATAN_P[4]) /
        (((((z + ATAN_Q[0]) * z + ATAN_Q[1]) * z + ATAN_Q[2]) * z + ATAN_Q[3]) * z + ATAN_Q[4]);
    z = ax * z + ax + extra;
    y += z;
    return copysign(y, x); /* y >= 0; keeps atan(-0) = -0 */
}

/* sin(C atan(w)) and cos(C atan(w)) by exact trigonometric identities for the
 * shape factors fits usually pin (C = 1, 1.5, 2: PCX1, PCY1 = 1.5, RCX1 = RCY1 = 1,
 * PKY4 = 2 in the shipped files), which replaces an atan and a sin/cos by square roots.
 * theta = atan(w) lies in (-pi/2, pi/2), so cos(theta/2) = sqrt((1 + cos theta)/2) > 0
 * and sin(theta/2) = sin(theta) / (2 cos(theta/2)) keeps full relative accuracy at small
 * theta. |w| beyond 1e150 (w^2 would overflow) takes the library functions. */
static double sin_c_atan(double C, double w)
{
    if (fabs(w) < 1e150) {
        if (C == 1.5) { /* sin(theta + theta/2) = s ch + c s / (2 ch) = s (1/2 + c) / ch */
            const double c = 1.0 / sqrt(1.0 + w * w);
            return w * c * (0.5 + c) / sqrt(0.5 * (1.0 + c));
        }
        if (C == 1.0) return w / sqrt(1.0 + w * w);
        if (C == 2.0) return 2.0 * w / (1.0 + w * w);
    }
    return sin(C * atan(w));
}

static double cos_c_atan(double C, double w)
{
    if (fabs(w) < 1e150) {
        if (C == 1.0) return 1.0 / sqrt(1.0 + w * w);
        if (C == 2.0) return (1.0 - w * w) / (1.0 + w * w);
        if (C == 1.5) { /* cos(theta + theta/2) = c ch - s^2 / (2 ch) = (2 c - 1)(1 + c) / (2 ch) */
            const double c = 1.0 / sqrt(1.0 + w * w), ch = sqrt(0.5 * (1.0 + c));
            return (c - 0.5) * (1.0 + c) / ch;
        }
    }
    return cos(C * atan(w));
}

/* cos(atan(x)) = 1 / sqrt(1 + x^2) */
static double cos_atan(double x) { return fabs(x) < 1e150 ? 1.0 / sqrt(1.0 + x * x) : cos(atan(x)); }

/* The sign switch of E at kx = 0 leaves Fx0 twice continuously differentiable there, since
 * Bx - atan(Bx) = O(x^3). */
static double long_fx0n(const LongShape *L, double kappa)
{
    const double kx = kappa + L->SH; /* 4.E10 */
    const double E = kx < 0.0 ? L->E_brake : L->E_drive;
    const double u = L->B * kx;
    return L->mu * sin_c_atan(L->C, u - E * (u - tire_atan(u))) + L->SVn; /* 4.E9 */
}

/* Combined-slip weighting of Gxa/Gyk: cos(C atan(B x - E (B x - atan(B x)))); exactly 1 at
 * x = 0 (the denominators at the usual zero offsets RHX1 = SHyk = 0). */
static double mf_weight(double B, double C, double E, double x)
{
    const double u = B * x;
    if (x == 0.0) return 1.0;
    return cos_c_atan(C, u - E * (u - tire_atan(u)));
}

/* ta = tan(alpha): the plant's lateral slip state is tan(alpha) itself, so it is passed
 * as such (alpha* of 4.E3) instead of through atan and back through tan. */
static void mf_forces(const MfCoeffs *m, double kappa, double ta, double Fz, double mus, double ks, double *Fx,
                      double *Fy)
{
    const double Fz0 = m->FNOMIN * m->LFZO;                  /* 4.E1 */
    const double dfz = dfz_used((Fz - Fz0) / Fz0);           /* 4.E2a */
    const double lmux = m->LMUX * mus, lmuy = m->LMUY * mus; /* 4.E7 */
    LongShape L;
    double Fx0, Cy, muy, Dy, Kya, SHy, SVy, ay, Ey, By, u, Fy0;
    double Bxa, Exa, Gxa, Byk, Eyk, SHyk, Gyk, SVyk = 0.0;

    long_shape(m, dfz, lmux, ks, &L);
    Fx0 = Fz * long_fx0n(&L, kappa);

    Cy = m->PCY1 * m->LCY;                                                                     /* 4.E21 */
    muy = (m->PDY1 + m->PDY2 * dfz) * lmuy;                                                    /* 4.E23 */
    Dy = muy * Fz;                                                                             /* 4.E22 */
    Kya = m->PKY1 * Fz0 * sin_c_atan(m->PKY4, (1.0 + dfz) / m->PKY2) * m->LKY * ks;            /* 4.E25 */
    SHy = (m->PHY1 + m->PHY2 * dfz) * m->LHY;                                                  /* 4.E27 */
    SVy = Fz * (m->PVY1 + m->PVY2 * dfz) * m->LVY * lmuy;                                      /* 4.E29 */
    ay = ta + SHy;                                                                             /* 4.E20 */
    Ey = cap1((m->PEY1 + m->PEY2 * dfz) * (1.0 - m->PEY3 * (ay < 0.0 ? -1.0 : 1.0)) * m->LEY); /* 4.E24 */
    By = Kya / (Cy * Dy + TIRE_EPS_B * Fz);                                                    /* 4.E26 */
    u = By * ay;
    Fy0 = Dy * sin_c_atan(Cy, u - Ey * (u - tire_atan(u))) + SVy; /* 4.E19 */

    Bxa = m->RBX1 * cos_atan(m->RBX2 * kappa) * m->LXAL; /* 4.E54 */
    Exa = cap1(m->REX1 + m->REX2 * dfz);                 /* 4.E56 */
    Gxa = mf_weight(Bxa, m->RCX1, Exa, ta + m->RHX1) /   /* 4.E51-53 */
          mf_weight(Bxa, m->RCX1, Exa, m->RHX1);
    *Fx = Gxa * Fx0; /* 4.E50 */

    Byk = m->RBY1 * cos_atan(m->RBY2 * (ta - m->RBY3)) * m->LYKA; /* 4.E62 */
    Eyk = cap1(m->REY1 + m->REY2 * dfz);                          /* 4.E64 */
    SHyk = m->RHY1 + m->RHY2 * dfz;                               /* 4.E65 */
    Gyk = mf_weight(Byk, m->RCY1, Eyk, kappa + SHyk) /            /* 4.E59-61 */
          mf_weight(Byk, m->RCY1, Eyk, SHyk);
    if (m->RVY1 != 0.0 || m->RVY2 != 0.0) {                                                /* else DVyk = 0 */
        const double DVyk = muy * Fz * (m->RVY1 + m->RVY2 * dfz) * cos_atan(m->RVY4 * ta); /* 4.E67 */
        SVyk = DVyk * sin(m->RVY5 * atan(m->RVY6 * kappa)) * m->LVYKA;                     /* 4.E66 */
    }
    *Fy = Gyk * Fy0 + SVyk; /* 4.E58 */
}

/* psi(u) = (1 - E) u + E atan(u), the argument of atan in the MF; increasing for E <= 1. */
static double mf_psi(double E, double u) { return (1.0 - E) * u + E * tire_atan(u); }

/* slip_hint in (0, 1]: the peak slip of a nearby load (the previous output), a warm start
 * that typically saves half of the Newton iterations; otherwise a cold start. */
static void mf_peak(const MfCoeffs *m, double Fz, double mus, double ks, double slip_hint, double *mu_peak,
                    double *slip_peak)
{
    const double Fz0 = m->FNOMIN * m->LFZO;
    const double dfz = dfz_used(Fz > 0.0 ? (Fz - Fz0) / Fz0 : -1.0);
    LongShape L;
    double k_best = 0.0, f_best, f;

    long_shape(m, dfz, m->LMUX * (mus > 0.0 ? mus : 0.0), ks, &L);

    /* For C > 1 the braking peak of |sin(C atan(psi))| is at psi = -tan(pi / (2 C)), reached
     * at most once since psi is monotone. Solve psi(u) = -t for u = B kx in [u_lo, 0]. There
     * sin(C atan(psi)) = -1 exactly, so -Fx0/Fz = mu - SVn, the largest value -Fx0/Fz takes
     * anywhere: the ends kappa = 0 and -1 need no comparison. */
    if (L.C > 1.0 && L.B > 0.0 && L.mu > 0.0) {
        const double E = L.E_brake, t = tan(M_PI / (2.0 * L.C));
        const double u_lo = L.B * (-1.0 + L.SH);
        if (u_lo < 0.0 && mf_psi(E, u_lo) < -t) {
            double lo = u_lo, hi = 0.0, u = -t > u_lo ? -t : 0.5 * u_lo; /* exact for E = 0 */
            int i;
            if (slip_hint > 0.0 && slip_hint <= 1.0) {
                const double uh = L.B * (L.SH - slip_hint);
                if (uh > lo && uh < hi) u = uh;
            }
            for (i = 0; i < 40; i++) {
                const double r = mf_psi(E, u) + t;
                const double d = (1.0 - E) + E / (1.0 + u * u);
                double un, tol = 1e-7;
                if (r == 0.0) break; /* exact root: a Newton step of 0 would sit on the bracket end */
                if (r > 0.0)
                    hi = u;
                else
                    lo = u;
                un = u - r / d;
                if (!(un > lo && un < hi)) { /* Newton left the bracket */
                    un = 0.5 * (lo + hi);
                    tol = 1e-15;
                }
                /* Newton converges quadratically (|psi''| / (2 psi') < 3 for E <= 1, |E| <= 10):
                 * after a Newton step below 1e-7 the error is below 1e-13 */
                if (fabs(un - u) <= tol * (1.0 + fabs(u))) {
                    u = un;
                    break;
                }
                u = un;
            }
            {
                const double k = u / L.B - L.SH;
                if (k >= -1.0 && k <= 0.0) {
                    *mu_peak = L.mu - L.SVn;
                    *slip_peak = -k;
                    return;
                }
            }
        }
    }
    /* no interior peak in [-1, 0]: the better end */
    f_best = -long_fx0n(&L, 0.0);
    f = -long_fx0n(&L, -1.0);
    if (f > f_best) {
        f_best = f;
        k_best = -1.0;
    }
    *mu_peak = f_best;
    *slip_peak = -k_best;
}

/* ------------------------------------------------------------------ dispatch */

/* Slip stiffness on a road of friction scale mus: K(mus) = K(1) mus^q (see tire.h). With
 * LMUX/LMUY alone (q = 0) B = K / (C D) keeps K, so the peak slip falls in proportion to mus
 * (0.013-0.016 on the plant's default tyre at a snow-like scale 0.162, where Burckhardt's snow
 * curve peaks near 0.06). The law mus^q, peak slip ~ mus^(1 - q), is the brush model's (peak
 * slip ~ mu Fz / C_stiffness, so a stiffness falling as mu^q gives mu^(1 - q)); q is fitted to
 * Burckhardt's curves (Kiencke and Nielsen: dry asphalt, wet asphalt, snow; least squares of
 * log peak slip over log peak mu, slope 0.564, q = 0.436); Pacejka's similarity method would
 * be q = 1. The pow() is skipped for q = 0 and mus = 1 (the dry reference stays bit-identical),
 * and callers that evaluate a wheel often (vehicle.c) keep the factor per wheel. */
double tire_mu_stiffness_factor(const TireModel *t, double mu_scale)
{
    const double mus = mu_scale > 0.0 ? mu_scale : 0.0;
    const double q = t->mu_stiffness_exp;
    const int scaled = t->model == TIRE_MF || t->model == TIRE_NN || (t->model == TIRE_BURCKHARDT && t->fitted);
    if (!scaled || q == 0.0 || mus == 1.0) return 1.0;
    return pow(mus, q);
}

static void forces_tan_k(const TireModel *t, double kappa, double tan_alpha, double Fz, double mu_scale, double k_scale,
                         double *Fx, double *Fy)
{
    const double mus = mu_scale > 0.0 ? mu_scale : 0.0;
    *Fx = 0.0;
    *Fy = 0.0;
    if (!(Fz > 0.0)) return;
    if (t->model == TIRE_MF) {
        if (t->mf.FNOMIN * t->mf.LFZO > 0.0) /* else no coefficients loaded */
            mf_forces(&t->mf, kappa, tan_alpha, Fz, mus, k_scale, Fx, Fy);
    } else if (t->model == TIRE_BURCKHARDT) {
        const double sa =
            fabs(tan_alpha) < 1e150 ? tan_alpha / sqrt(1.0 + tan_alpha * tan_alpha) : (tan_alpha > 0.0 ? 1.0 : -1.0);
        if (t->fitted)
            burckhardt_fitted_forces(t, kappa, sa, Fz, mus, k_scale, Fx, Fy);
        else
            burckhardt_forces(t, kappa, sa, Fz, mus, Fx, Fy);
    } else if (t->model == TIRE_NN) {
        tire_nn_forces(t, kappa, tan_alpha, Fz, mus, k_scale, Fx, Fy);
    }
}

void tire_forces_tan(const TireModel *t, double kappa, double tan_alpha, double Fz, double mu_scale, double *Fx,
                     double *Fy)
{
    forces_tan_k(t, kappa, tan_alpha, Fz, mu_scale, tire_mu_stiffness_factor(t, mu_scale), Fx, Fy);
}

void tire_forces(const TireModel *t, double kappa, double alpha, double Fz, double mu_scale, double *Fx, double *Fy)
{
    if (t->model == TIRE_BURCKHARDT && !t->fitted) { /* any alpha: sin(alpha) directly */
        const double mus = mu_scale > 0.0 ? mu_scale : 0.0;
        *Fx = 0.0;
        *Fy = 0.0;
        if (Fz > 0.0) burckhardt_forces(t, kappa, sin(alpha), Fz, mus, Fx, Fy);
        return;
    }
    tire_forces_tan(t, kappa, tan(alpha), Fz, mu_scale, Fx, Fy);
}

void tire_forces_side_tan_k(const TireModel *t, int side, double kappa, double tan_alpha, double Fz, double mu_scale,
                            double k_scale, double *Fx, double *Fy)
{
    if (t->model == TIRE_MF && (double)side * t->mf.TYRESIDE < 0.0) {
        forces_tan_k(t, kappa, -tan_alpha, Fz, mu_scale, k_scale, Fx, Fy);
        *Fy = -*Fy;
    } else {
        forces_tan_k(t, kappa, tan_alpha, Fz, mu_scale, k_scale, Fx, Fy);
    }
}

void tire_forces_side_tan(const TireModel *t, int side, double kappa, double tan_alpha, double Fz, double mu_scale,
                          double *Fx, double *Fy)
{
    tire_forces_side_tan_k(t, side, kappa, tan_alpha, Fz, mu_scale, tire_mu_stiffness_factor(t, mu_scale), Fx, Fy);
}

void tire_forces_side(const TireModel *t, int side, double kappa, double alpha, double Fz, double mu_scale, double *Fx,
                      double *Fy)
{
    tire_forces_side_tan(t, side, kappa, tan(alpha), Fz, mu_scale, Fx, Fy);
}

void tire_peak_long(const TireModel *t, double Fz, double mu_scale, double *mu_peak, double *slip_peak)
{
    const double mus = mu_scale > 0.0 ? mu_scale : 0.0;
    const double hint = *slip_peak;
    *mu_peak = 0.0;
    *slip_peak = 0.0;
    if (t->model == TIRE_MF) {
        if (t->mf.FNOMIN * t->mf.LFZO > 0.0)
            mf_peak(&t->mf, Fz, mus, tire_mu_stiffness_factor(t, mus), hint, mu_peak, slip_peak);
    } else if (t->model == TIRE_BURCKHARDT && !t->fitted)
        burckhardt_peak(t, mus, mu_peak, slip_peak);
    else if (t->model == TIRE_BURCKHARDT) { /* the base curve's peak, scaled (tire.h) */
        const double ks = tire_mu_stiffness_factor(t, mus), lam = t->lmu * mus;
        double s0, lk;
        if (!(lam > 0.0)) return;
        lk = lam / ks;
        burckhardt_peak(t, 1.0, mu_peak, &s0);
        if (s0 > t->s_max || s0 * lk > 1.0) { /* beyond the measured slip or beyond locked: the end */
            s0 = 1.0 / lk;
            *mu_peak = burckhardt_mu_sat(t, s0);
        }
        *mu_peak = *mu_peak > 0.0 ? lam * *mu_peak * burckhardt_load_factor(t, Fz) : 0.0;
        *slip_peak = s0 * lk;
    } else if (t->model == TIRE_NN)
        tire_nn_peak(t, Fz, mus, tire_mu_stiffness_factor(t, mus), hint, mu_peak, slip_peak);
}

/* ------------------------------------------------------------------ .tir reader */

enum { SEC_MODEL, SEC_DIMENSION, SEC_VERTICAL, SEC_SCALING, SEC_LONG, SEC_LAT, SEC_UNITS, SEC_N };

static const char *const section_names[SEC_N] = {
    "MODEL", "DIMENSION", "VERTICAL", "SCALING_COEFFICIENTS", "LONGITUDINAL_COEFFICIENTS", "LATERAL_COEFFICIENTS",
    "UNITS",
};
static const int section_required[SEC_N] = { 1, 0, 1, 0, 1, 1, 0 };

/* Text keys that decide the format and the units (not coefficients). */
enum { S_FORMAT, S_LENGTH, S_FORCE, S_ANGLE, S_TIME, S_N };
static const struct {
    int sec;
    const char *key;
} str_keys[S_N] = {
    { SEC_MODEL, "PROPERTY_FILE_FORMAT" },
    { SEC_UNITS, "LENGTH" },
    { SEC_UNITS, "FORCE" },
    { SEC_UNITS, "ANGLE" },
    { SEC_UNITS, "TIME" },
};
#define TIR_STR_LEN 64

#define TIR_SUPPORTED                                                                   \
    "supported: MF 5.2 / PAC2002 (FITTYP 6 or 21, or PROPERTY_FILE_FORMAT 'PAC2002'), " \
    "MF 6.1 (FITTYP 61), MF 6.2 (FITTYP 62)"

const char *tire_tir_format_name(double fittyp)
{
    if (fittyp == 6.0 || fittyp == 21.0) return "MF 5.2 / PAC2002";
    if (fittyp == 61.0) return "MF 6.1";
    if (fittyp == 62.0) return "MF 6.2";
    return "unknown";
}

enum { K_NUM = 0, K_REQ = 1, K_SIDE = 2 };

typedef struct {
    int sec;
    const char *key;
    size_t off;
    int flags;
} KeyDef;

#define KD(sec, name, flags)                        \
    {                                               \
        sec, #name, offsetof(MfCoeffs, name), flags \
    }

static const KeyDef key_table[] = {
    KD(SEC_MODEL, FITTYP, K_NUM),
    KD(SEC_MODEL, TYRESIDE, K_SIDE),
    KD(SEC_MODEL, LONGVL, K_NUM),
    KD(SEC_MODEL, VXLOW, K_NUM),
    KD(SEC_DIMENSION, UNLOADED_RADIUS, K_NUM),
    KD(SEC_VERTICAL, FNOMIN, K_REQ),
    KD(SEC_SCALING, LFZO, K_NUM),
    KD(SEC_SCALING, LCX, K_NUM),
    KD(SEC_SCALING, LMUX, K_NUM),
    KD(SEC_SCALING, LEX, K_NUM),
    KD(SEC_SCALING, LKX, K_NUM),
    KD(SEC_SCALING, LHX, K_NUM),
    KD(SEC_SCALING, LVX, K_NUM),
    KD(SEC_SCALING, LCY, K_NUM),
    KD(SEC_SCALING, LMUY, K_NUM),
    KD(SEC_SCALING, LEY, K_NUM),
    KD(SEC_SCALING, LKY, K_NUM),
    KD(SEC_SCALING, LHY, K_NUM),
    KD(SEC_SCALING, LVY, K_NUM),
    KD(SEC_SCALING, LXAL, K_NUM),
    KD(SEC_SCALING, LYKA, K_NUM),
    KD(SEC_SCALING, LVYKA, K_NUM),
    KD(SEC_LONG, PCX1, K_REQ),
    KD(SEC_LONG, PDX1, K_REQ),
    KD(SEC_LONG, PDX2, K_NUM),
    KD(SEC_LONG, PEX1, K_NUM),
    KD(SEC_LONG, PEX2, K_NUM),
    KD(SEC_LONG, PEX3, K_NUM),
    KD(SEC_LONG, PEX4, K_NUM),
    KD(SEC_LONG, PKX1, K_REQ),
    KD(SEC_LONG, PKX2, K_NUM),
    KD(SEC_LONG, PKX3, K_NUM),
    KD(SEC_LONG, PHX1, K_NUM),
    KD(SEC_LONG, PHX2, K_NUM),
    KD(SEC_LONG, PVX1, K_NUM),
    KD(SEC_LONG, PVX2, K_NUM),
    KD(SEC_LONG, RBX1, K_NUM),
    KD(SEC_LONG, RBX2, K_NUM),
    KD(SEC_LONG, RCX1, K_NUM),
    KD(SEC_LONG, REX1, K_NUM),
    KD(SEC_LONG, REX2, K_NUM),
    KD(SEC_LONG, RHX1, K_NUM),
    KD(SEC_LAT, PCY1, K_REQ),
    KD(SEC_LAT, PDY1, K_REQ),
    KD(SEC_LAT, PDY2, K_NUM),
    KD(SEC_LAT, PEY1, K_NUM),
    KD(SEC_LAT, PEY2, K_NUM),
    KD(SEC_LAT, PEY3, K_NUM),
    KD(SEC_LAT, PKY1, K_REQ),
    KD(SEC_LAT, PKY2, K_REQ),
    KD(SEC_LAT, PKY4, K_NUM),
    KD(SEC_LAT, PHY1, K_NUM),
    KD(SEC_LAT, PHY2, K_NUM),
    KD(SEC_LAT, PVY1, K_NUM),
    KD(SEC_LAT, PVY2, K_NUM),
    KD(SEC_LAT, RBY1, K_NUM),
    KD(SEC_LAT, RBY2, K_NUM),
    KD(SEC_LAT, RBY3, K_NUM),
    KD(SEC_LAT, RCY1, K_NUM),
    KD(SEC_LAT, REY1, K_NUM),
    KD(SEC_LAT, REY2, K_NUM),
    KD(SEC_LAT, RHY1, K_NUM),
    KD(SEC_LAT, RHY2, K_NUM),
    KD(SEC_LAT, RVY1, K_NUM),
    KD(SEC_LAT, RVY2, K_NUM),
    KD(SEC_LAT, RVY4, K_NUM),
    KD(SEC_LAT, RVY5, K_NUM),
    KD(SEC_LAT, RVY6, K_NUM),
};
#define N_KEYS (sizeof key_table / sizeof key_table[0])

#define TIR_LINE_MAX 1024

static void set_err(char *err, size_t errlen, const char *fmt, ...)
{
    va_list ap;
    if (!err || errlen == 0) return;
    va_start(ap, fmt);
    vsnprintf(err, errlen, fmt, ap);
    va_end(ap);
}

static int upper(int c) { return (c >= 'a' && c <= 'z') ? c - 'a' + 'A' : c; }

static int same_name(const char *a, const char *b)
{
    while (*a && *b && upper((unsigned char)*a) == upper((unsigned char)*b)) a++, b++;
    return *a == '\0' && *b == '\0';
}

static int is_space(int c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v'; }

static char *trim(char *s)
{
    char *e;
    while (is_space((unsigned char)*s)) s++;
    e = s + strlen(s);
    while (e > s && is_space((unsigned char)e[-1])) *--e = '\0';
    return s;
}

/* Strip one pair of surrounding single quotes. */
static char *unquote(char *s)
{
    size_t n = strlen(s);
    if (n >= 2 && s[0] == '\'' && s[n - 1] == '\'') {
        s[n - 1] = '\0';
        return trim(s + 1);
    }
    return s;
}

/* Finite number, whole string; Fortran 'D' exponents are accepted. */
static int parse_number(const char *s, double *out)
{
    char buf[128];
    char *end;
    size_t i, n = strlen(s);
    if (n == 0 || n >= sizeof buf) return -1;
    for (i = 0; i <= n; i++) buf[i] = (s[i] == 'D' || s[i] == 'd') ? 'e' : s[i];
    errno = 0;
    *out = strtod(buf, &end);
    if (end == buf || *end != '\0' || !isfinite(*out)) return -1;
    return 0;
}

/* Cut the line at a '$' or '!' comment outside quotes; returns 1 if a comment was found. */
static int strip_comment(char *s)
{
    int q = 0;
    for (; *s; s++) {
        if (*s == '\'')
            q = !q;
        else if (!q && (*s == '$' || *s == '!')) {
            *s = '\0';
            return 1;
        }
    }
    return 0;
}

/* Plausible range of a coefficient, so that a typo such as PDX1 = 1e300 is refused rather
 * than simulated; generous enough for any published MF 6.1 fit. */
static void plausible_range(const char *key, double *lo, double *hi)
{
    static const struct {
        const char *key;
        double lo, hi;
    } r[] = {
        { "FNOMIN", 10.0, 1e5 }, { "LONGVL", 0.1, 200.0 }, { "VXLOW", 0.0, 50.0 }, { "UNLOADED_RADIUS", 0.0, 5.0 },
        { "PCX1", 0.1, 10.0 },   { "PCY1", 0.1, 10.0 },    { "PDX1", 0.01, 10.0 }, { "PDY1", -10.0, 10.0 },
        { "PKX1", -1e3, 1e3 },   { "PKY1", -1e3, 1e3 },
    };
    size_t i;
    for (i = 0; i < sizeof r / sizeof r[0]; i++)
        if (same_name(key, r[i].key)) {
            *lo = r[i].lo;
            *hi = r[i].hi;
            return;
        }
    if (upper((unsigned char)key[0]) == 'L') { /* scaling factors */
        *lo = 0.0;
        *hi = 100.0;
        return;
    }
    *lo = -1e4;
    *hi = 1e4;
}

#define TIR_MAX_LINES 100000
#define TIR_LINE_DROP_MAX 100000

/* One line into buf (NUL-terminated, newline kept); 0 at end of file. Byte by byte so that a
 * NUL byte is seen (fgets hides it, and a line of NULs on /dev/zero read as blank loops for
 * ever): *has_nul is 1 for a NUL byte, 2 for a line that does not end. */
static int read_line(FILE *f, char *buf, size_t size, int *truncated, int *has_nul)
{
    int c;
    size_t n = 0, dropped = 0;
    *truncated = *has_nul = 0;
    while ((c = fgetc(f)) != EOF) {
        if (c == '\0') {
            *has_nul = 1;
            break;
        }
        if (n + 1 < size)
            buf[n++] = (char)c;
        else if (++dropped > TIR_LINE_DROP_MAX)
            break; /* a device that never ends the line */
        else
            *truncated = 1;
        if (c == '\n') break;
    }
    buf[n] = '\0';
    if (dropped > TIR_LINE_DROP_MAX) *has_nul = 2;
    return n > 0 || *truncated || *has_nul;
}

static const char *required_keys_of(int sec)
{
    switch (sec) {
    case SEC_MODEL: return "FITTYP or PROPERTY_FILE_FORMAT";
    case SEC_VERTICAL: return "FNOMIN";
    case SEC_LONG: return "PCX1, PDX1, PKX1";
    case SEC_LAT: return "PCY1, PDY1, PKY1, PKY2 (and PKY4 for MF 6.x)";
    default: return "";
    }
}

static int key_line_of(const int *key_line, size_t off)
{
    size_t i;
    for (i = 0; i < N_KEYS; i++)
        if (key_table[i].off == off) return key_line[i];
    return 0;
}

/* The format from FITTYP, else from PROPERTY_FILE_FORMAT; PKY4 as the format defines it. */
static int tir_format(const char *path, MfCoeffs *mf, int fittyp_line, int pky4_line, int lat_line, const char *pff,
                      int pff_line, char *err, size_t errlen)
{
    double ft = mf->FITTYP;
    if (!fittyp_line) {
        if (same_name(pff, "PAC2002"))
            ft = 6.0;
        else if (same_name(pff, "MF_61"))
            ft = 61.0;
        else if (same_name(pff, "MF_62"))
            ft = 62.0;
        else if (pff_line && !same_name(pff, "USER")) {
            set_err(err, errlen, "%s:%d: format '%s' (PROPERTY_FILE_FORMAT) is not supported; " TIR_SUPPORTED, path,
                    pff_line, pff);
            return -1;
        } else {
            set_err(err, errlen,
                    "%s: missing required key FITTYP in section [MODEL] (no PROPERTY_FILE_FORMAT "
                    "naming the format either); " TIR_SUPPORTED,
                    path);
            return -1;
        }
    } else if (strcmp(tire_tir_format_name(ft), "unknown") == 0) {
        set_err(err, errlen, "%s:%d: key FITTYP: %g%s%s%s is not supported; " TIR_SUPPORTED, path, fittyp_line, ft,
                pff_line ? " (PROPERTY_FILE_FORMAT '" : "", pff_line ? pff : "", pff_line ? "')" : "");
        return -1;
    }
    mf->FITTYP = ft;
    if (ft < 61.0) {
        mf->PKY4 = 2.0; /* MF 5.x / PAC2002: Kya = PKY1 Fz0 sin(2 atan(Fz / (PKY2 Fz0))) */
    } else if (!pky4_line) {
        set_err(err, errlen,
                "%s:%d: missing required key PKY4 in section [LATERAL_COEFFICIENTS] (starting here; "
                "%s needs it)",
                path, lat_line, tire_tir_format_name(ft));
        return -1;
    }
    return 0;
}

typedef struct {
    const char *name;
    double f;
} UnitDef;

static int unit_factor(const char *path, const char *key, const char *v, int line, const UnitDef *u,
                       const char *allowed, double *f, char *err, size_t errlen)
{
    if (!line) {
        *f = 1.0;
        return 0;
    } /* not given: SI */
    for (; u->name; u++)
        if (same_name(v, u->name)) {
            *f = u->f;
            return 0;
        }
    set_err(err, errlen, "%s:%d: key %s: unit '%s' is not supported; allowed: %s", path, line, key, v, allowed);
    return -1;
}

/* [UNITS] as tools write them: lengths, forces and times to SI; coefficients are dimensionless. */
static int tir_units(const char *path, MfCoeffs *mf, const char (*v)[TIR_STR_LEN], const int *line, char *err,
                     size_t errlen)
{
    static const UnitDef len[] = { { "meter", 1.0 },       { "metre", 1.0 },       { "m", 1.0 },
                                   { "mm", 1e-3 },         { "millimeter", 1e-3 }, { "cm", 1e-2 },
                                   { "centimeter", 1e-2 }, { "inch", 0.0254 },     { "in", 0.0254 },
                                   { "foot", 0.3048 },     { "ft", 0.3048 },       { NULL, 0.0 } };
    static const UnitDef force[] = { { "newton", 1.0 },
                                     { "n", 1.0 },
                                     { "kn", 1e3 },
                                     { "kilonewton", 1e3 },
                                     { "lbf", 4.4482216152605 },
                                     { "pound_force", 4.4482216152605 },
                                     { NULL, 0.0 } };
    static const UnitDef time[] = { { "second", 1.0 },       { "s", 1.0 },   { "sec", 1.0 },
                                    { "millisecond", 1e-3 }, { "ms", 1e-3 }, { NULL, 0.0 } };
    static const UnitDef angle[] = { { "radians", 1.0 }, { "radian", 1.0 }, { "rad", 1.0 }, { NULL, 0.0 } };
    double fl, ff, ft, fa;
    if (unit_factor(path, "LENGTH", v[S_LENGTH], line[S_LENGTH], len, "meter, mm, cm, inch, foot", &fl, err, errlen) ||
        unit_factor(path, "FORCE", v[S_FORCE], line[S_FORCE], force, "newton, kN, lbf", &ff, err, errlen) ||
        unit_factor(path, "TIME", v[S_TIME], line[S_TIME], time, "second, millisecond", &ft, err, errlen) ||
        unit_factor(path, "ANGLE", v[S_ANGLE], line[S_ANGLE], angle,
                    "radians (the Magic Formula coefficients of angles are per radian)", &fa, err, errlen))
        return -1;
    mf->FNOMIN *= ff;
    mf->UNLOADED_RADIUS *= fl;
    mf->LONGVL *= fl / ft;
    mf->VXLOW *= fl / ft;
    return 0;
}

/* A .tir file being read: where each section and key was found (line numbers, 0 = not given). */
typedef struct {
    const char *path;
    int lineno, sec; /* current line, current section (-1: one the model does not use) */
    int sec_line[SEC_N];
    int key_line[N_KEYS];
    char str_val[S_N][TIR_STR_LEN];
    int str_line[S_N];
    MfCoeffs mf;
} TirRead;

/* The value of a numeric or LEFT/RIGHT key into r->mf. */
static int tir_value(TirRead *r, const KeyDef *kd, char *val, char *err, size_t errlen)
{
    char *v = unquote(val);
    double x;
    if (kd->flags & K_SIDE) {
        if (same_name(v, "LEFT"))
            x = TIRE_SIDE_LEFT;
        else if (same_name(v, "RIGHT"))
            x = TIRE_SIDE_RIGHT;
        else {
            set_err(err, errlen, "%s:%d: key %s: '%s' is not LEFT or RIGHT", r->path, r->lineno, kd->key, v);
            return -1;
        }
    } else {
        if (parse_number(v, &x) != 0) {
            set_err(err, errlen, "%s:%d: key %s: '%s' is not a number", r->path, r->lineno, kd->key, v);
            return -1;
        }
        if ((kd->off == offsetof(MfCoeffs, FNOMIN) || kd->off == offsetof(MfCoeffs, LFZO)) && !(x > 0.0)) {
            set_err(err, errlen, "%s:%d: key %s: %g must be > 0", r->path, r->lineno, kd->key, x);
            return -1;
        }
    }
    *(double *)((char *)&r->mf + kd->off) = x; /* plausibility checked in SI units at the end */
    return 0;
}

/* One trimmed, non-empty line: a section header or KEY = value. */
static int tir_line(TirRead *r, char *s, char *err, size_t errlen)
{
    char *eq, *key, *val;
    int i, ki;
    if (*s == '[') {
        char *close = strchr(s, ']');
        if (!close) {
            set_err(err, errlen, "%s:%d: malformed section header '%s' (expected [NAME])", r->path, r->lineno, s);
            return -1;
        }
        *close = '\0';
        s = trim(s + 1);
        r->sec = -1;
        for (i = 0; i < SEC_N; i++)
            if (same_name(s, section_names[i])) r->sec = i;
        if (r->sec >= 0 && r->sec_line[r->sec] == 0) r->sec_line[r->sec] = r->lineno;
        return 0;
    }
    if (r->sec < 0) return 0; /* sections the model does not use */
    eq = strchr(s, '=');
    if (!eq) {
        set_err(err, errlen, "%s:%d: in [%s]: expected 'KEY = value', got '%s'", r->path, r->lineno,
                section_names[r->sec], s);
        return -1;
    }
    *eq = '\0';
    key = trim(s);
    val = trim(eq + 1);
    for (ki = 0; ki < S_N; ki++)
        if (str_keys[ki].sec == r->sec && same_name(key, str_keys[ki].key)) {
            snprintf(r->str_val[ki], TIR_STR_LEN, "%s", unquote(val));
            r->str_line[ki] = r->lineno;
            return 0;
        }
    for (ki = 0; ki < (int)N_KEYS; ki++)
        if (key_table[ki].sec == r->sec && same_name(key, key_table[ki].key)) break;
    if (ki == (int)N_KEYS) return 0; /* a key the model does not use */
    if (r->key_line[ki]) {
        set_err(err, errlen, "%s:%d: key %s: duplicate (first given on line %d)", r->path, r->lineno, key_table[ki].key,
                r->key_line[ki]);
        return -1;
    }
    r->key_line[ki] = r->lineno;
    return tir_value(r, &key_table[ki], val, err, errlen);
}

/* After the last line: required sections and keys, the format, units to SI, plausible ranges. */
static int tir_complete(TirRead *r, char *err, size_t errlen)
{
    int i;
    for (i = 0; i < SEC_N; i++)
        if (section_required[i] && r->sec_line[i] == 0) {
            set_err(err, errlen, "%s:%d: missing section [%s] (end of file reached; it must hold %s)", r->path,
                    r->lineno, section_names[i], required_keys_of(i));
            return -1;
        }
    for (i = 0; i < (int)N_KEYS; i++)
        if ((key_table[i].flags & K_REQ) && r->key_line[i] == 0) {
            set_err(err, errlen, "%s:%d: missing required key %s in section [%s] (starting here)", r->path,
                    r->sec_line[key_table[i].sec], key_table[i].key, section_names[key_table[i].sec]);
            return -1;
        }
    if (tir_format(r->path, &r->mf, key_line_of(r->key_line, offsetof(MfCoeffs, FITTYP)),
                   key_line_of(r->key_line, offsetof(MfCoeffs, PKY4)), r->sec_line[SEC_LAT], r->str_val[S_FORMAT],
                   r->str_line[S_FORMAT], err, errlen) != 0 ||
        tir_units(r->path, &r->mf, (const char(*)[TIR_STR_LEN])r->str_val, r->str_line, err, errlen) != 0)
        return -1;
    for (i = 0; i < (int)N_KEYS; i++) {
        const double x = *(const double *)((const char *)&r->mf + key_table[i].off);
        double lo, hi;
        if (!r->key_line[i] || (key_table[i].flags & K_SIDE)) continue;
        plausible_range(key_table[i].key, &lo, &hi);
        if (!(x >= lo && x <= hi)) {
            set_err(err, errlen, "%s:%d: key %s: %g is outside the plausible range [%g, %g] (SI units)", r->path,
                    r->key_line[i], key_table[i].key, x, lo, hi);
            return -1;
        }
    }
    return 0;
}

int tire_load_tir(const char *path, MfCoeffs *mf_out, char *err, size_t errlen)
{
    FILE *f;
    char line[TIR_LINE_MAX];
    TirRead r;
    int rc = 0;

    if (!path || !*path) {
        set_err(err, errlen, "tyre file: empty path (a TYDEX .tir file, MF 6.1, is required)");
        return -1;
    }
    f = fopen(path, "r");
    if (!f) {
        set_err(err, errlen, "%s: cannot open tyre file: %s", path, strerror(errno));
        return -1;
    }
    memset(&r, 0, sizeof r);
    r.path = path;
    r.sec = -1;
    tire_mf_defaults(&r.mf);
    while (rc == 0) {
        int truncated, has_nul, had_comment;
        char *s;
        if (!read_line(f, line, sizeof line, &truncated, &has_nul)) break;
        r.lineno++;
        if (has_nul || r.lineno > TIR_MAX_LINES) {
            set_err(err, errlen, "%s:%d: %s (not a text .tir file)", path, r.lineno,
                    has_nul == 1 ? "NUL byte"
                    : has_nul    ? "line without end"
                                 : "too many lines");
            rc = -1;
            break;
        }
        s = line;
        if (r.lineno == 1 && (unsigned char)s[0] == 0xEF && (unsigned char)s[1] == 0xBB && (unsigned char)s[2] == 0xBF)
            s += 3;
        had_comment = strip_comment(s);
        if (truncated && !had_comment) {
            set_err(err, errlen, "%s:%d: line longer than %d characters", path, r.lineno, TIR_LINE_MAX - 2);
            rc = -1;
            break;
        }
        s = trim(s);
        if (*s != '\0') rc = tir_line(&r, s, err, errlen);
    }
    if (rc == 0 && ferror(f)) {
        set_err(err, errlen, "%s:%d: read error: %s", path, r.lineno, strerror(errno));
        rc = -1;
    }
    fclose(f);
    if (rc != 0 || tir_complete(&r, err, errlen) != 0) return -1;
    *mf_out = r.mf;
    return 0;
}
