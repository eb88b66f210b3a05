"""Fault detection and isolation: actuator faults, collisions, F/T sensor faults, non-concurrent
isolation logic (the lecture's 2R case), thresholds, metrics and the detect CLI."""
import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

import fditk
from fditk.errors import FditkError, NominalDataWarning
from fditk.fdi import (DetectionError, DetectionResult, detect_log, detection_report,
                       isolability_analysis)
from fditk.fdi.detector import FaultDetector
from fditk.fdi.isolability import (LECTURE_2R_SIGNATURES, IsolationLogic, isolation_matrix,
                                   signatures_from_gains, structural_analysis)
from fditk.fdi.metrics import score_detections
from fditk.fdi.thresholds import calibrate_thresholds, hysteresis
from fditk.model.contact import contact_jacobian, contact_point
from fditk.residuals.ftsensor import ForceSensorResidual
from fditk_models.faults import fault_log

ROBOTS = ["planar_2r", "ur5", "panda"]


class _PerRobot(dict):
    """Per robot, made when first asked for (each from its own seed, so the same data in
    any order): model, residual generator and thresholds from a separate fault-free log."""

    def __missing__(self, name):
        assert name in ROBOTS, name
        robot = fditk.load_robot(name)
        gen = fditk.MomentumResidual(robot, 50.0, method="trapezoid")
        nom, _ = fault_log(robot, [], duration=10.0, rng=100)
        r = gen.run(nom.t, nom.q, nom.dq, nom.tau)
        thr = calibrate_thresholds(nom.t, r, robot.joint_names)
        assert thr.suspicious == []
        self[name] = (robot, gen, thr, nom)
        return self[name]


@pytest.fixture(scope="module")
def setup():
    """Per robot: model, residual generator and thresholds from a separate fault-free log
    (a test of one robot makes only that robot's)."""
    return _PerRobot()


def _run(setup, name, faults, duration, rng):
    robot, gen, thr, _ = setup[name]
    sim, schedule = fault_log(robot, faults, duration=duration, rng=rng)
    r = gen.run(sim.t, sim.q, sim.dq, sim.tau)
    events = FaultDetector(robot, thr).detect(sim.t, r, sim.q)
    return sim, schedule, events, score_detections(events, schedule, sim.t[0], sim.t[-1])


def _gravity_joint(nom):
    return int(np.argmax(np.mean(np.abs(nom.tau), axis=0)))


@pytest.mark.parametrize("name", ROBOTS)
def test_actuator_faults_detected_within_50ms_and_isolated(setup, name):
    robot, gen, thr, nom = setup[name]
    j = robot.joint_names
    g = _gravity_joint(nom)
    other = 0 if g != 0 else 1
    sat = 0.5 * np.min(np.abs(nom.tau[:, g]))
    faults = [
        {"type": "total", "joint": j[g], "start": 1.0, "end": 1.5},
        {"type": "partial", "joint": j[g], "start": 2.5, "end": 3.0, "value": 0.5},
        {"type": "bias", "joint": j[other], "start": 4.0, "end": 4.5, "value": 2.0},
        {"type": "saturation", "joint": j[g], "start": 5.5, "end": 6.0, "value": sat},
        {"type": "intermittent", "joint": j[g], "start": 7.0, "end": 7.6, "period": 0.1},
        # concurrent faults on two joints (onsets apart, overlapping in time)
        {"type": "total", "joint": j[g], "start": 8.5, "end": 9.5},
        {"type": "bias", "joint": j[other], "start": 8.8, "end": 9.6, "value": -2.0},
    ]
    sim, schedule, events, s = _run(setup, name, faults, 11.0, rng=100)
    for rec in s["faults"]:
        f = rec["fault"]
        assert rec["detected"], (f, events)
        assert rec["delay"] <= 0.05, (f, rec["delay"])
        assert rec["isolated"], (f, rec["event"])
    assert s["false_alarms"] == 0, s["false_alarm_events"]
    # a lost actuator torque shows as a residual of opposite sign to the command
    ev = s["faults"][0]["event"]
    k = np.argmin(np.abs(sim.t - 1.25))
    assert np.sign(ev["peak"][j[g]]) == -np.sign(sim.tau[k, g])


COLLISIONS = {"planar_2r": ["link2"], "ur5": ["upper_arm_link", "forearm_link"],
              "panda": ["panda_link3", "panda_link4", "panda_link5"]}


@pytest.mark.parametrize("name", ROBOTS)
def test_collisions_named_with_link_and_force(setup, name):
    F = np.array([18.0, -12.0, 15.0]) if name != "planar_2r" else np.array([25.0, 0.0, -20.0])
    for k, link in enumerate(COLLISIONS[name]):
        faults = [{"type": "collision", "link": link, "start": 1.0, "end": 1.3, "value": F}]
        sim, schedule, events, s = _run(setup, name, faults, 2.0, rng=200 + k)
        (rec,) = s["faults"]
        assert rec["detected"] and rec["delay"] <= 0.05, (link, events)
        ev = rec["event"]
        assert ev["kind"] == "collision" and ev["link"] == link, (link, ev)
        assert s["false_alarms"] == 0
        # force estimated at the assumed contact point (the link's centre of mass): the
        # part the joint torques determine (J^T F) within 10 %, all of it where J is
        # well conditioned
        robot, _, thr, _ = setup[name]
        est = np.array(ev["force"])
        k = np.searchsorted(sim.t, ev["peak_time"])
        J = np.array(contact_jacobian(robot, link)(sim.q_true[k]))
        assert np.linalg.norm(J.T @ (est - F)) < 0.1 * np.linalg.norm(J.T @ F), (link, est)
        sv = np.linalg.svd(J, compute_uv=False)
        if name != "planar_2r" and sv[-1] > 0.2 * sv[0]:
            assert np.linalg.norm(est - F) < 0.15 * np.linalg.norm(F), (link, est)


@pytest.mark.parametrize("name", ["planar_2r", pytest.param("ur5", marks=pytest.mark.slow),
                                  pytest.param("panda", marks=pytest.mark.slow)])
def test_no_false_alarm_in_a_minute_of_nominal_data(setup, name):
    robot, gen, thr, _ = setup[name]
    sim, _ = fault_log(robot, [], duration=60.0, rng=300)
    r = gen.run(sim.t, sim.q, sim.dq, sim.tau)
    events = FaultDetector(robot, thr).detect(sim.t, r, sim.q)
    s = score_detections(events, [], sim.t[0], sim.t[-1])
    assert s["false_alarms"] == 0, events
    assert s["nominal_hours"] == pytest.approx(60.0 / 3600, rel=1e-3)


def test_nominal_segment_with_a_fault_is_flagged(setup):
    robot, gen, _, _ = setup["ur5"]
    j = robot.joint_names
    sim, _ = fault_log(robot, [{"type": "bias", "joint": j[2], "start": 3.0, "end": 4.0,
                                "value": 2.0}], duration=8.0, rng=5)
    r = gen.run(sim.t, sim.q, sim.dq, sim.tau)
    with pytest.warns(NominalDataWarning, match="elbow_joint.*does not look fault-free|"
                      "does not look fault-free.*elbow_joint"):
        thr = calibrate_thresholds(sim.t, r, j)
    assert any(s["joint"] == "elbow_joint" and 2.9 <= s["start"] <= 4.0 for s in thr.suspicious)
    # a clean segment of the same log is not flagged
    with warnings.catch_warnings():
        warnings.simplefilter("error", NominalDataWarning)
        calibrate_thresholds(sim.t[sim.t < 2.9], r[sim.t < 2.9], j)


def test_hysteresis_t_set_t_reset():
    t = np.arange(0, 1, 1e-3)
    above = (t > 0.2) & (t < 0.5)
    above[(t > 0.3) & (t < 0.31)] = False          # 10 ms dip: shorter than T_reset
    above[(t > 0.7) & (t < 0.715)] = True           # 15 ms blip: shorter than T_set
    state, onsets = hysteresis(t, above, t_set=0.02, t_reset=0.03)
    assert len(onsets) == 1
    k0, kd = onsets[0]
    assert t[k0] == pytest.approx(0.201) and t[kd] == pytest.approx(0.221)
    assert state[(t > 0.222) & (t < 0.5)].all()
    assert not state[t > 0.531].any() and state[np.searchsorted(t, 0.528)]


def test_metrics_by_hand():
    class E:
        def __init__(self, start, detected, kind, joints, link=None):
            self.d = {"start": start, "end": start + 0.1, "detected": detected, "kind": kind,
                      "joints": joints, "link": link}

        def to_dict(self):
            return self.d

    sched = [{"type": "bias", "joints": ["a"], "start": 1.0, "end": 2.0},
             {"type": "collision", "link": "L", "joints": ["a", "b"], "start": 5.0, "end": 5.2},
             {"type": "total", "joints": ["b"], "start": 8.0, "end": 9.0}]
    events = [E(1.0, 1.03, "actuator", ["a"]), E(5.0, 5.02, "collision", ["a", "b"], "M"),
              E(12.0, 12.02, "actuator", ["b"])]
    s = score_detections(events, sched, 0.0, 3600.0)
    assert [r["detected"] for r in s["faults"]] == [True, True, False]
    assert s["faults"][0]["delay"] == pytest.approx(0.03)
    assert s["missed"] == 1 and s["false_alarms"] == 1
    assert s["isolation_correct"] == 1 and s["isolation_incorrect"] == 1
    hours = (3600.0 - (1.5 + 0.7 + 1.5)) / 3600.0
    assert s["false_alarms_per_hour"] == pytest.approx(1 / hours)


# ----------------------------------------------------------------- lecture: F/T and isolation

def test_lecture_isolation_matrix():
    m = isolation_matrix(LECTURE_2R_SIGNATURES)
    # the seed's isolation matrix: rows r1 = (r11 r12), columns r2 = (r21 r22)
    expected = {
        ((1, 0), (1, 1)): "f_tau1", ((0, 1), (1, 1)): "f_tau2",
        ((1, 1), (1, 1)): "NC", ((1, 1), (1, 0)): "f_Fx", ((1, 1), (0, 1)): "f_Fy",
        ((0, 0), (0, 0)): "no fault"}
    for r1 in ((1, 0), (0, 1), (1, 1), (0, 0)):
        for r2 in ((1, 1), (1, 0), (0, 1), (0, 0)):
            assert m[r1 + r2] == expected.get((r1, r2), "NA"), (r1, r2)
    sa = structural_analysis(LECTURE_2R_SIGNATURES)
    assert all(sa["detectable"].values()) and all(sa["isolable"].values())
    assert sa["concurrent_isolable"] is False       # 4 faults > 2 dofs
    acts = {"f_tau1": (1, 0), "f_tau2": (0, 1)}
    assert structural_analysis(acts)["concurrent_isolable"] is True


@pytest.fixture(scope="module")
def lecture_ft():
    from fditk_models.excitation import inverse_dynamics

    robot = fditk.load_robot("planar_2r")
    t = np.arange(0.0, 14.0, 1e-3)
    n = t.size
    # q2 tracks a sinusoid of amplitude pi/8 (the lecture's), away from q2 = 0
    qr = np.column_stack([-1.2 + 0.3 * np.sin(0.5 * t), 0.8 + np.pi / 8 * np.sin(t)])
    dqr = np.column_stack([0.15 * np.cos(0.5 * t), np.pi / 8 * np.cos(t)])
    ddq = np.column_stack([-0.075 * np.sin(0.5 * t), -np.pi / 8 * np.sin(t)])
    ff = inverse_dynamics(robot, qr, dqr, ddq)
    add = np.zeros((n, 2))
    add[(t >= 2) & (t < 4), 0] = 1.0                 # f_tau1
    add[(t >= 5) & (t < 7), 1] = 1.0                 # f_tau2
    fF = np.zeros((n, 2))
    fF[(t >= 8) & (t < 10), 0] = 3.0                 # f_Fx
    fF[(t >= 11) & (t < 13), 1] = 3.0                # f_Fy
    sim = fditk.simulate(robot, t, q_ref=qr, dq_ref=dqr, tau_ff=ff, kp=400, kd=40,
                         tau_add=add, noise_dq=2e-4, rng=0)
    # no contact (as in the lecture's Pendubot experiment): the sensor reads -f_F
    ft = ForceSensorResidual(robot, "tip", axes=(0, 2), gain=50.0, method="trapezoid")
    rM, rF = ft.run(sim.t, sim.q, sim.dq, sim.tau, -fF)
    return robot, ft, sim, rM, rF, fF


def test_ft_residual_decoupled_and_modulated_by_sin_q2(lecture_ft):
    robot, ft, sim, rM, rF, fF = lecture_ft
    from fditk_models.planar_2r import PARAMS

    n = sim.t.size
    det = np.array(ft.det.map(n)(sim.q.T)).ravel()
    # det J = l1 l2 sin q2 for the planar 2R robot
    np.testing.assert_allclose(np.abs(det), PARAMS["l1"] * PARAMS["l2"] * np.abs(np.sin(sim.q[:, 1])),
                               rtol=1e-9)
    m = (sim.t > 8.3) & (sim.t < 10)
    ratio = rF[m, 0] / (det[m] * fF[m, 0])
    assert np.all(np.abs(ratio - 1) < 0.1)                # r_Fx -> det(J) f_Fx
    # decoupled: the other component stays at its fault-free (noise) level
    quiet = sim.t < 1.8
    assert np.abs(rF[m, 1]).max() < 1.5 * np.abs(rF[quiet, 1]).max() + 1e-3
    m2 = (sim.t > 11.3) & (sim.t < 13)
    assert np.all(np.abs(rF[m2, 1] / (det[m2] * fF[m2, 1]) - 1) < 0.1)
    assert np.abs(rF[m2, 0]).max() < 1.5 * np.abs(rF[quiet, 0]).max() + 1e-3
    # the momentum residual sees the sensor fault as J^T f_F
    J = np.array(ft.J.map(n)(sim.q.T)).reshape(2, n, 2).transpose(1, 0, 2)
    pred = np.einsum("kij,ki->kj", J, fF)
    np.testing.assert_allclose(rM[m], pred[m], atol=0.05 * np.abs(pred[m]).max())
    # and the actuator faults reach the momentum residual decoupled
    ma = (sim.t > 2.3) & (sim.t < 4)
    noise = np.abs(rM[quiet]).max(axis=0)
    assert np.abs(rM[ma, 0] - 1.0).max() < 1.5 * noise[0] + 1e-3
    assert np.abs(rM[ma, 1]).max() < 1.5 * noise[1] + 1e-3


def test_lecture_four_fault_sequence_isolated(lecture_ft):
    robot, ft, sim, rM, rF, fF = lecture_ft
    t = sim.t
    R = np.hstack([rM, rF])
    nominal = t < 1.8
    thr = 3.0 * np.abs(R[nominal]).max(axis=0) + 1e-3
    labels, segments = IsolationLogic(LECTURE_2R_SIGNATURES, thr).run(t, R)
    labels = np.array(labels)
    for (a, b), f in zip([(2, 4), (5, 7), (8, 10), (11, 13)], ["f_tau1", "f_tau2", "f_Fx", "f_Fy"]):
        w = (t > a + 0.1) & (t < b)
        assert np.mean(labels[w] == f) > 0.8, (f, np.unique(labels[w], return_counts=True))
        # never a wrong fault, at most transient NA/NC
        assert set(labels[w]) <= {f, "NA", "NC", "no fault"}
    assert np.all(labels[t < 1.9] == "no fault")
    # the time sequence of isolated faults is the lecture's
    seq = [lab for a, b, lab in segments if lab.startswith("f_") and b - a > 0.2]
    seq = [lab for k, lab in enumerate(seq) if k == 0 or lab != seq[k - 1]]
    assert seq == ["f_tau1", "f_tau2", "f_Fx", "f_Fy"]


def test_signatures_from_gains_reproduce_the_table(lecture_ft):
    """The incidence table computed from the generators' gains at generic states."""
    robot, ft, sim, *_ = lecture_ft

    def gains(kind, i):
        def g(q):
            J = np.array(ft.J(q))
            A = np.linalg.det(J.T) * np.linalg.inv(J.T)        # adj(J^T)
            if kind == "tau":
                e = np.eye(2)[i]
                return np.concatenate([e, A @ e])
            fe = np.eye(2)[i]
            return np.concatenate([J.T @ fe, np.linalg.det(J) * fe])
        return g

    states = [sim.q[k] for k in (100, 4000, 9000)]
    sig = signatures_from_gains({"f_tau1": gains("tau", 0), "f_tau2": gains("tau", 1),
                                 "f_Fx": gains("F", 0), "f_Fy": gains("F", 1)}, states)
    assert sig == LECTURE_2R_SIGNATURES


# ------------------------------------------------------------------------------------- CLI

def _fditk(*args):
    return subprocess.run([sys.executable, "-m", "fditk.cli", *map(str, args)],
                          capture_output=True, text=True)


@pytest.fixture(scope="module")
def ur5_fault_log(setup, tmp_path_factory):
    """A UR5 log, fault-free up to 4 s, then an elbow bias and a collision on the forearm."""
    robot, _, _, _ = setup["ur5"]
    j = robot.joint_names
    faults = [{"type": "bias", "joint": j[2], "start": 4.0, "end": 5.0, "value": 3.0},
              {"type": "collision", "link": "forearm_link", "start": 6.0, "end": 6.3,
               "value": [20.0, 10.0, -15.0]}]
    sim, _ = fault_log(robot, faults, duration=8.0, rng=1)
    log = tmp_path_factory.mktemp("ur5") / "log.csv"
    sim.save(log)
    return robot, sim, log


@pytest.fixture(scope="module")
def ur5_detection(ur5_fault_log):
    robot, sim, log = ur5_fault_log
    return detect_log(robot, str(log), nominal_until=3.5)


EXPECTED_EVENTS = [("actuator", ["elbow_joint"], None),
                   ("collision", ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"],
                    "forearm_link")]


def test_cli_detect(tmp_path, ur5_fault_log, ur5_detection):
    robot, _, log = ur5_fault_log
    j = robot.joint_names
    js, rep = tmp_path / "ev.json", tmp_path / "rep"
    p = _fditk("detect", log, "--robot", "ur5", "--nominal-until", 3.5, "--json", js,
               "--report", rep)
    assert p.returncode == 0, p.stderr
    d = json.loads(js.read_text())
    assert set(d["thresholds"]) == set(j)
    kinds = [(e["kind"], e["joints"], e["link"]) for e in d["events"]]
    assert kinds == EXPECTED_EVENTS
    for e in d["events"]:
        assert {"start", "end", "kind", "joints", "link", "peak"} <= set(e)
        assert set(e["peak"]) == set(e["joints"])
    assert (rep / "report.html").is_file() and (rep / "detection.png").is_file()
    assert "forearm_link" in (rep / "report.html").read_text()
    # the JSON is the library result's to_dict, plus where the report went
    assert d.pop("report") == str(rep / "report.html")
    assert d == json.loads(json.dumps(ur5_detection.to_dict()))
    assert d["method"] == "trapezoid" and d["gain"] == 50.0
    # and it prints the result's summary
    assert ur5_detection.summary() in p.stdout
    # thresholds from a segment with a fault in it: a warning, in text and JSON
    p = _fditk("detect", log, "--robot", "ur5", "--nominal-until", 5.5, "--json", js, "--force")
    assert p.returncode == 0 and "does not look fault-free" in p.stdout
    assert "Traceback" not in p.stderr
    assert json.loads(js.read_text())["suspicious_nominal"]
    # bad input (more in test_io_cli.py::test_main_exit_codes)
    p = _fditk("detect", log, "--robot", "ur5", "--nominal-until", -1)
    assert p.returncode == 2 and "samples" in p.stderr and "Traceback" not in p.stderr


def test_detection_result_summary_and_dict(ur5_fault_log, ur5_detection):
    robot, sim, _ = ur5_fault_log
    res = ur5_detection
    assert isinstance(res, DetectionResult)
    assert [(e.kind, e.joints, e.link) for e in res.events] == EXPECTED_EVENTS
    text = res.summary()
    lines = text.splitlines()
    ev_lines = [ln for ln in lines if " joints " in ln]
    assert len(ev_lines) == 2
    assert "actuator" in ev_lines[0] and "elbow_joint" in ev_lines[0]
    assert "collision" in ev_lines[1] and "on forearm_link" in ev_lines[1]
    assert "trapezoid" in lines[0] and "T_set 0.02 s" in lines[0]
    d = res.to_dict()
    json.dumps(d, allow_nan=False)                      # strict JSON
    # what the thresholds are made of: the log's first 3.5 s (3501 samples at 1 ms)
    assert d["nominal"] == {"log": None, "until": 3.5, "samples": int(np.sum(sim.t <= 3.5)),
                            "rule": "peak", "margin": 1.5, "q": None, "floor": 1e-6,
                            "resolution": 1e-3, "startup": 0.1, "collision_factor": None}
    assert d["nominal"]["samples"] == 3501
    # on noisy data the noise sets every threshold, not the actuator-resolution floor
    parts = d["thresholds_made_of"]
    assert {p["set_by"] for p in parts.values()} == {"data"}
    for j, p in parts.items():
        assert p["threshold"] == d["thresholds"][j] == p["from_data"] > p["floor"]
        # 1e-3 x the joint's peak torque after the observer's start-up (5/K = 0.1 s)
        m = (sim.t >= 0.1) & (sim.t <= 3.5)
        i = robot.joint_names.index(j)
        assert p["floor"] == pytest.approx(max(1e-6, 1e-3 * np.abs(sim.tau[m, i]).max()))
    assert d["thresholds_nominal_model"] is None        # the UR5 model has no effects
    # no event inside the nominal segment; events ordered in time
    assert all(e.start > 3.5 for e in res.events)
    assert [e.start for e in res.events] == sorted(e.start for e in res.events)


def _axes_fraction(ax, *ys):
    """Where the heights ``ys`` [data] sit on ``ax``, as fractions of its height (0 bottom,
    1 top), through the axis scale (linear or symlog)."""
    ax.get_ylim()                                        # settles autoscaled limits
    to_axes = ax.transData + ax.transAxes.inverted()
    return [float(to_axes.transform((0.0, y))[1]) for y in ys]


def test_detection_result_plot(ur5_detection):
    from matplotlib.figure import Figure

    res = ur5_detection
    nv = len(res.joints)
    axes = list(Figure().subplots(nv, 1, squeeze=False)[:, 0])
    artists = res.plot(axes)
    lines = [a for a in artists if getattr(a, "get_linestyle", lambda: "")() == "-"]
    assert len(lines) == nv
    for i, ln in enumerate(lines):
        np.testing.assert_array_equal(ln.get_ydata(), res.r[:, i])
    dashed = [a for a in artists if getattr(a, "get_linestyle", lambda: "")() == "--"]
    assert len(dashed) == 2 * nv
    assert sorted(abs(float(a.get_ydata()[0])) for a in dashed[:2]) == \
        [res.thresholds.values[res.joints[0]]] * 2
    spans = [a for a in artists if a not in lines and a not in dashed]
    # one span per joint of each event: 1 (actuator) + 3 (collision)
    assert len(spans) == sum(len(e.joints) for e in res.events) == 4
    # the span's extent in data coordinates (a Rectangle or a Polygon, by matplotlib version)
    box = spans[-1].get_path().get_extents(spans[-1].get_patch_transform())
    x0, x1 = box.x0, box.x1
    assert (x0, x1) == pytest.approx((res.events[-1].start, res.events[-1].end))
    # each threshold is visible: +-threshold inside the axis and apart by at least a tenth
    # of its height (a 0.03 N m threshold on a +-60 N m linear axis is 0.05 % apart), the
    # axis symlog (linear within +-threshold) where the residual dwarfs the threshold
    big = 0
    for i, a in enumerate(axes):
        thr = res.thresholds.values[res.joints[i]]
        y_lo, y_hi = _axes_fraction(a, -thr, thr)
        assert 0.0 <= y_lo < y_hi <= 1.0 and y_hi - y_lo > 0.1, (res.joints[i], y_lo, y_hi)
        if np.abs(res.r[:, i]).max() > 20 * thr:
            big += 1
            assert a.get_yscale() == "symlog", res.joints[i]
            assert a.yaxis.get_transform().linthresh == pytest.approx(thr)
            lo, hi = a.get_ylim()
            assert lo <= res.r[:, i].min() and res.r[:, i].max() <= hi   # the whole residual
    assert big >= 1                 # the fixture's faults dwarf some threshold
    # all joints on one axes: one span per event
    ax = Figure().subplots()
    artists = res.plot(ax)
    assert len(artists) == 3 * nv + len(res.events)
    thr = min(res.thresholds.values.values())
    y_lo, y_hi = _axes_fraction(ax, -thr, thr)
    assert 0.0 <= y_lo < y_hi <= 1.0 and y_hi - y_lo > 0.1
    with pytest.raises(DetectionError, match="one per joint"):
        res.plot(axes[:2])


def test_detect_log_errors_and_bare_model(tmp_path, setup):
    robot, _, _, nom = setup["planar_2r"]
    with pytest.raises(DetectionError, match="exactly one of nominal_until .* and nominal"):
        detect_log(robot, nom)
    with pytest.raises(DetectionError, match="exactly one of"):
        detect_log(robot, nom, nominal=nom, nominal_until=1.0)
    with pytest.raises(DetectionError, match=r"nominal_until=-1: only 0 samples") as exc:
        detect_log(robot, nom, nominal_until=-1)
    assert isinstance(exc.value, FditkError) and isinstance(exc.value, ValueError)
    with pytest.raises(DetectionError, match="rule must be 'peak' or 'quantile'"):
        calibrate_thresholds(nom.t, np.zeros((nom.t.size, 2)), robot.joint_names, rule="max")
    with pytest.raises(DetectionError, match="margin=0: must be a finite number > 0"):
        calibrate_thresholds(nom.t, np.zeros((nom.t.size, 2)), robot.joint_names, margin=0)
    # a model with an effect the data lacks: the bare model's thresholds are the ones a
    # detection with the bare robot sets on the same data
    from fditk.model.effects import CoulombFriction

    nom_path = tmp_path / "nom.csv"
    nom.save(nom_path)
    rich = robot.with_effects(CoulombFriction("joint2", fc=0.4))
    with pytest.warns(NominalDataWarning, match="joint2") as rec:
        # the friction the data lacks shows in the residual as a fault would
        res = detect_log(rich, nom, nominal=nom_path, rule="quantile", collision_factor=3.0)
    assert rec[0].filename == __file__                  # warned at the caller
    bare = detect_log(robot, nom, nominal=nom_path, rule="quantile")
    assert res.thresholds_nominal.values == bare.thresholds.values
    assert res.thresholds.values["joint2"] > bare.thresholds.values["joint2"]
    d = res.to_dict()
    assert d["thresholds_nominal_model"] == bare.thresholds.values
    assert d["nominal"]["log"] == str(nom_path) and d["nominal"]["until"] is None
    assert d["nominal"]["q"] == 0.999 and d["collision_thresholds"]["joint1"] == \
        pytest.approx(3.0 * d["thresholds"]["joint1"])
    assert "nominal model" in res.summary() and "lowered by" in res.summary()
    html = detection_report(res, tmp_path / "rep").read_text()
    assert "what the model&#x27;s effects bought" in html and "data:image/png" in html


def test_contact_jacobian_matches_pinocchio():
    """J_c of a point on a link against Pinocchio's numeric frame Jacobian."""
    import pinocchio as pin

    from fditk.errors import RobotModelError

    for name, link in (("ur5", "forearm_link"), ("panda", "panda_link4")):
        robot = fditk.load_robot(name)
        m = robot.model
        data = m.createData()
        fid = m.getFrameId(link)
        rng = np.random.default_rng(3)
        p_com = contact_point(robot, link)
        assert np.linalg.norm(p_com) > 0              # the centre of mass, not the origin
        for point in (None, np.array([0.05, -0.02, 0.1])):
            fn = contact_jacobian(robot, link, point)
            p = p_com if point is None else point
            for _ in range(3):
                q = robot.random_state(rng)[0]
                qp = robot.configuration(q)
                J6 = pin.computeFrameJacobian(m, data, qp, fid, pin.LOCAL_WORLD_ALIGNED)
                R = data.oMf[fid].rotation
                ref = J6[:3] - pin.skew(R @ p) @ J6[3:]
                np.testing.assert_allclose(np.array(fn(q)), ref, atol=1e-10)
    with pytest.raises(RobotModelError, match="no link 'nosuch'"):
        contact_jacobian(robot, "nosuch")


def test_cli_isolability(tmp_path):
    js = tmp_path / "iso.json"
    p = _fditk("isolability", "--robot", "planar_2r", "--ft-sensor", "tip", "--json", js)
    assert p.returncode == 0, p.stderr
    d = json.loads(js.read_text())
    sig = {k: tuple(v) for k, v in d["signatures"].items()}
    # the lecture's table is the actuator and sensor rows
    assert sig["actuator@joint1"] == LECTURE_2R_SIGNATURES["f_tau1"]
    assert sig["actuator@joint2"] == LECTURE_2R_SIGNATURES["f_tau2"]
    assert sig["sensor@x"] == LECTURE_2R_SIGNATURES["f_Fx"]
    assert sig["sensor@z"] == LECTURE_2R_SIGNATURES["f_Fy"]
    # a contact on link 1 torques joint 1 only: it looks like an actuator fault on joint 1
    assert d["isolable"]["actuator@joint1"] is False and d["isolable"]["collision@link2"] is True
    assert "actuator@joint1" in p.stdout and "not isolable from collision@link1" in p.stdout
    # the JSON and the text are the library result's
    res = isolability_analysis(fditk.load_robot("planar_2r"), "tip", (0, 2))
    assert d == json.loads(json.dumps(res.to_dict()))
    assert res.summary() in p.stdout
    assert d["not_isolable_from"]["actuator@joint1"] == ["collision@link1"]
    with pytest.raises(DetectionError, match=r"ft_axes=\(0,\).*one world force axis"):
        isolability_analysis(fditk.load_robot("planar_2r"), "tip", (0,))


def test_fdi_all_names_exist():
    import fditk.fdi

    for name in fditk.fdi.__all__:
        assert hasattr(fditk.fdi, name), name
    assert len(set(fditk.fdi.__all__)) == len(fditk.fdi.__all__)


def test_two_threshold_levels(setup):
    robot, gen, _, nom = setup["ur5"]
    j = robot.joint_names
    r = gen.run(nom.t, nom.q, nom.dq, nom.tau)
    thr = calibrate_thresholds(nom.t, r, j, collision_factor=4.0)
    assert thr.collision["elbow_joint"] == pytest.approx(4.0 * thr.values["elbow_joint"])
    small = 3.0 * thr.values["elbow_joint"] * 0.9
    big = 6.0 * thr.values["elbow_joint"]
    faults = [{"type": "bias", "joint": j[2], "start": 1.0, "end": 1.5, "value": small},
              {"type": "bias", "joint": j[2], "start": 2.5, "end": 3.0, "value": big}]
    sim, _ = fault_log(robot, faults, duration=3.5, rng=100)
    events = FaultDetector(robot, thr).detect(sim.t, gen.run(sim.t, sim.q, sim.dq, sim.tau),
                                              sim.q)
    assert [e.level for e in events] == ["contact", "collision"]
