/* Checks that the plant FMU's parameter start values (model.c's variable table) are the
 * physics modules' own defaults (veh_default_params, hyd_default_params), so the two
 * cannot drift apart. Prints one line per mismatch; exit status 1 if any. */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmu.h"
#include "hydraulics.h"
#include "vehicle.h"

static const FmuVar *find(const char *name)
{
    size_t i;
    for (i = 0; i < fmu_model.nvars; i++)
        if (strcmp(fmu_model.vars[i].name, name) == 0) return &fmu_model.vars[i];
    return NULL;
}

static int check(const char *name, double expected)
{
    const FmuVar *v = find(name);
    if (!v) {
        printf("missing parameter %s\n", name);
        return 1;
    }
    if (v->causality != CAUS_PARAMETER) {
        printf("%s is not a parameter\n", name);
        return 1;
    }
    if (!(fabs(v->start - expected) <= 1e-12 * fabs(expected))) {
        printf("%s: start %.17g, module default %.17g\n", name, v->start, expected);
        return 1;
    }
    return 0;
}

int main(void)
{
    VehParams vp;
    HydParams hp;
    size_t i, n;
    int bad = 0, checked = 0;
    const HydParamInfo *info = hyd_param_table(&n);
    veh_default_params(&vp);
    hyd_default_params(&hp);
#define V(name, field) (bad += check(name, vp.field), checked++)
    V("m", m);
    V("h_cg", h_cg);
    V("wheelbase", wheelbase);
    V("weight_front", weight_front);
    V("track_f", track_f);
    V("track_r", track_r);
    V("Izz", Izz);
    V("Iyy_s", Iyy_s);
    V("Ixx_s", Ixx_s);
    V("m_u_f", m_u_f);
    V("m_u_r", m_u_r);
    V("R_wheel", R);
    V("J_wheel_f", J_f);
    V("J_wheel_r", J_r);
    V("k_tire", k_t);
    V("c_tire", c_t);
    V("Crr", Crr);
    V("sigma_kappa", sigma_k);
    V("sigma_alpha", sigma_a);
    V("kappa_half", kappa_half);
    V("alpha_half", alpha_half);
    V("v_low", v_low);
    V("v_slip_damp", v_sd);
    V("v_damp", v_damp);
    V("k_spring_f", k_s_f);
    V("k_spring_r", k_s_r);
    V("c_damper_f", c_s_f);
    V("c_damper_r", c_s_r);
    V("k_arb_f", k_arb_f);
    V("k_arb_r", k_arb_r);
    V("rho_air", rho_air);
    V("CdA", CdA);
    V("ClA", ClA);
    V("aero_balance", aero_bal);
    V("h_cp", h_cp);
    V("g", g);
    for (i = 0; i < n; i++) {
        const char *name = strcmp(info[i].name, "rho") == 0 ? "rho_fluid" : info[i].name;
        const char *p = (const char *)&hp + info[i].offset;
        double value = info[i].is_int ? (double)*(const int *)p : *(const double *)p;
        const FmuVar *v = find(name);
        bad += check(name, value);
        checked++;
        if (v && !info[i].is_int && v->min > info[i].min) {
            printf("%s: table min %g is stricter than hyd_check_params' %g\n", name, v->min, info[i].min);
            bad++;
        }
        if (v && !info[i].is_int && v->max < info[i].max) {
            printf("%s: table max %g is stricter than hyd_check_params' %g\n", name, v->max, info[i].max);
            bad++;
        }
    }
    printf("%d parameters checked, %d mismatches\n", checked, bad);
    return bad ? 1 : 0;
}
