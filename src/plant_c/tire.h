/* Tyre force models of the vehicle plant: Magic Formula 6.1 (subset) and Burckhardt.
 *
 * Tyre frame and signs (ISO-W / TYDEX, as the .tir coefficients expect):
 *   x forward along the wheel heading, y to the left, z up.
 *   kappa = (omega * r_e - v_cx) / |v_cx|: negative while braking, -1 = locked wheel.
 *   alpha = atan(v_cy / |v_cx|): positive when the contact patch slides to the left.
 *   Fx has the sign of kappa (braking gives Fx < 0); Fy opposes the lateral slide, so with the
 *   shipped files (PKY1 < 0) a positive alpha gives Fy < 0.
 *
 * MF 6.1 subset: zero camber, nominal inflation pressure, no turn slip, no speed-dependent
 * friction (LMUV), steady-state (no low-speed reduction; the plant's relaxation-length slip
 * states keep it well posed at standstill). Pure Fx0/Fy0 with load sensitivity, combined-slip
 * weighting Gxa/Gyk and SVyk, scaling factors. Equations 4.E1-4.E67 of Pacejka, Tire and Vehicle
 * Dynamics, 3rd ed., with the digressive friction factor A_mu = 1 (LMUX' = LMUX*), which is what
 * matches the TNO solver. The fitted offsets SHx, SVx, SHy, SVy are kept (they are part of the
 * fit and of the peak values quoted for the shipped files); tire_mf_remove_offsets() zeroes
 * them and tire_forces_side() mirrors Fy for a wheel on the other side than TYRESIDE.
 *
 * Everything here is plain data: TireModel is flat and memcpy-able.
 */
#ifndef TIRE_H
#define TIRE_H

#include <stddef.h>

#include "burckhardt_table.h"

#define TIRE_MF 1
#define TIRE_BURCKHARDT 2
#define TIRE_NN 3

/* Burckhardt surfaces, parameter `surface` of the plant: SURF_DRY_ASPHALT = 1, ... from the
 * one table, resources/burckhardt_surfaces.csv (co_sim reads it too). */
#define SURF_ENUM_ROW(id, NAME, label, c1, c2, c3) SURF_##NAME = id,
enum { BURCKHARDT_SURFACES(SURF_ENUM_ROW) SURF_COUNT = BURCKHARDT_NSURFACES };
#undef SURF_ENUM_ROW

/* Wheel side for tire_forces_side (TYRESIDE of the .tir: LEFT = +1, RIGHT = -1). */
#define TIRE_SIDE_LEFT 1
#define TIRE_SIDE_RIGHT (-1)

/* Beyond dfz = TIRE_DFZ_KNEE the load increment used inside the MF coefficient expressions
 * saturates smoothly (C2) towards TIRE_DFZ_CAP: the fits are quadratic/linear in dfz and turn
 * unphysical (friction < 0) a few times FNOMIN; forces still grow in proportion to Fz. */
#define TIRE_DFZ_KNEE 1.0
#define TIRE_DFZ_CAP 2.5

/* Every MF 6.1 coefficient the model uses (names as in the .tir file). */
typedef struct {
    /* [MODEL] */
    double FITTYP, TYRESIDE, LONGVL, VXLOW;
    /* [DIMENSION], [VERTICAL] */
    double UNLOADED_RADIUS, FNOMIN;
    /* [SCALING_COEFFICIENTS] */
    double LFZO, LCX, LMUX, LEX, LKX, LHX, LVX, LCY, LMUY, LEY, LKY, LHY, LVY;
    double LXAL, LYKA, LVYKA;
    /* [LONGITUDINAL_COEFFICIENTS] */
    double PCX1, PDX1, PDX2, PEX1, PEX2, PEX3, PEX4, PKX1, PKX2, PKX3, PHX1, PHX2, PVX1, PVX2;
    double RBX1, RBX2, RCX1, REX1, REX2, RHX1;
    /* [LATERAL_COEFFICIENTS] */
    double PCY1, PDY1, PDY2, PEY1, PEY2, PEY3, PKY1, PKY2, PKY4, PHY1, PHY2, PVY1, PVY2;
    double RBY1, RBY2, RBY3, RCY1, REY1, REY2, RHY1, RHY2, RVY1, RVY2, RVY4, RVY5, RVY6;
} MfCoeffs;

/* Neural-network tyre (tire_nn.c): inputs kappa, tan(alpha), dfz = (Fz - fnomin) / fnomin, tanh
 * hidden layers, linear output (Fx/Fz, Fy/Fz). Fixed-size arrays keep TireModel flat. */
#define TIRE_NN_MAXW 16   /* units per layer */
#define TIRE_NN_MAXL 4    /* weight layers: up to 3 hidden + the output layer */
#define TIRE_NN_PEAK_N 65 /* grid of the tabulated braking peak */
typedef struct {
    int n_layers;                                        /* weight layers */
    int width[TIRE_NN_MAXL + 1];                         /* width[0] = 3 inputs, width[n_layers] = 2 outputs */
    double W[TIRE_NN_MAXL][TIRE_NN_MAXW * TIRE_NN_MAXW]; /* row-major, width[l+1] x width[l] */
    double b[TIRE_NN_MAXL][TIRE_NN_MAXW];
    double x_off[3], x_scale[3], x_lo[3], x_hi[3], y_off[2], y_scale[2];
    double fnomin;
    /* braking peak of the unscaled network (lam = lk = 1) on a grid of dfz, filled by tire_load_nn:
     * the scaling of fitted curves maps it exactly (mu x lam, slip x lk), so the plant's outputs
     * interpolate instead of searching every time the load moves */
    double peak_dfz0, peak_ddfz;
    double peak_mu[TIRE_NN_PEAK_N], peak_u[TIRE_NN_PEAK_N];
} TireNN;

/* mu_stiffness_exp (q): see tire_mu_stiffness_factor; 0 = plain LMUX/LMUY scaling.
 * Fitted curves (NN, Burckhardt from a file: fitted = 1) are scaled as the MF is by LMUX = lmu and
 * a road scale mus: F(kappa, tan alpha) = lam F_fit(kappa / lk, tan alpha / lk) with lam = lmu mus,
 * lk = lam / mus^q, which is exactly what LMUX/LMUY and the mus^q stiffness factor do to an MF
 * curve without offsets (B = K / (C D)). The Burckhardt table (fitted = 0) keeps its own law. */
typedef struct {
    int model;
    MfCoeffs mf;
    double c1, c2, c3;
    int surface;
    double mu_stiffness_exp;
    int fitted;        /* Burckhardt: 1 = c1..c4 from a file (similarity scaling), 0 = table */
    double c4, fnomin; /* Burckhardt load factor 1 + c4 (Fz - fnomin) / fnomin (fitted only) */
    double s_max;      /* fitted Burckhardt: largest measured slip; beyond, s saturates (C2 tanh, 5 %) */
    double lmu;        /* fitted curves: belt-to-road friction scale (the plant's mu_scale_tire) */
    TireNN nn;
} TireModel; /* flat, memcpy-able */

/* All coefficients 0, scaling factors 1, TYRESIDE LEFT, FITTYP 61 (what a .tir leaves unset). */
void tire_mf_defaults(MfCoeffs *mf);

/* Parse a TYDEX/MDI .tir: MF 5.2 / PAC2002 (FITTYP 6 or 21, or PROPERTY_FILE_FORMAT 'PAC2002' without
 * FITTYP) or MF 6.1 / 6.2 (FITTYP 61, 62). At zero camber and nominal pressure the pure and combined
 * slip equations the plant uses are the same in all of them, with PKY4 = 2 in MF 5.2 / PAC2002
 * (sin(2 atan(.)) of their Kya; a PKY4 key there is ignored). Anything else (PAC89, PAC94, other
 * FITTYP) is refused with a message naming the format found and the supported ones. [UNITS]
 * LENGTH/FORCE/TIME convert FNOMIN, UNLOADED_RADIUS, LONGVL, VXLOW to SI; ANGLE must be radians.
 * Returns 0, or -1 with a message in err naming file, line and key. Required: sections [MODEL],
 * [VERTICAL], [LONGITUDINAL_COEFFICIENTS], [LATERAL_COEFFICIENTS]; keys FITTYP (or
 * PROPERTY_FILE_FORMAT as above), FNOMIN (> 0), PCX1, PDX1, PKX1, PCY1, PDY1, PKY1, PKY2 and, for
 * MF 6.x, PKY4. Other used keys are optional (0, scaling factors 1, LFZO > 0); keys the model does
 * not use are not looked at. UNLOADED_RADIUS missing -> 0 (the caller uses its own radius).
 * mf->FITTYP holds the format (6, 21, 61, 62). On error *mf is left untouched. */
int tire_load_tir(const char *path, MfCoeffs *mf, char *err, size_t errlen);

/* "MF 5.2 / PAC2002", "MF 6.1", "MF 6.2" for a FITTYP tire_load_tir accepts, else "unknown". */
const char *tire_tir_format_name(double fittyp);

/* Fitted models from the plain TOML files of `python -m co_sim tire fit` (tire_files.c).
 * NN: format "fsabs-tire-nn", version 1; Burckhardt: format "fsabs-tire-burckhardt", version 1.
 * On success t->model is set (TIRE_NN, or TIRE_BURCKHARDT with fitted = 1) and the fitted data
 * loaded; t->lmu, surface and mu_stiffness_exp are left as they are. 0, or -1 with a message
 * naming the file, line and key (t unchanged). */
int tire_load_nn(const char *path, TireModel *t, char *err, size_t errlen);
int tire_load_burckhardt_file(const char *path, TireModel *t, char *err, size_t errlen);

/* NN (tire_nn.c): normalised outputs Fx/Fz, Fy/Fz at (kappa, tan alpha, Fz), no scaling; inputs
 * beyond the training range [x_lo, x_hi] approach its edge plus 5 % of the range (C2 tanh), as the
 * Python trainer does (co_sim/tire/nn.py). */
void tire_nn_eval(const TireNN *nn, double kappa, double tan_alpha, double Fz, double *fxn, double *fyn);
/* Forces and braking peak of the NN with the scaling of fitted curves (TireModel above); k_scale =
 * tire_mu_stiffness_factor. Used by tire.c's dispatch. */
void tire_nn_forces(const TireModel *t, double kappa, double tan_alpha, double Fz, double mus, double k_scale,
                    double *Fx, double *Fy);
void tire_nn_peak(const TireModel *t, double Fz, double mus, double k_scale, double slip_hint, double *mu_peak,
                  double *slip_peak);
/* Fills nn->peak_* (tire_load_nn calls it once). */
void tire_nn_tabulate_peak(TireNN *nn);

/* Sets (replaces) the friction scaling factors LMUX and LMUY (the plant's belt-to-road factor). */
void tire_mf_scale_friction(MfCoeffs *mf, double lmux, double lmuy);

/* Zeroes the fitted offsets SHx, SVx, SHy, SVy (LHX = LVX = LHY = LVY = 0): a symmetric tyre. */
void tire_mf_remove_offsets(MfCoeffs *mf);

/* t->model = TIRE_MF with a copy of mf (c1..c3, surface and mu_stiffness_exp are left as they
 * are). */
void tire_set_mf(TireModel *t, const MfCoeffs *mf);

/* t->model = TIRE_BURCKHARDT with that surface's c1, c2, c3. 0, or -1 for an unknown surface
 * (t unchanged). t->mf is left as it is. */
int tire_set_burckhardt(TireModel *t, int surface);

/* Table lookup: 0 and the coefficients, or -1 for an unknown surface. */
int tire_burckhardt_coeffs(int surface, double *c1, double *c2, double *c3);
/* "dry asphalt" ... "ice", or NULL for an unknown surface. */
const char *tire_surface_name(int surface);

/* Road friction and slip stiffness of the MF tyre. A road friction scale mus (mu_scale below)
 * multiplies LMUX and LMUY (the peak friction) and, with q = t->mu_stiffness_exp, the slip
 * stiffnesses Kxk (4.E15) and Kya (4.E25) by mus^q; since B = K / (C D), the slip at the peak
 * then scales as mus^(1 - q). q = 0 is plain friction scaling (the peak slip falls in
 * proportion to friction), q = 1 Pacejka's similarity method (the curve keeps its slip axis).
 * Measured tyres lie in between: Burckhardt's curves (Kiencke and Nielsen) of dry asphalt, wet
 * asphalt and snow give peak slip ~ mu_peak^0.56, i.e. q = 0.436 (the plant's default
 * mu_stiffness_exp is 0.44), and the brush model (peak slip ~ mu Fz / C_stiffness) turns a
 * stiffness falling with mu^q into a peak slip ~ mu^(1 - q). Returns mus^q for an MF tyre
 * (mu_scale < 0 counts as 0), exactly 1 for q = 0, mus = 1 or a Burckhardt tyre (no pow());
 * the _k function below takes it precomputed, so that a caller can keep it per wheel while
 * mus stays the same. */
double tire_mu_stiffness_factor(const TireModel *t, double mu_scale);

/* Forces in the tyre frame. kappa: longitudinal slip in the SAE/MF sign (negative while braking,
 * -1 = locked), alpha: slip angle [rad] (MF sign), Fz >= 0 [N], mu_scale: road friction scale
 * (1 = reference surface; multiplies LMUX/LMUY and, by mus^q, the slip stiffnesses for MF (see
 * tire_mu_stiffness_factor), c1 and c3 for Burckhardt; < 0 counts as 0).
 * Fz <= 0 (or NaN) gives 0 forces, and so does an MF model without coefficients (FNOMIN 0) or an
 * unknown t->model.
 * Burckhardt: resultant slip s = sqrt(kappa^2 + sin^2 alpha), |F| = mu(s) Fz along the slip
 * direction (friction circle): Fx = mu(s)/s kappa Fz, Fy = -mu(s)/s sin(alpha) Fz, with mu(s)/s
 * evaluated without 0/0 at s -> 0 and mu floored at 0 (only reached for s > 2.4 on dry asphalt). */
void tire_forces(const TireModel *t, double kappa, double alpha, double Fz, double mu_scale, double *Fx, double *Fy);

/* As tire_forces, for a wheel on `side` (TIRE_SIDE_LEFT/RIGHT): an MF tyre fitted for the other
 * side (TYRESIDE) is mirrored, Fy(alpha) -> -Fy(-alpha), as MF-Tyre does. */
void tire_forces_side(const TireModel *t, int side, double kappa, double alpha, double Fz, double mu_scale, double *Fx,
                      double *Fy);

/* As tire_forces / tire_forces_side with tan(alpha) instead of alpha (|alpha| < pi/2): the
 * MF works with tan(alpha) (4.E3) and the plant's lateral slip state is tan(alpha), so this
 * form spares an atan/tan pair per call. */
void tire_forces_tan(const TireModel *t, double kappa, double tan_alpha, double Fz, double mu_scale, double *Fx,
                     double *Fy);
void tire_forces_side_tan(const TireModel *t, int side, double kappa, double tan_alpha, double Fz, double mu_scale,
                          double *Fx, double *Fy);
/* As tire_forces_side_tan with k_scale = tire_mu_stiffness_factor(t, mu_scale) given. */
void tire_forces_side_tan_k(const TireModel *t, int side, double kappa, double tan_alpha, double Fz, double mu_scale,
                            double k_scale, double *Fx, double *Fy);

/* atan as the Magic Formula evaluates it (Cephes' rational approximation, within 1 ulp of
 * glibc's atan; inf and nan as atan). */
double tire_atan(double x);

/* Peak of the pure longitudinal braking friction -Fx/Fz over kappa in [-1, 0] at this load and
 * scale, and the slip magnitude (positive) where it occurs.
 * MF: the peak of sin(C atan(.)) solved in closed form plus a bounded safeguarded Newton solve
 * (at most 40 iterations), started from *slip_peak when that is in (0, 1] (pass the previous
 * result when the load moved a little, 0 for a cold start); the ends kappa = 0 and -1 when
 * there is no interior peak. Fz <= 0 gives the limit
 * Fz -> 0+ (dfz = -1). Burckhardt: s* = ln(c1 c2 / c3) / c2 clamped to (0, 1]; ice (c3 = 0,
 * mu rising monotonically) gives the supremum at s = 1. mu_peak is scaled by mu_scale; the MF
 * slip stiffness by tire_mu_stiffness_factor(t, mu_scale), as in tire_forces. */
void tire_peak_long(const TireModel *t, double Fz, double mu_scale, double *mu_peak, double *slip_peak);

#endif /* TIRE_H */
