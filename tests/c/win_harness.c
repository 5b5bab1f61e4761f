/* A minimal FMI 2.0 co-simulation importer that builds unchanged for Windows
 * (LoadLibrary, cross-compiled with mingw-w64 and run under wine) and Linux
 * (dlopen), so the test can run one scenario through the win64 DLL and the
 * linux64 .so of the same FMU and compare the printed numbers.
 *
 * usage: win_harness <binary> <resource-uri> <guid> < scenario
 * Scenario lines (value references as in modelDescription.xml; numbers in any
 * strtod syntax, hex floats such as 0x1.4p+4 give exact values on both sides):
 *   h <step size>        n <number of steps>      every <print every k steps>
 *   p <vr> <real>        i <vr> <int>             b <vr> <0|1>   (set before initialization)
 *   u <step> <vr> <real> (set the Real input before doStep number <step>; in step order)
 *   o <vr>  oi <vr>  ob <vr>   (outputs to print: Real, Integer, Boolean)
 * Output: "row <t> <outputs...>" (Reals with %.17g), "status <step> <fmi2Status>"
 * when a step does not return fmi2OK, and "end <steps done>". Exit 0 unless
 * the FMU could not be loaded, instantiated or initialised. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi_api.h"

#define MAX_ITEMS 256     /* parameters, outputs */
#define MAX_INPUTS 200000 /* input settings over the whole run */

typedef struct {
    int kind; /* 'p' real, 'i' integer, 'b' boolean */
    fmi2ValueReference vr;
    double value;
} ParamSet;

typedef struct {
    long step;
    fmi2ValueReference vr;
    double value;
} InputSet;

typedef struct {
    int kind; /* 'r', 'i', 'b' */
    fmi2ValueReference vr;
} Output;

typedef struct {
    double h;
    long n, every;
    ParamSet par[MAX_ITEMS];
    size_t npar;
    InputSet in[MAX_INPUTS];
    size_t nin;
    Output out[MAX_ITEMS];
    size_t nout;
} Scenario;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s %d %s] ", name ? name : "?", (int)status, category ? category : "");
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static int parse_scenario(FILE *f, Scenario *s)
{
    char line[512], key[8];
    unsigned long vr;
    long step;
    double x;
    int lineno = 0;
    memset(s, 0, sizeof *s);
    s->h = 1e-3;
    s->n = 1;
    s->every = 1;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        if (line[0] == '#' || line[0] == '\n' || sscanf(line, "%7s", key) != 1) continue;
        if (!strcmp(key, "h") && sscanf(line, "%*s %lf", &s->h) == 1 && s->h > 0) continue;
        if (!strcmp(key, "n") && sscanf(line, "%*s %ld", &s->n) == 1 && s->n >= 0) continue;
        if (!strcmp(key, "every") && sscanf(line, "%*s %ld", &s->every) == 1 && s->every > 0) continue;
        if ((!strcmp(key, "p") || !strcmp(key, "i") || !strcmp(key, "b")) && s->npar < MAX_ITEMS &&
            sscanf(line, "%*s %lu %lf", &vr, &x) == 2) {
            s->par[s->npar].kind = key[0];
            s->par[s->npar].vr = (fmi2ValueReference)vr;
            s->par[s->npar++].value = x;
            continue;
        }
        if (!strcmp(key, "u") && s->nin < MAX_INPUTS && sscanf(line, "%*s %ld %lu %lf", &step, &vr, &x) == 3 &&
            (s->nin == 0 || step >= s->in[s->nin - 1].step)) {
            s->in[s->nin].step = step;
            s->in[s->nin].vr = (fmi2ValueReference)vr;
            s->in[s->nin++].value = x;
            continue;
        }
        if ((!strcmp(key, "o") || !strcmp(key, "oi") || !strcmp(key, "ob")) && s->nout < MAX_ITEMS &&
            sscanf(line, "%*s %lu", &vr) == 1) {
            s->out[s->nout].kind = key[1] ? key[1] : 'r';
            s->out[s->nout++].vr = (fmi2ValueReference)vr;
            continue;
        }
        fprintf(stderr, "win_harness: scenario line %d not understood: %s", lineno, line);
        return -1;
    }
    return 0;
}

static int print_row(const FmiApi *api, fmi2Component c, const Scenario *s, double t)
{
    size_t k;
    printf("row %.17g", t);
    for (k = 0; k < s->nout; k++) {
        fmi2ValueReference vr = s->out[k].vr;
        fmi2Real r = 0;
        fmi2Integer i = 0;
        fmi2Boolean b = 0;
        fmi2Status st;
        if (s->out[k].kind == 'i')
            st = api->get_integer(c, &vr, 1, &i), r = i;
        else if (s->out[k].kind == 'b')
            st = api->get_boolean(c, &vr, 1, &b), r = b;
        else
            st = api->get_real(c, &vr, 1, &r);
        if (st > fmi2Warning) {
            printf("\nwin_harness: reading value reference %lu failed (%d)\n", (unsigned long)vr, (int)st);
            return -1;
        }
        printf(" %.17g", r);
    }
    printf("\n");
    return 0;
}

int main(int argc, char **argv)
{
    static Scenario s;
    fmi2CallbackFunctions cb = { logger, calloc, free, NULL, NULL };
    FmiApi api;
    fmi2Component c;
    size_t k;
    long step;
    int rc = 0;
    if (argc != 4) {
        fprintf(stderr, "usage: %s <binary> <resource-uri> <guid> < scenario\n", argv[0]);
        return 2;
    }
    if (parse_scenario(stdin, &s)) return 2;
    if (fmi_api_open(argv[1], &api) != 0) {
        fprintf(stderr, "win_harness: cannot load %s\n", argv[1]);
        return 3;
    }
    c = api.instantiate("harness", fmi2CoSimulation, argv[3], argv[2], &cb, fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "win_harness: fmi2Instantiate failed\n");
        return 4;
    }
    if (api.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning) rc = 4;
    for (k = 0; !rc && k < s.npar; k++) {
        const ParamSet *p = &s.par[k];
        fmi2Integer i = (fmi2Integer)p->value;
        fmi2Boolean b = p->value != 0;
        fmi2Status st = p->kind == 'i'   ? api.set_integer(c, &p->vr, 1, &i)
                        : p->kind == 'b' ? api.set_boolean(c, &p->vr, 1, &b)
                                         : api.set_real(c, &p->vr, 1, &p->value);
        if (st > fmi2Warning) {
            fprintf(stderr, "win_harness: setting value reference %lu failed\n", (unsigned long)p->vr);
            rc = 4;
        }
    }
    if (!rc && (api.enter_init(c) > fmi2Warning || api.exit_init(c) > fmi2Warning)) {
        fprintf(stderr, "win_harness: initialization failed\n");
        rc = 4;
    }
    k = 0; /* inputs are listed in step order */
    for (step = 0; !rc && step < s.n; step++) {
        double t = (double)step * s.h;
        fmi2Status st;
        for (; k < s.nin && s.in[k].step <= step; k++) {
            if (s.in[k].step == step && api.set_real(c, &s.in[k].vr, 1, &s.in[k].value) > fmi2Warning) {
                printf("status %ld input %lu rejected\n", step, (unsigned long)s.in[k].vr);
            }
        }
        if (step % s.every == 0 && print_row(&api, c, &s, t)) break;
        st = api.do_step(c, t, s.h, fmi2True);
        if (st != fmi2OK) {
            printf("status %ld %d\n", step, (int)st);
            if (st > fmi2Warning) break;
        }
    }
    if (!rc && step == s.n) print_row(&api, c, &s, (double)s.n * s.h);
    if (!rc) printf("end %ld\n", step);
    if (!rc) api.terminate(c);
    api.free_instance(c);
    fmi_api_close(&api);
    fflush(stdout);
    return rc;
}
