/* Life-cycle harness for FMI 2.0 co-simulation FMUs.
 *
 *   cycle_fmi LIB.so GUID RESOURCE_URI SETUP.txt CYCLES STEPS H THREADS
 *
 * SETUP.txt lines: "R vr value" (Real start value / input held constant),
 * "I vr value", "B vr value", "S vr text" (String parameter), "O vr" (Real
 * output to record). Each cycle instantiates, sets the values, initialises,
 * takes STEPS steps of size H, records the outputs after the last step, and
 * frees the instance. With THREADS > 1 that many instances run concurrently,
 * one per thread, and their outputs must equal, bit for bit, those of the same
 * runs done one after another (printed as "threads: identical" or a diff).
 * Each cycle also takes the FMU state half way through and restores it (get,
 * serialize, deserialize, set), and after the run resets the instance, goes
 * through two refused calls (the error state) and a second initialisation.
 * Under valgrind the cycles check that nothing leaks and nothing reads
 * uninitialised memory.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi_api.h"

#define MAXV 256

typedef struct {
    char kind;
    fmi2ValueReference vr;
    double value;
    char text[1024];
} Item;

typedef struct {
    const FmiApi *api;
    const char *guid, *uri;
    const Item *items;
    int nitems, steps, nout;
    double h;
    double out[MAXV];
    int status;
} Run;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env, (void)category;
    if (status >= fmi2Warning) fprintf(stderr, "[%s] %d: %s\n", name, (int)status, message);
}

/* Every state function once: get, serialize, deserialize, set (the same state: the run goes on unchanged). */
static int state_round_trip(const FmiApi *a, fmi2Component c)
{
    fmi2FMUstate s = NULL, back = NULL;
    size_t n = 0;
    fmi2Byte *buf;
    int st = a->get_state(c, &s);
    st |= a->ser_size(c, s, &n);
    buf = malloc(n ? n : 1);
    st |= a->serialize(c, s, buf, n);
    st |= a->deserialize(c, buf, n, &back);
    free(buf);
    st |= a->set_state(c, back);
    st |= a->free_state(c, &back);
    st |= a->free_state(c, &s);
    return st;
}

/* After a run: reset, refused calls (the error state), reset again, a second initialisation, a state taken
 * twice into the same buffer. Returns fmi2Error only if something that must work did not. */
static int error_paths(const FmiApi *a, fmi2Component c)
{
    const fmi2ValueReference unknown = 0x7fffffffu;
    const fmi2Real nan_value = NAN;
    fmi2Real x;
    fmi2FMUstate left = NULL;
    int st = a->reset(c);
    if (a->get_real(c, &unknown, 1, &x) != fmi2Error) st |= fmi2Error; /* unknown reference: error state */
    st |= a->reset(c);
    if (a->set_real(c, &unknown, 1, &nan_value) != fmi2Error) st |= fmi2Error;
    st |= a->reset(c);
    st |= a->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    st |= a->enter_init(c);
    st |= a->exit_init(c);
    st |= a->get_state(c, &left);
    st |= a->get_state(c, &left); /* overwritten in place */
    st |= a->free_state(c, &left);
    return st;
}

static int run_once(Run *r)
{
    const FmiApi *a = r->api;
    fmi2CallbackFunctions cb = { logger, calloc, free, NULL, NULL };
    fmi2Component c = a->instantiate("cycle", fmi2CoSimulation, r->guid, r->uri, &cb, fmi2False, fmi2False);
    int i, k = 0, st = 0;
    double t = 0.0;
    if (!c) return -1;
    st |= a->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    for (i = 0; i < r->nitems; i++) {
        const Item *it = &r->items[i];
        fmi2Integer iv = (fmi2Integer)it->value;
        fmi2Boolean bv = it->value != 0;
        fmi2String sv = it->text;
        if (it->kind == 'R') st |= a->set_real(c, &it->vr, 1, &it->value);
        if (it->kind == 'I') st |= a->set_integer(c, &it->vr, 1, &iv);
        if (it->kind == 'B') st |= a->set_boolean(c, &it->vr, 1, &bv);
        if (it->kind == 'S') st |= a->set_string(c, &it->vr, 1, &sv);
    }
    st |= a->enter_init(c);
    st |= a->exit_init(c);
    for (i = 0; i < r->steps && st <= fmi2Warning; i++) {
        if (i == r->steps / 2) st |= state_round_trip(a, c);
        st |= a->do_step(c, t, r->h, fmi2True);
        t += r->h;
    }
    for (i = 0; i < r->nitems; i++)
        if (r->items[i].kind == 'O') st |= a->get_real(c, &r->items[i].vr, 1, &r->out[k++]);
    r->nout = k;
    if (st <= fmi2Warning) st |= a->terminate(c);
    if (st <= fmi2Warning) st |= error_paths(a, c);
    a->free_instance(c);
    r->status = st;
    return st;
}

static void *thread_main(void *arg)
{
    run_once(arg);
    return NULL;
}

int main(int argc, char **argv)
{
    static Item items[MAXV];
    static Run runs[64];
    FmiApi a;
    FILE *f;
    char line[1200];
    int nitems = 0, cycles, steps, nthreads, i, j, bad = 0;
    double h;
    if (argc != 9) {
        fprintf(stderr, "usage: %s LIB.so GUID RESOURCE_URI SETUP.txt CYCLES STEPS H THREADS\n", argv[0]);
        return 2;
    }
    if (fmi_api_open(argv[1], &a) != 0) return 2;
    f = fopen(argv[4], "r");
    if (!f) {
        perror(argv[4]);
        return 2;
    }
    while (nitems < MAXV && fgets(line, sizeof line, f)) {
        Item *it = &items[nitems];
        unsigned vr;
        int n = 0;
        line[strcspn(line, "\n")] = '\0';
        if (sscanf(line, " %c %u %n", &it->kind, &vr, &n) < 2) continue;
        it->vr = vr;
        if (it->kind == 'S')
            snprintf(it->text, sizeof it->text, "%s", line + n);
        else if (it->kind != 'O')
            it->value = strtod(line + n, NULL);
        nitems++;
    }
    fclose(f);
    cycles = atoi(argv[5]);
    steps = atoi(argv[6]);
    h = strtod(argv[7], NULL);
    nthreads = atoi(argv[8]);
    if (nthreads < 1 || nthreads > 64) nthreads = 1;
    for (i = 0; i < nthreads; i++) {
        Run r0 = { &a, argv[2], argv[3], items, nitems, steps, 0, h, { 0 }, 0 };
        runs[i] = r0;
    }
    for (i = 0; i < cycles; i++) {
        if (run_once(&runs[0]) > fmi2Warning) {
            fprintf(stderr, "cycle %d failed with status %d\n", i, runs[0].status);
            return 1;
        }
    }
    printf("cycles: %d ok\n", cycles);
    for (j = 0; j < runs[0].nout; j++) printf("out %d %.17g\n", j, runs[0].out[j]);
    if (nthreads > 1) {
        pthread_t th[64];
        Run seq = runs[0];
        for (i = 0; i < nthreads; i++) pthread_create(&th[i], NULL, thread_main, &runs[i]);
        for (i = 0; i < nthreads; i++) pthread_join(th[i], NULL);
        for (i = 0; i < nthreads; i++) {
            if (runs[i].status > fmi2Warning || runs[i].nout != seq.nout ||
                memcmp(runs[i].out, seq.out, sizeof(double) * (size_t)seq.nout) != 0) {
                fprintf(stderr, "thread %d differs from the sequential run\n", i);
                bad = 1;
            }
        }
        printf("threads: %d %s\n", nthreads, bad ? "DIFFERENT" : "identical");
    }
    fmi_api_close(&a);
    return bad;
}
