/* Rough cost of tire_forces and tire_peak_long (run by tests/c_units/test_tire.py; no timed asserts).
 * usage: tire_bench FILE.tir  -> prints "name ns_per_call checksum" lines */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>

#include "tire.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void bench_forces(const char *name, const TireModel *t, int n)
{
    double sum = 0.0, t0, t1;
    int i;
    t0 = now();
    for (i = 0; i < n; i++) {
        double Fx, Fy;
        const double k = -1.0 + 1.2 * (double)(i % 997) / 997.0;
        const double a = -0.2 + 0.4 * (double)(i % 101) / 101.0;
        const double Fz = 300.0 + (double)(i % 13) * 100.0;
        tire_forces(t, k, a, Fz, 1.0, &Fx, &Fy);
        sum += Fx + Fy;
    }
    t1 = now();
    printf("%s %.1f %.6g\n", name, 1e9 * (t1 - t0) / n, sum);
}

static void bench_peak(const char *name, const TireModel *t, int n)
{
    double sum = 0.0, t0, t1;
    int i;
    t0 = now();
    for (i = 0; i < n; i++) {
        double mu, s = 0.0; /* cold start */
        tire_peak_long(t, 200.0 + (double)(i % 1000) * 2.0, 0.5 + (double)(i % 7) * 0.1, &mu, &s);
        sum += mu + s;
    }
    t1 = now();
    printf("%s %.1f %.6g\n", name, 1e9 * (t1 - t0) / n, sum);
}

int main(int argc, char **argv)
{
    TireModel t;
    char err[512];
    if (argc != 2) {
        fprintf(stderr, "usage: tire_bench FILE.tir\n");
        return 2;
    }
    if (tire_load_tir(argv[1], &t.mf, err, sizeof err) != 0) {
        fprintf(stderr, "%s\n", err);
        return 1;
    }
    tire_set_mf(&t, &t.mf);
    tire_mf_scale_friction(&t.mf, 0.65, 0.65);
    bench_forces("forces_mf", &t, 400000);
    bench_peak("peak_mf", &t, 200000);
    tire_set_burckhardt(&t, SURF_DRY_ASPHALT);
    bench_forces("forces_burckhardt", &t, 400000);
    bench_peak("peak_burckhardt", &t, 200000);
    return 0;
}
