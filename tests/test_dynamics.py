"""Symbolic CasADi dynamics against Pinocchio's numeric algorithms on every robot."""
import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

import fditk
from fditk.model.dynamics import SymbolicDynamics

ROBOTS = sorted(fditk.ROBOTS)


@pytest.mark.parametrize("name", ROBOTS)
def test_matches_pinocchio(name):
    robot = fditk.load_robot(name)
    dyn = SymbolicDynamics(robot)
    fM, fg, fC = dyn.function("M"), dyn.function("g"), dyn.function("C")
    fp, fb = dyn.function("p"), dyn.function("beta")
    last = robot.model.frames[-1].name
    fJ = ca.Function("J", [dyn.q], [dyn.frame_jacobian(last)])
    fJl = ca.Function("Jl", [dyn.q], [dyn.frame_jacobian(last, "LOCAL")])
    m = robot.model
    d = m.createData()
    fid = m.getFrameId(last)
    for seed in range(4):
        q, dq = robot.random_state(seed)
        qc = robot.configuration(q)
        M = pin.crba(m, d, qc)
        M = np.triu(M) + np.triu(M, 1).T
        g = pin.computeGeneralizedGravity(m, d, qc)
        C = pin.computeCoriolisMatrix(m, d, qc, dq)
        np.testing.assert_allclose(np.array(fM(q)), M, atol=1e-10, rtol=0)
        np.testing.assert_allclose(np.array(fg(q)).ravel(), g, atol=1e-10, rtol=0)
        np.testing.assert_allclose(np.array(fC(q, dq)), C, atol=1e-10, rtol=0)
        np.testing.assert_allclose(np.array(fp(q, dq)).ravel(), M @ dq, atol=1e-10, rtol=0)
        np.testing.assert_allclose(np.array(fb(q, dq)).ravel(), g - C.T @ dq, atol=1e-10, rtol=0)
        J = pin.computeFrameJacobian(m, d, qc, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(np.array(fJ(q)), J, atol=1e-10, rtol=0)
        J = pin.computeFrameJacobian(m, d, qc, fid, pin.LOCAL)
        np.testing.assert_allclose(np.array(fJl(q)), J, atol=1e-10, rtol=0)


def test_coriolis_identity():
    """dM/dt = C + C^T (skew-symmetry of dM/dt - 2C), and C^T dq = dT/dq."""
    robot = fditk.load_robot("ur5")
    dyn = SymbolicDynamics(robot)
    Md = ca.jtimes(dyn.mass_matrix, dyn.q, dyn.dq)
    f = ca.Function("f", [dyn.q, dyn.dq], [Md - dyn.coriolis_matrix - dyn.coriolis_matrix.T,
                                            dyn.coriolis_matrix.T @ dyn.dq - dyn.dT_dq])
    q, dq = robot.random_state(3)
    a, b = f(q, dq)
    assert np.abs(np.array(a)).max() < 1e-10
    assert np.abs(np.array(b)).max() < 1e-10


def test_continuous_joints_use_angles():
    robot = fditk.load_robot("kinova")
    assert robot.nq == 9 and robot.nv == 6
    assert robot.joint_kinds.count("continuous") == 3
    lim = robot.limits["j2s6s200_joint_1"]
    assert lim["lower"] == -np.inf and lim["upper"] == np.inf
    dyn = SymbolicDynamics(robot)
    fM = dyn.function("M")
    q, _ = robot.random_state(0)
    q2 = q.copy()
    q2[0] += 2 * np.pi    # continuous joint: same configuration one turn later
    np.testing.assert_allclose(np.array(fM(q)), np.array(fM(q2)), atol=1e-12)


def test_prismatic_joint_kept_panda_fingers():
    robot = fditk.load_robot("panda", keep=["panda_finger_joint1"])
    assert "panda_finger_joint1" in robot.joint_names
    assert robot.joint_kinds[-1] == "prismatic"
    dyn = SymbolicDynamics(robot)
    q, dq = robot.random_state(1)
    m = robot.model
    d = m.createData()
    M = pin.crba(m, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    np.testing.assert_allclose(np.array(dyn.function("M")(q)), M, atol=1e-10)
    np.testing.assert_allclose(np.array(dyn.function("g")(q)).ravel(),
                               pin.computeGeneralizedGravity(m, d, q), atol=1e-10)


def test_energy_is_consistent():
    """T = 1/2 dq^T M dq, V matches Pinocchio's potential energy."""
    robot = fditk.load_robot("xarm7")
    dyn = SymbolicDynamics(robot)
    q, dq = robot.random_state(5)
    T, V = dyn.function("energy")(q, dq)
    M = np.array(dyn.function("M")(q))
    assert float(T) == pytest.approx(0.5 * dq @ M @ dq, rel=1e-12)
    d = robot.model.createData()
    assert float(V) == pytest.approx(pin.computePotentialEnergy(robot.model, d, q), abs=1e-9)
