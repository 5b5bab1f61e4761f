/* Test harness: loads a track with the Driver's C code and prints its target-speed
 * profile, so tests can check it against curvature and the g-g limit on their own.
 * usage: driver_profile TRACK.csv track_type mu mass ClA CdA rho wf T_max P_max r a_brake v_max v_start k_b
 * prints: a header line "n closed length", then per point "s x y kappa k_eff v apex"
 * (apex: sp_apex in the middle of the segment that starts at the point). */
#include <stdio.h>
#include <stdlib.h>

#include "speed_profile.h"
#include "track.h"

int main(int argc, char **argv)
{
    static Track t;
    static double v[TRK_MAX_PTS], k[TRK_MAX_PTS];
    char err[TRK_ERRLEN];
    SpeedLimits l;
    int i, r;
    if (argc != 16) {
        fprintf(stderr, "usage: %s TRACK type mu mass ClA CdA rho wf T_max P_max r a_brake v_max v_start k_b\n",
                argv[0]);
        return 2;
    }
    r = track_load(&t, argv[1], atoi(argv[2]), err, sizeof err);
    if (r != 0) {
        printf("ERROR %d %s\n", r, err);
        return 1;
    }
    l.mu = atof(argv[3]);
    l.g = 9.80665;
    l.mass = atof(argv[4]);
    l.ClA = atof(argv[5]);
    l.CdA = atof(argv[6]);
    l.rho = atof(argv[7]);
    l.weight_front = atof(argv[8]);
    l.T_drive_max = atof(argv[9]);
    l.P_max = atof(argv[10]);
    l.r_wheel = atof(argv[11]);
    l.a_brake_max = atof(argv[12]);
    l.v_max = atof(argv[13]);
    l.brake_factor = atof(argv[15]);
    sp_compute(&l, &t, atof(argv[14]), v, k);
    printf("%d %d %.17g\n", t.n, t.closed, t.length);
    for (i = 0; i < t.n; i++) {
        double s_end = i + 1 < t.n ? t.s[i + 1] : t.length;
        printf("%.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", t.s[i], t.x[i], t.y[i], t.kappa[i], k[i], v[i],
               sp_apex(&t, v, 0.5 * (t.s[i] + s_end)));
    }
    return 0;
}
