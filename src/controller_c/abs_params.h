/* The ABS controller's parameter list: one source of truth for the core's
 * defaults and range checks (abs_core.c) and the FMU variable table (model.c).
 *
 * X-macro rows, expanded by the includer:
 *   XR(name, field, default, min, max, unit, display_unit, description)  Real  (double)
 *   XI(name, field, default, min, max, description)                       Integer (int)
 *   XB(name, field, default, tunable, description)                         Boolean (int 0/1)
 * (tunable: may change during the simulation; every other parameter is fixed)
 * `field` is a member designator of AbsParams (may carry array subscripts).
 */
#ifndef ABS_PARAMS_H
#define ABS_PARAMS_H

/* Default TSK consequent constant of rule (i, j): the classic diagonal
 * (MacVicar-Whelan) PD table, output level L_i + L_j with L = -1..1, saturated. */
#define ABS_SAT1(x) ((x) > 1.0 ? 1.0 : ((x) < -1.0 ? -1.0 : (x)))
#define ABS_TSK_R0(i, j) ABS_SAT1(-2.0 + 0.5 * (i) + 0.5 * (j))

/* Rule rows of one consequent coefficient `c` (r, p or q) for e-term i. */
#define ABS_TSK_ROW(XR, c, dflt, desc, i, I)                                                               \
    XR("tsk_" #c "_" #I "_NB", tsk_##c[i][0], dflt(i, 0), -10.0, 10.0, "1", NULL, desc " e=" #I ", de=NB") \
    XR("tsk_" #c "_" #I "_NS", tsk_##c[i][1], dflt(i, 1), -10.0, 10.0, "1", NULL, desc " e=" #I ", de=NS") \
    XR("tsk_" #c "_" #I "_ZE", tsk_##c[i][2], dflt(i, 2), -10.0, 10.0, "1", NULL, desc " e=" #I ", de=ZE") \
    XR("tsk_" #c "_" #I "_PS", tsk_##c[i][3], dflt(i, 3), -10.0, 10.0, "1", NULL, desc " e=" #I ", de=PS") \
    XR("tsk_" #c "_" #I "_PB", tsk_##c[i][4], dflt(i, 4), -10.0, 10.0, "1", NULL, desc " e=" #I ", de=PB")

#define ABS_TSK_TABLE(XR, c, dflt, desc)  \
    ABS_TSK_ROW(XR, c, dflt, desc, 0, NB) \
    ABS_TSK_ROW(XR, c, dflt, desc, 1, NS) \
    ABS_TSK_ROW(XR, c, dflt, desc, 2, ZE) \
    ABS_TSK_ROW(XR, c, dflt, desc, 3, PS) \
    ABS_TSK_ROW(XR, c, dflt, desc, 4, PB)

#define ABS_ZERO2(i, j) 0.0

#define ABS_PARAM_LIST(XR, XI, XB)                                                                                     \
    /* --- general --- */                                                                                              \
    XB("abs_enabled", abs_enabled, 1, 1,                                                                               \
       "ABS on; when off every valve command is +1 (driver pressure passes through)")                                  \
    XI("algorithm", algorithm, 1, 1, 4,                                                                                \
       "Slip controller: 1 fuzzy PID-type TSK, 2 PID on slip, 3 threshold build/hold/dump, 4 sliding mode")            \
    XB("select_low_rear", select_low_rear, 1, 0,                                                                       \
       "Rear axle select-low: both rear wheels get the lower pressure reference of the two")                           \
    XB("gma", gma, 1, 0,                                                                                               \
       "Front axle yaw-moment build-up limitation: the pressure difference between the front wheels may grow only at " \
       "gma_rate")                                                                                                     \
    XR("gma_dp0", gma_dp0, 10e5, 0.0, 3e7, "Pa", "bar",                                                                \
       "Front pressure-reference difference always allowed (no yaw moment limitation below it)")                       \
    XR("gma_rate", gma_rate, 5e5, 0.0, 1e10, "Pa/s", "bar/s",                                                          \
       "Rate at which the allowed front pressure-reference difference may grow (yaw moment build-up)")                 \
    XR("gma_psi_lim", gma_psi_lim, 0.045, 0.0, 1.0, "rad", "deg",                                                      \
       "Heading deviation towards the front high-mu side (predicted gma_t_psi ahead) above which the allowed "         \
       "difference shrinks")                                                                                           \
    XR("gma_k_psi", gma_k_psi, 3e8, 0.0, 1e12, "Pa/s", "bar/s",                                                        \
       "Heading cap of GMA: the allowed difference's rate falls by gma_k_psi per rad the predicted heading exceeds "   \
       "gma_psi_lim (excess clamped at gma_psi_lim; the allowance may shrink below gma_dp0 to select-low), 0 = off")   \
    XR("gma_t_psi", gma_t_psi, 0.05, 0.0, 5.0, "s", NULL,                                                              \
       "Prediction time of the heading deviation in the GMA heading cap: psi + gma_t_psi (r - v steer / L)")           \
    /* --- car geometry (wheel speeds referred to the CG) --- */                                                       \
    XR("wheelbase", wheelbase, 1.57, 0.5, 5.0, "m", NULL, "Wheelbase")                                                 \
    XR("l_front", l_front, 0.832, 0.05, 4.9, "m", NULL, "CG to front axle (wheelbase x rear weight fraction)")         \
    XR("track_f", track_f, 1.22, 0.3, 3.0, "m", NULL, "Front track")                                                   \
    XR("track_r", track_r, 1.19, 0.3, 3.0, "m", NULL, "Rear track")                                                    \
    /* --- stability while braking in a turn --- */                                                                    \
    XB("stab", stab, 1, 0,                                                                                             \
       "Stability in a turn: rear slip target lowered with lateral acceleration, outer-front slip target raised when " \
       "the car rotates faster than its path (oversteer), GMA off in a turn")                                          \
    XR("stab_ay_rear", stab_ay_rear, 0.5, 0.0, 1.0, "1", NULL,                                                         \
       "Rear slip target reduction at |a_y| >= stab_ay_ref: s*_rear = s* (1 - stab_ay_rear min(1, |a_y| / "            \
       "stab_ay_ref))")                                                                                                \
    XR("stab_ay_ref", stab_ay_ref, 10.0, 0.1, 100.0, "m/s2", NULL,                                                     \
       "Lateral acceleration of the full rear slip target reduction")                                                  \
    XR("stab_beta0", stab_beta0, 0.035, 0.0, 1.0, "rad", "deg",                                                        \
       "Sideslip angle the stability logic tolerates before it acts")                                                  \
    XR("stab_k_beta", stab_k_beta, 3.0, 0.0, 100.0, "1", NULL,                                                         \
       "Front slip-target increase per radian of sideslip beyond stab_beta0 (oversteer side)")                         \
    XR("stab_r0", stab_r0, 0.05, 0.0, 10.0, "rad/s", "deg/s",                                                          \
       "Yaw rate beyond the path's rotation a_y / v tolerated before the stability logic acts")                        \
    XR("stab_k_r", stab_k_r, 0.5, 0.0, 100.0, "s", NULL,                                                               \
       "Front slip-target increase per rad/s (unit s = 1/(rad/s)) of yaw rate beyond a_y / v + stab_r0")               \
    XR("stab_slip_max", stab_slip_max, 0.3, 0.0, 1.0, "1", NULL,                                                       \
       "Largest outer-front slip-target increase (the wheel stays modulated: most of its braking force for the yaw "   \
       "moment back, no lock)")                                                                                        \
    XR("stab_ay_turn", stab_ay_turn, 4.0, 0.0, 100.0, "m/s2", NULL,                                                    \
       "Lateral acceleration above which the car counts as turning: GMA and rear select-low are off (the wheels of "   \
       "an axle differ by load, not by friction); each rear wheel runs at its own lowered target")                     \
    XR("stab_psi_rear", stab_psi_rear, 0.9, 0.0, 1.0, "1", NULL,                                                       \
       "Rear slip-target reduction while the heading deviates (not turning) and still grows: s*_rear x (1 - "          \
       "stab_psi_rear min(1, (|psi| - stab_psi0) / stab_psi_ref) min(1, r_away / stab_psi_r))")                        \
    XR("stab_psi0", stab_psi0, 0.02, 0.0, 1.0, "rad", "deg",                                                           \
       "Heading deviation (integral of r - v steer / L while braking) tolerated before the rear slip target is "       \
       "lowered")                                                                                                      \
    XR("stab_psi_ref", stab_psi_ref, 0.02, 0.001, 1.0, "rad", "deg",                                                   \
       "Heading deviation beyond stab_psi0 of the full rear slip-target reduction")                                    \
    XR("stab_psi_r", stab_psi_r, 0.1, 0.001, 10.0, "rad/s", "deg/s",                                                   \
       "Yaw rate away from straight (r - v steer / L in the heading deviation's direction) of the full reduction")     \
    XR("stab_psi_tau", stab_psi_tau, 0.1, 0.0, 10.0, "s", "ms",                                                        \
       "Decay time of the heading logic's rear slip-target reduction (fast attack)")                                   \
    XR("stab_tau", stab_tau, 0.1, 0.0, 10.0, "s", NULL,                                                                \
       "Decay time of the front slip-target increase once the car is stable again")                                    \
    /* --- slip target on low friction --- */                                                                          \
    XB("tgt_mu_sched", tgt_mu_sched, 0, 0,                                                                             \
       "Slip target scheduled on the friction in use (estimated from the deceleration while in ABS): slip_target "     \
       "min(1, mu/tgt_mu_ref)^tgt_mu_exp; false: the fixed slip_target")                                               \
    XR("tgt_mu_ref", tgt_mu_ref, 1.2, 0.05, 5.0, "1", NULL,                                                            \
       "Friction at and above which slip_target applies unchanged")                                                    \
    XR("tgt_mu_exp", tgt_mu_exp, 0.56, 0.0, 2.0, "1", NULL,                                                            \
       "Exponent of the peak slip's friction dependence (0.56: Burckhardt's dry, wet and snow curves)")                \
    XR("tgt_mu_tau", tgt_mu_tau, 0.1, 0.0, 10.0, "s", NULL, "Low-pass time constant of the friction estimate")         \
    XR("tgt_min", tgt_min, 0.03, 0.005, 0.5, "1", NULL, "Lowest scheduled slip target")                                \
    XB("tgt_peak", tgt_peak, 1, 0,                                                                                     \
       "Online peak search: each wheel's slip target follows the peak of the mu-slip curve measured from its spin "    \
       "balance (caliper pressure, wheel deceleration); false: slip_target (or the friction schedule)")                \
    XR("pk_tau", pk_tau, 0.25, 0.01, 5.0, "s", NULL,                                                                   \
       "Window (exponential weights) of the force-slip regression of the peak search")                                 \
    XR("pk_settle", pk_settle, 0.1, 0.0, 2.0, "s", NULL,                                                               \
       "Time after a wheel enters ABS (or returns from a release) before the peak search's window opens")              \
    XR("pk_e_ref", pk_e_ref, 0.1, -0.5, 0.9, "1", NULL,                                                                \
       "Elasticity d ln Fx / d ln slip the peak search holds (1 linear part, 0 peak)")                                 \
    XR("pk_rate", pk_rate, 4.0, 0.0, 50.0, "1/s", NULL,                                                                \
       "Relative rate of the peak search's target per unit elasticity error")                                          \
    XR("pk_ds_min", pk_ds_min, 0.002, 0.0, 0.1, "1", NULL,                                                             \
       "Slip standard deviation in the window below which the slope is not used")                                      \
    XR("pk_jump", pk_jump, 0.3, 0.05, 10.0, "1", NULL,                                                                 \
       "Relative change of the tyre force from the window mean that the peak search reads as a new road (window "      \
       "restarts; on a rise the target restarts from slip_target)")                                                    \
    XR("pk_max", pk_max, 0.3, 0.02, 0.6, "1", NULL, "Highest slip target of the peak search")                          \
    XR("pk_dv", pk_dv, 0.35, 0.0, 5.0, "m/s", NULL,                                                                    \
       "Lowest wheel-speed deficit the peak search's target asks for (at low speed a smaller slip is below the "       \
       "estimate's resolution)")                                                                                       \
    XR("pk_dither", pk_dither, 0.1, 0.0, 0.5, "1", NULL,                                                               \
       "Relative amplitude of the square dither on the peak search's target")                                          \
    XR("pk_dither_rear", pk_dither_rear, 0.0, 0.0, 0.5, "1", NULL,                                                     \
       "The same on the rear wheels (their select-low pair answers a target step with a deep dip)")                    \
    XR("pk_dither_T", pk_dither_T, 0.2, 0.004, 5.0, "s", NULL, "Period of the peak search's dither")                   \
    XR("mass", mass, 280.0, 50.0, 2000.0, "kg", NULL,                                                                  \
       "Car mass with driver (friction estimate: drag and downforce per unit mass)")                                   \
    XR("CdA", CdA, 1.3, 0.0, 10.0, "m2", NULL, "Drag area (friction estimate)")                                        \
    XR("ClA", ClA, 3.2, -5.0, 20.0, "m2", NULL, "Downforce area (friction estimate)")                                  \
    XR("rho_air", rho_air, 1.2, 0.0, 2.0, "kg/m3", NULL, "Air density (friction estimate)")                            \
    /* --- plausibility monitor and fallback --- */                                                                    \
    XB("flt", flt, 1, 0,                                                                                               \
       "Plausibility monitor: every ABS wheel reads slipping, does not recover, and gets far less than the driver's "  \
       "pressure: the estimate is wrong; fall back to plain braking (abs_fault)")                                      \
    XR("flt_time", flt_time, 0.2, 0.01, 10.0, "s", NULL,                                                               \
       "Time the implausible condition must hold before the fallback")                                                 \
    XR("flt_p", flt_p, 0.1, 0.0, 1.0, "1", NULL,                                                                       \
       "Pressure reference and caliper pressure below which a wheel counts as released, as a fraction of the "         \
       "driver's pressure")                                                                                            \
    XR("flt_slip", flt_slip, 0.5, 0.0, 10.0, "1", NULL,                                                                \
       "A released wheel counts as slipping above flt_slip x its slip target")                                         \
    XR("flt_rate", flt_rate, 0.1, -10.0, 10.0, "1/s", NULL,                                                            \
       "... and as not recovering while its slip falls slower than this (a wheel that really slips spins up once "     \
       "released)")                                                                                                    \
    XR("slip_target", slip_target, 0.12, 0.02, 0.5, "1", NULL,                                                         \
       "Target longitudinal slip (just below the tyre's peak-friction slip, about 0.15 for the scaled R25B)")          \
    XR("Ts", Ts, 0.001, 1e-5, 0.1, "s", NULL, "Controller sample period; communication steps must be whole multiples") \
    XR("r_wheel", r_wheel, 0.229, 0.1, 0.5, "m", NULL,                                                                 \
       "Rolling radius the controller assumes for wheel speed to road speed")                                          \
    XR("v_min", v_min, 2.0, 0.0, 20.0, "m/s", "km/h", "Speed below which ABS hands the brakes back to the driver")     \
    XR("v_min_margin", v_min_margin, 0.05, 0.0, 1.0, "1", NULL,                                                        \
       "Hand-back on a conservative speed: ABS hands back once max(v_ref (1 + v_min_margin), fastest wheel) < v_min")  \
    /* --- vehicle speed / slip estimator --- */                                                                       \
    XR("est_fc", est_fc, 1.0, 0.01, 50.0, "Hz", NULL,                                                                  \
       "Complementary filter cut-off: below it wheel speeds are trusted, above it the accelerometer")                  \
    XR("est_up_gain", est_up_gain, 4.0, 1.0, 100.0, "1", NULL,                                                         \
       "While braking: correction gain factor when the wheel reference reads above the estimate")                      \
    XR("est_down_gain", est_down_gain, 0.05, 0.0, 1.0, "1", NULL,                                                      \
       "While braking: correction gain factor when the wheel reference reads below the estimate (wheels slip)")        \
    XR("est_down_gain_abs", est_down_gain_abs, 0.0, 0.0, 1.0, "1", NULL,                                               \
       "As est_down_gain, while any wheel is in ABS (its wheels slip on purpose)")                                     \
    XR("est_a_tol_down", est_a_tol_down, 2.0, 0.0, 100.0, "m/s2", NULL,                                                \
       "Wheel reference may fall at most this much faster than the accelerometer says")                                \
    XR("est_a_tol_up", est_a_tol_up, 20.0, 0.0, 1000.0, "m/s2", NULL,                                                  \
       "Wheel reference may rise at most this much faster than the accelerometer says")                                \
    XR("est_bias_tau", est_bias_tau, 10.0, 0.0, 1e4, "s", NULL,                                                        \
       "Time constant of accelerometer bias learning while not braking (0 = off)")                                     \
    XR("est_a_max", est_a_max, 30.0, 1.0, 1000.0, "m/s2", NULL,                                                        \
       "Plausibility bound of the corrected accelerometer (mu_max g plus margin); while braking it is also held <= 0") \
    XB("est_anchor", est_anchor, 1, 0,                                                                                 \
       "Reference-wheel re-anchoring: while wheels are in ABS, briefly release one rear wheel and take its "           \
       "free-rolling speed")                                                                                           \
    XB("est_anchor_axle", est_anchor_axle, 1, 0,                                                                       \
       "Re-anchoring releases both rear wheels together (no yaw moment; the first rear wheel named is measured); "     \
       "false: one wheel, its partner holds the select-low pressure")                                                  \
    XR("est_anchor_dv", est_anchor_dv, 0.03, 0.001, 0.5, "1", NULL,                                                    \
       "Relative speed error the bias uncertainty may build up before the next re-anchoring")                          \
    XR("est_bias_unc", est_bias_unc, 0.5, 0.1, 10.0, "m/s2", NULL,                                                     \
       "Accelerometer bias uncertainty at the start of a stop without prior bias learning; decays as "                 \
       "exp(-t_learn/est_bias_tau) with cruising time")                                                                \
    XR("est_bias_floor", est_bias_floor, 0.1, 0.001, 0.5, "m/s2", NULL,                                                \
       "Lower bound of the bias uncertainty after re-anchorings (unmodelled drift, pitch)")                            \
    XR("est_anchor_gain", est_anchor_gain, 0.7, 0.0, 1.0, "1", NULL,                                                   \
       "Fraction of the bias implied by an anchor's speed correction that is learned (also the uncertainty "           \
       "reduction)")                                                                                                   \
    XR("est_anchor_period_min", est_anchor_period_min, 0.3, 0.01, 100.0, "s", NULL,                                    \
       "Shortest time between two re-anchorings")                                                                      \
    XR("est_anchor_vmin", est_anchor_vmin, 4.0, 0.0, 100.0, "m/s", NULL, "No re-anchoring below this speed estimate")  \
    XR("est_anchor_trem", est_anchor_trem, 1.0, 0.0, 100.0, "s", NULL,                                                 \
       "After a first re-anchoring in a stop, no further one with less than this left of the stop at the current "     \
       "deceleration (v / |dv/dt|)")                                                                                   \
    XR("est_anchor_p", est_anchor_p, 1.5e5, 0.0, 1e7, "Pa", "bar",                                                     \
       "Caliper pressure below which the released reference wheel counts as unbraked (also see est_anchor_free)")      \
    XR("est_anchor_free", est_anchor_free, 0.08, 0.0, 0.5, "1", NULL,                                                  \
       "The released wheel also counts as unbraked while its residual brake force kb p / r is below this share of a "  \
       "quarter of the car's braking force (mass |dv/dt| / 4); free_slip accounts for it")                             \
    XR("est_anchor_slip", est_anchor_slip, 0.0, -0.05, 0.05, "1", NULL,                                                \
       "Slip offset of an unbraked wheel besides its inertia and residual brake torque terms (drag)")                  \
    XR("est_anchor_cx", est_anchor_cx, 2e4, 1e3, 1e6, "N", NULL,                                                       \
       "Tyre slip stiffness assumed for an unbraked wheel: decelerating its inertia (smc_J) at a takes slip -smc_J a " \
       "/ (r^2 est_anchor_cx)")                                                                                        \
    XR("est_anchor_rise", est_anchor_rise, 0.5, 0.0, 1.0, "1", NULL,                                                   \
       "A released wheel must recover at least this fraction of its gap below the estimate, else it did not come "     \
       "free (no measurement)")                                                                                        \
    XR("est_anchor_eps", est_anchor_eps, 0.03, 0.0, 1.0, "m/s", NULL,                                                  \
       "The released wheel counts as settled once its speed over the estimate stays within this band for "             \
       "est_anchor_settle")                                                                                            \
    XR("est_anchor_settle", est_anchor_settle, 0.015, 0.0, 1.0, "s", NULL,                                             \
       "Settling window of the released reference wheel (its mean speed over it is the measurement)")                  \
    XR("est_anchor_tmax", est_anchor_tmax, 0.3, 0.001, 5.0, "s", NULL,                                                 \
       "Longest release of the reference wheel (no measurement if it has not spun up by then)")                        \
    XR("est_free_time", est_free_time, 0.08, 0.001, 5.0, "s", NULL,                                                    \
       "A wheel in ABS with its caliper empty this long has spun up: it rolls at the car's speed, and an estimate "    \
       "above it is pulled down (a wrong estimate must not keep the brakes released)")                                 \
    XR("est_vy_tau", est_vy_tau, 1.0, 0.0, 100.0, "s", NULL,                                                           \
       "Leak time constant of the lateral speed integrator v_y' = a_y - r v_x (0 = no lateral speed estimate)")        \
    XR("est_p_brake", est_p_brake, 2e5, 0.0, 1e7, "Pa", "bar",                                                         \
       "Driver pressure above which the estimator treats the wheels as braked")                                        \
    XR("est_v_eps", est_v_eps, 0.5, 0.01, 10.0, "m/s", NULL, "Lower bound of the speed in the slip denominator")       \
    XR("est_wacc_tau", est_wacc_tau, 0.005, 0.0, 1.0, "s", NULL,                                                       \
       "Low-pass time constant of the wheel acceleration estimate")                                                    \
    XR("est_srate_tau", est_srate_tau, 0.01, 0.0, 1.0, "s", NULL, "Low-pass time constant of the slip error rate")     \
    /* --- activation --- */                                                                                           \
    XR("act_p_on", act_p_on, 5e5, 2e5, 3e7, "Pa", "bar", "Driver pressure above which a wheel may enter ABS")          \
    XR("act_p_off", act_p_off, 2e5, 0.0, 5e5, "Pa", "bar", "Driver pressure below which ABS releases (driver let go)") \
    XR("act_slip", act_slip, 0.14, 0.01, 1.0, "1", NULL, "Slip above which a braked wheel enters ABS")                 \
    XR("act_decel", act_decel, 25.0, 1.0, 1000.0, "m/s2", NULL,                                                        \
       "Wheel circumferential deceleration above which a braked wheel enters ABS (with act_slip_decel)")               \
    XR("act_slip_decel", act_slip_decel, 0.06, 0.0, 1.0, "1", NULL,                                                    \
       "Minimum slip for the deceleration entry criterion")                                                            \
    XR("act_exit_time", act_exit_time, 0.3, 0.0, 10.0, "s", NULL,                                                      \
       "A wheel leaves ABS after its reference has asked for full driver pressure this long (0 = never)")              \
    XR("act_p_drop", act_p_drop, 0.3, 0.0, 1.0, "1", NULL,                                                             \
       "Fraction of caliper pressure the reference starts below at ABS entry (fuzzy, PID)")                            \
    /* --- inner loop: PD on caliper pressure -> valve command --- */                                                  \
    XR("pd_kp", pd_kp, 5e-7, 0.0, 1e-3, "1/Pa", "1/bar", "Inner loop proportional gain (valve duty per Pa of error)")  \
    XR("pd_td", pd_td, 0.004, 0.0, 1.0, "s", "ms", "Inner loop derivative time: PD signal e + pd_td de/dt")            \
    XR("pd_tau_d", pd_tau_d, 0.002, 0.0, 1.0, "s", NULL, "Inner loop derivative low-pass time constant")               \
    XR("pd_hold_band", pd_hold_band, 2e4, 0.0, 1e7, "Pa", "bar",                                                       \
       "Dead zone of the PD signal e + pd_td de/dt: the valve holds (0) inside, the command grows from 0 at its edge") \
    XR("pd_deadband", pd_deadband, 0.0, 0.0, 0.9, "1", NULL,                                                           \
       "Valve duty below which the valve does not move; commands outside the hold band skip it")                       \
    /* --- speed scheduling of the slip controllers (slip dynamics scale with 1/v) --- */                              \
    XR("sched_v", sched_v, 10.0, 0.0, 100.0, "m/s", "km/h",                                                            \
       "Below this speed slip controller gains scale with v (0 = off)")                                                \
    XR("sched_min", sched_min, 0.2, 0.01, 1.0, "1", NULL, "Lower bound of the speed gain scale")                       \
    /* --- 1: fuzzy PID-type TSK --- */                                                                                \
    XR("fz_ke", fz_ke, 20.0, 0.01, 1000.0, "1", NULL, "Slip error scaling gain: E = fz_ke (slip_target - slip)")       \
    XR("fz_kde", fz_kde, 0.05, 0.0, 10.0, "s", NULL, "Slip error rate scaling gain: dE = fz_kde de/dt")                \
    XR("fz_k_pi", fz_k_pi, 8e7, 0.0, 1e10, "Pa/s", "bar/s",                                                            \
       "Incremental (PI-like) output gain of the fuzzy PID stage")                                                     \
    XR("fz_k_pd", fz_k_pd, 2e6, 0.0, 1e9, "Pa", "bar", "Direct (PD-like) output gain of the fuzzy PID stage")          \
    XR("fz_e_NB", fz_e_c[0], -1.0, -1.0, -0.55, "1", NULL, "Peak of membership function NB of E (left shoulder)")      \
    XR("fz_e_NS", fz_e_c[1], -0.5, -0.95, -0.05, "1", NULL, "Peak of membership function NS of E")                     \
    XR("fz_e_ZE", fz_e_c[2], 0.0, -0.45, 0.45, "1", NULL, "Peak of membership function ZE of E")                       \
    XR("fz_e_PS", fz_e_c[3], 0.5, 0.05, 0.95, "1", NULL, "Peak of membership function PS of E")                        \
    XR("fz_e_PB", fz_e_c[4], 1.0, 0.55, 1.0, "1", NULL, "Peak of membership function PB of E (right shoulder)")        \
    XR("fz_de_NB", fz_de_c[0], -1.0, -1.0, -0.55, "1", NULL, "Peak of membership function NB of dE (left shoulder)")   \
    XR("fz_de_NS", fz_de_c[1], -0.5, -0.95, -0.05, "1", NULL, "Peak of membership function NS of dE")                  \
    XR("fz_de_ZE", fz_de_c[2], 0.0, -0.45, 0.45, "1", NULL, "Peak of membership function ZE of dE")                    \
    XR("fz_de_PS", fz_de_c[3], 0.5, 0.05, 0.95, "1", NULL, "Peak of membership function PS of dE")                     \
    XR("fz_de_PB", fz_de_c[4], 1.0, 0.55, 1.0, "1", NULL, "Peak of membership function PB of dE (right shoulder)")     \
    ABS_TSK_TABLE(XR, r, ABS_TSK_R0, "TSK consequent constant r of rule")                                              \
    ABS_TSK_TABLE(XR, p, ABS_ZERO2, "TSK consequent coefficient p (times E) of rule")                                  \
    ABS_TSK_TABLE(XR, q, ABS_ZERO2, "TSK consequent coefficient q (times dE) of rule")                                 \
    /* --- 2: PID on slip --- */                                                                                       \
    XR("pid_kp", pid_kp, 2.4e7, 0.0, 1e10, "Pa", "bar", "PID proportional gain (Pa per unit slip error)")              \
    XR("pid_ki", pid_ki, 1.6e9, 0.0, 1e12, "Pa/s", "bar/s", "PID integral gain (Pa/s per unit slip error)")            \
    XR("pid_kd", pid_kd, 8e4, 0.0, 1e9, "Pa.s", NULL, "PID derivative gain (Pa per unit slip error rate)")             \
    /* --- 3: threshold build/hold/dump --- */                                                                         \
    XR("thr_slip_offset", thr_slip_offset, 0.0087, -0.1, 0.5, "1", NULL,                                               \
       "Dump when slip exceeds slip_target (1 + thr_slip_rel) + thr_slip_offset")                                      \
    XR("thr_slip_rel", thr_slip_rel, 0.197, 0.0, 5.0, "1", NULL,                                                       \
       "Relative part of the dump threshold (the peak slip ranges from 0.04 on snow to 0.2)")                          \
    XR("thr_dec", thr_dec, 30.3, 0.1, 1000.0, "m/s2", NULL, "Wheel deceleration threshold -a (hold, end of dump)")     \
    XR("thr_far", thr_far, 0.814, 0.0, 1.0, "1", NULL,                                                                 \
       "Below thr_far x the slip target the wheel is far from its peak: build at the fast rate, hold only at twice "   \
       "-a")                                                                                                           \
    XR("thr_dec_margin", thr_dec_margin, 5.0, 0.0, 1000.0, "m/s2", NULL,                                               \
       "-a is at least this much beyond the car's own deceleration (estimator's dv_x/dt)")                             \
    XR("thr_acc", thr_acc, 11.5, 0.0, 13.0, "m/s2", NULL,                                                              \
       "Wheel re-acceleration threshold +a (end of hold, slow build)")                                                 \
    XR("thr_acc_high", thr_acc_high, 13.7, 12.0, 1000.0, "m/s2", NULL, "Wheel acceleration threshold +A (fast build)") \
    XR("thr_rate_fast", thr_rate_fast, 1.21e8, 0.0, 1e11, "Pa/s", "bar/s", "Fast pressure build rate")                 \
    XR("thr_rate_slow", thr_rate_slow, 1.59e7, 0.0, 1e11, "Pa/s", "bar/s", "Slow (stepped) pressure build rate")       \
    XR("thr_rate_dump", thr_rate_dump, 1.55e8, 0.0, 1e11, "Pa/s", "bar/s", "Pressure dump rate")                       \
    XR("thr_dump_floor", thr_dump_floor, 0.918, 0.0, 1.0, "1", NULL,                                                   \
       "A dump stops at this fraction of the pressure that balanced the tyre force at its onset (0: no floor)")        \
    XR("thr_floor_hold", thr_floor_hold, 0.941, 0.0, 1.0, "1", NULL,                                                   \
       "At its floor a dump goes on while the tyre force is below this fraction of the force at its onset "            \
       "(0: stops at the floor)")                                                                                      \
    XR("thr_sweep", thr_sweep, 0.0229, 0.0, 0.5, "1", NULL,                                                            \
       "A front wheel's build whose tyre force fell this far below its highest crossed the peak there: the slip "      \
       "target drops to that slip (0: off)")                                                                           \
    /* --- 4: sliding mode on slip --- */                                                                              \
    XR("smc_k", smc_k, 5.0, 0.0, 1e4, "1/s", NULL, "Sliding mode reaching gain (slip rate at the layer edge)")         \
    XR("smc_phi", smc_phi, 0.03, 1e-4, 1.0, "1", NULL, "Boundary layer half width in slip")                            \
    XR("smc_lambda", smc_lambda, 10.0, 0.0, 1e4, "1/s", NULL,                                                          \
       "Weight of the slip error integral in the sliding surface")                                                     \
    XR("smc_J", smc_J, 0.3, 0.01, 10.0, "kg.m2", NULL, "Wheel spin inertia the sliding mode model assumes")            \
    XR("smc_kb_front", smc_kb_front, 5.3e-5, 1e-7, 1e-2, "N.m/Pa", "N.m/bar",                                          \
       "Front brake torque per caliper pressure the model assumes")                                                    \
    XR("smc_kb_rear", smc_kb_rear, 3.2e-5, 1e-7, 1e-2, "N.m/Pa", "N.m/bar",                                            \
       "Rear brake torque per caliper pressure the model assumes")

#endif
