/* The plant's vehicle parameter list: one source of truth for the defaults
 * (vehicle.c's veh_default_params) and the FMU variable table (model.c).
 * A typical FS electric car: data/PROVENANCE-vehicle.md gives each default's
 * source and range.
 *
 * X-macro rows in the argument order of every parameter list (fmu.h's row
 * macros, abs_params.h, hyd_params.h):
 *   XR(name, field, default, min, max, unit, display_unit, description)  Real (double)
 * name: FMU variable name; field: member of VehParams.
 */
#ifndef VEH_PARAMS_H
#define VEH_PARAMS_H

#define VEH_PARAM_LIST(XR)                                                                                        \
    XR("m", m, 280.0, 50.0, 2000.0, "kg", NULL, "Total mass with driver")                                         \
    XR("h_cg", h_cg, 0.28, 0.05, 2.0, "m", NULL, "Total CG height above ground")                                  \
    XR("wheelbase", wheelbase, 1.57, 0.5, 5.0, "m", NULL, "Wheelbase")                                            \
    XR("weight_front", weight_front, 0.47, 0.1, 0.9, "1", "%", "Static front axle share of the total weight")     \
    XR("track_f", track_f, 1.22, 0.3, 3.0, "m", NULL, "Front track")                                              \
    XR("track_r", track_r, 1.19, 0.3, 3.0, "m", NULL, "Rear track")                                               \
    XR("Izz", Izz, 110.0, 1.0, 1e5, "kg.m2", NULL, "Total yaw inertia")                                           \
    XR("Iyy_s", Iyy_s, 85.0, 1.0, 1e5, "kg.m2", NULL, "Sprung-mass pitch inertia")                                \
    XR("Ixx_s", Ixx_s, 22.0, 0.5, 1e5, "kg.m2", NULL, "Sprung-mass roll inertia")                                 \
    XR("m_u_f", m_u_f, 10.0, 0.5, 60.0, "kg", NULL, "Unsprung mass per front corner")                             \
    XR("m_u_r", m_u_r, 11.0, 0.5, 60.0, "kg", NULL, "Unsprung mass per rear corner")                              \
    XR("R_wheel", R, 0.229, 0.1, 1.0, "m", "mm", "Effective rolling radius (= wheel-centre height)")              \
    XR("J_wheel_f", J_f, 0.3, 0.01, 20.0, "kg.m2", NULL, "Spin inertia of a front wheel")                         \
    XR("J_wheel_r", J_r, 0.3, 0.01, 20.0, "kg.m2", NULL, "Spin inertia of a rear wheel incl. drivetrain")         \
    XR("k_tire", k_t, 100e3, 1e3, 1e7, "N/m", "N/mm", "Tyre vertical stiffness")                                  \
    XR("c_tire", c_t, 50.0, 0.0, 1e5, "N.s/m", NULL, "Tyre vertical damping")                                     \
    XR("Crr", Crr, 0.015, 0.0, 0.2, "1", NULL, "Rolling resistance coefficient")                                  \
    XR("sigma_kappa", sigma_k, 0.10, 0.005, 2.0, "m", "mm", "Longitudinal relaxation length at small slip")       \
    XR("sigma_alpha", sigma_a, 0.25, 0.005, 2.0, "m", "mm", "Lateral relaxation length at small slip")            \
    XR("kappa_half", kappa_half, 0.1, 0.005, 100.0, "1", NULL,                                                    \
       "Longitudinal slip at which the relaxation length has halved (sliding patch)")                             \
    XR("alpha_half", alpha_half, 0.1, 0.005, 100.0, "1", NULL,                                                    \
       "Lateral slip (tan alpha) at which the relaxation length has halved")                                      \
    XR("v_low", v_low, 0.3, 0.01, 5.0, "m/s", "km/h", "Slip regularisation speed (slip decay at standstill)")     \
    XR("v_slip_damp", v_sd, 3.0, 0.01, 1e6, "m/s", NULL,                                                          \
       "Low-speed slip damping: slip added = slip velocity / v_slip_damp (large = off)")                          \
    XR("v_damp", v_damp, 1.0, 0.01, 10.0, "m/s", "km/h", "Speed below which the low-speed slip damping fades in") \
    /* ride about 3.5 Hz at the corners, damping ratio about 0.6 */                                               \
    XR("k_spring_f", k_s_f, 28e3, 100.0, 1e7, "N/m", "N/mm", "Front suspension wheel rate")                       \
    XR("k_spring_r", k_s_r, 30e3, 100.0, 1e7, "N/m", "N/mm", "Rear suspension wheel rate")                        \
    XR("c_damper_f", c_s_f, 1500.0, 0.0, 1e6, "N.s/m", NULL, "Front damper rate at the wheel")                    \
    XR("c_damper_r", c_s_r, 1600.0, 0.0, 1e6, "N.s/m", NULL, "Rear damper rate at the wheel")                     \
    XR("k_arb_f", k_arb_f, 17e3, 0.0, 1e7, "N.m/rad", "N.m/deg", "Front anti-roll bar roll stiffness")            \
    XR("k_arb_r", k_arb_r, 12e3, 0.0, 1e7, "N.m/rad", "N.m/deg", "Rear anti-roll bar roll stiffness")             \
    XR("rho_air", rho_air, 1.2, 0.0, 2.0, "kg/m3", NULL, "Air density")                                           \
    XR("CdA", CdA, 1.3, 0.0, 10.0, "m2", NULL, "Drag area")                                                       \
    XR("ClA", ClA, 3.2, -5.0, 20.0, "m2", NULL, "Downforce area (positive = downforce)")                          \
    XR("aero_balance", aero_bal, 0.45, 0.0, 1.0, "1", "%", "Front share of the downforce")                        \
    XR("h_cp", h_cp, 0.40, 0.0, 3.0, "m", NULL, "Height at which the drag acts")                                  \
    XR("g", g, 9.81, 1.0, 30.0, "m/s2", NULL, "Gravitational acceleration")

#endif
