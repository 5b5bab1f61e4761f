/* Vehicle body, ride, wheel and transient-slip dynamics (see vehicle.h). */
#include "vehicle.h"
#include "veh_params.h"

#include <math.h>
#include <stddef.h>

#define PI 3.14159265358979323846

#define DEF(n, f, d, lo, hi, u, du, desc) p->f = d;
void veh_default_params(VehParams *p) { VEH_PARAM_LIST(DEF) }
#undef DEF

const char *veh_check_params(const VehParams *p)
{
    double m_u_tot = 2.0 * (p->m_u_f + p->m_u_r);
    double ms = p->m - m_u_tot;
    if (!(ms > 0.1 * p->m))
        return "m_u_f, m_u_r: the unsprung masses (4 corners) must leave a sprung mass of at least 10 % of m";
    if (!(p->m * p->h_cg - m_u_tot * p->R > 0.0))
        return "h_cg, R: the sprung CG (from h_cg, R and the unsprung masses) must lie above the ground";
    {
        /* sprung CG x from the front axle must lie within the wheelbase */
        double x_cg = (1.0 - p->weight_front) * p->wheelbase;
        double xs = (p->m * x_cg - 2.0 * p->m_u_r * p->wheelbase) / ms;
        if (!(xs > 0.0 && xs < p->wheelbase))
            return "weight_front, m_u_f, m_u_r: the sprung CG must lie between the axles";
    }
    return NULL;
}

void veh_derive(const VehParams *p, VehDerived *d)
{
    int i;
    double L = p->wheelbase;
    double x_cg = (1.0 - p->weight_front) * L; /* from the front axle, rearward */
    double xs, Ws_f, Ws_r;
    d->m_u_tot = 2.0 * (p->m_u_f + p->m_u_r);
    d->ms = p->m - d->m_u_tot;
    d->hs = (p->m * p->h_cg - d->m_u_tot * p->R) / d->ms;
    xs = (p->m * x_cg - 2.0 * p->m_u_r * L) / d->ms;
    d->lf = x_cg;
    d->lr = L - x_cg;
    for (i = 0; i < VEH_NWHEELS; i++) {
        int front = i < 2;
        double half = 0.5 * (front ? p->track_f : p->track_r);
        double side = (i % 2 == 0) ? 1.0 : -1.0; /* left +y */
        d->a[i] = front ? xs : xs - L;
        d->b[i] = side * half;
        d->xw[i] = front ? d->lf : -d->lr;
        d->yw[i] = side * half;
        d->m_u[i] = front ? p->m_u_f : p->m_u_r;
        d->J[i] = front ? p->J_f : p->J_r;
        d->ks[i] = front ? p->k_s_f : p->k_s_r;
        d->cs[i] = front ? p->c_s_f : p->c_s_r;
        /* roll stiffness K = k_b * track^2 for a bar acting on the two deflections */
        d->kb[i] = (front ? p->k_arb_f : p->k_arb_r) / (4.0 * half * half);
    }
    Ws_f = d->ms * p->g * (L - xs) / L; /* sprung weight on the front axle */
    Ws_r = d->ms * p->g * xs / L;
    for (i = 0; i < VEH_NWHEELS; i++) {
        d->Fs0[i] = 0.5 * (i < 2 ? Ws_f : Ws_r);
        d->Fz0[i] = d->Fs0[i] + d->m_u[i] * p->g;
    }
    d->m_eff = p->m + 2.0 * (p->J_f + p->J_r) / (p->R * p->R);
}

void veh_state_nominal(const VehParams *p, double n[VEH_NSTATES])
{
    int i;
    (void)p;
    n[VX_VX] = 10.0;
    n[VX_VY] = 1.0;
    n[VX_R] = 1.0;
    n[VX_X] = 10.0;
    n[VX_Y] = 10.0;
    n[VX_PSI] = 1.0;
    n[VX_S] = 10.0;
    n[VX_Z] = 0.01;
    n[VX_TH] = 0.01;
    n[VX_PH] = 0.01;
    n[VX_VZ] = 0.1;
    n[VX_VTH] = 0.1;
    n[VX_VPH] = 0.1;
    for (i = 0; i < VEH_NWHEELS; i++) {
        n[VX_ZU0 + i] = 0.005;
        n[VX_VZU0 + i] = 0.1;
        n[VX_OM0 + i] = 50.0;
        n[VX_KA0 + i] = 0.1;
        n[VX_AL0 + i] = 0.1;
    }
}

void veh_initial_state(const VehParams *p, const VehDerived *d, double v0, double x[VEH_NSTATES])
{
    int i;
    double q = 0.5 * p->rho_air * v0 * v0;
    double D = q * p->CdA, F = q * p->ClA;
    double Ff = p->aero_bal * F, Fr = F - Ff;
    double a_x = -D / p->m; /* what the RHS gives at t = 0 (no tyre force yet) */
    double M, A, B, dFs[4], zb[4], th, z;
    for (i = 0; i < VEH_NSTATES; i++) x[i] = 0.0;
    /* Static balance of the sprung mass (same terms as in veh_rhs with all rates 0). */
    M = (d->hs - p->R) * d->m_u_tot * a_x - (p->h_cp - d->hs) * D + d->a[0] * Ff + d->a[2] * Fr;
    /* 2A + 2B = F (heave), 2 a_f A + 2 a_r B = M (pitch) */
    A = (M - d->a[2] * F) / (2.0 * (d->a[0] - d->a[2]));
    B = 0.5 * F - A;
    for (i = 0; i < VEH_NWHEELS; i++) {
        dFs[i] = i < 2 ? A : B;
        x[VX_ZU0 + i] = -dFs[i] / p->k_t;          /* tyre carries the extra load */
        zb[i] = x[VX_ZU0 + i] - dFs[i] / d->ks[i]; /* spring compression dFs/ks, no ARB (symmetric) */
    }
    th = (zb[2] - zb[0]) / (d->a[0] - d->a[2]);
    z = zb[0] + d->a[0] * th;
    x[VX_Z] = z;
    x[VX_TH] = th;
    x[VX_VX] = v0;
    for (i = 0; i < VEH_NWHEELS; i++) x[VX_OM0 + i] = v0 / p->R;
}

void veh_patch_positions(const VehDerived *d, const double x[VEH_NSTATES], double px[4], double py[4])
{
    int i;
    double c = cos(x[VX_PSI]), s = sin(x[VX_PSI]);
    for (i = 0; i < VEH_NWHEELS; i++) {
        px[i] = x[VX_X] + c * d->xw[i] - s * d->yw[i];
        py[i] = x[VX_Y] + s * d->xw[i] + c * d->yw[i];
    }
}

static void wheel_tyre(const VehParams *p, const VehDerived *d, const TireModel *tire, const VehInputs *in,
                       const double x[VEH_NSTATES], int i, double cd, double sd, VehWheel *w)
{
    double vx = x[VX_VX], vy = x[VX_VY], r = x[VX_R];
    double vcx = vx - r * d->yw[i], vcy = vy + r * d->xw[i];
    double fz = d->Fz0[i] - p->k_t * x[VX_ZU0 + i] - p->c_t * x[VX_VZU0 + i];
    double avx, fade = 0.0, ka, ta;
    w->vwx = vcx;
    w->vwy = vcy;
    if (i < 2) {
        w->vwx = cd * vcx + sd * vcy;
        w->vwy = -sd * vcx + cd * vcy;
    }
    w->Fz = fz > 0.0 ? fz : 0.0; /* lift-off: exactly zero, never pulling */
    w->vs = x[VX_OM0 + i] * p->R - w->vwx;
    w->V = sqrt(w->vwx * w->vwx + p->v_low * p->v_low);
    avx = fabs(w->vwx);
    if (avx < p->v_damp) fade = 0.5 * (1.0 + cos(PI * avx / p->v_damp));
    ka = x[VX_KA0 + i] + fade * w->vs / p->v_sd;
    ta = x[VX_AL0 + i] + fade * w->vwy / p->v_sd; /* tan alpha */
    tire_forces_side_tan_k(tire, (i % 2 == 0) ? TIRE_SIDE_LEFT : TIRE_SIDE_RIGHT, ka, ta, w->Fz, in->mu[i], in->mu_k[i],
                           &w->Fx, &w->Fy);
}

void veh_update_mu_k(const TireModel *tire, VehInputs *in, int force)
{
    int i;
    for (i = 0; i < VEH_NWHEELS; i++)
        if (force || !(in->mu_k_of[i] == in->mu[i])) {
            in->mu_k[i] = tire_mu_stiffness_factor(tire, in->mu[i]);
            in->mu_k_of[i] = in->mu[i];
        }
}

double veh_unlock_margin(const VehParams *p, const VehDerived *d, const TireModel *tire, const VehInputs *in,
                         double T_cap, const double x[VEH_NSTATES], int i)
{
    VehWheel w;
    wheel_tyre(p, d, tire, in, x, i, cos(in->steer), sin(in->steer), &w);
    return in->T_drive[i] - w.Fx * p->R - p->Crr * w.Fz * p->R - T_cap;
}

void veh_rhs(const VehParams *p, const VehDerived *d, const TireModel *tire, const VehInputs *in, const int locked[4],
             const double T_cap[4], const double x[VEH_NSTATES], double xdot[VEH_NSTATES], VehOut *out)
{
    veh_rhs_cached(p, d, tire, in, locked, T_cap, x, xdot, out, NULL);
}

/* What the body equations take from the aero and the four corners. */
typedef struct {
    double D, F_df, Fdf[4];      /* drag (opposing v_x), downforce, its share per corner */
    double dFs[4];               /* suspension force beyond the static preload, per corner */
    double Fz[4], Fx[4], Fy[4];  /* tyre forces, tyre frame */
    double Fxb_sum, Fyb_sum, Mz; /* tyre forces summed in the body frame, their yaw moment about the CG */
} VehLoads;

/* Spring, damper and anti-roll bar forces from the suspension deflections (compression positive). */
static void suspension_forces(const VehDerived *d, const double x[VEH_NSTATES], double dFs[4])
{
    double defl[4], ddefl[4];
    int i;
    for (i = 0; i < VEH_NWHEELS; i++) {
        double zb = x[VX_Z] - d->a[i] * x[VX_TH] + d->b[i] * x[VX_PH];
        double vzb = x[VX_VZ] - d->a[i] * x[VX_VTH] + d->b[i] * x[VX_VPH];
        defl[i] = x[VX_ZU0 + i] - zb;
        ddefl[i] = x[VX_VZU0 + i] - vzb;
    }
    for (i = 0; i < VEH_NWHEELS; i++) {
        int o = i ^ 1; /* other wheel on the same axle */
        dFs[i] = d->ks[i] * defl[i] + d->cs[i] * ddefl[i] + d->kb[i] * (defl[i] - defl[o]);
    }
}

/* Planar motion, sprung-mass heave, pitch and roll, unsprung heave. */
static void body_rhs(const VehParams *p, const VehDerived *d, const double x[VEH_NSTATES], const VehLoads *f,
                     double xdot[VEH_NSTATES], VehOut *out)
{
    double vx = x[VX_VX], vy = x[VX_VY], r = x[VX_R], psi = x[VX_PSI];
    double a_x = (f->Fxb_sum - f->D) / p->m, a_y = f->Fyb_sum / p->m;
    double sum_F = 0.0, M_pitch = 0.0, M_roll = 0.0;
    int i;
    xdot[VX_VX] = a_x + r * vy;
    xdot[VX_VY] = a_y - r * vx;
    xdot[VX_R] = f->Mz / p->Izz;
    xdot[VX_X] = cos(psi) * vx - sin(psi) * vy;
    xdot[VX_Y] = sin(psi) * vx + cos(psi) * vy;
    xdot[VX_PSI] = r;
    xdot[VX_S] = sqrt(vx * vx + vy * vy);

    for (i = 0; i < VEH_NWHEELS; i++) {
        sum_F += f->dFs[i];
        /* downforce enters at the axles: +a Fdf (nose down for the front share) */
        M_pitch += -d->a[i] * f->dFs[i] + d->a[i] * f->Fdf[i];
        M_roll += d->b[i] * f->dFs[i];
    }
    /* horizontal forces at ground level, unsprung inertia at wheel-centre height */
    M_pitch += -d->hs * f->Fxb_sum + (d->hs - p->R) * d->m_u_tot * a_x - (p->h_cp - d->hs) * f->D;
    M_roll += d->hs * f->Fyb_sum - (d->hs - p->R) * d->m_u_tot * a_y;
    xdot[VX_Z] = x[VX_VZ];
    xdot[VX_TH] = x[VX_VTH];
    xdot[VX_PH] = x[VX_VPH];
    xdot[VX_VZ] = (sum_F - f->F_df) / d->ms;
    xdot[VX_VTH] = M_pitch / p->Iyy_s;
    xdot[VX_VPH] = M_roll / p->Ixx_s;
    for (i = 0; i < VEH_NWHEELS; i++) {
        xdot[VX_ZU0 + i] = x[VX_VZU0 + i];
        xdot[VX_VZU0 + i] = ((f->Fz[i] - d->Fz0[i]) - f->dFs[i]) / d->m_u[i];
    }

    if (out) {
        for (i = 0; i < VEH_NWHEELS; i++) {
            out->Fx[i] = f->Fx[i];
            out->Fy[i] = f->Fy[i];
            out->Fz[i] = f->Fz[i];
        }
        out->a_x = a_x;
        out->a_y = a_y;
    }
}

void veh_rhs_cached(const VehParams *p, const VehDerived *d, const TireModel *tire, const VehInputs *in,
                    const int locked[4], const double T_cap[4], const double x[VEH_NSTATES], double xdot[VEH_NSTATES],
                    VehOut *out, VehTyreCache *cache)
{
    int i;
    double vx = x[VX_VX];
    /* straight ahead (most braking runs) skips a sincos per evaluation */
    double cd = in->steer == 0.0 ? 1.0 : cos(in->steer), sd = in->steer == 0.0 ? 0.0 : sin(in->steer);
    double q = 0.5 * p->rho_air * vx * fabs(vx);
    double Fxb_sum = 0.0, Fyb_sum = 0.0, Mz = 0.0; /* locals, not f's: xdot stores could alias f */
    VehLoads f;

    f.D = q * p->CdA;
    f.F_df = 0.5 * p->rho_air * vx * vx * p->ClA;
    f.Fdf[0] = f.Fdf[1] = 0.5 * p->aero_bal * f.F_df;
    f.Fdf[2] = f.Fdf[3] = 0.5 * (1.0 - p->aero_bal) * f.F_df;
    suspension_forces(d, x, f.dFs);

    /* tyres */
    for (i = 0; i < VEH_NWHEELS; i++) {
        VehWheel w;
        if (cache && (cache->reuse & (1u << i)))
            w = cache->wheel[i];
        else
            wheel_tyre(p, d, tire, in, x, i, cd, sd, &w);
        if (cache && cache->record) cache->wheel[i] = w;
        f.Fz[i] = w.Fz;
        f.Fx[i] = w.Fx;
        f.Fy[i] = w.Fy;
        {
            double qk = x[VX_KA0 + i] / p->kappa_half, qa = x[VX_AL0 + i] / p->alpha_half;
            xdot[VX_KA0 + i] = (w.vs - w.V * x[VX_KA0 + i]) * (1.0 + qk * qk) / p->sigma_k;
            xdot[VX_AL0 + i] = (w.vwy - w.V * x[VX_AL0 + i]) * (1.0 + qa * qa) / p->sigma_a;
        }
        {
            double fxb = w.Fx, fyb = w.Fy;
            if (i < 2) {
                fxb = cd * w.Fx - sd * w.Fy;
                fyb = sd * w.Fx + cd * w.Fy;
            }
            Fxb_sum += fxb;
            Fyb_sum += fyb;
            Mz += d->xw[i] * fyb - d->yw[i] * fxb;
        }
        /* wheel spin: Coulomb brake of capacity T_cap, rolling resistance while turning */
        {
            double Tnet = in->T_drive[i] - w.Fx * p->R - p->Crr * w.Fz * p->R;
            xdot[VX_OM0 + i] = locked[i] ? 0.0 : (Tnet - T_cap[i]) / d->J[i];
            if (out) {
                double avx = fabs(w.vwx);
                out->unlock[i] = Tnet - T_cap[i];
                out->slip[i] = avx > 1e-3 ? -w.vs / avx : 0.0;
            }
        }
    }
    f.Fxb_sum = Fxb_sum;
    f.Fyb_sum = Fyb_sum;
    f.Mz = Mz;
    body_rhs(p, d, x, &f, xdot, out);
}
