"""Burckhardt fit of the braking data: mu(s) = (c1 (1 - exp(-c2 s)) - c3 s) (1 + c4 dfz), s = -kappa,
dfz = (Fz - fnomin) / fnomin. c4 is kept only when the loads show it (more than twice its standard
error and more than 1 % change of friction over the load range); otherwise 0. Beyond the largest
measured slip s_max the slip saturates (C2 tanh, 5 % of s_max) as the NN's inputs do: the linear
term -c3 s fitted on s <= 0.3 would reach zero friction long before a locked wheel."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from ..results import atomic_write_text
from . import TireDataError
from .dataset import FitData
from .nn import saturate
from .tomlfile import read_toml_model, toml_number

FORMAT = "fsabs-tire-burckhardt"
VERSION = 1


@dataclass
class Burckhardt:
    c1: float
    c2: float
    c3: float
    c4: float
    fnomin: float
    s_max: float

    def mu(self, s, fz) -> np.ndarray:
        dfz = (np.asarray(fz, dtype=float) - self.fnomin) / self.fnomin
        s = saturate(np.asarray(s, dtype=float), 0.0, self.s_max)
        return (self.c1 * (1 - np.exp(-self.c2 * s)) - self.c3 * s) * (1 + self.c4 * dfz)

    def fx(self, kappa, fz) -> np.ndarray:
        """Pure longitudinal force [N], odd in kappa as in the plant (braking kappa < 0 gives Fx < 0)."""
        k = np.asarray(kappa, dtype=float)
        return np.sign(k) * self.mu(np.abs(k), fz) * np.asarray(fz, dtype=float)

    def peak(self, fz: float) -> tuple[float, float]:
        s = min(np.log(self.c1 * self.c2 / self.c3) / self.c2, self.s_max) if self.c3 > 0 else self.s_max
        return float(self.mu(s, fz)), float(s)


def fit_burckhardt(data: FitData, fnomin: float, max_rel_rms: float = 0.05) -> Burckhardt:
    d = data.long
    m = d.slip < -1e-3
    if m.sum() < 50:
        raise TireDataError(f"{int(m.sum())} braking samples (slip ratio < 0): too few for a Burckhardt fit")
    s, fz, mu = -d.slip[m], d.Fz[m], -d.F[m] / d.Fz[m]
    dfz = (fz - fnomin) / fnomin

    def res(p: np.ndarray) -> np.ndarray:
        return (p[0] * (1 - np.exp(-p[1] * s)) - p[2] * s) * (1 + p[3] * dfz) - mu

    r = least_squares(res, [float(np.max(mu)), 30.0, 0.5, 0.0], bounds=([0.01, 0.5, 0.0, -2.0], [10, 1e3, 10, 2]),
                      x_scale="jac")
    rms = float(np.sqrt(np.mean(r.fun ** 2)))
    if r.status <= 0 or rms > max_rel_rms * float(np.ptp(mu)):
        raise TireDataError(f"Burckhardt fit did not converge: residual RMS {rms:.3g} in mu "
                            f"({100 * rms / np.ptp(mu):.1f} % of the friction range); nothing written")
    c1, c2, c3, c4 = r.x
    # standard error of c4 from the Gauss-Newton covariance
    J = r.jac
    try:
        cov = np.linalg.inv(J.T @ J) * rms ** 2
        se4 = float(np.sqrt(max(cov[3, 3], 0.0)))
    except np.linalg.LinAlgError:
        se4 = np.inf
    span = float(np.ptp(dfz))
    if not (abs(c4) > 2 * se4 and abs(c4) * span > 0.01):
        r = least_squares(lambda p: res(np.append(p, 0.0)), [c1, c2, c3], bounds=([0.01, 0.5, 0.0], [10, 1e3, 10]),
                          x_scale="jac")
        (c1, c2, c3), c4 = r.x, 0.0
    return Burckhardt(float(c1), float(c2), float(c3), float(c4), fnomin, float(np.max(s)))


def write_burckhardt(path: str | Path, b: Burckhardt, header: list[str]) -> None:
    lines = [f"# {h}" for h in header]
    lines += ["# mu(s, Fz) = (c1 (1 - exp(-c2 s)) - c3 s) (1 + c4 (Fz - fnomin) / fnomin), s = braking slip",
              f'format = "{FORMAT}"', f"version = {VERSION}", f"fnomin = {toml_number(b.fnomin)}  # [N]",
              f"c1 = {toml_number(b.c1)}", f"c2 = {toml_number(b.c2)}", f"c3 = {toml_number(b.c3)}",
              f"c4 = {toml_number(b.c4)}",
              f"s_max = {toml_number(b.s_max)}  # largest measured braking slip; beyond it s saturates"]
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_burckhardt(path: str | Path) -> Burckhardt:
    d = read_toml_model(path, FORMAT, VERSION)
    try:
        return Burckhardt(*(float(d[k]) for k in ("c1", "c2", "c3", "c4", "fnomin", "s_max")))
    except KeyError as e:
        raise TireDataError(f"{path}: missing key {e.args[0]}") from e
