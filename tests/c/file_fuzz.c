/* Fuzzer of the plant's .tir reader (tire_load_tir) and the driver's track
 * reader (track_load) on mutated copies of a shipped file: truncated, bytes
 * flipped, NUL bytes, huge, tiny and non-finite numbers, lines duplicated or
 * deleted. Each copy must be either refused with a message naming the file
 * (and, for a .tir, the line) or accepted with every value finite and within
 * a plausible range, within 1 s. Built with ASan/UBSan (LeakSanitizer finds
 * a file left open or memory not freed).
 *
 * usage: file_fuzz tir|track SEED_FILE COPIES SEED WORKDIR
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "tire.h"
#include "track.h"

static uint64_t rng_state;
static uint64_t rnd(void)
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 2685821657736338717ULL;
}
static size_t rpick(size_t n) { return n ? (size_t)(rnd() % n) : 0; }

typedef struct {
    char *b;
    size_t n, cap;
} Buf;

static void put(Buf *o, const char *p, size_t n)
{
    if (o->n + n + 1 > o->cap) {
        o->cap = 2 * (o->n + n + 1);
        o->b = realloc(o->b, o->cap);
    }
    memcpy(o->b + o->n, p, n);
    o->n += n;
}

/* Start of the line that holds byte i, and its end (after the newline). */
static void line_at(const Buf *s, size_t i, size_t *a, size_t *e)
{
    *a = i;
    while (*a > 0 && s->b[*a - 1] != '\n') (*a)--;
    *e = i;
    while (*e < s->n && s->b[*e] != '\n') (*e)++;
    if (*e < s->n) (*e)++;
}

static void mutate(Buf *s)
{
    static const char *const numbers[] = {
        "1e300", "-1e300", "1e-300", "nan",   "inf",      "-inf", "1e999",
        "0",     "-0",     "1D5",    "0x1p3", "4.9e-324", "-1",   "99999999999999999999"
    };
    Buf o = { 0 };
    size_t i = rpick(s->n), a, e;
    if (s->n == 0) return;
    switch (rnd() % 8) {
    case 0: s->n = rpick(s->n); return; /* truncated */
    case 1: s->b[i] ^= (char)(1u << (rnd() % 8)); return;
    case 2: s->b[i] = '\0'; return;
    case 3: { /* a number replaced */
        size_t k = i;
        while (k < s->n && !(s->b[k] >= '0' && s->b[k] <= '9')) k++;
        if (k >= s->n) return;
        e = k;
        while (e < s->n && s->b[e] != ' ' && s->b[e] != ',' && s->b[e] != '\n' && s->b[e] != '\r') e++;
        while (k > 0 && (s->b[k - 1] == '-' || s->b[k - 1] == '.' || s->b[k - 1] == '+')) k--;
        put(&o, s->b, k);
        {
            const char *w = numbers[rpick(sizeof numbers / sizeof numbers[0])];
            put(&o, w, strlen(w));
        }
        put(&o, s->b + e, s->n - e);
        break;
    }
    case 4: /* a line duplicated */
        line_at(s, i, &a, &e);
        put(&o, s->b, e);
        put(&o, s->b + a, e - a);
        put(&o, s->b + e, s->n - e);
        break;
    case 5: /* a line deleted */
        line_at(s, i, &a, &e);
        put(&o, s->b, a);
        put(&o, s->b + e, s->n - e);
        break;
    case 6: { /* a line of garbage */
        char g[64];
        size_t k, n = 1 + rpick(60);
        for (k = 0; k < n; k++) g[k] = (char)(1 + rpick(255));
        g[n - 1] = '\n';
        line_at(s, i, &a, &e);
        put(&o, s->b, a);
        put(&o, g, n);
        put(&o, s->b + a, s->n - a);
        break;
    }
    default: { /* one very long line */
        size_t k;
        line_at(s, i, &a, &e);
        put(&o, s->b, a);
        for (k = 0; k < 3000; k++) put(&o, "9", 1);
        put(&o, s->b + a, s->n - a);
        break;
    }
    }
    free(s->b);
    *s = o;
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int plausible(double x, double lim) { return isfinite(x) && fabs(x) <= lim; }

int main(int argc, char **argv)
{
    Buf seed = { 0 };
    FILE *f;
    char path[4096], err[TRK_ERRLEN];
    static Track trk;
    int tir, copies, i, accepted = 0, refused = 0;
    unsigned long failures = 0;
    double worst = 0.0;
    if (argc != 6) {
        fprintf(stderr, "usage: %s tir|track SEED_FILE COPIES SEED WORKDIR\n", argv[0]);
        return 2;
    }
    tir = strcmp(argv[1], "tir") == 0;
    f = fopen(argv[2], "rb");
    if (!f) {
        perror(argv[2]);
        return 2;
    }
    {
        char chunk[4096];
        size_t n;
        while ((n = fread(chunk, 1, sizeof chunk, f)) > 0) put(&seed, chunk, n);
        fclose(f);
    }
    copies = atoi(argv[3]);
    rng_state = strtoull(argv[4], NULL, 10) * 0x9E3779B97F4A7C15ULL + 1;
    snprintf(path, sizeof path, "%s/mutant.%s", argv[5], tir ? "tir" : "csv");
    for (i = 0; i < copies; i++) {
        Buf m = { 0 };
        int k, nmut = 1 + (int)rpick(4), rc;
        double t0, dt;
        put(&m, seed.b, seed.n);
        for (k = 0; k < nmut; k++) mutate(&m);
        f = fopen(path, "wb");
        if (!f || fwrite(m.b ? m.b : "", 1, m.n, f) != m.n) {
            perror(path);
            return 2;
        }
        fclose(f);
        err[0] = '\0';
        t0 = now();
        if (tir) {
            MfCoeffs mf;
            rc = tire_load_tir(path, &mf, err, sizeof err);
            if (rc == 0) {
                const double *c = (const double *)&mf;
                size_t j;
                for (j = 0; j < sizeof mf / sizeof(double); j++)
                    if (!plausible(c[j], 1e5)) {
                        failures++;
                        fprintf(stderr, "copy %d: accepted with coefficient %zu = %g\n", i, j, c[j]);
                    }
                if (!(mf.FNOMIN > 0.0)) failures++;
            }
        } else {
            rc = track_load(&trk, path, TRK_AUTO, err, sizeof err);
            if (rc == 0) {
                for (k = 0; k < trk.n; k++)
                    if (!plausible(trk.x[k], 1e6) || !plausible(trk.y[k], 1e6) || !(trk.w_left[k] > 0.0) ||
                        !(trk.w_right[k] > 0.0) || !plausible(trk.kappa[k], 1e9) || !plausible(trk.s[k], 1e9)) {
                        failures++;
                        fprintf(stderr, "copy %d: accepted with point %d (%g, %g, w %g %g)\n", i, k, trk.x[k], trk.y[k],
                                trk.w_left[k], trk.w_right[k]);
                        break;
                    }
                if (trk.n < TRK_MIN_PTS || !(trk.length > 0.0) || !isfinite(trk.length)) failures++;
            }
        }
        dt = now() - t0;
        if (dt > worst) worst = dt;
        if (dt > 1.0) {
            failures++;
            fprintf(stderr, "copy %d: %.2f s to read\n", i, dt);
        }
        if (rc != 0) {
            int names_line = tir ? strstr(err, ":") != NULL && strlen(err) > strlen(path) && err[strlen(path)] == ':' &&
                                       err[strlen(path) + 1] >= '0' && err[strlen(path) + 1] <= '9'
                                 : 1;
            refused++;
            if (!strstr(err, path) || !names_line) {
                failures++;
                fprintf(stderr, "copy %d: refused with '%s' (must name %s%s)\n", i, err, path,
                        tir ? " and the line" : "");
            }
        } else
            accepted++;
        free(m.b);
    }
    printf("%s fuzz: %d copies, %d accepted, %d refused, slowest %.3f ms, %lu failures\n", argv[1], copies, accepted,
           refused, 1e3 * worst, failures);
    free(seed.b);
    return failures ? 1 : 0;
}
