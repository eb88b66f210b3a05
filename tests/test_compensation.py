"""The model's error re-identified with the robot's inertial-parameter regressor
(``ModelErrorCompensator(terms="regressor")``, ``detect_log(compensate="regressor")``), on a
plant simulated here independently of fditk (Pinocchio's ``aba`` of the model plus a payload,
computed-torque tracking, noisy q/dq: ``tests/plants/computed_torque.py``).

The payload's centre of mass lies off link 2's axis, so its torque is not proportional to
anything the model already has on a joint (gravity, inertia, the command): the joint's own
terms cannot represent it, the regressor can, and what it learns is the payload's own
parameters (checked against Pinocchio's ``rnea`` of the plant, not against fditk).
"""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fditk
from fditk.errors import DetectionError
from fditk.fdi import detect_log
from fditk.fdi.compensation import FRICTION_SCALES, ModelErrorCompensator
from plants.computed_torque import ct_log

ROOT = Path(__file__).resolve().parents[1]
K = 20.0
#: 1 kg on link 2, 0.15 m off its axis (perpendicular to the link, in the plane of motion).
PAYLOAD = (1.0, [0.0, 0.0, 0.15], np.diag([0.001, 0.01, 0.01]))


@pytest.fixture(scope="module")
def payload_logs():
    robot = fditk.load_robot("planar_2r")
    fit = ct_log(robot, duration=6.0, seed=1, payload=PAYLOAD)
    other = ct_log(robot, duration=6.0, seed=3, payload=PAYLOAD)   # another multi-sine
    return robot, fit, other


def _rms(x):
    return np.sqrt(np.mean(x ** 2, axis=0))


def test_regressor_learned_on_one_log_cuts_the_error_on_another_trajectory(payload_logs):
    robot, fit, other = payload_logs
    gen = fditk.MomentumResidual(robot, K)
    r_fit = gen.run(fit.t, fit.q, fit.dq, fit.tau)
    r = gen.run(other.t, other.q, other.dq, other.tau)
    keep, m = fit.t > 5 / K, other.t > 5 / K
    left = {}
    for terms in ("joint", "regressor"):
        comp = ModelErrorCompensator(robot, K, terms=terms)
        comp.fit([(comp.regressors(fit.t, fit.q, fit.dq, fit.tau), r_fit, keep)])
        rc = r - comp.predict(comp.regressors(other.t, other.q, other.dq, other.tau))
        left[terms] = _rms(rc[m]) / _rms(r[m])
    # the regressor takes the payload's error off the other trajectory (what is left: the
    # acceleration estimate's lag and the noise); the joint's own terms cannot
    assert np.all(left["regressor"] < 0.05), left
    assert np.all(left["regressor"] < 0.3 * left["joint"]), left

    # what it learned is the payload: -(rnea of the plant - rnea of the model) on random
    # states, from the learned coefficients (rigid bodies, rotor inertia, friction, offset
    # and gain, the gain on the model's torque)
    import pinocchio as pin

    th, names = comp.theta_[:, 0], comp.names_
    assert np.all(comp.theta_ == comp.theta_[:, :1])          # one correction for all joints
    model = robot.model
    plant = pin.Model(model)
    plant.inertias[2] = plant.inertias[2] + pin.Inertia(PAYLOAD[0], np.array(PAYLOAD[1]),
                                                        PAYLOAD[2])
    dm, dp = model.createData(), plant.createData()
    rng = np.random.default_rng(0)
    err, ref = [], []
    nb = 10 * (model.njoints - 1)
    for _ in range(50):
        q, v, a = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2), rng.uniform(-5, 5, 2)
        tau = pin.rnea(model, dm, q, v, a)
        pred = pin.computeJointTorqueRegressor(model, dm, q, v, a) @ th[:nb]
        for i, j in enumerate(robot.joint_names):
            c = {n.split(".", 1)[1]: th[k] for k, n in enumerate(names[nb:], nb)
                 if n.startswith(j + ".")}
            pred[i] += (c["rotor inertia"] * a[i] + c["viscous"] * v[i] + c["offset"]
                        + c["gain"] * tau[i]
                        + sum(c[f"tanh(dq/{s:g})"] * np.tanh(v[i] / s) for s in FRICTION_SCALES))
        err.append(pred + pin.rnea(plant, dp, q, v, a) - tau)
        ref.append(pin.rnea(plant, dp, q, v, a) - tau)
    rel = _rms(np.array(err)) / _rms(np.array(ref))
    assert np.all(rel < 0.15), rel
    # the parameters the planar motion cannot see are dropped, not fitted
    kept = {n for n, k in zip(names, comp.kept_) if k}
    assert "joint2.mz" in kept and "joint2.ixx" not in kept and "joint2.my" not in kept
    # nor twice: link 1's inertia about its joint and joint 1's rotor inertia are one column
    assert len(kept & {"joint1.iyy", "joint1.rotor inertia"}) == 1, kept


def test_an_actuator_gain_error_is_learned_as_a_gain_not_spread_over_the_inertias():
    """The plant delivers 0.85 and 0.9 of the command (nothing else differs): the residual is
    ``(g - 1) tau``, and the regressor's gain terms take it (the ridge shrinks the
    rigid-body correction, not the few per-joint terms), on another trajectory too."""
    robot = fditk.load_robot("planar_2r")
    gains = {"joint1": 0.85, "joint2": 0.9}
    fit = ct_log(robot, duration=4.0, seed=1, gains=gains)
    other = ct_log(robot, duration=4.0, seed=3, gains=gains)
    gen = fditk.MomentumResidual(robot, K)
    comp = ModelErrorCompensator(robot, K, terms="regressor")
    comp.fit([(comp.regressors(fit.t, fit.q, fit.dq, fit.tau),
               gen.run(fit.t, fit.q, fit.dq, fit.tau), fit.t > 5 / K)])
    learned = {n: comp.theta_[k, 0] for k, n in enumerate(comp.names_) if n.endswith(".gain")}
    for j, g in gains.items():
        assert abs(learned[f"{j}.gain"] - (g - 1.0)) < 0.005, learned
    r = gen.run(other.t, other.q, other.dq, other.tau)
    rc = r - comp.predict(comp.regressors(other.t, other.q, other.dq, other.tau))
    m = other.t > 5 / K
    assert np.all(_rms(rc[m]) < 0.05 * _rms(r[m]))


def test_detect_log_with_the_regressor_compensation(payload_logs):
    robot, fit, other = payload_logs
    plain = detect_log(robot, other, nominal=fit, gain=K, margin=1.5)
    res = detect_log(robot, other, nominal=fit, gain=K, margin=1.5, compensate="regressor")
    d = res.to_dict()
    assert d["compensated"] and d["compensation_kind"] == "regressor"
    assert res.compensation.shape == (len(res.compensation), robot.nv)
    # the thresholds set on the cross-fitted nominal residual: far below the payload's error
    for j in robot.joint_names:
        assert res.thresholds.values[j] < 0.2 * plain.thresholds.values[j], (
            res.thresholds.values, plain.thresholds.values)
    json.dumps(d, allow_nan=False)


def test_bad_compensation_options_name_the_option_and_its_choices(payload_logs):
    robot, fit, _ = payload_logs
    with pytest.raises(DetectionError, match=r"compensate must be True, False or 'table' or "
                                             r"'regressor'.*got 'regresor'"):
        detect_log(robot, fit, nominal_until=3.0, compensate="regresor")
    with pytest.raises(DetectionError, match=r"terms must be one of 'joint', 'regressor', got "
                                             r"'rigid'"):
        ModelErrorCompensator(robot, K, terms="rigid").regressors(fit.t, fit.q, fit.dq,
                                                                  fit.tau)
    with pytest.raises(DetectionError, match=r"extra: give terms among 'tau', 'dtau', 'drag' "
                                             r"with terms='regressor', got \('gain',\)"):
        ModelErrorCompensator(robot, K, terms="regressor", extra=("gain",)).fit([])
    with pytest.raises(DetectionError, match=r"extra: .* with terms='joint'"):
        ModelErrorCompensator(robot, K, extra=("tau",)).regressors(fit.t, fit.q, fit.dq,
                                                                   fit.tau)


def test_cli_compensate_regressor(tmp_path):
    log = ROOT / "examples" / "data" / "planar_2r_faults.csv"
    out = tmp_path / "d.json"
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "detect", str(log), "--robot",
                        "planar_2r", "--nominal-until", "10", "--compensate", "regressor",
                        "--json", str(out)], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    d = json.loads(out.read_text())
    assert d["compensation_kind"] == "regressor"
    assert [e["joints"] for e in d["events"]] == [["joint2"], ["joint1"]]
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "detect", str(log), "--robot",
                        "planar_2r", "--nominal-until", "10", "--compensate", "rigid"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2
    assert "--compensate: invalid choice: 'rigid'" in p.stderr and "'regressor'" in p.stderr
