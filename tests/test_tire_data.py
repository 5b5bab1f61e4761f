"""The tyre data toolkit (co_sim/tire) and the fitted tyre models in the plant.

Synthetic run files in the TTC layouts are generated from a known tyre (the shipped Hoosier R25B
MF 6.1 file) with TTC-like sweeps, camber and pressure steps, warm-up, load transitions, noise and
drift; the fits must recover the generating tyre. The generating tyre's peaks are computed by the
plant's C tyre code (ctypes), an implementation independent of the numpy MF the fit uses.
"""

from __future__ import annotations

import ctypes as ct
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_tire import R25B, TIRE_MF, TIRE_SOURCES, MfCoeffs, TireModel, load, mf_model, peak

from co_sim.tire import TireDataError
from co_sim.tire.cli import default_fnomin
from co_sim.tire.dataset import build
from co_sim.tire.fit_burckhardt import Burckhardt, fit_burckhardt, read_burckhardt, write_burckhardt
from co_sim.tire.fit_mf import fit_mf61
from co_sim.tire.mf import fx0, fy0, read_tir, tir_text
from co_sim.tire.nn import read_nn, train_nn, write_nn
from co_sim.tire.runfile import read_run
from co_sim.tire.sweeps import split_sweeps
from co_sim.tire.synth import RATE, synth_run, write_run

ROOT = Path(__file__).resolve().parents[1]
TIR3 = ROOT / "tests" / "data" / "tir"
TIRE_NN = 3


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def lib(tmp_path_factory: pytest.TempPathFactory) -> ct.CDLL:
    so = tmp_path_factory.mktemp("tire_data") / "libtire.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", *map(str, TIRE_SOURCES), "-lm", "-o", str(so)], check=True)
    L = ct.CDLL(str(so))
    d, pd, pt = ct.c_double, ct.POINTER(ct.c_double), ct.POINTER(TireModel)
    L.tire_load_tir.argtypes = [ct.c_char_p, ct.POINTER(MfCoeffs), ct.c_char_p, ct.c_size_t]
    L.tire_set_mf.argtypes = [pt, ct.POINTER(MfCoeffs)]
    L.tire_load_nn.argtypes = [ct.c_char_p, pt, ct.c_char_p, ct.c_size_t]
    L.tire_load_burckhardt_file.argtypes = [ct.c_char_p, pt, ct.c_char_p, ct.c_size_t]
    L.tire_forces.argtypes = [pt, d, d, d, d, pd, pd]
    L.tire_forces.restype = None
    L.tire_peak_long.argtypes = [pt, d, d, pd, pd]
    L.tire_peak_long.restype = None
    L.tire_nn_eval.argtypes = [ct.c_void_p, d, d, d, pd, pd]
    L.tire_nn_eval.restype = None
    L.tire_mf_defaults.argtypes = [ct.POINTER(MfCoeffs)]
    L.tire_mf_scale_friction.argtypes = [ct.POINTER(MfCoeffs), d, d]
    L.tire_mf_scale_friction.restype = None
    L.tire_mf_remove_offsets.argtypes = [ct.POINTER(MfCoeffs)]
    L.tire_mf_remove_offsets.restype = None
    return L


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The two runs in three layouts: brake/drive as .dat (SI), cornering as .csv (USCS), both as .mat."""
    d = tmp_path_factory.mktemp("runs")
    tir = read_tir(R25B)
    long, lat = synth_run(tir, "long", seed=11), synth_run(tir, "lat", seed=12)
    return {"dat": write_run(d / "brake.dat", long, "si"), "csv": write_run(d / "corner.csv", lat, "uscs"),
            "mat_long": write_run(d / "brake.mat", long, "uscs"), "mat_lat": write_run(d / "corner.mat", lat, "si"),
            "dir": d}


@pytest.fixture(scope="module")
def data(runs: dict[str, Path]):
    return build([runs["dat"], runs["csv"]])


@pytest.fixture(scope="module")
def mf_fit(data):
    return fit_mf61(data, default_fnomin(data.loads))


@pytest.fixture(scope="module")
def net(data):
    return train_nn(data, 1080.0, maxiter=800)


def gen_model(lib: ct.CDLL, lmu: float = 1.0) -> TireModel:
    return mf_model(lib, R25B, lmu)


def c_model(lib: ct.CDLL, path: Path) -> TireModel:
    return mf_model(lib, path)


# ----------------------------------------------------------------------------- readers


def test_layouts_and_units_read_alike(runs: dict[str, Path]) -> None:
    """.dat in SI and .mat in USCS of the same run agree after conversion (format precision 6 digits)."""
    a, b = read_run(runs["dat"]), read_run(runs["mat_long"])
    for ch in ("t", "Fz", "kappa", "Fx", "p", "V", "gamma", "RL"):
        x, y = getattr(a, ch), getattr(b, ch)
        assert np.allclose(x, y, rtol=1e-5, atol=1e-6 * np.max(np.abs(x))), ch
    c, m = read_run(runs["csv"]), read_run(runs["mat_lat"])
    assert np.allclose(c.Fy, m.Fy, rtol=1e-5, atol=1e-3) and np.allclose(c.alpha, m.alpha, atol=1e-8)


def test_usc_units_converted_by_hand(runs: dict[str, Path]) -> None:
    """The USCS .mat holds lb, psi, mph, in: 1 lb = 4.4482216152605 N, 1 psi = 6894.757 Pa."""
    from scipy.io import loadmat

    m = loadmat(str(runs["mat_long"]), squeeze_me=True, struct_as_record=False)
    r = read_run(runs["mat_long"])
    assert list(m["channel"].units[list(m["channel"].name).index("FZ")]) == list("lb")
    assert np.allclose(r.Fz, -m["FZ"] * 4.4482216152605)
    assert np.allclose(r.p, m["P"] * 6894.757293168)
    assert np.allclose(r.V, m["V"] * 0.44704)
    assert np.allclose(r.RL, m["RL"] * 0.0254)


def test_sae_to_iso_signs(data) -> None:
    """ISO: loads > 0; braking (kappa < 0) gives Fx < 0; with PKY1 < 0 a positive alpha gives Fy < 0."""
    lo, la = data.long, data.lat
    assert np.all(lo.Fz > 0)
    assert np.median(lo.F[lo.slip < -0.05]) < 0 and np.median(lo.F[lo.slip > 0.05]) > 0
    assert np.median(la.F[la.slip > math.radians(3)]) < 0 and np.median(la.F[la.slip < -math.radians(3)]) > 0


def test_sweeps_split_levels_warmup_and_transitions(runs: dict[str, Path]) -> None:
    r = read_run(runs["dat"])
    sw = split_sweeps(r)
    loads = sorted({round(s.Fz, -1) for s in sw})
    assert len(loads) == 4 and abs(loads[2] - 1080) < 15
    assert sorted({round(math.degrees(s.gamma)) for s in sw}) == [0, 2]
    assert len({round(s.p, -3) for s in sw}) == 2
    # warm-up: 3 sweeps of 4 s plus their 1 s load ramps at the start are dropped
    assert min(s.run.t[0] for s in sw) >= 3 * 5.0
    # no transition sample: every kept load lies within 8 % of its level
    assert all(np.all(np.abs(s.run.Fz - s.Fz) <= max(60.0, 0.08 * s.Fz)) for s in sw)
    kept = sum(len(s.run) for s in sw)
    assert 0.7 * len(r) < kept < len(r) - 3 * 5 * RATE


@pytest.mark.parametrize("what", ["missing", "mixed", "unknown", "sign", "short"])
def test_bad_run_files(tmp_path: Path, runs: dict[str, Path], what: str) -> None:
    lines = runs["dat"].read_text().splitlines()
    names, units = lines[1].split("\t"), lines[2].split("\t")
    if what == "missing":
        j = names.index("FZ")
        rows = ["\t".join(c for i, c in enumerate(ln.split("\t")) if i != j) for ln in lines[1:]]
        text, expect = "\n".join([lines[0], *rows]), "missing channel(s) FZ"
    elif what == "mixed":
        units[names.index("FX")] = "lb"
        text, expect = "\n".join([lines[0], lines[1], "\t".join(units), *lines[3:]]), "mixed units"
    elif what == "unknown":
        units[names.index("P")] = "atm"
        text, expect = "\n".join([lines[0], lines[1], "\t".join(units), *lines[3:]]), "channel P: unknown unit 'atm'"
    elif what == "sign":
        j = names.index("FZ")
        rows = ["\t".join(str(-float(c)) if i == j else c for i, c in enumerate(ln.split("\t"))) for ln in lines[3:]]
        text, expect = "\n".join([*lines[:3], *rows]), "axes='iso'"
    else:
        text, expect = "\n".join(lines[:3] + lines[3000:3040]), "at least 50 needed"
    p = tmp_path / "bad.dat"
    p.write_text(text)
    with pytest.raises(TireDataError, match=None) as e:
        d = build([p])
        d.check(need_lat=False)
    assert expect in str(e.value) and ("bad.dat" in str(e.value) or what == "short")


def test_cli_error_writes_nothing(tmp_path: Path, runs: dict[str, Path]) -> None:
    """A fit that cannot be done: exit 2, one error line naming the problem, no file, no traceback."""
    out = tmp_path / "x.tir"
    r = subprocess.run([sys.executable, "-m", "co_sim", "tire", "fit", str(runs["dat"]), "--model", "mf61",
                        "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "no lateral pure-slip samples" in r.stderr
    assert not out.exists()


def test_fit_that_does_not_converge_says_so(data) -> None:
    with pytest.raises(TireDataError, match="did not converge: residual RMS"):
        fit_mf61(data, 1080.0, max_rel_rms=1e-4)


# ----------------------------------------------------------------------------- MF 6.1 fit


def test_mf61_recovers_peaks_at_each_load(lib: ct.CDLL, mf_fit, data, tmp_path: Path) -> None:
    """Issue target: peak braking friction within 1 % and peak slip within 0.005 at each tested load,
    the fitted file read back by the plant's own reader."""
    p = tmp_path / "fit.tir"
    p.write_text(tir_text(mf_fit.coeffs, ["test"]))
    fit, gen = c_model(lib, p), gen_model(lib)
    rows = []
    for fz in data.loads:
        (mu_f, s_f), (mu_g, s_g) = peak(lib, fit, fz), peak(lib, gen, fz)
        rows.append((fz, mu_g, mu_f, s_g, s_f))
        assert abs(mu_f / mu_g - 1) < 0.01 and abs(s_f - s_g) < 0.005, rows[-1]
    print("\nMF 6.1 recovered/true: " + "; ".join(
        f"{r[0]:.0f} N: mu {r[2]:.4f}/{r[1]:.4f}, slip {r[4]:.4f}/{r[3]:.4f}" for r in rows))


def test_tir_round_trip(lib: ct.CDLL, mf_fit, tmp_path: Path) -> None:
    """Every written coefficient reads back in C as written (10 significant digits)."""
    p = tmp_path / "rt.tir"
    p.write_text(tir_text(mf_fit.coeffs, ["round trip"]))
    rc, mf, err = load(lib, p)
    assert rc == 0, err
    back = read_tir(p)
    for k, v in back.items():
        if hasattr(mf, k) and isinstance(v, float):
            assert getattr(mf, k) == pytest.approx(v, rel=1e-12), k
    for k in ("PDX1", "PKX1", "PKY1"):
        assert back[k] == pytest.approx(mf_fit.coeffs[k], rel=1e-9)


# ----------------------------------------------------------------------------- Burckhardt and NN


def test_burckhardt_peak_within_2_percent(lib: ct.CDLL, data, tmp_path: Path) -> None:
    b = fit_burckhardt(data, 1080.0)
    gen = gen_model(lib)
    for fz in data.loads:
        assert abs(b.peak(fz)[0] / peak(lib, gen, fz)[0] - 1) < 0.02, fz
    # round trip: Python file -> Python reader, and -> the plant's reader (forces at lmu = 1)
    p = tmp_path / "b.toml"
    write_burckhardt(p, b, ["test"])
    assert read_burckhardt(p) == b
    t, err = TireModel(), ct.create_string_buffer(400)
    assert lib.tire_load_burckhardt_file(str(p).encode(), ct.byref(t), err, 400) == 0, err.value
    t.lmu, t.mu_stiffness_exp = 1.0, 0.0
    fx, fy = ct.c_double(), ct.c_double()
    for k in (-0.02, -0.1, -0.25, -0.6):
        lib.tire_forces(ct.byref(t), k, 0.0, 1200.0, 1.0, ct.byref(fx), ct.byref(fy))
        assert fx.value == pytest.approx(float(b.fx(k, 1200.0)), rel=1e-9)


def test_nn_fit_error_and_c_round_trip(lib: ct.CDLL, data, net, tmp_path: Path) -> None:
    """Issue target: force RMS error within 2 % of the force range, against the generating tyre."""
    gen = gen_model(lib)
    fx, fy = ct.c_double(), ct.c_double()
    for fz in data.loads:
        k = np.linspace(-0.3, 0.25, 120)
        a = np.radians(np.linspace(-12, 12, 120))
        tx = np.array([(lib.tire_forces(ct.byref(gen), x, 0.0, fz, 1.0, ct.byref(fx), ct.byref(fy)), fx.value)[1]
                       for x in k])
        ty = np.array([(lib.tire_forces(ct.byref(gen), 0.0, x, fz, 1.0, ct.byref(fx), ct.byref(fy)), fy.value)[1]
                       for x in a])
        assert np.sqrt(np.mean((net.fx(k, fz) - tx) ** 2)) < 0.02 * np.ptp(tx), fz
        assert np.sqrt(np.mean((net.fy(a, fz) - ty) ** 2)) < 0.02 * np.ptp(ty), fz
    p = tmp_path / "nn.toml"
    write_nn(p, net, ["test"])
    import tomllib

    assert tomllib.loads(p.read_text())["layers"] == [3, 10, 10, 2]
    n2 = read_nn(p)
    t, err = TireModel(), ct.create_string_buffer(400)
    assert lib.tire_load_nn(str(p).encode(), ct.byref(t), err, 400) == 0, err.value
    assert t.model == TIRE_NN
    rng = np.random.default_rng(3)
    for _ in range(50):  # inside and beyond the training range (saturation)
        k, ta, fz = rng.uniform(-1, 0.5), rng.uniform(-0.4, 0.4), rng.uniform(100, 3000)
        lib.tire_nn_eval(ct.addressof(t.nn), k, ta, fz, ct.byref(fx), ct.byref(fy))
        want = n2.normalised(k, ta, fz)[0]
        assert fx.value == pytest.approx(want[0], abs=1e-12) and fy.value == pytest.approx(want[1], abs=1e-12)


def test_nn_smooth_across_the_saturation_edge(lib: ct.CDLL, data, tmp_path: Path) -> None:
    """C1 (in fact C2) at x_hi of the slip input: equal one-sided slopes, for CVODE's Newton."""
    net = train_nn(data, 1080.0, maxiter=60)
    p = tmp_path / "nn.toml"
    write_nn(p, net, ["smooth"])
    t, err = TireModel(), ct.create_string_buffer(400)
    assert lib.tire_load_nn(str(p).encode(), ct.byref(t), err, 400) == 0
    fx, fy = ct.c_double(), ct.c_double()

    def f(k: float) -> float:
        lib.tire_nn_eval(ct.addressof(t.nn), k, 0.0, 1000.0, ct.byref(fx), ct.byref(fy))
        return fx.value

    for edge in (t.nn.x_lo[0], t.nn.x_hi[0]):
        h = 1e-6
        left, right = (f(edge) - f(edge - h)) / h, (f(edge + h) - f(edge)) / h
        assert left == pytest.approx(right, rel=1e-3, abs=1e-6)


@pytest.mark.parametrize("case", ["format", "layers", "count", "nul", "missing", "garbage"])
def test_nn_file_errors(lib: ct.CDLL, data, tmp_path: Path, case: str) -> None:
    net = train_nn(data, 1080.0, maxiter=5, max_rel_rms=10.0)
    p = tmp_path / "nn.toml"
    write_nn(p, net, ["x"])
    text = p.read_text()
    if case == "format":
        text, expect = text.replace('"fsabs-tire-nn"', '"other"'), "format 'other', expected 'fsabs-tire-nn'"
    elif case == "layers":
        text, expect = text.replace("layers = [3, 10, 10, 2]", "layers = [4, 10, 10, 2]"), "3 inputs"
    elif case == "count":
        i = text.index("b1 = [") + len("b1 = [")
        text, expect = text[:i] + "0.5, " + text[i:], "key b1: 11 numbers"
    elif case == "nul":
        text, expect = text + "\0", "NUL"
    elif case == "missing":
        text, expect = "\n".join(ln for ln in text.splitlines() if not ln.startswith("x_hi")), "missing key x_hi"
    else:
        text, expect = text + "W9 = [1, 2 3]\n", "key W9: expected ',' or ']'"
    p.write_text(text)
    t, err = TireModel(), ct.create_string_buffer(600)
    assert lib.tire_load_nn(str(p).encode(), ct.byref(t), err, 600) == -1
    assert expect in err.value.decode() and "nn.toml" in err.value.decode()
    assert t.model == 0  # untouched


# ----------------------------------------------------------------------------- other tools' .tir files


def _c_forces(lib: ct.CDLL, t: TireModel, kappa: float, alpha: float, fz: float) -> tuple[float, float]:
    fx, fy = ct.c_double(), ct.c_double()
    lib.tire_forces(ct.byref(t), kappa, alpha, fz, 1.0, ct.byref(fx), ct.byref(fy))
    return fx.value, fy.value


@pytest.mark.parametrize("name,fittyp", [("MFeval_example_MF52.tir", 6.0), ("Chrono_HMMWV_PAC2002.tir", 6.0),
                                         ("MFeval_example_MF62.tir", 62.0)])
def test_third_party_tir_formats(lib: ct.CDLL, tmp_path: Path, name: str, fittyp: float) -> None:
    """MF 5.2, PAC2002 and MF 6.2 files written by other tools: read, and pure-slip forces equal the
    numpy MF (PKY4 = 2 for MF 5.2 / PAC2002); a Windows (CRLF) copy reads identically."""
    path = TIR3 / name
    rc, mf, err = load(lib, path)
    assert rc == 0, err
    assert mf.FITTYP == fittyp
    c = read_tir(path)
    if fittyp < 61:
        c["PKY4"] = 2.0
    c["NOMPRES"] = 0.0  # nominal pressure
    t = TireModel()
    lib.tire_set_mf(ct.byref(t), ct.byref(mf))
    fz0 = mf.FNOMIN * mf.LFZO  # below the plant's load knee (dfz = 1)
    for fz in (0.6 * fz0, fz0, 1.4 * fz0):
        for k in (-0.3, -0.08, 0.05):
            assert _c_forces(lib, t, k, 0.0, fz)[0] == pytest.approx(float(fx0(c, k, fz)), rel=1e-9, abs=1e-6)
        for a in (-0.1, 0.03):
            # the C model mirrors Fy for a RIGHT tyre only via tire_forces_side; tire_forces is the file's side
            assert _c_forces(lib, t, 0.0, a, fz)[1] == pytest.approx(float(fy0(c, a, fz)), rel=1e-9, abs=1e-6)
    crlf = tmp_path / name
    crlf.write_bytes(path.read_bytes().replace(b"\n", b"\r\n"))
    rc2, mf2, err2 = load(lib, crlf)
    assert rc2 == 0, err2
    assert bytes(mf2) == bytes(mf)


def test_tir_format_variants_and_refusals(lib: ct.CDLL, tmp_path: Path) -> None:
    src = (TIR3 / "MFeval_example_MF52.tir").read_text()
    p = tmp_path / "v.tir"
    p.write_text(re.sub(r"FITTYP(\s*)=\s*6 ", r"FITTYP\1= 21 ", src))
    rc, mf, err = load(lib, p)
    assert rc == 0 and mf.FITTYP == 21.0, err
    # the case: PAC2002 named only by PROPERTY_FILE_FORMAT, no PKY4
    rc, mf, err = load(lib, TIR3 / "Chrono_HMMWV_PAC2002.tir")
    assert rc == 0 and mf.PKY4 == 2.0 and mf.LFZO == pytest.approx(0.580904846), err
    pac = (TIR3 / "Chrono_HMMWV_PAC2002.tir").read_text()
    p.write_text(pac.replace("'PAC2002'", "'PAC94'"))
    rc, _, err = load(lib, p)
    assert rc == -1 and "format 'PAC94'" in err and "supported: MF 5.2 / PAC2002" in err and "MF 6.2" in err
    p.write_text(re.sub(r"ANGLE(\s*)=\s*'radians'", r"ANGLE\1= 'deg'", src))
    rc, _, err = load(lib, p)
    assert rc == -1 and "ANGLE" in err and "'deg'" in err
    mm = re.sub(r"LENGTH(\s*)=\s*'meter'", r"LENGTH\1= 'mm'", src)
    p.write_text(re.sub(r"LONGVL(\s*)=\s*15 ", r"LONGVL\1= 15000 ", re.sub(r"UNLOADED_RADIUS(\s*)=\s*0.4 ",
                                                                            r"UNLOADED_RADIUS\1= 400 ", mm)))
    rc, mf, err = load(lib, p)
    assert rc == 0 and mf.UNLOADED_RADIUS == pytest.approx(0.4) and mf.LONGVL == pytest.approx(15.0), err
    p.write_text(mm)  # 0.4 mm and 15 mm/s: implausible once in SI, refused (the reader's plausible ranges)
    rc, _, err = load(lib, p)
    assert rc == -1 and "plausible range" in err and "SI units" in err
    p.write_text(re.sub(r"FITTYP(\s*)=\s*6 ", "$", src))
    rc, _, err = load(lib, p)
    assert rc == -1 and "missing required key FITTYP" in err and "supported" in err
    p.write_text(re.sub(r"^PKY4 ", "XPKY4", (TIR3 / "MFeval_example_MF62.tir").read_text(), flags=re.M))
    rc, _, err = load(lib, p)
    assert rc == -1 and "missing required key PKY4" in err and "MF 6.2" in err


# ----------------------------------------------------------------------------- the plant


def _stop(overrides: dict) -> float:
    from co_sim.master import run
    from co_sim.scenario import load_scenario

    return float(run(load_scenario(ROOT / "scenarios" / "default.toml", overrides=overrides)).kpis[
        "stopping_distance_m"])


def test_plant_default_stop_with_fitted_models(mf_fit, net, tmp_path: Path) -> None:
    """Issue targets: the fitted .tir within 1 % of the generating tyre's default stop, the NN
    (tire_model = 3) within 2 %."""
    tir = tmp_path / "fit.tir"
    tir.write_text(tir_text(mf_fit.coeffs, ["plant"]))
    nn = tmp_path / "nn.toml"
    write_nn(nn, net, ["plant"])
    ref = _stop({})
    d_mf = _stop({"parameters.plant.tire_file": str(tir)})
    d_nn = _stop({"road.tire_model": "nn", "parameters.plant.nn_file": str(nn)})
    print(f"\ndefault stop: generating {ref:.3f} m, MF 6.1 fit {d_mf:.3f} m, NN {d_nn:.3f} m")
    assert abs(d_mf / ref - 1) < 0.01
    assert abs(d_nn / ref - 1) < 0.02


def test_plant_refuses_a_bad_weights_file(tmp_path: Path) -> None:
    from co_sim.master import SimulationError, run
    from co_sim.scenario import load_scenario

    bad = tmp_path / "w.toml"
    bad.write_text('format = "fsabs-tire-nn"\nversion = 2\n')
    with pytest.raises(SimulationError) as e:
        run(load_scenario(ROOT / "scenarios" / "default.toml",
                          overrides={"road.tire_model": "nn", "parameters.plant.nn_file": str(bad)}))
    assert "version 2" in str(e.value) and "w.toml" in str(e.value)


def test_burckhardt_class_peak_closed_form() -> None:
    """Hand check of the Burckhardt peak: s* = ln(c1 c2 / c3) / c2, dry asphalt (Kiencke & Nielsen)."""
    b = Burckhardt(1.2801, 23.99, 0.52, 0.0, 1000.0, 1.0)
    s = math.log(1.2801 * 23.99 / 0.52) / 23.99
    assert b.peak(1000.0) == pytest.approx((1.2801 * (1 - math.exp(-23.99 * s)) - 0.52 * s, s))
    assert TIRE_MF == 1


def test_nn_peak_matches_a_dense_search(lib: ct.CDLL, net, tmp_path: Path) -> None:
    """mu_peak/slip_peak of the NN (tabulated base peak, mapped by the scaling) against a dense grid of
    the scaled forces themselves, on the plant's default scale 0.65, mu^0.44 and a low-friction road."""
    p = tmp_path / "nn.toml"
    write_nn(p, net, ["peak"])
    t, err = TireModel(), ct.create_string_buffer(400)
    assert lib.tire_load_nn(str(p).encode(), ct.byref(t), err, 400) == 0
    t.lmu, t.mu_stiffness_exp = 0.65, 0.44
    fx, fy, mu, s = ct.c_double(), ct.c_double(), ct.c_double(), ct.c_double()
    k = np.linspace(-1.0, 0.0, 20001)
    for mus in (1.0, 0.4):
        for fz in (300.0, 900.0, 1500.0):
            f = np.array([(lib.tire_forces(ct.byref(t), x, 0.0, fz, mus, ct.byref(fx), ct.byref(fy)), fx.value)[1]
                          for x in k]) / -fz
            s.value = 0.0
            lib.tire_peak_long(ct.byref(t), fz, mus, ct.byref(mu), ct.byref(s))
            i = int(np.argmax(f))
            assert mu.value == pytest.approx(f[i], rel=2e-4) and s.value == pytest.approx(-k[i], abs=2e-3)
