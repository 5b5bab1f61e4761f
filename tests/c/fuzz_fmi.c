/* Call-sequence fuzzer for FMI 2.0 co-simulation FMUs.
 *
 * Drives random sequences of fmi2* calls with random, often hostile arguments
 * (NULL pointers, NaN, negative and huge step sizes, unknown value references,
 * a wrong GUID, calls after terminate) into an FMU binary. It keeps its own
 * model of the FMI 2.0 call-sequence rules, written from the standard's state
 * table independently of src/fmi/, and checks that every call the standard
 * forbids is answered with fmi2Error and a log message, and that every status
 * other than fmi2OK comes with a log message. Build it with ASan/UBSan and
 * load an FMU built the same way: any memory error aborts the run.
 *
 * usage: fuzz_fmi LIB.so GUID RESOURCE_URI VARS.txt SEQUENCES SEED
 * VARS.txt: one line per variable: "vr type causality variability start"
 *   type R/I/B/S, causality p/i/o/l/c, variability c/f/t/d/k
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
    double start;
} Var;


/* The standard's states, as the fuzzer tracks them. */
enum { S_INSTANTIATED, S_INIT, S_STEP_OK, S_STEP_FAILED, S_TERMINATED, S_ERROR };

typedef struct {
    unsigned long log_count;
} LogEnv;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    LogEnv *e = env;
    (void)name, (void)status, (void)category, (void)message;
    if (e) e->log_count++;
}

static uint64_t rng_state;
static uint64_t rnd(void) { /* xorshift64*: deterministic for a seed */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 2685821657736338717ULL;
}
static int rint_(int n) { return (int)(rnd() % (uint64_t)n); }
static double runif(void) { return (double)(rnd() >> 11) / 9007199254740992.0; }

static double hostile_real(double start) {
    switch (rint_(8)) {
    case 0: return NAN;
    case 1: return INFINITY;
    case 2: return -1e30;
    case 3: return 1e30;
    case 4: return -start;
    default: return start * (0.5 + runif());
    }
}

static unsigned long failures;
#define CHECK(cond, ...)                                                                                           \
    do {                                                                                                           \
        if (!(cond)) {                                                                                             \
            failures++;                                                                                            \
            fprintf(stderr, "FAIL seq %d call %d: ", seq, call);                                                   \
            fprintf(stderr, __VA_ARGS__);                                                                          \
            fputc('\n', stderr);                                                                                   \
        }                                                                                                          \
    } while (0)

int main(int argc, char **argv) {
    FmiApi a;
    Var vars[4096];
    int nvars = 0, nseq, seq, call;
    FILE *f;
    char line[256];
    LogEnv env = {0};
    fmi2CallbackFunctions cb;
    unsigned long calls_total = 0, illegal_total = 0;
    if (argc != 7) {
        fprintf(stderr, "usage: %s LIB.so GUID RESOURCE_URI VARS.txt SEQUENCES SEED\n", argv[0]);
        return 2;
    }
    if (fmi_api_open(argv[1], &a) != 0) return 2;
    f = fopen(argv[4], "r");
    if (!f) {
        perror(argv[4]);
        return 2;
    }
    while (nvars < 4096 && fgets(line, sizeof line, f)) {
        Var *v = &vars[nvars];
        if (sscanf(line, "%u %c %c %c %lf", &v->vr, &v->type, &v->causality, &v->variability, &v->start) == 5) nvars++;
    }
    fclose(f);
    nseq = atoi(argv[5]);
    rng_state = strtoull(argv[6], NULL, 10) * 0x9E3779B97F4A7C15ULL + 1;
    cb.logger = logger;
    cb.allocateMemory = calloc;
    cb.freeMemory = free;
    cb.stepFinished = NULL;
    cb.componentEnvironment = &env;

    for (seq = 0; seq < nseq; seq++) {
        int state, ncalls = 5 + rint_(40);
        double t = 0.0;
        fmi2Component c;
        fmi2FMUstate saved = NULL;
        int wrong_guid = rint_(20) == 0;
        call = -1;
        c = a.instantiate("fuzz", fmi2CoSimulation, wrong_guid ? "{bad}" : argv[2], argv[3], &cb, fmi2False,
                          rint_(2) ? fmi2True : fmi2False);
        if (wrong_guid) {
            CHECK(c == NULL, "a wrong GUID was accepted");
            if (c) a.free_instance(c);
            continue;
        }
        if (!c) {
            CHECK(0, "instantiate failed");
            continue;
        }
        state = S_INSTANTIATED;
        for (call = 0; call < ncalls; call++) {
            fmi2Status st;
            int legal, op;
            unsigned long logs_before = env.log_count;
            /* Bias towards the normal life cycle so sequences get deep into stepping. */
            op = rint_(6) == 0 ? rint_(16)
                 : state == S_INSTANTIATED ? (rint_(2) ? 0 : 1)
                 : state == S_INIT        ? 2
                                          : (rint_(4) ? 3 : rint_(16));
            switch (op) {
            case 0:
                legal = state == S_INSTANTIATED;
                st = a.setup(c, fmi2True, rint_(5) ? 1e-4 : -1.0, 0.0, fmi2False, 0.0);
                if (legal && st == fmi2OK) t = 0.0;
                break;
            case 1:
                legal = state == S_INSTANTIATED;
                st = a.enter_init(c);
                if (legal && st == fmi2OK) state = S_INIT;
                break;
            case 2:
                legal = state == S_INIT;
                st = a.exit_init(c);
                if (legal && st <= fmi2Warning) state = S_STEP_OK;
                break;
            case 3: {
                double h = rint_(10) ? 0.001 * (1 + rint_(20)) : hostile_real(0.01);
                double tc = rint_(10) ? t : t + 1.0;
                int ok_args = h > 0 && isfinite(h) && tc == t;
                legal = state == S_STEP_OK;
                st = a.do_step(c, tc, h, fmi2True);
                if (legal && ok_args) {
                    if (st <= fmi2Warning) t += h;
                    else if (st == fmi2Discard) state = S_STEP_FAILED;
                    else state = S_ERROR;
                } else if (legal) {
                    CHECK(st == fmi2Error, "doStep(t=%g, h=%g) with bad arguments returned %d", tc, h, st);
                    state = S_ERROR;
                }
                break;
            }
            case 4: {
                int k = rint_(nvars + 1);
                fmi2ValueReference vr = k < nvars ? vars[k].vr : 100000u;
                fmi2Real r = k < nvars ? hostile_real(vars[k].start) : 1.0;
                fmi2Integer iv = k < nvars ? (fmi2Integer)(vars[k].start + rint_(5) - 2) : 0;
                fmi2Boolean b = rint_(2);
                fmi2String s = rint_(4) ? "no/such/file.tir" : NULL;
                legal = state == S_INSTANTIATED || state == S_INIT || state == S_STEP_OK;
                switch (k < nvars ? vars[k].type : 'R') {
                case 'R': st = a.set_real(c, &vr, 1, rint_(10) ? &r : NULL); break;
                case 'I': st = a.set_integer(c, &vr, 1, &iv); break;
                case 'B': st = a.set_boolean(c, &vr, 1, &b); break;
                default: st = a.set_string(c, &vr, 1, &s); break;
                }
                /* Setting a value may be refused for good reasons; an error then ends the instance. */
                if (legal && st == fmi2Error) state = S_ERROR;
                if (!legal) legal = 0;
                else legal = -1; /* outcome not predicted */
                break;
            }
            case 5: {
                int k = rint_(nvars + 1);
                fmi2ValueReference vr = k < nvars ? vars[k].vr : 100000u;
                fmi2Real r;
                fmi2Integer iv;
                fmi2Boolean b;
                fmi2String s;
                int readable = state != S_INSTANTIATED;
                switch (k < nvars ? vars[k].type : 'R') {
                case 'R': st = a.get_real(c, &vr, 1, &r); break;
                case 'I': st = a.get_integer(c, &vr, 1, &iv); break;
                case 'B': st = a.get_boolean(c, &vr, 1, &b); break;
                default: st = a.get_string(c, &vr, 1, &s); break;
                }
                legal = readable ? (k < nvars ? 1 : -1) : 0;
                if (readable && k == nvars) CHECK(st == fmi2Error, "unknown value reference was accepted");
                break;
            }
            case 6:
                legal = state == S_STEP_OK || state == S_STEP_FAILED;
                st = a.terminate(c);
                if (legal && st <= fmi2Warning) state = S_TERMINATED;
                break;
            case 7:
                legal = 1;
                st = a.reset(c);
                if (st == fmi2OK) {
                    state = S_INSTANTIATED;
                    t = 0.0;
                }
                break;
            case 8:
                legal = 1;
                if (saved) a.free_state(c, &saved);
                saved = NULL;
                st = a.get_state(c, &saved);
                break;
            case 9:
                legal = saved ? 1 : -1;
                st = a.set_state(c, saved);
                if (!saved) CHECK(st == fmi2Error, "setFMUstate(NULL) returned %d", st);
                /* The saved snapshot carries its own call-sequence state and time: forget ours. */
                if (saved && st == fmi2OK) {
                    fmi2Real lt;
                    state = -1;
                    if (a.get_real_status(c, fmi2LastSuccessfulTime, &lt) == fmi2OK) t = lt;
                }
                break;
            case 10: {
                size_t n = 0;
                legal = -1;
                st = saved ? a.ser_size(c, saved, &n) : a.ser_size(c, NULL, &n);
                if (saved && st == fmi2OK && n > 0 && n < (1u << 26)) {
                    fmi2Byte *buf = malloc(n);
                    fmi2FMUstate back = NULL;
                    if (a.serialize(c, saved, buf, n) == fmi2OK) {
                        size_t cut = rint_(3) == 0 ? (size_t)rint_((int)n) : n;
                        if (rint_(3) == 0) buf[rint_((int)n)] ^= 0x5a;
                        st = a.deserialize(c, buf, cut, &back);
                        if (back) a.free_state(c, &back);
                    }
                    free(buf);
                }
                break;
            }
            case 11:
                legal = -1;
                st = a.set_logging(c, rint_(2), rint_(3) == 0 ? 1 : 0,
                                   (const fmi2String[]){rint_(2) ? "logEvents" : "noSuchCategory"});
                break;
            case 12:
                legal = 0;
                st = a.cancel(c);
                break;
            case 13: {
                fmi2Real lt;
                legal = state == S_STEP_OK || state == S_STEP_FAILED || state == S_TERMINATED ? 1 : 0;
                st = a.get_real_status(c, fmi2LastSuccessfulTime, &lt);
                break;
            }
            case 14: {
                /* NULL arrays with a non-zero count */
                fmi2ValueReference vr = 0;
                legal = -1;
                st = rint_(2) ? a.get_real(c, NULL, 1, NULL) : a.set_real(c, &vr, 1, NULL);
                CHECK(st == fmi2Error, "NULL value array was accepted (%d)", st);
                if (state == S_INSTANTIATED || state == S_INIT || state == S_STEP_OK) state = S_ERROR;
                break;
            }
            default:
                legal = state == S_INSTANTIATED;
                st = a.enter_init(c);
                if (legal && st == fmi2OK) state = S_INIT;
                break;
            }
            calls_total++;
            /* FMI 2.0, 2.1.3: after fmi2Error only getters, state access, reset and free are allowed. */
            if (st == fmi2Error && state != -1 && op != 7) state = S_ERROR;
            if (legal == 0 && state != -1) {
                illegal_total++;
                CHECK(st == fmi2Error, "op %d illegal in state %d returned %d", op, state, st);
            }
            if (st != fmi2OK) CHECK(env.log_count > logs_before, "op %d returned %d without a log message", op, st);
            if (state == -1) break; /* unknown state after restore: start a new sequence */
            if (state == S_ERROR && rint_(4) == 0) break;
        }
        if (saved) a.free_state(c, &saved);
        a.free_instance(c);
    }
    printf("fuzz: %d sequences, %lu calls, %lu illegal calls checked, %lu failures\n", nseq, calls_total,
           illegal_total, failures);
    fmi_api_close(&a);
    return failures ? 1 : 0;
}
