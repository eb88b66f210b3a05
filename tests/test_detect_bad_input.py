"""Nothing lost, nothing silent: what ``fditk detect`` refuses, and the lecture's example.

Issue 13: a nominal window past the log's end or too short to calibrate, and every
detection parameter outside its range (``t_set``, ``t_reset``, ``margin``,
``collision_factor``, ``q``, ``resolution``, NaN anywhere) is a
:class:`fditk.errors.DetectionError` naming the parameter, the value and what would work,
through the Python API and, through the CLI, exit code 2 with the flag's spelling, no
traceback and every input file unchanged.  The lecture's noise-free 2R example
(joint 2 loses its torque from 12 s, joint 1 from 15 s) gives exactly those two actuator
faults: the thresholds' floor (the actuators' torque resolution) covers the residual's
own discretisation error, which grows once a fault changes the motion.
"""
import hashlib
import json
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import fditk
from fditk.errors import DetectionError, FditkError, LogFormatError, NominalDataWarning
from fditk.fdi import FaultDetector, calibrate_thresholds, detect_log, hysteresis
from fditk.io import read_robot_log

LECTURE_LOG = Path(__file__).resolve().parents[1] / "examples" / "data" / "planar_2r_faults.csv"
DT = 2e-3                                   # the lecture log's sampling, s
T_SET = 0.02                                # detect_log's default


@pytest.fixture(scope="module")
def robot():
    return fditk.load_robot("planar_2r")


@pytest.fixture(scope="module")
def lecture(robot):
    return read_robot_log(LECTURE_LOG, robot.joint_names)


def _columns(path=LECTURE_LOG):
    with open(path) as f:
        header = f.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


def _cut(path, t0, t1, *, scale_q=1.0, tau_offset=None):
    """The lecture log between ``t0`` and ``t1`` [s], written with fditk.write_csv."""
    header, data = _columns()
    m = (data[:, 0] >= t0 - 1e-9) & (data[:, 0] <= t1 + 1e-9)
    cols = {h: data[m, i].copy() for i, h in enumerate(header)}
    for h in header:
        if h.startswith(("q_", "dq_")):
            cols[h] *= scale_q
    for j, off in (tau_offset or {}).items():
        cols[f"tau_{j}"] += off
    fditk.write_csv(path, cols)
    return path


def _events(res):
    return [(e.kind, e.joints, e.link) for e in res.events]


def _sha(paths):
    return {str(p): hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in paths}


def _fditk(*args):
    return subprocess.run([sys.executable, "-m", "fditk.cli", *map(str, args)],
                          capture_output=True, text=True)


# ------------------------------------------------------- the lecture's example, exactly
def _assert_lecture_events(events, expected):
    assert [(e.kind, e.joints, e.link) for e in events] == \
        [("actuator", [j], None) for j, _ in expected], events
    for e, (_, t_fault) in zip(events, expected):
        # the first sample after the onset exceeds the threshold, declared T_set later
        assert t_fault <= e.start <= t_fault + DT + 1e-9, (e.start, t_fault)
        assert e.detected <= e.start + T_SET + DT + 1e-9


def test_lecture_example_gives_exactly_its_two_faults(robot, lecture):
    res = detect_log(robot, lecture, nominal_until=10)
    _assert_lecture_events(res.events, [("joint2", 12.0), ("joint1", 15.0)])
    # noise-free data: margin x peak is ~1e-5 N m, the floor (1e-3 x each joint's peak
    # fault-free torque, the actuators' torque resolution) sets the thresholds
    m = (lecture.t >= 0.1) & (lecture.t <= 10)          # after the start-up 5/K = 0.1 s
    peak_tau = np.abs(lecture.tau[m]).max(axis=0)
    for i, j in enumerate(robot.joint_names):
        made = res.thresholds.made_of()[j]
        assert made["from_data"] < 2e-5
        assert made["set_by"] == "floor"
        assert made["threshold"] == pytest.approx(1e-3 * peak_tau[i], rel=1e-12)
    # the floor is far below the faults: the missing torque is ~ the commanded torque
    assert res.thresholds.values["joint2"] < 0.01 * np.abs(lecture.tau[(lecture.t > 12) &
                                                                        (lecture.t < 15), 1]).max()


def test_without_the_floor_the_discretisation_error_is_detected(robot, lecture):
    """The cause: after joint 2 fails, the trapezoid residual's own error on joint 1 grows
    far above what the fault-free phase showed (a collision and early joint-1 events)."""
    res = detect_log(robot, lecture, nominal_until=10, resolution=0.0)
    kinds = _events(res)
    assert ("collision", ["joint1", "joint2"], "link2") in kinds
    early = [e for e in res.events if "joint1" in e.joints and e.start < 15.0]
    assert early
    r1 = np.abs(res.r[(lecture.t > 12.1) & (lecture.t < 15.0), 0]).max()
    r1_nominal = np.abs(res.r[lecture.t <= 10, 0]).max()
    assert r1 > 10 * r1_nominal                       # 1.4e-4 against 5.6e-6 N m
    # ... and still a tenth of the floor, 1e-3 x joint 1's peak fault-free torque
    assert r1 < 0.1 * 1e-3 * np.abs(lecture.tau[lecture.t <= 10, 0]).max()


def test_lecture_cut_10_to_14_s(robot, tmp_path):
    cut = _cut(tmp_path / "cut.csv", 10.0, 14.0)
    for until in (10.5, 11.5, 11.9):
        res = detect_log(robot, str(cut), nominal_until=until)
        _assert_lecture_events(res.events, [("joint2", 12.0)])
    # and with a separate fault-free log (the lecture log's first 10 s)
    nom = _cut(tmp_path / "nominal.csv", 0.0, 10.0)
    res = detect_log(robot, str(cut), nominal=str(nom))
    _assert_lecture_events(res.events, [("joint2", 12.0)])


def test_cli_lecture_example(tmp_path):
    log = tmp_path / "planar_2r_faults.csv"
    shutil.copy(LECTURE_LOG, log)
    before = _sha([log, LECTURE_LOG])
    js = tmp_path / "ev.json"
    rep = tmp_path / "rep"
    p = _fditk("detect", log, "--robot", "planar_2r", "--nominal-until", 10, "--json", js,
               "--report", rep)
    assert p.returncode == 0, p.stderr
    html = (rep / "report.html").read_text()
    assert "what the thresholds are made of" in html and "torque resolution" in html
    d = json.loads(js.read_text())
    assert [(e["kind"], e["joints"], e["link"]) for e in d["events"]] == \
        [("actuator", ["joint2"], None), ("actuator", ["joint1"], None)]
    assert [round(e["start"], 2) for e in d["events"]] == [12.0, 15.0]
    # what the thresholds are made of, per joint, in the JSON and the summary
    for j in ("joint1", "joint2"):
        made = d["thresholds_made_of"][j]
        assert made["set_by"] == "floor" and made["threshold"] == d["thresholds"][j]
        assert "torque resolution" in made["why"] and "discretisation" in made["why"]
    assert d["nominal"]["resolution"] == 1e-3 and d["nominal"]["startup"] == pytest.approx(0.1)
    assert "set by" in p.stdout and "floor on joint1: " in p.stdout and "floor on joint2: " in p.stdout
    assert "collision joints" not in p.stdout          # no event is a collision (kind)
    assert "actuator  joints joint1 (actuator fault on joint1 or collision on link1" in p.stdout
    assert _sha([log, LECTURE_LOG]) == before


# --------------------------------------------------------------- the nominal window
def test_nominal_window_past_the_end_is_refused(robot, tmp_path):
    log = _cut(tmp_path / "log14.csv", 0.0, 14.0)     # joint 2 fails at 12 s
    with pytest.raises(DetectionError, match=r"nominal_until=100 lies at or past the end of "
                       r".*log14.csv, which spans \[0, 14\] s.*nothing would be left to "
                       r"monitor; give nominal_until=0.3 or more") as exc:
        detect_log(robot, str(log), nominal_until=100)
    assert isinstance(exc.value, FditkError) and isinstance(exc.value, ValueError)
    with pytest.raises(DetectionError, match="nominal_until=14.0 lies at or past the end"):
        detect_log(robot, str(log), nominal_until=14.0)
    # inside the log, the fault is found
    res = detect_log(robot, str(log), nominal_until=10)
    _assert_lecture_events(res.events, [("joint2", 12.0)])


def test_nominal_window_too_short_is_refused(robot, lecture, tmp_path):
    # the rule: 5/K of start-up left out, then 10/K and 40 samples (K = 50: 0.1 + 0.2 s)
    with pytest.raises(DetectionError, match=r"nominal_until=0.25: only 126 samples .* 76 "
                       r"after the observer's start-up \(the first 0.1 s = 5/K, left out\); "
                       r"too short to calibrate: .* at least 0.2 s \(10/K\) and 40 samples.*"
                       r"give nominal_until=0.3 or more"):
        detect_log(robot, lecture, nominal_until=0.25)
    detect_log(robot, lecture, nominal_until=0.3)                     # the least that works
    # the rule scales with the gain: K = 10 needs 0.5 + 1.0 s
    with pytest.raises(DetectionError, match=r"give nominal_until=1.5 or more"):
        detect_log(robot, lecture, nominal_until=1.2, gain=10.0)
    with pytest.raises(DetectionError, match=r"nominal_until=-1: only 0 samples"):
        detect_log(robot, lecture, nominal_until=-1)
    short = _cut(tmp_path / "short.csv", 0.0, 0.2)
    with pytest.raises(DetectionError, match=r"nominal=.*short.csv: the fault-free log spans "
                       r"\[0, 0.2\] s \(101 samples\).*too short to calibrate.*at least 0.3 s"):
        detect_log(robot, lecture, nominal=str(short))
    # a log too short for a window and a fault says so
    tiny = _cut(tmp_path / "tiny.csv", 0.0, 0.25)
    with pytest.raises(DetectionError, match="too short to hold fault-free data and a fault"):
        detect_log(robot, str(tiny), nominal_until=0.2)
    # calibrate_thresholds has the same rule when given the gain
    t, r = lecture.t[:120], np.zeros((120, 2))
    with pytest.raises(DetectionError, match=r"too little fault-free data .* 70 samples "
                       r"spanning 0.138 s after the observer's start-up"):
        calibrate_thresholds(t, r, robot.joint_names, gain=50.0)
    with pytest.raises(DetectionError, match="need at least 40 samples"):
        calibrate_thresholds(t[:30], r[:30], robot.joint_names)


def test_observer_start_up_is_neither_a_suspicious_stretch_nor_a_fault(robot, tmp_path):
    """A torque offset the model lacks (0.5 N m on joint 1) from the first sample: the
    residual rises from 0 to it with time constant 1/K."""
    log = _cut(tmp_path / "offset.csv", 0.0, 10.0, tau_offset={"joint1": 0.5})
    rl = read_robot_log(log, robot.joint_names)
    r = fditk.MomentumResidual(robot, 50.0).run(rl.t, rl.q, rl.dq, rl.tau)
    assert abs(r[0, 0]) < 1e-12 and abs(r[-1, 0] + 0.5) < 1e-3         # the rise
    m = rl.t <= 2.0
    # the rise, left in, looks like a fault in the first of 20 stretches ...
    with pytest.warns(NominalDataWarning, match="joint1"):
        thr = calibrate_thresholds(rl.t[m], r[m], robot.joint_names, tau=rl.tau[m])
    assert thr.suspicious[0]["start"] == 0.0
    # ... the start-up exclusion (5/K) leaves it out
    with warnings.catch_warnings():
        warnings.simplefilter("error", NominalDataWarning)
        thr = calibrate_thresholds(rl.t[m], r[m], robot.joint_names, tau=rl.tau[m], gain=50.0)
        res = detect_log(robot, str(log), nominal_until=2.0)
        assert res.events == [] and res.thresholds.suspicious == []
        # a separate nominal log: the monitored log's own start-up is not detected
        res = detect_log(robot, str(log), nominal=str(log))
        assert res.events == []
    assert thr.startup == pytest.approx(0.1) and thr.n_samples == int(np.sum(
        (rl.t >= 0.1 - 1e-12) & m))


# ------------------------------------------------------------------ the parameters
BAD = [  # (keyword, value, message)
    ("t_set", float("nan"), r"t_set=nan: must be a finite number >= 0 \(seconds above"),
    ("t_set", -0.01, r"t_set=-0.01: must be a finite number >= 0"),
    ("t_set", float("inf"), r"t_set=inf: must be a finite number >= 0"),
    ("t_reset", -1.0, r"t_reset=-1.0: must be a finite number >= 0 \(seconds below"),
    ("t_reset", float("nan"), r"t_reset=nan: must be a finite number >= 0"),
    ("margin", 0.0, r"margin=0.0: must be a finite number > 0 \(the factor"),
    ("margin", -1.5, r"margin=-1.5: must be a finite number > 0"),
    ("margin", float("nan"), r"margin=nan: must be a finite number > 0"),
    ("margin", float("inf"), r"margin=inf: must be a finite number > 0"),
    ("collision_factor", 0.5, r"collision_factor=0.5: must be a finite number >= 1 \(the "
     r"collision level in multiples of the contact level, which it cannot lie below\)"),
    ("collision_factor", -2.0, r"collision_factor=-2.0: must be a finite number >= 1"),
    ("collision_factor", float("nan"), r"collision_factor=nan: must be a finite number >= 1"),
    ("q", 1.0, r"q=1.0: must be a finite number > 0 and < 1 .*for q=1 use the peak rule"),
    ("q", 0.0, r"q=0.0: must be a finite number > 0 and < 1"),
    ("q", float("nan"), r"q=nan: must be a finite number > 0 and < 1"),
    ("resolution", -1e-3, r"resolution=-0.001: must be a finite number >= 0 and < 1"),
    ("resolution", 1.0, r"resolution=1.0: must be a finite number >= 0 and < 1"),
    ("nominal_until", float("nan"), r"nominal_until=nan: must be a finite number"),
    ("nominal_until", float("inf"), r"nominal_until=inf: must be a finite number"),
]


@pytest.mark.parametrize("key,value,msg", BAD, ids=[f"{k}={v}" for k, v, _ in BAD])
def test_api_refuses_parameters_outside_their_range(robot, lecture, key, value, msg):
    kw = {"nominal_until": 10.0, "rule": "quantile" if key == "q" else "peak", key: value}
    with pytest.raises(DetectionError, match=msg):
        detect_log(robot, lecture, **kw)


def test_lower_level_pieces_refuse_too(robot, lecture):
    t, r = lecture.t[:1000], np.zeros((1000, 2))
    with pytest.raises(DetectionError, match="margin=nan: must be a finite number > 0"):
        calibrate_thresholds(t, r, robot.joint_names, margin=float("nan"))
    with pytest.raises(DetectionError, match="collision_factor=0.9: must be .* >= 1"):
        calibrate_thresholds(t, r, robot.joint_names, collision_factor=0.9)
    with pytest.raises(DetectionError, match="q=1.5: must be a finite number > 0 and < 1"):
        calibrate_thresholds(t, r, robot.joint_names, rule="quantile", q=1.5)
    with pytest.raises(DetectionError, match="non-finite values"):
        calibrate_thresholds(t, np.full((1000, 2), np.nan), robot.joint_names)
    thr = calibrate_thresholds(t, r, robot.joint_names)
    with pytest.raises(DetectionError, match="t_set=-1: must be a finite number >= 0"):
        FaultDetector(robot, thr, t_set=-1)
    with pytest.raises(DetectionError, match="group_window=nan"):
        FaultDetector(robot, thr, group_window=float("nan"))
    with pytest.raises(DetectionError, match="t_reset=nan"):
        hysteresis(t, np.zeros(t.size, bool), 0.0, float("nan"))
    for bad in (float("nan"), 0.0, -1.0):
        with pytest.raises(DetectionError, match="every threshold must be a finite number > 0"):
            FaultDetector(robot, fditk.fdi.Thresholds({"joint1": 1.0, "joint2": bad}, "given"))
    with pytest.raises(DetectionError, match=r"no value for joint\(s\) \['joint2'\]"):
        FaultDetector(robot, fditk.fdi.Thresholds({"joint1": 1.0}, "given"))
    # the boundaries themselves are valid
    FaultDetector(robot, thr, t_set=0.0, t_reset=0.0)
    calibrate_thresholds(t, r, robot.joint_names, collision_factor=1.0, resolution=0.0)


def test_a_log_in_degrees_is_refused(robot, tmp_path):
    log = _cut(tmp_path / "deg.csv", 0.0, 14.0, scale_q=180 / np.pi)
    with pytest.raises(LogFormatError, match="looks like it holds degrees"):
        detect_log(robot, str(log), nominal_until=10)
    # any log object, not only a file
    rl = read_robot_log(log, robot.joint_names)
    sim = SimpleNamespace(t=rl.t, q=rl.q, dq=rl.dq, tau=rl.tau)
    with pytest.raises(LogFormatError, match="column 'q_joint1'.*degrees"):
        detect_log(robot, sim, nominal_until=10)
    with pytest.raises(LogFormatError, match="degrees"):
        detect_log(robot, _cut(tmp_path / "ok.csv", 0.0, 14.0), nominal=sim)


# --------------------------------------------------------------------------- CLI
CLI_BAD = [  # (arguments after the log, message on stderr)
    (["--nominal-until", "100"], r"--nominal-until 100.0 lies at or past the end of .*log14.csv"
     r", which spans \[0, 14\] s.*give --nominal-until 0.3 or more.*or a separate fault-free "
     r"log \(--nominal FILE\)"),
    (["--nominal-until", "14"], r"--nominal-until 14.0 lies at or past the end"),
    (["--nominal-until", "0.2"], r"--nominal-until 0.2: only 101 samples .*too short to "
     r"calibrate.*give --nominal-until 0.3 or more"),
    (["--nominal-until", "nan"], r"--nominal-until nan: must be a finite number"),
    (["--nominal", "short.csv"], r"--nominal .*short.csv: the fault-free log spans \[0, 0.2\] s"
     r".*too short to calibrate"),
    (["--t-set", "nan"], r"--t-set nan: must be a finite number >= 0"),
    (["--t-set", "-0.02"], r"--t-set -0.02: must be a finite number >= 0"),
    (["--t-reset", "-1"], r"--t-reset -1.0: must be a finite number >= 0"),
    (["--t-reset", "inf"], r"--t-reset inf: must be a finite number >= 0"),
    (["--margin", "0"], r"--margin 0.0: must be a finite number > 0"),
    (["--margin", "-1"], r"--margin -1.0: must be a finite number > 0"),
    (["--margin", "nan"], r"--margin nan: must be a finite number > 0"),
    (["--collision-factor", "0.5"], r"--collision-factor 0.5: must be a finite number >= 1"),
    (["--collision-factor", "-3"], r"--collision-factor -3.0: must be a finite number >= 1"),
    (["--collision-factor", "nan"], r"--collision-factor nan: must be a finite number >= 1"),
    (["--rule", "quantile", "--quantile", "1"],
     r"--quantile 1.0: must be a finite number > 0 and < 1"),
    (["--quantile", "nan"], r"--quantile nan: must be a finite number > 0 and < 1"),
    (["--resolution", "-0.1"], r"--resolution -0.1: must be a finite number >= 0 and < 1"),
    (["--compensate", "table"], r"--compensate 'table' needs at least two nominal logs"),
]


@pytest.fixture(scope="module")
def cli_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("detect_cli")
    return d, _cut(d / "log14.csv", 0.0, 14.0), _cut(d / "short.csv", 0.0, 0.2)


@pytest.mark.parametrize("args,msg", CLI_BAD, ids=[" ".join(a) for a, _ in CLI_BAD])
def test_cli_refuses(cli_logs, args, msg):
    d, log, short = cli_logs
    args = [str(short) if a == "short.csv" else a for a in args]
    if "--nominal" not in args and "--nominal-until" not in args:
        args = ["--nominal-until", "10", *args]
    js = d / "out.json"
    before = _sha([log, short])
    p = _fditk("detect", log, "--robot", "planar_2r", *args, "--json", js)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    assert re.search(r"^fditk detect: error: " + msg, p.stderr), p.stderr
    assert _sha([log, short]) == before
    assert not js.exists()                        # refused before anything was written


def test_cli_refuses_a_log_in_degrees(tmp_path):
    log = _cut(tmp_path / "deg.csv", 0.0, 14.0, scale_q=180 / np.pi)
    before = _sha([log])
    p = _fditk("detect", log, "--robot", "planar_2r", "--nominal-until", 10)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "fditk detect: error:" in p.stderr and "degrees" in p.stderr
    assert _sha([log]) == before


@pytest.mark.parametrize("kw, match", [
    ({"reset_ratio": 0.0}, r"reset_ratio=0.0: must be a finite number > 0 and <= 1"),
    ({"reset_ratio": 1.5}, r"reset_ratio=1.5"),
    ({"spike_window": 0}, r"spike_window=0: must be a finite number >= 1"),
    ({"adaptive": True}, r"adaptive thresholds need the nominal data's dq and tau"),
    ({"cusum": True, "cusum_drift": 1.0}, r"cusum_drift=1.0: must be a finite number > 0 "
                                          r"and < 1"),
])
def test_new_threshold_options_refused_with_their_range(kw, match):
    """Issue 15's options outside their range: a DetectionError naming the parameter."""
    t = np.arange(200) * 1e-2
    r = np.random.default_rng(0).normal(0, 0.1, (200, 2))
    with pytest.raises(DetectionError, match=match):
        calibrate_thresholds(t, r, ["a", "b"], **kw)
