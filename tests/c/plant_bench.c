/* Benchmark / profiling harness of the plant linked directly with the framework:
 * a stop from v0 = 100 km/h stepped at 1 ms through the fmi2 API.
 *   usage: plant_bench RESOURCE_DIR [mode] [rtol]
 *   mode 0: valves open (locked-wheel stop)
 *   mode 1: ABS-like valve pattern, the command changes every step
 *   mode 2: pseudo-random commands in [-1, 1] every step (worst case) */
#define _POSIX_C_SOURCE 199309L
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#include "fmu.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat, fmi2String msg,
                   ...)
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

int main(int argc, char **argv)
{
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    char uri[2048], guid[40];
    const char *names[] = {"n_steps", "n_rhs", "n_jac", "n_reinit", "n_roots", "n_lsetups", "n_nliters", "n_errfails"};
    const char *vnames[] = {"u_valve_fl", "u_valve_fr", "u_valve_rl", "u_valve_rr"};
    fmi2ValueReference uv[4], ovr[3], svr[8], pm;
    fmi2Real u[4], out[3] = {0, 0, 0}, p = 150e5;
    fmi2Integer st[8];
    int mode = argc > 2 ? atoi(argv[2]) : 1;
    double rtol = argc > 3 ? atof(argv[3]) : 0.0;
    double t = 0.0, h = 1e-3, t0, wall;
    unsigned rng = 12345u;
    long n = 0;
    int i;
    fmi2Component c;
    if (argc < 2) {
        fprintf(stderr, "usage: %s RESOURCE_DIR [mode] [rtol]\n", argv[0]);
        return 2;
    }
    snprintf(uri, sizeof uri, "file://%s", argv[1]);
    fmu_guid(guid);
    c = fmi2Instantiate("bench", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    if (!c) return 1;
    for (i = 0; i < 4; i++) uv[i] = vr_of(vnames[i]);
    for (i = 0; i < 8; i++) svr[i] = vr_of(names[i]);
    ovr[0] = vr_of("v_x");
    ovr[1] = vr_of("s");
    ovr[2] = vr_of("slip_fl");
    pm = vr_of("p_master");
    if (fmi2SetupExperiment(c, rtol > 0, rtol, 0.0, fmi2False, 0.0) != fmi2OK) return 1;
    if (fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) return 1;
    fmi2SetReal(c, &pm, 1, &p);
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
        }
        if (fmi2DoStep(c, t, h, fmi2True) != fmi2OK) {
            fprintf(stderr, "doStep failed at %g\n", t);
            return 1;
        }
        t += h;
        n++;
        fmi2GetReal(c, ovr, 3, out);
        if (out[0] < 0.1 || t > 5.0) break;
    }
    wall = now() - t0;
    fmi2GetInteger(c, svr, 8, st);
    printf("mode %d rtol %g: stop at t = %.3f s, s = %.3f m, %ld steps, %.2f us/step, %.0fx real time\n", mode,
           rtol, t, out[1], n, wall / n * 1e6, t / wall);
    for (i = 0; i < 8; i++) printf("  %s/step %.3f\n", names[i], (double)st[i] / n);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    return 0;
}
