import re

import numpy as np
import pytest

import fditk
from fditk.model.dynamics import SymbolicDynamics
from fditk.model.robots import lock_missing

from conftest import shared_file


def test_panda_is_the_seven_joint_arm():
    robot = fditk.load_robot("panda")
    assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert sorted(robot.locked) == ["panda_finger_joint1", "panda_finger_joint2"]
    assert robot.gravity == pytest.approx([0, 0, -9.81])
    lim = robot.limits["panda_joint4"]
    assert lim["lower"] == pytest.approx(-3.0718) and lim["upper"] == pytest.approx(-0.0698)
    assert lim["effort"] == pytest.approx(87.0)


@pytest.mark.parametrize("name,nv", [("ur3", 6), ("ur5", 6), ("ur10", 6), ("xarm7", 7),
                                     ("z1", 6), ("so100", 5), ("so101", 5), ("kinova", 6),
                                     ("double_pendulum", 2), ("finger_edu", 3),
                                     ("asr_twodof", 2), ("planar_2r", 2)])
def test_short_names(name, nv):
    assert fditk.load_robot(name).nv == nv


def test_lock_keyword_and_errors(tmp_path):
    r = fditk.load_robot("ur5", lock=["wrist_3_joint"])
    assert r.nv == 5 and "wrist_3_joint" in r.locked
    with pytest.raises(fditk.RobotModelError, match="no joint 'nope'"):
        fditk.load_robot("ur5", lock=["nope"])
    with pytest.raises(fditk.RobotModelError, match="neither a known robot name"):
        fditk.load_robot("not_a_robot")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'>")
    with pytest.raises(fditk.RobotModelError, match="bad.urdf"):
        fditk.load_robot(str(bad))


def test_urdf_path_and_world_repair():
    path = shared_file("dfki_pendubot", "pendubot.urdf")
    with pytest.warns(UserWarning, match="parent link 'world' that is never declared"):
        robot = fditk.load_robot(str(path))
    assert robot.joint_names == ["Joint1", "Joint2"]


def test_lock_missing_tells_the_user():
    robot = fditk.load_robot("ur5")
    with pytest.warns(UserWarning, match=re.escape("['wrist_3_joint']")):
        r = lock_missing(robot, [j for j in robot.joint_names if j != "wrist_3_joint"])
    assert r.nv == 5
    with pytest.raises(fditk.RobotModelError, match="no column for any joint"):
        lock_missing(robot, ["foo"])


def test_set_armature_enters_mass_matrix():
    robot = fditk.load_robot("ur5")
    q, _ = robot.random_state(0)
    M0 = np.array(SymbolicDynamics(robot).function("M")(q))
    robot.set_armature("elbow_joint", 0.3)
    M1 = np.array(SymbolicDynamics(robot).function("M")(q))
    expect = M0.copy()
    expect[2, 2] += 0.3
    np.testing.assert_allclose(M1, expect, atol=1e-12)
    with pytest.raises(fditk.RobotModelError, match="armature"):
        robot.set_armature("elbow_joint", -1.0)


def test_set_link_inertia_matches_edited_urdf(tmp_path):
    """Editing a link equals loading a URDF whose <inertial> was edited (independent path)."""
    from fditk_models.planar_2r import PARAMS, urdf

    robot = fditk.load_robot("planar_2r")
    robot.set_link_inertia("link2", mass=4.5, com=[0.1, 0.0, 0.02])
    p = dict(PARAMS, m2=4.5)
    text = urdf(**p).replace('<origin xyz="0.2 0 0" rpy="0 0 0"/>\n      <mass value="4.5"/>',
                             '<origin xyz="0.1 0 0.02" rpy="0 0 0"/>\n      <mass value="4.5"/>')
    f = tmp_path / "edited.urdf"
    f.write_text(text)
    ref = fditk.load_robot(str(f))
    q, dq = robot.random_state(2)
    for what in ("M", "g"):
        a = np.array(SymbolicDynamics(robot).function(what)(q))
        b = np.array(SymbolicDynamics(ref).function(what)(q))
        np.testing.assert_allclose(a, b, atol=1e-12)
    with pytest.raises(fditk.RobotModelError, match="no link"):
        robot.set_link_inertia("nolink", mass=1.0)


def test_with_effects_copies():
    robot = fditk.load_robot("ur5")
    r2 = robot.with_effects(fditk.ViscousFriction("elbow_joint", fv=2.0))
    assert robot.effects == () and len(r2.effects) == 1
    with pytest.raises(fditk.RobotModelError, match="no joint"):
        robot.with_effects(fditk.ViscousFriction("nope", fv=1.0))
    with pytest.raises(TypeError, match="unknown parameter"):
        fditk.ViscousFriction("elbow_joint", fc=1.0)
    assert robot.fingerprint() != r2.fingerprint()


def test_load_robot_logs_locked_joints(caplog, capsys):
    """``verbose`` logs the locked joints on the "fditk" logger (INFO), never prints."""
    import logging

    with caplog.at_level(logging.INFO, logger="fditk"):
        fditk.load_robot("panda", verbose=True)
    msgs = [r.getMessage() for r in caplog.records if r.name == "fditk"]
    assert any("panda: locked panda_finger_joint1, panda_finger_joint2" in m for m in msgs)
    assert all(r.levelno == logging.INFO for r in caplog.records if "locked" in r.getMessage())
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="fditk"):
        fditk.load_robot("panda")
    assert not [r for r in caplog.records if "locked" in r.getMessage()]
    assert capsys.readouterr().out == ""


def test_configuration_checks_columns():
    robot = fditk.load_robot("kinova")                  # continuous joints: nq > nv
    q = np.linspace(-1, 1, robot.nv)
    c = robot.configuration(q)
    assert c.shape == (robot.model.nq,) and robot.model.nq > robot.nv
    # the continuous joints as (cos q, sin q), the others as q: Pinocchio's own reading
    import pinocchio as pin

    dq_back = pin.difference(robot.model, pin.neutral(robot.model), c)
    np.testing.assert_allclose(dq_back, q, atol=1e-12)
    with pytest.raises(fditk.RobotModelError, match=r"q has 2 columns, robot 'kinova' has 6"):
        robot.configuration(np.zeros((4, 2)))
