/* Standalone build of the ABS core, as an ECU or HIL rig would use it: no FMI
 * layer, no allocation. Reads one line of sensor values per controller tick,
 *   omega_fl omega_fr omega_rl omega_rr a_x p_fl p_fr p_rl p_rr p_master
 * and prints the outputs in exact hexadecimal floating point. Optional
 * arguments name=value override parameters. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "abs_core.h"

int main(int argc, char **argv)
{
    AbsParams par;
    AbsState st;
    AbsInputs in;
    AbsOutputs out;
    char msg[256];
    int i, first = 1;

    abs_default_params(&par);
    for (i = 1; i < argc; i++) {
        char name[64];
        const char *eq = strchr(argv[i], '=');
        size_t n = eq ? (size_t)(eq - argv[i]) : 0;
        if (!eq || n >= sizeof name) {
            fprintf(stderr, "abs_replay: argument '%s' is not name=value\n", argv[i]);
            return 2;
        }
        memcpy(name, argv[i], n);
        name[n] = '\0';
        if (abs_param_set(&par, name, strtod(eq + 1, NULL)) != 0) {
            fprintf(stderr, "abs_replay: cannot set parameter '%s' to '%s'\n", name, eq + 1);
            return 2;
        }
    }
    if (abs_check_params(&par, msg, sizeof msg) != 0) {
        fprintf(stderr, "abs_replay: %s\n", msg);
        return 2;
    }
    while (scanf("%lf %lf %lf %lf %lf %lf %lf %lf %lf %lf", &in.omega[0], &in.omega[1], &in.omega[2], &in.omega[3],
                 &in.a_x, &in.p[0], &in.p[1], &in.p[2], &in.p[3], &in.p_master) == 10) {
        if (first) {
            abs_init(&par, &st, &in, &out);
            first = 0;
        }
        abs_step(&par, &st, &in, &out);
        for (i = 0; i < ABS_NW; i++) printf("%a ", out.u_valve[i]);
        printf("%a ", out.v_ref);
        for (i = 0; i < ABS_NW; i++) printf("%a %a %d ", out.slip[i], out.p_ref[i], out.active[i]);
        printf("\n");
    }
    return 0;
}
