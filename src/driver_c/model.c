/* Driver FMU glue: the variable table, parameter checks, track loading and the
 * per-step logic of the two modes (straight-line brake test, lap). */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmu.h"
#include "path_follower.h"
#include "speed_control.h"
#include "speed_profile.h"
#include "track.h"

#define BAR 1e5
#define G0 9.80665
#define HINT_WINDOW 30 /* segments searched around the last projection */

enum { MODE_BRAKE_TEST = 1, MODE_LAP = 2 };

typedef struct {
    /* parameters */
    char track_file[FMU_STRLEN];
    int track_type, mode, lateral_mode, n_laps;
    double v0, t_brake, p_brake, t_ramp, steer_hold, steer_t0, steer_ramp;
    double preview_min, preview_time, stanley_gain, steer_max, steer_rate_max, wheelbase, l_rear;
    double mu, mass, ClA, CdA, rho_air, Crr, weight_front, T_drive_max, P_max, r_wheel;
    double brake_gain_front, brake_gain_rear, p_master_max, p_rate_max, aggressiveness, brake_ff_gain, v_max;
    double speed_kp, speed_preview, coast_band, a_stop;
    /* inputs */
    double x, y, psi, v_x, s;
    /* outputs */
    double p_master, steer, T_drive_rl, T_drive_rr, s_track, lateral_error, v_target, a_target;
    double track_length, last_lap_time, v_profile_min, v_profile_max;
    int lap_count, finished;
    /* internal state */
    int hint;
    double s_prog, s_prog_prev, t_prev, lap_start, s_finish, v_finish;
    double x0, y0, psi0;
    Track track;
    double v_prof[TRK_MAX_PTS], k_eff[TRK_MAX_PTS];
} DriverData;

#define O(f) offsetof(DriverData, f)
/* Rows by field of DriverData (fmu.h's argument order; PAR and IPAR as in the plant's model.c). */
#define PAR(name, f, start, lo, hi, unit, disp, desc) FMU_PAR_REAL(name, O(f), start, lo, hi, unit, disp, desc)
#define IPAR(name, f, start, lo, hi, desc) FMU_PAR_INT(name, O(f), start, lo, hi, desc)
#define IN(name, f, unit, disp, desc) FMU_IN_REAL(name, O(f), 0.0, FMU_NO_MIN, FMU_NO_MAX, 0.0, unit, disp, desc)
#define OUT(name, f, unit, disp, desc) \
    FMU_OUT_REAL(name, O(f), VAR_DISCRETE, FMU_NO_MIN, FMU_NO_MAX, 0.0, unit, disp, desc)

static const FmuVar vars[] = {
    FMU_PAR_STRING("track_file", O(track_file), "fsg.csv",
                   "track CSV (s_m,x_m,y_m,w_left_m,w_right_m); a relative name is looked up in the FMU's "
                   "resources (fsg.csv, michigan.csv, rules_layout.csv ship there), then in the working directory"),
    IPAR("track_type", track_type, 0, 0, 2, "0 auto (closed when the end gap is about one spacing), 1 closed, 2 open"),
    IPAR("mode", mode, 2, 1, 2, "1 straight-line brake test, 2 lap"),
    IPAR("lateral_mode", lateral_mode, 1, 1, 2, "path follower: 1 pure pursuit, 2 Stanley"),
    IPAR("n_laps", n_laps, 1, 1, 1000, "laps to drive before braking to a stop (mode 2)"),
    PAR("v0", v0, 100.0 / 3.6, 0, 100, "m/s", "km/h",
        "mode 1: speed held until t_brake; mode 2 on an open track: speed at the start"),
    PAR("t_brake", t_brake, 0.5, 0, 1e6, "s", NULL, "mode 1: start of the brake ramp"),
    PAR("p_brake", p_brake, 100 * BAR, 0, 250 * BAR, "Pa", "bar", "mode 1: master pressure at the end of the ramp"),
    PAR("t_ramp", t_ramp, 0.1, 0, 10, "s", NULL, "mode 1: duration of the pressure ramp"),
    PAR("steer_hold", steer_hold, 0, -0.6, 0.6, "rad", "deg",
        "mode 1: steering angle held (reached at steer_t0 + steer_ramp)"),
    PAR("steer_t0", steer_t0, 0, 0, 1e6, "s", NULL, "mode 1: start of the steering ramp (steering 0 before it)"),
    PAR("steer_ramp", steer_ramp, 0, 0, 10, "s", NULL,
        "mode 1: duration of the linear steering ramp from 0 to steer_hold (0: a step at steer_t0)"),
    PAR("preview_min", preview_min, 2.0, 0.5, 50, "m", NULL, "path follower look-ahead at standstill"),
    PAR("preview_time", preview_time, 0.15, 0, 5, "s", NULL,
        "look-ahead growth with speed (look-ahead = "
        "preview_min + preview_time v_x)"),
    PAR("stanley_gain", stanley_gain, 2.0, 0, 50, "1", NULL, "Stanley cross-track gain"),
    PAR("steer_max", steer_max, 0.45, 0.05, 1.0, "rad", "deg", "largest front road-wheel angle"),
    PAR("steer_rate_max", steer_rate_max, 2.0, 0.01, 50, "rad/s", "deg/s", "steering rate limit (road wheel)"),
    PAR("wheelbase", wheelbase, 1.57, 0.75, 5, "m", NULL, "wheelbase"),
    PAR("l_rear", l_rear, 0.738, 0.05, 1.5, "m", NULL, "CG to rear axle (wheelbase x front weight fraction)"),
    PAR("mu", mu, 1.3, 0.05, 3.0, "1", NULL, "friction level the target-speed profile is planned with"),
    PAR("mass", mass, 280, 50, 2000, "kg", NULL, "car mass with driver"),
    PAR("ClA", ClA, 3.2, 0, 20, "m2", NULL, "downforce area"),
    PAR("CdA", CdA, 1.3, 0, 20, "m2", NULL, "drag area"),
    PAR("rho_air", rho_air, 1.2, 0.5, 1.5, "kg/m3", NULL, "air density"),
    PAR("Crr", Crr, 0.015, 0, 0.1, "1", NULL, "rolling resistance coefficient (feed-forward)"),
    PAR("weight_front", weight_front, 0.47, 0.2, 0.8, "1", NULL, "static front load fraction"),
    PAR("T_drive_max", T_drive_max, 300, 0, 5000, "N.m", NULL, "largest drive torque per rear wheel"),
    PAR("P_max", P_max, 80e3, 1e3, 1e6, "W", "kW", "largest total drive power (FS rules: 80 kW)"),
    PAR("r_wheel", r_wheel, 0.229, 0.1, 0.5, "m", NULL, "wheel radius"),
    PAR("brake_gain_front", brake_gain_front, 5.3e-5, 1e-7, 1e-3, "N.m/Pa", "N.m/bar",
        "brake torque per master pressure, per front wheel"),
    PAR("brake_gain_rear", brake_gain_rear, 3.2e-5, 1e-7, 1e-3, "N.m/Pa", "N.m/bar",
        "brake torque per master pressure, per rear wheel"),
    PAR("p_master_max", p_master_max, 120 * BAR, 1 * BAR, 250 * BAR, "Pa", "bar", "largest pedal pressure"),
    PAR("p_rate_max", p_rate_max, 2000 * BAR, 1 * BAR, 1e5 * BAR, "Pa/s", "bar/s", "pedal apply/release rate"),
    PAR("aggressiveness", aggressiveness, 1.25, 0.5, 2.0, "1", NULL,
        "braking friction the profile plans with, relative to mu (g-g ellipse; 1 = friction circle): above 1 "
        "the driver brakes later and harder than the lateral grip suggests, as a racing driver does"),
    PAR("brake_ff_gain", brake_ff_gain, 1.0, 0.2, 3.0, "1", NULL,
        "factor on the brake pressure feed-forward (> 1: presses harder than the profile needs)"),
    PAR("v_max", v_max, 33, 1, 100, "m/s", "km/h", "highest target speed"),
    PAR("speed_kp", speed_kp, 2.0, 0, 100, "1/s", NULL, "speed feedback gain"),
    PAR("speed_preview", speed_preview, 0.15, 0, 2, "s", NULL,
        "the speed target is read this far ahead (covers the brake line lag)"),
    PAR("coast_band", coast_band, 0.3, 0, 5, "m/s2", NULL, "deceleration demand below which the driver only lifts"),
    PAR("a_stop", a_stop, 6.0, 0.5, 20, "m/s2", NULL, "deceleration to a stop after the last lap"),
    IN("x", x, "m", NULL, "CG position x (world)"),
    IN("y", y, "m", NULL, "CG position y (world)"),
    IN("psi", psi, "rad", "deg", "heading (yaw angle)"),
    IN("v_x", v_x, "m/s", "km/h", "longitudinal speed"),
    IN("s", s, "m", NULL, "distance travelled"),
    OUT("p_master", p_master, "Pa", "bar", "master-cylinder pressure"),
    OUT("steer", steer, "rad", "deg", "front road-wheel angle"),
    OUT("T_drive_rl", T_drive_rl, "N.m", NULL, "drive torque rear left"),
    OUT("T_drive_rr", T_drive_rr, "N.m", NULL, "drive torque rear right"),
    OUT("s_track", s_track, "m", NULL, "station of the CG projection on the centre line (wraps each lap)"),
    OUT("lateral_error", lateral_error, "m", NULL, "signed distance of the CG from the centre line, + = left"),
    OUT("v_target", v_target, "m/s", "km/h", "target speed at the preview point"),
    OUT("a_target", a_target, "m/s2", NULL, "target acceleration along the profile at the preview point"),
    FMU_OUT_INT("lap_count", O(lap_count), FMU_NO_MIN, FMU_NO_MAX,
                "completed laps (open track: 1 once the end is passed)"),
    FMU_OUT_BOOL("finished", O(finished), "n_laps done: the driver brakes to a stop"),
    OUT("last_lap_time", last_lap_time, "s", NULL, "time of the last completed lap (0 before the first)"),
    OUT("track_length", track_length, "m", NULL, "lap length of the centre line"),
    OUT("v_profile_min", v_profile_min, "m/s", "km/h", "lowest speed of the target profile"),
    OUT("v_profile_max", v_profile_max, "m/s", "km/h", "highest speed of the target profile"),
};

static FollowerParams follower(const DriverData *d)
{
    FollowerParams p;
    p.method = d->lateral_mode;
    p.wheelbase = d->wheelbase;
    p.l_rear = d->l_rear;
    p.preview_min = d->preview_min;
    p.preview_time = d->preview_time;
    p.stanley_gain = d->stanley_gain;
    p.steer_max = d->steer_max;
    p.steer_rate_max = d->steer_rate_max;
    return p;
}

static SpeedLimits limits(const DriverData *d)
{
    SpeedLimits l;
    l.mu = d->mu;
    l.g = G0;
    l.mass = d->mass;
    l.ClA = d->ClA;
    l.CdA = d->CdA;
    l.rho = d->rho_air;
    l.weight_front = d->weight_front;
    l.T_drive_max = d->T_drive_max;
    l.P_max = d->P_max;
    l.r_wheel = d->r_wheel;
    l.a_brake_max = d->p_master_max * 2.0 * (d->brake_gain_front + d->brake_gain_rear) / (d->r_wheel * d->mass);
    l.v_max = d->v_max;
    l.brake_factor = d->aggressiveness;
    return l;
}

static LongParams long_params(const DriverData *d)
{
    LongParams p;
    p.mass = d->mass;
    p.r_wheel = d->r_wheel;
    p.CdA = d->CdA;
    p.rho = d->rho_air;
    p.Crr = d->Crr;
    p.g = G0;
    p.brake_gain_front = d->brake_gain_front;
    p.brake_gain_rear = d->brake_gain_rear;
    p.T_drive_max = d->T_drive_max;
    p.P_max = d->P_max;
    p.p_max = d->p_master_max;
    p.p_rate_max = d->p_rate_max;
    p.kp = d->speed_kp;
    p.brake_ff_gain = d->brake_ff_gain;
    p.coast_band = d->coast_band;
    return p;
}

static int readable(const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    fclose(f);
    return 1;
}

/* Resolves track_file: absolute paths and file:// URIs as given, a relative name
 * first in resources/, then relative to the working directory. */
static FmuStatus load_track(FmuInstance *inst, DriverData *d, int quiet)
{
    char path[2 * FMU_STRLEN + 8], err[TRK_ERRLEN];
    const char *name = d->track_file, *res = fmu_view(inst)->resource_dir;
    int r;
    if (strncmp(name, "file://", 7) == 0) name += 7;
    if (*name == '\0') {
        if (!quiet)
            fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR,
                    "track_file is empty: give a track CSV (e.g. fsg.csv from the FMU's resources)");
        return FMU_ERROR;
    }
    if (name[0] == '/' || name[0] == '\\' || (name[0] != '\0' && name[1] == ':') || !res || !*res)
        snprintf(path, sizeof path, "%s", name); /* absolute (POSIX, UNC or drive letter) */
    else {
        snprintf(path, sizeof path, "%s%s", res, name);
        if (!readable(path) && readable(name))
            snprintf(path, sizeof path, "%s", name);
        else if (!readable(path)) {
            if (!quiet)
                fmu_log(
                    inst, FMU_ERROR, LOG_STATUS_ERROR,
                    "track_file '%s' not found: neither '%s' nor '%s' relative to the working directory can be read",
                    name, path, name);
            return FMU_ERROR;
        }
    }
    r = track_load(&d->track, path, d->track_type, err, sizeof err);
    if (r != 0) {
        if (!quiet) fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "%s", err);
        return FMU_ERROR;
    }
    if (!quiet)
        fmu_log(inst, FMU_OK, LOG_EVENTS, "track '%s': %d points, %s, length %.1f m", path, d->track.n,
                d->track.closed ? "closed" : "open", d->track.length);
    return FMU_OK;
}

static void project(DriverData *d, int global)
{
    double s, lat;
    d->hint = track_project(&d->track, d->x, d->y, global ? -1 : d->hint, HINT_WINDOW, &s, &lat);
    d->lateral_error = lat;
    if (global) {
        d->s_prog = s;
        /* a car just behind the start line of a closed track is at the end of the lap */
        if (d->track.closed && s > 0.5 * d->track.length) d->s_prog = s - d->track.length;
    } else {
        double ds = s - track_wrap(&d->track, d->s_prog);
        if (d->track.closed) {
            if (ds > 0.5 * d->track.length) ds -= d->track.length;
            if (ds < -0.5 * d->track.length) ds += d->track.length;
        }
        d->s_prog += ds;
    }
    d->s_track = d->track.closed ? track_wrap(&d->track, d->s_prog) : d->s_prog;
}

static void count_laps(DriverData *d, double t)
{
    double L = d->track.length;
    int laps = d->track.closed ? (int)floor(d->s_prog / L) : (d->s_prog >= L ? 1 : 0);
    if (laps > d->lap_count) {
        double target = d->track.closed ? laps * L : L, t_cross = t;
        if (d->s_prog > d->s_prog_prev && t > d->t_prev)
            t_cross = d->t_prev + (t - d->t_prev) * (target - d->s_prog_prev) / (d->s_prog - d->s_prog_prev);
        d->last_lap_time = t_cross - d->lap_start;
        d->lap_start = t_cross;
        d->lap_count = laps;
        if (!d->finished && (d->lap_count >= d->n_laps || !d->track.closed)) {
            d->finished = 1;
            d->s_finish = d->s_prog;
            d->v_finish = d->v_x > 0.0 ? d->v_x : 0.0;
        }
    }
}

static void lap_commands(DriverData *d, double dt)
{
    FollowerParams fp = follower(d);
    LongParams lp = long_params(d);
    LongCmd cmd;
    double v = d->v_x > 0.0 ? d->v_x : 0.0, vt, at;
    double steer = pf_command(&fp, &d->track, d->x, d->y, d->psi, v, d->s_prog, d->hint);
    d->steer = pf_limit(&fp, d->steer, steer, dt);
    sp_at(&d->track, d->v_prof, d->s_prog + d->speed_preview * v, &vt, &at);
    if (d->finished) {
        double u = d->v_finish * d->v_finish - 2.0 * d->a_stop * (d->s_prog - d->s_finish);
        double vs = u > 0.0 ? sqrt(u) : 0.0;
        if (vs < vt) {
            vt = vs;
            at = vs > 0.0 ? -d->a_stop : 0.0;
        }
    }
    d->v_target = vt;
    d->a_target = at;
    if (at < 0.0 && v < vt) {
        /* Below the braking curve, a racing driver brakes only as hard as reaching the
         * apex speed at the apex needs: on a constant-deceleration branch that is the
         * branch's deceleration times (v^2 - v_apex^2) / (v_target^2 - v_apex^2). Without
         * this the pedal follows the profile's braking point whatever the speed, and a car
         * that brakes better than another (ABS) ends up slower at the apex. */
        double va = sp_apex(&d->track, d->v_prof, d->s_prog + d->speed_preview * v);
        double den = vt * vt - va * va, w = den > 1e-9 ? (v * v - va * va) / den : 0.0;
        at *= w < 0.0 ? 0.0 : w;
    }
    {
        SpeedLimits l = limits(d);
        double k = d->k_eff[d->hint], k1 = d->k_eff[(d->hint + 1) % d->track.n];
        lc_command(&lp, v, vt, at, d->p_master, dt, d->mass * sp_drive_max(&l, v, k > k1 ? k : k1), &cmd);
    }
    if (d->finished && vt <= 0.0) {
        /* stopped: hold the car on the brake */
        cmd.T_drive = 0.0;
        cmd.p_master = d->p_master + d->p_rate_max * dt;
        if (cmd.p_master > 20 * BAR) cmd.p_master = d->p_master > 20 * BAR ? d->p_master : 20 * BAR;
    }
    d->p_master = cmd.p_master;
    d->T_drive_rl = d->T_drive_rr = cmd.T_drive;
}

static void brake_test_commands(DriverData *d, double t, double dt)
{
    double c = cos(d->psi0), sn = sin(d->psi0);
    d->s_track = d->s;
    d->lateral_error = -(d->x - d->x0) * sn + (d->y - d->y0) * c;
    if (t < d->steer_t0) {
        d->steer = 0.0;
    } else if (d->steer_ramp > 0.0 && t < d->steer_t0 + d->steer_ramp) {
        d->steer = d->steer_hold * ((t - d->steer_t0) / d->steer_ramp);
    } else {
        d->steer = d->steer_hold;
    }
    if (t < d->t_brake) {
        LongParams lp = long_params(d);
        LongCmd cmd;
        lp.brake_ff_gain = 1.0;
        lc_command(&lp, d->v_x, d->v0, 0.0, 0.0, dt, 1e30, &cmd);
        d->p_master = 0.0;
        d->T_drive_rl = d->T_drive_rr = cmd.T_drive;
        d->v_target = d->v0;
    } else {
        double frac = d->t_ramp > 0.0 ? (t - d->t_brake) / d->t_ramp : 1.0;
        d->p_master = d->p_brake * (frac < 1.0 ? frac : 1.0);
        d->T_drive_rl = d->T_drive_rr = 0.0;
        d->v_target = 0.0;
    }
    d->a_target = 0.0;
}

/* Loads the track, computes the profile and the outputs at the start time.
 * quiet: for outputs read in initialization mode, where errors are reported
 * later by fmi2ExitInitializationMode. */
static FmuStatus setup(FmuInstance *inst, int quiet)
{
    DriverData *d = fmu_data(inst);
    double t = fmu_time(inst);
    if (!(d->l_rear < d->wheelbase)) {
        if (!quiet)
            fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "l_rear = %g m must be smaller than wheelbase = %g m", d->l_rear,
                    d->wheelbase);
        return FMU_ERROR;
    }
    d->p_master = d->steer = d->T_drive_rl = d->T_drive_rr = 0.0;
    d->lap_count = d->finished = 0;
    d->last_lap_time = 0.0;
    d->lap_start = d->t_prev = t;
    if (d->mode == MODE_BRAKE_TEST) {
        d->x0 = d->x;
        d->y0 = d->y;
        d->psi0 = d->psi;
        d->track_length = 0.0;
        brake_test_commands(d, t, 0.0);
        return FMU_OK;
    }
    if (load_track(inst, d, quiet) != FMU_OK) return FMU_ERROR;
    {
        SpeedLimits l = limits(d);
        int i;
        sp_compute(&l, &d->track, d->v0, d->v_prof, d->k_eff);
        d->v_profile_min = d->v_profile_max = d->v_prof[0];
        for (i = 1; i < d->track.n; i++) {
            if (d->v_prof[i] < d->v_profile_min) d->v_profile_min = d->v_prof[i];
            if (d->v_prof[i] > d->v_profile_max) d->v_profile_max = d->v_prof[i];
        }
        if (!quiet)
            fmu_log(inst, FMU_OK, LOG_EVENTS, "target speed %.2f..%.2f m/s (mu %.2f)", d->v_profile_min,
                    d->v_profile_max, d->mu);
    }
    d->track_length = d->track.length;
    project(d, 1);
    d->s_prog_prev = d->s_prog;
    lap_commands(d, 0.0);
    return FMU_OK;
}

static FmuStatus exit_init(FmuInstance *inst) { return setup(inst, 0); }

/* Outputs in initialization mode; a bad setup leaves them at zero (the error is
 * reported by fmi2ExitInitializationMode). */
static FmuStatus init_outputs(FmuInstance *inst)
{
    DriverData *d = fmu_data(inst);
    if (setup(inst, 1) != FMU_OK) {
        d->p_master = d->steer = d->T_drive_rl = d->T_drive_rr = d->v_target = d->a_target = 0.0;
        d->s_track = d->lateral_error = d->track_length = 0.0;
    }
    return FMU_OK;
}

/* The driver decides once per communication step (a sampled controller): a step longer than this is a
 * mistake of the importer, not a driving input. */
#define DRIVER_MAX_STEP 1.0

/* The initial commands and track position come from the car's pose and speed (a lap:
 * projection on the track, speed profile; the brake test: speed hold): every output
 * may read every input. */
#define ALL_INPUTS " x y psi v_x s"
static const char *const init_dependencies[] = {
    "p_master" ALL_INPUTS,  "steer" ALL_INPUTS,         "T_drive_rl" ALL_INPUTS,    "T_drive_rr" ALL_INPUTS,
    "s_track" ALL_INPUTS,   "lateral_error" ALL_INPUTS, "v_target" ALL_INPUTS,      "a_target" ALL_INPUTS,
    "lap_count" ALL_INPUTS, "finished" ALL_INPUTS,      "last_lap_time" ALL_INPUTS, NULL,
};

static FmuStatus do_step(FmuInstance *inst, double t, double h)
{
    DriverData *d = fmu_data(inst);
    if (!(h <= DRIVER_MAX_STEP)) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR,
                "fmi2DoStep: communication step size %.17g s at t = %g exceeds %g s; the driver acts once per "
                "step, use steps of at most %g s (1 ms as in the SSP)",
                h, t, DRIVER_MAX_STEP, DRIVER_MAX_STEP);
        return FMU_ERROR;
    }
    if (d->mode == MODE_BRAKE_TEST) {
        brake_test_commands(d, t, h);
        return FMU_OK;
    }
    d->s_prog_prev = d->s_prog;
    project(d, 0);
    count_laps(d, t);
    d->t_prev = t;
    lap_commands(d, h);
    return FMU_OK;
}

const FmuModel fmu_model = {
    .identifier = "Driver",
    .description = "Formula Student driver: path follower and friction-limited target-speed profile on a track, or a "
                   "straight-line brake test",
    .author = FMU_AUTHOR,
    .version = "1.0",
    .vars = vars,
    .nvars = sizeof vars / sizeof *vars,
    .data_size = sizeof(DriverData),
    .can_handle_variable_step = 1,
    .default_step = 0.001,
    .default_stop = 60.0,
    .exit_init = exit_init,
    .do_step = do_step,
    .init_outputs = init_outputs,
    .init_dependencies = init_dependencies,
    .log_events_description = "Track loaded and the range of its target-speed profile",
};
