/* Cost of the hydraulics right-hand side and Jacobian per call.
 * Build: gcc -std=c99 -O2 -Isrc/plant_c tests/c/hyd_bench.c src/plant_c/hydraulics.c -lm */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>

#include "hydraulics.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(void)
{
    HydParams p;
    double x[HYD_NSTATES], xd[HYD_NSTATES], J[HYD_NSTATES * HYD_NSTATES], ti[4], to[4], sink = 0.0, t0;
    double u[4] = { 1.0, 0.4, -0.3, -1.0 };
    long k, n = 2000000;
    int i;
    hyd_default_params(&p);
    hyd_init_states(&p, x);
    hyd_valve_targets(&p, u, 0.0, ti, to);
    for (i = 0; i < 4; i++) {
        x[HYD_IX_P(i)] = 3e6 + 1e6 * i;
        x[HYD_IX_XOUT(i)] = 0.2 * i;
    }
    x[HYD_IX_VACC(0)] = 5e-7;
    x[HYD_IX_VACC(1)] = 1e-7;
    t0 = now();
    for (k = 0; k < n; k++) {
        x[0] += 1e-3; /* defeat hoisting */
        hyd_rhs(&p, 8e6, ti, to, x, xd);
        sink += xd[0];
    }
    printf("hyd_rhs      %.1f ns/call\n", (now() - t0) / n * 1e9);
    n /= 10;
    t0 = now();
    for (k = 0; k < n; k++) {
        x[0] += 1e-3;
        hyd_jacobian(&p, 8e6, x, J);
        sink += J[0];
    }
    printf("hyd_jacobian %.1f ns/call\n", (now() - t0) / n * 1e9);
    return sink == 12345.0; /* keep sink alive */
}
