"""A small neural-network tyre: inputs slip ratio kappa, tan(slip angle), normalised load
dfz = (Fz - fnomin) / fnomin; outputs Fx/Fz and Fy/Fz; tanh hidden layers, linear output.
Trained on the pure-slip samples by L-BFGS (scipy) with analytic gradients; written as a plain,
versioned TOML file the plant evaluates in C (tire_model = 3)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from ..results import atomic_write_text
from . import TireDataError
from .dataset import FitData
from .tomlfile import read_toml_model, toml_number

FORMAT = "fsabs-tire-nn"
VERSION = 1
MAX_WIDTH = 16       # the plant's limit per layer
MAX_HIDDEN = 3
SAT_WIDTH = 0.05     # saturation width beyond the training range, share of the range
MAX_SAMPLES = 2000   # training subset (L-BFGS time grows with it; 3000 pure-slip samples suffice)


@dataclass
class Net:
    layers: list[int]
    W: list[np.ndarray]
    b: list[np.ndarray]
    x_offset: np.ndarray
    x_scale: np.ndarray
    y_offset: np.ndarray
    y_scale: np.ndarray
    fnomin: float
    x_lo: np.ndarray       # inputs beyond the training range saturate (saturate())
    x_hi: np.ndarray

    def normalised(self, kappa, tan_alpha, fz) -> np.ndarray:
        """(N, 2) Fx/Fz, Fy/Fz."""
        x = np.column_stack([np.ravel(kappa), np.ravel(tan_alpha), (np.ravel(fz) - self.fnomin) / self.fnomin])
        h = (saturate(x, self.x_lo, self.x_hi) - self.x_offset) / self.x_scale
        for i, (w, b) in enumerate(zip(self.W, self.b, strict=True)):
            h = h @ w.T + b
            if i < len(self.W) - 1:
                h = np.tanh(h)
        return h * self.y_scale + self.y_offset

    def fx(self, kappa, fz) -> np.ndarray:
        k = np.ravel(kappa)
        f = np.broadcast_to(np.asarray(fz, dtype=float), k.shape)
        return self.normalised(k, np.zeros_like(k), f)[:, 0] * f

    def fy(self, alpha, fz) -> np.ndarray:
        a = np.ravel(alpha)
        f = np.broadcast_to(np.asarray(fz, dtype=float), a.shape)
        return self.normalised(np.zeros_like(a), np.tan(a), f)[:, 1] * f


def saturate(x: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float) -> np.ndarray:
    """Identity on [lo, hi], beyond it a C2 tanh approach to the edge plus SAT_WIDTH of the range:
    a network extrapolates wildly, a tyre beyond its measured slip or load keeps about the last
    measured force ratio."""
    w = SAT_WIDTH * (hi - lo)
    up = hi + w * np.tanh((x - hi) / w)
    dn = lo + w * np.tanh((x - lo) / w)
    return np.where(x > hi, up, np.where(x < lo, dn, x))


def _unpack(theta: np.ndarray, layers: list[int]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    W, b, i = [], [], 0
    for n_in, n_out in zip(layers[:-1], layers[1:], strict=True):
        W.append(theta[i:i + n_in * n_out].reshape(n_out, n_in))
        i += n_in * n_out
        b.append(theta[i:i + n_out])
        i += n_out
    return W, b


def _loss(theta: np.ndarray, layers: list[int], X: np.ndarray, T: np.ndarray, lam: float):
    W, b = _unpack(theta, layers)
    acts = [X]
    h = X
    for i in range(len(W)):
        h = h @ W[i].T + b[i]
        if i < len(W) - 1:
            h = np.tanh(h)
        acts.append(h)
    err = h - T
    n = len(X)
    loss = float(np.sum(err ** 2) / n + lam * sum(float(np.sum(w ** 2)) for w in W))
    grads_W, grads_b = [None] * len(W), [None] * len(W)
    d = 2.0 * err / n
    for i in range(len(W) - 1, -1, -1):
        grads_W[i] = d.T @ acts[i] + 2 * lam * W[i]
        grads_b[i] = d.sum(axis=0)
        if i > 0:
            d = (d @ W[i]) * (1.0 - acts[i] ** 2)
    g = np.concatenate([np.concatenate([gw.ravel(), gb]) for gw, gb in zip(grads_W, grads_b, strict=True)])
    return loss, g


def train_nn(data: FitData, fnomin: float, hidden: tuple[int, ...] = (10, 10), seed: int = 0,
             maxiter: int = 2000, max_rel_rms: float = 0.05) -> Net:
    if not 1 <= len(hidden) <= MAX_HIDDEN or any(not 1 <= h <= MAX_WIDTH for h in hidden):
        raise TireDataError(f"hidden layers {list(hidden)}: 1 to {MAX_HIDDEN} layers of 1 to {MAX_WIDTH} units")
    lo, la = data.long, data.lat
    kap = np.concatenate([lo.slip, la.slip2])
    tal = np.tan(np.concatenate([lo.slip2, la.slip]))
    fz = np.concatenate([lo.Fz, la.Fz])
    fxn = np.concatenate([lo.F, la.F2]) / fz
    fyn = np.concatenate([lo.F2, la.F]) / fz
    if len(fz) < 200:
        raise TireDataError(f"{len(fz)} samples: too few to train a network (at least 200)")
    X = np.column_stack([kap, tal, (fz - fnomin) / fnomin])
    T = np.column_stack([fxn, fyn])
    lo_x, hi_x = X.min(axis=0), X.max(axis=0)
    hi_x = np.where(hi_x - lo_x > 1e-6, hi_x, lo_x + 1e-6)
    xo, xs = X.mean(axis=0), X.std(axis=0)
    xs = np.where(xs > 1e-9, xs, 1.0)
    yo, ys = T.mean(axis=0), T.std(axis=0)
    ys = np.where(ys > 1e-9, ys, 1.0)
    layers = [3, *hidden, 2]
    rng = np.random.default_rng(seed)
    parts = []
    for n_in, n_out in zip(layers[:-1], layers[1:], strict=True):
        parts += [rng.normal(0, 1 / np.sqrt(n_in), n_in * n_out), np.zeros(n_out)]
    theta0 = np.concatenate(parts)
    Xn, Tn = (X - xo) / xs, (T - yo) / ys
    if len(Xn) > MAX_SAMPLES:
        pick = rng.choice(len(Xn), MAX_SAMPLES, replace=False)
        Xn, Tn = Xn[pick], Tn[pick]
    r = minimize(_loss, theta0, args=(layers, Xn, Tn, 1e-7), jac=True, method="L-BFGS-B",
                 options={"maxiter": maxiter, "maxfun": 2 * maxiter})
    W, b = _unpack(r.x, layers)
    net = Net(layers, [w.copy() for w in W], [v.copy() for v in b], xo, xs, yo, ys, fnomin, lo_x, hi_x)
    pred = net.normalised(kap, tal, fz)
    rel = [float(np.sqrt(np.mean((pred[:, j] - T[:, j]) ** 2)) / max(np.ptp(T[:, j]), 1e-9)) for j in range(2)]
    if not np.isfinite(r.fun) or max(rel) > max_rel_rms:
        raise TireDataError(f"network training did not converge: residual RMS {100 * max(rel):.1f} % of the "
                            f"force range (limit {100 * max_rel_rms:.0f} %) after {r.nit} iterations; nothing written")
    return net


def _arr(v: np.ndarray) -> str:
    return "[" + ", ".join(toml_number(x) for x in np.ravel(v)) + "]"


def write_nn(path: str | Path, net: Net, header: list[str]) -> None:
    lines = [f"# {h}" for h in header]
    lines += ["# y = tanh layers of W h + b on h0 = (x - x_offset) / x_scale, x = (kappa, tan_alpha, dfz),",
              "# dfz = (Fz - fnomin) / fnomin; linear last layer; (Fx/Fz, Fy/Fz) = y * y_scale + y_offset.",
              "# W<i>: one row per unit of layer i (layers[i] rows of layers[i-1] numbers).",
              f'format = "{FORMAT}"', f"version = {VERSION}", 'activation = "tanh"',
              'inputs = ["kappa", "tan_alpha", "dfz"]', 'outputs = ["Fx/Fz", "Fy/Fz"]',
              f"fnomin = {toml_number(net.fnomin)}", "layers = [" + ", ".join(str(n) for n in net.layers) + "]",
              f"x_offset = {_arr(net.x_offset)}", f"x_scale = {_arr(net.x_scale)}",
              f"y_offset = {_arr(net.y_offset)}", f"y_scale = {_arr(net.y_scale)}",
              f"# inputs beyond [x_lo, x_hi] approach the edge plus {SAT_WIDTH} of the range (C2 tanh)",
              f"x_lo = {_arr(net.x_lo)}", f"x_hi = {_arr(net.x_hi)}"]
    for i, (w, b) in enumerate(zip(net.W, net.b, strict=True), start=1):
        lines.append(f"W{i} = [")
        lines += [f"  {_arr(row)}," for row in w]
        lines.append("]")
        lines.append(f"b{i} = {_arr(b)}")
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_nn(path: str | Path) -> Net:
    d = read_toml_model(path, FORMAT, VERSION)
    try:
        layers = [int(x) for x in d["layers"]]
        W = [np.array(d[f"W{i}"], dtype=float) for i in range(1, len(layers))]
        b = [np.array(d[f"b{i}"], dtype=float) for i in range(1, len(layers))]
        v = {k: np.array(d[k], dtype=float) for k in ("x_offset", "x_scale", "y_offset", "y_scale", "x_lo", "x_hi")}
        net = Net(layers, W, b, v["x_offset"], v["x_scale"], v["y_offset"], v["y_scale"], float(d["fnomin"]),
                  v["x_lo"], v["x_hi"])
    except KeyError as e:
        raise TireDataError(f"{path}: missing key {e.args[0]}") from e
    for i, w in enumerate(W):
        if w.shape != (layers[i + 1], layers[i]) or b[i].shape != (layers[i + 1],):
            raise TireDataError(f"{path}: W{i + 1}/b{i + 1} do not match layers {layers}")
    return net
