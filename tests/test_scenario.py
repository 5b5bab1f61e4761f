"""Scenario files: parsing, strict validation against the FMUs, and untouched earlier output."""

import hashlib
import math
import subprocess
import sys
from pathlib import Path

import pytest

from co_sim.scenario import ScenarioError, load_scenario
from co_sim.system import default_system_path, load_system

ROOT = Path(__file__).resolve().parent.parent
SSP = default_system_path()
SHIPPED = sorted(p for p in (ROOT / "scenarios").glob("*.toml") if p.name not in ("matrix.toml", "tune.toml"))


@pytest.fixture(scope="module")
def system():
    return load_system(SSP)


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(f'system = "{SSP}"\n' + text)
    return p


def md_var(system, comp, name):
    return system.components[comp].variables[name]


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_scenarios_are_valid(path, system):
    scn = load_scenario(path, system=system)
    assert scn.t_max > 0 and scn.step == pytest.approx(1e-3)
    assert 0 < scn.v0 <= 100 / 3.6 + 1e-9


def test_values_reach_the_parameter_set(tmp_path, system):
    p = write(tmp_path, """
v0_kmh = 72.0
[abs]
enabled = false
algorithm = "threshold"
[driver]
pressure_bar = 80
t_brake = 0.2
ramp_s = 0.05
steer_deg = 1.5
[road]
tire_model = "burckhardt"
segments = [{start = 0, surface = "wet_asphalt"}, {start = 10, left = "snow", right = 0.3}]
[sensors]
accel_bias = 0.2
ecu_delay_samples = 2
[stop]
v_min = 0.2
t_max = 3.0
[parameters]
"abs.slip_target" = 0.1
[scale]
"plant.m" = 1.2
""")
    scn = load_scenario(p, system=system)
    assert scn.parameters["plant"]["v0"] == pytest.approx(20.0)
    assert scn.parameters["abs"]["abs_enabled"] is False
    assert scn.parameters["abs"]["algorithm"] == 3
    assert scn.parameters["abs"]["slip_target"] == 0.1
    m0 = float(md_var(system, "plant", "m").start)
    assert scn.parameters["plant"]["m"] == pytest.approx(1.2 * m0)
    assert scn.parameters["plant"]["tire_model"] == 2
    assert scn.parameters["plant"]["surface"] == 2  # wet asphalt: the grippiest surface is the reference
    assert scn.driver.pressure == 80e5 and scn.driver.steer == pytest.approx(math.radians(1.5))
    assert scn.driver.p_master(0.2) == 0 and scn.driver.p_master(0.225) == pytest.approx(40e5)
    assert scn.driver.p_master(5.0) == 80e5
    assert scn.sensors.ecu_delay_samples == 2 and scn.sensors.accel_bias == 0.2
    assert (scn.v_stop, scn.t_max) == (0.2, 3.0)
    # the SSP's own bindings stay when the scenario does not touch them
    assert scn.parameters["abs"]["Ts"] == system.components["abs"].bindings["Ts"]


def test_include_file_and_override_order(tmp_path, system):
    (tmp_path / "gains.toml").write_text('[parameters]\n"abs.fz_ke" = 12.5\n"abs.slip_target" = 0.2\n')
    p = write(tmp_path, 'include = ["gains.toml"]\n[parameters]\n"abs.slip_target" = 0.11\n')
    scn = load_scenario(p, system=system)
    assert scn.parameters["abs"]["fz_ke"] == 12.5
    assert scn.parameters["abs"]["slip_target"] == 0.11   # the scenario's own value wins


def err(tmp_path, text, system, name="s.toml"):
    p = write(tmp_path, text, name)
    with pytest.raises(ScenarioError) as e:
        load_scenario(p, system=system)
    return str(e.value), p


def test_errors_carry_file_key_and_reason(tmp_path, system):
    # a road error reaches the scenario's message whole: file, key, then the road's reason
    p = write(tmp_path, '[road]\nsegments = [{start = 0, surface = "snow"}, {start = 5, left = 0.4, right = "mud"}]\n')
    with pytest.raises(ScenarioError) as e:
        load_scenario(p, system=system)
    assert (e.value.file, e.value.key) == (p, "road.segments[1].right")
    assert e.value.reason.startswith("unknown surface 'mud'; allowed: dry_asphalt")
    assert str(e.value) == f"{p}: key 'road.segments[1].right': {e.value.reason}"
    with pytest.raises(ScenarioError) as e:   # a key the schema checks
        load_scenario(write(tmp_path, "v0_kmh = -3\n"), system=system)
    assert e.value.key == "v0_kmh" and e.value.reason.startswith("-3 is out of range; allowed: 0 < value <= 300")


def test_unknown_key_names_file_key_and_allowed(tmp_path, system):
    msg, p = err(tmp_path, "v0_kph = 100\n", system)
    assert str(p) in msg and "'v0_kph'" in msg and "v0_kmh" in msg and "allowed here:" in msg
    msg, _ = err(tmp_path, "[driver]\npresure_bar = 100\n", system)
    assert "'driver.presure_bar'" in msg and "pressure_bar" in msg and "did you mean 'pressure_bar'" in msg
    msg, _ = err(tmp_path, '[road]\nsegments = [{start = 0, surfce = "snow"}]\n', system)
    assert "'road.segments[0].surfce'" in msg and "start, surface, left, right" in msg


def test_unknown_variable_is_checked_against_the_model_description(tmp_path, system):
    msg, p = err(tmp_path, '[parameters]\n"plant.mass" = 300\n', system)
    assert str(p) in msg and "'parameters.\"plant.mass\"'" in msg and "unknown variable 'mass'" in msg
    assert "allowed: the parameters of" in msg and ", m, " in msg and "h_cg" in msg  # all parameters listed
    msg, _ = err(tmp_path, '[parameters]\n"abs.slip_targt" = 0.1\n', system)
    assert "did you mean 'slip_target'" in msg
    msg, _ = err(tmp_path, '[parameters]\n"brake.m" = 300\n', system)
    assert "unknown component 'brake'" in msg and "plant, abs" in msg
    msg, _ = err(tmp_path, '[parameters]\n"plant.v_x" = 3\n', system)
    assert "not a parameter 'v_x'" in msg


def test_out_of_range_against_model_description(tmp_path, system):
    sv = md_var(system, "abs", "slip_target")
    msg, p = err(tmp_path, '[parameters]\n"abs.slip_target" = 0.9\n', system)
    assert str(p) in msg and "abs.slip_target" in msg and "out of range" in msg
    assert f"{float(sv.min):g} <= abs.slip_target <= {float(sv.max):g}" in msg
    sv = md_var(system, "plant", "v0")
    msg, _ = err(tmp_path, "v0_kmh = 250\n", system)
    # stated in the key's unit, km/h, with the FMU's own range in m/s
    assert "'v0_kmh': 250 is out of range" in msg and f"<= v0_kmh <= {float(sv.max) * 3.6:.6g} [km/h]" in msg
    assert f"plant.v0 in modelDescription.xml: {float(sv.min):g}..{float(sv.max):g} [m/s]" in msg
    m = md_var(system, "plant", "m")
    factor = 1.01 * float(m.max) / float(m.start)
    msg, _ = err(tmp_path, f'[scale]\n"plant.m" = {factor}\n', system)
    assert "scale.\"plant.m\"" in msg and "out of range" in msg
    msg, _ = err(tmp_path, "[driver]\npressure_bar = 400\n", system)
    assert "'driver.pressure_bar'" in msg and "out of range" in msg and "<= 250" in msg
    msg, _ = err(tmp_path, "[stop]\nt_max = 0\n", system)
    assert "'stop.t_max'" in msg and "0 < value" in msg


def test_road_scales_must_fit_the_plant_friction_input(tmp_path, system):
    msg, p = err(tmp_path, '[road]\ntire_model = "burckhardt"\nreference = "ice"\n'
                           'segments = [{start = 0, surface = "ice"}, {start = 5, surface = "dry_asphalt"}]\n', system)
    assert str(p) in msg and "key 'road'" in msg and "reference surface 'ice'" in msg and "plant.mu_fl range" in msg


def test_wrong_types(tmp_path, system):
    msg, _ = err(tmp_path, '[abs]\nenabled = "yes"\n', system)
    assert "'abs.enabled'" in msg and "true or false" in msg
    msg, _ = err(tmp_path, '[parameters]\n"abs.algorithm" = 2\n', system)
    assert "set by the scenario key 'abs.algorithm'" in msg
    msg, _ = err(tmp_path, '[abs]\nalgorithm = "bang_bang"\n', system)
    assert "fuzzy (1), pid (2), threshold (3), sliding_mode (4)" in msg
    msg, _ = err(tmp_path, '[parameters]\n"plant.tire_model" = 1\n', system)
    assert "road.tire_model" in msg
    msg, _ = err(tmp_path, '[parameters]\n"plant.max_steps" = 1.5\n', system)
    assert "expected an integer" in msg
    msg, _ = err(tmp_path, '[road]\nsegments = [{start = 0, surface = "gravel"}]\n', system)
    assert "road.segments[0].surface" in msg and "unknown surface 'gravel'" in msg and "dry_asphalt" in msg
    msg, _ = err(tmp_path, '[road]\ntire_model = "pacejka"\n', system)
    assert "mf, burckhardt" in msg


def test_missing_files(tmp_path, system):
    msg, p = err(tmp_path, 'include = ["nope.toml"]\n', system)
    assert str(p) in msg and "'include[0]'" in msg and "file not found" in msg and "nope.toml" in msg
    msg, p = err(tmp_path, '[parameters]\n"plant.tire_file" = "missing.tir"\n', system)
    assert "'parameters.\"plant.tire_file\"'" in msg and "file not found" in msg and str(tmp_path) in msg
    p = tmp_path / "nosys.toml"
    p.write_text('system = "no/such.ssp"\n')
    with pytest.raises(ScenarioError, match=r"nosys.toml: key 'system': file not found: .*no/such.ssp"):
        load_scenario(p)
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "absent.toml")
    (tmp_path / "bad.toml").write_text("v0_kmh = = 3\n")
    with pytest.raises(ScenarioError, match="bad.toml: not valid TOML"):
        load_scenario(tmp_path / "bad.toml", system=system)


def test_include_may_only_hold_parameters(tmp_path, system):
    (tmp_path / "inc.toml").write_text("v0_kmh = 50\n")
    msg, _ = err(tmp_path, 'include = ["inc.toml"]\n', system)
    assert "inc.toml" in msg and "'v0_kmh'" in msg and "description, parameters, scale" in msg


def digest(d: Path):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.iterdir())}


def cli(*args):
    return subprocess.run([sys.executable, "-m", "co_sim", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def test_bad_scenarios_leave_earlier_output_intact(tmp_path):
    good = write(tmp_path, "v0_kmh = 30\n[stop]\nt_max = 0.3\n", "good.toml")
    out = tmp_path / "out"
    r = cli("run", str(good), "--out", str(out))
    assert r.returncode == 0, r.stderr
    before = digest(out)
    assert set(before) == {"result.csv", "kpi.json", "timing.json"}
    bad_cases = {
        "unknown_key.toml": ("v0_kmh = 30\nspeed = 3\n", "'speed'"),
        "unknown_var.toml": ('[parameters]\n"abs.gain" = 3\n', "unknown variable 'gain'"),
        "range.toml": ('[parameters]\n"abs.slip_target" = 5.0\n', "out of range"),
        "missing.toml": ('include = ["gone.toml"]\n', "file not found"),
    }
    for name, (text, expect) in bad_cases.items():
        p = write(tmp_path, text, name)
        r = cli("run", str(p), "--out", str(out))
        assert r.returncode == 2, (name, r.stdout, r.stderr)
        assert expect in r.stderr and str(p) in r.stderr, r.stderr
        assert digest(out) == before, name
    # a file the FMU refuses at initialisation (unreadable tyre file) is a scenario error found before any
    # simulation, naming the key; the output is not touched either
    (tmp_path / "broken.tir").write_text("[MODEL]\nFITTYP = 61\n[LONGITUDINAL_COEFFICIENTS]\nPCX1 = abc\n")
    p = write(tmp_path, '[road]\ntire_model = "mf"\n[parameters]\n"plant.tire_file" = "broken.tir"\n', "tir.toml")
    r = cli("run", str(p), "--out", str(out))
    assert r.returncode == 2 and 'parameters."plant.tire_file"' in r.stderr, (r.stdout, r.stderr)
    assert "VehiclePlant FMU" in r.stderr and "broken.tir" in r.stderr
    assert digest(out) == before


def test_steering_ramp_keys_reach_the_driver(tmp_path, system):
    p = write(tmp_path, "[driver]\nsteer_deg = 2.0\nt_brake = 0.1\nsteer_t0 = 0.1\nsteer_ramp = 0.4\n")
    scn = load_scenario(p, system=system)
    pd = scn.parameters["driver"]
    assert (pd["steer_t0"], pd["steer_ramp"]) == (0.1, 0.4)
    assert pd["steer_hold"] == pytest.approx(math.radians(2.0))
    d = scn.driver
    assert (d.steer_t0, d.steer_ramp) == (0.1, 0.4)
    assert d.steer_at(0.05) == 0.0 and d.steer_at(0.1) == 0.0
    assert d.steer_at(0.2) == pytest.approx(math.radians(2.0) * 0.25)
    assert d.steer_at(0.5) == d.steer_at(3.0) == d.steer
    # the defaults: held from t = 0, whatever the SSP binds
    scn = load_scenario(write(tmp_path, "[driver]\nsteer_deg = 1.0\n"), system=system)
    assert (scn.parameters["driver"]["steer_t0"], scn.parameters["driver"]["steer_ramp"]) == (0.0, 0.0)
    assert scn.driver.steer_at(0.0) == scn.driver.steer == pytest.approx(math.radians(1.0))


def test_steering_ramp_keys_are_validated(tmp_path, system):
    msg, _ = err(tmp_path, "[driver]\nsteer_ramp = 11.0\n", system)
    assert "'driver.steer_ramp'" in msg and "out of range" in msg and "<= 10" in msg
    msg, _ = err(tmp_path, "[driver]\nsteer_t0 = -0.1\n", system)
    assert "'driver.steer_t0'" in msg and "out of range" in msg
    msg, _ = err(tmp_path, '[driver]\nsteer_t0 = "soon"\n', system)
    assert "'driver.steer_t0'" in msg and "expected a number" in msg
    msg, _ = err(tmp_path, "[driver]\nmode = 2\nsteer_ramp = 0.4\n", system)
    assert "'driver.steer_ramp'" in msg and "only for the straight-line brake test" in msg
    msg, _ = err(tmp_path, '[parameters]\n"driver.steer_t0" = 0.2\n', system)
    assert "set by the scenario key 'driver.steer_t0'" in msg

