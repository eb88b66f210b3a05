"""What changed at a detected event, and how much (issue 32): ``detect_log(identify=True)``
and ``fditk detect --identify`` on plants simulated here with Pinocchio's ``aba``
(:mod:`plants.switched`: computed-torque tracking with the nominal model, noisy q/dq, a
little viscous friction on every joint the model lacks throughout), 20 s at 1 kHz,
fault-free for the first 8 s (the thresholds' data), the plant's physics changed at a time
between 10 and 14 s.

Each change is detected within 0.1 s with no event before it; the identified effect is the
one the plant got, on its joint, its parameter within 20 % (a gain within 0.06); the event's
hypotheses are re-ranked so that the one the effect belongs to comes first.  A collision that
comes and goes is transient and not identified.
"""
import json
import subprocess
import sys

import numpy as np
import pytest

import fditk
from fditk.fdi import detect_log
from plants.switched import switched_log

slow = pytest.mark.slow
NOMINAL_UNTIL = 8.0
BASE_FV = 0.05


def _cylinder(m, r, h):
    ixx = m * (3 * r**2 + h**2) / 12
    return np.diag([ixx, ixx, m * r**2 / 2])


#: (robot, change time [s], plant change, effect, joint, {parameter: (true, tolerance)})
CASES = {
    "payload picked up (UR5)": (
        "ur5", 10.7, dict(payload=(3.0, [0.0, 0.0, 0.05], _cylinder(3.0, 0.04, 0.08))),
        "payload", None, {"mass": (3.0, 0.6)}),
    "viscous friction rise (Panda)": (
        "panda", 11.35, dict(friction={"panda_joint4": (0.0, 2.0)}),
        "viscous_friction", "panda_joint4", {"fv": (2.0, 0.4)}),
    "actuator down to 0.7 (xArm 7)": (
        "xarm7", 12.6, dict(gains={"joint2": 0.7}), "actuator_gain", "joint2",
        {"gain": (0.7, 0.06)}),
    "Coulomb rise (UR10)": (
        "ur10", 13.2, dict(friction={"elbow_joint": (5.0, 0.0)}), "coulomb_friction",
        "elbow_joint", {"fc": (5.0, 1.0)}),
    "torque offset on a wrist (UR5)": (
        "ur5", 13.8, dict(bias={"wrist_1_joint": 1.0}), "torque_bias", "wrist_1_joint",
        {"bias": (1.0, 0.2)}),
}


def _detect(robot_name, t_on, change, seed=3, duration=20.0):
    robot = fditk.load_robot(robot_name)
    log = switched_log(robot, t_on=t_on, seed=seed, duration=duration, base_fv=BASE_FV,
                       **change)
    return robot, log, detect_log(robot, log, nominal_until=NOMINAL_UNTIL, identify=True)


@slow
@pytest.mark.parametrize("case", list(CASES))
def test_the_change_at_the_event_is_named_and_sized(case):
    robot_name, t_on, change, effect, joint, params = CASES[case]
    _, _, res = _detect(robot_name, t_on, change)
    assert res.events, "the change was not detected"
    first = res.events[0]
    assert t_on <= first.detected <= t_on + 0.1, (first.start, first.detected, t_on)
    assert all(e.start >= t_on for e in res.events)
    assert first.persistence == "persistent"
    # every later event is the same change, or an event of its own that is persistent too
    assert all(e.persistence in ("continues", "persistent") for e in res.events[1:])
    assert first.identifiable, first.identifiable_reason
    top = first.identified[0]
    assert top["effect"] == effect, first.identified
    assert top["joints"] == ([joint] if joint else []), first.identified
    for p, (true, tol) in params.items():
        assert abs(top["parameters"][p] - true) <= tol, (p, top["parameters"], top["sd"])
        assert top["sd"][p] is not None and top["sd"][p] > 0
    assert 0.5 <= top["share"] <= 1.0
    # re-ranked hypotheses: the one the identified effect belongs to first
    best = first.hypotheses_identified[0]
    if joint is None:                          # a payload: a load on the last link
        assert best["kind"] == "collision" and best["effect"] == "payload", best
    else:
        assert best == {"kind": "actuator", "joint": joint, "share": top["share"],
                        "effect": effect}, best
    # the error falls: on the window, the identified change takes the residual back to the
    # nominal level (restarted at the event, so the first observer time constants are equal)
    # on the joints of the event
    w = (res.t >= first.window[0] + 0.1) & (res.t <= first.window[1])
    idx = [res.joints.index(j) for j in first.joints]
    ms = {k: np.sqrt(np.mean(x[:, idx] ** 2, axis=0)) for k, x in (
        ("before", res.r_momentum[w]), ("after", res.r_identified[w]),
        ("nominal", res.r_momentum[(res.t > 1.0) & (res.t < NOMINAL_UNTIL)]))}
    assert np.all(ms["after"] < 0.5 * ms["before"]), ms
    assert np.all(ms["after"] < 2.0 * ms["nominal"]), ms
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    ev = d["events"][0]
    assert ev["identified"][0]["effect"] == effect and ev["identifiable"] is True
    text = res.summary()
    assert "what changed at the events" in text
    if effect == "payload":
        assert f"{first.start:9.3f} s  payload picked up: " in text
        com = np.asarray(top["parameters"]["com"])
        assert np.linalg.norm(com - [0.0, 0.0, 0.05]) < 0.01, com


@slow
def test_a_collision_that_comes_and_goes_is_transient_not_a_change():
    """A 40 N push on the UR5's forearm for 0.3 s: detected, transient, nothing identified."""
    _, _, res = _detect("ur5", 100.0, dict(contact=("forearm_link", 12.3, 12.6,
                                                    [0.0, 0.0, 40.0])))
    assert res.events
    assert all(12.3 <= e.start <= 12.7 for e in res.events), [e.start for e in res.events]
    for e in res.events:
        assert e.persistence == "transient", (e.persistence, e.identified)
        assert not e.identified and e.identifiable is False
        assert "transient" in e.identifiable_reason
    assert "transient" in res.summary()


@slow
def test_a_contact_during_a_change_is_transient_and_leaves_the_change_whole():
    """A wrist offset from 10.5 s, a 40 N push on the forearm at 12.0-12.3 s: the push is
    transient, the offset's window runs past it to the log's end and is identified."""
    _, _, res = _detect("ur5", 10.5, dict(bias={"wrist_1_joint": 1.0},
                                          contact=("forearm_link", 12.0, 12.3,
                                                   [0.0, 0.0, 40.0])), duration=14.0)
    first = res.events[0]
    assert 10.5 <= first.detected <= 10.6 and first.persistence == "persistent"
    top = first.identified[0]
    assert top["effect"] == "torque_bias" and top["joints"] == ["wrist_1_joint"]
    assert abs(top["parameters"]["bias"] - 1.0) < 0.2
    assert first.window[1] == pytest.approx(res.t[-1])
    push = [e for e in res.events if 12.0 <= e.start <= 12.4]
    assert push and all(e.persistence == "transient" for e in push), \
        [(e.start, e.joints, e.persistence) for e in res.events]


@slow
def test_cli_identify_json(tmp_path):
    """``fditk detect LOG --identify --json``: the torque offset of a UR5 wrist, 12 s."""
    robot = fditk.load_robot("ur5")
    log = switched_log(robot, t_on=10.5, seed=4, duration=12.0, base_fv=BASE_FV,
                       bias={"wrist_1_joint": 1.0})
    cols = {"t": log.t}
    for i, j in enumerate(robot.joint_names):
        cols[f"q_{j}"], cols[f"dq_{j}"], cols[f"tau_{j}"] = log.q[:, i], log.dq[:, i], \
            log.tau[:, i]
    path = fditk.write_csv(tmp_path / "log.csv", cols)
    out = tmp_path / "ev.json"
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "detect", str(path), "--robot",
                        "ur5", "--nominal-until", "8", "--identify", "--json", str(out),
                        "--report", str(tmp_path / "rep")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "torque offset on wrist_1_joint: +1.0" in p.stdout or \
        "torque offset on wrist_1_joint: +0.9" in p.stdout, p.stdout
    d = json.loads(out.read_text())
    ev = d["events"][0]
    assert ev["persistence"] == "persistent" and ev["identifiable"] is True
    top = ev["identified"][0]
    assert top["effect"] == "torque_bias" and top["joints"] == ["wrist_1_joint"]
    assert abs(top["parameters"]["bias"] - 1.0) < 0.2
    assert set(top) == {"effect", "joints", "parameters", "sd", "share"}
    html = (tmp_path / "rep" / "report.html").read_text()
    assert "what changed" in html and (tmp_path / "rep" / "identified.png").is_file()
    # the keys detection always wrote are still there
    assert {"start", "end", "kind", "joints", "hypotheses", "named"} <= set(ev)


@slow
def test_change_tracker_online_converges_to_the_batch_identification():
    """Streaming in stretches of 250 samples from the event on (recursive least squares on
    the same regressors): the wrist offset is named after 0.25 s within 20 %, and at the
    log's end agrees with the batch identification."""
    from fditk.fdi.identify import ChangeTracker

    robot, log, res = _detect("ur5", 10.5, dict(bias={"wrist_1_joint": 1.0}), seed=4,
                              duration=13.0)
    ev = res.events[0]
    j = "wrist_1_joint"
    tr = ChangeTracker(robot, ev.start, [(n, j) for n in ("torque_bias", "actuator_gain",
                                                          "viscous_friction",
                                                          "coulomb_friction")]
                       + [("payload", None)], weights=1 / res.thresholds.array(robot.joint_names))
    early = None
    for a in range(0, log.t.size, 250):
        sl = slice(a, a + 250)
        tr.update(log.t[sl], log.q[sl], log.dq[sl], log.tau[sl])
        if early is None and tr.n >= 250:
            early = tr.estimates()[0]
    assert early["effect"] == "torque_bias" and early["joints"] == [j], early
    assert abs(early["parameters"]["bias"] - 1.0) < 0.2, early
    last = tr.estimates()[0]
    assert last["effect"] == "torque_bias"
    batch = ev.identified[0]["parameters"]["bias"]
    assert abs(last["parameters"]["bias"] - batch) < 0.05, (last, batch)
    assert tr.n == int(np.sum(log.t >= ev.start))


def test_change_tracker_refuses_effects_the_robot_has_not():
    from fditk.errors import EffectError
    from fditk.fdi.identify import ChangeTracker

    robot = fditk.load_robot("double_pendulum")
    with pytest.raises(EffectError, match="none is a candidate"):
        ChangeTracker(robot, 1.0, [("torque_bias", "no_such_joint")])


def test_identify_options_are_checked():
    """``quiet`` must be a number >= 0; the message names it."""
    from fditk.errors import DetectionError

    robot = fditk.load_robot("double_pendulum")
    t = np.arange(0, 3.0, 1e-3)
    q = 0.3 * np.sin(np.c_[t, 1.3 * t])
    dq = 0.3 * np.cos(np.c_[t, 1.3 * t]) * [1.0, 1.3]
    tau = np.ones_like(q)
    log = fditk.io.RobotLog(t, q, dq, tau, robot.joint_names)
    with pytest.raises(DetectionError, match="quiet"):
        detect_log(robot, log, nominal_until=2.0, identify=True, quiet=-1.0)
