/* The plant's Newton-matrix solver: block elimination in the storage order
 * PLANT_LU_ORDER (see plant_block.c), a custom SUNLinearSolver over a dense
 * SUNMatrix whose copy and scale operations touch only the block pattern. */
#ifndef PLANT_BLOCK_H
#define PLANT_BLOCK_H

#include "plant_solver.h"
#include "sundials_compat.h"

/* CVODE vector: vehicle states, then caliper pressures, then accumulator volumes. */
#define IY_P(i) (VEH_NSTATES + (i))
#define IY_V(c) (VEH_NSTATES + VEH_NWHEELS + (c))

/* Block sizes of the Newton matrix in PLANT_LU_ORDER: kinematics (x, y, s, psi), the two axle
 * blocks, the core (body and ride) states every tyre sees. */
#define BLK_KIN 4
#define BLK_AX 13
#define BLK_CORE 9
#define BLK_OFF_AX(b) (BLK_KIN + (b)*BLK_AX)
#define BLK_OFF_CORE (BLK_KIN + 2 * BLK_AX)
/* Sub-blocks of an axle block (AXLE_BLOCK order): unsprung heights and speeds, one wheel's
 * speed, slip and slip angle per side, the circuit's hydraulics. */
#define AX_NZ 4
#define AX_NW 3
#define AX_NH 3
#define AX_OZ 0
#define AX_OW(side) (AX_NZ + (side)*AX_NW)
#define AX_OH (AX_NZ + 2 * AX_NW)

/* Storage position -> CVODE state: the Jacobian is stored in this order for the block solver. */
extern const int PLANT_LU_ORDER[PLANT_NY];

/* The block factors of the last setup (memory of the linear solver, owned by its user). */
typedef struct {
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
    int d_cols[2][BLK_AX], n_dcols[2]; /* the non-zero columns of D_b */
    sunindextype ls_flag;              /* result of the last setup or solve */
} PlantBlockLS;

/* The linear solver on the memory m (not freed by SUNLinSolFree); NULL when out of memory. */
SUNLinearSolver plant_block_solver(SUNContext ctx, PlantBlockLS *m);
/* Gives A (and its clones) the copy and scale-add-identity of the block pattern. */
void plant_block_matrix_ops(SUNMatrix A);

#endif
