/* Checks that the plant FMU's parameter start values (model.c's variable table) are the
 * physics modules' own defaults (veh_default_params, hyd_default_params), so the two
 * cannot drift apart. Prints one line per mismatch; exit status 1 if any.
 *
 * Hydraulics: the FMU rows, hyd_param_table and hyd_default_params all expand the one list
 * in hyd_params.h, so what is checked is what can still go wrong: a HydParams field left out
 * of the list (never defaulted, range-checked or exposed), model.c's expansion of the list
 * (name, type, offset, start, range, unit, description of each row; no other row pointing
 * into HydParams) and defaults outside their own range. */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmu.h"
#include "hyd_params.h"
#include "hydraulics.h"
#include "vehicle.h"

#define NAME_R(n, f, d, lo, hi, u, du, desc) n,
#define NAME_I(n, f, d, lo, hi, desc) n,
static const char *const hyd_fmu_name[] = { HYD_PARAM_LIST(NAME_R, NAME_I) };
#define N_HYD_NAMES (sizeof hyd_fmu_name / sizeof hyd_fmu_name[0])

struct align_probe {
    char c;
    double d;
};
#define DOUBLE_ALIGN offsetof(struct align_probe, d)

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

/* Every byte of HydParams belongs to exactly one table entry, except alignment padding,
 * which can only follow an int (all fields are double or int). Limit: an int field left out
 * right behind another int looks like that padding; HydParams has a single int. */
static int check_hyd_layout(const HydParamInfo *info, size_t n)
{
    int owner[sizeof(HydParams)];
    size_t i, k, a;
    int bad = 0;
    for (k = 0; k < sizeof(HydParams); k++) owner[k] = -1;
    for (i = 0; i < n; i++) {
        size_t size = info[i].is_int ? sizeof(int) : sizeof(double);
        if (info[i].offset + size > sizeof(HydParams)) {
            printf("%s: offset %lu + size %lu lies outside HydParams\n", info[i].name, (unsigned long)info[i].offset,
                   (unsigned long)size);
            bad++;
            continue;
        }
        for (k = info[i].offset; k < info[i].offset + size; k++) {
            if (owner[k] >= 0) {
                printf("%s overlaps %s at byte %lu (field listed twice?)\n", info[i].name, info[owner[k]].name,
                       (unsigned long)k);
                bad++;
                break;
            }
            owner[k] = (int)i;
        }
    }
    for (a = 0; a < sizeof(HydParams); a = k) {
        int padding;
        for (k = a; k < sizeof(HydParams) && owner[k] < 0; k++) continue;
        if (k == a) {
            k++;
            continue;
        }
        padding = a > 0 && owner[a - 1] >= 0 && info[owner[a - 1]].is_int && k - a < DOUBLE_ALIGN &&
                  (k == sizeof(HydParams) || k % DOUBLE_ALIGN == 0);
        if (!padding) {
            printf("bytes %lu..%lu of HydParams are in no hyd_param_table entry (field missing from hyd_params.h?)\n",
                   (unsigned long)a, (unsigned long)(k - 1));
            bad++;
        }
    }
    return bad;
}

/* model.c's row of each list entry: one parameter of the entry's type at the entry's place in
 * PlantData's HydParams, with the module default as start and the module's range, unit and
 * description; and no other row inside the HydParams block. */
static int check_hyd_vars(const HydParamInfo *info, size_t n, const HydParams *hp)
{
    size_t i, k, base = 0;
    int bad = 0, in_block = 0;
    for (i = 0; i < n; i++) {
        const char *name = hyd_fmu_name[i], *p = (const char *)hp + info[i].offset;
        const FmuVar *v = find(name);
        if (check(name, info[i].is_int ? (double)*(const int *)(const void *)p : *(const double *)(const void *)p)) {
            bad++;
            continue;
        }
        if (v->type != (info[i].is_int ? FMU_INTEGER : FMU_REAL)) {
            printf("%s: FMU type %d, HydParams field %s is %s\n", name, (int)v->type, info[i].name,
                   info[i].is_int ? "int" : "double");
            bad++;
        }
        if (i == 0) base = v->offset - info[0].offset;
        if (v->offset != base + info[i].offset) {
            printf("%s: offset %lu in PlantData is not HydParams field %s (expected %lu)\n", name,
                   (unsigned long)v->offset, info[i].name, (unsigned long)(base + info[i].offset));
            bad++;
        }
        if (v->min != info[i].min || v->max != info[i].max) {
            printf("%s: FMU range [%.17g, %.17g], hyd_check_params' [%.17g, %.17g]\n", name, v->min, v->max,
                   info[i].min, info[i].max);
            bad++;
        }
        if (!info[i].is_int && (!v->unit || strcmp(v->unit, info[i].unit) != 0)) {
            printf("%s: FMU unit %s, hydraulics unit %s\n", name, v->unit ? v->unit : "(none)", info[i].unit);
            bad++;
        }
        if (!v->description || strcmp(v->description, info[i].description) != 0) {
            printf("%s: FMU description differs from hyd_param_table's\n", name);
            bad++;
        }
    }
    for (k = 0; k < fmu_model.nvars; k++)
        if (fmu_model.vars[k].offset >= base && fmu_model.vars[k].offset < base + sizeof(HydParams)) in_block++;
    if (in_block != (int)n) {
        printf("%d FMU variables lie in HydParams, hyd_param_table has %lu entries\n", in_block, (unsigned long)n);
        bad++;
    }
    return bad;
}

int main(void)
{
    VehParams vp;
    HydParams hp;
    size_t n;
    const char *msg;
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
    bad += check_hyd_layout(info, n);
    if (n != N_HYD_NAMES) {
        printf("hyd_param_table has %lu entries, hyd_params.h %lu\n", (unsigned long)n, (unsigned long)N_HYD_NAMES);
        bad++;
    } else {
        bad += check_hyd_vars(info, n, &hp);
        checked += (int)n;
    }
    if (hyd_check_params(&hp, &msg) >= 0) {
        printf("hyd_default_params fails hyd_check_params: %s\n", msg);
        bad++;
    }
    printf("%d parameters checked, %d mismatches\n", checked, bad);
    return bad ? 1 : 0;
}
