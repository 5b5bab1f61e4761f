/* Tyre force models: MF 6.1 subset and Burckhardt (see tire.h for conventions). */
#include "tire.h"

#include <math.h>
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
