"""Excitation design (``fditk excite``): Fourier trajectories, the effects' regressors along a
motion against Pinocchio, the limits and rest constraints, bad input, and the loop
diagnose -> confounded -> excite -> run -> diagnose on plants simulated with ``pin.rnea``
(benchmarks/bench_excite.py holds the plant and the cases)."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fditk
from fditk.cli import main
from fditk.design import (
    EffectSpec,
    ExcitationError,
    FourierTrajectory,
    InformationModel,
    design_excitation,
    effects_from_diagnosis,
    parse_effects,
)
from fditk.errors import EffectError, RobotModelError

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import bench_excite  # noqa: E402


@pytest.fixture(scope="module")
def r2():
    return fditk.load_robot("planar_2r")


@pytest.fixture(scope="module")
def small_design(r2):
    return design_excitation(r2, "coulomb_friction@joint1,actuator_gain@joint1", duration=10.0,
                             harmonics=2, samples=40, max_iter=25, rate=100.0)


def test_fourier_derivatives_closed_form():
    # one harmonic: q = q0 + a/w sin(wt) - b/w cos(wt)
    tr = FourierTrajectory(["j"], 0.25, 8.0, np.array([0.3]), np.array([[0.7]]),
                           np.array([[-0.2]]))
    t = np.linspace(0, 8, 801)
    q, dq, ddq = tr.evaluate(t)
    w = 2 * np.pi * 0.25
    np.testing.assert_allclose(q[:, 0], 0.3 + 0.7 / w * np.sin(w * t) + 0.2 / w * np.cos(w * t))
    np.testing.assert_allclose(dq[:, 0], 0.7 * np.cos(w * t) - 0.2 * np.sin(w * t), atol=1e-12)
    np.testing.assert_allclose(ddq[:, 0], -0.7 * w * np.sin(w * t) - 0.2 * w * np.cos(w * t),
                               atol=1e-12)
    x = tr.to_vector()
    back = FourierTrajectory.from_vector(x, ["j"], 0.25, 8.0, 1)
    np.testing.assert_array_equal(back.a, tr.a)


def test_regressors_match_pinocchio(r2):
    """Effect torques per unit of theta against pin.rnea of the robot with the effect."""
    import pinocchio as pin

    info = InformationModel(r2, "viscous_friction@joint2,coulomb_friction@joint1,"
                                "armature@joint2,actuator_gain@joint1,payload")
    rng = np.random.default_rng(1)
    q, dq, ddq = (rng.uniform(-1.5, 1.5, (20, 2)) for _ in range(3))
    Y, tau = info.regressors(q, dq, ddq)
    m = r2.model
    d = m.createData()
    rnea = np.array([pin.rnea(m, d, q[k], dq[k], ddq[k]) for k in range(20)])
    np.testing.assert_allclose(tau, rnea, atol=1e-9)
    np.testing.assert_allclose(Y[:, 1, 0], -dq[:, 1], atol=1e-12)          # viscous
    np.testing.assert_allclose(Y[:, 0, 1], -np.tanh(dq[:, 0] / 0.01), atol=1e-12)
    np.testing.assert_allclose(Y[:, 1, 2], -ddq[:, 1], atol=1e-12)         # armature
    np.testing.assert_allclose(Y[:, 0, 3], rnea[:, 0], atol=1e-9)          # gain x tau
    assert np.all(Y[:, 1, :2][:, 1] == 0) and np.all(Y[:, 0, [0, 2]] == 0)
    # payload (m, m c): the residual lacks -(rnea with the payload - rnea without)
    mass, com = 1.3, np.array([0.07, 0.0, -0.02])
    mp = pin.Model(m)
    mp.inertias[mp.njoints - 1] = mp.inertias[mp.njoints - 1] + pin.Inertia(
        mass, com, np.zeros((3, 3)))
    dp = mp.createData()
    extra = np.array([pin.rnea(mp, dp, q[k], dq[k], ddq[k]) for k in range(20)]) - rnea
    theta = np.concatenate([[mass], mass * com])
    # the point mass's own rotational inertia about the frame origin is not in (m, m c)
    mi = pin.Model(m)
    mi.inertias[mi.njoints - 1] = mi.inertias[mi.njoints - 1] + pin.Inertia(
        0.0, np.zeros(3), mass * (com @ com * np.eye(3) - np.outer(com, com)))
    di = mi.createData()
    rot = np.array([pin.rnea(mi, di, q[k], dq[k], ddq[k]) for k in range(20)]) - rnea
    np.testing.assert_allclose(Y[:, :, 4:8] @ theta, -(extra - rot), atol=1e-8)


def test_design_keeps_limits_and_rest(r2, small_design):
    import pinocchio as pin

    res = small_design
    T = res.t[-1]
    assert T == pytest.approx(10.0)
    np.testing.assert_allclose(res.dq[[0, -1]], 0.0, atol=1e-8)
    np.testing.assert_allclose(res.ddq[[0, -1]], 0.0, atol=1e-8)
    # the motion's own derivatives (numerically) are the ones written
    np.testing.assert_allclose(np.gradient(res.q, res.t, axis=0)[2:-2], res.dq[2:-2],
                               atol=2e-3 * max(1.0, np.abs(res.dq).max()))
    lim = r2.limits
    m, d = r2.model, r2.model.createData()
    tau = np.array([pin.rnea(m, d, a, b, c) for a, b, c in zip(res.q, res.dq, res.ddq)])
    for i, j in enumerate(r2.joint_names):
        lo, hi = max(lim[j]["lower"], -np.pi), min(lim[j]["upper"], np.pi)
        span = hi - lo
        # within the kept limits (margin 0.1) up to 0.5 % of each between collocation samples
        assert res.q[:, i].min() >= lo + 0.1 * span - 0.005 * 0.8 * span
        assert res.q[:, i].max() <= hi - 0.1 * span + 0.005 * 0.8 * span
        assert np.abs(res.dq[:, i]).max() <= 0.9 * lim[j]["velocity"] * 1.005
        assert np.abs(tau[:, i]).max() <= 0.9 * lim[j]["effort"] * 1.005
    # the design beats the plain multi-sine it starts from
    b, c = res.baseline_criterion, res.criterion
    assert c["log_det_normalised"] > b["log_det_normalised"]
    assert c["pairs"][0]["cosine"] <= b["pairs"][0]["cosine"] + 1e-9
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["effects"] == ["coulomb_friction@joint1", "actuator_gain@joint1"]
    assert "condition_number" in d["criterion"] and d["trajectory"]["harmonics"] == 2
    cols = res.log_columns()
    assert list(cols) == ["t", "q_joint1", "q_joint2", "dq_joint1", "dq_joint2", "ddq_joint1",
                          "ddq_joint2"]


@pytest.mark.slow
def test_report_files(small_design, tmp_path):
    from fditk.design.report import write_report

    path = write_report(small_design, tmp_path / "rep")
    assert path.name == "index.html"
    page = path.read_text()
    assert page.count("data:image/png;base64,") == 2 and "multi-sine" in page
    for f in ("trajectory.png", "regressors.png"):
        assert (tmp_path / "rep" / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("text, exc, match", [
    ("coulomb_frition@joint1", EffectError, "unknown effect 'coulomb_frition'"),
    ("coulomb_friction@elbow", RobotModelError, "no joint 'elbow'"),
    ("coulomb_friction", EffectError, r"acts on a joint: give it as coulomb_friction@JOINT"),
    ("payload@joint2", EffectError, "whole robot"),
    ("stribeck_friction@joint1", EffectError, "design for coulomb_friction@JOINT"),
    (" , ", EffectError, "names no effect"),
])
def test_bad_effects(r2, text, exc, match):
    with pytest.raises(exc, match=match):
        parse_effects(text, r2)


@pytest.mark.parametrize("kw, match", [
    ({"duration": 0.0}, r"duration=0.0 is outside its range \(0, inf\) s"),
    ({"duration": -5.0}, "duration=-5.0"),
    ({"duration": 10.0, "harmonics": 0}, r"harmonics=0 is outside its range \(an integer >= 1\)"),
    ({"duration": 10.0, "margin": 0.6}, "margin=0.6"),
    ({"duration": 10.0, "base_frequency": 0.0}, "base_frequency=0.0"),
])
def test_bad_options(r2, kw, match):
    with pytest.raises(ExcitationError, match=match):
        design_excitation(r2, "viscous_friction@joint1", **kw)


def test_infeasible_effort_limits():
    robot = fditk.load_robot("planar_2r")
    robot.model.effortLimit[:] = 0.5          # far below the gravity torque of the arm
    with pytest.raises(ExcitationError, match="infeasible limits.*effort limits"):
        design_excitation(robot, "viscous_friction@joint1", duration=10.0, harmonics=2,
                          samples=40, max_iter=10)


def test_effects_from_diagnosis(r2):
    data = {"robot": "planar_2r", "effects": [
        {"effect": "coulomb_friction", "joints": ["joint2"], "identifiable": False,
         "confused_with": ["torque_bias@joint2"]},
        {"effect": "payload", "joints": [], "confused_with": []}],
        "excitation": {"joint1": {"moves": True, "reverses": True},
                       "joint2": {"moves": True, "reverses": False}}}
    effects, pairs = effects_from_diagnosis(data, r2)
    labels = [e.label for e in effects]
    assert labels == ["coulomb_friction@joint2", "torque_bias@joint2", "payload",
                      "actuator_gain@joint2"]
    assert (EffectSpec("coulomb_friction", "joint2"), EffectSpec("torque_bias", "joint2")) in pairs
    assert (EffectSpec("coulomb_friction", "joint2"), EffectSpec("actuator_gain", "joint2")) \
        in pairs
    with pytest.raises(ExcitationError, match="found no effect"):
        effects_from_diagnosis({"effects": []}, r2)
    with pytest.raises(ExcitationError, match="fditk diagnose --json"):
        effects_from_diagnosis({"rms": 1}, r2)


def test_cli_bad_input(tmp_path, capsys):
    base = ["excite", "--robot", "planar_2r", "--duration", "10"]
    assert main(base + ["--effects", "viscous_friction@joint9"]) == 2
    assert "fditk excite: error:" in capsys.readouterr().err
    assert main(base + ["--effects", "viscous_friction@joint1", "--from", "x.json"]) == 2
    assert "exactly one of --effects" in capsys.readouterr().err
    bad = tmp_path / "d.json"
    bad.write_text("not json")
    assert main(base + ["--from", str(bad)]) == 2
    assert "cannot read it as the JSON of `fditk diagnose --json`" in capsys.readouterr().err
    assert main(base + ["--effects", "viscous_friction@joint1", "--margin", "0.7"]) == 2
    assert "--margin 0.7 is outside its range" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["excite", "--robot", "planar_2r", "--duration", "0", "--effects", "payload"])
    assert "duration must be positive" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(base + ["--effects", "payload", "--harmonics", "0"])
    assert "harmonics must be at least 1" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("case", [c for c in bench_excite.CASES if c.robot == "planar_2r"
                                  and c.candidates is None], ids=lambda c: c.name)
def test_loop_names_the_hidden_effect(case):
    """The user's motion confounds the pair; the designed one names the hidden effect with its
    parameter within 10 %."""
    out = bench_excite.run_case(case)
    assert not any(lab == case.effect for lab in out["first"]), out["first"]  # not identified
    assert out["confounded"], "the first diagnosis reports no confounded pair"
    assert out["passed"], (out["second"], out["estimate"], case.value)
    assert out["error"] <= 0.10


@pytest.mark.slow
def test_payload_and_last_link_cannot_be_separated(r2):
    res = design_excitation(r2, "payload,link_inertia@joint2", duration=10.0, harmonics=3,
                            max_iter=20, rate=100.0)
    assert any("no motion tells link_inertia@joint2 and payload apart" in n or
               "no motion tells payload and link_inertia@joint2 apart" in n for n in res.notes)


@pytest.mark.slow
def test_cli_loop_from_diagnosis(tmp_path, r2):
    """fditk diagnose --json -> fditk excite --from: files, layout, no overwrite."""
    case = bench_excite.CASES[0]
    t = np.arange(20001) / 1000.0
    log = bench_excite.rnea_log(r2, t, *case.motion(r2, t), case.hidden)
    from fditk.io import write_csv

    cols = {"t": log.t}
    for kind, arr in (("q", log.q), ("dq", log.dq), ("tau", log.tau)):
        for i, j in enumerate(log.joints):
            cols[f"{kind}_{j}"] = arr[:, i]
    write_csv(tmp_path / "user.csv", cols)
    fd = [sys.executable, "-m", "fditk.cli"]
    p = subprocess.run(fd + ["diagnose", str(tmp_path / "user.csv"), "--robot", "planar_2r",
                             "--json", str(tmp_path / "d.json")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    cmd = fd + ["excite", "--robot", "planar_2r", "--from", str(tmp_path / "d.json"),
                "--duration", "20", "--out", str(tmp_path / "traj.csv"), "--report",
                str(tmp_path / "rep"), "--json", str(tmp_path / "e.json"), "--rate", "200",
                "--max-iter", "40"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "multi-sine" in p.stdout
    e = json.loads((tmp_path / "e.json").read_text())
    assert "actuator_gain@joint1" in e["effects"]
    assert any(pr["weight"] == 10.0 for pr in e["pairs"])
    header = (tmp_path / "traj.csv").read_text().split("\n", 1)[0].split(",")
    assert header == ["t", "q_joint1", "q_joint2", "dq_joint1", "dq_joint2", "ddq_joint1",
                      "ddq_joint2"]
    data = np.loadtxt(tmp_path / "traj.csv", delimiter=",", skiprows=1)
    assert data.shape == (4001, 7) and np.all(np.isfinite(data))
    assert (tmp_path / "rep" / "index.html").is_file()
    p = subprocess.run(cmd, capture_output=True, text=True)           # outputs exist now
    assert p.returncode == 2 and "--force" in p.stderr
    p = subprocess.run(cmd[:-2] + ["--json", str(tmp_path / "d.json"), "--force"],
                       capture_output=True, text=True)                # an input is no output
    assert p.returncode == 2 and "d.json" in p.stderr


@pytest.mark.slow
def test_run_excitation_example(tmp_path):
    """The README's "run the motion" step: a user's one-way log and a designed motion."""
    ex = ROOT / "examples" / "run_excitation.py"
    p = subprocess.run([sys.executable, str(ex), str(tmp_path / "user.csv"), "--one-way",
                        "shoulder_lift_joint", "--fast"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    log = fditk.read_robot_log(tmp_path / "user.csv")
    i = log.joints.index("shoulder_lift_joint")
    assert np.all(log.dq[:, i] > 0.01) and log.duration == pytest.approx(4.0)
    ur5 = fditk.load_robot("ur5")
    des = design_excitation(ur5, "viscous_friction@elbow_joint", duration=4.0, harmonics=2,
                            base_frequency=0.25, samples=40, max_iter=5, rate=200.0)
    des.save(tmp_path / "traj.csv")
    p = subprocess.run([sys.executable, str(ex), str(tmp_path / "run.csv"), "--trajectory",
                        str(tmp_path / "traj.csv")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    run = fditk.read_robot_log(tmp_path / "run.csv", ur5.joint_names)
    # the robot tracks the designed motion (PD + feed-forward of the nominal model, which
    # lacks the hidden payload and friction: a few centiradians off at most)
    q_ref = np.column_stack([np.interp(run.t, des.t, des.q[:, k]) for k in range(ur5.nv)])
    assert np.abs(run.q - q_ref).max() < 0.1
    assert np.sqrt(np.mean((run.q - q_ref) ** 2)) < 0.02


@pytest.mark.parametrize("kw, match", [
    ({"duration": 1e9}, r"duration=1000000000.0 s at rate=200.0 Hz gives 2e\+11 trajectory "
                        r"samples, more than 2,000,000"),
    ({"duration": 100.0, "rate": 1e6}, r"gives 1e\+08 trajectory samples"),
    ({"duration": 1.0, "harmonics": 100000, "rate": 1e9}, r"harmonics=100000 is outside its "
                                                          r"range \(an integer in 1\.\.50"),
    ({"duration": 10.0, "samples": 10 ** 8}, r"samples=100000000 is outside its range"),
    ({"duration": float("nan")}, r"duration=nan is outside"),
    ({"duration": "10"}, r"duration='10' is not a number"),
])
def test_sizes_are_bounded_before_any_work(r2, kw, match):
    """Before: unbounded sizes allocated 74 GiB."""
    with pytest.raises(ExcitationError, match=match):
        design_excitation(r2, "viscous_friction@joint1", **kw)


@pytest.mark.parametrize("args, match", [
    (["--duration", "1e9"], r"--duration 1000000000.0 s at --rate 1000.0 Hz gives"),
    (["--duration", "100", "--rate", "1e6"], r"gives 1e\+08 trajectory samples"),
    (["--duration", "1", "--harmonics", "100000", "--rate", "1e9"], r"--harmonics 100000"),
])
def test_cli_sizes_are_bounded_and_nothing_written(tmp_path, args, match):
    import re
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "fditk.cli", "excite", "--robot", "planar_2r",
                        "--effects", "viscous_friction@joint1", *args, "--out",
                        tmp_path / "t.csv", "--report", tmp_path / "rep", "--json",
                        tmp_path / "e.json"], capture_output=True, text=True)
    assert p.returncode == 2 and re.search(match, p.stderr), p.stderr
    assert "Traceback" not in p.stderr and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("data, match", [
    ({"effects": {"a": 1}}, r"'effects' is not a list"),
    ({"effects": [{"effect": 5}]}, r"effects\[1\] has no effect name"),
    ({"effects": [{"effect": "viscous_friction", "joints": "joint1"}]},
     r"effects\[1\]\.joints is not a list of joint names"),
    ({"effects": [{"effect": "payload", "confused_with": [3]}]},
     r"effects\[1\]\.confused_with is not a list"),
    ({"effects": [{"effect": "payload"}], "excitation": [1]}, r"'excitation' is not a table"),
])
def test_a_diagnosis_json_of_the_wrong_types_is_named(r2, tmp_path, data, match):
    import hashlib
    import json
    import subprocess
    import sys

    with pytest.raises(ExcitationError, match=match):
        effects_from_diagnosis(data, r2)
    f = tmp_path / "d.json"
    f.write_text(json.dumps(data))
    before = hashlib.sha256(f.read_bytes()).hexdigest()
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "excite", "--robot", "planar_2r",
                        "--from", f, "--duration", "5", "--json", tmp_path / "e.json"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and f"--from {f}: the diagnosis file's" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr and sorted(tmp_path.iterdir()) == [f]
    assert hashlib.sha256(f.read_bytes()).hexdigest() == before
