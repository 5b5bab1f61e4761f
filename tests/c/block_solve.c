/* The plant's structured Newton-matrix solver (plant_block.c, through the SUNLinearSolver API) against Gaussian
 * elimination written in this file, on random matrices with the block pattern the solver assumes: case 0: every axle
 * block has the structured (block-triangular) pattern -> structured path; case 1: one entry outside that pattern in
 * each axle block -> the dense-LU fallback. Prints per case which path each axle took and the largest normwise backward
 * error
 * ||M x - b|| / (||M|| ||x|| + ||b||) of the solutions (and its ratio to that of the
 * elimination here); exit 0 when every backward error is below 1e-14 (round-off: a wrong
 * block or a dropped coupling gives O(1)) and each case took the path it was built for. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plant_block.h"

static unsigned rng_state = 12345u;
static double urand(void)
{
    rng_state = rng_state * 1103515245u + 12345u;
    return ((rng_state >> 8) & 0xffffu) / 65535.0 - 0.5;
}

/* may (i, j) of the storage order be non-zero? (see the block solver's comment) */
static int allowed(int i, int j, int structured)
{
    const int bi = i < BLK_KIN ? 0 : i < BLK_OFF_AX(1) ? 1 : i < BLK_OFF_CORE ? 2 : 3;
    const int bj = j < BLK_KIN ? 0 : j < BLK_OFF_AX(1) ? 1 : j < BLK_OFF_CORE ? 2 : 3;
    if (bi == 0) return bj == 0 || bj == 3;
    if (bi == 3) return bj != 0;
    if (bj == 3) return 1;
    if (bi != bj) return 0;
    if (!structured) return 1;
    {
        const int li = i - BLK_OFF_AX(bi - 1), lj = j - BLK_OFF_AX(bj - 1);
        const int ri = li < AX_OW(0) ? 0 : li < AX_OW(1) ? 1 : li < AX_OH ? 2 : 3;
        const int cj = lj < AX_OW(0) ? 0 : lj < AX_OW(1) ? 1 : lj < AX_OH ? 2 : 3;
        return ri == cj || ((ri == 1 || ri == 2) && (cj == 0 || cj == 3));
    }
}

/* x = M^-1 b by Gaussian elimination with partial pivoting on a copy */
static void dense_solve(const double *m, const double *b, double *x, int n)
{
    static double a[PLANT_NY * PLANT_NY];
    double r[PLANT_NY];
    int i, j, k;
    memcpy(a, m, sizeof(double) * n * n);
    memcpy(r, b, sizeof(double) * n);
    for (k = 0; k < n; k++) {
        int p = k;
        for (i = k + 1; i < n; i++)
            if (fabs(a[k * n + i]) > fabs(a[k * n + p])) p = i;
        for (j = 0; j < n; j++) {
            double t = a[j * n + k];
            a[j * n + k] = a[j * n + p];
            a[j * n + p] = t;
        }
        {
            double t = r[k];
            r[k] = r[p];
            r[p] = t;
        }
        for (i = k + 1; i < n; i++) {
            const double f = a[k * n + i] / a[k * n + k];
            for (j = k; j < n; j++) a[j * n + i] -= f * a[j * n + k];
            r[i] -= f * r[k];
        }
    }
    for (k = n - 1; k >= 0; k--) {
        double sum = r[k];
        for (j = k + 1; j < n; j++) sum -= a[j * n + k] * x[j];
        x[k] = sum / a[k * n + k];
    }
}

/* ||M x - b||_inf / (||M||_inf ||x||_inf + ||b||_inf) */
static double backward_error(const double *m, const double *x, const double *b)
{
    double rmax = 0.0, mnorm = 0.0, xmax = 0.0, bmax = 0.0;
    int i, j;
    for (i = 0; i < PLANT_NY; i++) {
        double r = -b[i], row = 0.0;
        for (j = 0; j < PLANT_NY; j++) {
            r += m[j * PLANT_NY + i] * x[j];
            row += fabs(m[j * PLANT_NY + i]);
        }
        if (fabs(r) > rmax) rmax = fabs(r);
        if (row > mnorm) mnorm = row;
        if (fabs(x[i]) > xmax) xmax = fabs(x[i]);
        if (fabs(b[i]) > bmax) bmax = fabs(b[i]);
    }
    return rmax / (mnorm * xmax + bmax);
}

int main(void)
{
    SUNContext ctx;
    PlantBlockLS *ps = calloc(1, sizeof *ps);
    int c, trial, fails = 0;
    if (!ps || compat_context_create(&ctx) != 0) return 2;
    for (c = 0; c < 2; c++) {
        double worst = 0.0, worst_be = 0.0;
        int path_ok = 1;
        for (trial = 0; trial < 200; trial++) {
            SUNMatrix A = SUNDenseMatrix(PLANT_NY, PLANT_NY, ctx);
            SUNLinearSolver S = plant_block_solver(ctx, ps);
            N_Vector bv = N_VNew_Serial(PLANT_NY, ctx), xv = N_VNew_Serial(PLANT_NY, ctx);
            double *m = SM_DATA_D(A), *b = NV_DATA_S(bv), *x = NV_DATA_S(xv);
            double bl[PLANT_NY], xr[PLANT_NY], xl[PLANT_NY];
            int i, j;
            /* I - gamma J with a random coupling part of order 1 (not diagonally dominant) */
            for (j = 0; j < PLANT_NY; j++)
                for (i = 0; i < PLANT_NY; i++)
                    m[j * PLANT_NY + i] = allowed(i, j, 1) ? (i == j ? 1.0 : 0.0) + urand() : 0.0;
            if (c == 1) /* a wheel row that sees the other wheel: outside the structured pattern */
                for (j = 0; j < 2; j++) m[(BLK_OFF_AX(j) + AX_OW(1)) * PLANT_NY + BLK_OFF_AX(j) + AX_OW(0)] = 0.7;
            for (i = 0; i < PLANT_NY; i++) b[i] = urand();
            if (SUNLinSolSetup(S, A) != SUNLS_SUCCESS || SUNLinSolSolve(S, A, xv, bv, 0.0) != SUNLS_SUCCESS) {
                fails++;
                continue;
            }
            path_ok &= ps->ax_structured[0] == !c && ps->ax_structured[1] == !c;
            /* the system in storage order: M xl = bl with xl[i] = x[PLANT_LU_ORDER[i]] */
            for (i = 0; i < PLANT_NY; i++) bl[i] = b[PLANT_LU_ORDER[i]];
            for (i = 0; i < PLANT_NY; i++) xl[i] = x[PLANT_LU_ORDER[i]];
            dense_solve(m, bl, xr, PLANT_NY);
            {
                /* normwise backward error of each solution; the block solver's may exceed the
                 * reference elimination's only by a small factor */
                const double eb = backward_error(m, xl, bl), er = backward_error(m, xr, bl);
                const double e = eb / (er > 1e-17 ? er : 1e-17);
                if (eb > worst_be) worst_be = eb;
                if (e > worst) worst = e;
            }
            N_VDestroy(bv);
            N_VDestroy(xv);
            SUNLinSolFree(S);
            SUNMatDestroy(A);
        }
        printf("case %d: structured %d %d, max backward error %.3g (%.3g x Gaussian elimination's)\n", c,
               ps->ax_structured[0], ps->ax_structured[1], worst_be, worst);
        if (!(worst_be < 1e-14) || !path_ok) fails++;
    }
    SUNContext_Free(&ctx);
    free(ps);
    return fails ? 1 : 0;
}
