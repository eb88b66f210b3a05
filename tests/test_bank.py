"""The RBF observer bank (soft-trunk paper): identifier, merging, FI decisions, Table I."""
import json
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from fditk.bank import BankError, IOLog, ObserverBank, fi_statistics, read_training_dir
from fditk.bank.identifier import identifier_step, learn_batch, learn_local
from fditk.bank.rbf import RBFLattice, features_u, merge
from fditk_models import soft_trunk as st


def f_true(y):
    return -y - 0.5 * y ** 3


def g_true(y):
    return 1.0 + 0.3 * np.cos(y)


def scalar_plant(duration=200.0, dt=0.01, offset=0.0, amp=1.0):
    """dy/dt = f(y) + g(y) u with u held over each step (RK4, 10 substeps)."""
    t = np.arange(0.0, duration, dt)
    u = offset + amp * (np.sin(0.7 * t) + 0.5 * np.sin(1.9 * t))
    y = np.zeros_like(t)
    h = dt / 10
    for k in range(len(t) - 1):
        x = y[k]
        for _ in range(10):
            k1 = f_true(x) + g_true(x) * u[k]
            k2 = f_true(x + h / 2 * k1) + g_true(x + h / 2 * k1) * u[k]
            k3 = f_true(x + h / 2 * k2) + g_true(x + h / 2 * k2) * u[k]
            k4 = f_true(x + h * k3) + g_true(x + h * k3) * u[k]
            x += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        y[k + 1] = x
    return t, y[:, None], u[:, None]


def test_identifier_backends_agree():
    """Generated-C kernel, NumPy and the CasADi graph of eq. (6) give the same weights."""
    rng = np.random.default_rng(0)
    lat = RBFLattice([-1, -1], [1, 1], [3, 4], 1.0)
    n = 300
    t = np.cumsum(rng.uniform(0.005, 0.015, n))
    Z = np.column_stack([np.sin(t * 3), np.cos(t * 2)]) + 0.01 * rng.standard_normal((n, 2))
    V = rng.uniform(-1, 1, (n, 2))
    kw = dict(a=4.0, gamma=(30.0, 10.0), sigma=(1e-2, 1e-3), window=(0.3, 1.0))
    c = learn_local(lat, [(t, Z, V)], backend="c", **kw)[0]
    npy = learn_local(lat, [(t, Z, V)], backend="numpy", **kw)[0]
    np.testing.assert_allclose(c.W, npy.W, rtol=1e-10, atol=1e-12)
    # the CasADi step, run sample by sample
    step = identifier_step(lat, 2, 2, 4.0, (30.0, 10.0), (1e-2, 1e-3))
    nq = lat.n_neurons * 3
    state = np.concatenate([np.zeros(2 * nq * 2), Z[0]])
    t1 = t[0] + 0.3 * (t[-1] - t[0])
    for k in range(n - 1):
        w = 1.0 if t[k + 1] > t1 else 0.0
        state = np.asarray(step(state, Z[k], Z[k + 1], V[k], t[k + 1] - t[k], w)).ravel()
    A = state[nq * 2:2 * nq * 2].reshape(2, nq).T
    Tw = np.sum(np.diff(t)[t[1:] > t1])
    np.testing.assert_allclose(A / Tw, c.W, rtol=1e-9, atol=1e-11)
    assert np.isfinite(c.drift)


def test_identifier_converges_on_known_plant():
    """Adaptive identifier (6)-(7) on dy/dt = f(y) + g(y) u with f, g in closed form."""
    t, Y, U = scalar_plant()
    lat = RBFLattice([-1.5], [1.5], 11, 1.0)
    lm = learn_local(lat, [(t, Y, U)], a=5.0, gamma=(10.0, 10.0), sigma=(1e-4, 1e-4))[0]
    Phi = features_u(lat.features(Y), U)
    d = f_true(Y[:, 0]) + g_true(Y[:, 0]) * U[:, 0]
    rel = np.sqrt(np.mean((Phi @ lm.W[:, 0] - d) ** 2)) / d.std()
    assert rel < 0.15, rel
    # learning is what brought it there: half the log learns worse than all of it
    half = len(t) // 8
    lm_short = learn_local(lat, [(t[:half], Y[:half], U[:half])], a=5.0, gamma=(10.0, 10.0),
                           sigma=(1e-4, 1e-4))[0]
    rel_short = np.sqrt(np.mean((Phi @ lm_short.W[:, 0] - d) ** 2)) / d.std()
    assert rel_short > 1.3 * rel, (rel_short, rel)
    # the batch estimate recovers f and g themselves on the visited range
    lb = learn_batch(lat, [(t, Y, U)], a=5.0, ridge=1e-8)[0]
    yy = np.linspace(-0.9, 0.9, 41)[:, None]
    S = lat.features(yy)
    N = lat.n_neurons
    np.testing.assert_allclose(S @ lb.W[:N, 0], f_true(yy[:, 0]), atol=0.03)
    np.testing.assert_allclose(S @ lb.W[N:, 0], g_true(yy[:, 0]), atol=0.03)


def test_merging_reproduces_the_global_function():
    """Local models of three runs in different regions merge (eq. 11) into a global one."""
    lat = RBFLattice([-2.0], [2.0], 13, 1.0)
    logs = [scalar_plant(80.0, offset=o, amp=0.6) for o in (-1.6, 0.0, 1.6)]
    local = learn_batch(lat, logs, a=5.0, ridge=1e-6)
    W, rho = merge(local)
    ranges = [(lg[1].min(), lg[1].max()) for lg in logs]
    lo, hi = min(r[0] for r in ranges), max(r[1] for r in ranges)
    assert lo < -1.2 and hi > 1.2
    yy = np.linspace(lo, hi, 60)[:, None]
    S = lat.features(yy)
    N = lat.n_neurons
    f_merged = S @ W[:N, 0]
    err_merged = np.max(np.abs(f_merged - f_true(yy[:, 0])))
    assert err_merged < 0.25 * np.ptp(f_true(yy[:, 0])) / 4, err_merged
    for lm in local:  # each local model alone fails somewhere on the union
        assert np.max(np.abs(S @ lm.W[:N, 0] - f_true(yy[:, 0]))) > 3 * err_merged
    # eq. (11) itself: weights are excitation-weighted averages per neuron
    num = sum(lm.rho[:, None] * lm.W[:N] for lm in local)
    np.testing.assert_allclose(W[:N], num / rho[:, None], rtol=1e-12)
    assert np.allclose(merge(local, rule="first")[0], local[0].W)


def _iolog(cols, path=""):
    return IOLog(cols["t"], np.column_stack([cols["y_" + n] for n in st.OUTPUTS]),
                 np.column_stack([cols["u_" + n] for n in st.INPUTS]), list(st.OUTPUTS),
                 list(st.INPUTS), path)


@pytest.fixture(scope="module")
def trunk_bank():
    train = {m: [_iolog(st.trunk_log(m, seed=[3, k, j])) for j in range(8)]
             for k, m in enumerate(st.MODES)}
    return ObserverBank(model_class="rbf", T=0.5).fit(train)   # the paper's RBF form


PAPER_MEAN_FI_TIME = {"tube1_blocked": 3.44, "tube2_blocked": 3.34, "pump_voltage": 4.78,
                      "sensor_displaced": 1.28}


@pytest.mark.slow
def test_table_one_reduced(trunk_bank):
    """The paper's Table I in a reduced form: 4 cases per fault mode."""
    bank = trunk_bank
    assert bank.modes_[0] == "nominal" and len(bank.modes_) == 5
    for mode, paper in PAPER_MEAN_FI_TIME.items():
        res, tcs = [], []
        for s in range(4):
            cols, tc = st.fault_case(mode, 500 + s)
            res.append(bank.isolate(_iolog(cols)))
            tcs.append(tc)
        stats = fi_statistics(res, mode, tcs)
        assert stats["early"] == 0, mode
        assert stats["isolated"] == 4, (mode, [r.decisions for r in res])
        assert stats["mean"] < paper, (mode, stats)
        # before the fault the bank says "nominal"
        for r, tc in zip(res, tcs):
            pre = r.isolated[(r.t >= bank.T + 1.0) & (r.t < tc)]
            assert np.mean(pre == 0) > 0.95


@pytest.mark.slow
def test_nominal_log_stays_nominal(trunk_bank):
    res = trunk_bank.isolate(_iolog(st.trunk_log("nominal", duration=40.0, seed=77)))
    assert res.isolated_mode()[0] == "nominal"
    assert all(d["mode"] in ("nominal", None) for d in res.decisions)


@pytest.mark.slow
def test_online_bank_matches_batch(trunk_bank):
    cols, tc = st.fault_case("tube2_blocked", 9, duration=25.0)
    log = _iolog(cols)
    res = trunk_bank.isolate(log)
    online = trunk_bank.online()
    sig = np.array([online.step(log.t[k], log.y[k], log.u[k])[0] for k in range(len(log.t))])
    np.testing.assert_allclose(sig, res.signals, rtol=1e-9, atol=1e-12, equal_nan=True)
    assert online.mode == res.isolated_mode()[0] == "tube2_blocked"


@pytest.mark.slow
def test_casadi_step_matches_model(trunk_bank):
    b = trunk_bank
    f = b.casadi_step()
    y = np.array([0.005, 0.02, 0.05, -0.01])
    u = np.array([0.4, 0.6, 0.5])
    z = (y - b.y_center_) / b.y_scale_
    rng = np.random.default_rng(1)
    zb = z[:, None] + 0.1 * rng.standard_normal((4, len(b.modes_)))
    dt = 0.013
    y2 = y + 0.001
    zn, l1 = f(zb, y, u, dt, y2)
    phi = np.exp(-b.observer_gain * dt)
    for k, m in enumerate(b.modes_):
        model = b.model_derivative(y, u, m)[0] / b.y_scale_
        want = phi * zb[:, k] + (1 - phi) * z + (1 - phi) / b.observer_gain * model
        np.testing.assert_allclose(np.asarray(zn)[:, k], want, rtol=1e-12, atol=1e-12)
        z2 = (y2 - b.y_center_) / b.y_scale_
        assert float(l1[k]) == pytest.approx(np.abs(want - z2).sum(), rel=1e-12)
    assert isinstance(f, ca.Function)


@pytest.mark.slow
def test_save_load_roundtrip(trunk_bank, tmp_path):
    path = trunk_bank.save(tmp_path / "bank.npz")
    with pytest.raises(FileExistsError, match="exists"):
        trunk_bank.save(path)
    again = ObserverBank.load(path)
    log = _iolog(st.fault_case("pump_voltage", 4, duration=25.0)[0])
    a, b = trunk_bank.isolate(log), again.isolate(log)
    np.testing.assert_allclose(a.signals, b.signals, equal_nan=True)
    assert a.decisions == b.decisions
    assert again.to_dict()["thresholds"] == trunk_bank.to_dict()["thresholds"]
    (tmp_path / "junk.npz").write_bytes(b"not an npz")
    with pytest.raises(BankError, match="not an fditk observer bank"):
        ObserverBank.load(tmp_path / "junk.npz")


@pytest.mark.slow
def test_log_outside_learned_region(trunk_bank):
    cols = st.trunk_log("nominal", duration=10.0, seed=5)
    cols["y_x"] = cols["y_x"] + 0.2
    with pytest.raises(BankError, match=r"'y_x' leaves the learned region"):
        trunk_bank.isolate(_iolog(cols, "far.csv"))


@pytest.mark.slow
def test_wrong_columns_and_parameters(trunk_bank):
    log = _iolog(st.trunk_log("nominal", duration=5.0, seed=5), "x.csv")
    log.y_names = ["a", "b", "c", "d"]
    with pytest.raises(BankError, match="bank was learned on"):
        trunk_bank.isolate(log)
    with pytest.raises(BankError, match="parameter observer_gain=-1"):
        ObserverBank(observer_gain=-1).fit({"nominal": [log]})
    with pytest.raises(BankError, match="mode 'x' has no logs"):
        ObserverBank().fit({"x": []})


def test_training_dir_errors(tmp_path):
    st.write_training_set(tmp_path / "ok", 1, duration=6.0, modes=["nominal", "pump_voltage"])
    logs = read_training_dir(tmp_path / "ok")
    assert list(logs) == ["nominal", "pump_voltage"]
    (tmp_path / "ok" / "tube9").mkdir()
    with pytest.raises(BankError, match="'tube9' holds no .csv logs"):
        read_training_dir(tmp_path / "ok")
    (tmp_path / "ok" / "tube9").rmdir()
    bad = tmp_path / "ok" / "pump_voltage" / "run_01.csv"
    bad.write_text("t,y_x,u_1\n0,0,0\n0.01,0,0\n")
    with pytest.raises(BankError, match="run_01.csv: columns .* differ from"):
        read_training_dir(tmp_path / "ok")
    with pytest.raises(BankError, match="no such folder"):
        read_training_dir(tmp_path / "missing")


@pytest.mark.slow
def test_cli_learn_and_isolate(tmp_path):
    train = st.write_training_set(tmp_path / "train", 3, duration=20.0)
    cols, tc = st.fault_case("tube1_blocked", 21, duration=25.0, t_fault=(8.0, 12.0))
    from fditk.io import write_csv
    write_csv(tmp_path / "run.csv", {k: v for k, v in cols.items()
                                     if k == "t" or k[:2] in ("y_", "u_")}, digits=10)
    cmd = [sys.executable, "-m", "fditk.cli"]
    p = subprocess.run(cmd + ["bank", "learn", str(train), "--out", str(tmp_path / "bank.npz"),
                              "--json", str(tmp_path / "learn.json"), "--model-class", "rbf"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    learn = json.loads((tmp_path / "learn.json").read_text())
    assert learn["modes"][0] == "nominal" and set(learn["thresholds"]) == set(learn["modes"])
    # the window chosen and the separability measured on the training logs
    assert learn["model_class"] == "rbf" and learn["model_selection"] is None
    assert {"confusion", "ambiguous", "margin", "warnings"} <= set(learn["separability"])
    assert "separability on held-out training logs" in p.stdout
    assert learn["tuning"]["T"]["chosen"] == learn["fi_window"] in (0.25, 0.5, 1.0)
    # one line on the learning used, not one per mode (issue 21)
    assert p.stdout.count("did not settle") <= 1 and p.stdout.count("note: learning") <= 1
    # progress bars count whole logs (and candidate fits), not fractions of "1 log"
    import re
    assert not re.search(r"\d\.\d+/1 ", p.stderr) and re.search(r"learning:.*\b15/15 ", p.stderr)
    p = subprocess.run(cmd + ["bank", "isolate", str(tmp_path / "bank.npz"),
                              str(tmp_path / "run.csv"), "--report", str(tmp_path / "rep"),
                              "--json", str(tmp_path / "iso.json")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    out = json.loads((tmp_path / "iso.json").read_text())
    assert out["modes"] == learn["modes"]
    assert all(set(d) == {"time", "mode"} for d in out["decisions"])
    assert out["decisions"][0]["mode"] == "nominal"
    assert out["decisions"][-1]["mode"] == "tube1_blocked"
    assert out["decisions"][-1]["time"] > tc
    assert (tmp_path / "rep" / "report.html").is_file()
    assert (tmp_path / "rep" / "fi_signals.png").is_file()
    # an empty mode folder: clear message, exit code 2, nothing written
    (train / "empty").mkdir()
    p = subprocess.run(cmd + ["bank", "learn", str(train), "--out", str(tmp_path / "b2.npz")],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "'empty' holds no .csv logs" in p.stderr
    assert not (tmp_path / "b2.npz").exists()


@pytest.mark.slow
def test_online_matches_batch_on_irregular_time_with_a_gap(trunk_bank):
    cols = st.trunk_log("nominal", duration=12.0, seed=8)
    log = _iolog(cols)
    rng = np.random.default_rng(2)
    keep = np.sort(np.r_[0, rng.choice(np.arange(1, len(log.t)), len(log.t) * 2 // 3,
                                       replace=False)])
    keep = keep[(log.t[keep] < 5.0) | (log.t[keep] > 6.0)]      # a 1 s gap
    sub = IOLog(log.t[keep], log.y[keep], log.u[keep], log.y_names, log.u_names)
    res = trunk_bank.isolate(sub)
    gap = (sub.t >= 6.0) & (sub.t < 6.0 + trunk_bank.T)
    assert np.all(np.isnan(res.signals[gap])) and np.all(res.isolated[gap] == -1)
    online = trunk_bank.online()
    sig = np.array([online.step(sub.t[k], sub.y[k], sub.u[k])[0] for k in range(len(sub.t))])
    np.testing.assert_allclose(sig, res.signals, rtol=1e-9, atol=1e-12, equal_nan=True)


def test_decision_rule_is_the_papers():
    """Mode l isolated from t0 if it alone stays below from t0 on; brief dips of others
    after t0 do not move t0 (the online decisions do show them)."""
    from fditk.bank import IsolationResult
    t = np.arange(0, 20, 0.01)
    below = np.zeros((len(t), 3), bool)
    below[:, 0] = t < 5.0                       # nominal until 5 s
    below[:, 2] = t >= 6.0                      # fault 'b' from 6 s
    below[(t >= 10.0) & (t < 10.2), 1] = True   # 'a' dips below for 0.2 s
    iso = np.where(below.sum(1) == 1, np.argmax(below, 1), -1)
    res = IsolationResult(t, ["nominal", "a", "b"], np.zeros((len(t), 3)), np.ones(3), below,
                          iso, [])
    assert res.isolated_mode() == ("b", 6.0)
    below[-1, 0] = True                         # nominal also below at the end: no fault
    assert res.isolated_mode() == (None, None)


def test_bad_logs_and_settings_are_named():
    good = [_iolog(st.trunk_log("nominal", duration=6.0, seed=s), f"n{s}.csv") for s in (1, 2)]
    with pytest.raises(BankError, match="mode 'nominal' has 1 training log"):
        ObserverBank().fit({"nominal": good[:1]})
    bad = IOLog(good[0].t, good[0].y[:-5], good[0].u, good[0].y_names, good[0].u_names, "b.csv")
    with pytest.raises(BankError, match=r"b.csv: t, y and u have \d+, \d+ and \d+ rows"):
        ObserverBank().fit({"nominal": [good[0], bad]})
    nan = IOLog(good[0].t, good[0].y.copy(), good[0].u, good[0].y_names, good[0].u_names,
                "nan.csv")
    nan.y[7, 1] = np.nan
    with pytest.raises(BankError, match="nan.csv: y has a NaN or infinite value at row 7"):
        ObserverBank().fit({"nominal": [good[0], nan]})
    coarse = [IOLog(lg.t[::60], lg.y[::60], lg.u[::60], lg.y_names, lg.u_names, lg.path)
              for lg in good]
    with pytest.raises(BankError, match="n1.csv: sample interval 0.6 s; the FI window T=0.5"):
        ObserverBank().fit({"nominal": coarse})
    with pytest.raises(BankError, match="n_centers"):
        ObserverBank(n_centers=[3, 3]).fit({"nominal": good})
    with pytest.raises(BankError, match="gamma"):
        ObserverBank(gamma=-5).fit({"nominal": good})
    flat = [IOLog(lg.t, np.column_stack([lg.y, np.ones(len(lg.t))]), lg.u,
                  lg.y_names + ["c"], lg.u_names, lg.path) for lg in good]
    with pytest.raises(BankError, match="'y_c' is constant"):
        ObserverBank().fit({"nominal": flat})


def test_backends_agree_on_a_lattice_reading_some_outputs():
    rng = np.random.default_rng(3)
    n = 200
    t = np.arange(n) * 0.01
    Z = np.column_stack([np.sin(t * 3), np.cos(t * 2), np.sin(t * 5 + 1)])
    V = rng.uniform(-1, 1, (n, 1))
    lat = RBFLattice([-1, -1], [1, 1], [3, 4], inputs=[2, 0])
    S = lat.features(Z)
    ref = RBFLattice([-1, -1], [1, 1], [3, 4]).features(Z[:, [2, 0]])
    np.testing.assert_allclose(S, ref, rtol=1e-14)
    kw = dict(a=3.0, gamma=(20.0, 5.0), sigma=(1e-2, 1e-3))
    c = learn_local(lat, [(t, Z, V)], backend="c", **kw)[0]
    npy = learn_local(lat, [(t, Z, V)], backend="numpy", **kw)[0]
    np.testing.assert_allclose(c.W, npy.W, rtol=1e-10, atol=1e-12)
    z = ca.SX.sym("z", 3)
    f = ca.Function("s", [z], [lat.casadi(z)])
    np.testing.assert_allclose(np.asarray(f(Z[7])).ravel(), S[7], rtol=1e-13)


def _with_irrelevant_outputs(lg, seed):
    rng = np.random.default_rng(seed)
    drift = np.cumsum(rng.standard_normal(len(lg.t))) * 1e-3
    vib = 0.01 * np.sin(2 * np.pi * 3.7 * lg.t + seed) + 0.002 * rng.standard_normal(len(lg.t))
    return IOLog(lg.t, np.column_stack([lg.y, drift, vib]), lg.u, lg.y_names + ["temp", "vib"],
                 lg.u_names, lg.path)


@pytest.mark.slow
def test_rbf_inputs_chosen_from_the_data():
    """Six outputs, two of them unrelated to the dynamics (a drifting temperature and a
    vibration): the lattice (3 per input within 300 neurons: at most 5 inputs) reads the
    trunk's four; a bank given those inputs isolates a fault."""
    from fditk.bank.selection import select_inputs
    logs = [_with_irrelevant_outputs(_iolog(st.trunk_log(seed=[9, j])), j) for j in range(4)]
    Y = np.vstack([lg.y for lg in logs])
    U = np.vstack([lg.u for lg in logs])
    lo, hi, ul, uh = Y.min(0), Y.max(0), U.min(0), U.max(0)
    chosen, hist = select_inputs(logs, lambda y: (y - (lo + hi) / 2) / ((hi - lo) / 2),
                                 lambda u: (u - (ul + uh) / 2) / ((uh - ul) / 2), max_dims=5)
    assert sorted(chosen) == [0, 1, 2, 3], (chosen, hist)
    assert all(b < a for a, b in zip(hist, hist[1:]))
    train = {m: [_with_irrelevant_outputs(_iolog(st.trunk_log(m, seed=[9, k, j])), 10 * k + j)
                 for j in range(3)] for k, m in enumerate(["nominal", "pump_voltage"])}
    bank = ObserverBank(rbf_inputs=["x", "z", "vx", "vz"], input_dynamics="none",
                        model_class="rbf", T=0.5).fit(train)
    assert list(bank.lattice_.inputs) == [0, 1, 2, 3]
    assert bank.to_dict()["lattice"]["inputs"] == ["y_x", "y_z", "y_vx", "y_vz"]
    cols, tc = st.fault_case("pump_voltage", 12)
    res = bank.isolate(_with_irrelevant_outputs(_iolog(cols), 77))
    assert res.isolated_mode()[0] == "pump_voltage"
    with pytest.raises(BankError, match="rbf_inputs=\\['q'\\]"):
        ObserverBank(rbf_inputs=["q"]).fit(train)


# -- the bank's rooms: result objects, names, persistence, online API (fast) ---------------
@pytest.fixture(scope="module")
def small_bank():
    train = {m: [_iolog(st.trunk_log(m, duration=8.0, seed=[2, k, j]), f"{m}_{j}.csv")
                 for j in range(2)] for k, m in enumerate(["nominal", "pump_voltage"])}
    return ObserverBank(n_centers=3, input_dynamics="none", learning="batch",
                        model_class="rbf", T=0.5).fit(train)


@pytest.fixture(scope="module")
def small_case(small_bank):
    return _iolog(st.fault_case("pump_voltage", 3, duration=16.0)[0], "case.csv")


LEARN_KEYS = {"modes", "thresholds", "sensor_hypotheses", "outputs", "inputs", "n_logs",
              "lattice", "region", "weight_drift", "learning", "input_delays", "input_lags",
              "adaptive_drift", "notes", "parameters"}


def test_bank_and_result_share_method_names(small_bank, small_case, capsys):
    """``summary()`` is the printed text, ``to_dict()`` strict JSON with the CLI's layout;
    the library prints nothing."""
    b = small_bank
    d = b.to_dict()
    assert LEARN_KEYS <= set(d)
    json.dumps(d, allow_nan=False)
    assert d["parameters"]["observer_gain"] == d["parameters"]["a"] == 5.0
    assert d["n_logs"] == {"nominal": 2, "pump_voltage": 2}
    text = b.summary()
    rows = {ln.split()[0]: ln.split()[1:] for ln in text.splitlines()[-2:]}
    assert set(rows) == {"nominal", "pump_voltage"}
    for m, r in zip(b.modes_, b.thresholds_):
        assert rows[m][0] == "2"                        # the fixture's two logs a mode
        assert float(rows[m][1]) == pytest.approx(r, rel=1e-3)
    assert "input dynamics: none" in text and "(81 neurons)" in text
    res = b.isolate(small_case)
    rd = res.to_dict()
    assert set(rd) == {"modes", "thresholds", "decisions", "isolated", "log"}
    json.dumps(rd, allow_nan=False)
    assert rd["log"] == "case.csv" and rd["decisions"] == res.decisions
    assert len(res.summary().splitlines()) == len(res.decisions) + 2
    assert capsys.readouterr().out == ""


def _hand_made_result(last_pump=0.4, rule=None):
    """An IsolationResult of ten samples whose verdict is known by hand: nominal below its
    threshold (1.0) at samples 1-4, pump_voltage below its threshold (2.0) at 6, 8 and
    9 (above again at 7)."""
    from fditk.bank.result import IsolationResult

    t = np.arange(10) * 0.5
    sig = np.array([[np.nan, 0.5, 0.8, 0.9, 1.0, 3.0, 3.0, 3.0, 3.0, 3.0],
                    [np.nan, 5.0, 5.0, 5.0, 4.0, 3.0, 1.5, 2.5, 1.0, last_pump]]).T
    thr = np.array([1.0, 2.0])
    below = (sig <= thr) & np.isfinite(sig)
    isolated = np.where(below[:, 0] & ~below[:, 1], 0, np.where(below[:, 1] & ~below[:, 0],
                                                               1, -1))
    decisions = [{"time": 0.5, "mode": "nominal"}, {"time": 2.5, "mode": None},
                 {"time": 3.0, "mode": "pump_voltage"}]
    return IsolationResult(t, ["nominal", "pump_voltage"], sig, thr, below, isolated,
                           decisions, "case.csv", rule)


def test_isolation_result_verdict_on_a_hand_made_log():
    """The paper's rule on a log worked out by hand: the mode below its threshold at the
    end, from the start of its final stretch below (4.0 s, not its first dip at 3.0 s)."""
    res = _hand_made_result()
    assert res.isolated_mode() == ("pump_voltage", 4.0)
    assert res.mode_table() == [("nominal", 1.0, 0.5, 0.4), ("pump_voltage", 2.0, 0.4, 0.3)]
    assert res.summary().splitlines() == [
        "  time [s]  isolated mode", "     0.500  nominal", "     2.500  (none unique)",
        "     3.000  pump_voltage", "isolated: pump_voltage (from 4.000 s to the end of the log)"]
    assert res.to_dict()["isolated"] == {"mode": "pump_voltage", "since": 4.0}
    # the last sample above its threshold: no mode at the end
    none = _hand_made_result(last_pump=2.5)
    assert none.isolated_mode() == (None, None)
    assert none.summary().splitlines()[-1] == \
        "at the end of the log no mode is isolated (none or several below threshold)"
    # the bank's rule decides instead of "the one mode below" when it is given
    ruled = _hand_made_result(rule=lambda rows: np.full(len(rows), -1))
    assert ruled.isolated_mode() == (None, None)


def test_observer_gain_name(small_bank):
    bank = ObserverBank(observer_gain=3.0)
    assert bank.observer_gain == 3.0
    with pytest.raises(AttributeError, match="settle_ is a fitted attribute"):
        bank.settle_                                # T + 3 / gain once fitted, not before
    with pytest.raises(TypeError):
        ObserverBank(a=3.0)                         # the gain has one name
    assert small_bank.observer_gain == 5.0
    assert "a" not in small_bank.params() and small_bank.params()["observer_gain"] == 5.0
    from fditk.cli import build_parser
    for flag in ("--a", "--observer-gain"):
        args = build_parser().parse_args(["bank", "learn", "train", "-o", "b.npz", flag, "2.5"])
        assert args.observer_gain == 2.5


def test_old_bank_files_load_and_loaded_banks_save(small_bank, small_case, tmp_path):
    """A file whose parameters name the gain ``a`` (before ``observer_gain``) loads
    without a warning; a loaded bank can be saved again."""
    import warnings

    path = small_bank.save(tmp_path / "b.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(bytes(arrays.pop("meta")).decode())
    meta["params"]["a"] = meta["params"].pop("observer_gain")
    np.savez(tmp_path / "old.npz", meta=np.frombuffer(json.dumps(meta).encode(), np.uint8),
             **arrays)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        old = ObserverBank.load(tmp_path / "old.npz")
    assert old.observer_gain == 5.0
    again = ObserverBank.load(old.save(tmp_path / "again.npz"))
    a, b = small_bank.isolate(small_case), again.isolate(small_case)
    np.testing.assert_array_equal(a.signals, b.signals)
    assert a.decisions == b.decisions
    with pytest.raises(FileExistsError, match="force=True"):
        old.save(tmp_path / "again.npz")


def test_online_bank_uses_public_api_and_matches(small_bank, small_case):
    import inspect
    import re

    from fditk.bank import online

    assert not re.search(r"\b(bank|b)\._", inspect.getsource(online))
    on = small_bank.online(backend="vm")
    lg = small_case
    sig = np.array([on.step(lg.t[k], lg.y[k], lg.u[k])[0] for k in range(len(lg.t))])
    res = small_bank.isolate(lg)
    np.testing.assert_allclose(sig, res.signals, rtol=1e-9, atol=1e-12, equal_nan=True)
    assert on.mode == res.isolated_mode()[0]
    with pytest.raises(BankError, match="t must increase"):
        on.step(lg.t[-1], lg.y[-1], lg.u[-1])


def test_isolation_report_draws_the_result(small_bank, small_case, tmp_path):
    from fditk.bank import isolation_report

    res = small_bank.isolate(small_case)
    page = isolation_report(res, tmp_path / "rep", description=small_bank.describe("b.npz"))
    html = page.read_text()
    assert page.name == "report.html" and (tmp_path / "rep" / "fi_signals.png").is_file()
    assert "Fault isolation: case.csv" in html and "Observer bank b.npz" in html
    for m, r, lo, share in res.mode_table():
        assert f"<td>{m}</td>" in html


def test_public_names():
    import fditk.bank
    import fditk.io

    assert all(hasattr(fditk.bank, n) for n in fditk.bank.__all__)
    for n in ("IOLog", "read_io_log", "read_training_dir"):
        assert getattr(fditk.bank, n) is getattr(fditk.io, n)


def test_cli_module_is_thin():
    """No numerics and no matplotlib in the bank's CLI module; no prints in the library."""
    import inspect
    import pathlib
    import re

    import fditk.bank
    import fditk.cli.bank

    src = inspect.getsource(fditk.cli.bank)
    assert not re.search(r"\bimport (numpy|matplotlib)|\bnp\.", src)
    for f in pathlib.Path(fditk.bank.__file__).parent.glob("*.py"):
        assert not re.search(r"\bprint\(", f.read_text()), f.name
