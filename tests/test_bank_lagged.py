"""The observer bank on a pneumatic plant with dead time and lags; sensor-fault hypotheses."""
import json
import subprocess
import sys

import numpy as np
import pytest

from fditk.bank import BankError, ObserverBank, fi_statistics
from fditk.bank.inputdyn import InputDynamics, OnlineInputFilter, estimate_input_dynamics
from fditk_models import soft_trunk as st
from fditk_models.table_one import trunk_iolog

LAGGED = st.lagged_params()


def test_input_filter_closed_form_and_online():
    """A step through dead time d and lag tau: 1 - exp(-(t - d - t_step)/tau) after
    t_step + d, on a non-uniform grid; the online filter gives the same numbers."""
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.005, 0.015, 1200))
    u = (t >= 2.0).astype(float)[:, None]
    dyn = InputDynamics(np.array([0.5]), np.array([0.4]))
    out = dyn.apply(t, u)[:, 0]
    # the filter sees the delayed step from the first sample with t - d >= t_s
    ts = t[np.argmax(t - 0.5 >= 2.0)]
    after = t > ts + 0.1
    # ZOH-exact recursion: the response at t_k uses the input held over [t_{k-1}, t_k]
    np.testing.assert_allclose(out[after], 1 - np.exp(-(t[after] - ts) / 0.4), atol=2e-2)
    assert np.all(out[t < ts] == 0.0)
    online = OnlineInputFilter(dyn)
    on = np.array([online.step(t[k], u[k])[0] for k in range(len(t))])
    np.testing.assert_allclose(on, out, rtol=1e-12, atol=1e-14)
    # on the plant's own grid the filter is its chamber pressure / k_p (dead time a whole
    # number of samples, lag exact for held commands; RK4 is the only difference)
    tt, uu = st.excitation(20.0, 100.0, rng=5, **st.RICH_EXCITATION)
    sim = st.simulate_trunk(tt, uu, params=LAGGED, noise=False)
    filt = InputDynamics(np.full(3, LAGGED.dead_time), np.full(3, LAGGED.tau_p)).apply(tt, uu)
    np.testing.assert_allclose(filt * LAGGED.k_p, sim["state"][:, 4:], atol=1e-7)
    # different dynamics per input, online = offline
    dyn3 = InputDynamics(np.array([0.5, 0.3, 0.13]), np.array([0.4, 0.0, 0.2]))
    online = OnlineInputFilter(dyn3)
    on3 = np.array([online.step(tt[k], uu[k]) for k in range(len(tt))])
    np.testing.assert_allclose(on3, dyn3.apply(tt, uu), rtol=1e-12, atol=1e-14)


def _norm(logs):
    Y = np.vstack([lg.y for v in logs.values() for lg in v])
    U = np.vstack([lg.u for v in logs.values() for lg in v])
    lo, hi, ul, uh = Y.min(0), Y.max(0), U.min(0), U.max(0)
    return (lambda y: (y - (lo + hi) / 2) / ((hi - lo) / 2),
            lambda u: (u - (ul + uh) / 2) / ((uh - ul) / 2))


@pytest.mark.slow
def test_input_dynamics_estimated_on_the_lagged_plant_and_not_on_the_plain_one():
    lag = {"nominal": [trunk_iolog(st.trunk_log(params=LAGGED, seed=[4, j]))
                       for j in range(4)]}
    dyn = estimate_input_dynamics(lag, *_norm(lag), max_delay=1.0, max_lag=0.6)
    np.testing.assert_allclose(dyn.delay, LAGGED.dead_time, atol=0.03)
    np.testing.assert_allclose(dyn.lag, LAGGED.tau_p, atol=0.06)
    plain = {"nominal": [trunk_iolog(st.trunk_log(seed=[4, j])) for j in range(4)]}
    dyn = estimate_input_dynamics(plain, *_norm(plain), max_delay=1.0, max_lag=0.6)
    assert dyn.is_identity, dyn


@pytest.fixture(scope="module")
def lagged_logs():
    return {m: [trunk_iolog(st.trunk_log(m, seed=[6, k, j], params=LAGGED)) for j in range(6)]
            for k, m in enumerate(st.MODES)}


@pytest.fixture(scope="module")
def lagged_bank(lagged_logs):
    return ObserverBank(model_class="rbf", T=0.5).fit(lagged_logs)


def _cases(mode, n, seed=700):
    out = []
    for s in range(n):
        cols, tc = st.fault_case(mode, seed + s, params=LAGGED)
        out.append((trunk_iolog(cols), tc))
    return out


@pytest.mark.slow
def test_lagged_table_one_reduced(lagged_bank):
    """Input dynamics estimated, batch weights where the adaptive ones drift: every fault
    isolated, none before it happens, faster than the paper's mean FI times."""
    bank = lagged_bank
    np.testing.assert_allclose(bank.input_dynamics_.delay, 0.5, atol=0.03)
    np.testing.assert_allclose(bank.input_dynamics_.lag, 0.4, atol=0.06)
    assert any("did not settle" in n for n in bank.notes_)
    paper = {"tube1_blocked": 3.44, "tube2_blocked": 3.34, "pump_voltage": 4.78,
             "sensor_displaced": 1.28}
    for mode, mean in paper.items():
        cases = _cases(mode, 3)
        stats = fi_statistics([bank.isolate(lg) for lg, _ in cases], mode,
                              [tc for _, tc in cases])
        assert stats["early"] == 0 and stats["isolated"] == 3, (mode, stats)
        assert stats["mean"] < mean


@pytest.mark.slow
def test_without_input_dynamics_the_lagged_plant_fails(lagged_logs):
    """The paper's model class with the raw commands cannot represent the lagged plant."""
    bank = ObserverBank(input_dynamics="none", learning="batch", model_class="rbf",
                        T=0.5).fit(lagged_logs)
    cases = _cases("tube2_blocked", 3)
    stats = fi_statistics([bank.isolate(lg) for lg, _ in cases], "tube2_blocked",
                          [tc for _, tc in cases])
    assert stats["isolated"] <= 1


@pytest.mark.slow
def test_online_bank_applies_the_input_dynamics(lagged_bank):
    lg, tc = _cases("pump_voltage", 1, seed=900)[0]
    res = lagged_bank.isolate(lg)
    online = lagged_bank.online()
    sig = np.array([online.step(lg.t[k], lg.y[k], lg.u[k])[0] for k in range(len(lg.t))])
    np.testing.assert_allclose(sig, res.signals, rtol=1e-9, atol=1e-12, equal_nan=True)


@pytest.fixture(scope="module")
def sensor_bank(lagged_logs, lagged_bank):
    logs = {m: v for m, v in lagged_logs.items() if m != "sensor_displaced"}
    return ObserverBank(sensor_faults="offset", sensor_groups=[["x", "z"], ["x"], ["z"]],
                        input_dynamics=lagged_bank.input_dynamics_, T=0.5).fit(logs)


@pytest.mark.slow
def test_displaced_marker_isolated_as_a_sensor_offset(sensor_bank):
    """No marker-fault logs in training: the displaced marker is isolated as an offset of
    the marker's two channels, not as an actuator fault."""
    bank = sensor_bank
    assert "offset(y_x,y_z)" in bank.to_dict()["modes"]
    cases = _cases("sensor_displaced", 3)
    stats = fi_statistics([bank.isolate(lg) for lg, _ in cases], "offset(y_x,y_z)",
                          [tc for _, tc in cases])
    assert stats["early"] == 0 and stats["isolated"] == 3, stats


@pytest.mark.slow
def test_single_channel_offset_and_dynamics_faults(sensor_bank):
    """A 5 mm offset on y_z alone is offset(y_z) (the smallest group that explains it);
    a blocked tube is still the blocked tube."""
    cols, tc = st.fault_case("nominal", 31, params=LAGGED)
    cols["y_z"] = cols["y_z"] + np.where(cols["t"] >= tc, 0.005, 0.0)
    res = sensor_bank.isolate(trunk_iolog(cols))
    mode, t0 = res.isolated_mode()
    assert mode == "offset(y_z)" and t0 > tc
    lg, tc = _cases("tube1_blocked", 1, seed=41)[0]
    assert sensor_bank.isolate(lg).isolated_mode()[0] == "tube1_blocked"


@pytest.mark.slow
def test_decision_rule_needs_nominal_above(sensor_bank):
    b = sensor_bank
    K = len(b.modes_)
    names = b.modes_ + b.hypothesis_names_
    row = np.zeros(len(names), bool)
    row[names.index("offset(y_x)")] = True
    row[names.index("offset(y_x,y_z)")] = True
    assert names[b.decide(row[None])[0]] == "offset(y_x)"       # the smaller group
    row[0] = True                                                # nominal below too
    assert b.decide(row[None])[0] == 0                           # -> nominal
    row[:] = False
    row[names.index("tube2_blocked")] = True
    row[names.index("offset(y_z)")] = True                       # learned mode first
    assert names[b.decide(row[None])[0]] == "tube2_blocked"
    row[names.index("pump_voltage")] = True
    assert b.decide(row[None])[0] == -1                          # two learned: none
    assert K == 4


@pytest.mark.slow
def test_robust_thresholds_resist_a_glitching_log(lagged_logs):
    """A 0.2 s glitch in one nominal training log doubles the peak-rule threshold of the
    nominal mode (and the pooled quantile's: the FI window spreads it over 0.7 s); the
    robust rule drops that log's peak as an outlier (what remains is the glitch's effect
    on the models the other logs are run through)."""
    from fditk.bank import IOLog
    sub = {m: v[:5] for m, v in lagged_logs.items() if m in ("nominal", "pump_voltage")}
    lg = sub["nominal"][4]
    y = lg.y.copy()
    y[1500:1520, 0] += 0.02
    spiky = dict(sub, nominal=sub["nominal"][:4] + [IOLog(lg.t, y, lg.u, lg.y_names,
                                                           lg.u_names, "spiky.csv")])
    kw = dict(input_dynamics={"delay": 0.5, "lag": 0.4}, learning="batch", model_class="rbf",
              T=0.5)
    thr = {}
    for rule in ("peak", "quantile", "robust"):
        thr[rule] = [ObserverBank(threshold_rule=rule, **kw).fit(d).thresholds_[0]
                     for d in (sub, spiky)]
    assert thr["peak"][1] > 1.8 * thr["peak"][0]
    assert thr["quantile"][1] > 1.5 * thr["quantile"][0]
    assert thr["robust"][1] < 0.5 * thr["peak"][1]
    assert thr["robust"][1] < 1.5 * thr["robust"][0]
    assert thr["robust"][0] <= thr["peak"][0]


@pytest.mark.slow
def test_save_load_keeps_input_dynamics_and_hypotheses(sensor_bank, tmp_path):
    again = ObserverBank.load(sensor_bank.save(tmp_path / "s.npz"))
    np.testing.assert_array_equal(again.input_dynamics_.delay, sensor_bank.input_dynamics_.delay)
    assert again.hypothesis_names_ == sensor_bank.hypothesis_names_
    np.testing.assert_array_equal(again.correction_thresholds_,
                                  sensor_bank.correction_thresholds_)
    lg, tc = _cases("sensor_displaced", 1, seed=55)[0]
    a, b = sensor_bank.isolate(lg), again.isolate(lg)
    np.testing.assert_allclose(a.signals, b.signals, equal_nan=True)
    assert a.decisions == b.decisions and a.isolated_mode() == b.isolated_mode()
    assert again.to_dict()["input_delays"] == sensor_bank.to_dict()["input_delays"]


@pytest.mark.slow
def test_sensor_fault_errors(lagged_logs):
    with pytest.raises(BankError, match="need a 'nominal' mode"):
        ObserverBank(sensor_faults="offset", input_dynamics="none").fit(
            {"a": lagged_logs["pump_voltage"][:2], "b": lagged_logs["tube1_blocked"][:2]})
    with pytest.raises(BankError, match=r"sensor group \['q'\]"):
        ObserverBank(sensor_faults="offset", sensor_groups=[["q"]], input_dynamics="none").fit(
            {"nominal": lagged_logs["nominal"][:2]})
    with pytest.raises(BankError, match="sensor_faults='drift'"):
        ObserverBank(sensor_faults="drift", input_dynamics="none").fit(
            {"nominal": lagged_logs["nominal"][:2]})
    nom = {"nominal": lagged_logs["nominal"][:2]}
    with pytest.raises(BankError, match="input_dynamics"):
        ObserverBank(input_dynamics={"delay": -1}).fit(nom)
    with pytest.raises(BankError, match=r"input_dynamics\['delay'\]=\[nan\]"):
        ObserverBank(input_dynamics={"delay": float("nan")}).fit(nom)
    with pytest.raises(BankError, match="has 2 values; give one or 3"):
        ObserverBank(input_dynamics={"delay": [0.5, 0.4]}).fit(nom)
    with pytest.raises(BankError, match="unknown key"):
        ObserverBank(input_dynamics={"dead_time": 0.5}).fit(nom)
    with pytest.raises(BankError, match="sensor_groups given without sensor_faults"):
        ObserverBank(sensor_groups=[["x"]], input_dynamics="none").fit(nom)
    with pytest.raises(BankError, match="list of lists"):
        ObserverBank(sensor_faults="offset", sensor_groups=["vx", "vz"]).fit(nom)
    with pytest.raises(BankError, match="repeats an output"):
        ObserverBank(rbf_inputs=["x", "x"]).fit(nom)


@pytest.mark.slow
def test_cli_learn_reports_input_dynamics(tmp_path):
    train = st.write_training_set(tmp_path / "train", 2, duration=20.0, params=LAGGED,
                                  modes=["nominal", "pump_voltage"])
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "bank", "learn", str(train), "--out",
                        str(tmp_path / "b.npz"), "--input-dynamics", "0.5,0.4",
                        "--sensor-faults", "offset", "--sensor-group", "x,z",
                        "--json", str(tmp_path / "l.json")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    out = json.loads((tmp_path / "l.json").read_text())
    assert out["input_delays"] == {"u_1": 0.5, "u_2": 0.5, "u_3": 0.5}
    assert out["input_lags"] == {"u_1": 0.4, "u_2": 0.4, "u_3": 0.4}
    assert out["modes"] == ["nominal", "pump_voltage", "offset(y_x,y_z)"]
    assert "input dynamics: u_1 delay 0.5 s lag 0.4 s" in p.stdout
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "bank", "learn", str(train), "--out",
                        str(tmp_path / "c.npz"), "--input-dynamics", "half"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "--input-dynamics 'half'" in p.stderr
