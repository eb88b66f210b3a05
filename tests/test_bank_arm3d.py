"""The second soft plant (three segments in 3D) and the bank that transfers to it: the
output-error model class, the model class and FI window chosen on the training logs,
the separability report, the per-component FI signals and the paper's four-mode setup.

The plant is checked against closed forms (constant-curvature kinematics, first-order
fill and vent responses); the bank against the plant's own simulation, which is not
the bank's model class.
"""
import json

import numpy as np
import pytest

from fditk.bank import BankError, IOLog, ObserverBank, fi_statistics
from fditk.bank.oe import OESpec, features, normal_equations, solve
from fditk_models import soft_arm3d as sa
from fditk_models.table_one import PAPER_FAULT, PAPER_TABLE, fault_cases, training_logs


def test_tip_kinematics_closed_form():
    """One segment bent by theta in plane phi is an arc of radius L / theta; the others
    straight continue along its end tangent."""
    import casadi as ca

    par = sa.ArmParams()
    L = par.L
    f = ca.Function("tip", [th := ca.SX.sym("th", 3)], [sa.tip_position(th, par)])
    np.testing.assert_allclose(f([0, 0, 0]).full().ravel(), [0, 0, 3 * L], atol=1e-12)
    for theta in (0.3, 0.9):
        arc = L * np.array([(1 - np.cos(theta)) / theta, 0, np.sin(theta) / theta])
        tangent = np.array([np.sin(theta), 0, np.cos(theta)])
        np.testing.assert_allclose(f([theta, 0, 0]).full().ravel(), arc + 2 * L * tangent,
                                   atol=1e-9)
        # the last segment bends in its plane at 240 deg
        phi = 4 * np.pi / 3
        end = np.array([0, 0, 2 * L]) + L * np.array(
            [np.cos(phi) * (1 - np.cos(theta)) / theta, np.sin(phi) * (1 - np.cos(theta))
             / theta, np.sin(theta) / theta])
        np.testing.assert_allclose(f([0, 0, theta]).full().ravel(), end, atol=1e-9)
    # the velocity output is the derivative of the position along the motion
    g = sa.arm_outputs(par)
    x = np.zeros(sa.NX)
    x[:3] = [0.4, 0.6, 0.5]
    x[3:6] = [0.2, -0.1, 0.3]
    y = g(x, np.zeros(3)).full().ravel()
    h = 1e-6
    fd = (f(x[:3] + h * x[3:6]).full().ravel() - f(x[:3] - h * x[3:6]).full().ravel()) / (2 * h)
    np.testing.assert_allclose(y[3:], fd, rtol=1e-6, atol=1e-9)


def test_chamber_fill_and_vent_closed_form():
    """A command step fills a chamber as ``k_p u (1 - exp(-(t - d) / tau_fill))`` after the
    dead time; a blocked supply vents it as ``p0 exp(-t / tau_vent)``."""
    par = sa.ArmParams()
    t = np.arange(301) / 100.0
    u = np.full((301, 3), 0.1)
    u[t >= 1.0, 0] = 0.9
    out = sa.simulate_arm(t, u, noise=False, params=par)
    p = out["state"][:, 6]
    lo, hi = par.k_p * 0.1, par.k_p * 0.9
    # command changes at the first sample at or after 1 s; seen d later, held per sample
    t_on = 1.0 + par.dead_time
    k = t > t_on + 0.05
    np.testing.assert_allclose(p[k], hi - (hi - lo) * np.exp(-(t[k] - t_on) / par.tau_fill),
                               rtol=1e-6)
    blocked = sa.simulate_arm(t, np.full((301, 3), 0.5), mode="seg2_blocked",
                              fault_time=1.0, noise=False, params=par)
    p2 = blocked["state"][:, 7]
    k = t > 1.0
    np.testing.assert_allclose(p2[k], 0.5 * par.k_p * np.exp(-(t[k] - 1.0) / par.tau_vent),
                               rtol=1e-5)
    assert np.all(np.isfinite(out["state"])) and np.all(np.abs(out["state"][:, 9:]) <= par.h_max)


def test_output_error_features_closed_form():
    """The features: a first-order lag of the inputs at delays, their products and
    cubes; a step's lagged value is ``1 - exp(-(t - d) / tau)``."""
    spec = OESpec(tau=0.2, step=0.5, max_delay=1.0, degree=3)
    t = np.arange(400) / 100.0
    V = np.zeros((400, 2))
    V[t >= 1.0, 0] = 1.0
    V[:, 1] = 0.5
    Phi = features(spec, t, V)
    # 1 + per delay (3): 2 linear, 3 products, 2 cubes
    assert Phi.shape == (400, 1 + 3 * 7)
    for i, d in enumerate(spec.delays):
        col = Phi[:, 1 + 7 * i]
        on = t >= 1.0 + d - 1e-9
        # held input, exact discretisation of the lag: exact at the samples
        expect = 1 - np.exp(-(t[on] - (1.0 + d)) / spec.tau)
        np.testing.assert_allclose(col[on], expect, atol=1e-9)
        np.testing.assert_allclose(Phi[:, 1 + 7 * i + 1], 0.5)
        np.testing.assert_allclose(Phi[:, 1 + 7 * i + 2], col ** 2)      # u1 u1
        np.testing.assert_allclose(Phi[:, 1 + 7 * i + 5], col ** 3)      # u1^3


def test_output_error_ridge_recovers_a_model_of_its_class():
    gen = np.random.default_rng(0)
    spec = OESpec(tau=0.1, step=0.25, max_delay=0.5, degree=2)
    t = np.arange(2000) / 100.0
    V = np.cumsum(gen.standard_normal((2000, 2)), axis=0) * 0.02
    Phi = features(spec, t, V)
    W = gen.standard_normal((Phi.shape[1], 3))
    Z = Phi @ W
    A, b = normal_equations(spec, t, V, Z)
    np.testing.assert_allclose(solve(A, b, ridge=1e-12), W, rtol=1e-5, atol=1e-5)


@pytest.fixture(scope="module")
def small_arm_logs():
    return training_logs(4, duration=20.0, plant="arm3d",
                         modes=["nominal", "seg2_blocked", "pump_gain"])


def test_bad_model_class_and_fi_signal_are_named(small_arm_logs):
    with pytest.raises(BankError, match="model_class='narx'; choose auto"):
        ObserverBank(model_class="narx").fit(small_arm_logs)
    with pytest.raises(BankError, match="fi_signal='max'; choose sum"):
        ObserverBank(fi_signal="max").fit(small_arm_logs)
    with pytest.raises(BankError, match="sensor_faults need model_class='rbf'"):
        ObserverBank(model_class="oe", sensor_faults="offset").fit(small_arm_logs)
    with pytest.raises(BankError, match="T='x' is not a number"):
        ObserverBank(T="x").fit(small_arm_logs)


@pytest.fixture(scope="module")
def small_oe_bank(small_arm_logs):
    return ObserverBank(model_class="oe").fit(small_arm_logs)


@pytest.mark.slow
def test_output_error_bank_separates_and_reports(small_oe_bank, tmp_path):
    b = small_oe_bank
    assert b.model_class_ == "oe" and b.lattice_ is None
    sep = b.separability_
    # held-out training logs of known mode: isolated as their own mode
    assert sep["correct"] > 0.9 and sep["min_margin"] > 2, sep
    d = b.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["model_class"] == "oe" and d["output_error"]["features"] == b.oe_spec_.to_dict()
    assert d["tuning"]["T"]["chosen"] == b.T_ and d["fi_window"] == b.T_
    assert [r["T"] for r in d["tuning"]["T"]["grid"]] == [0.25, 0.5, 1.0]
    assert "output-error predictor" in b.summary() and "separability" in b.summary()
    b.save(tmp_path / "b.npz")
    b2 = ObserverBank.load(tmp_path / "b.npz")
    lg = fault_cases(1, plant="arm3d")["seg2_blocked"][0][0]
    r1, r2 = b.isolate(lg), b2.isolate(lg)
    np.testing.assert_array_equal(r1.isolated, r2.isolated)
    np.testing.assert_allclose(r1.signals, r2.signals, equal_nan=True)
    with pytest.raises(BankError, match="only the RBF form"):
        b.online()


@pytest.mark.slow
def test_separability_warns_about_modes_the_outputs_cannot_tell_apart(small_arm_logs):
    """Two folders of the same (nominal) plant: the report names the pair and says what
    would help."""
    logs = {"nominal": small_arm_logs["nominal"][:2],
            "twin": small_arm_logs["nominal"][2:],
            "seg2_blocked": small_arm_logs["seg2_blocked"]}
    b = ObserverBank(model_class="oe", T=0.5).fit(logs)
    warn = [n for n in b.notes_ if "hard to separate" in n]
    assert len(warn) == 1 and "'nominal' and 'twin'" in warn[0], b.notes_
    assert "an output that the two move differently" in warn[0]
    assert b.separability_["margin"]["seg2_blocked"]["nominal"] > 2


@pytest.mark.slow
def test_per_component_signals_and_thresholds(small_arm_logs):
    b = ObserverBank(model_class="oe", T=0.5, fi_signal="component").fit(small_arm_logs)
    K, p = len(b.modes_), len(b.y_names_)
    assert b.component_thresholds_.shape == (K, p) and np.all(b.component_thresholds_ > 0)
    np.testing.assert_array_equal(b.thresholds_, np.ones(K))
    lg = small_arm_logs["pump_gain"][0]
    sig, valid = b.fi_signals(lg)
    comp = b.observer_signals(lg.t, lg.y, lg.u, [b.weights_[m] for m in b.modes_],
                              raw=True)[0]
    np.testing.assert_allclose(sig[valid], np.max(comp[valid] / b.component_thresholds_,
                                                  axis=2))


@pytest.mark.slow
def test_arm_table_one_reduced():
    """Defaults only (the training logs choose the class and the window): every fault of
    the arm isolated, none early, typical FI times below the paper's means. With 8 training
    logs and 3 cases per fault (the full Table I, benchmarks/bench_bank.py, has 20 and 40)
    one slow case dominates a mean of three (a pump case isolated after 13.7 s), so the
    median is compared."""
    logs = training_logs(8, plant="arm3d")
    bank = ObserverBank().fit(logs)
    assert bank.model_class_ == "oe" and bank.model_selection_["chosen"] == "oe"
    assert "the RBF form was not tried" in bank.model_selection_["why"]
    assert bank.separability_["warnings"] == []
    cases = fault_cases(3, plant="arm3d")
    for mode, items in cases.items():
        st = fi_statistics([bank.isolate(lg) for lg, _ in items], mode,
                           [tc for _, tc in items])
        assert st["isolated"] == 3 and st["early"] == 0, (mode, st)
        assert np.median(st["times"]) < PAPER_TABLE[PAPER_FAULT[mode]][1], (mode, st)


@pytest.mark.slow
def test_papers_four_mode_setup_works_with_the_defaults():
    """Issue 20 item 1: the four fault modes only, no nominal folder, the RBF form with its
    default input dynamics (estimated): on the plain trunk, which has neither a dead time
    nor a lag, none is invented (each mode's logs are fitted among themselves; pooling one
    log of each mode found ~0.5 s and ~1 s), and the faults are isolated."""
    from fditk_models import soft_trunk as st

    logs = training_logs(6, modes=list(st.FAULT_NUMBER))
    bank = ObserverBank(model_class="rbf", T=0.5).fit(logs)
    assert bank.input_dynamics_.is_identity, bank.input_dynamics_
    assert any("no 'nominal' mode" in n for n in bank.notes_)
    cases = fault_cases(2)
    for mode, items in cases.items():
        s = fi_statistics([bank.isolate(lg) for lg, _ in items], mode,
                          [tc for _, tc in items])
        assert s["isolated"] == 2 and s["early"] == 0, (mode, s)


@pytest.mark.slow
def test_arm_fmu_agrees_with_direct_simulation(tmp_path):
    """The arm exported through the ``fditk.fmu_plants`` registry (FMI 3.0 ME) and the
    direct simulation: same right-hand side, same RK4 -> the same states to round-off,
    through a segment-3 blockage mid-run (the dead time is the master's: commands are
    fed delayed)."""
    from fmpy.validation import validate_fmu

    from fditk.fmu.export import FMUPlant
    from fditk.registry import fmu_plant

    entry = fmu_plant("soft_arm3d")
    assert entry is not None and "dead time" in entry.notes[0]
    path = entry.export(tmp_path / "arm.fmu")
    assert validate_fmu(str(path)) == []
    t, u = sa.excitation(4.0, 100.0, rng=3)
    tc = 2.0
    ref = sa.simulate_arm(t, u, mode="seg3_blocked", fault_time=tc, noise=False)
    k_d = int(round(sa.ArmParams().dead_time * 100))
    ud = np.vstack([np.repeat(u[:1], k_d, axis=0), u[:-k_d]])
    plant = FMUPlant(path)
    try:
        plant.set_state(ref["state"][0])
        X = [plant.x.copy()]
        for k in range(len(t) - 1):
            plant.set([f"u_{i}" for i in sa.INPUTS], ud[k])
            plant.set(["block_3"], [1.0 if t[k] >= tc else 0.0])
            X.append(plant.step(t[k + 1] - t[k], substeps=10).copy())
        X = np.array(X)
        np.testing.assert_allclose(X, ref["state"], rtol=1e-8, atol=1e-11)
        plant.set(["offset_y"], [0.005])
        y = plant.get([f"y_{n}" for n in sa.OUTPUTS])
        np.testing.assert_allclose(y[:3], sa.arm_outputs()(X[-1], [0, 0.005, 0]).full().ravel()[:3],
                                   atol=1e-12)
    finally:
        plant.close()
