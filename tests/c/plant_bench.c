/* Benchmark / profiling harness of the plant linked directly with the framework:
 * a stop from v0 = 100 km/h stepped at 1 ms through the fmi2 API.
 *   usage: plant_bench RESOURCE_DIR [mode] [rtol] [repeats]
 *   mode 0: valves open (locked-wheel stop)
 *   mode 1: ABS-like valve pattern, the command changes every step
 *   mode 2: pseudo-random commands in [-1, 1] every step (worst case)
 *   mode 3: the per-wheel slip-threshold ABS of tests/support/plant_run.py --bench (dump above
 *           15 % slip, hold above 8 %, apply below, never the same command twice), to
 *           0.5 m/s as there
 *   mode 4: open-loop replay of the valve commands in $PLANT_BENCH_REPLAY (a trace file
 *           written by another run, lines "t u_fl u_fr u_rl u_rr [p_master]"; with the
 *           sixth column the master pressure [Pa] is replayed too), for accuracy
 *           comparisons free of the feedback's threshold decisions and for replaying the
 *           commands of a co-simulated ABS stop
 * rtol 0: the FMU's default tolerance. The time reported is the best of `repeats` runs
 * (process CPU time). Outside the timed loop, at step 400 (mid-stop, ABS cycling), the cost
 * of one right-hand side evaluation (plant_rhs: vehicle, four tyres, hydraulics) is timed on a
 * copy of the plant's state ("rhs_us").
 * PLANT_BENCH_PBAR sets the master pressure [bar] (default 150); PLANT_BENCH_INTS="name=value ..."
 * sets Integer parameters (e.g. fast_kernels=0 analytic_jac=0) before initialization.
 * With PLANT_BENCH_TRACE=file, t u_fl..rr v_x s omega_fl..rr p_fl..rr is written every step. */
#define _POSIX_C_SOURCE 199309L
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#include "fmu.h"
#include "plant_solver.h"

#define MAX_REPLAY 20000

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat, fmi2String msg, ...)
{
    va_list ap;
    (void)env;
    if (st == fmi2OK) return;
    fprintf(stderr, "[%s %d %s] ", name, (int)st, cat);
    va_start(ap, msg);
    vfprintf(stderr, msg, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts); /* CPU time: robust against other load */
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static fmi2ValueReference vr_of(const char *name)
{
    size_t i;
    for (i = 0; i < fmu_model.nvars; i++)
        if (strcmp(fmu_model.vars[i].name, name) == 0) return (fmi2ValueReference)i;
    fprintf(stderr, "no variable %s\n", name);
    exit(2);
}

static const char *const SNAMES[] = { "n_steps", "n_rhs",     "n_jac",     "n_reinit",
                                      "n_roots", "n_lsetups", "n_nliters", "n_errfails" };
static const char *const ONAMES[] = { "v_x",      "s",        "slip_fl",  "slip_fr", "slip_rl", "slip_rr", "omega_fl",
                                      "omega_fr", "omega_rl", "omega_rr", "p_fl",    "p_fr",    "p_rl",    "p_rr" };

typedef struct {
    double t, s, wall, rhs_us;
    long n;
    fmi2Integer st[8];
} Result;

/* Cost of one plant_rhs on a copy of the instance's PlantSys (the first member of the model's
 * data, see src/plant_c/model.c), best of 5 batches. */
static double rhs_cost(fmi2Component c)
{
    PlantSys *sys = malloc(sizeof *sys);
    double xdot[PLANT_NX], best = 1e30, sink = 0.0;
    int k, i;
    if (!sys) return -1.0;
    *sys = *(const PlantSys *)fmu_data((const FmuInstance *)c);
    for (k = 0; k < 5; k++) {
        double t0 = now(), dt;
        for (i = 0; i < 2000; i++) {
            sys->x[VX_VX] += 1e-13; /* a fresh state each call: nothing cached */
            plant_rhs(sys, sys->x, xdot, NULL);
            sink += xdot[VX_VX];
        }
        dt = (now() - t0) / 2000.0;
        if (dt < best) best = dt;
    }
    free(sys);
    return sink == sink ? best * 1e6 : -1.0;
}

static int set_int_params(fmi2Component c)
{
    const char *e = getenv("PLANT_BENCH_INTS");
    char name[64];
    int v, used;
    while (e && sscanf(e, " %63[^= ]=%d%n", name, &v, &used) == 2) {
        fmi2ValueReference r = vr_of(name);
        fmi2Integer iv = v;
        if (fmi2SetInteger(c, &r, 1, &iv) != fmi2OK) return 1;
        e += used;
    }
    return 0;
}

static int run(const char *uri, int mode, double rtol, FILE *tf, double (*replay)[5], long n_replay, Result *r)
{
    fmi2CallbackFunctions cb = { logger, calloc, free, NULL, NULL };
    const char *vnames[] = { "u_valve_fl", "u_valve_fr", "u_valve_rl", "u_valve_rr" };
    char guid[40];
    fmi2ValueReference uv[4], ovr[14], svr[8], pm;
    fmi2Real u[4] = { 1, 1, 1, 1 }, out[14] = { 0 },
             p = getenv("PLANT_BENCH_PBAR") ? 1e5 * atof(getenv("PLANT_BENCH_PBAR")) : 150e5;
    double t = 0.0, h = 1e-3, t0;
    unsigned rng = 12345u;
    long n = 0;
    int i;
    fmi2Component c;
    fmu_guid(guid);
    c = fmi2Instantiate("bench", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    if (!c) return 1;
    for (i = 0; i < 4; i++) uv[i] = vr_of(vnames[i]);
    for (i = 0; i < 8; i++) svr[i] = vr_of(SNAMES[i]);
    for (i = 0; i < 14; i++) ovr[i] = vr_of(ONAMES[i]);
    pm = vr_of("p_master");
    if (fmi2SetupExperiment(c, rtol > 0, rtol, 0.0, fmi2False, 0.0) != fmi2OK) return 1;
    if (set_int_params(c) != 0) return 1;
    if (fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) return 1;
    fmi2SetReal(c, &pm, 1, &p);
    fmi2GetReal(c, ovr, 14, out);
    t0 = now();
    for (;;) {
        if (mode == 1) {
            /* a crude slip controller: dump above 0.15, hold 0.08..0.15, apply below */
            double sl = out[2];
            double cmd = n == 0 ? 1.0 : sl > 0.15 ? -1.0 : sl > 0.08 ? 0.0 : 1.0;
            for (i = 0; i < 4; i++) u[i] = cmd;
            fmi2SetReal(c, uv, 4, u);
        } else if (mode == 2) {
            for (i = 0; i < 4; i++) {
                rng = rng * 1103515245u + 12345u;
                u[i] = ((rng >> 8) & 0xffff) / 32767.5 - 1.0;
            }
            fmi2SetReal(c, uv, 4, u);
        } else if (mode == 3) {
            for (i = 0; i < 4; i++) {
                double sl = out[2 + i];
                u[i] = sl > 0.15 ? -1.0 : sl > 0.08 ? 0.0 : 1.0;
                if (u[i] < 1.0) u[i] += 1e-3 * (double)(n % 7);
            }
            fmi2SetReal(c, uv, 4, u);
        } else if (mode == 4) {
            if (n >= n_replay) break;
            for (i = 0; i < 4; i++) u[i] = replay[n][i];
            fmi2SetReal(c, uv, 4, u);
            if (replay[n][4] >= 0.0) fmi2SetReal(c, &pm, 1, &replay[n][4]);
        }
        if (n == 400) {
            const double paused = now();
            r->rhs_us = rhs_cost(c);
            t0 += now() - paused; /* not part of the run's time */
        }
        if (fmi2DoStep(c, t, h, fmi2True) != fmi2OK) {
            fprintf(stderr, "doStep failed at %g\n", t);
            return 1;
        }
        n++;
        t = (double)n * h; /* as a co-simulation master counts time: replays stay bit-exact */
        fmi2GetReal(c, ovr, 14, out);
        if (tf) {
            fprintf(tf, "%.3f %.17g %.17g %.17g %.17g", t, u[0], u[1], u[2], u[3]);
            for (i = 0; i < 14; i++)
                if (i < 2 || i >= 6) fprintf(tf, " %.17g", out[i]);
            fputc('\n', tf);
        }
        if (mode != 4 && (out[0] < (mode == 3 ? 0.5 : 0.1) || t > 5.0)) break;
    }
    r->wall = now() - t0;
    r->t = t;
    r->s = out[1];
    r->n = n;
    fmi2GetInteger(c, svr, 8, r->st);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    return 0;
}

int main(int argc, char **argv)
{
    char uri[2048];
    const char *trace = getenv("PLANT_BENCH_TRACE"), *rp = getenv("PLANT_BENCH_REPLAY");
    int mode = argc > 2 ? atoi(argv[2]) : 1;
    double rtol = argc > 3 ? atof(argv[3]) : 0.0;
    int repeats = argc > 4 ? atoi(argv[4]) : 1;
    static double replay[MAX_REPLAY][5];
    long n_replay = 0;
    Result best, r;
    memset(&best, 0, sizeof best);
    int k, i;
    if (argc < 2) {
        fprintf(stderr, "usage: %s RESOURCE_DIR [mode] [rtol] [repeats]\n", argv[0]);
        return 2;
    }
    snprintf(uri, sizeof uri, "file://%s", argv[1]);
    if (mode == 4) {
        FILE *f = rp ? fopen(rp, "r") : NULL;
        char line[4096];
        if (!f) {
            fprintf(stderr, "mode 4 needs PLANT_BENCH_REPLAY=trace file\n");
            return 2;
        }
        while (n_replay < MAX_REPLAY && fgets(line, sizeof line, f)) {
            double tt;
            int got = sscanf(line, "%lf %lf %lf %lf %lf %lf", &tt, &replay[n_replay][0], &replay[n_replay][1],
                             &replay[n_replay][2], &replay[n_replay][3], &replay[n_replay][4]);
            if (got == 5) replay[n_replay][4] = -1.0; /* no pressure column: keep PLANT_BENCH_PBAR */
            if (got >= 5) n_replay++;
        }
        fclose(f);
    }
    if (repeats < 1) repeats = 1;
    for (k = 0; k < repeats; k++) {
        FILE *tf = (trace && k == 0) ? fopen(trace, "w") : NULL;
        if (run(uri, mode, rtol, tf, replay, n_replay, &r) != 0) return 1;
        if (tf) fclose(tf);
        if (k == 0 || r.wall < best.wall) best = r;
    }
    printf("mode %d rtol %g: stop at t = %.3f s, s = %.3f m, %ld steps, %.2f us/step, %.0fx real time\n", mode, rtol,
           best.t, best.s, best.n, best.wall / best.n * 1e6, best.t / best.wall);
    for (i = 0; i < 8; i++) printf("  %s/step %.3f\n", SNAMES[i], (double)best.st[i] / best.n);
    printf("  rhs_us %.3f\n", best.rhs_us);
    return 0;
}
