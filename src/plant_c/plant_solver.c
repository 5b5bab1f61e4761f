/* CVODE driver of the plant (see plant_solver.h for the re-initialisation policy). */
#include "plant_solver.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sundials_compat.h"

/* Block sizes of the Newton matrix in LU_ORDER: kinematics (x, y, s, psi), the two axle
 * blocks, the core (body and ride) states every tyre sees. */
#define BLK_KIN 4
#define BLK_AX 13
#define BLK_CORE 9
#define BLK_OFF_AX(b) (BLK_KIN + (b) * BLK_AX)
#define BLK_OFF_CORE (BLK_KIN + 2 * BLK_AX)
/* Sub-blocks of an axle block (AXLE_BLOCK order): unsprung heights and speeds, one wheel's
 * speed, slip and slip angle per side, the circuit's hydraulics. */
#define AX_NZ 4
#define AX_NW 3
#define AX_NH 3
#define AX_OZ 0
#define AX_OW(side) (AX_NZ + (side) * AX_NW)
#define AX_OH (AX_NZ + 2 * AX_NW)

struct PlantSolver {
    SUNContext ctx;
    void *cv;
    N_Vector y, atol;
    SUNMatrix A;
    SUNLinearSolver LS;
    PlantSys *sys;          /* the system being integrated (valid during ps_advance) */
    CompatErrHandler eh;
    char msg[512];          /* last CVODE error message */
    PlantStats base;        /* cumulative statistics up to the last (re)initialisation */
    PlantSolverOpts opts;
    double nom[PLANT_NY];   /* nominal magnitude per CVODE state */
    double fd_x[PLANT_NY], fd_f[PLANT_NY]; /* Jacobian workspaces */
    PlantSys backup;        /* s at entry of ps_advance, restored on failure */
    long n_fd_rhs;          /* RHS calls made inside cv_jac */
    int pos[PLANT_NY];      /* position of each state in the Jacobian's storage order */
    /* block factors of the Newton matrix (see the block solver below) */
    double lu_ax[2][BLK_AX * BLK_AX];     /* LU of A_b */
    double w_ax[2][BLK_AX * BLK_CORE];    /* W_b = A_b^-1 B_b */
    double d_ax[2][BLK_CORE * BLK_AX];    /* D_b */
    double lu_core[BLK_CORE * BLK_CORE];  /* LU of S */
    double inv_core[BLK_CORE * BLK_CORE]; /* S^-1 */
    double inv_kin[BLK_KIN * BLK_KIN];    /* Kk^-1 */
    double kc[BLK_KIN * BLK_CORE];        /* Kc */
    double lu_kin[BLK_KIN * BLK_KIN];     /* LU of Kk */
    int piv_ax[2][BLK_AX], piv_core[BLK_CORE], piv_kin[BLK_KIN];
    /* structured A_b (see axle_setup): the block itself, inverses of its diagonal sub-blocks */
    int ax_structured[2];
    double a_ax[2][BLK_AX * BLK_AX];
    double inv_z[2][AX_NZ * AX_NZ], inv_h[2][AX_NH * AX_NH], inv_w[2][2][AX_NW * AX_NW];
    int d_cols[2][BLK_AX], n_dcols[2];    /* the non-zero columns of D_b */
    sunindextype ls_flag;
};

/* CVODE vector: vehicle states, then caliper pressures, then accumulator volumes. */
#define IY_P(i) (VEH_NSTATES + (i))
#define IY_V(c) (VEH_NSTATES + 4 + (c))

/* Storage order of the Newton matrix (cv_jac stores J in this order when the optimised
 * kernels are on): world x, y, s, psi (rows of pure kinematics) first, then per axle the
 * states that couple only within that axle (unsprung heights and speeds, then per wheel its
 * speed, slip and slip angle, then the caliper pressures and the circuit's accumulator), the
 * states every tyre sees
 * (v_x, v_y, yaw rate, the sprung-mass ride) last. M = I - gamma J is then block
 * arrowhead (the front block never touches the rear block's columns), which the block
 * solver (k_block_setup) eliminates block by block. */
#define AXLE_BLOCK(l, r, c)                                                                                   \
    VX_ZU0 + (l), VX_ZU0 + (r), VX_VZU0 + (l), VX_VZU0 + (r), VX_OM0 + (l), VX_KA0 + (l), VX_AL0 + (l),      \
        VX_OM0 + (r), VX_KA0 + (r), VX_AL0 + (r), IY_P(l), IY_P(r), IY_V(c)
static const int LU_ORDER[PLANT_NY] = {
    VX_X, VX_Y, VX_S, VX_PSI, AXLE_BLOCK(0, 1, 0), AXLE_BLOCK(2, 3, 1),
    VX_VX, VX_VY, VX_R, VX_Z, VX_TH, VX_PH, VX_VZ, VX_VTH, VX_VPH};

size_t ps_sizeof(void) { return sizeof(PlantSolver); }

/* ---- the system ----------------------------------------------------------- */

void plant_rhs(const PlantSys *s, const double x[PLANT_NX], double xdot[PLANT_NX], VehOut *out)
{
    double T_cap[4];
    hyd_brake_torque(&s->hp, x + PLANT_IX_HYD, T_cap);
    veh_rhs(&s->vp, &s->vd, &s->tire, &s->vin, s->locked, T_cap, x, xdot, out);
    hyd_rhs(&s->hp, s->p_master, s->target_in, s->target_out, x + PLANT_IX_HYD, xdot + PLANT_IX_HYD);
}

void plant_initial_state(PlantSys *s, double v0)
{
    int i;
    veh_initial_state(&s->vp, &s->vd, v0, s->x);
    hyd_init_states(&s->hp, s->x + PLANT_IX_HYD);
    for (i = 0; i < 4; i++) s->locked[i] = !(s->x[VX_OM0 + i] > 0.0);
    s->need_reinit = 1;
}

int plant_fix_modes(PlantSys *s)
{
    double xdot[PLANT_NX];
    VehOut out;
    int i, changed = 0;
    plant_rhs(s, s->x, xdot, &out);
    for (i = 0; i < 4; i++) {
        if (s->locked[i] && out.unlock[i] > 0.0) {
            s->locked[i] = 0;
            changed++;
        } else if (!s->locked[i] && !(s->x[VX_OM0 + i] > 0.0) && out.unlock[i] <= 0.0) {
            s->locked[i] = 1;
            s->x[VX_OM0 + i] = 0.0;
            changed++;
        }
    }
    return changed;
}

void ps_request_reinit(PlantSys *s) { s->need_reinit = 1; }

/* ---- CVODE callbacks ------------------------------------------------------ */

/* Full hydraulic state at time t from the CVODE vector and the exact valve lag. */
static void hyd_state_at(const PlantSys *s, double t, const double *y, double xh[HYD_NSTATES])
{
    int i;
    const double ein = exp(-(t - s->tv0) / s->hp.tau_in);
    const double eout = s->hp.tau_out == s->hp.tau_in ? ein : exp(-(t - s->tv0) / s->hp.tau_out);
    for (i = 0; i < 4; i++) {
        xh[HYD_IX_P(i)] = y[IY_P(i)];
        xh[HYD_IX_XIN(i)] = s->target_in[i] + (s->xv0[i] - s->target_in[i]) * ein;
        xh[HYD_IX_XOUT(i)] = s->target_out[i] + (s->xv0[4 + i] - s->target_out[i]) * eout;
    }
    xh[HYD_IX_VACC(0)] = y[IY_V(0)];
    xh[HYD_IX_VACC(1)] = y[IY_V(1)];
}

static void pack(const double x[PLANT_NX], double *y)
{
    int i;
    memcpy(y, x, sizeof(double) * VEH_NSTATES);
    for (i = 0; i < 4; i++) y[IY_P(i)] = x[PLANT_IX_HYD + HYD_IX_P(i)];
    y[IY_V(0)] = x[PLANT_IX_HYD + HYD_IX_VACC(0)];
    y[IY_V(1)] = x[PLANT_IX_HYD + HYD_IX_VACC(1)];
}

static void unpack(const PlantSys *s, double t, const double *y, double x[PLANT_NX])
{
    memcpy(x, y, sizeof(double) * VEH_NSTATES);
    hyd_state_at(s, t, y, x + PLANT_IX_HYD);
}

/* Starts a valve segment at s->t with the current openings. */
static void start_segment(PlantSys *s)
{
    int i;
    s->tv0 = s->t;
    for (i = 0; i < 4; i++) {
        s->xv0[i] = s->x[PLANT_IX_HYD + HYD_IX_XIN(i)];
        s->xv0[4 + i] = s->x[PLANT_IX_HYD + HYD_IX_XOUT(i)];
    }
}

static void rhs_y(const PlantSys *s, double t, const double *y, double *f)
{
    double xh[HYD_NSTATES], fh[HYD_NSTATES], T_cap[4];
    int i;
    hyd_state_at(s, t, y, xh);
    hyd_brake_torque(&s->hp, xh, T_cap);
    veh_rhs(&s->vp, &s->vd, &s->tire, &s->vin, s->locked, T_cap, y, f, NULL);
    hyd_rhs(&s->hp, s->p_master, s->target_in, s->target_out, xh, fh);
    for (i = 0; i < 4; i++) f[IY_P(i)] = fh[HYD_IX_P(i)];
    f[IY_V(0)] = fh[HYD_IX_VACC(0)];
    f[IY_V(1)] = fh[HYD_IX_VACC(1)];
}

static int cv_rhs(sunrealtype t, N_Vector y, N_Vector ydot, void *ud)
{
    PlantSolver *ps = (PlantSolver *)ud;
    double *f = N_VGetArrayPointer(ydot);
    int i;
    rhs_y(ps->sys, t, N_VGetArrayPointer(y), f);
    for (i = 0; i < PLANT_NY; i++)
        if (!isfinite(f[i])) return 1; /* recoverable: CVODE retries with a smaller step */
    return 0;
}

/* Lock: omega of a rolling wheel reaches 0. Unlock: the torque that would turn a
 * locked wheel forward exceeds the brake capacity. */
static int cv_roots(sunrealtype t, N_Vector y, sunrealtype *g, void *ud)
{
    PlantSolver *ps = (PlantSolver *)ud;
    const PlantSys *s = ps->sys;
    const double *x = N_VGetArrayPointer(y);
    int i;
    (void)t;
    for (i = 0; i < 4; i++) {
        if (s->locked[i]) {
            double T_cap = hyd_brake_gain(&s->hp, i) * (x[IY_P(i)] > 0.0 ? x[IY_P(i)] : 0.0);
            g[i] = veh_unlock_margin(&s->vp, &s->vd, &s->tire, &s->vin, T_cap, x, i);
        } else {
            g[i] = x[VX_OM0 + i];
        }
    }
    return 0;
}

/* Dense Jacobian: forward differences over the vehicle columns (skipping X, Y
 * and s, on which nothing depends), the hydraulic block from the exact
 * hyd_jacobian, and the brake-torque coupling of the pressures into the wheels. */
static int cv_jac(sunrealtype t, N_Vector y, N_Vector fy, SUNMatrix J, void *ud, N_Vector t1, N_Vector t2,
                  N_Vector t3)
{
    static const int hy[6] = {HYD_IX_P(0), HYD_IX_P(1), HYD_IX_P(2), HYD_IX_P(3), HYD_IX_VACC(0), HYD_IX_VACC(1)};
    PlantSolver *ps = (PlantSolver *)ud;
    const PlantSys *s = ps->sys;
    const double *x = N_VGetArrayPointer(y);
    const double *f0 = N_VGetArrayPointer(fy);
    double *xw = ps->fd_x, *fw = ps->fd_f;
    double hj[HYD_NSTATES * HYD_NSTATES], xh[HYD_NSTATES], T_cap[4];
    VehWheel base[4];
    const double srur = 1.4901161193847656e-08; /* sqrt(DBL_EPSILON) */
    const int *pos = ps->pos; /* J is stored in the LU order (see LU_ORDER) */
    int j, i;
    (void)t1;
    (void)t2;
    (void)t3;
    SUNMatZero(J);
    memcpy(xw, x, sizeof(double) * PLANT_NY);
    hyd_state_at(s, t, x, xh);
    hyd_brake_torque(&s->hp, xh, T_cap);
    /* the tyres at the base point, reused for the columns that do not touch them */
    veh_rhs_ex(&s->vp, &s->vd, &s->tire, &s->vin, s->locked, T_cap, x, fw, NULL, NULL, 0u, base);
    ps->n_fd_rhs++;
    for (j = 0; j < VEH_NSTATES; j++) {
        double *col = SUNDenseMatrix_Column(J, pos[j]);
        double inc, xj = x[j];
        unsigned keep = 0xFu; /* wheels whose tyre this column leaves unchanged */
        if (j == VX_X || j == VX_Y || j == VX_S) continue;
        if (j == VX_VX || j == VX_VY || j == VX_R) keep = 0u;
        else if (j >= VX_ZU0) keep = 0xFu & ~(1u << ((j - VX_ZU0) % 4));
        inc = srur * fmax(fabs(xj), ps->nom[j]);
        xw[j] = xj + inc;
        inc = xw[j] - xj;
        veh_rhs_ex(&s->vp, &s->vd, &s->tire, &s->vin, s->locked, T_cap, xw, fw, NULL, base, keep, NULL);
        ps->n_fd_rhs++;
        for (i = 0; i < VEH_NSTATES; i++) col[pos[i]] = (fw[i] - f0[i]) / inc; /* hydraulics ignore the vehicle */
        xw[j] = xj;
    }
    hyd_jacobian(&s->hp, s->p_master, xh, hj);
    for (j = 0; j < 6; j++) {
        double *col = SUNDenseMatrix_Column(J, pos[VEH_NSTATES + j]);
        for (i = 0; i < 6; i++) col[pos[VEH_NSTATES + i]] = hj[hy[i] * HYD_NSTATES + hy[j]];
    }
    for (i = 0; i < 4; i++) {
        if (!s->locked[i] && x[IY_P(i)] > 0.0)
            SUNDenseMatrix_Column(J, pos[IY_P(i)])[pos[VX_OM0 + i]] = -hyd_brake_gain(&s->hp, i) / s->vd.J[i];
    }
    return 0;
}

static void on_error(int code, const char *function, const char *msg, void *data)
{
    PlantSolver *ps = (PlantSolver *)data;
    snprintf(ps->msg, sizeof ps->msg, "CVODE %s (%d): %s", function ? function : "", code, msg ? msg : "");
}

/* ---- optimised kernels ----------------------------------------------------
 * Debian's static SUNDIALS libraries are compiled without optimisation (-O0),
 * which made the dense LU, the matrix copies and the vector operations most of
 * the cost of a step. The same algorithms (LU with partial pivoting as in
 * SUNDlsMat_denseGETRF/GETRS, element-wise vector operations) are installed
 * here into the ops tables of the serial vectors, the dense matrix and the
 * dense linear solver, which the SUNDIALS API allows (clones inherit them).
 * With the structured Jacobian the dense LU is replaced by a block-elimination
 * linear solver of our own (a custom SUNLinearSolver, see below). */

/* Short vector and matrix loops are the hot spots: let GCC vectorise them whatever the
 * global -O level. */
#if defined(__GNUC__) && !defined(__clang__)
#define HOT_LOOPS __attribute__((optimize("O3")))
/* element-wise loops: z may be x or y (in place), which is safe index by index */
#define IVDEP _Pragma("GCC ivdep")
#else
#define HOT_LOOPS
#define IVDEP
#endif

HOT_LOOPS static void k_linearsum(sunrealtype a, N_Vector x, sunrealtype b, N_Vector y, N_Vector z)
{
    sunindextype i, n = NV_LENGTH_S(x);
    const sunrealtype *xd = NV_DATA_S(x), *yd = NV_DATA_S(y);
    sunrealtype *zd = NV_DATA_S(z);
    IVDEP
    for (i = 0; i < n; i++) zd[i] = a * xd[i] + b * yd[i];
}
HOT_LOOPS static void k_const(sunrealtype c, N_Vector z)
{
    sunindextype i, n = NV_LENGTH_S(z);
    sunrealtype *zd = NV_DATA_S(z);
    IVDEP
    for (i = 0; i < n; i++) zd[i] = c;
}
HOT_LOOPS static void k_prod(N_Vector x, N_Vector y, N_Vector z)
{
    sunindextype i, n = NV_LENGTH_S(x);
    const sunrealtype *xd = NV_DATA_S(x), *yd = NV_DATA_S(y);
    sunrealtype *zd = NV_DATA_S(z);
    IVDEP
    for (i = 0; i < n; i++) zd[i] = xd[i] * yd[i];
}
HOT_LOOPS static void k_div(N_Vector x, N_Vector y, N_Vector z)
{
    sunindextype i, n = NV_LENGTH_S(x);
    const sunrealtype *xd = NV_DATA_S(x), *yd = NV_DATA_S(y);
    sunrealtype *zd = NV_DATA_S(z);
    IVDEP
    for (i = 0; i < n; i++) zd[i] = xd[i] / yd[i];
}
HOT_LOOPS static void k_scale(sunrealtype c, N_Vector x, N_Vector z)
{
    sunindextype i, n = NV_LENGTH_S(x);
    const sunrealtype *xd = NV_DATA_S(x);
    sunrealtype *zd = NV_DATA_S(z);
    IVDEP
    for (i = 0; i < n; i++) zd[i] = c * xd[i];
}
HOT_LOOPS static void k_abs(N_Vector x, N_Vector z)
{
    sunindextype i, n = NV_LENGTH_S(x);
    const sunrealtype *xd = NV_DATA_S(x);
    sunrealtype *zd = NV_DATA_S(z);
    IVDEP
    for (i = 0; i < n; i++) zd[i] = fabs(xd[i]);
}
HOT_LOOPS static void k_inv(N_Vector x, N_Vector z)
{
    sunindextype i, n = NV_LENGTH_S(x);
    const sunrealtype *xd = NV_DATA_S(x);
    sunrealtype *zd = NV_DATA_S(z);
    IVDEP
    for (i = 0; i < n; i++) zd[i] = 1.0 / xd[i];
}
HOT_LOOPS static void k_addconst(N_Vector x, sunrealtype b, N_Vector z)
{
    sunindextype i, n = NV_LENGTH_S(x);
    const sunrealtype *xd = NV_DATA_S(x);
    sunrealtype *zd = NV_DATA_S(z);
    IVDEP
    for (i = 0; i < n; i++) zd[i] = xd[i] + b;
}
HOT_LOOPS static sunrealtype k_wsqrsumlocal(N_Vector x, N_Vector w)
{
    sunindextype i, n = NV_LENGTH_S(x);
    const sunrealtype *xd = NV_DATA_S(x), *wd = NV_DATA_S(w);
    sunrealtype sum = 0.0;
    for (i = 0; i < n; i++) {
        sunrealtype p = xd[i] * wd[i];
        sum += p * p;
    }
    return sum;
}
static sunrealtype k_wrmsnorm(N_Vector x, N_Vector w)
{
    return sqrt(k_wsqrsumlocal(x, w) / (sunrealtype)NV_LENGTH_S(x));
}
HOT_LOOPS static sunrealtype k_maxnorm(N_Vector x)
{
    sunindextype i, n = NV_LENGTH_S(x);
    const sunrealtype *xd = NV_DATA_S(x);
    sunrealtype m = 0.0;
    for (i = 0; i < n; i++)
        if (fabs(xd[i]) > m) m = fabs(xd[i]);
    return m;
}
HOT_LOOPS static int k_linearcombination(int nv, sunrealtype *c, N_Vector *X, N_Vector z)
{
    sunindextype i, n = NV_LENGTH_S(z);
    sunrealtype *zd = NV_DATA_S(z);
    int k;
    if (nv < 1) return -1;
    if (X[0] == z) {
        if (c[0] != 1.0) {
            IVDEP
            for (i = 0; i < n; i++) zd[i] *= c[0];
        }
    } else {
        const sunrealtype *xd = NV_DATA_S(X[0]);
        IVDEP
        for (i = 0; i < n; i++) zd[i] = c[0] * xd[i];
    }
    for (k = 1; k < nv; k++) {
        const sunrealtype *xd = NV_DATA_S(X[k]);
        sunrealtype ck = c[k];
        IVDEP
        for (i = 0; i < n; i++) zd[i] += ck * xd[i];
    }
    return 0;
}
HOT_LOOPS static int k_scaleaddmulti(int nv, sunrealtype *a, N_Vector x, N_Vector *Y, N_Vector *Z)
{
    sunindextype i, n = NV_LENGTH_S(x);
    const sunrealtype *xd = NV_DATA_S(x);
    int k;
    for (k = 0; k < nv; k++) {
        const sunrealtype *yd = NV_DATA_S(Y[k]);
        sunrealtype *zd = NV_DATA_S(Z[k]);
        sunrealtype ak = a[k];
        IVDEP
        for (i = 0; i < n; i++) zd[i] = ak * xd[i] + yd[i];
    }
    return 0;
}

static void install_vector_kernels(N_Vector v)
{
    v->ops->nvlinearsum = k_linearsum;
    v->ops->nvconst = k_const;
    v->ops->nvprod = k_prod;
    v->ops->nvdiv = k_div;
    v->ops->nvscale = k_scale;
    v->ops->nvabs = k_abs;
    v->ops->nvinv = k_inv;
    v->ops->nvaddconst = k_addconst;
    v->ops->nvwrmsnorm = k_wrmsnorm;
    v->ops->nvwsqrsumlocal = k_wsqrsumlocal;
    v->ops->nvmaxnorm = k_maxnorm;
    v->ops->nvlinearcombination = k_linearcombination;
    v->ops->nvscaleaddmulti = k_scaleaddmulti;
}

static int k_mat_copy(SUNMatrix A, SUNMatrix B)
{
    memcpy(SM_DATA_D(B), SM_DATA_D(A), sizeof(sunrealtype) * (size_t)SM_LDATA_D(A));
    return 0;
}
static int k_mat_zero(SUNMatrix A)
{
    memset(SM_DATA_D(A), 0, sizeof(sunrealtype) * (size_t)SM_LDATA_D(A));
    return 0;
}
HOT_LOOPS static int k_mat_scaleaddi(sunrealtype c, SUNMatrix A)
{
    sunindextype i, n = SM_COLUMNS_D(A), m = SM_ROWS_D(A), ld = SM_LDATA_D(A);
    sunrealtype *a = SM_DATA_D(A);
    for (i = 0; i < ld; i++) a[i] *= c;
    for (i = 0; i < n && i < m; i++) a[i * m + i] += 1.0;
    return 0;
}

/* cj -= f * ck over [lo, n): two different columns, never aliased */
HOT_LOOPS static void k_axpy(sunrealtype *restrict cj, const sunrealtype *restrict ck, sunrealtype f,
                             sunindextype lo, sunindextype n)
{
    sunindextype i;
    for (i = lo; i < n; i++) cj[i] -= f * ck[i];
}

static inline int lu_factor(double *a, int n, int *piv);

/* LU with partial pivoting, column-major, as SUNDlsMat_denseGETRF. 0 or k+1 at a zero pivot. */
static sunindextype k_getrf(sunrealtype *a, sunindextype n, sunindextype *piv)
{
    int p[PLANT_NX], i, r;
    if (n > PLANT_NX) return 1; /* cannot happen: the matrix is the solver's, of at most PLANT_NX states */
    r = lu_factor(a, (int)n, p);
    for (i = 0; i < (r ? r : (int)n); i++) piv[i] = p[i]; /* a zero pivot at k leaves the rest unset */
    return r;
}

HOT_LOOPS static void k_getrs(const sunrealtype *a, sunindextype n, const sunindextype *piv, sunrealtype *b)
{
    sunindextype k;
    for (k = 0; k < n; k++) {
        sunindextype l = piv[k];
        if (l != k) {
            sunrealtype tmp = b[k];
            b[k] = b[l];
            b[l] = tmp;
        }
    }
    for (k = 0; k < n - 1; k++) {
        const sunrealtype *ck = a + k * n;
        sunrealtype bk = b[k];
        if (bk != 0.0) k_axpy(b, ck, bk, k + 1, n);
    }
    for (k = n - 1; k >= 0; k--) {
        const sunrealtype *ck = a + k * n;
        sunrealtype bk;
        b[k] /= ck[k];
        bk = b[k];
        if (bk != 0.0) k_axpy(b, ck, bk, 0, k);
    }
}

static int k_ls_setup(SUNLinearSolver S, SUNMatrix A)
{
    SUNLinearSolverContent_Dense c = (SUNLinearSolverContent_Dense)S->content;
    c->last_flag = k_getrf(SM_DATA_D(A), SM_COLUMNS_D(A), c->pivots);
    return c->last_flag > 0 ? SUNLS_LUFACT_FAIL : SUNLS_SUCCESS;
}

static int k_ls_solve(SUNLinearSolver S, SUNMatrix A, N_Vector x, N_Vector b, sunrealtype tol)
{
    SUNLinearSolverContent_Dense c = (SUNLinearSolverContent_Dense)S->content;
    (void)tol;
    if (x != b) memcpy(NV_DATA_S(x), NV_DATA_S(b), sizeof(sunrealtype) * (size_t)NV_LENGTH_S(b));
    k_getrs(SM_DATA_D(A), SM_COLUMNS_D(A), c->pivots, NV_DATA_S(x));
    c->last_flag = SUNLS_SUCCESS;
    return SUNLS_SUCCESS;
}

/* ---- block solver of the Newton matrix -----------------------------------
 * In LU_ORDER, M = I - gamma J has the structure
 *     [ Kk  0   0   Kc ]   kinematics: x, y, s, psi (nothing depends on x, y, s)
 *     [ 0   A0  0   B0 ]   front axle: its wheels, slips, ride, calipers, accumulator
 *     [ 0   0   A1  B1 ]   rear axle
 *     [ 0   D0  D1  C  ]   core: v_x, v_y, yaw rate, sprung-mass ride
 * (an axle's rows never see the other axle or the kinematics; the core rows never see
 * the kinematics). Block elimination inverts A0, A1 through their own block structure
 * (axle_setup below; a dense 13 x 13 LU when an axle block leaves it), forms W = A^-1 B and
 * the Schur complement S = C - D0 W0 - D1 W1 (9 x 9, LU with partial pivoting, then
 * inverted) and inverts the kinematic block Kk (4 x 4): a small fraction of the dense LU's
 * flops, and the solves are small products over the non-zero blocks only. The entries outside the
 * blocks are exact zeros of the Jacobian (cv_jac computes every column from the same
 * arithmetic as the RHS, so the unaffected rows difference to 0; checked over the ABS
 * benchmark), so this is the same linear system as the dense LU
 * solves, with pivoting restricted to within the diagonal blocks (which are diagonally
 * dominant for small gamma: M -> I); a zero pivot is reported as a recoverable failure
 * and CVODE retries with a smaller step. */

/* Copies the (r0.., c0..) sub-block of the n x n column-major a into b (rows x cols). */
static void blk_get(const double *a, int r0, int c0, int rows, int cols, double *b)
{
    int i, j;
    for (j = 0; j < cols; j++) {
        const double *col = a + (size_t)(c0 + j) * PLANT_NY + r0;
        for (i = 0; i < rows; i++) b[j * rows + i] = col[i];
    }
}

/* y (+)= s M x, M rows x cols column-major; fixed small sizes, inlined so that GCC unrolls
 * and vectorises each instance. */
static inline void mv_acc(double *restrict y, const double *restrict M, const double *restrict x, int rows,
                          int cols, double s, int overwrite)
{
    int i, j;
    if (overwrite)
        for (i = 0; i < rows; i++) y[i] = 0.0;
    for (j = 0; j < cols; j++) {
        const double f = s * x[j];
        const double *mj = M + j * rows;
        for (i = 0; i < rows; i++) y[i] += mj[i] * f;
    }
}

/* LU with partial pivoting of the n x n column-major a in place (as k_getrf, inlined for
 * the fixed block sizes). 0, or k + 1 at a zero pivot. */
static inline int lu_factor(double *a, int n, int *piv)
{
    int i, j, k;
    for (k = 0; k < n; k++) {
        double *ck = a + k * n, big = fabs(ck[k]), inv;
        int l = k;
        for (i = k + 1; i < n; i++)
            if (fabs(ck[i]) > big) {
                big = fabs(ck[i]);
                l = i;
            }
        piv[k] = l;
        if (ck[l] == 0.0) return k + 1;
        if (l != k)
            for (j = 0; j < n; j++) {
                double *cj = a + j * n, tmp = cj[l];
                cj[l] = cj[k];
                cj[k] = tmp;
            }
        inv = 1.0 / ck[k];
        for (i = k + 1; i < n; i++) ck[i] *= inv;
        for (j = k + 1; j < n; j++) {
            double *cj = a + j * n;
            const double f = cj[k];
            if (f != 0.0)
                for (i = k + 1; i < n; i++) cj[i] -= f * ck[i];
        }
    }
    return 0;
}

/* b := a^-1 b for nrhs columns of length n, with the factors of lu_factor. */
static inline void lu_solve(const double *a, int n, const int *piv, double *b, int nrhs)
{
    int c, i, k;
    for (c = 0; c < nrhs; c++) {
        double *x = b + c * n;
        for (k = 0; k < n; k++)
            if (piv[k] != k) {
                const double tmp = x[k];
                x[k] = x[piv[k]];
                x[piv[k]] = tmp;
            }
        for (k = 0; k < n - 1; k++) {
            const double *ck = a + k * n;
            const double xk = x[k];
            if (xk != 0.0)
                for (i = k + 1; i < n; i++) x[i] -= ck[i] * xk;
        }
        for (k = n - 1; k >= 0; k--) {
            const double *ck = a + k * n;
            double xk;
            x[k] /= ck[k];
            xk = x[k];
            if (xk != 0.0)
                for (i = 0; i < k; i++) x[i] -= ck[i] * xk;
        }
    }
}

/* Inside an axle block A_b (order Z | W_left | W_right | H of AX_*), the unsprung rows see
 * only Z, the hydraulic rows only H, and a wheel's rows Z, H and that wheel: A_b is block
 * lower triangular after Z and H, so A_b^-1 is four small inverses (4, 3, 3, 3) and two
 * coupling products instead of a 13 x 13 LU. axle_setup checks that every entry this
 * ignores is an exact zero of the matrix at hand and otherwise keeps the dense LU of A_b;
 * either way the linear system solved is the same. */
static int axle_is_structured(const double *a)
{
    int i, j;
    for (j = 0; j < BLK_AX; j++)
        for (i = 0; i < BLK_AX; i++) {
            const int ri = i < AX_OW(0) ? 0 : i < AX_OW(1) ? 1 : i < AX_OH ? 2 : 3;
            const int cj = j < AX_OW(0) ? 0 : j < AX_OW(1) ? 1 : j < AX_OH ? 2 : 3;
            /* allowed: own sub-block; wheel rows (1, 2) in Z and H columns (0, 3) */
            const int ok = ri == cj || ((ri == 1 || ri == 2) && (cj == 0 || cj == 3));
            if (!ok && a[j * BLK_AX + i] != 0.0) return 0;
        }
    return 1;
}

/* inv = A^-1 from the factors of lu_factor */
static void lu_inverse(const double *lu, int n, const int *piv, double *inv)
{
    int i, j;
    for (j = 0; j < n; j++)
        for (i = 0; i < n; i++) inv[j * n + i] = i == j ? 1.0 : 0.0;
    lu_solve(lu, n, piv, inv, n);
}

/* The n x n diagonal sub-block at (o, o) of the axle block a, inverted into inv (LU with
 * partial pivoting, once per setup; every solve is then branch-free small products).
 * 0, or k + 1 at a zero pivot. */
static int sub_inverse(const double *a, int o, int n, double *inv)
{
    double lu[AX_NZ * AX_NZ];
    int piv[AX_NZ], i, j, k;
    for (j = 0; j < n; j++)
        for (i = 0; i < n; i++) lu[j * n + i] = a[(o + j) * BLK_AX + o + i];
    if ((k = lu_factor(lu, n, piv)) != 0) return k;
    lu_inverse(lu, n, piv, inv);
    return 0;
}

/* 0, or 1 + the axle-local index of a zero pivot */
static int axle_setup(PlantSolver *ps, int b)
{
    const double *a = ps->a_ax[b];
    int side, k;
    ps->ax_structured[b] = axle_is_structured(a);
    if (!ps->ax_structured[b]) {
        memcpy(ps->lu_ax[b], a, sizeof ps->lu_ax[b]);
        return lu_factor(ps->lu_ax[b], BLK_AX, ps->piv_ax[b]);
    }
    if ((k = sub_inverse(a, AX_OZ, AX_NZ, ps->inv_z[b])) != 0) return AX_OZ + k;
    if ((k = sub_inverse(a, AX_OH, AX_NH, ps->inv_h[b])) != 0) return AX_OH + k;
    for (side = 0; side < 2; side++)
        if ((k = sub_inverse(a, AX_OW(side), AX_NW, ps->inv_w[b][side])) != 0) return AX_OW(side) + k;
    return 0;
}

/* y = M x for a small n x m column-major M */
static inline void small_mv(const double *restrict M, const double *restrict x, double *restrict y, int n, int m)
{
    int i, j;
    for (i = 0; i < n; i++) y[i] = 0.0;
    for (j = 0; j < m; j++)
        for (i = 0; i < n; i++) y[i] += M[j * n + i] * x[j];
}

/* x := A_b^-1 x for nrhs columns of length BLK_AX */
HOT_LOOPS static void axle_solve(const PlantSolver *ps, int b, double *x, int nrhs)
{
    const double *a = ps->a_ax[b];
    int c, side, i, j;
    if (!ps->ax_structured[b]) {
        lu_solve(ps->lu_ax[b], BLK_AX, ps->piv_ax[b], x, nrhs);
        return;
    }
    for (c = 0; c < nrhs; c++, x += BLK_AX) {
        double r[AX_NZ];
        memcpy(r, x + AX_OZ, sizeof(double) * AX_NZ);
        small_mv(ps->inv_z[b], r, x + AX_OZ, AX_NZ, AX_NZ);
        memcpy(r, x + AX_OH, sizeof(double) * AX_NH);
        small_mv(ps->inv_h[b], r, x + AX_OH, AX_NH, AX_NH);
        for (side = 0; side < 2; side++) {
            double *xw = x + AX_OW(side);
            for (i = 0; i < AX_NW; i++) r[i] = xw[i];
            for (j = 0; j < AX_NZ; j++) {
                const double *col = a + (AX_OZ + j) * BLK_AX + AX_OW(side);
                for (i = 0; i < AX_NW; i++) r[i] -= col[i] * x[AX_OZ + j];
            }
            for (j = 0; j < AX_NH; j++) {
                const double *col = a + (AX_OH + j) * BLK_AX + AX_OW(side);
                for (i = 0; i < AX_NW; i++) r[i] -= col[i] * x[AX_OH + j];
            }
            small_mv(ps->inv_w[b][side], r, xw, AX_NW, AX_NW);
        }
    }
}

HOT_LOOPS static int k_block_setup(SUNLinearSolver S, SUNMatrix A)
{
    PlantSolver *ps = (PlantSolver *)S->content;
    const double *a = SM_DATA_D(A);
    double *sc = ps->lu_core;
    int b, j;
    ps->ls_flag = 0;
    blk_get(a, BLK_OFF_CORE, BLK_OFF_CORE, BLK_CORE, BLK_CORE, sc);
    for (b = 0; b < 2; b++) {
        const int o = BLK_OFF_AX(b);
        double *w = ps->w_ax[b], *d = ps->d_ax[b];
        int i, nd = 0;
        blk_get(a, o, o, BLK_AX, BLK_AX, ps->a_ax[b]);
        if ((ps->ls_flag = axle_setup(ps, b)) != 0) {
            ps->ls_flag += o;
            return SUNLS_LUFACT_FAIL;
        }
        blk_get(a, o, BLK_OFF_CORE, BLK_AX, BLK_CORE, w);
        axle_solve(ps, b, w, BLK_CORE);
        blk_get(a, BLK_OFF_CORE, o, BLK_CORE, BLK_AX, d);
        for (j = 0; j < BLK_CORE; j++) mv_acc(sc + j * BLK_CORE, d, w + j * BLK_AX, BLK_CORE, BLK_AX, -1.0, 0);
        /* the core rows see few axle states (tyre slips and the unsprung masses) */
        for (j = 0; j < BLK_AX; j++) {
            for (i = 0; i < BLK_CORE && d[j * BLK_CORE + i] == 0.0; i++) {}
            if (i < BLK_CORE) ps->d_cols[b][nd++] = j;
        }
        ps->n_dcols[b] = nd;
    }
    if ((ps->ls_flag = lu_factor(sc, BLK_CORE, ps->piv_core)) != 0) {
        ps->ls_flag += BLK_OFF_CORE;
        return SUNLS_LUFACT_FAIL;
    }
    lu_inverse(sc, BLK_CORE, ps->piv_core, ps->inv_core);
    blk_get(a, 0, BLK_OFF_CORE, BLK_KIN, BLK_CORE, ps->kc);
    blk_get(a, 0, 0, BLK_KIN, BLK_KIN, ps->lu_kin);
    if ((ps->ls_flag = lu_factor(ps->lu_kin, BLK_KIN, ps->piv_kin)) != 0) return SUNLS_LUFACT_FAIL;
    lu_inverse(ps->lu_kin, BLK_KIN, ps->piv_kin, ps->inv_kin);
    return SUNLS_SUCCESS;
}

HOT_LOOPS static int k_block_solve(SUNLinearSolver S, SUNMatrix A, N_Vector x, N_Vector bv, sunrealtype tol)
{
    PlantSolver *ps = (PlantSolver *)S->content;
    const double *bd = NV_DATA_S(bv);
    double *xd = NV_DATA_S(x), w[PLANT_NY], r[BLK_CORE];
    double *xc = w + BLK_OFF_CORE;
    int b, i;
    (void)A;
    (void)tol;
    for (i = 0; i < PLANT_NY; i++) w[i] = bd[LU_ORDER[i]];
    /* y_b = A_b^-1 r_b, r_c -= D_b y_b, x_c = S^-1 r_c, x_b = y_b - W_b x_c */
    for (b = 0; b < 2; b++) {
        const double *y = w + BLK_OFF_AX(b);
        int k;
        axle_solve(ps, b, w + BLK_OFF_AX(b), 1);
        for (k = 0; k < ps->n_dcols[b]; k++) {
            const int j = ps->d_cols[b][k];
            const double *dj = ps->d_ax[b] + j * BLK_CORE, f = y[j];
            for (i = 0; i < BLK_CORE; i++) xc[i] -= dj[i] * f;
        }
    }
    memcpy(r, xc, sizeof r);
    small_mv(ps->inv_core, r, xc, BLK_CORE, BLK_CORE);
    for (b = 0; b < 2; b++) mv_acc(w + BLK_OFF_AX(b), ps->w_ax[b], xc, BLK_AX, BLK_CORE, -1.0, 0);
    /* kinematics: x_k = Kk^-1 (r_k - Kc x_c) */
    mv_acc(w, ps->kc, xc, BLK_KIN, BLK_CORE, -1.0, 0);
    memcpy(r, w, sizeof(double) * BLK_KIN);
    small_mv(ps->inv_kin, r, w, BLK_KIN, BLK_KIN);
    for (i = 0; i < PLANT_NY; i++) xd[LU_ORDER[i]] = w[i];
    ps->ls_flag = SUNLS_SUCCESS;
    return SUNLS_SUCCESS;
}

static SUNLinearSolver_Type k_block_type(SUNLinearSolver S)
{
    (void)S;
    return SUNLINEARSOLVER_DIRECT;
}
static SUNLinearSolver_ID k_block_id(SUNLinearSolver S)
{
    (void)S;
    return SUNLINEARSOLVER_CUSTOM;
}
static int k_block_init(SUNLinearSolver S)
{
    ((PlantSolver *)S->content)->ls_flag = 0;
    return SUNLS_SUCCESS;
}
static sunindextype k_block_lastflag(SUNLinearSolver S) { return ((PlantSolver *)S->content)->ls_flag; }
static int k_block_free(SUNLinearSolver S)
{
    if (S) {
        S->content = NULL; /* the PlantSolver is not ours */
        SUNLinSolFreeEmpty(S);
    }
    return 0;
}

static SUNLinearSolver new_block_solver(PlantSolver *ps)
{
    SUNLinearSolver S = SUNLinSolNewEmpty(ps->ctx);
    if (!S) return NULL;
    S->content = ps;
    S->ops->gettype = k_block_type;
    S->ops->getid = k_block_id;
    S->ops->initialize = k_block_init;
    S->ops->setup = k_block_setup;
    S->ops->solve = k_block_solve;
    S->ops->lastflag = k_block_lastflag;
    S->ops->free = k_block_free;
    return S;
}

static SUNMatrix k_mat_clone(SUNMatrix A);

static void install_mat_ops(SUNMatrix A)
{
    A->ops->copy = k_mat_copy;
    A->ops->zero = k_mat_zero;
    A->ops->scaleaddi = k_mat_scaleaddi;
    A->ops->clone = k_mat_clone;
}

/* CVODE's saved Jacobian is a clone of A: give it the same kernels. */
static SUNMatrix k_mat_clone(SUNMatrix A)
{
    SUNMatrix B = SUNDenseMatrix(SM_ROWS_D(A), SM_COLUMNS_D(A), A->sunctx);
    if (B) install_mat_ops(B);
    return B;
}

static void install_matrix_kernels(SUNMatrix A, SUNLinearSolver LS)
{
    install_mat_ops(A);
    LS->ops->setup = k_ls_setup;
    LS->ops->solve = k_ls_solve;
}

/* With the block solver only the block pattern of the Newton matrix is ever read (see
 * k_block_setup), so CVODE's copies of the saved Jacobian and its M = I - gamma J touch only
 * those entries: the kinematic columns' kinematic rows, an axle column's own axle and core
 * rows, every row of a core column. */
static void blk_col_ranges(int j, int r[4])
{
    if (j < BLK_KIN) {
        r[0] = 0, r[1] = BLK_KIN, r[2] = r[3] = 0;
    } else if (j < BLK_OFF_CORE) {
        const int o = j < BLK_OFF_AX(1) ? BLK_OFF_AX(0) : BLK_OFF_AX(1);
        r[0] = o, r[1] = o + BLK_AX, r[2] = BLK_OFF_CORE, r[3] = PLANT_NY;
    } else {
        r[0] = 0, r[1] = PLANT_NY, r[2] = r[3] = 0;
    }
}

HOT_LOOPS static int k_blk_mat_copy(SUNMatrix A, SUNMatrix B)
{
    const sunrealtype *a = SM_DATA_D(A);
    sunrealtype *b = SM_DATA_D(B);
    int j, i, r[4];
    for (j = 0; j < PLANT_NY; j++) {
        const sunrealtype *aj = a + j * PLANT_NY;
        sunrealtype *bj = b + j * PLANT_NY;
        blk_col_ranges(j, r);
        for (i = r[0]; i < r[1]; i++) bj[i] = aj[i];
        for (i = r[2]; i < r[3]; i++) bj[i] = aj[i];
    }
    return 0;
}

HOT_LOOPS static int k_blk_mat_scaleaddi(sunrealtype c, SUNMatrix A)
{
    sunrealtype *a = SM_DATA_D(A);
    int j, i, r[4];
    for (j = 0; j < PLANT_NY; j++) {
        sunrealtype *aj = a + j * PLANT_NY;
        blk_col_ranges(j, r);
        for (i = r[0]; i < r[1]; i++) aj[i] *= c;
        for (i = r[2]; i < r[3]; i++) aj[i] *= c;
        aj[j] += 1.0;
    }
    return 0;
}

static SUNMatrix k_blk_mat_clone(SUNMatrix A);

static void install_blk_mat_ops(SUNMatrix A)
{
    A->ops->copy = k_blk_mat_copy;
    A->ops->zero = k_mat_zero; /* entries outside the pattern stay exactly 0 */
    A->ops->scaleaddi = k_blk_mat_scaleaddi;
    A->ops->clone = k_blk_mat_clone;
}

static SUNMatrix k_blk_mat_clone(SUNMatrix A)
{
    SUNMatrix B = SUNDenseMatrix(SM_ROWS_D(A), SM_COLUMNS_D(A), A->sunctx);
    if (B) install_blk_mat_ops(B);
    return B;
}

/* ---- setup / teardown ----------------------------------------------------- */

void ps_free(PlantSolver *ps)
{
    if (!ps) return;
    if (ps->cv) CVodeFree(&ps->cv);
    if (ps->LS) SUNLinSolFree(ps->LS);
    if (ps->A) SUNMatDestroy(ps->A);
    if (ps->y) N_VDestroy(ps->y);
    if (ps->atol) N_VDestroy(ps->atol);
    if (ps->ctx) SUNContext_Free(&ps->ctx);
    ps->cv = NULL;
    ps->LS = NULL;
    ps->A = NULL;
    ps->y = ps->atol = NULL;
    ps->ctx = NULL;
}

void ps_set_stats_base(PlantSolver *ps, const PlantStats *st) { ps->base = *st; }

int ps_setup(PlantSolver *ps, PlantSys *s, const PlantSolverOpts *o, char *err, size_t errlen)
{
    double nom[PLANT_NX];
    double *a;
    int i, flag = 0;
    ps_free(ps);
    memset(ps, 0, sizeof *ps);
    ps->opts = *o;
    ps->sys = s;
    if (compat_context_create(&ps->ctx) != 0) {
        snprintf(err, errlen, "SUNContext_Create failed");
        return -1;
    }
    ps->y = N_VNew_Serial(PLANT_NY, ps->ctx);
    ps->atol = N_VNew_Serial(PLANT_NY, ps->ctx);
    ps->A = SUNDenseMatrix(PLANT_NY, PLANT_NY, ps->ctx);
    ps->cv = CVodeCreate(CV_BDF, ps->ctx);
    if (!ps->y || !ps->atol || !ps->A || !ps->cv) {
        snprintf(err, errlen, "CVODE setup: out of memory");
        ps_free(ps);
        return -1;
    }
    if (o->fast_kernels) {
        install_vector_kernels(ps->y);
        install_vector_kernels(ps->atol);
    }
    if (o->fast_kernels && o->analytic_jac) {
        install_blk_mat_ops(ps->A);
        ps->LS = new_block_solver(ps);
    } else {
        ps->LS = SUNLinSol_Dense(ps->y, ps->A, ps->ctx);
        if (ps->LS && o->fast_kernels) install_matrix_kernels(ps->A, ps->LS);
    }
    ps->eh.fn = on_error;
    ps->eh.data = ps;
    veh_state_nominal(&s->vp, nom);
    hyd_state_nominal(&s->hp, nom + PLANT_IX_HYD);
    pack(nom, ps->nom);
    for (i = 0; i < PLANT_NY; i++) ps->pos[i] = i;
    if (o->fast_kernels && o->analytic_jac)
        for (i = 0; i < PLANT_NY; i++) ps->pos[LU_ORDER[i]] = i;
    a = N_VGetArrayPointer(ps->atol);
    for (i = 0; i < PLANT_NY; i++) a[i] = o->rtol * ps->nom[i];
    pack(s->x, N_VGetArrayPointer(ps->y));
    flag |= compat_install_err_handler(ps->ctx, ps->cv, &ps->eh) != 0;
    flag |= CVodeInit(ps->cv, cv_rhs, s->t, ps->y) != CV_SUCCESS;
    flag |= CVodeSVtolerances(ps->cv, o->rtol, ps->atol) != CV_SUCCESS;
    flag |= CVodeSetUserData(ps->cv, ps) != CV_SUCCESS;
    flag |= !ps->LS || CVodeSetLinearSolver(ps->cv, ps->LS, ps->A) != CV_SUCCESS;
    if (o->analytic_jac) flag |= CVodeSetJacFn(ps->cv, cv_jac) != CV_SUCCESS;
    flag |= CVodeSetMaxNumSteps(ps->cv, o->max_steps) != CV_SUCCESS;
    flag |= CVodeSetMaxHnilWarns(ps->cv, -1) != CV_SUCCESS;
    flag |= CVodeRootInit(ps->cv, 4, cv_roots) != CV_SUCCESS;
    /* The valve commands kink the pressure trajectories every step, so step sizes (and
     * gamma = h l0) vary a lot; refactoring M = I - gamma J only when gamma moved by 80 %
     * (default 30 %) and J every 100 steps at most (default 50; a convergence failure
     * still forces both) halved the factorisations per step for a few more Newton
     * iterations in the ABS benchmark. */
    flag |= CVodeSetDeltaGammaMaxLSetup(ps->cv, 0.8) != CV_SUCCESS;
    flag |= CVodeSetLSetupFrequency(ps->cv, 60) != CV_SUCCESS;
    flag |= CVodeSetJacEvalFrequency(ps->cv, 100) != CV_SUCCESS;
    if (flag) {
        snprintf(err, errlen, "CVODE setup failed%s%s", ps->msg[0] ? ": " : "", ps->msg);
        ps_free(ps);
        return -1;
    }
    s->need_reinit = 1;
    return 0;
}

/* ---- stepping ------------------------------------------------------------- */

static void read_counters(PlantSolver *ps, PlantStats *c)
{
    long v;
    memset(c, 0, sizeof *c);
    if (CVodeGetNumSteps(ps->cv, &v) == CV_SUCCESS) c->n_steps = (int)v;
    if (CVodeGetNumRhsEvals(ps->cv, &v) == CV_SUCCESS) c->n_rhs = (int)v;
    if (CVodeGetNumLinSolvSetups(ps->cv, &v) == CV_SUCCESS) c->n_lsetups = (int)v;
    if (CVodeGetNumNonlinSolvIters(ps->cv, &v) == CV_SUCCESS) c->n_nliters = (int)v;
    if (CVodeGetNumErrTestFails(ps->cv, &v) == CV_SUCCESS) c->n_errfails = (int)v;
    if (CVodeGetNumNonlinSolvConvFails(ps->cv, &v) == CV_SUCCESS) c->n_convfails = (int)v;
    if (CVodeGetNumJacEvals(ps->cv, &v) == CV_SUCCESS) c->n_jac = (int)v;
    /* RHS calls made for the Jacobian (CVODE's or ours) count as RHS evaluations */
    if (CVodeGetNumLinRhsEvals(ps->cv, &v) == CV_SUCCESS) c->n_rhs += (int)v;
    c->n_rhs += (int)ps->n_fd_rhs;
}

static void total_stats(PlantSolver *ps, PlantStats *st)
{
    PlantStats c;
    read_counters(ps, &c);
    st->n_steps = ps->base.n_steps + c.n_steps;
    st->n_rhs = ps->base.n_rhs + c.n_rhs;
    st->n_jac = ps->base.n_jac + c.n_jac;
    st->n_lsetups = ps->base.n_lsetups + c.n_lsetups;
    st->n_nliters = ps->base.n_nliters + c.n_nliters;
    st->n_errfails = ps->base.n_errfails + c.n_errfails;
    st->n_convfails = ps->base.n_convfails + c.n_convfails;
    st->n_reinit = ps->base.n_reinit;
    st->n_roots = ps->base.n_roots;
}

static int reinit(PlantSolver *ps, PlantSys *s)
{
    int i, dir[4];
    total_stats(ps, &ps->base); /* fold in the counters CVodeReInit is about to reset */
    ps->n_fd_rhs = 0;
    ps->base.n_reinit++;
    plant_fix_modes(s);
    pack(s->x, N_VGetArrayPointer(ps->y));
    if (CVodeReInit(ps->cv, s->t, ps->y) != CV_SUCCESS) return -1;
    for (i = 0; i < 4; i++) dir[i] = s->locked[i] ? 1 : -1;
    if (CVodeSetRootDirection(ps->cv, dir) != CV_SUCCESS) return -1;
    s->need_reinit = 0;
    return 0;
}

/* Inputs of this step become the reference for the next step's jump test. */
static void remember_inputs(PlantSys *s)
{
    int i;
    s->vin_ref = s->vin;
    s->p_master_ref = s->p_master;
    for (i = 0; i < 4; i++) s->u_valve_ref[i] = s->u_valve[i];
}

static const char *const YNAMES[PLANT_NY] = {
    "v_x", "v_y", "yaw_rate", "x", "y", "psi", "s", "heave", "pitch", "roll", "heave rate", "pitch rate",
    "roll rate", "zu_fl", "zu_fr", "zu_rl", "zu_rr", "vzu_fl", "vzu_fr", "vzu_rl", "vzu_rr", "omega_fl",
    "omega_fr", "omega_rl", "omega_rr", "kappa_fl", "kappa_fr", "kappa_rl", "kappa_rr", "alpha_fl",
    "alpha_fr", "alpha_rl", "alpha_rr", "p_fl", "p_fr", "p_rl", "p_rr", "V_acc_front", "V_acc_rear"};

/* Names the state with the largest weighted local error (for failure messages). */
static void describe_failure(PlantSolver *ps)
{
    N_Vector ele = N_VClone(ps->y), ewt = N_VClone(ps->y);
    if (ele && ewt && CVodeGetEstLocalErrors(ps->cv, ele) == CV_SUCCESS &&
        CVodeGetErrWeights(ps->cv, ewt) == CV_SUCCESS) {
        const double *e = N_VGetArrayPointer(ele), *w = N_VGetArrayPointer(ewt);
        int i, worst = 0;
        size_t n = strlen(ps->msg);
        for (i = 1; i < PLANT_NY; i++)
            if (fabs(e[i] * w[i]) > fabs(e[worst] * w[worst])) worst = i;
        if (n + 80 < sizeof ps->msg)
            snprintf(ps->msg + n, sizeof ps->msg - n, " (largest local error in state %s)", YNAMES[worst]);
    }
    if (ele) N_VDestroy(ele);
    if (ewt) N_VDestroy(ewt);
}

static int inputs_jumped(const PlantSys *s)
{
    const PlantReinitThresholds *th = &s->thr;
    int i;
    if (fabs(s->p_master - s->p_master_ref) > th->dp) return 1;
    if (fabs(s->vin.steer - s->vin_ref.steer) > th->dsteer) return 1;
    for (i = 0; i < 4; i++) {
        if (fabs(s->u_valve[i] - s->u_valve_ref[i]) > th->du) return 1;
        if (fabs(s->vin.T_drive[i] - s->vin_ref.T_drive[i]) > th->dT) return 1;
        if (fabs(s->vin.mu[i] - s->vin_ref.mu[i]) > th->dmu) return 1;
    }
    return 0;
}

int ps_advance(PlantSolver *ps, PlantSys *s, double t_end, PlantStats *st, char *err, size_t errlen)
{
    int i, guard = 0;
    ps->sys = s;
    ps->msg[0] = '\0';
    ps->backup = *s;
    if (inputs_jumped(s)) s->need_reinit = 1;
    remember_inputs(s);
    veh_update_mu_k(&s->tire, &s->vin, 0); /* per-wheel slip stiffness factors of the new mu */
    while (s->t < t_end) {
        double seg_end = t_end, tret = s->t;
        int flag;
        /* a new valve segment: targets constant until seg_end */
        if (s->hp.pwm_mode) {
            double edge = hyd_next_pwm_edge(&s->hp, s->u_valve, s->t);
            if (edge < t_end - 1e-12 * (1.0 + fabs(t_end))) seg_end = edge;
        }
        {
            double tin[4], tout[4];
            hyd_valve_targets(&s->hp, s->u_valve, 0.5 * (s->t + seg_end), tin, tout);
            /* PWM: the targets switch on/off at edges, which may fall on communication points */
            if (s->hp.pwm_mode && (memcmp(tin, s->target_in, sizeof tin) || memcmp(tout, s->target_out, sizeof tout)))
                s->need_reinit = 1;
            memcpy(s->target_in, tin, sizeof tin);
            memcpy(s->target_out, tout, sizeof tout);
        }
        start_segment(s);
        if (s->need_reinit && reinit(ps, s) != 0) goto fail;
        if (CVodeSetStopTime(ps->cv, seg_end) != CV_SUCCESS) goto fail;
        flag = CVode(ps->cv, seg_end, ps->y, &tret, CV_NORMAL);
        if (flag < 0) {
            if (flag == CV_ERR_FAILURE || flag == CV_CONV_FAILURE || flag == CV_TOO_MUCH_WORK) describe_failure(ps);
            goto fail;
        }
        unpack(s, tret, N_VGetArrayPointer(ps->y), s->x);
        s->t = tret;
        if (flag == CV_ROOT_RETURN) {
            int rf[4];
            if (CVodeGetRootInfo(ps->cv, rf) != CV_SUCCESS) goto fail;
            for (i = 0; i < 4; i++) {
                if (!rf[i]) continue;
                ps->base.n_roots++;
                if (s->locked[i]) {
                    s->locked[i] = 0;
                } else {
                    s->locked[i] = 1;
                    s->x[VX_OM0 + i] = 0.0; /* the event sets the state; steps are never clamped */
                }
            }
            s->need_reinit = 1;
            /* a root chattering at one instant would stall time: give up loudly */
            if (++guard > 1000) {
                snprintf(ps->msg, sizeof ps->msg, "more than 1000 wheel lock/unlock events in one step");
                goto fail;
            }
            continue;
        }
        /* A zero crossing within round-off of a segment end escapes CVODE's root
         * test (omega ~ -1e-25): handle it as the lock event it is. */
        for (i = 0; i < 4; i++)
            if (!s->locked[i] && !(s->x[VX_OM0 + i] > 0.0)) break;
        if (i < 4) {
            ps->base.n_roots += plant_fix_modes(s);
            /* a wheel the brake cannot hold touches zero and turns forward again */
            for (i = 0; i < 4; i++)
                if (!s->locked[i] && !(s->x[VX_OM0 + i] > 0.0)) s->x[VX_OM0 + i] = 0.0;
            s->need_reinit = 1;
        }
        s->t = seg_end;
    }
    s->t = t_end;
    total_stats(ps, st);
    return 0;
fail:
    snprintf(err, errlen, "solver failure between t = %.9g s and %.9g s: %s", ps->backup.t, t_end,
             ps->msg[0] ? ps->msg : "CVODE returned an error");
    *s = ps->backup;
    /* the CVODE history no longer matches s: rebuild it at the next attempt */
    s->need_reinit = 1;
    total_stats(ps, st);
    return -1;
}
