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


DERIVED = ["ur5", "panda", "kinova", "planar_2r", "so101"]


def _pin_M(robot, d, q):
    M = pin.crba(robot.model, d, robot.configuration(q))
    return np.triu(M) + np.triu(M, 1).T


@pytest.mark.parametrize("name", DERIVED)
def test_mass_matrix_rate_and_dT_dq_match_pinocchio(name):
    """dM/dt along dq and dT/dq from fditk's graph against Pinocchio.

    References: a central difference of Pinocchio's ``crba`` along ``dq``, Pinocchio's
    ``computeCoriolisMatrix`` (``dM/dt = C + C^T`` in Pinocchio), a central difference
    of ``computeKineticEnergy`` in ``q`` and the nonlinear effects of ``rnea``.
    """
    robot = fditk.load_robot(name)
    dyn = SymbolicDynamics(robot)
    f = ca.Function("f", [dyn.q, dyn.dq],
                    [ca.jtimes(dyn.mass_matrix, dyn.q, dyn.dq), dyn.dT_dq,
                     dyn.coriolis_matrix @ dyn.dq + dyn.gravity])
    m = robot.model
    d = m.createData()
    eps = 1e-6
    for seed in range(3):
        q, dq = robot.random_state(seed)
        qc = robot.configuration(q)
        Md, dTdq, nle = (np.array(x) for x in f(q, dq))
        Md_fd = (_pin_M(robot, d, q + eps * dq) - _pin_M(robot, d, q - eps * dq)) / (2 * eps)
        scale = max(1.0, np.abs(Md_fd).max())
        np.testing.assert_allclose(Md, Md_fd, atol=1e-6 * scale, rtol=0)
        C = pin.computeCoriolisMatrix(m, d, qc, dq)
        np.testing.assert_allclose(Md, C + C.T, atol=1e-10, rtol=0)
        dT_fd = np.empty(robot.nv)
        for i in range(robot.nv):
            e = np.zeros(robot.nv)
            e[i] = eps
            dT_fd[i] = (pin.computeKineticEnergy(m, d, robot.configuration(q + e), dq)
                        - pin.computeKineticEnergy(m, d, robot.configuration(q - e), dq)) / (2 * eps)
        np.testing.assert_allclose(dTdq.ravel(), dT_fd, atol=1e-6 * max(1.0, np.abs(dT_fd).max()),
                                   rtol=0)
        np.testing.assert_allclose(nle.ravel(), pin.rnea(m, d, qc, dq, np.zeros(robot.nv)),
                                   atol=1e-10, rtol=0)
        assert np.abs(Md).max() > 1e-3 and np.abs(dTdq).max() > 1e-6     # non-trivial states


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


@pytest.mark.parametrize("name", ["xarm7", "ur5", "kinova", "planar_2r"])
def test_energy_matches_pinocchio(name):
    """T and V against Pinocchio's computeKineticEnergy / computePotentialEnergy."""
    robot = fditk.load_robot(name)
    dyn = SymbolicDynamics(robot)
    fE = dyn.function("energy")
    d = robot.model.createData()
    for seed in range(3):
        q, dq = robot.random_state(seed + 5)
        qc = robot.configuration(q)
        T, V = (float(x) for x in fE(q, dq))
        assert T > 0
        assert T == pytest.approx(pin.computeKineticEnergy(robot.model, d, qc, dq), rel=1e-12)
        assert V == pytest.approx(pin.computePotentialEnergy(robot.model, d, qc), abs=1e-9)
