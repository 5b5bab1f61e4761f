/* Call-sequence fuzzer for FMI 2.0 co-simulation FMUs.
 *
 * Two kinds of sequence, drawn at random:
 *  - hostile (1 in 5): random fmi2* calls with often illegal arguments (NULL
 *    pointers, NaN, negative and huge step sizes, unknown value references,
 *    zero-length and duplicate value-reference arrays, a wrong GUID or a bad
 *    resource URI, calls out of sequence, reset in every state);
 *  - physical (4 in 5): a run of 20 to 800 steps (3 in 4 of them 200 or more) with inputs held piecewise
 *    constant at random values inside their declared ranges (for the plant:
 *    braking pressures up to the maximum, valve commands, steering and
 *    friction), so wheels lock and release; rarely an illegal value. In the
 *    middle of the run the FMU state is taken (fmi2GetFMUstate, or serialized
 *    and deserialized, into the same or a second instance), the original
 *    continues for 100 to 200 steps, the state is restored and the same inputs
 *    are replayed: every Real output must equal the original bit for bit.
 * It keeps its own model of the FMI 2.0 call-sequence rules, written from the
 * standard's state table independently of src/fmi/, and checks every status
 * against it: a forbidden call must return fmi2Error with a log message, a
 * legal one on a healthy instance must not fail, and every status other than
 * fmi2OK comes with a log message. Build it with ASan/UBSan and load an FMU
 * built the same way: any memory error aborts the run. It prints coverage
 * figures (sequences, calls, steps, restores, functions called).
 *
 * usage: fuzz_fmi LIB.so GUID RESOURCE_URI VARS.txt SEQUENCES SEED
 * VARS.txt: one line per variable: "vr type causality variability start min max"
 *   type R/I/B/S, causality p/i/o/l/c, variability c/f/t/d/k, min/max nan if undeclared
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi_api.h"

typedef struct {
    unsigned vr;
    char type, causality, variability;
    double start, min, max;
} Var;

enum { S_INSTANTIATED, S_INIT, S_STEP_OK, S_STEP_FAILED, S_TERMINATED, S_ERROR };

/* every function of the FMI 2.0 co-simulation API, for the coverage count */
enum {
    F_INST,
    F_FREE,
    F_SETUP,
    F_ENTER,
    F_EXIT,
    F_TERM,
    F_RESET,
    F_GETR,
    F_GETI,
    F_GETB,
    F_GETS,
    F_SETR,
    F_SETI,
    F_SETB,
    F_SETS,
    F_STEP,
    F_CANCEL,
    F_GETST,
    F_SETST,
    F_FREEST,
    F_SERSZ,
    F_SER,
    F_DESER,
    F_RSTAT,
    F_LOG,
    F_STAT,
    F_ISTAT,
    F_BSTAT,
    F_SSTAT,
    F_PLATFORM,
    F_VERSION,
    F_DIRDER,
    F_SETDER,
    F_GETDER,
    F_N
};
static const char *const FN_NAMES[F_N] = { "fmi2Instantiate",
                                           "fmi2FreeInstance",
                                           "fmi2SetupExperiment",
                                           "fmi2EnterInitializationMode",
                                           "fmi2ExitInitializationMode",
                                           "fmi2Terminate",
                                           "fmi2Reset",
                                           "fmi2GetReal",
                                           "fmi2GetInteger",
                                           "fmi2GetBoolean",
                                           "fmi2GetString",
                                           "fmi2SetReal",
                                           "fmi2SetInteger",
                                           "fmi2SetBoolean",
                                           "fmi2SetString",
                                           "fmi2DoStep",
                                           "fmi2CancelStep",
                                           "fmi2GetFMUstate",
                                           "fmi2SetFMUstate",
                                           "fmi2FreeFMUstate",
                                           "fmi2SerializedFMUstateSize",
                                           "fmi2SerializeFMUstate",
                                           "fmi2DeSerializeFMUstate",
                                           "fmi2GetRealStatus",
                                           "fmi2SetDebugLogging",
                                           "fmi2GetStatus",
                                           "fmi2GetIntegerStatus",
                                           "fmi2GetBooleanStatus",
                                           "fmi2GetStringStatus",
                                           "fmi2GetTypesPlatform",
                                           "fmi2GetVersion",
                                           "fmi2GetDirectionalDerivative",
                                           "fmi2SetRealInputDerivatives",
                                           "fmi2GetRealOutputDerivatives" };
static unsigned long fn_calls[F_N];
#define CALL(id, expr) (fn_calls[id]++, (expr))

/* The functions fmi_api.h does not load. */
typedef struct {
    fmi2GetStatusTYPE *status;
    fmi2GetIntegerStatusTYPE *istatus;
    fmi2GetBooleanStatusTYPE *bstatus;
    fmi2GetStringStatusTYPE *sstatus;
    fmi2GetTypesPlatformTYPE *platform;
    fmi2GetVersionTYPE *version;
    fmi2GetDirectionalDerivativeTYPE *dirder;
    fmi2SetRealInputDerivativesTYPE *setder;
    fmi2GetRealOutputDerivativesTYPE *getder;
} FmiMore;

typedef struct {
    unsigned long log_count;
} LogEnv;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    LogEnv *e = env;
    (void)name, (void)status, (void)category, (void)message;
    if (e) e->log_count++;
}

static uint64_t rng_state;
static uint64_t rnd(void)
{ /* xorshift64*: deterministic for a seed */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 2685821657736338717ULL;
}
static int rint_(int n) { return (int)(rnd() % (uint64_t)n); }
static double runif(void) { return (double)(rnd() >> 11) / 9007199254740992.0; }

static double hostile_real(double start)
{
    switch (rint_(8)) {
    case 0: return NAN;
    case 1: return INFINITY;
    case 2: return -1e30;
    case 3: return 1e30;
    case 4: return -start;
    default: return start * (0.5 + runif());
    }
}

/* A legal value of v: within its declared range (a span around the start value where none is declared). */
static double legal_real(const Var *v)
{
    double lo = isnan(v->min) ? v->start - 1.0 - fabs(v->start) : v->min;
    double hi = isnan(v->max) ? v->start + 1.0 + fabs(v->start) : v->max;
    if (!isfinite(lo) || !isfinite(hi) || hi < lo) return v->start;
    switch (rint_(8)) {
    case 0: return lo;
    case 1: return hi;
    case 2: return v->start;
    default: return lo + (hi - lo) * runif();
    }
}

static int in_range(const Var *v, double x)
{
    return !isnan(x) && (isnan(v->min) || x >= v->min) && (isnan(v->max) || x <= v->max);
}

static unsigned long failures;
static int seq, call;
#define CHECK(cond, ...)                                             \
    do {                                                             \
        if (!(cond)) {                                               \
            failures++;                                              \
            if (failures <= 50) {                                    \
                fprintf(stderr, "FAIL seq %d call %d: ", seq, call); \
                fprintf(stderr, __VA_ARGS__);                        \
                fputc('\n', stderr);                                 \
            }                                                        \
        }                                                            \
    } while (0)

typedef struct {
    FmiApi a;
    FmiMore m;
    const char *guid, *uri;
    Var vars[4096];
    int nvars;
    int in[512], nin;    /* Real inputs */
    int out[1024], nout; /* Real outputs */
    fmi2CallbackFunctions cb;
    LogEnv env;
} Fuzz;

/* coverage */
static unsigned long calls_total, illegal_total, seq_ge200, seq_nostep, restores_ge100, max_steps;
static double t_max_total;

/* ---------------------------------------------------------------- physical runs */

typedef struct {
    double *u; /* current input values [nin] */
    int *hold; /* steps left before each changes */
} Inputs;

static void next_inputs(const Fuzz *F, Inputs *in, int allow_illegal, int *illegal)
{
    int i;
    for (i = 0; i < F->nin; i++) {
        if (--in->hold[i] > 0) continue;
        in->u[i] = legal_real(&F->vars[F->in[i]]);
        in->hold[i] = 10 + rint_(300);
    }
    if (allow_illegal && rint_(3000) == 0) { /* rarely a value the FMU must refuse */
        int k = rint_(F->nin);
        double x = hostile_real(F->vars[F->in[k]].start);
        if (!in_range(&F->vars[F->in[k]], x)) {
            in->u[k] = x;
            *illegal = 1;
        }
    }
}

/* Sets all Real inputs in one call (sometimes one by one, or with a duplicated reference). */
static fmi2Status set_inputs(Fuzz *F, fmi2Component c, const double *u)
{
    fmi2ValueReference vr[513];
    double val[513];
    int i, n = F->nin;
    fmi2Status st = fmi2OK, s;
    if (n == 0) return fmi2OK;
    for (i = 0; i < n; i++) {
        vr[i] = F->vars[F->in[i]].vr;
        val[i] = u[i];
    }
    switch (rint_(8)) {
    case 0:
        for (i = 0; i < n; i++) {
            s = CALL(F_SETR, F->a.set_real(c, &vr[i], 1, &val[i]));
            if (s > st) st = s;
        }
        return st;
    case 1: /* a duplicate reference with the same value */
        vr[n] = vr[0];
        val[n] = val[0];
        return CALL(F_SETR, F->a.set_real(c, vr, (size_t)n + 1, val));
    default: return CALL(F_SETR, F->a.set_real(c, vr, (size_t)n, val));
    }
}

static fmi2Status get_outputs(Fuzz *F, fmi2Component c, double *y)
{
    fmi2ValueReference vr[1024];
    int i;
    if (F->nout == 0) return fmi2OK;
    for (i = 0; i < F->nout; i++) vr[i] = F->vars[F->out[i]].vr;
    return CALL(F_GETR, F->a.get_real(c, vr, (size_t)F->nout, y));
}

/* A multi-element get with duplicates equals the single-element gets. */
static void check_multi_get(Fuzz *F, fmi2Component c)
{
    fmi2ValueReference vr[6];
    double many[6], one;
    int i, n = 2 + rint_(5);
    if (F->nout == 0) return;
    for (i = 0; i < n; i++) vr[i] = F->vars[F->out[rint_(F->nout)]].vr;
    vr[n - 1] = vr[0];
    if (CALL(F_GETR, F->a.get_real(c, vr, (size_t)n, many)) != fmi2OK) {
        CHECK(0, "multi-element fmi2GetReal failed");
        return;
    }
    for (i = 0; i < n; i++) {
        CALL(F_GETR, F->a.get_real(c, &vr[i], 1, &one));
        CHECK(memcmp(&one, &many[i], sizeof one) == 0, "fmi2GetReal of vr %u: %.17g alone, %.17g in an array", vr[i],
              one, many[i]);
    }
    /* zero-length arrays are legal and touch nothing, even with NULL pointers */
    CHECK(CALL(F_GETR, F->a.get_real(c, NULL, 0, NULL)) == fmi2OK, "fmi2GetReal with nvr = 0 failed");
    CHECK(CALL(F_SETR, F->a.set_real(c, NULL, 0, NULL)) == fmi2OK, "fmi2SetReal with nvr = 0 failed");
}

static fmi2Component new_instance(Fuzz *F, const char *name)
{
    return CALL(F_INST, F->a.instantiate(name, fmi2CoSimulation, F->guid, F->uri, &F->cb, fmi2False,
                                         rint_(2) ? fmi2True : fmi2False));
}

/* Instantiated -> stepping; returns 0 when the FMU refused (with a log message). */
static int start_run(Fuzz *F, fmi2Component c, const double *u)
{
    unsigned long logs = F->env.log_count;
    fmi2Status st;
    if (CALL(F_SETUP, F->a.setup(c, fmi2True, rint_(4) ? 1e-4 : 1e-6, 0.0, fmi2False, 0.0)) != fmi2OK) return 0;
    if (CALL(F_ENTER, F->a.enter_init(c)) != fmi2OK) return 0;
    if (set_inputs(F, c, u) > fmi2Warning) return 0;
    st = CALL(F_EXIT, F->a.exit_init(c));
    if (st > fmi2Warning) CHECK(F->env.log_count > logs, "fmi2ExitInitializationMode failed without a message");
    return st <= fmi2Warning;
}

/* Takes the state of c after `steps` steps at time t, continues m steps, restores, replays, compares;
 * returns 0 when the run cannot go on (a mismatch is reported by CHECK). */
static int restore_check(Fuzz *F, fmi2Component c, double *t, int *steps, Inputs *in, int m)
{
    int how = rint_(3), k, n = F->nout, ok = 1, done = 0;
    fmi2FMUstate s = NULL, s2 = NULL;
    fmi2Component target = c, other = NULL;
    double *U = malloc(sizeof(double) * (size_t)(m * (F->nin + 1) + 1));
    double *Y = malloc(sizeof(double) * (size_t)(m * (n + 1) + 1));
    double *y = malloc(sizeof(double) * (size_t)(n + 1));
    double t0 = *t;
    if (CALL(F_GETST, F->a.get_state(c, &s)) != fmi2OK) {
        CHECK(0, "fmi2GetFMUstate failed on a healthy instance");
        ok = 0;
        goto out;
    }
    for (k = 0; k < m; k++) {
        int illegal = 0;
        fmi2Status st;
        next_inputs(F, in, 0, &illegal); /* only legal inputs in the compared window */
        memcpy(U + (size_t)k * F->nin, in->u, sizeof(double) * (size_t)F->nin);
        if (set_inputs(F, c, in->u) != fmi2OK || (st = CALL(F_STEP, F->a.do_step(c, *t, 1e-3, fmi2True))) > fmi2Warning)
            break;
        *t += 1e-3;
        (*steps)++;
        get_outputs(F, c, Y + (size_t)k * n);
    }
    done = k;
    if (how > 0) { /* through the serialized form */
        size_t size = 0;
        fmi2Byte *buf;
        CHECK(CALL(F_SERSZ, F->a.ser_size(c, s, &size)) == fmi2OK && size > 0, "fmi2SerializedFMUstateSize failed");
        buf = malloc(size ? size : 1);
        CHECK(CALL(F_SER, F->a.serialize(c, s, buf, size)) == fmi2OK, "fmi2SerializeFMUstate failed");
        if (how == 2) { /* into a second, fresh instance */
            other = new_instance(F, "fuzz-restored");
            CHECK(other != NULL, "second instance failed");
            if (other) target = other;
        }
        /* a truncated copy must be refused: it would leave the end of the state undefined */
        if (size > 8) {
            fmi2FMUstate bad = NULL;
            fmi2Component probe = new_instance(F, "fuzz-probe");
            if (probe) {
                CHECK(CALL(F_DESER, F->a.deserialize(probe, buf, size - 8, &bad)) == fmi2Error,
                      "a serialized state 8 bytes short was accepted");
                if (bad) CALL(F_FREEST, F->a.free_state(probe, &bad));
                CALL(F_FREE, F->a.free_instance(probe));
            }
        }
        CHECK(CALL(F_DESER, F->a.deserialize(target, buf, size, &s2)) == fmi2OK, "fmi2DeSerializeFMUstate failed");
        free(buf);
    }
    if (CALL(F_SETST, F->a.set_state(target, s2 ? s2 : s)) != fmi2OK) {
        CHECK(0, "fmi2SetFMUstate refused a state the FMU gave (%s)", how ? "deserialized" : "direct");
        ok = 0;
        goto out;
    }
    *t = t0;
    for (k = 0; k < done; k++) {
        CHECK(set_inputs(F, target, U + (size_t)k * F->nin) == fmi2OK, "replayed inputs refused");
        CHECK(CALL(F_STEP, F->a.do_step(target, *t, 1e-3, fmi2True)) <= fmi2Warning, "replayed step failed");
        *t += 1e-3;
        get_outputs(F, target, y);
        if (memcmp(y, Y + (size_t)k * n, sizeof(double) * (size_t)n) != 0) {
            int j;
            for (j = 0; j < n && memcmp(&y[j], &Y[(size_t)k * n + j], sizeof(double)) == 0; j++) {}
            CHECK(0, "after a restore (%s) step %d differs: output vr %u %.17g, originally %.17g",
                  how == 0   ? "fmi2SetFMUstate"
                  : how == 1 ? "deserialized"
                             : "deserialized into a new instance",
                  k, F->vars[F->out[j]].vr, y[j], Y[(size_t)k * n + j]);
            ok = 0;
            break;
        }
    }
    if (ok && done >= 100) restores_ge100++;
    if (done < m) ok = 0; /* the original run ended early (a discarded step): c cannot go on */
out:
    if (s2) CALL(F_FREEST, F->a.free_state(target, &s2));
    if (s) CALL(F_FREEST, F->a.free_state(c, &s));
    if (other) CALL(F_FREE, F->a.free_instance(other));
    free(U);
    free(Y);
    free(y);
    return ok;
}

static void physical_sequence(Fuzz *F)
{
    int i, j, nsteps = rint_(4) < 3 ? 200 + rint_(600) : 20 + rint_(180), steps = 0, restore_at, healthy = 1;
    double t = 0.0;
    Inputs in;
    double *y = malloc(sizeof(double) * (size_t)(F->nout + 1));
    fmi2Component c = new_instance(F, "fuzz");
    in.u = calloc((size_t)F->nin + 1, sizeof(double));
    in.hold = calloc((size_t)F->nin + 1, sizeof(int));
    restore_at = nsteps >= 150 ? 10 + rint_(nsteps - 140) : -1;
    if (!c) {
        CHECK(0, "instantiate failed");
        goto out;
    }
    {
        int illegal = 0;
        next_inputs(F, &in, 0, &illegal);
    }
    if (start_run(F, c, in.u)) {
        for (i = 0; i < nsteps && steps < nsteps; i++) {
            int illegal = 0;
            fmi2Status st;
            unsigned long logs = F->env.log_count;
            if (steps == restore_at) {
                if (!restore_check(F, c, &t, &steps, &in, 100 + rint_(101))) {
                    healthy = 0; /* possibly discarded: only free it */
                    break;
                }
                continue;
            }
            next_inputs(F, &in, 1, &illegal);
            st = set_inputs(F, c, in.u);
            if (illegal) {
                CHECK(st == fmi2Error && F->env.log_count > logs, "an input out of its range was accepted (%d)", st);
                if (st != fmi2Error) break;
                /* the error state: reset must bring the instance back */
                CHECK(CALL(F_RESET, F->a.reset(c)) == fmi2OK, "fmi2Reset after an error failed");
                healthy = 0;
                break;
            }
            CHECK(st == fmi2OK, "legal inputs refused (%d)", st);
            st = CALL(F_STEP, F->a.do_step(c, t, 1e-3, fmi2True));
            if (st > fmi2Warning) { /* the solver may give up on random inputs: with a message */
                CHECK(F->env.log_count > logs, "fmi2DoStep returned %d without a message", st);
                CHECK(st == fmi2Discard || st == fmi2Error, "fmi2DoStep returned %d", st);
                healthy = st == fmi2Discard; /* terminate is legal after a discarded step */
                break;
            }
            t += 1e-3;
            steps++;
            get_outputs(F, c, y);
            for (j = 0; j < F->nout; j++)
                CHECK(!isnan(y[j]), "output vr %u is NaN at t = %g", F->vars[F->out[j]].vr, t);
            if (rint_(200) == 0) check_multi_get(F, c);
        }
        if (healthy) CHECK(CALL(F_TERM, F->a.terminate(c)) <= fmi2Warning, "fmi2Terminate failed");
    }
    if (steps >= 200) seq_ge200++;
    if (steps == 0) seq_nostep++;
    if ((unsigned long)steps > max_steps) max_steps = (unsigned long)steps;
    if (t > t_max_total) t_max_total = t;
    CALL(F_FREE, F->a.free_instance(c));
out:
    free(in.u);
    free(in.hold);
    free(y);
}

/* ---------------------------------------------------------------- hostile sequences */

/* A random variable of the type (index), or nvars (an unknown reference) now and then or when there is none. */
static int pick_var(const Fuzz *F, char type)
{
    int tries;
    if (rint_(20) == 0) return F->nvars;
    for (tries = 0; tries < 64; tries++) {
        int j = rint_(F->nvars);
        if (F->vars[j].type == type) return j;
    }
    for (tries = 0; tries < F->nvars; tries++)
        if (F->vars[tries].type == type) return tries;
    return F->nvars;
}

static void hostile_sequence(Fuzz *F)
{
    FmiApi *a = &F->a;
    int state, ncalls = 5 + rint_(60), nsteps = 0;
    double t = 0.0;
    fmi2Component c;
    fmi2FMUstate saved = NULL;
    int wrong_guid = rint_(20) == 0, bad_uri = rint_(20) == 0;
    const char *uri = bad_uri ? (rint_(2) ? "file:///no/such/folder" : "not a uri") : F->uri;
    call = -1;
    c = CALL(F_INST, a->instantiate("fuzz", fmi2CoSimulation, wrong_guid ? "{bad}" : F->guid, uri, &F->cb, fmi2False,
                                    rint_(2) ? fmi2True : fmi2False));
    if (wrong_guid) {
        CHECK(c == NULL, "a wrong GUID was accepted");
        if (c) CALL(F_FREE, a->free_instance(c));
        return;
    }
    if (!c) {
        CHECK(bad_uri, "instantiate failed");
        return;
    }
    state = S_INSTANTIATED;
    for (call = 0; call < ncalls; call++) {
        fmi2Status st;
        int legal, op;
        unsigned long logs_before = F->env.log_count;
        op = rint_(5) == 0             ? rint_(22)
             : state == S_INSTANTIATED ? (rint_(2) ? 0 : 1)
             : state == S_INIT         ? 2
                                       : (rint_(4) ? 3 : rint_(22));
        switch (op) {
        case 0:
            legal = state == S_INSTANTIATED;
            st = CALL(F_SETUP, a->setup(c, fmi2True, rint_(5) ? 1e-4 : -1.0, 0.0, fmi2False, 0.0));
            if (legal && st == fmi2OK) t = 0.0;
            if (legal && st != fmi2OK) legal = -1; /* a negative tolerance may be refused */
            break;
        case 1:
        case 20: /* enter initialization mode twice as often as the other calls */
            legal = state == S_INSTANTIATED;
            st = CALL(F_ENTER, a->enter_init(c));
            if (legal && st == fmi2OK) state = S_INIT;
            break;
        case 2:
            legal = state == S_INIT ? -1 : 0; /* a bad resource URI or value may fail initialisation */
            st = CALL(F_EXIT, a->exit_init(c));
            if (state == S_INIT && st <= fmi2Warning) state = S_STEP_OK;
            break;
        case 3: {
            double h = rint_(10) ? 0.001 * (1 + rint_(20)) : hostile_real(0.01);
            double tc = rint_(10) ? t : t + 1.0;
            int ok_args = h > 0 && isfinite(h) && tc == t;
            legal = state == S_STEP_OK;
            st = CALL(F_STEP, a->do_step(c, tc, h, fmi2True));
            if (legal && ok_args) {
                legal = -1; /* a step may be refused for its size (k * Ts, at most 1 s) */
                if (st <= fmi2Warning) {
                    t += h;
                    nsteps++;
                } else if (st == fmi2Discard)
                    state = S_STEP_FAILED;
                else
                    state = S_ERROR;
            } else if (legal) {
                CHECK(st == fmi2Error, "doStep(t=%g, h=%g) with bad arguments returned %d", tc, h, st);
                state = S_ERROR;
                legal = -1; /* checked here */
            }
            break;
        }
        case 4: { /* set: one to four references, duplicates allowed, sometimes an unknown one */
            fmi2ValueReference vr[4];
            fmi2Real r[4];
            fmi2Integer iv[4];
            fmi2Boolean b[4];
            fmi2String s[4];
            int n = 1 + rint_(4), i;
            char type = "RIBS"[rint_(4)];
            for (i = 0; i < n; i++) {
                int j = pick_var(F, type);
                vr[i] = j < F->nvars ? F->vars[j].vr : 100000u;
                r[i] = j < F->nvars ? (rint_(2) ? legal_real(&F->vars[j]) : hostile_real(F->vars[j].start)) : 1.0;
                iv[i] = j < F->nvars ? (fmi2Integer)(F->vars[j].start + rint_(5) - 2) : 0;
                b[i] = rint_(2);
                s[i] = rint_(4) ? "no/such/file.tir" : NULL;
            }
            legal = state == S_INSTANTIATED || state == S_INIT || state == S_STEP_OK ? -1 : 0;
            switch (type) {
            case 'R': st = CALL(F_SETR, a->set_real(c, vr, (size_t)n, rint_(10) ? r : NULL)); break;
            case 'I': st = CALL(F_SETI, a->set_integer(c, vr, (size_t)n, iv)); break;
            case 'B': st = CALL(F_SETB, a->set_boolean(c, vr, (size_t)n, b)); break;
            default: st = CALL(F_SETS, a->set_string(c, vr, (size_t)n, s)); break;
            }
            break;
        }
        case 5: { /* get: one to four references of one type, duplicates allowed */
            fmi2ValueReference vr[4];
            fmi2Real r[4];
            fmi2Integer iv[4];
            fmi2Boolean b[4];
            fmi2String s[4];
            int n = 1 + rint_(4), i, unknown = 0;
            char type = "RIBS"[rint_(4)];
            for (i = 0; i < n; i++) {
                int j = pick_var(F, type);
                vr[i] = j < F->nvars ? F->vars[j].vr : 100000u;
                unknown |= j == F->nvars;
            }
            switch (type) {
            case 'R': st = CALL(F_GETR, a->get_real(c, vr, (size_t)n, r)); break;
            case 'I': st = CALL(F_GETI, a->get_integer(c, vr, (size_t)n, iv)); break;
            case 'B': st = CALL(F_GETB, a->get_boolean(c, vr, (size_t)n, b)); break;
            default: st = CALL(F_GETS, a->get_string(c, vr, (size_t)n, s)); break;
            }
            legal = state == S_INSTANTIATED ? 0 : -1;
            if (state != S_INSTANTIATED && unknown) CHECK(st == fmi2Error, "unknown value reference was accepted");
            if (state != S_INSTANTIATED && state != S_ERROR && !unknown)
                CHECK(st == fmi2OK, "get of known references returned %d", st);
            break;
        }
        case 6:
            legal = state == S_STEP_OK || state == S_STEP_FAILED;
            st = CALL(F_TERM, a->terminate(c));
            if (legal && st <= fmi2Warning) state = S_TERMINATED;
            break;
        case 7: /* reset is legal in every state but fatal */
            legal = 1;
            st = CALL(F_RESET, a->reset(c));
            CHECK(st == fmi2OK, "fmi2Reset in state %d returned %d", state, st);
            if (st == fmi2OK) {
                state = S_INSTANTIATED;
                t = 0.0;
            }
            break;
        case 8:
            legal = 1;
            if (saved) CALL(F_FREEST, a->free_state(c, &saved));
            saved = NULL;
            st = CALL(F_GETST, a->get_state(c, &saved));
            break;
        case 9:
            legal = saved ? 1 : -1;
            st = CALL(F_SETST, a->set_state(c, saved));
            if (!saved)
                CHECK(st == fmi2Error, "setFMUstate(NULL) returned %d", st);
            else
                CHECK(st == fmi2OK, "setFMUstate refused a state this instance gave (%d)", st);
            /* the snapshot carries its own call-sequence state and time: forget ours */
            if (saved && st == fmi2OK) {
                fmi2Real lt;
                state = -1;
                if (a->get_real_status(c, fmi2LastSuccessfulTime, &lt) == fmi2OK) t = lt;
            }
            break;
        case 10: {
            size_t n = 0;
            legal = -1;
            st = saved ? CALL(F_SERSZ, a->ser_size(c, saved, &n)) : CALL(F_SERSZ, a->ser_size(c, NULL, &n));
            if (saved && st == fmi2OK && n > 0 && n < (1u << 26)) {
                fmi2Byte *buf = malloc(n);
                fmi2FMUstate back = NULL;
                if (CALL(F_SER, a->serialize(c, saved, buf, n)) == fmi2OK) {
                    int cut = rint_(3) == 0, flip = rint_(3) == 0;
                    size_t len = cut ? (size_t)rint_((int)n) : n;
                    if (flip) buf[rint_((int)n)] ^= 0x5a;
                    st = CALL(F_DESER, a->deserialize(c, buf, len, &back));
                    if (cut || flip) CHECK(st == fmi2Error, "a truncated or corrupted state was accepted");
                    if (back) CALL(F_FREEST, a->free_state(c, &back));
                }
                free(buf);
            }
            break;
        }
        case 11:
            legal = -1;
            st = CALL(F_LOG, a->set_logging(c, rint_(2), rint_(3) == 0 ? 1 : 0,
                                            (const fmi2String[]){ rint_(2) ? "logEvents" : "noSuchCategory" }));
            break;
        case 12:
            legal = 0; /* no asynchronous steps: nothing to cancel */
            st = CALL(F_CANCEL, a->cancel(c));
            break;
        case 13: {
            fmi2Real lt;
            legal = state == S_STEP_OK || state == S_STEP_FAILED || state == S_TERMINATED ? 1 : 0;
            if (state == S_ERROR) legal = -1;
            st = CALL(F_RSTAT, a->get_real_status(c, fmi2LastSuccessfulTime, &lt));
            break;
        }
        case 14: { /* NULL arrays with a non-zero count */
            fmi2ValueReference vr = 0;
            legal = -1;
            st = rint_(2) ? CALL(F_GETR, a->get_real(c, NULL, 1, NULL)) : CALL(F_SETR, a->set_real(c, &vr, 1, NULL));
            CHECK(st == fmi2Error, "NULL value array was accepted (%d)", st);
            if (state == S_INSTANTIATED || state == S_INIT || state == S_STEP_OK) state = S_ERROR;
            break;
        }
        case 15: { /* zero-length arrays: legal wherever the function is, whatever the pointers */
            legal = -1;
            st = rint_(2) ? CALL(F_GETI, a->get_integer(c, NULL, 0, NULL))
                          : CALL(F_SETB, a->set_boolean(c, NULL, 0, NULL));
            break;
        }
        case 16: {
            fmi2Status v;
            legal = -1;
            st = CALL(F_STAT, F->m.status(c, rint_(2) ? fmi2DoStepStatus : fmi2PendingStatus, &v));
            break;
        }
        case 17: {
            fmi2Integer iv;
            fmi2Boolean bv;
            fmi2String sv;
            legal = -1;
            switch (rint_(3)) {
            case 0: st = CALL(F_ISTAT, F->m.istatus(c, fmi2LastSuccessfulTime, &iv)); break;
            case 1: st = CALL(F_BSTAT, F->m.bstatus(c, fmi2Terminated, &bv)); break;
            default: st = CALL(F_SSTAT, F->m.sstatus(c, fmi2PendingStatus, &sv)); break;
            }
            break;
        }
        case 18:
            legal = -1;
            CHECK(strcmp(CALL(F_PLATFORM, F->m.platform()), fmi2TypesPlatform) == 0, "wrong types platform");
            CHECK(strcmp(CALL(F_VERSION, F->m.version()), fmi2Version) == 0, "wrong FMI version");
            st = fmi2OK;
            break;
        case 19: { /* capabilities the FMUs do not declare: refused with a message */
            fmi2ValueReference vr = F->nvars ? F->vars[0].vr : 0;
            fmi2Real x = 0.0, dx = 1.0;
            fmi2Integer order = 1;
            legal = -1;
            switch (rint_(3)) {
            case 0: st = CALL(F_DIRDER, F->m.dirder(c, &vr, 1, &vr, 1, &dx, &x)); break;
            case 1: st = CALL(F_SETDER, F->m.setder(c, &vr, 1, &order, &dx)); break;
            default: st = CALL(F_GETDER, F->m.getder(c, &vr, 1, &order, &x)); break;
            }
            CHECK(st == fmi2Error, "an undeclared capability returned %d", st);
            break;
        }
        default: /* free the saved state early */
            legal = 1;
            st = saved ? CALL(F_FREEST, a->free_state(c, &saved)) : fmi2OK;
            break;
        }
        /* FMI 2.0, 2.1.3: after fmi2Error only getters, state access, reset and free are allowed. */
        if (st == fmi2Error && state != -1 && op != 7) state = S_ERROR;
        if (legal == 0 && state != -1) {
            illegal_total++;
            CHECK(st == fmi2Error, "op %d illegal in state %d returned %d", op, state, st);
        }
        if (legal == 1 && op != 7) CHECK(st <= fmi2Warning, "op %d legal in state %d returned %d", op, state, st);
        /* fmi2Discard from a status query is the standard's "not available" answer, not a failure */
        if (st != fmi2OK && !((op == 16 || op == 17) && st == fmi2Discard))
            CHECK(F->env.log_count > logs_before, "op %d returned %d without a log message", op, st);
        if (state == -1) break; /* unknown state after restore: start a new sequence */
        if (state == S_ERROR && rint_(4) == 0) break;
    }
    if (nsteps == 0) seq_nostep++;
    if (saved) CALL(F_FREEST, a->free_state(c, &saved));
    CALL(F_FREE, a->free_instance(c));
}

/* Every function once, in a legal order, so that even a short run calls them all. */
static void tour(Fuzz *F)
{
    FmiApi *a = &F->a;
    fmi2Component c = new_instance(F, "fuzz-tour");
    fmi2ValueReference vr[4];
    fmi2Real r = 0.0, dx = 1.0;
    fmi2Integer iv = 0, order = 1;
    fmi2Boolean bv = 0;
    fmi2String sv = NULL;
    fmi2Status sst;
    fmi2FMUstate s = NULL, s2 = NULL;
    size_t size = 0;
    fmi2Byte *buf;
    int i, j[4];
    const char types[4] = { 'R', 'I', 'B', 'S' };
    CHECK(strcmp(CALL(F_PLATFORM, F->m.platform()), fmi2TypesPlatform) == 0, "wrong types platform");
    CHECK(strcmp(CALL(F_VERSION, F->m.version()), fmi2Version) == 0, "wrong FMI version");
    if (!c) {
        CHECK(0, "instantiate failed");
        return;
    }
    for (i = 0; i < 4; i++) { /* the first variable of each type; an FMU without one gets nvr = 0 */
        for (j[i] = 0; j[i] < F->nvars && F->vars[j[i]].type != types[i]; j[i]++) {}
        vr[i] = j[i] < F->nvars ? F->vars[j[i]].vr : 0u;
    }
    CALL(F_LOG, a->set_logging(c, fmi2True, 0, NULL));
    CHECK(CALL(F_SETUP, a->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0)) == fmi2OK, "tour: setup failed");
    CHECK(CALL(F_ENTER, a->enter_init(c)) == fmi2OK, "tour: enter init failed");
    CHECK(CALL(F_GETR, a->get_real(c, &vr[0], j[0] < F->nvars, &r)) == fmi2OK, "tour: get real failed");
    CHECK(CALL(F_GETI, a->get_integer(c, &vr[1], j[1] < F->nvars, &iv)) == fmi2OK, "tour: get integer failed");
    CHECK(CALL(F_GETB, a->get_boolean(c, &vr[2], j[2] < F->nvars, &bv)) == fmi2OK, "tour: get boolean failed");
    CHECK(CALL(F_GETS, a->get_string(c, &vr[3], j[3] < F->nvars, &sv)) == fmi2OK, "tour: get string failed");
    /* zero-length sets: legal in initialization mode whatever the references */
    CALL(F_SETR, a->set_real(c, &vr[0], 0, &r));
    CALL(F_SETI, a->set_integer(c, &vr[1], 0, &iv));
    CALL(F_SETB, a->set_boolean(c, &vr[2], 0, &bv));
    CALL(F_SETS, a->set_string(c, &vr[3], 0, &sv));
    CHECK(CALL(F_EXIT, a->exit_init(c)) <= fmi2Warning, "tour: exit init failed");
    CHECK(CALL(F_STEP, a->do_step(c, 0.0, 1e-3, fmi2True)) <= fmi2Warning, "tour: step failed");
    CALL(F_RSTAT, a->get_real_status(c, fmi2LastSuccessfulTime, &r));
    CALL(F_STAT, F->m.status(c, fmi2DoStepStatus, &sst));
    CALL(F_ISTAT, F->m.istatus(c, fmi2LastSuccessfulTime, &iv));
    CALL(F_BSTAT, F->m.bstatus(c, fmi2Terminated, &bv));
    CALL(F_SSTAT, F->m.sstatus(c, fmi2PendingStatus, &sv));
    CHECK(CALL(F_GETST, a->get_state(c, &s)) == fmi2OK, "tour: get state failed");
    CHECK(CALL(F_SERSZ, a->ser_size(c, s, &size)) == fmi2OK, "tour: state size failed");
    buf = malloc(size ? size : 1);
    CHECK(CALL(F_SER, a->serialize(c, s, buf, size)) == fmi2OK, "tour: serialize failed");
    CHECK(CALL(F_DESER, a->deserialize(c, buf, size, &s2)) == fmi2OK, "tour: deserialize failed");
    free(buf);
    CHECK(CALL(F_SETST, a->set_state(c, s2)) == fmi2OK, "tour: set state failed");
    CALL(F_FREEST, a->free_state(c, &s2));
    CALL(F_FREEST, a->free_state(c, &s));
    CHECK(CALL(F_TERM, a->terminate(c)) <= fmi2Warning, "tour: terminate failed");
    CHECK(CALL(F_RESET, a->reset(c)) == fmi2OK, "tour: reset failed");
    /* what the FMUs do not declare: refused with fmi2Error */
    CHECK(CALL(F_CANCEL, a->cancel(c)) == fmi2Error, "tour: cancel accepted");
    CALL(F_RESET, a->reset(c));
    CHECK(CALL(F_DIRDER, F->m.dirder(c, vr, 1, vr, 1, &dx, &r)) == fmi2Error, "tour: directional derivative");
    CALL(F_RESET, a->reset(c));
    CHECK(CALL(F_SETDER, F->m.setder(c, vr, 1, &order, &dx)) == fmi2Error, "tour: input derivatives");
    CALL(F_RESET, a->reset(c));
    CHECK(CALL(F_GETDER, F->m.getder(c, vr, 1, &order, &r)) == fmi2Error, "tour: output derivatives");
    CALL(F_FREE, a->free_instance(c));
}

static int load_more(FmiLib lib, FmiMore *m)
{
#define MORE(field, name) fmi_api_symbol(lib, name, &m->field, sizeof m->field)
    return MORE(status, "fmi2GetStatus") | MORE(istatus, "fmi2GetIntegerStatus") |
           MORE(bstatus, "fmi2GetBooleanStatus") | MORE(sstatus, "fmi2GetStringStatus") |
           MORE(platform, "fmi2GetTypesPlatform") | MORE(version, "fmi2GetVersion") |
           MORE(dirder, "fmi2GetDirectionalDerivative") | MORE(setder, "fmi2SetRealInputDerivatives") |
           MORE(getder, "fmi2GetRealOutputDerivatives");
#undef MORE
}

int main(int argc, char **argv)
{
    static Fuzz F;
    int nseq, i, nfn = 0, physical = 0;
    FILE *f;
    char line[256];
    if (argc != 7) {
        fprintf(stderr, "usage: %s LIB.so GUID RESOURCE_URI VARS.txt SEQUENCES SEED\n", argv[0]);
        return 2;
    }
    if (fmi_api_open(argv[1], &F.a) != 0 || load_more(F.a.lib, &F.m) != 0) return 2;
    f = fopen(argv[4], "r");
    if (!f) {
        perror(argv[4]);
        return 2;
    }
    while (F.nvars < 4096 && fgets(line, sizeof line, f)) {
        Var *v = &F.vars[F.nvars];
        if (sscanf(line, "%u %c %c %c %lf %lf %lf", &v->vr, &v->type, &v->causality, &v->variability, &v->start,
                   &v->min, &v->max) != 7)
            continue;
        if (v->type == 'R' && v->causality == 'i' && F.nin < 512) F.in[F.nin++] = F.nvars;
        if (v->type == 'R' && v->causality == 'o' && F.nout < 1024) F.out[F.nout++] = F.nvars;
        F.nvars++;
    }
    fclose(f);
    F.guid = argv[2];
    F.uri = argv[3];
    nseq = atoi(argv[5]);
    rng_state = strtoull(argv[6], NULL, 10) * 0x9E3779B97F4A7C15ULL + 1;
    F.cb.logger = logger;
    F.cb.allocateMemory = calloc;
    F.cb.freeMemory = free;
    F.cb.stepFinished = NULL;
    F.cb.componentEnvironment = &F.env;
    for (seq = 0; seq < nseq; seq++) {
        if (seq % 1000 == 0) tour(&F);
        if (rint_(5) == 0)
            hostile_sequence(&F);
        else {
            physical++;
            physical_sequence(&F);
        }
    }
    for (i = 0; i < F_N; i++) calls_total += fn_calls[i];
    for (i = 0; i < F_N; i++) nfn += fn_calls[i] > 0;
    printf("fuzz: %d sequences (%d physical), %lu calls (mean %.1f per sequence), %lu illegal calls checked, "
           "%lu failures\n",
           nseq, physical, calls_total, (double)calls_total / (nseq ? nseq : 1), illegal_total, failures);
    printf("coverage: %.1f %% of sequences with >= 200 steps, %.1f %% without a step, longest %lu steps "
           "(%.3g s), %lu restores followed by >= 100 steps, %d of %d functions called\n",
           100.0 * seq_ge200 / (nseq ? nseq : 1), 100.0 * seq_nostep / (nseq ? nseq : 1), max_steps, t_max_total,
           restores_ge100, nfn, F_N);
    for (i = 0; i < F_N; i++)
        if (!fn_calls[i]) printf("never called: %s\n", FN_NAMES[i]);
    fmi_api_close(&F.a);
    return failures ? 1 : 0;
}
