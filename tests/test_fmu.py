"""FMU plants: export (FMI 3.0 model exchange), validation, agreement with an independent
simulation, closed-loop co-simulation with online residuals, and bad FMUs."""
import json
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest

import fditk
from fditk.fmu.cosim import cosimulate, parse_fault
from fditk.fdi.detector import FaultDetector, calibrate_thresholds
from fditk.fmu.export import FMUError, FMUPlant, export_robot_fmu


def test_export_validates_and_dumps(fmu_2r, capsys):
    import fmpy
    from fmpy.validation import validate_fmu

    robot, path = fmu_2r
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path))
    assert md.fmiVersion == "3.0" and md.modelExchange is not None
    names = {v.name for v in md.modelVariables}
    for j in robot.joint_names:
        assert {f"q_{j}", f"dq_{j}", f"tau_{j}", f"scale_{j}", f"bias_{j}",
                f"tau_applied_{j}"} <= names
    assert not any("(" in n and not n.startswith("der(") for n in names)
    fmpy.dump(str(path))
    assert "Model Exchange" in capsys.readouterr().out
    with zipfile.ZipFile(path) as z:
        assert "extra/org.fditk/model.toml" in z.namelist()
        assert any(n.startswith("binaries/") and n.endswith(".so") for n in z.namelist())


def test_fmu_agrees_with_pinocchio_simulation(fmu_2r):
    """Same plant, same zero-order-hold torques: the FMU stepped with RK4 and Pinocchio's ABA
    integrated by scipy (rtol 1e-10) agree to 1e-7 rad; the difference is RK4's step error."""
    import pinocchio as pin
    from scipy.integrate import solve_ivp

    robot, path = fmu_2r
    plant = FMUPlant(path)
    try:
        dt = 1e-3
        t = np.arange(0, 1.0 + dt / 2, dt)
        tau = np.column_stack([20 * np.sin(3 * t) + 5, 6 * np.cos(5 * t)])
        x0 = np.array([-1.0, 0.5, 0.2, -0.1])         # q1, q2, dq1, dq2
        names = plant.state_names
        plant.set_state([x0[["q_joint1", "q_joint2", "dq_joint1", "dq_joint2"].index(n)]
                         for n in names])
        iq = [names.index("q_joint1"), names.index("q_joint2")]
        X = [plant.x[iq].copy()]
        for k in range(len(t) - 1):
            plant.set(["tau_joint1", "tau_joint2"], tau[k])
            plant.step(dt, substeps=4)
            X.append(plant.x[iq].copy())
        X = np.array(X)
    finally:
        plant.close()
    m, d = robot.model, robot.model.createData()
    q, v = x0[:2].copy(), x0[2:].copy()
    Y = [q.copy()]
    for k in range(len(t) - 1):
        def f(_, y, k=k):
            return np.concatenate([y[2:], pin.aba(m, d, y[:2], y[2:], tau[k])])
        sol = solve_ivp(f, (t[k], t[k + 1]), np.concatenate([q, v]), rtol=1e-11, atol=1e-12)
        q, v = sol.y[:2, -1], sol.y[2:, -1]
        Y.append(q.copy())
    assert np.abs(X - np.array(Y)).max() < 1e-7


def test_closed_loop_fault_and_collision_detected_and_isolated(fmu_2r):
    robot, path = fmu_2r
    res = cosimulate(path, duration=4.0, noise_dq=2e-4, faults=[
        "actuator_loss@joint2:1.5-2.0:0.5", "collision@link2:3.0-3.3:20,0,-15"])
    # the online residual is the batch residual of the recorded log (trapezoid by default)
    assert res.method == "trapezoid"
    r_batch = fditk.MomentumResidual(robot, method="trapezoid").run(res.t, res.q, res.dq,
                                                                   res.tau)
    np.testing.assert_allclose(res.r, r_batch, atol=1e-9)
    nominal = res.t < 1.4
    thr = calibrate_thresholds(res.t[nominal], res.r[nominal], robot.joint_names)
    events = FaultDetector(robot, thr).detect(res.t, res.r, res.q)
    ev = [(e.kind, e.joints, e.link) for e in events]
    assert ev[0] == ("actuator", ["joint2"], None) and 1.5 <= events[0].start < 1.55
    coll = [e for e in events if e.kind == "collision"]
    assert len(coll) == 1 and coll[0].link == "link2" and 3.0 <= coll[0].start < 3.05
    F = np.array(coll[0].force)
    assert np.linalg.norm(F[[0, 2]] - [20, -15]) < 0.15 * 25
    # the residual reconstructs the lost torque (r opposite to the command)
    m = (res.t > 1.6) & (res.t < 2.0)
    lost = res.tau_applied[m, 1] - res.tau[m, 1]
    assert np.corrcoef(res.r[m, 1], lost)[0, 1] > 0.95


def test_bad_fmus_give_clear_errors(tmp_path, fmu_2r):
    robot, path = fmu_2r
    with pytest.raises(FMUError, match="no such FMU"):
        FMUPlant(tmp_path / "nope.fmu")
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip")
    with pytest.raises(FMUError, match="not a readable FMU"):
        FMUPlant(junk)
    # no binary for this platform
    nobin = tmp_path / "nobin.fmu"
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(nobin, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item.filename))
    with pytest.raises(FMUError, match="no binary for this platform"):
        FMUPlant(nobin)
    # FMI version mismatch
    v2 = tmp_path / "v2.fmu"
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(v2, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'fmiVersion="3.0"', b'fmiVersion="2.0"')
            zout.writestr(item, data)
    with pytest.raises(FMUError, match="FMI 2.0|not a readable FMU"):
        FMUPlant(v2)
    # wrong variable names: a plant without the inputs fditk drives
    plant = FMUPlant(path)
    try:
        with pytest.raises(FMUError, match="no variable"):
            plant.set(["torque_joint1"], [1.0])
    finally:
        plant.close()
    with pytest.raises(ValueError, match="expected KIND@TARGET"):
        parse_fault("actuator_loss joint2")
    with pytest.raises(ValueError, match="unknown joint"):
        cosimulate(path, duration=0.1, faults=["bias@knee:0-1:1"])


@pytest.mark.slow
def test_cli_fmu_export_and_cosim(tmp_path):
    fmu, js = tmp_path / "plant.fmu", tmp_path / "e.json"
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "fmu", "export", "planar_2r",
                        "--out", str(fmu), "--json", str(js)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert json.loads(js.read_text())["validation"] == [] and "no problems" in p.stdout
    log, cj = tmp_path / "log.csv", tmp_path / "c.json"
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "cosim", str(fmu), "--duration", "2",
                        "--fault", "actuator_loss@joint1:1.0-1.5:1.0", "--out", str(log),
                        "--json", str(cj)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    d = json.loads(cj.read_text())
    assert d["samples"] == 2001 and d["faults"][0]["kind"] == "actuator_loss"
    assert d["method"] == "trapezoid" and "residual trapezoid" in p.stdout
    lg = fditk.read_robot_log(log)
    assert lg.joints == ["joint1", "joint2"] and "r_joint1" in lg.extra
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "cosim", str(fmu), "--fault",
                        "collision@link2:1-2:1,2,3"], capture_output=True, text=True)
    assert p.returncode == 2 and "contact link" in p.stderr


@pytest.fixture(scope="module")
def pythonfmu_2r(tmp_path_factory):
    """An FMI 2.0 co-simulation FMU that fditk did not make: the lecture's 2R robot written
    by hand in closed form (M, c, g) and built with pythonfmu."""
    from pythonfmu.builder import FmuBuilder

    from pathlib import Path
    script = Path(__file__).parent / "plants" / "lecture_2r_pythonfmu.py"
    dest = tmp_path_factory.mktemp("pythonfmu")
    src = dest / "Lecture2R.py"
    shutil.copy(script, src)
    return FmuBuilder.build_FMU(src, dest=dest)


def test_third_party_fmi2_cosimulation_fmu(pythonfmu_2r):
    import fmpy

    md = fmpy.read_model_description(str(pythonfmu_2r))
    assert md.fmiVersion == "2.0" and md.coSimulation is not None
    robot = fditk.load_robot("planar_2r")
    res = cosimulate(pythonfmu_2r, robot, duration=2.0, noise_dq=1e-4,
                     faults=["bias@joint1:1.0-1.5:3.0"])
    # the hand-written plant and fditk's URDF model agree: the residual is noise until the
    # fault, then reconstructs it on joint 1 only
    quiet = (res.t > 0.3) & (res.t < 0.95)
    on = (res.t > 1.2) & (res.t < 1.5)
    assert np.abs(res.r[quiet]).max() < 0.1
    assert np.abs(res.r[on, 0] - 3.0).max() < 0.15
    assert np.abs(res.r[on, 1]).max() < 0.1


def test_casadi_reimports_the_fmu(fmu_2r):
    """casadi.DaeBuilder(name, fmu folder) gives the ODE of Pinocchio's ABA."""
    import casadi as ca
    import fmpy
    import pinocchio as pin

    robot, path = fmu_2r
    m, data = robot.model, robot.model.createData()
    d = fmpy.extract(str(path))
    try:
        dae = ca.DaeBuilder("reimport", str(d), {})
        assert dae.x() == ["q_joint1", "q_joint2", "dq_joint1", "dq_joint2"]
        ode = dae.create("ode", ["x", "u"], ["ode"])
        rng = np.random.default_rng(0)
        for _ in range(5):
            q, dq, tau = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2) * 5
            u = np.zeros(len(dae.u()))
            names = dae.u()
            u[names.index("tau_joint1")], u[names.index("tau_joint2")] = tau
            u[names.index("scale_joint1")] = u[names.index("scale_joint2")] = 1.0
            out = np.array(ode(np.concatenate([q, dq]), u)).ravel()
            np.testing.assert_allclose(out[:2], dq, atol=1e-12)
            np.testing.assert_allclose(out[2:], pin.aba(m, data, q, dq, tau), atol=1e-9)
    finally:
        shutil.rmtree(d, ignore_errors=True)


def test_fmi2_cosimulation_export_runs_and_validates(tmp_path):
    from fmpy.validation import validate_fmu

    fmu, js = tmp_path / "cs.fmu", tmp_path / "e.json"
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "fmu", "export", "planar_2r", "--fmi",
                        "2", "--contact-link", "link2", "--out", str(fmu), "--json", str(js)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    d = json.loads(js.read_text())
    assert d["fmi_version"] == "2.0" and d["kind"] == "co-simulation" and d["validation"] == []
    assert d["fmu_kind"] == "cs2"
    assert validate_fmu(str(fmu)) == []
    # the model travels inside: cosim needs no --robot, and a fault shows on its joint only
    res = cosimulate(fmu, duration=2.0, noise_dq=1e-4, faults=["actuator_loss@joint2:1.0-1.5:0.5"])
    on = (res.t > 1.2) & (res.t < 1.5)
    lost = res.tau_applied[on, 1] - res.tau[on, 1]
    assert np.abs(res.r[on, 1] - lost).max() < 0.05 * np.abs(lost).max() + 0.05
    assert np.abs(res.r[(res.t > 0.2) & (res.t < 0.95)]).max() < 0.1


def test_ft_sensor_output_and_sensor_fault_isolated(fmu_2r):
    """The 2R FMU's 2D force sensor: a contact is seen by the sensor (no F/T residual), a
    sensor bias shows on the adjoint residual's component alone, modulated by det J."""
    from fditk.residuals.ftsensor import ForceSensorResidual

    robot, path = fmu_2r
    res = cosimulate(path, duration=3.0, noise_dq=1e-4, faults=[
        "collision@link2:0.8-1.2:15,0,-10", "sensor_bias@x:2.0-2.6:3.0"])
    assert res.F_meas is not None
    assert np.allclose(res.F_meas[(res.t > 0.9) & (res.t < 1.1)], [15, 0, -10])
    # the sensor is at link2's centre of mass, where the contact acts
    from fditk.model.contact import contact_point
    assert np.allclose(contact_point(robot, "link2"), [0.2, 0, 0])
    import pinocchio as pin

    robot_pt = robot.copy()            # a sensor frame at that point
    m = robot_pt.model
    fid = m.getFrameId("link2")
    f = m.frames[fid]
    f.placement = pin.SE3(np.eye(3), np.array([0.2, 0.0, 0.0]))
    m.addFrame(pin.Frame("ft_sensor", f.parentJoint, f.placement, pin.FrameType.OP_FRAME))
    ft = ForceSensorResidual(robot_pt, "ft_sensor", axes=(0, 2), gain=50.0, method="trapezoid")
    rM, rF = ft.run(res.t, res.q, res.dq, res.tau, res.F_meas[:, [0, 2]])
    contact = (res.t > 0.9) & (res.t < 1.2)
    bias = (res.t > 2.2) & (res.t < 2.6)
    quiet = (res.t > 0.3) & (res.t < 0.75)
    noise = np.abs(rF[quiet]).max(axis=0)
    # a real contact, measured by the sensor: both residuals stay quiet
    assert np.abs(rF[contact]).max() < 5 * noise.max() + 0.02
    assert np.abs(rM[contact]).max() < 0.2
    # a sensor bias of +3 N on x: the true force is 3 N less than measured, f_F = -3
    det = np.array(ft.det.map(len(res.t))(res.q.T)).ravel()
    np.testing.assert_allclose(rF[bias, 0], -3.0 * det[bias], atol=0.05 * 3 * np.abs(det).max())
    assert np.abs(rF[bias, 1]).max() < 5 * noise[1] + 0.02


def test_soft_trunk_fmu_agrees_with_direct_simulation(tmp_path):
    """The trunk FMU (FMI 3.0 ME) and the direct CasADi simulation: same RHS, same RK4
    (10 substeps, inputs held over each 10 ms sample) -> the same states to round-off,
    through a tube-1 blockage that starts mid-run."""
    from fmpy.validation import validate_fmu

    from fditk_models.soft_trunk import export_fmu as export_trunk_fmu
    from fditk_models import soft_trunk as st

    path = export_trunk_fmu(tmp_path / "trunk.fmu")
    assert validate_fmu(str(path)) == []
    t, u = st.excitation(6.0, 100.0, rng=3)
    tc = 3.0
    ref = st.simulate_trunk(t, u, mode="tube1_blocked", fault_time=tc, noise=False)
    plant = FMUPlant(path)
    try:
        assert plant.state_names == ["x", "z", "vx", "vz", "p_1", "p_2", "p_3"]
        plant.set_state(ref["state"][0])
        X = [plant.x.copy()]
        for k in range(len(t) - 1):
            plant.set([f"u_{i}" for i in st.INPUTS], u[k])
            plant.set(["block_1"], [1.0 if t[k] >= tc else 0.0])
            X.append(plant.step(t[k + 1] - t[k], substeps=10).copy())
        X = np.array(X)
        np.testing.assert_allclose(X, ref["state"], rtol=1e-9, atol=1e-12)
        assert X[-1, 4] < 1e-3 * X[0, 4]    # the blocked chamber bled down
        plant.set(["offset_x"], [0.004])
        assert plant.get(["y_x"])[0] == pytest.approx(X[-1, 0] + 0.004, abs=1e-12)
    finally:
        plant.close()


def test_cli_exports_the_soft_trunk(tmp_path):
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "fmu", "export", "soft_trunk",
                        "--out", str(tmp_path / "t.fmu"), "--json", str(tmp_path / "t.json")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert json.loads((tmp_path / "t.json").read_text())["validation"] == []
    with zipfile.ZipFile(tmp_path / "t.fmu") as z:
        assert "extra/org.fditk/soft_trunk.toml" in z.namelist()
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "fmu", "export", "soft_trunk",
                        "--out", str(tmp_path / "t.fmu")], capture_output=True, text=True)
    assert p.returncode == 2 and "exists; pass --force" in p.stderr


def test_rk4_is_the_fourth_order_taylor_step_for_numpy_and_casadi():
    """On dx/dt = -a x one RK4 step of h multiplies x by 1 + z + z²/2 + z³/6 + z⁴/24,
    z = -a h (closed form); NumPy and CasADi callers get the same numbers."""
    import casadi as ca

    from fditk.model.plant import rk4

    a, h, x0, n = 3.0, 0.05, np.array([1.0, -2.0]), 3
    z = -a * h / n
    expect = x0 * (1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) ** n
    x_np = rk4(lambda t, x: -a * x, x0, h, substeps=n)
    xs, hs = ca.SX.sym("x", 2), ca.SX.sym("h")
    step = ca.Function("step", [xs, hs], [rk4(lambda t, x: -a * x, xs, hs, substeps=n)])
    np.testing.assert_allclose(x_np, expect, rtol=1e-15)
    np.testing.assert_allclose(np.array(step(x0, h)).ravel(), x_np, rtol=1e-15)
    # time-varying right-hand side: the stages see t, t + h/2, t + h (dx/dt = t: exact)
    assert rk4(lambda t, x: t, 0.0, 0.4, substeps=2, t=1.0) == pytest.approx(
        (1.4**2 - 1.0) / 2, rel=1e-14)
    with pytest.raises(ValueError, match="substeps must be a positive integer"):
        rk4(lambda t, x: x, x0, h, substeps=0)


def test_robot_plant_is_pinocchio_aba_with_faults_and_contact():
    """The one plant: ddq = ABA(q, dq, clip(scale tau) + bias + J_com^T F), with J_com the
    world-axes Jacobian of link2's centre of mass, computed by Pinocchio."""
    import pinocchio as pin

    from fditk.model.plant import robot_plant

    robot = fditk.load_robot("planar_2r")
    plant = robot_plant(robot, contact_link="link2")
    ref = robot.copy()
    m = ref.model
    f = m.frames[m.getFrameId("link2")]
    com = np.array(m.inertias[f.parentJoint].lever)
    fid = m.addFrame(pin.Frame("com2", f.parentJoint, f.placement * pin.SE3(np.eye(3), com),
                               pin.FrameType.OP_FRAME))
    d = m.createData()
    rng = np.random.default_rng(4)
    for _ in range(4):
        q, dq, tau = rng.normal(size=2), rng.normal(size=2), 10 * rng.normal(size=2)
        sc, bi, F = rng.uniform(0, 1, 2), rng.normal(size=2), 20 * rng.normal(size=3)
        lim = np.array([np.inf, 2.0])
        dx, tap = (np.array(v).ravel() for v in plant(np.r_[q, dq], tau, sc, bi, lim,
                                                        np.zeros(2), F))
        applied = np.clip(sc * tau, -lim, lim) + bi
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        J = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        np.testing.assert_allclose(tap, applied, atol=1e-14)
        np.testing.assert_allclose(dx[:2], dq, atol=0)
        np.testing.assert_allclose(dx[2:], pin.aba(m, d, q, dq, applied + J.T @ F), atol=1e-9)


def test_simulate_contact_defaults_to_the_centre_of_mass():
    """simulate's contact point defaults to the link's centre of mass: the contact torque
    in tau_fault is J_com(q)^T F (Pinocchio), not the frame origin's."""
    import pinocchio as pin

    robot = fditk.load_robot("planar_2r")
    t = np.arange(0, 0.2, 1e-3)
    F = np.tile([5.0, 0.0, -8.0], (t.size, 1))
    kw = dict(q0=[-1.0, 0.4], contact_frame="link2", contact_force=F)
    sim = fditk.simulate(robot, t, **kw)
    origin = fditk.simulate(robot, t, contact_point=[0, 0, 0], **kw)
    assert np.abs(sim.q_true - origin.q_true).max() > 1e-4
    m = robot.model
    f = m.frames[m.getFrameId("link2")]
    lever = np.array(m.inertias[f.parentJoint].lever)
    d = m.createData()
    for k in (0, t.size - 1):
        q = sim.q_true[k]
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        Jf = pin.getFrameJacobian(m, d, m.getFrameId("link2"), pin.LOCAL_WORLD_ALIGNED)
        R = d.oMf[m.getFrameId("link2")].rotation
        Jcom = Jf[:3] - pin.skew(R @ lever) @ Jf[3:]
        np.testing.assert_allclose(sim.tau_fault[k], Jcom.T @ F[k], atol=1e-10)


def test_export_errors_name_the_fix(tmp_path, fmu_2r, monkeypatch):
    from fditk.errors import OutputExistsError
    from fditk.fmu.export import export_dae_fmu, robot_plant_dae

    robot, path = fmu_2r
    with pytest.raises(OutputExistsError, match="force=True"):
        export_robot_fmu(robot, path)
    # an error of the plant builder surfaces as itself
    with pytest.raises(fditk.RobotModelError, match="no frame 'nolink'"):
        export_robot_fmu(robot, tmp_path / "bad.fmu", contact_link="nolink")
    assert not (tmp_path / "bad.fmu").exists()
    with pytest.raises(TypeError, match="not a DaeBuilder"):
        export_dae_fmu(robot_plant_dae(robot), tmp_path / "x.fmu")
    with pytest.raises(ValueError, match="kind='cs4'; choose one of"):
        export_robot_fmu(robot, tmp_path / "k.fmu", kind="cs4")
    monkeypatch.setattr("shutil.which", lambda name: None)
    with pytest.raises(FMUError, match="no C compiler .* install gcc"):
        export_robot_fmu(robot, tmp_path / "nocc.fmu")
    assert not (tmp_path / "nocc.fmu").exists()


def test_cosim_residual_method_is_the_generators(fmu_2r):
    """method="euler" runs the Euler generator online: the batch Euler residual of the
    recorded log, and not the trapezoid one."""
    robot, path = fmu_2r
    res = cosimulate(path, duration=0.6, method="euler", faults=["bias@joint1:0.3-0.6:2.0"])
    assert res.method == "euler" and res.to_dict()["method"] == "euler"
    log = (res.t, res.q, res.dq, res.tau)
    np.testing.assert_allclose(res.r, fditk.MomentumResidual(robot, method="euler").run(*log),
                               atol=1e-9)
    trap = fditk.MomentumResidual(robot, method="trapezoid").run(*log)
    assert np.abs(res.r - trap).max() > 1e-6
    with pytest.raises(ValueError, match="method='rk4'; choose 'trapezoid' or 'euler'"):
        cosimulate(path, duration=0.1, method="rk4")


@pytest.mark.slow
def test_export_all_script_exports_and_validates_every_plant(tmp_path):
    """fmu/export_all.py (``make fmus``): every registered plant, each fmpy-valid, and the
    working directory untouched."""
    import os
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    before = sorted(os.listdir(tmp_path))
    p = subprocess.run([sys.executable, str(root / "fmu" / "export_all.py"),
                        str(tmp_path / "build")], capture_output=True, text=True,
                       cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert sorted(os.listdir(tmp_path)) == sorted(before + ["build"])
    names = {f"{stem}{suffix}.fmu" for stem in ("planar_2r", "planar_2r_contact", "soft_trunk",
                                                "soft_trunk_lagged", "soft_arm3d")
             for suffix in ("", "_cs3", "_cs2")}
    assert {f.name for f in (tmp_path / "build").iterdir()} == names
    for n in names:
        assert f"{n} " in p.stdout
    assert "15 FMUs" in p.stdout and "all valid" in p.stdout and "dead time" in p.stdout
    import fmpy

    md = fmpy.read_model_description(str(tmp_path / "build" / "planar_2r_contact.fmu"))
    assert {"F_x", "F_meas_z"} <= {v.name for v in md.modelVariables}
    # a second run without --force refuses to replace them
    p = subprocess.run([sys.executable, str(root / "fmu" / "export_all.py"),
                        str(tmp_path / "build")], capture_output=True, text=True)
    assert p.returncode != 0 and "exists" in p.stderr


def test_export_all_script_exits_nonzero_on_a_problem(tmp_path, monkeypatch, capsys):
    """A validation problem or an FMU that does not run here: listed, and exit code 1."""
    import importlib.util
    from pathlib import Path

    from fditk.fmu.catalog import FMUExport

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("export_all", root / "fmu" / "export_all.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    good = FMUExport(tmp_path / "a.fmu", "a", "3.0", "model exchange", runs="ok")
    bad = FMUExport(tmp_path / "b.fmu", "b", "3.0", "model exchange",
                    ["Variable 'x' has no start value"], runs="ok")
    broken = FMUExport(tmp_path / "c.fmu", "c", "2.0", "co-simulation", runs="no binary")
    monkeypatch.setattr(mod, "export_all", lambda out, **kw: [good, bad, broken])
    assert mod.main(tmp_path) == 1
    out = capsys.readouterr().out
    assert "has no start value" in out and "no binary" in out and "2 with problems" in out
    monkeypatch.setattr(mod, "export_all", lambda out, **kw: [good])
    assert mod.main(tmp_path) == 0


# ------------------------------------------------------------ FMU archives are untrusted
def _variant(src, dst, change=lambda name, data: (name, data), extra=()):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            out = change(item.filename, zin.read(item.filename))
            if out is not None:
                zout.writestr(out[0], out[1])
        for name, data in extra:
            zout.writestr(name, data)
    return dst


def _fditk_temp_folders():
    import glob
    import tempfile

    return set(glob.glob(f"{tempfile.gettempdir()}/fditk-fmu-*")) | \
        set(glob.glob(f"{tempfile.gettempdir()}/tmp*"))


@pytest.mark.parametrize("case, match", [
    ("absolute", r"entry '/tmp/fditk_planted\.txt' is an absolute path"),
    ("backslash", r"entry 'binaries\\\\x86_64-linux\\\\.*' has a backslash"),
    ("dotdot", r"entry '\.\./\.\./fditk_up\.toml' climbs out of the archive"),
    ("garbage_binary", r"the FMU.s binary .* cannot be loaded here .*invalid ELF header"),
    ("bomb", r"unpacks to \d+ bytes, more than \d+ \(a zip bomb\?\)"),
])
def test_hostile_fmu_archives_are_refused_and_leave_nothing(tmp_path, fmu_2r, case, match,
                                                            monkeypatch):
    """Absolute, backslash or '..' entry names, a garbage binary, a zip bomb: an FMUError
    naming the file and entry, nothing unpacked outside a private folder, and that folder
    removed (before: tracebacks, 840 MB in /tmp, /tmp/tmp* folders left).  The temporary
    folder is this test's own (TMPDIR), so what other tests running beside it build there
    does not count."""
    import hashlib
    import subprocess
    import sys
    import tempfile

    from fditk.fmu.stepping import open_plant

    _, path = fmu_2r
    private = tmp_path / "tmpdir"
    private.mkdir()
    monkeypatch.setenv("TMPDIR", str(private))
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    f = tmp_path / f"{case}.fmu"
    if case == "absolute":
        _variant(path, f, extra=[("/tmp/fditk_planted.txt", b"x")])
    elif case == "backslash":
        _variant(path, f, lambda n, d: (n.replace("/", "\\") if n.startswith("binaries")
                                        else n, d))
    elif case == "dotdot":
        _variant(path, f, extra=[("../../fditk_up.toml", b"x")])
    elif case == "garbage_binary":
        _variant(path, f, lambda n, d: (n, bytes(len(d)) if n.endswith(".so") else d))
    else:
        _variant(path, f)
        with zipfile.ZipFile(f, "a", compression=zipfile.ZIP_DEFLATED) as z, \
                z.open("resources/zeros.bin", "w", force_zip64=True) as out:
            chunk = bytes(1 << 24)
            for _ in range(17):                       # 272 MiB of zeros, ~270 kB packed
                out.write(chunk)
    before = _fditk_temp_folders()
    digest = hashlib.sha256(f.read_bytes()).hexdigest()
    with pytest.raises(FMUError, match=f"{case}.fmu: " + match):
        open_plant(f)
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "cosim", f, "--robot", "planar_2r",
                        "--duration", "0.1", "--out", tmp_path / "o.csv", "--json",
                        tmp_path / "o.json"], capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert f"{case}.fmu" in p.stderr
    assert not (tmp_path / "o.csv").exists() and not (tmp_path / "o.json").exists()
    assert _fditk_temp_folders() <= before
    assert not __import__("os").path.exists("/tmp/fditk_planted.txt")
    assert hashlib.sha256(f.read_bytes()).hexdigest() == digest


def test_fmu_setters_refuse_values_outside_min_max(fmu_2r):
    """fditk's FMUs return fmi3Error for a value outside the declared min/max (and NaN):
    payload_mass = -5 is refused, by fditk's plant and by fmpy's own simulate_fmu."""
    import fmpy

    from fditk.fmu.stepping import open_plant

    _, path = fmu_2r
    plant = open_plant(path)
    try:
        plant.set(["payload_mass"], [1.5])
        assert plant.get(["payload_mass"])[0] == 1.5
        for bad in (-5.0, float("nan")):
            with pytest.raises(FMUError, match=r"refused payload_mass = .*declared "
                                               r"payload_mass in \[0\.0, inf\]"):
                plant.set(["payload_mass"], [bad])
        assert plant.get(["payload_mass"])[0] == 1.5           # unchanged
        with pytest.raises(FMUError, match="refused"):           # all or nothing
            plant.set(["payload_mass", "link_mass_joint1"], [2.0, -1.0])
        assert plant.get(["payload_mass"])[0] == 1.5
    finally:
        plant.close()
    with pytest.raises(Exception, match="fmi3SetFloat64 failed"):
        fmpy.simulate_fmu(str(path), stop_time=0.01, start_values={"payload_mass": -5.0})


@pytest.mark.slow
def test_fmi2_setters_refuse_values_outside_min_max(tmp_path):
    from fditk.fmu.stepping import open_plant

    path = export_robot_fmu(fditk.load_robot("planar_2r"), tmp_path / "cs2.fmu", kind="cs2")
    plant = open_plant(path)
    try:
        with pytest.raises(FMUError, match=r"refused payload_mass = -5\.0"):
            plant.set(["payload_mass"], [-5.0])
        plant.set(["payload_mass"], [0.5])
    finally:
        plant.close()
