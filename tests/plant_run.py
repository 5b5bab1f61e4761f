"""Drive the VehiclePlant FMU through fmpy: a small wrapper used by the plant tests,
and the interim default job of `make` (a 100 km/h locked-wheel stop on dry asphalt).

    .venv/bin/python tests/plant_run.py [--fmu PATH] [--v0-kmh 100] [--p-bar 150]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description

from co_sim.slave import FMU2NamedSlave

REPO = Path(__file__).resolve().parent.parent
R25B_TIR = REPO / "src" / "plant_c" / "resources" / "Hoosier_18x7.5-10_R25B.tir"  # the plant's default tyre


def plant_fmu_path() -> Path:
    """The plant FMU: $VEHICLE_PLANT_FMU or fmus/VehiclePlant.fmu of the repository."""
    return Path(os.environ.get("VEHICLE_PLANT_FMU", REPO / "fmus" / "VehiclePlant.fmu"))


class PlantFmu:
    """The extracted FMU and its model description, shared by many instances."""

    def __init__(self, path: Path | None = None) -> None:
        self.path = Path(path) if path else plant_fmu_path()
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path} not found: run `make fmus` first")
        self.md = read_model_description(str(self.path))
        self.dir = extract(str(self.path))
        self.vars = {v.name: v for v in self.md.modelVariables}

    def start(self, name: str) -> float:
        return float(self.vars[name].start)

    def cleanup(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


class Plant:
    """One plant instance stepped by hand (a co_sim.slave.FMU2NamedSlave), with its log captured."""

    def __init__(self, fmu: PlantFmu, name: str = "plant", logging_on: bool = False) -> None:
        self.fmu = fmu
        self.slave = FMU2NamedSlave(fmu.dir, fmu.md, name)
        self.log = self.slave.log
        self.slave.instantiate(loggingOn=logging_on)
        self.t = 0.0

    def messages(self) -> str:
        return self.slave.log_text()

    def vr(self, names: Iterable[str]) -> list[int]:
        return [self.slave.vr(n) for n in names]

    def set(self, **values: float | int | str) -> None:
        self.slave.set_values(values)

    def get(self, *names: str) -> list[float]:
        return self.slave.get(*names)

    def init(self, tolerance: float | None = None, **params: float | int | str) -> None:
        self.slave.setupExperiment(tolerance=tolerance, startTime=0.0)
        self.slave.enterInitializationMode()
        self.set(**params)
        self.slave.exitInitializationMode()
        self.t = 0.0

    def step(self, h: float) -> None:
        self.slave.doStep(self.t, h)
        self.t += h

    def free(self) -> None:
        self.slave.freeInstance()


def simulate(
    plant: Plant,
    t_end: float,
    h: float,
    outputs: Sequence[str],
    inputs: dict[str, float] | None = None,
    stop_below_speed: float | None = None,
) -> dict[str, np.ndarray]:
    """Steps an initialised plant with constant inputs, recording outputs at every point."""
    if inputs:
        plant.set(**inputs)
    vrs = plant.vr(outputs)
    getr = plant.slave.getReal
    rows = [[plant.t, *getr(vrs)]]
    iv = outputs.index("v_x") if stop_below_speed is not None else -1
    n = int(round((t_end - plant.t) / h))
    for _ in range(n):
        plant.step(h)
        rows.append([plant.t, *getr(vrs)])
        if stop_below_speed is not None and rows[-1][1 + iv] < stop_below_speed:
            break
    a = np.array(rows)
    res = {"time": a[:, 0]}
    for k, name in enumerate(outputs):
        res[name] = a[:, 1 + k]
    return res


def locked_wheel_stop(
    fmu: PlantFmu, v0_kmh: float = 100.0, p_master_bar: float = 150.0, h: float = 1e-3, **params: float | int | str
) -> dict[str, float]:
    """Full brake with the valves open from v0 to standstill: distance and time."""
    p = Plant(fmu, "locked_stop")
    try:
        p.init(v0=v0_kmh / 3.6, **params)
        outs = ["v_x", "s"]
        r = simulate(p, 10.0, h, outs, {"p_master": p_master_bar * 1e5}, stop_below_speed=0.01)
        stats = dict(zip(("n_steps", "n_rhs", "n_jac", "n_reinit", "n_roots"),
                         p.get("n_steps", "n_rhs", "n_jac", "n_reinit", "n_roots"), strict=True))
        return {"distance": float(r["s"][-1]), "time": float(r["time"][-1]), "v_end": float(r["v_x"][-1]), **stats}
    finally:
        p.free()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", type=Path, default=None)
    ap.add_argument("--v0-kmh", type=float, default=100.0)
    ap.add_argument("--p-bar", type=float, default=150.0, help="master cylinder pressure [bar]")
    args = ap.parse_args(argv)
    fmu = PlantFmu(args.fmu)
    try:
        r = locked_wheel_stop(fmu, args.v0_kmh, args.p_bar)
    finally:
        fmu.cleanup()
    print(
        f"VehiclePlant: locked-wheel stop from {args.v0_kmh:g} km/h on dry asphalt "
        f"(p_master {args.p_bar:g} bar, valves open): "
        f"stopping distance {r['distance']:.2f} m, time {r['time']:.3f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
