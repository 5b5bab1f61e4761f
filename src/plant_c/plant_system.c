/* The plant's ODE system: vehicle and brake hydraulics on one state vector, with the
 * wheel modes (see plant_solver.h). */
#include "plant_solver.h"

void plant_rhs(const PlantSys *s, const double x[PLANT_NX], double xdot[PLANT_NX], VehOut *out)
{
    double T_cap[4];
    hyd_brake_torque(&s->hp, x + PLANT_IX_HYD, T_cap);
    veh_rhs(&s->vp, &s->vd, &s->tire, &s->vin, s->locked, T_cap, x, xdot, out);
    hyd_rhs(&s->hp, s->p_master, s->target_in, s->target_out, x + PLANT_IX_HYD, xdot + PLANT_IX_HYD);
}

void plant_initial_state(PlantSys *s, double v0)
{
    int i;
    veh_initial_state(&s->vp, &s->vd, v0, s->x);
    hyd_init_states(&s->hp, s->x + PLANT_IX_HYD);
    for (i = 0; i < VEH_NWHEELS; i++) s->locked[i] = !(s->x[VX_OM0 + i] > 0.0);
    s->need_reinit = 1;
}

int plant_fix_modes(PlantSys *s)
{
    double xdot[PLANT_NX];
    VehOut out;
    int i, changed = 0;
    plant_rhs(s, s->x, xdot, &out);
    for (i = 0; i < VEH_NWHEELS; i++) {
        if (s->locked[i] && out.unlock[i] > 0.0) {
            s->locked[i] = 0;
            changed++;
        } else if (!s->locked[i] && !(s->x[VX_OM0 + i] > 0.0) && out.unlock[i] <= 0.0) {
            s->locked[i] = 1;
            s->x[VX_OM0 + i] = 0.0;
            changed++;
        }
    }
    return changed;
}

void ps_request_reinit(PlantSys *s) { s->need_reinit = 1; }
