"""One-wheel quarter-car test rig closing the loop with `fmus/AbsController.fmu` alone.

This is what another team would write to try the controller FMU with their own
plant: no VehiclePlant, no co_sim master, just fmpy's FMU2Slave and a few lines
of numpy-free scalar physics.

Rig (all assumptions, not a vehicle model):

* Quarter car of mass `m` (default 280/4 kg) carrying a static load m g, no load
  transfer, no aerodynamic or rolling drag: m dv/dt = -mu(s) m g.
* One wheel, inertia `J` (0.3 kg m2), radius `r` = the controller's `r_wheel`
  (0.229 m): J domega/dt = r mu(s) m g - k_b p (the brake torque is a friction
  torque: it can hold a stopped wheel, never turn it backwards).
* Burckhardt tyre mu(s) = c1 (1 - exp(-c2 s)) - c3 s, slip s = (v - omega r) / v,
  coefficients from `co_sim.road.BURCKHARDT` (dry asphalt 1.2801, 23.99, 0.52);
  odd-symmetric for s < 0.
* Brake torque k_b p, k_b = 5.3e-5 N m/Pa (100 bar -> 530 N m, far above the
  ~180 N m the tyre can transmit: the wheel locks without ABS).
* Modulator (assumed orifice-like, one inlet and one outlet valve per caliper):
  u > 0: dp/dt = u K_in sqrt(p_master - p) (toward p_master), u < 0:
  dp/dt = u K_out sqrt(p), u = 0 holds; a PWM duty between is taken as that
  fraction of the flow. With the defaults a full apply 0 -> 100 bar takes
  2 sqrt(100 bar) / K_in = 40 ms and a full dump 100 -> 0 bar 30 ms. The orifice
  law is integrated exactly for the constant command of a substep.
* Driver: p_master ramps 0 -> `p_max` (100 bar) over `t_ramp` (0.1 s) from
  `t_brake` (0.1 s).
* Sensors: the one wheel's speed feeds all four `omega_*` inputs (plus optional
  noise), its caliper pressure all four `p_*` inputs; `a_x` is the car's true
  dv/dt plus an optional bias and white noise. `zero_first` feeds 0 on every
  input at initialization and on the first step instead, as fmpy's
  `simulate_ssp` does; the controller then seeds its speed estimate on the
  first real sample.
* Only the front-left valve command `u_valve_fl` is applied. The rig has no rear
  wheel: when the controller releases a rear wheel (its reference-speed
  re-anchoring, `anchor_wheel` output) or commands anything else on the other
  three channels, the rig ignores it, and the wheel speed the controller then sees
  on the "released" channel is the braked front-left's.
* `rear_wheel` (`--rear-wheel`) makes it a half car instead: mass 2 m, a front
  wheel (`omega_fl/fr`, `p_fl/fr`, command `u_valve_fl`) and a rear one
  (`omega_rl/rr`, `p_rl/rr`, command `u_valve_rl`) with the static load split
  `front_share`, each with its own modulator, so the controller's re-anchoring
  can release the rear wheel and see it spin up.

Integration: the controller steps at 1 ms (`doStep(t, 1e-3)`, inputs are the
samples at t, the commands hold over [t, t + 1 ms)); inside, the rig takes
`n_sub` (10) substeps of 0.1 ms, semi-implicit: the pressure exactly (above),
the wheel by a linearly implicit Euler step in omega (the tyre's slip stiffness
makes the wheel stiff at low speed, tau = J v / (r^2 m g dmu/ds), 28 us at
0.1 m/s), then the car by explicit Euler with the new tyre force.

Run `python examples/quarter_car.py` (from the repository root, after `make`).
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # co_sim.road for the Burckhardt coefficients

from co_sim.road import BURCKHARDT  # noqa: E402
from co_sim.signals import WHEELS  # noqa: E402

CONTROLLER_FMU = ROOT / "fmus" / "AbsController.fmu"
OPTIONAL_ZERO_INPUTS = ("yaw_rate", "a_y", "steer")  # set to 0 only if the model has them
G = 9.81


@dataclass
class RigParams:
    """Quarter-car rig and manoeuvre; SI units."""

    m: float = 280.0 / 4.0           # kg, quarter of the car, static load m g
    J: float = 0.3                   # kg m2, wheel + driveline share
    r: float = 0.229                 # m, rolling radius (= controller r_wheel)
    surface: str = "dry_asphalt"     # key of co_sim.road.BURCKHARDT
    k_b: float = 5.3e-5              # N m / Pa
    K_in: float = 2.0 * math.sqrt(100e5) / 0.040   # Pa^0.5/s: full apply 0 -> 100 bar in 40 ms
    K_out: float = 2.0 * math.sqrt(100e5) / 0.030  # Pa^0.5/s: full dump 100 -> 0 bar in 30 ms
    v0: float = 100.0 / 3.6          # m/s, initial speed (wheel free rolling)
    p_max: float = 100e5             # Pa, driver's master pressure after the ramp
    t_brake: float = 0.1             # s, start of the driver's ramp
    t_ramp: float = 0.1              # s, ramp duration
    t_max: float = 8.0               # s, give up
    v_stop: float = 0.1              # m/s, end of the stop
    dt: float = 1e-3                 # s, controller communication step
    n_sub: int = 10                  # rig substeps per controller step
    ax_bias: float = 0.0             # m/s2, accelerometer bias
    ax_noise: float = 0.0            # m/s2, accelerometer white noise (std per sample)
    omega_noise: float = 0.0         # rad/s, wheel-speed white noise (std per sample)
    seed: int = 0
    abs_enabled: bool = True         # FMU parameter abs_enabled
    zero_first: bool = False         # feed 0 at initialization and on the first step (as fmpy's simulate_ssp)
    rear_wheel: bool = False         # a second, rear wheel (half car: mass 2 m, static load split front_share)
    front_share: float = 0.5         # share of the static load on the front wheel (with rear_wheel)
    use_controller: bool = True      # False: no FMU at all, u = +1 always (rig-only check)
    fmu_params: dict[str, float | int | bool] = field(default_factory=dict)  # further FMU parameters


@dataclass
class RigResult:
    """Samples at the controller steps (index k = time k dt) and the KPIs."""

    time: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    slip: np.ndarray
    p: np.ndarray
    p_master: np.ndarray
    a_x: np.ndarray        # the accelerometer value sent to the controller
    u: np.ndarray          # applied command (u_valve_fl)
    u_all: np.ndarray      # (n, 4) all four valve commands as the controller sent them
    v_ref: np.ndarray      # controller's speed estimate (nan without controller)
    abs_fault: np.ndarray | None  # Boolean output, None if the model has none
    x: np.ndarray          # distance travelled since t = 0
    kpi: dict[str, float | bool]
    rear: dict[str, np.ndarray] | None  # with rear_wheel: omega, slip, p, u of the rear wheel; anchor_wheel
    params: RigParams


def mu_burckhardt(coef: tuple[float, float, float], s: float) -> float:
    """Burckhardt friction at slip s (odd-symmetric for s < 0, s limited to [-1, 1])."""
    c1, c2, c3 = coef
    a = min(abs(s), 1.0)
    mu = c1 * (1.0 - math.exp(-c2 * a)) - c3 * a
    return mu if s >= 0.0 else -mu


def dmu_burckhardt(coef: tuple[float, float, float], s: float) -> float:
    """d mu / d s (the curve's slope at |s|)."""
    c1, c2, c3 = coef
    a = min(abs(s), 1.0)
    return c1 * c2 * math.exp(-c2 * a) - c3


def p_master_at(prm: RigParams, t: float) -> float:
    if t <= prm.t_brake:
        return 0.0
    return prm.p_max * min(1.0, (t - prm.t_brake) / prm.t_ramp)


def slip_of(v: float, omega: float, r: float) -> float:
    return (v - omega * r) / v if v > 1e-6 else 0.0


def _pressure_step(p: float, pm: float, u: float, prm: RigParams, h: float) -> float:
    """Exact solution of the orifice law over h for a constant command u."""
    if u > 0.0:
        q = pm - p                       # flow toward the master pressure
        sq = max(math.sqrt(abs(q)) - 0.5 * u * prm.K_in * h, 0.0)
        return pm - math.copysign(sq * sq, q)
    if u < 0.0:
        sq = max(math.sqrt(max(p, 0.0)) + 0.5 * u * prm.K_out * h, 0.0)
        return sq * sq
    return p


class _Controller:
    """AbsController.fmu through fmpy's FMU2Slave: only inputs the model has are set."""

    def __init__(self, fmu: Path, prm: RigParams) -> None:
        self.md = read_model_description(str(fmu))
        self.unzip_dir = extract(str(fmu))
        self.var = {v.name: v for v in self.md.modelVariables}
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="abs")
        self.in_vr = [self.var[n].valueReference for n in
                      [f"omega_{w}" for w in WHEELS] + ["a_x"] + [f"p_{w}" for w in WHEELS] + ["p_master"]]
        self.out_vr = [self.var[f"u_valve_{w}"].valueReference for w in WHEELS] + [self.var["v_ref"].valueReference]
        self.fault_vr = self.var["abs_fault"].valueReference if "abs_fault" in self.var else None
        self.anchor_vr = self.var["anchor_wheel"].valueReference if "anchor_wheel" in self.var else None
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        params: dict[str, float | int | bool] = {"abs_enabled": prm.abs_enabled, **prm.fmu_params}
        for name in OPTIONAL_ZERO_INPUTS:
            if name in self.var and self.var[name].causality == "input":
                params[name] = 0.0
        for name, value in params.items():
            v = self.var[name]  # KeyError names an unknown variable
            if v.type == "Real":
                self.slave.setReal([v.valueReference], [float(value)])
            elif v.type == "Boolean":
                self.slave.setBoolean([v.valueReference], [bool(value)])
            else:
                self.slave.setInteger([v.valueReference], [int(value)])

    def init(self, inputs: list[float]) -> None:
        # The estimator seeds from the first nonzero wheel speeds: inputs before leaving initialization.
        self.slave.setReal(self.in_vr, inputs)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def step(self, t: float, dt: float, inputs: list[float]) -> tuple[list[float], bool | None]:
        self.slave.setReal(self.in_vr, inputs)
        self.slave.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        out = self.slave.getReal(self.out_vr)
        fault = bool(self.slave.getBoolean([self.fault_vr])[0]) if self.fault_vr is not None else None
        return out, fault

    def anchor_wheel(self) -> int:
        return int(self.slave.getInteger([self.anchor_vr])[0]) if self.anchor_vr is not None else -1

    def close(self) -> None:
        try:
            self.slave.terminate()
            self.slave.freeInstance()
        finally:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)


def _wheel_step(omega: float, v: float, p: float, m_g: float, prm: RigParams, coef: tuple[float, float, float],
                h: float) -> float:
    """The wheel over h: linearly implicit Euler in omega (stable for the stiff slip dynamics at low speed)."""
    s = slip_of(v, omega, prm.r)
    fx = mu_burckhardt(coef, s) * m_g
    tb = prm.k_b * p
    f = (prm.r * fx - tb) / prm.J
    dfdw = -(prm.r * prm.r * m_g * dmu_burckhardt(coef, s)) / (prm.J * max(v, 1e-6))
    omega_new = omega + h * f / (1.0 - h * min(dfdw, 0.0))
    if omega > 0.0 and omega_new < 0.0 or omega <= 0.0 and prm.r * fx <= tb:
        omega_new = 0.0  # the brake holds the wheel; it cannot turn it backwards
    return max(omega_new, 0.0)


def run(prm: RigParams | None = None, fmu: Path | str = CONTROLLER_FMU, **overrides: object) -> RigResult:
    """One straight-line stop of the rig; keyword overrides replace RigParams fields."""
    prm = replace(prm or RigParams(), **overrides)  # type: ignore[arg-type]
    coef = BURCKHARDT[prm.surface]
    rng = np.random.default_rng(prm.seed)
    # wheel 0 the front (fl, and fr), wheel 1 the rear (rl, rr) with rear_wheel; static load shares
    share = [prm.front_share, 1.0 - prm.front_share] if prm.rear_wheel else [1.0]
    m_g = [(2.0 * prm.m if prm.rear_wheel else prm.m) * G * sh for sh in share]
    h = prm.dt / prm.n_sub
    n_max = int(round(prm.t_max / prm.dt)) + 1

    time = np.full(n_max, np.nan)
    rec = {k: np.full(n_max, np.nan) for k in ("v", "omega", "slip", "p", "pm", "ax", "u", "vref", "x")}
    rear = {k: np.full(n_max, np.nan) for k in ("omega", "slip", "p", "u", "anchor")} if prm.rear_wheel else None
    u_all = np.full((n_max, 4), np.nan)
    fault = np.zeros(n_max, dtype=bool)

    v, x = prm.v0, 0.0
    omega, p = [prm.v0 / prm.r] * len(share), [0.0] * len(share)
    ctl = _Controller(Path(fmu), prm) if prm.use_controller else None
    has_fault = ctl is not None and ctl.fault_vr is not None

    def decel() -> float:
        return G * sum(mu_burckhardt(coef, slip_of(v, om, prm.r)) * sh for om, sh in zip(omega, share, strict=True))

    def sensors(t: float) -> list[float]:
        a_meas = -decel() + prm.ax_bias + (rng.normal(0.0, prm.ax_noise) if prm.ax_noise > 0 else 0.0)
        w_meas = [om + (rng.normal(0.0, prm.omega_noise) if prm.omega_noise > 0 else 0.0) for om in omega]
        rec_ax[0] = a_meas
        return [w_meas[0], w_meas[0], w_meas[-1], w_meas[-1], a_meas, p[0], p[0], p[-1], p[-1],
                p_master_at(prm, t)]

    rec_ax = [0.0]
    try:
        if ctl is not None:
            ctl.init([0.0] * 10 if prm.zero_first else sensors(0.0))
        k = 0
        for k in range(n_max):
            t = k * prm.dt
            inputs = sensors(t)
            if ctl is not None:
                out, flt = ctl.step(t, prm.dt, [0.0] * len(inputs) if prm.zero_first and k == 0 else inputs)
                us, vref = out[:4], out[4]
                fault[k] = bool(flt)
            else:
                us, vref = [1.0] * 4, math.nan
            # the front wheel follows u_valve_fl; the rear one u_valve_rl
            u = [max(-1.0, min(1.0, us[0])), max(-1.0, min(1.0, us[2]))][:len(share)]
            time[k] = t
            for name, val in (("v", v), ("omega", omega[0]), ("slip", slip_of(v, omega[0], prm.r)), ("p", p[0]),
                              ("pm", inputs[-1]), ("ax", rec_ax[0]), ("u", u[0]), ("vref", vref), ("x", x)):
                rec[name][k] = val
            if rear is not None:
                for name, val in (("omega", omega[1]), ("slip", slip_of(v, omega[1], prm.r)), ("p", p[1]),
                                  ("u", u[1]), ("anchor", ctl.anchor_wheel() if ctl is not None else -1)):
                    rear[name][k] = val
            u_all[k] = us
            if v < prm.v_stop:
                break
            for j in range(prm.n_sub):
                ts = t + j * h
                for i in range(len(share)):
                    p[i] = _pressure_step(p[i], p_master_at(prm, ts + h), u[i], prm, h)
                    omega[i] = _wheel_step(omega[i], v, p[i], m_g[i], prm, coef, h)
                a = -decel()
                x += h * v + 0.5 * h * h * a
                v = max(v + h * a, 0.0)
    finally:
        if ctl is not None:
            ctl.close()

    n = k + 1
    res = RigResult(time=time[:n], v=rec["v"][:n], omega=rec["omega"][:n], slip=rec["slip"][:n], p=rec["p"][:n],
                    p_master=rec["pm"][:n], a_x=rec["ax"][:n], u=rec["u"][:n], u_all=u_all[:n],
                    v_ref=rec["vref"][:n], abs_fault=fault[:n] if has_fault else None, x=rec["x"][:n],
                    kpi={}, params=prm, rear={k_: a_[:n] for k_, a_ in rear.items()} if rear is not None else None)
    res.kpi = kpis(res)
    return res


def kpis(res: RigResult) -> dict[str, float | bool]:
    """Stopping distance and time from the start of the driver's ramp, max slip, lock time."""
    prm = res.params
    i0 = int(np.searchsorted(res.time, prm.t_brake))
    stopped = bool(res.v[-1] < prm.v_stop)
    dt = prm.dt
    moving = res.v > 2.0
    slip = np.maximum(res.slip, res.rear["slip"]) if res.rear is not None else res.slip  # the worse wheel
    lock = float(np.sum((slip > 0.95) & moving) * dt)
    k: dict[str, float | bool] = {
        "stopped": stopped,
        "stop_distance": float(res.x[-1] - res.x[i0]),
        "stop_time": float(res.time[-1] - res.time[i0]),
        "max_slip": float(np.max(slip[moving])) if moving.any() else 0.0,
        "lock_time": lock,
        "locked": lock > 0.0,
        "v_ref_err_max": float(np.nanmax(np.abs(res.v_ref - res.v))) if np.isfinite(res.v_ref).any() else math.nan,
    }
    if res.rear is not None:  # re-anchoring releases the controller started (anchor_wheel from -1 to a wheel)
        anc = res.rear["anchor"]
        k["anchor_releases"] = int(np.sum((anc[1:] >= 0) & (anc[:-1] < 0)))
    if res.abs_fault is not None:
        hit = np.flatnonzero(res.abs_fault)
        k["abs_fault"] = bool(hit.size)
        k["t_abs_fault"] = float(res.time[hit[0]]) if hit.size else math.nan
    return k


def hand_calc(surface: str = "dry_asphalt", v0: float = 100.0 / 3.6) -> dict[str, float]:
    """Ideal stops: locked wheel v0^2/(2 g mu(1)) and at the friction peak v0^2/(2 g mu_peak)."""
    c1, c2, c3 = BURCKHARDT[surface]
    s_peak = min(1.0, math.log(c1 * c2 / c3) / c2) if c3 > 0 else 1.0
    mu_peak = mu_burckhardt((c1, c2, c3), s_peak)
    mu_slide = mu_burckhardt((c1, c2, c3), 1.0)
    return {"mu_peak": mu_peak, "s_peak": s_peak, "mu_slide": mu_slide,
            "d_locked": v0 * v0 / (2 * G * mu_slide), "d_peak": v0 * v0 / (2 * G * mu_peak)}


def _fmt(name: str, res: RigResult) -> str:
    k = res.kpi
    s = (f"{name:<22} distance {k['stop_distance']:6.2f} m  time {k['stop_time']:5.2f} s  "
         f"{'stopped' if k['stopped'] else 'NOT stopped'}  max slip {k['max_slip']:.2f}  "
         f"wheel locked: {'yes' if k['locked'] else 'no'} ({k['lock_time']:.3f} s)")
    if "abs_fault" in k:
        s += f"  abs_fault: {k['abs_fault']}"
    if "anchor_releases" in k:
        s += f"  re-anchoring releases: {k['anchor_releases']}"
    return s


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", default=str(CONTROLLER_FMU))
    ap.add_argument("--surface", default="dry_asphalt", choices=list(BURCKHARDT))
    ap.add_argument("--v0", type=float, default=100.0, help="initial speed [km/h]")
    ap.add_argument("--ax-bias", type=float, default=0.0, help="accelerometer bias [m/s2]")
    ap.add_argument("--ax-noise", type=float, default=0.0, help="accelerometer noise std [m/s2]")
    ap.add_argument("--no-abs", action="store_true", help="only the run with abs_enabled = false")
    ap.add_argument("--zero-first", action="store_true", help="feed 0 on the first step (as fmpy's simulate_ssp)")
    ap.add_argument("--rear-wheel", action="store_true",
                    help="a second, rear wheel on u_valve_rl (half car): re-anchoring can release it")
    a = ap.parse_args(argv)
    prm = RigParams(surface=a.surface, v0=a.v0 / 3.6, ax_bias=a.ax_bias, ax_noise=a.ax_noise,
                    zero_first=a.zero_first, rear_wheel=a.rear_wheel)
    hc = hand_calc(a.surface, prm.v0)
    print(f"{a.surface}, {a.v0:g} km/h: hand calculation locked {hc['d_locked']:.2f} m (mu_slide "
          f"{hc['mu_slide']:.3f}), at the peak {hc['d_peak']:.2f} m (mu_peak {hc['mu_peak']:.3f} at slip "
          f"{hc['s_peak']:.3f}); measured from the start of the {prm.t_ramp:g} s pressure ramp")
    if not a.no_abs:
        print(_fmt("ABS", run(prm, a.fmu)))
    print(_fmt("no ABS", run(prm, a.fmu, abs_enabled=False)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
