/* CVODE driver of the plant (see plant_solver.h for the re-initialisation policy): the
 * callbacks on CVODE's reduced state, setup and stepping. The linear solver is plant_block.c
 * (analytic_jac) or SUNDIALS' dense LU; plant_kernels.c optionally replaces SUNDIALS' vector
 * operations. */
#include "plant_solver.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant_block.h"
#include "plant_kernels.h"
#include "sundials_compat.h"

struct PlantSolver {
    SUNContext ctx;
    void *cv;
    N_Vector y, atol;
    SUNMatrix A;
    SUNLinearSolver LS;
    PlantSys *sys; /* the system being integrated (valid during ps_advance) */
    CompatErrHandler eh;
    char msg[512];   /* last CVODE error message */
    PlantStats base; /* cumulative statistics up to the last (re)initialisation */
    PlantSolverOpts opts;
    double nom[PLANT_NY];                  /* nominal magnitude per CVODE state */
    double fd_x[PLANT_NY], fd_f[PLANT_NY]; /* Jacobian workspaces */
    PlantSys backup;                       /* s at entry of ps_advance, restored on failure */
    long n_fd_rhs;                         /* RHS calls made inside cv_jac */
    int pos[PLANT_NY];                     /* position of each state in the Jacobian's storage order */
    PlantBlockLS blk;                      /* the block solver's factors (analytic_jac) */
};

size_t ps_sizeof(void) { return sizeof(PlantSolver); }

/* ---- CVODE callbacks ------------------------------------------------------ */

/* Full hydraulic state at time t from the CVODE vector and the exact valve lag. */
static void hyd_state_at(const PlantSys *s, double t, const double *y, double xh[HYD_NSTATES])
{
    int i;
    const double ein = exp(-(t - s->tv0) / s->hp.tau_in);
    const double eout = s->hp.tau_out == s->hp.tau_in ? ein : exp(-(t - s->tv0) / s->hp.tau_out);
    for (i = 0; i < VEH_NWHEELS; i++) {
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
    for (i = 0; i < VEH_NWHEELS; i++) y[IY_P(i)] = x[PLANT_IX_HYD + HYD_IX_P(i)];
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
    for (i = 0; i < VEH_NWHEELS; i++) {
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
    for (i = 0; i < VEH_NWHEELS; i++) f[IY_P(i)] = fh[HYD_IX_P(i)];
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
    for (i = 0; i < VEH_NWHEELS; i++) {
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
static int cv_jac(sunrealtype t, N_Vector y, N_Vector fy, SUNMatrix J, void *ud, N_Vector t1, N_Vector t2, N_Vector t3)
{
    static const int hy[6] = { HYD_IX_P(0), HYD_IX_P(1), HYD_IX_P(2), HYD_IX_P(3), HYD_IX_VACC(0), HYD_IX_VACC(1) };
    PlantSolver *ps = (PlantSolver *)ud;
    const PlantSys *s = ps->sys;
    const double *x = N_VGetArrayPointer(y);
    const double *f0 = N_VGetArrayPointer(fy);
    double *xw = ps->fd_x, *fw = ps->fd_f;
    double hj[HYD_NSTATES * HYD_NSTATES], xh[HYD_NSTATES], T_cap[4];
    VehTyreCache tc;
    const double srur = 1.4901161193847656e-08; /* sqrt(DBL_EPSILON) */
    const int *pos = ps->pos;                   /* J is stored in the block solver's order (PLANT_LU_ORDER) */
    int j, i;
    (void)t1;
    (void)t2;
    (void)t3;
    SUNMatZero(J);
    memcpy(xw, x, sizeof(double) * PLANT_NY);
    hyd_state_at(s, t, x, xh);
    hyd_brake_torque(&s->hp, xh, T_cap);
    /* the tyres at the base point, reused for the columns that do not touch them */
    tc.reuse = 0u;
    tc.record = 1;
    veh_rhs_cached(&s->vp, &s->vd, &s->tire, &s->vin, s->locked, T_cap, x, fw, NULL, &tc);
    tc.record = 0;
    ps->n_fd_rhs++;
    for (j = 0; j < VEH_NSTATES; j++) {
        double *col = SUNDenseMatrix_Column(J, pos[j]);
        double inc, xj = x[j];
        unsigned keep = 0xFu; /* wheels whose tyre this column leaves unchanged */
        if (j == VX_X || j == VX_Y || j == VX_S) continue;
        if (j == VX_VX || j == VX_VY || j == VX_R)
            keep = 0u;
        else if (j >= VX_ZU0)
            keep = 0xFu & ~(1u << ((j - VX_ZU0) % 4));
        inc = srur * fmax(fabs(xj), ps->nom[j]);
        xw[j] = xj + inc;
        inc = xw[j] - xj;
        tc.reuse = keep;
        veh_rhs_cached(&s->vp, &s->vd, &s->tire, &s->vin, s->locked, T_cap, xw, fw, NULL, &tc);
        ps->n_fd_rhs++;
        for (i = 0; i < VEH_NSTATES; i++) col[pos[i]] = (fw[i] - f0[i]) / inc; /* hydraulics ignore the vehicle */
        xw[j] = xj;
    }
    hyd_jacobian(&s->hp, s->p_master, xh, hj);
    for (j = 0; j < 6; j++) {
        double *col = SUNDenseMatrix_Column(J, pos[VEH_NSTATES + j]);
        for (i = 0; i < 6; i++) col[pos[VEH_NSTATES + i]] = hj[hy[i] * HYD_NSTATES + hy[j]];
    }
    for (i = 0; i < VEH_NWHEELS; i++) {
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
        plant_kernels_vector(ps->y);
        plant_kernels_vector(ps->atol);
    }
    if (o->analytic_jac) {
        plant_block_matrix_ops(ps->A);
        ps->LS = plant_block_solver(ps->ctx, &ps->blk);
    } else {
        ps->LS = SUNLinSol_Dense(ps->y, ps->A, ps->ctx);
        if (ps->LS && o->fast_kernels) plant_kernels_dense(ps->A, ps->LS);
    }
    ps->eh.fn = on_error;
    ps->eh.data = ps;
    veh_state_nominal(&s->vp, nom);
    hyd_state_nominal(&s->hp, nom + PLANT_IX_HYD);
    pack(nom, ps->nom);
    for (i = 0; i < PLANT_NY; i++) ps->pos[i] = i;
    if (o->analytic_jac)
        for (i = 0; i < PLANT_NY; i++) ps->pos[PLANT_LU_ORDER[i]] = i;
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
    flag |= CVodeRootInit(ps->cv, VEH_NWHEELS, cv_roots) != CV_SUCCESS;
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
    int i, dir[VEH_NWHEELS];
    total_stats(ps, &ps->base); /* fold in the counters CVodeReInit is about to reset */
    ps->n_fd_rhs = 0;
    ps->base.n_reinit++;
    plant_fix_modes(s);
    pack(s->x, N_VGetArrayPointer(ps->y));
    if (CVodeReInit(ps->cv, s->t, ps->y) != CV_SUCCESS) return -1;
    for (i = 0; i < VEH_NWHEELS; i++) dir[i] = s->locked[i] ? 1 : -1;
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
    for (i = 0; i < VEH_NWHEELS; i++) s->u_valve_ref[i] = s->u_valve[i];
}

static const char *const YNAMES[PLANT_NY] = {
    "v_x",      "v_y",      "yaw_rate",   "x",          "y",         "psi",         "s",         "heave",
    "pitch",    "roll",     "heave rate", "pitch rate", "roll rate", "zu_fl",       "zu_fr",     "zu_rl",
    "zu_rr",    "vzu_fl",   "vzu_fr",     "vzu_rl",     "vzu_rr",    "omega_fl",    "omega_fr",  "omega_rl",
    "omega_rr", "kappa_fl", "kappa_fr",   "kappa_rl",   "kappa_rr",  "alpha_fl",    "alpha_fr",  "alpha_rl",
    "alpha_rr", "p_fl",     "p_fr",       "p_rl",       "p_rr",      "V_acc_front", "V_acc_rear"
};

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
    for (i = 0; i < VEH_NWHEELS; i++) {
        if (fabs(s->u_valve[i] - s->u_valve_ref[i]) > th->du) return 1;
        if (fabs(s->vin.T_drive[i] - s->vin_ref.T_drive[i]) > th->dT) return 1;
        if (fabs(s->vin.mu[i] - s->vin_ref.mu[i]) > th->dmu) return 1;
    }
    return 0;
}

/* A new valve segment from s->t: its end (t_end, or an earlier PWM edge) and targets. */
static double next_segment(PlantSys *s, double t_end)
{
    double seg_end = t_end, tin[4], tout[4];
    if (s->hp.pwm_mode) {
        double edge = hyd_next_pwm_edge(&s->hp, s->u_valve, s->t);
        if (edge < t_end - 1e-12 * (1.0 + fabs(t_end))) seg_end = edge;
    }
    hyd_valve_targets(&s->hp, s->u_valve, 0.5 * (s->t + seg_end), tin, tout);
    /* PWM: the targets switch on/off at edges, which may fall on communication points */
    if (s->hp.pwm_mode && (memcmp(tin, s->target_in, sizeof tin) || memcmp(tout, s->target_out, sizeof tout)))
        s->need_reinit = 1;
    memcpy(s->target_in, tin, sizeof tin);
    memcpy(s->target_out, tout, sizeof tout);
    start_segment(s);
    return seg_end;
}

/* The wheel modes switch at the roots CVODE found. 0, or -1 when CVODE fails or the roots chatter. */
static int switch_modes(PlantSolver *ps, PlantSys *s, int *guard)
{
    int rf[VEH_NWHEELS], i;
    if (CVodeGetRootInfo(ps->cv, rf) != CV_SUCCESS) return -1;
    for (i = 0; i < VEH_NWHEELS; i++) {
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
    if (++*guard > 1000) {
        snprintf(ps->msg, sizeof ps->msg, "more than 1000 wheel lock/unlock events in one step");
        return -1;
    }
    return 0;
}

/* A zero crossing within round-off of a segment end escapes CVODE's root test
 * (omega ~ -1e-25): handle it as the lock event it is. */
static void catch_missed_locks(PlantSolver *ps, PlantSys *s)
{
    int i;
    for (i = 0; i < VEH_NWHEELS; i++)
        if (!s->locked[i] && !(s->x[VX_OM0 + i] > 0.0)) break;
    if (i == VEH_NWHEELS) return;
    ps->base.n_roots += plant_fix_modes(s);
    /* a wheel the brake cannot hold touches zero and turns forward again */
    for (i = 0; i < VEH_NWHEELS; i++)
        if (!s->locked[i] && !(s->x[VX_OM0 + i] > 0.0)) s->x[VX_OM0 + i] = 0.0;
    s->need_reinit = 1;
}

int ps_advance(PlantSolver *ps, PlantSys *s, double t_end, PlantStats *st, char *err, size_t errlen)
{
    int guard = 0;
    ps->sys = s;
    ps->msg[0] = '\0';
    ps->backup = *s;
    if (inputs_jumped(s)) s->need_reinit = 1;
    remember_inputs(s);
    veh_update_mu_k(&s->tire, &s->vin, 0); /* per-wheel slip stiffness factors of the new mu */
    while (s->t < t_end) {
        double seg_end = next_segment(s, t_end), tret = s->t;
        int flag;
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
            if (switch_modes(ps, s, &guard) != 0) goto fail;
            continue;
        }
        catch_missed_locks(ps, s);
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
