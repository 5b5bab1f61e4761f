/* Small dense LU kernels of the plant's linear solvers (plant_block.c; plant_kernels.c's
 * dense LU), column-major, partial pivoting as SUNDlsMat_denseGETRF/GETRS. Inlined so that
 * GCC unrolls and vectorises each fixed block size. */
#ifndef PLANT_LU_H
#define PLANT_LU_H

#include <math.h>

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

/* LU with partial pivoting of the n x n column-major a in place. 0, or k + 1 at a zero pivot. */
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

#endif
