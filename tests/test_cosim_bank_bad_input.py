"""Bad input to the co-simulation and the observer bank (issue 13, "nothing lost, nothing
silent"): every case a fditk error naming the parameter (the flag on the command line),
its value and the valid range; on the command line exit code 2, no traceback, no output
written and every input file byte-for-byte unchanged."""
import hashlib
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fditk
from fditk.bank import BankError, IOLog, ObserverBank
from fditk.errors import EffectError, FditkError, RobotModelError, SimulationError
from fditk.fmu.checks import check_loop_step
from fditk.fmu.cosim import cosimulate, parse_fault
from fditk.fmu.export import export_robot_fmu
from fditk_models import soft_trunk as st


def digest(paths):
    return {str(p): hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in paths}


def files_under(root):
    return sorted(p for p in Path(root).rglob("*") if p.is_file())


def fditk_cli(*args):
    return subprocess.run([sys.executable, "-m", "fditk.cli", *map(str, args)],
                          capture_output=True, text=True)


def refused(p, pattern):
    """Exit 2 with ``fditk <cmd>: error:`` and ``pattern``, no traceback."""
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr and "error:" in p.stderr, p.stderr
    assert re.search(pattern, p.stderr), (pattern, p.stderr)


# ------------------------------------------------------------------ co-simulation
#: The cosim flags of the library's parameters.
FLAGS = {"dt": "--dt", "duration": "--duration", "gain": "--gain", "noise_dq": "--noise-dq",
         "substeps": "--substeps"}


def in_flags(pattern):
    """The library's message pattern as the command line spells it (``dt=5`` -> ``--dt 5``)."""
    return re.sub(r"\b(dt|duration|gain|noise_dq|substeps)=", lambda m: FLAGS[m[1]] + " ",
                  pattern)


# (keywords of cosimulate, error, message); duration 2 s unless given
COSIM_CASES = [
    ({"dt": 0}, SimulationError, r"dt=0 s: the sample step must be finite and positive"),
    ({"dt": float("nan")}, SimulationError, r"dt=nan s: the sample step must be finite"),
    ({"dt": 5, "duration": 10}, SimulationError,
     r"dt=5 s is too long for the sampled pd controller \(bandwidth=20 rad/s\).*"
     r"bandwidth x dt >= 1.*give dt < 0\.05 s"),
    ({"dt": 0.045}, SimulationError,
     r"gain=50 1/s with dt=0\.045 s: K dt = 2\.25 >= 2.*lower dt below 0\.04 s, or lower "
     r"the gain to at most 44\.4 1/s"),
    ({"duration": -1}, SimulationError, r"duration=-1 s: the co-simulation needs a finite, "
     r"positive duration"),
    ({"duration": 0.5, "dt": 1}, SimulationError,
     r"dt=1 s is longer than duration=0\.5 s.*give dt <= duration"),
    ({"gain": float("nan")}, SimulationError, r"gain=nan 1/s: .*finite and positive"),
    ({"noise_dq": -1}, SimulationError, r"noise_dq=-1 rad/s: .*finite and >= 0"),
    ({"substeps": 0}, SimulationError, r"substeps=0: give an integer >= 1"),
    ({"faults": ["collision@link9:0.5-1:1,2,3"]}, EffectError,
     r"contact forces on 'link2' only, not on 'link9'; write collision@link2"),
    ({"faults": ["collision@joint2:0.5-1:1,2,3"]}, EffectError,
     r"not on 'joint2'.*'joint2' is a joint; a collision acts on a link"),
    ({"faults": ["bias@joint2:1-20:1"]}, EffectError,
     r"window 1-20 s ends after the run \(duration=2 s\)"),
    ({"faults": ["bias@joint2:3-4:1"]}, EffectError,
     r"window 3-4 s starts at or after the end of the run \(duration=2 s\): the fault would "
     r"never act"),
    ({"faults": ["bias@joint2:nan-1:1"]}, EffectError, r"window nan-1\.0 is not finite"),
    ({"faults": ["bias@joint2:1.0002-1.0004:1"]}, EffectError,
     r"window 1\.0002-1\.0004 s holds no sample time \(dt=0\.001 s\), so the fault would "
     "never act"),
    ({"faults": ["bias@joint2:0.5-1"]}, EffectError,
     r"a bias needs its value \[N m\], e\.g\. bias@joint2:0\.5-1:1\.5"),
    ({"faults": ["sensor_bias@x:0.5-1"]}, EffectError, r"a sensor_bias needs its value \[N\]"),
    ({"faults": ["actuator_loss@joint2:0.5-1:1.5"]}, EffectError,
     r"lost fraction 1\.5 is outside \(0, 1\]"),
    ({"faults": ["bias@knee:0.5-1:1"]}, EffectError,
     r"unknown joint 'knee'; an actuator fault targets one of the joints \['joint1', 'joint2'\]"),
    ({"faults": ["bias@joint2:0.5-1:1e300"]}, SimulationError,
     r"diverged at t = 0\.50\d* s: the plant state .* is not finite; lower the sample step "
     r"\(now dt=0\.001 s\) or raise the RK4 steps per sample \(now substeps=2\).*"
     r"active then: \['bias@joint2'\]"),
]


def _cli_args(kw):
    args = []
    for k, v in kw.items():
        if k == "faults":
            for f in v:
                args += ["--fault", f]
        else:
            args += [FLAGS[k], str(v)]
    return args


@pytest.mark.parametrize("kw, exc, match", COSIM_CASES)
def test_cosim_refuses_bad_parameters(fmu_2r, kw, exc, match):
    _, path = fmu_2r
    before = digest([path])
    with pytest.raises(exc, match=match):
        cosimulate(path, **({"duration": 2.0} | kw))
    assert issubclass(exc, ValueError) and issubclass(exc, FditkError)
    assert digest([path]) == before


@pytest.mark.parametrize("kw, exc, match", COSIM_CASES)
def test_cli_cosim_refuses_bad_parameters(fmu_2r, tmp_path, kw, exc, match):
    _, path = fmu_2r
    before = digest([path])
    out = tmp_path / "log.csv"
    kw = {"duration": 2.0} | kw
    p = fditk_cli("cosim", path, "--out", out, *_cli_args(kw))
    refused(p, in_flags(match))
    if exc is EffectError:
        assert "--fault" in p.stderr
    assert digest([path]) == before and not out.exists()


def test_cosim_refuses_a_model_the_fmu_does_not_have(fmu_2r):
    _, path = fmu_2r
    with pytest.raises(RobotModelError, match=r"the model 'ur5' has joints \['shoulder_pan_"
                       r"joint'.*its torque inputs are for joints \['joint1', 'joint2'\]\); pass "
                       "the robot the FMU was exported from"):
        cosimulate(path, fditk.load_robot("ur5"), duration=1.0)
    p = fditk_cli("cosim", path, "--robot", "ur5", "--duration", "1")
    refused(p, r"the model 'ur5' has joints")


def test_fault_specs_are_checked_when_parsed():
    assert parse_fault("actuator_loss@joint2:1-2") == {
        "kind": "actuator_loss", "target": "joint2", "start": 1.0, "end": 2.0, "value": 1.0}
    for spec, match in [("bias@joint1:2-1:1", r"window 2\.0-1\.0 is empty"),
                        ("bias@joint1:-1-2:1", "expected KIND@TARGET"),
                        ("bias@joint1:0-2:1,2", "a bias takes one value"),
                        ("bias@joint1:0-2:inf", r"value inf is not finite \[N m\]"),
                        ("collision@link2:0-1:1,nan,0", "force .* is not finite"),
                        ("collision@link2:0-1:1,2", r"a collision needs a force Fx,Fy,Fz"),
                        ("actuator_loss@joint1:0-1:0", r"lost fraction 0 is outside"),
                        ("sensor_bias@w:0-1:1", "a sensor_bias targets a force axis"),
                        ("stiction@joint1:0-1:1", "unknown kind 'stiction'")]:
        with pytest.raises(EffectError, match=match):
            parse_fault(spec)


def test_sampled_loop_limit_is_the_closed_form():
    """The critically damped PD loop q'' = -w² q - 2 w dq with its command held over a
    sample: one-step matrix [[1 - (w h)²/2, h - w h²], [-w² h, 1 - 2 w h]], whose eigenvalue
    reaches -1 exactly at w h = 1."""
    w = 20.0
    check_loop_step(0.99 / w, w**2, 2 * w, "pd", w)
    with pytest.raises(SimulationError, match=r"dt=0\.0505 s is too long.*give dt < "
                       r"0\.0499 s"):
        check_loop_step(1.01 / w, w**2, 2 * w, "pd", w)
    h = 1.0 / w
    A = np.array([[1 - (w * h) ** 2 / 2, h - w * h * h], [-w * w * h, 1 - 2 * w * h]])
    assert np.isclose(min(np.linalg.eigvals(A).real), -1.0)


def test_cosim_refuses_an_rk4_step_the_plant_cannot_take(tmp_path):
    """Viscous friction fv over joint 2's inertia is a fast damped mode, lambda ~ -fv / m:
    RK4 is stable only for |lambda| h <= 2.785 on the real axis."""
    from fditk.model.modelfile import parse_effect_spec

    robot = fditk.load_robot("planar_2r")
    robot = robot.with_effects(parse_effect_spec("viscous_friction@joint2=50", robot))
    path = export_robot_fmu(robot, tmp_path / "friction.fmu")
    before = digest([path])
    with pytest.raises(SimulationError, match=r"dt=0\.02 s with substeps=1: an RK4 step of "
                       r"0\.02 s is outside the stability region.*raise substeps to at least "
                       r"[5-7]"):
        cosimulate(path, duration=0.2, dt=0.02, substeps=1)
    res = cosimulate(path, duration=0.2, dt=0.02, substeps=8)       # within it: runs
    assert np.all(np.isfinite(res.r))
    p = fditk_cli("cosim", path, "--duration", "0.2", "--dt", "0.02", "--substeps", "1")
    refused(p, r"--dt 0\.02 s with --substeps 1: an RK4 step")
    assert digest([path]) == before


# ------------------------------------------------------------------ observer bank
def _trunk(mode, seed, duration=8.0, path=""):
    cols = st.trunk_log(mode, duration=duration, seed=seed)
    return IOLog(cols["t"], np.column_stack([cols["y_" + n] for n in st.OUTPUTS]),
                 np.column_stack([cols["u_" + n] for n in st.INPUTS]), list(st.OUTPUTS),
                 list(st.INPUTS), path)


def _csv(path, lg):
    from fditk.io import write_csv

    cols = {"t": lg.t} | {f"y_{n}": lg.y[:, i] for i, n in enumerate(lg.y_names)} | {
        f"u_{n}": lg.u[:, i] for i, n in enumerate(lg.u_names)}
    path.parent.mkdir(parents=True, exist_ok=True)
    write_csv(path, cols, digits=12)


def _synthetic(seed, n=400, dt=0.02, flat_y=False, flat_u=None):
    """A 2-output, 2-input log: sines (y constant at a level per seed when ``flat_y``;
    input ``flat_u`` held at 0.5)."""
    t = np.arange(n) * dt
    u = np.column_stack([np.sin(0.9 * t + seed), np.cos(1.3 * t + 2 * seed)])
    y = np.column_stack([np.sin(0.7 * t + seed), np.cos(0.4 * t + seed)])
    if flat_y:
        y = np.zeros_like(y) + 0.1 * (seed + 1)
    if flat_u is not None:
        u[:, flat_u] = 0.5
    return IOLog(t, y, u, ["a", "b"], ["p", "q"], f"log{seed}.csv")


def _train(**kw):
    return {m: [_synthetic(2 * k + j, **kw) for j in range(2)]
            for k, m in enumerate(["nominal", "leak"])}


BANK_PARAMS = [
    ("T", float("nan"), r"T=nan must be a finite, positive number \(FI signal window \[s\]\)"),
    ("T", -1.0, r"T=-1\.0 must be a finite, positive"),
    ("observer_gain", 0.0, r"observer_gain=0\.0 must be a finite, positive number"),
    ("observer_gain", float("inf"), r"observer_gain=inf must be a finite, positive"),
    ("gamma", float("nan"), r"gamma=nan must be one or two finite, positive numbers"),
    ("sigma", -1.0, r"sigma=-1\.0 must be one or two finite, positive numbers"),
    ("ridge", float("nan"), r"ridge=nan must be a finite, positive number"),
    ("threshold_margin", 0.5, r"threshold_margin=0\.5 must be finite and >= 1.*alarms on "
     "fault-free data"),
    ("threshold_margin", float("nan"), r"threshold_margin=nan must be finite and >= 1"),
    ("n_centers", 1, r"n_centers=1 must be an integer >= 2"),
    ("n_centers", 2.5, r"n_centers=2\.5 must be an integer >= 2"),
    ("max_neurons", 1, r"max_neurons=1 must be an integer >= 2"),
    ("max_neurons", 10.5, r"max_neurons=10\.5 must be an integer >= 2"),
    ("extrapolation", float("nan"), r"extrapolation=nan must be a share of samples in "
     r"\[0, 1\]"),
    ("extrapolation", -0.1, r"extrapolation=-0\.1 must be a share of samples in \[0, 1\]"),
    ("extrapolation", 1.5, r"extrapolation=1\.5 must be a share"),
    ("settle", -2.0, r"settle=-2\.0 must be None .* or a finite time >= 0 s"),
    ("region_margin", float("nan"), r"region_margin=nan must be finite and >= 0"),
]

#: ``bank learn`` flags of the parameters (the integer ones refused non-integers already
#: by the argument parser).
LEARN_FLAGS = {"T": "--fi-window", "observer_gain": "--observer-gain", "gamma": "--gamma",
               "sigma": "--sigma", "ridge": "--ridge", "threshold_margin":
               "--threshold-margin", "n_centers": "--centers", "max_neurons": "--max-neurons"}


@pytest.mark.parametrize("name, value, match", BANK_PARAMS)
def test_bank_parameters_are_refused_with_their_range(name, value, match):
    train = _train()
    with pytest.raises(BankError, match=match):
        ObserverBank(**{name: value}).fit(train)


@pytest.fixture(scope="module")
def train_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    for m, logs in _train().items():
        for j, lg in enumerate(logs):
            _csv(root / m / f"run_{j}.csv", lg)
    return root


@pytest.mark.parametrize("name, value, match", [
    c for c in BANK_PARAMS if c[0] in LEARN_FLAGS and not (
        c[0] in ("n_centers", "max_neurons") and not float(c[1]).is_integer())])
def test_cli_bank_learn_refuses_bad_parameters(train_dir, tmp_path, name, value, match):
    before = digest(files_under(train_dir))
    out = tmp_path / "bank.npz"
    p = fditk_cli("bank", "learn", train_dir, "--out", out, LEARN_FLAGS[name], value)
    flag = LEARN_FLAGS[name]
    refused(p, match.replace(f"{name}=", f"{flag} ", 1))
    assert not out.exists() and digest(files_under(train_dir)) == before


@pytest.fixture(scope="module")
def small_bank(tmp_path_factory):
    train = {m: [_trunk(m, [2, k, j], path=f"{m}_{j}.csv") for j in range(2)]
             for k, m in enumerate(["nominal", "pump_voltage"])}
    bank = ObserverBank(n_centers=3, input_dynamics="none", learning="batch").fit(train)
    root = tmp_path_factory.mktemp("bank")
    bank.save(root / "bank.npz")
    _csv(root / "run.csv", _trunk("nominal", [9, 9], duration=6.0))
    return bank, train, root


@pytest.mark.parametrize("value", [float("nan"), -0.1, 1.5])
def test_isolate_refuses_an_extrapolation_outside_0_1(small_bank, value):
    bank, _, root = small_bank
    before = digest([root / "bank.npz", root / "run.csv"])
    from fditk.bank import read_io_log

    log = read_io_log(root / "run.csv")
    old = bank.extrapolation
    bank.extrapolation = value
    try:
        with pytest.raises(BankError, match=r"extrapolation=.* must be a share of samples in "
                           r"\[0, 1\]"):
            bank.isolate(log)
    finally:
        bank.extrapolation = old
    assert bank.isolate(log).modes[0] == "nominal"
    js = root / f"iso_{value}.json"
    p = fditk_cli("bank", "isolate", root / "bank.npz", root / "run.csv", "--extrapolation",
                  value, "--json", js)
    refused(p, rf"--extrapolation {re.escape(str(value))} must be a share of samples in "
               r"\[0, 1\]")
    assert not js.exists() and digest([root / "bank.npz", root / "run.csv"]) == before


def test_constant_training_logs_are_refused(tmp_path):
    """Outputs constant in each log (a level per log): the observer tracks them exactly and
    the leave-one-out threshold would be rounding error (3.8e-15 before)."""
    with pytest.raises(BankError, match=r"mode 'nominal': no output varies in any of its 2 "
                       r"training logs \(largest ranges y_a 0, y_b 0 <= their resolution"):
        ObserverBank().fit(_train(flat_y=True))
    root = tmp_path / "train"
    for m, logs in _train(flat_y=True).items():
        for j, lg in enumerate(logs):
            _csv(root / m / f"run_{j}.csv", lg)
    before = digest(files_under(root))
    p = fditk_cli("bank", "learn", root, "--out", tmp_path / "bank.npz")
    refused(p, r"mode 'nominal': no output varies.*record training runs in which the "
               "outputs move")
    assert not (tmp_path / "bank.npz").exists() and digest(files_under(root)) == before


def test_outputs_moving_below_their_resolution_are_refused():
    """A wiggle of 1e-12 on outputs of size 0.1 is below the recorded precision (1e-9 of
    the magnitude): still no output varies."""
    train = _train()
    for lg in train["leak"]:
        lg.y[:] = 0.1 + 0.3 * lg.t[0]
        lg.y[5, 0] += 1e-12
    with pytest.raises(BankError, match="mode 'leak': no output varies"):
        ObserverBank().fit(train)


def test_an_input_that_never_moves_is_named(tmp_path):
    with pytest.raises(BankError, match=r"input column 'u_q' does not move in any training "
                       r"log \(always 0\.5\); the bank cannot learn how it acts"):
        ObserverBank().fit(_train(flat_u=1))
    root = tmp_path / "train"
    for m, logs in _train(flat_u=1).items():
        for j, lg in enumerate(logs):
            _csv(root / m / f"run_{j}.csv", lg)
    before = digest(files_under(root))
    p = fditk_cli("bank", "learn", root, "--out", tmp_path / "bank.npz")
    refused(p, r"input column 'u_q' does not move")
    assert not (tmp_path / "bank.npz").exists() and digest(files_under(root)) == before


def test_threshold_floor_is_the_outputs_resolution(small_bank):
    """Quantised outputs (step q): the resolution is q; every threshold is at least
    margin x sum_i res_i / y_scale_i (an error of one step on every output)."""
    from fditk.bank.learning import output_resolution
    from fditk.bank.thresholds import leave_one_out_thresholds, resolution_floor

    bank, train, _ = small_bank
    q = 0.001
    quant = [IOLog(lg.t, np.round(lg.y / q) * q, lg.u, lg.y_names, lg.u_names)
             for lg in train["nominal"]]
    np.testing.assert_allclose(output_resolution(quant), q, rtol=1e-9)
    # unquantised logs: the finest step between samples, far below the learned signals
    # (the floor leaves their thresholds alone)
    assert np.all(bank.y_resolution_ < 1e-4 * bank.y_scale_)
    assert bank.threshold_margin_ * resolution_floor(bank) < 1e-3 * bank.thresholds_.min()
    # a coarse resolution raises every threshold to the floor
    res = bank.y_resolution_
    try:
        bank.y_resolution_ = 5.0 * bank.y_scale_
        thr = leave_one_out_thresholds(bank, train).thresholds
        floor = bank.threshold_margin_ * resolution_floor(bank)     # the margin as tuned
        assert floor == pytest.approx(bank.threshold_margin_ * 5.0 * 4) and \
            np.all(bank.thresholds_ < floor)
        np.testing.assert_allclose(thr, floor)
    finally:
        bank.y_resolution_ = res
    thr = leave_one_out_thresholds(bank, train).thresholds
    np.testing.assert_allclose(thr, bank.thresholds_)


def test_input_dynamics_must_be_finite_and_not_negative(tmp_path, train_dir):
    with pytest.raises(BankError, match=r"input_dynamics\['delay'\]=\[nan\]: must be finite "
                       "and >= 0 s"):
        ObserverBank(input_dynamics={"delay": float("nan"), "lag": 0.1}).fit(_train())
    before = digest(files_under(train_dir))
    p = fditk_cli("bank", "learn", train_dir, "--out", tmp_path / "b.npz", "--input-dynamics",
                  "0.2,-1")
    refused(p, r"input_dynamics\['lag'\]=\[-1\.0\]: must be finite and >= 0 s")
    assert not (tmp_path / "b.npz").exists() and digest(files_under(train_dir)) == before


def test_a_millisecond_clock_is_named(small_bank, tmp_path):
    """The trunk is sampled at 100 Hz: in milliseconds the median step reads 10 s, longer
    than the FI window T = 0.5 s can span."""
    bank, train, root = small_bank
    ms = [IOLog(1000 * lg.t, lg.y, lg.u, lg.y_names, lg.u_names, f"ms{j}.csv")
          for j, lg in enumerate(train["nominal"])]
    # T is the bank's FI window: 0.5 s by default, the one the training logs chose for a
    # fitted bank (T="auto")
    match = r"ms0.csv: sample interval 10 s; the FI window T=0\.[0-9]+ s must span at least " \
            r"2 samples .*if t is in milliseconds, divide it by 1000"
    with pytest.raises(BankError, match=match):
        ObserverBank().fit({"nominal": ms, "pump_voltage": train["pump_voltage"]})
    with pytest.raises(BankError, match=match):
        bank.isolate(ms[0])
    _csv(tmp_path / "ms0.csv", ms[0])
    before = digest([root / "bank.npz", tmp_path / "ms0.csv"])
    p = fditk_cli("bank", "isolate", root / "bank.npz", tmp_path / "ms0.csv")
    refused(p, r"sample interval 10 s.*divide it by 1000")
    assert digest([root / "bank.npz", tmp_path / "ms0.csv"]) == before


def test_online_bank_refuses_a_bad_sample_and_keeps_its_state(small_bank):
    """A NaN sample is refused before anything changes: the signals after it are those of
    the whole-log isolation of the log without that sample (not NaN forever)."""
    bank, _, _ = small_bank
    log = _trunk("nominal", [9, 8], duration=4.0)
    k = 150
    online = bank.online(backend="vm")
    sig = []
    for i in range(len(log.t)):
        y = log.y[i].copy()
        if i == k:
            y[1] = np.nan
            with pytest.raises(BankError, match=r"sample at t=1\.5 s has a NaN or infinite "
                               r"value in \['y_z'\]; refused, the observers keep their state"):
                online.step(log.t[i], y, log.u[i])
            continue
        sig.append(online.step(log.t[i], y, log.u[i])[0])
    keep = np.arange(len(log.t)) != k
    ref = bank.isolate(IOLog(log.t[keep], log.y[keep], log.u[keep], log.y_names,
                             log.u_names)).signals
    assert np.isfinite(sig[-1]).all()
    np.testing.assert_allclose(np.array(sig), ref, rtol=1e-9, atol=1e-12, equal_nan=True)
    for t, y, u, match in [(5.0, log.y[0][:2], log.u[0], r"y has 2 values at t=5 s; the "
                            r"bank takes 4"),
                           (float("inf"), log.y[0], log.u[0], "t=inf is not finite"),
                           (5.0, log.y[0], ["a", 1, 2], "is not numbers")]:
        with pytest.raises(BankError, match=match):
            online.step(t, y, u)
    assert online.step(log.t[-1] + 0.01, log.y[-1], log.u[-1])[0].shape == (2,)


def test_a_bank_file_with_refused_values_does_not_load(small_bank, tmp_path):
    import copy

    bank, _, root = small_bank
    bad = copy.copy(bank)
    bad.threshold_margin = 0.5
    bad.save(tmp_path / "margin.npz")
    with pytest.raises(BankError, match=r"margin.npz: .*threshold_margin=0\.5 must be finite "
                       r"and >= 1.*learn the bank again"):
        ObserverBank.load(tmp_path / "margin.npz")
    bad = copy.copy(bank)
    bad.thresholds_ = np.array([np.nan, 1.0])
    bad.save(tmp_path / "nan.npz")
    with pytest.raises(BankError, match=r"nan.npz: thresholds \[nan, 1\.0\] are not one "
                       "finite, positive value per mode"):
        ObserverBank.load(tmp_path / "nan.npz")
    before = digest([tmp_path / "nan.npz", root / "run.csv"])
    p = fditk_cli("bank", "isolate", tmp_path / "nan.npz", root / "run.csv")
    refused(p, r"thresholds \[nan, 1\.0\] are not one finite")
    assert digest([tmp_path / "nan.npz", root / "run.csv"]) == before


def test_cli_cosim_takes_one_model(fmu_2r, tmp_path):
    _, path = fmu_2r
    model = tmp_path / "m.toml"
    from fditk.model.modelfile import model_toml

    model.write_text(model_toml(fditk.load_robot("planar_2r")))
    before = digest([path, model])
    p = fditk_cli("cosim", path, "--robot", "planar_2r", "--model", model, "--duration", "1")
    refused(p, "give at most one of --robot NAME|URDF and --model model.toml")
    assert digest([path, model]) == before


def test_one_fault_given_alone_is_one_fault(fmu_2r):
    from fditk.fmu.faults import check_faults

    got = check_faults("bias@joint1:0.1-0.2:1", 1.0, ["joint1", "joint2"],
                       has_force_input=True, contact_link="link2", links=["link1", "link2"])
    assert got == [{"kind": "bias", "target": "joint1", "start": 0.1, "end": 0.2, "value": 1.0}]


def _bank_parts(path):
    import json

    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    return json.loads(bytes(arrays.pop("meta")).decode()), arrays


def _rewrite(path, meta, arrays):
    import io
    import json

    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8), **arrays)
    path.write_bytes(buf.getvalue())
    return path


def _nan_at(a, where):
    a = np.array(a, float)
    a[where] = np.nan
    return a


#: Damages of a bank file: ``(name, damage(meta, arrays) or bytes -> bytes, message)``.
BANK_DAMAGES = [
    ("truncated", lambda raw: raw[:len(raw) // 2], r"not an fditk observer bank, or a damaged"),
    ("garbage", lambda raw: b"PK\x03\x04" + bytes(200), r"not an fditk observer bank, or a "
     r"damaged"),
    ("nan_weights", lambda m, a: a.update(W_0=_nan_at(a["W_0"], (3, 1))),
     r"array 'W_0' holds a non-finite value"),
    ("inf_weights", lambda m, a: a.update(W_1=a["W_1"] * np.inf),
     r"array 'W_1' holds a non-finite value"),
    ("nan_centres", lambda m, a: m["lattice"]["lo"].__setitem__(0, float("nan")),
     r"lattice 'lo' = \[nan.*not finite numbers \(the RBF centres\)"),
    ("weights_shape", lambda m, a: a.update(W_1=a["W_1"][:10]),
     r"array 'W_1' \(the weights of mode 'pump_voltage'\) has shape \(10, 4\)"),
    ("weights_missing", lambda m, a: a.pop("W_1"), r"array 'W_1' .* is missing"),
    ("modes_type", lambda m, a: m.update(modes=5), r"metadata 'modes' = 5 is not a list"),
    ("scale_shape", lambda m, a: a.update(y_scale=a["y_scale"][:2]),
     r"array 'y_scale' has shape \(2,\), not \(4,\)"),
    ("string_array", lambda m, a: a.update(thresholds=np.array(["a", "b"])),
     r"array 'thresholds' has dtype <U1, not numbers"),
    ("drift_missing", lambda m, a: m.pop("drift"), r"not a consistent fditk observer bank "
     r"\(KeyError: 'drift'\)"),
]


@pytest.mark.parametrize("name, damage, match", BANK_DAMAGES, ids=[d[0] for d in BANK_DAMAGES])
def test_a_damaged_or_inconsistent_bank_file_is_refused(small_bank, tmp_path, name, damage,
                                                         match):
    """Truncated, NaN weights or centres, shapes that disagree: the bank is refused at the
    door naming the file and field (before: a NaN bank loaded and reported 'no mode is
    isolated' with exit 0)."""
    import inspect

    _, _, root = small_bank
    f = tmp_path / "bank.npz"
    if len(inspect.signature(damage).parameters) == 1:
        f.write_bytes(damage((root / "bank.npz").read_bytes()))
    else:
        meta, arrays = _bank_parts(root / "bank.npz")
        damage(meta, arrays)
        _rewrite(f, meta, arrays)
    with pytest.raises(BankError, match=r"bank\.npz: " + match):
        ObserverBank.load(f)
    before = digest([f, root / "run.csv"])
    p = fditk_cli("bank", "isolate", f, root / "run.csv", "--json", tmp_path / "r.json",
                  "--report", tmp_path / "rep")
    refused(p, match)
    assert sorted(tmp_path.iterdir()) == [f]
    assert digest([f, root / "run.csv"]) == before


def test_a_bank_zip_bomb_is_refused_unread(small_bank, tmp_path, monkeypatch):
    import fditk.bank.persistence as bp

    _, _, root = small_bank
    monkeypatch.setattr(bp, "MAX_BANK_BYTES", 1000)
    with pytest.raises(BankError, match=r"unpacks to \d+ bytes, more than a bank holds"):
        ObserverBank.load(root / "bank.npz")
