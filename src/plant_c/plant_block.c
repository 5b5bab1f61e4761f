/* Block solver of the plant's Newton matrix (see plant_block.h). */
#include "plant_block.h"

#include <string.h>

#include "plant_lu.h"

/* Storage order of the Newton matrix (cv_jac stores J in this order for the block solver): world x, y, s, psi (rows of
 * pure kinematics) first, then per axle the states that couple only within that axle (unsprung heights and speeds, then
 * per wheel its speed, slip and slip angle, then the caliper pressures and the circuit's accumulator), the states every
 * tyre sees (v_x, v_y, yaw rate, the sprung-mass ride) last. M = I - gamma J is then block arrowhead (the front block
 * never touches the rear block's columns), which the block solver (k_block_setup) eliminates block by block. */
#define AXLE_BLOCK(l, r, c)                                                                                           \
    VX_ZU0 + (l), VX_ZU0 + (r), VX_VZU0 + (l), VX_VZU0 + (r), VX_OM0 + (l), VX_KA0 + (l), VX_AL0 + (l), VX_OM0 + (r), \
        VX_KA0 + (r), VX_AL0 + (r), IY_P(l), IY_P(r), IY_V(c)
const int PLANT_LU_ORDER[PLANT_NY] = {
    VX_X,  VX_Y,  VX_S,   VX_PSI, AXLE_BLOCK(0, 1, 0), AXLE_BLOCK(2, 3, 1), VX_VX, VX_VY, VX_R, VX_Z, VX_TH,
    VX_PH, VX_VZ, VX_VTH, VX_VPH
};

/* In PLANT_LU_ORDER, M = I - gamma J has the structure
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
static inline void mv_acc(double *restrict y, const double *restrict M, const double *restrict x, int rows, int cols,
                          double s, int overwrite)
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
static int axle_setup(PlantBlockLS *ps, int b)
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
HOT_LOOPS static void axle_solve(const PlantBlockLS *ps, int b, double *x, int nrhs)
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
    PlantBlockLS *ps = (PlantBlockLS *)S->content;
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
    PlantBlockLS *ps = (PlantBlockLS *)S->content;
    const double *bd = NV_DATA_S(bv);
    double *xd = NV_DATA_S(x), w[PLANT_NY], r[BLK_CORE];
    double *xc = w + BLK_OFF_CORE;
    int b, i;
    (void)A;
    (void)tol;
    for (i = 0; i < PLANT_NY; i++) w[i] = bd[PLANT_LU_ORDER[i]];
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
    for (i = 0; i < PLANT_NY; i++) xd[PLANT_LU_ORDER[i]] = w[i];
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
    ((PlantBlockLS *)S->content)->ls_flag = 0;
    return SUNLS_SUCCESS;
}
static sunindextype k_block_lastflag(SUNLinearSolver S) { return ((PlantBlockLS *)S->content)->ls_flag; }
static int k_block_free(SUNLinearSolver S)
{
    if (S) {
        S->content = NULL; /* the memory is not ours */
        SUNLinSolFreeEmpty(S);
    }
    return 0;
}

SUNLinearSolver plant_block_solver(SUNContext ctx, PlantBlockLS *m)
{
    SUNLinearSolver S = SUNLinSolNewEmpty(ctx);
    if (!S) return NULL;
    S->content = m;
    S->ops->gettype = k_block_type;
    S->ops->getid = k_block_id;
    S->ops->initialize = k_block_init;
    S->ops->setup = k_block_setup;
    S->ops->solve = k_block_solve;
    S->ops->lastflag = k_block_lastflag;
    S->ops->free = k_block_free;
    return S;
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

static int k_blk_mat_zero(SUNMatrix A)
{
    memset(SM_DATA_D(A), 0, sizeof(sunrealtype) * (size_t)SM_LDATA_D(A));
    return 0;
}

static SUNMatrix k_blk_mat_clone(SUNMatrix A);

void plant_block_matrix_ops(SUNMatrix A)
{
    A->ops->copy = k_blk_mat_copy;
    A->ops->zero = k_blk_mat_zero; /* entries outside the pattern stay exactly 0 */
    A->ops->scaleaddi = k_blk_mat_scaleaddi;
    A->ops->clone = k_blk_mat_clone;
}

static SUNMatrix k_blk_mat_clone(SUNMatrix A)
{
    SUNMatrix B = SUNDenseMatrix(SM_ROWS_D(A), SM_COLUMNS_D(A), A->sunctx);
    if (B) plant_block_matrix_ops(B);
    return B;
}
