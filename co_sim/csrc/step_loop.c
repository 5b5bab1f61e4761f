/* The stepping loop of co_sim/master.py in C; see step_loop.h and co_sim/stepping.py
 * (the Python reference: same operations in the same order, so the results are
 * bit-identical). No allocation, no global state. */
#include "step_loop.h"

#include <math.h>
#include <string.h>

static int fail(cs_loop *L, int32_t stage, int32_t call, fmi2Status st, double t)
{
    L->err_stage = stage;
    L->err_call = call;
    L->err_status = (int32_t)st;
    L->err_time = t;
    return CS_FAILED;
}

static void copy_cols(double *dst_row, const double *src_row, const cs_copy *c, int32_t n)
{
    for (int32_t i = 0; i < n; i++) memmove(dst_row + c[i].dst, src_row + c[i].src, (size_t)c[i].n * sizeof(double));
}

/* Accelerometer bias and noise, wheel-speed quantisation (round half to even, as numpy). */
static void sensor_model(const cs_loop *L, double *row, int64_t r)
{
    if (L->accel_err != NULL) row[L->col_ax] += L->accel_err[r];
    if (L->quant > 0.0)
        for (int32_t i = 0; i < L->n_w; i++) row[L->col_w0 + i] = nearbyint(row[L->col_w0 + i] / L->quant) * L->quant;
}

/* Python's bisect.bisect_right: the number of edges e with !(x < e). */
static int32_t bisect_right(const double *a, int32_t n, double x)
{
    int32_t lo = 0, hi = n;
    while (lo < hi) {
        int32_t mid = (lo + hi) / 2;
        if (x < a[mid])
            hi = mid;
        else
            lo = mid + 1;
    }
    return lo;
}

static void road_update(const cs_loop *L, double *row)
{
    for (int w = 0; w < 4; w++) {
        double x = row[L->xcol[w]], y = row[L->ycol[w]];
        if (L->road_kind == CS_ROAD_CHECKERBOARD) {
            double n = floor((x - L->cb_x0) / L->cb_cell);
            if (L->cb_split && y < 0.0) n += 1.0;
            row[L->mucol[w]] = fmod(n, 2.0) == 0.0 ? L->cb_a : L->cb_b;
        } else {
            int32_t i = bisect_right(L->edges, L->n_edges, x) - 1;
            if (i < 0) i = 0;
            row[L->mucol[w]] = y >= 0.0 ? L->left[i] : L->right[i];
        }
    }
}

/* Set the inputs at row `in`, step [t, t+h], outputs into row `out`. */
static int step_one(cs_loop *L, const cs_stage *s, int32_t idx, double *in, double *out, int32_t *dout, double t,
                    double t_out)
{
    fmi2Status st = s->set_real(s->inst, s->vr_in, (size_t)s->n_in, in + s->col_in);
    if (st > fmi2Warning) return fail(L, idx, CS_CALL_SET_REAL, st, t);
    st = s->do_step(s->inst, t, L->h, fmi2True);
    if (st > fmi2Warning) return fail(L, idx, CS_CALL_DO_STEP, st, t);
    st = s->get_real(s->inst, s->vr_out, (size_t)s->n_out, out + s->col_out);
    if (st > fmi2Warning) return fail(L, idx, CS_CALL_GET_REAL, st, t_out);
    if (s->n_bool) {
        st = s->get_bool(s->inst, s->vr_bool, (size_t)s->n_bool, dout + s->disc_col);
        if (st > fmi2Warning) return fail(L, idx, CS_CALL_GET_BOOLEAN, st, t_out);
    }
    if (s->n_int) {
        st = s->get_int(s->inst, s->vr_int, (size_t)s->n_int, dout + s->disc_col + s->n_bool);
        if (st > fmi2Warning) return fail(L, idx, CS_CALL_GET_INTEGER, st, t_out);
    }
    return CS_FULL;
}

int cs_run(cs_loop *L)
{
    const cs_stage *P = L->plant;
    for (int64_t k = L->k;; k++) {
        int64_t r = k - L->k_base + L->hist;
        L->k = k;
        if (r >= L->rows - 1) return CS_FULL;
        double t = L->t0 + (double)k * L->h;
        double *row = L->rec + r * L->ncol;
        int32_t *drow = L->disc + r * L->ndisc;
        /* 1. plant outputs at t_k -> the other components along the signal flow */
        for (int32_t i = 0; i < L->n_stages; i++) {
            const cs_stage *s = &L->stages[i];
            copy_cols(row, row, s->copies, s->n_copies);
            if (s->sensors) sensor_model(L, row, r);
            if (step_one(L, s, i, row, row, drow, t, t) == CS_FAILED) return CS_FAILED;
        }
        /* 2. their commands (the controller's `hist` samples late) and the road friction -> plant */
        copy_cols(row, row, P->copies, P->n_copies);
        copy_cols(row, row - L->hist * L->ncol, P->late, P->n_late);
        if (L->road_kind != CS_ROAD_UNIFORM) road_update(L, row);
        if (k == L->k_last) return CS_END;
        if (k && L->col_vx >= 0) {
            double vx = row[L->col_vx], vy = row[L->col_vy];
            if (vx * vx + vy * vy < L->v_min2) return CS_END;
        }
        if (L->laps && drow[L->disc_lap] >= L->laps) return CS_END;
        if (step_one(L, P, L->n_stages, row, row + L->ncol, drow + L->ndisc, t, t + L->h) == CS_FAILED)
            return CS_FAILED;
    }
}

int64_t cs_sizeof_loop(void) { return (int64_t)sizeof(cs_loop); }
int64_t cs_sizeof_stage(void) { return (int64_t)sizeof(cs_stage); }
