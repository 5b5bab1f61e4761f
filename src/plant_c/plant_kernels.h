/* Hand-written replacements of SUNDIALS' serial vector operations and of its dense
 * matrix and LU (see plant_kernels.c); the fast_kernels parameter installs them. */
#ifndef PLANT_KERNELS_H
#define PLANT_KERNELS_H

#include "sundials_compat.h"

/* Into v's ops table (clones inherit it). */
void plant_kernels_vector(N_Vector v);
/* Into the dense matrix A (and its clones) and SUNDIALS' dense linear solver LS on it. */
void plant_kernels_dense(SUNMatrix A, SUNLinearSolver LS);

#endif
