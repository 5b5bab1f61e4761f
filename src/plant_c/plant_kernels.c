/* Optimised kernels: the same algorithms as SUNDIALS' serial N_Vector, dense SUNMatrix and
 * dense LU (LU with partial pivoting as SUNDlsMat_denseGETRF/GETRS, element-wise vector
 * operations), installed into their ops tables, which the SUNDIALS API allows. They still pay
 * against SUNDIALS built at -O2 (mk/sundials.mk): `make bench` measures both side by side
 * (BENCHMARKS.md, "plant solver kernels": SUNDIALS' own cost about 10 % more plant time with
 * the block solver, 20 to 40 % with the dense LU; enabling SUNDIALS' own fused vector
 * operations did not close the gap in a trial). */
#include "plant_kernels.h"

#include <math.h>
#include <string.h>

#include "plant_lu.h"
#include "plant_solver.h"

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

void plant_kernels_vector(N_Vector v)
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
HOT_LOOPS static void k_axpy(sunrealtype *restrict cj, const sunrealtype *restrict ck, sunrealtype f, sunindextype lo,
                             sunindextype n)
{
    sunindextype i;
    for (i = lo; i < n; i++) cj[i] -= f * ck[i];
}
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

void plant_kernels_dense(SUNMatrix A, SUNLinearSolver LS)
{
    install_mat_ops(A);
    LS->ops->setup = k_ls_setup;
    LS->ops->solve = k_ls_solve;
}
