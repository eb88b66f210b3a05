"""One model for every command: model files across diagnose, residual, detect, codegen;
identification across logs with a held-out log; the real pendubot and Panda."""
import json
import subprocess
import sys

import numpy as np
import pytest

import fditk
from fditk.model.modelfile import ModelFileError, load_model, save_model
from fditk_models.excitation import hidden_effect_log

from conftest import shared_file

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _fditk(*args):
    return subprocess.run([sys.executable, "-m", "fditk.cli", *map(str, args)],
                          capture_output=True, text=True)


@pytest.fixture(scope="module")
def ur5_logs(tmp_path_factory):
    robot = fditk.load_robot("ur5")
    hidden = [fditk.ViscousFriction("elbow_joint", fv=2.0),
              fditk.CoulombFriction("shoulder_lift_joint", fc=1.5)]
    d = tmp_path_factory.mktemp("ur5")
    paths = []
    for k in range(3):
        sim = hidden_effect_log(robot, hidden, duration=5.0, rng=10 + k)
        paths.append(sim.save(d / f"run{k}.csv"))
    return robot, hidden, paths


@pytest.mark.slow
def test_multi_log_identification_with_validation(tmp_path, ur5_logs):
    robot, hidden, (a, b, c) = ur5_logs
    js, model = tmp_path / "d.json", tmp_path / "m.toml"
    p = _fditk("diagnose", a, b, "--robot", "ur5", "--save-model", model, "--validate", c,
               "--json", js)
    assert p.returncode == 0, p.stderr
    d = json.loads(js.read_text())
    assert d["samples"] == 2 * 5001 and d["logs"] == [str(a), str(b)]
    found = {(e["effect"], e["joints"][0]): e["parameters"] for e in d["effects"]}
    assert found[("viscous_friction", "elbow_joint")]["fv"] == pytest.approx(2.0, rel=0.05)
    assert found[("coulomb_friction", "shoulder_lift_joint")]["fc"] == pytest.approx(1.5, rel=0.05)
    v = d["validation"]
    for j in ("elbow_joint", "shoulder_lift_joint"):
        assert v["residual_rms_after"][j] < 0.25 * v["residual_rms_nominal"][j]
    # the saved model, reloaded by every command, reproduces the diagnosis exactly
    js2 = tmp_path / "r.json"
    p = _fditk("diagnose", a, b, "--model", model, "--json", js2)
    assert p.returncode == 0, p.stderr
    d2 = json.loads(js2.read_text())
    for j, val in d["residual_rms_after"].items():
        assert d2["residual_rms"][j] == pytest.approx(val, rel=1e-12)
    # residual on the held-out log with the model: what --validate said (trapezoid there,
    # at the gain the diagnosis chose; fditk residual's own default is 50)
    js3 = tmp_path / "res.json"
    p = _fditk("residual", c, "--model", model, "--method", "trapezoid", "--gain",
               d["gain_choice"]["gain"], "--json", js3)
    assert p.returncode == 0, p.stderr
    for j, val in v["residual_rms_after"].items():
        assert json.loads(js3.read_text())["residual_rms"][j] == pytest.approx(val, rel=1e-12)
    # detect with the model: thresholds lowered against the nominal URDF's (one fixed
    # design for both, --no-auto: the automatic design may learn the URDF's error itself)
    js4 = tmp_path / "det.json"
    p = _fditk("detect", c, "--model", model, "--nominal", a, "--no-auto", "--json", js4)
    assert p.returncode == 0, p.stderr
    d4 = json.loads(js4.read_text())
    assert d4["events"] == []
    for j in ("elbow_joint", "shoulder_lift_joint"):
        assert d4["thresholds"][j] < 0.5 * d4["thresholds_nominal_model"][j]
    assert "lowered by" in p.stdout
    # codegen with the model: the generated residual includes the effects
    out = tmp_path / "src"
    p = _fditk("codegen", "--model", model, "--out", out)
    assert p.returncode == 0, p.stderr
    assert "tanh" in next(out.glob("fditk_ur5.c")).read_text()


def test_hand_edited_model_changes_residual_as_expected(tmp_path, ur5_logs):
    robot, _, (a, _, _) = ur5_logs
    base = robot.with_effects(fditk.ViscousFriction("elbow_joint", fv=1.0))
    path = save_model(base, tmp_path / "m.toml")
    text = path.read_text().replace("fv = 1.0", "fv = 1.5")
    assert text != path.read_text()
    path.write_text(text)
    edited = load_model(path)
    log = fditk.read_robot_log(a, robot.joint_names)
    r1 = fditk.MomentumResidual(base).run(log.t, log.q, log.dq, log.tau)
    r2 = fditk.MomentumResidual(edited).run(log.t, log.q, log.dq, log.tau)
    # linearity: the change is the generator's response to 0.5 of the effect alone
    only = robot.with_effects(fditk.ViscousFriction("elbow_joint", fv=0.5))
    r0 = fditk.MomentumResidual(robot).run(log.t, log.q, log.dq, log.tau)
    rd = fditk.MomentumResidual(only).run(log.t, log.q, log.dq, log.tau)
    np.testing.assert_allclose(r2 - r1, rd - r0, atol=1e-10)
    assert np.abs(r2 - r1)[:, 2].max() > 0.1 and np.abs(r2 - r1)[:, [0, 1, 3, 4, 5]].max() < 1e-9


def test_model_file_sign_and_unit_errors(tmp_path):
    def bad(body, match):
        f = tmp_path / "m.toml"
        f.write_text('[robot]\nsource = "ur5"\n[[effects]]\n' + body)
        with pytest.raises(ModelFileError, match=match):
            load_model(f)

    bad('effect = "viscous_friction"\njoint = "elbow_joint"\nfv = -0.3\n',
        "fv = -0.3 < 0, but friction must oppose the motion")
    bad('effect = "coulomb_friction"\njoint = "elbow_joint"\nfc = 1\nv_scale = 0\n',
        "v_scale = 0 must be > 0")
    bad('effect = "actuator_gain"\njoint = "elbow_joint"\ngain = -1\n', "gain = -1 must be > 0")
    bad('effect = "armature"\njoint = "elbow_joint"\ninertia = 5000\n', "implausible")


def test_link_inertia_corrections_are_physical():
    """A hidden link mass error is found as a link correction whose body is physical."""
    robot = fditk.load_robot("planar_2r")
    plant = robot.copy()
    plant.set_link_inertia("link2", mass=3.6, com=[0.25, 0.0, 0.0])
    t_sim = hidden_effect_log(plant, [], duration=8.0, rng=3)
    log = fditk.RobotLog(t_sim.t, t_sim.q, t_sim.dq, t_sim.tau, robot.joint_names)
    d = fditk.Diagnosis(robot, candidates=("link_inertia", "viscous_friction")).fit(log)
    assert [f.effect.name for f in d.fitted_] == ["link_inertia"]
    assert np.all(d.rms_after_ < 0.1 * d.rms_before_)
    eff = d.fitted_[0].effect
    nom = robot.model.inertias[robot.model.getJointId(eff.joint)]
    m = nom.mass + eff.values["mass"]
    assert m > 0
    # the first moment of link 2 about its joint (what gravity sees) is the plant's
    h = nom.mass * np.array(nom.lever) + np.array(eff.values["first_moment"])
    assert h[0] == pytest.approx(3.6 * 0.25, rel=0.02)


def test_pendubot_identify_save_detect(tmp_path):
    data = shared_file("dfki_pendubot", "pendubot_perturbed_01.csv").parent
    sys.path.insert(0, str(ROOT / "examples"))
    import pendubot_identify_detect as ex

    nominal, saved = ex.main(tmp_path, data=data)
    assert nominal["pulses"] == saved["pulses"] == 6
    # the saved model explains the log far better: the residual left beside the pulses
    # and the thresholds it allows both fall
    for j in ("Joint1", "Joint2"):
        assert saved["residual_minus_pulse_rms"][j] < 0.8 * nominal["residual_minus_pulse_rms"][j]
        assert saved["thresholds"][j] < 0.8 * nominal["thresholds"][j]
    assert saved["false_alarms"] <= nominal["false_alarms"]
    assert (tmp_path / "pendubot_model.toml").is_file()
    assert json.loads((tmp_path / "pendubot.json").read_text())["results"][1]["model"] == \
        "saved model"


@pytest.mark.slow
def test_real_panda_saved_model_reproduces_diagnosis(tmp_path):
    path = shared_file("panda_gaz2019", "panda_exciting_traj1.csv")
    js, model = tmp_path / "d.json", tmp_path / "panda.toml"
    p = _fditk("diagnose", path, "--robot", "panda", "--links", "--save-model", model,
               "--json", js)
    assert p.returncode == 0, p.stderr
    d = json.loads(js.read_text())
    js2 = tmp_path / "r.json"
    p = _fditk("residual", path, "--model", model, "--method", "trapezoid", "--gain",
               d["gain_choice"]["gain"], "--json", js2)
    assert p.returncode == 0, p.stderr
    r = json.loads(js2.read_text())["residual_rms"]
    for j, v in d["residual_rms_after"].items():
        assert r[j] == pytest.approx(v, rel=1e-12), j


def test_shipped_2r_urdf_is_the_lectures_robot():
    """models/planar_2r.urdf, read by Pinocchio's own URDF parser, has the lecture's masses,
    lengths, centres of mass and inertias (PARAMS), and its gravity torque is the lecture's
    closed form g(q)."""
    import pinocchio as pin

    from fditk_models import model_path
    from fditk_models.planar_2r import PARAMS, lecture_dynamics

    P = PARAMS
    m = pin.buildModelFromUrdf(model_path("planar_2r.urdf"))
    assert [m.names[i] for i in (1, 2)] == ["joint1", "joint2"]
    for jid, (mass, d, inertia) in ((1, (P["m1"], P["d1"], P["I1"])),
                                    (2, (P["m2"], P["d2"], P["I2"]))):
        Y = m.inertias[jid]
        assert Y.mass == pytest.approx(mass, rel=1e-12)
        np.testing.assert_allclose(Y.lever, [d, 0.0, 0.0], atol=1e-12)
        assert Y.inertia[1, 1] == pytest.approx(inertia, rel=1e-12)     # about the -y axis
    np.testing.assert_allclose(m.jointPlacements[2].translation, [P["l1"], 0, 0], atol=1e-12)
    tip = m.frames[m.getFrameId("tip")]
    np.testing.assert_allclose(tip.placement.translation, [P["l2"], 0, 0], atol=1e-12)
    d = m.createData()
    for q in ([0.0, 0.0], [-1.2, 0.7], [2.5, -0.4]):
        q = np.array(q)
        _, _, g = lecture_dynamics(q, np.zeros(2))
        np.testing.assert_allclose(pin.computeGeneralizedGravity(m, d, q), g, atol=1e-9)
    with pytest.raises(FileNotFoundError, match="no file 'nope.urdf'"):
        model_path("nope.urdf")


@pytest.mark.parametrize("text, match", [
    (b'robot = 5\n', r"needs a \[robot\] table"),
    (b'[robot]\nsource = 5\n', r"\[robot\] source = 5 must be a string"),
    (b'[robot]\nsource = ""\n', r"\[robot\] source = '' must be a string"),
    (b'[robot]\nsource = "planar_2r"\nlock = "joint1"\n', r"lock = 'joint1' must be a list"),
    (b'[robot]\nsource = "planar_2r"\nlock = [1]\n', r"lock = \[1\] must be a list"),
    (b'[robot]\nsource = "planar_2r"\n[effects]\neffect = "payload"\n',
     r"effects must be an array of tables"),
    (b'[robot]\nsource = "planar_2r"\n[[effects]]\neffect = 3\n',
     r"entry 1: effect = 3 must be a string"),
    (b'[robot]\nsource = "planar_2r"\n[[effects]]\neffect = "viscous_friction"\n'
     b'joint = ["joint1"]\nfv = 1\n', r"entry 1: joint = \['joint1'\] must be a string"),
    (b'title = "arm"\n[robot]\nsource = "planar_2r"\n', r"unknown table\(s\) or key\(s\) "
     r"\['title'\]"),
    (b'[robot]\nsource = "planar_\xe9"\n', r"not UTF-8 text \(byte 25\)"),
    (b'[robot\nsource = "planar_2r"\n', r"not valid TOML"),
])
def test_model_files_of_the_wrong_layout_are_named(tmp_path, text, match):
    """Wrong types and non-UTF-8 bytes: a ModelFileError naming file and entry, through the
    API and the command (exit 2, no traceback, nothing written, the file unchanged)."""
    import hashlib
    import subprocess
    import sys
    from pathlib import Path

    f = tmp_path / "m.toml"
    f.write_bytes(text)
    with pytest.raises(ModelFileError, match=r"m\.toml: .*" + match):
        load_model(f)
    log = Path(__file__).resolve().parents[1] / "examples" / "data" / "planar_2r_faults.csv"
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "residual", log, "--model", f,
                        "--json", tmp_path / "r.json"], capture_output=True, text=True)
    assert p.returncode == 2 and "m.toml" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert sorted(tmp_path.iterdir()) == [f]
    assert hashlib.sha256(f.read_bytes()).hexdigest() == hashlib.sha256(text).hexdigest()


def test_a_huge_model_file_is_refused_before_parsing(tmp_path):
    f = tmp_path / "m.toml"
    f.write_bytes(b'[robot]\nsource = "planar_2r"\n' + b"#" * (2 << 20) + b"\n")
    with pytest.raises(ModelFileError, match=r"too large for a model file"):
        load_model(f)
