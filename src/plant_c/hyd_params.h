/* The plant's brake-hydraulics parameter list: one source of truth for the
 * defaults and range checks in hydraulics.c (hyd_default_params,
 * hyd_param_table, hyd_check_params) and the FMU variable table (model.c).
 *
 * X-macro rows in the argument order of every parameter list (fmu.h's row
 * macros, abs_params.h, veh_params.h), expanded by the includer in the
 * declaration order of HydParams (tests/c_units/test_hydraulics.py checks order and
 * completeness):
 *   XR(name, field, default, min, max, unit, display_unit, description)  Real (double)
 *   XI(name, field, default, min, max, description)                       Integer (int)
 * name: FMU variable name; field: member of HydParams (they differ only where
 * the field name would be ambiguous in the plant, rho -> rho_fluid).
 * Both bounds are closed (modelDescription.xml cannot express an open one), so
 * min is the smallest physically meaningful value: an importer may use each
 * declared bound and the plant accepts it.
 * min and max are quoted verbatim (preprocessor stringising) in the error
 * message, e.g. "tau_in must be a finite number in [1e-5, 0.1] s": keep their
 * spelling when editing. display_unit: a string literal or NULL.
 */
#ifndef HYD_PARAMS_H
#define HYD_PARAMS_H

#define HYD_PARAM_LIST(XR, XI)                                                                                         \
    /* --- fluid and orifice law --- */                                                                                \
    XR("rho_fluid", rho, 1050.0 /* DOT 4 */, 500.0, 2000.0, "kg/m3", NULL, "Brake fluid density")                      \
    XR("dp_lam", dp_lam, 1e4 /* 0.1 bar: well below working pressures */, 1.0, 1e6, "Pa", "bar",                       \
       "Orifice turbulent/laminar transition pressure difference")                                                     \
    /* --- master cylinder -> circuits (brake balance, rear proportioning) --- */                                      \
    XR("ratio_f", ratio_f, 1.0, 0.0, 5.0, "1", NULL, "Front circuit pressure / master pressure")                       \
    XR("ratio_r", ratio_r, 1.0, 0.0, 5.0, "1", NULL,                                                                   \
       "Rear circuit pressure / master pressure below the proportioning knee")                                         \
    XR("p_prop_knee", p_prop_knee, 3e6, 0.0, 1e8, "Pa", "bar", "Rear proportioning valve knee pressure")               \
    XR("prop_slope", prop_slope, 1.0 /* proportioning off by default */, 0.0, 1.0, "1", NULL,                          \
       "Rear pressure slope above the knee (1 = no proportioning)")                                                    \
    XR("dp_prop_smooth", dp_prop_smooth, 2e5, 1.0, 1e7, "Pa", "bar", "Rounding width of the proportioning knee")       \
    /* --- modulator valves --- */                                                                                     \
    XR("Cd_in", Cd_in, 0.65, 0.01, 1.0, "1", NULL, "Inlet valve discharge coefficient")                                \
    XR("Cd_out", Cd_out, 0.65, 0.01, 1.0, "1", NULL, "Outlet valve discharge coefficient")                             \
    /* Diameters sized for a 0 -> 100 bar t90 of about 20 ms on both axles. */                                         \
    XR("d_in_f", d_in_f, 0.68e-3, 1e-5, 0.01, "m", "mm", "Front inlet effective orifice diameter (valve and line)")    \
    XR("d_in_r", d_in_r, 0.56e-3, 1e-5, 0.01, "m", "mm", "Rear inlet effective orifice diameter (valve and line)")     \
    XR("d_out_f", d_out_f, 0.70e-3, 1e-5, 0.01, "m", "mm", "Front outlet valve orifice diameter")                      \
    XR("d_out_r", d_out_r, 0.60e-3, 1e-5, 0.01, "m", "mm", "Rear outlet valve orifice diameter")                       \
    XR("tau_in", tau_in, 3e-3, 1e-5, 0.1, "s", "ms", "Inlet valve magnetic lag time constant")                         \
    XR("tau_out", tau_out, 3e-3, 1e-5, 0.1, "s", "ms", "Outlet valve magnetic lag time constant")                      \
    XI("pwm_mode", pwm_mode, 0, 0, 1, "Valve duty: 0 averaged opening, 1 simulate PWM switching edges")                \
    XR("f_pwm", f_pwm, 200.0, 1.0, 1e5, "Hz", NULL, "Valve PWM frequency (pwm_mode 1)")                                \
    /* --- calipers (incl. hose): C(p) = Cinf + C0 / (1 + p / p_c) --- */                                              \
    /* About 0.50 cm3 (front) and 0.34 cm3 (rear) per caliper at 100 bar, rear scaled by piston area. */               \
    XR("C0_f", C0_f, 1.31e-13, 1e-16, 1e-10, "m3/Pa", "cm3/bar", "Front caliper low-pressure compliance part")         \
    XR("C0_r", C0_r, 0.89e-13, 1e-16, 1e-10, "m3/Pa", "cm3/bar", "Rear caliper low-pressure compliance part")          \
    XR("Cinf_f", Cinf_f, 1.0e-14, 0.0, 1e-10, "m3/Pa", "cm3/bar",                                                      \
       "Front caliper/hose pressure-independent compliance")                                                           \
    XR("Cinf_r", Cinf_r, 0.7e-14, 0.0, 1e-10, "m3/Pa", "cm3/bar", "Rear caliper/hose pressure-independent compliance") \
    XR("p_c_f", p_c_f, 1.5e6, 1e3, 1e8, "Pa", "bar", "Front compliance stiffening pressure")                           \
    XR("p_c_r", p_c_r, 1.5e6, 1e3, 1e8, "Pa", "bar", "Rear compliance stiffening pressure")                            \
    /* --- brake torque = p * A_piston * 2 pads * mu_pad * r_eff --- */                                                \
    /* Gains 6.55e-4 * 2 * 0.45 * 0.090 = 5.31e-5 N.m/Pa (5.31 N.m/bar) front,                                         \
     * 4.45e-4 * 2 * 0.45 * 0.080 = 3.20e-5 (3.20 N.m/bar) rear. */                                                    \
    XR("A_piston_f", A_piston_f, 6.55e-4, 1e-6, 0.01, "m2", "cm2", "Front piston area on one side of the disc")        \
    XR("A_piston_r", A_piston_r, 4.45e-4, 1e-6, 0.01, "m2", "cm2", "Rear piston area on one side of the disc")         \
    XR("mu_pad_f", mu_pad_f, 0.45, 0.0, 2.0, "1", NULL, "Front pad friction coefficient")                              \
    XR("mu_pad_r", mu_pad_r, 0.45, 0.0, 2.0, "1", NULL, "Rear pad friction coefficient")                               \
    XR("r_eff_f", r_eff_f, 0.090, 0.01, 0.5, "m", "mm", "Front effective friction radius")                             \
    XR("r_eff_r", r_eff_r, 0.080, 0.01, 0.5, "m", "mm", "Rear effective friction radius")                              \
    /* --- low-pressure accumulator (one per circuit) --- */                                                           \
    XR("p_acc_pre", p_acc_pre, 2e5, 0.0, 5e6, "Pa", "bar", "Low-pressure accumulator spring preload pressure")         \
    XR("k_acc", k_acc, 1e11 /* +3 bar at full */, 0.0, 1e16, "Pa/m3", NULL, "Low-pressure accumulator spring rate")    \
    XR("V_acc_max", V_acc_max, 3e-6, 1e-7, 1e-4, "m3", "cm3", "Low-pressure accumulator capacity (end stop)")          \
    XR("k_acc_stop", k_acc_stop, 1e14, 0.0, 1e18, "Pa/m3", NULL, "Low-pressure accumulator end-stop stiffness")        \
    XR("V_acc_eps", V_acc_eps, 1e-8, 1e-12, 1e-6, "m3", "cm3", "Smoothing volume of accumulator preload and end stop") \
    /* --- return pump (one per circuit) --- */                                                                        \
    XR("Q_pump_max", Q_pump_max, 4e-6, 0.0, 1e-3, "m3/s", "cm3/s", "Return pump delivery per circuit")                 \
    XR("V_pump_eps", V_pump_eps, 2e-8, 1e-12, 1e-5, "m3", "cm3",                                                       \
       "Accumulator volume below which the pump delivery fades")

#endif
