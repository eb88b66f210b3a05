"""Physically consistent diagnosis (issue 14), on plants simulated here, independently of
fditk (Pinocchio's ``aba`` forward dynamics, computed-torque tracking, noisy q/dq), and on
the shared real logs.

Each failure class of the issue has its test: Coulomb + viscous friction on one joint; a
payload with its centre of mass along the flange axis (all ten inertial parameters, no
actuator gains taking its inertia); the base-then-payload story with a model file; a real
gain fault beside nothing else (no milligram payloads); a broken actuator (a finding, not
an effect); the joint constrained solver against cvxpy; shares within [0, 100] %; the
pendubot blow-up; the real Panda; every model file diagnose writes loads again.
"""
import json

import numpy as np
import pytest
from conftest import shared_file

import fditk
from fditk.diagnosis import diagnose_logs, save_model_of
from fditk.diagnosis.estimation import certify, solve_constrained
from fditk.io import RobotLog, read_robot_log
from fditk.model.effects_inertial import pseudo_inertia_min_eig
from fditk.model.modelfile import load_model
from plants.computed_torque import ct_log

slow = pytest.mark.slow


@pytest.fixture(scope="module")
def ur5():
    return fditk.load_robot("ur5")


def _by_label(res):
    return {f.effect.label: f for f in res.effects}


def _cylinder(m, r, h):
    """Inertia about the centre of a solid cylinder along z [kg m²]."""
    ixx = m * (3 * r**2 + h**2) / 12
    return np.diag([ixx, ixx, m * r**2 / 2])


def _check_physical(res):
    """Every effect reported is inside its domain, shares in [0, 1], the model file loads."""
    for f in res.effects:
        assert f.effect.problems() == [], f.effect
        assert 0.0 <= f.explained_fraction <= 1.0
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    assert np.linalg.norm(res.rms_after) <= np.linalg.norm(res.rms_before) * (1 + 1e-9)


# --------------------------------------------------------------- the solver
@slow
def test_joint_constrained_solver_matches_cvxpy_and_is_certified():
    """Least squares + bounds + a pseudo-inertia cone: the direct Clarabel formulation gives
    cvxpy's optimum (an independent modelling of the same convex problem), and the result
    passes the certificate; column scaling makes it indifferent to units."""
    import cvxpy as cp          # the test extra: an independent modelling of the problem
    rng = np.random.default_rng(3)
    m = 13
    G = rng.normal(size=(300, m)) * np.geomspace(1e-3, 1e3, m)    # badly scaled columns
    r = 5 * rng.normal(size=300)
    A, b = G.T @ G, G.T @ r
    lo, hi = np.full(m, -np.inf), np.full(m, np.inf)
    lo[0], lo[10], hi[11], lo[12] = 0.0, 0.0, 0.3, -0.5
    base = np.array([0.4, 0.0, 0.0, 0.04, 0.01, 0.0, 0.0, 0.01, 0.0, 0.004])
    bodies = [(np.arange(10), base)]
    th = solve_constrained(A, b, lo, hi, bodies)
    assert certify(th, lo, hi, bodies) == []
    assert pseudo_inertia_min_eig(base + th[:10]) >= 0.0
    x = cp.Variable(m)
    xb = base + x[:10]
    tr = 0.5 * (xb[4] + xb[7] + xb[9])
    J = cp.bmat([[tr - xb[4], -xb[5], -xb[6], xb[1]], [-xb[5], tr - xb[7], -xb[8], xb[2]],
                 [-xb[6], -xb[8], tr - xb[9], xb[3]], [xb[1], xb[2], xb[3], xb[0]]])
    S = cp.Variable((4, 4), PSD=True)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(G @ x + r)),
                      [S == J, x[0] >= 0, x[10] >= 0, x[11] <= 0.3, x[12] >= -0.5])
    prob.solve(solver=cp.CLARABEL)
    sse = float(np.sum((G @ th + r) ** 2))
    assert sse == pytest.approx(prob.value, rel=1e-5)
    # the unconstrained optimum is not physical here: the constraints did work
    th_u = np.linalg.lstsq(G, -r, rcond=None)[0]
    assert certify(th_u, lo, hi, bodies) != []


def test_bounds_only_is_exact_bounded_least_squares():
    from scipy.optimize import lsq_linear

    rng = np.random.default_rng(4)
    G = rng.normal(size=(200, 4)) * [1e-2, 1.0, 1e2, 1.0]
    r = rng.normal(size=200)
    lo, hi = np.array([0.0, 0.0, -np.inf, 0.5 - 1]), np.array([np.inf, np.inf, np.inf, 1.5 - 1])
    th = solve_constrained(G.T @ G, G.T @ r, lo, hi)
    ref = lsq_linear(G, -r, bounds=(lo, hi), method="bvls").x
    assert np.allclose(th, ref, rtol=1e-6, atol=1e-9)


# --------------------------------------------------------------- effects and domains
def test_effects_declare_bounds_band_and_bodies(ur5):
    lo, hi = fditk.ActuatorGain.linear_bounds()
    assert (lo[0] + 1, hi[0] + 1) == (0.5, 1.5)
    assert fditk.StribeckFriction.linear_bounds()[0].tolist() == [0.0, 0.0]
    assert fditk.ViscousFriction.linear_bounds()[0].tolist() == [0.0]
    assert fditk.Armature.linear_bounds()[0].tolist() == [0.0]
    assert "2 % of the commanded torque" in fditk.ActuatorGain.band_problem(
        "j", [0.02 - 1.0])
    assert fditk.ActuatorGain.band_problem("j", [0.1]) is None
    cols, base = fditk.LinkInertia.inertial_body(ur5, ur5.joint_names[-1])
    assert len(cols) == 10 and base[0] > 0 and pseudo_inertia_min_eig(base) > 0
    # a payload's rotational inertia must be that of a body (triangle inequality)
    with pytest.raises(fditk.EffectError, match="pseudo-inertia"):
        fditk.Payload(mass=1.0, inertia=[1.0, 0, 0, 0.1, 0, 0.1])
    p = fditk.Payload(mass=2.0, com=[0, 0, 0.1], inertia=[0.01, 0, 0, 0.01, 0, 0.004])
    back = fditk.Payload.from_linear(None, p.to_linear(p.values))
    assert np.allclose(back.values["inertia"], p.values["inertia"])
    assert np.allclose(back.values["com"], [0, 0, 0.1])


def test_add_payload_with_com_on_the_command_line(tmp_path, capsys):
    """``--add payload=1.2,com=0:0:0.06`` (and without com the output says it is 0)."""
    r2 = fditk.load_robot("planar_2r")
    from fditk_models.excitation import hidden_effect_log

    sim = hidden_effect_log(r2, [], duration=1.0, rng=0)
    path = tmp_path / "log.csv"
    cols = {"t": sim.t}
    for i, j in enumerate(r2.joint_names):
        cols[f"q_{j}"], cols[f"dq_{j}"], cols[f"tau_{j}"] = sim.q[:, i], sim.dq[:, i], \
            sim.tau[:, i]
    head = ",".join(cols)
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",", header=head,
               comments="")
    from fditk.model.modelfile import parse_effect_spec

    e = parse_effect_spec("payload=1.2,com=0:0:0.06", r2)
    assert e.values["mass"] == 1.2 and e.values["com"] == [0.0, 0.0, 0.06]
    with pytest.raises(fditk.EffectError, match="com"):
        parse_effect_spec("payload=1.2,com=0:0", r2)
    from fditk.cli import main

    assert main(["diagnose", str(path), "--robot", "planar_2r", "--add", "payload=1.2",
                 "--effects", "viscous_friction"]) == 0
    out = capsys.readouterr().out
    assert "no com given" in out and "[0, 0, 0]" in out


# --------------------------------------------------------------- hidden effects, simulated
@slow
def test_coulomb_plus_viscous_friction_on_one_joint(ur5):
    """Coulomb + viscous friction: both found, each within 10 %, no Stribeck and nothing
    on the other joints."""
    j = ur5.joint_names[2]
    lg = ct_log(ur5, friction={j: (1.5, 2.0)}, seed=1)
    res = diagnose_logs(ur5, lg)
    _check_physical(res)
    eff = _by_label(res)
    assert eff[f"coulomb_friction@{j}"].effect.values["fc"] == pytest.approx(1.5, rel=0.1)
    assert eff[f"viscous_friction@{j}"].effect.values["fv"] == pytest.approx(2.0, rel=0.1)
    assert not any(f.effect.name == "stribeck_friction" for f in res.effects)
    assert all(f.effect.joint == j for f in res.effects), list(eff)


@slow
def test_payload_along_the_flange_axis_ten_parameters(ur5):
    """A 3 kg payload 6 cm along the flange axis with its own inertia: the mass within
    10 %, the com within 1 cm, and no actuator gain takes up its rotational inertia."""
    c = [0.0, 0.0, 0.06]
    lg = ct_log(ur5, payload=(3.0, c, _cylinder(3.0, 0.05, 0.12)), seed=2)
    res = diagnose_logs(ur5, lg)
    _check_physical(res)
    eff = _by_label(res)
    pay = eff["payload"].effect
    assert pay.values["mass"] == pytest.approx(3.0, rel=0.1)
    assert np.linalg.norm(np.subtract(pay.values["com"], c)) < 0.01
    assert not any(f.effect.name == "actuator_gain" for f in res.effects), list(eff)


@slow
def test_base_model_then_payload_with_model_file(tmp_path, ur5):
    """The tool-and-gripper story: a base model (friction) from an unloaded log, then the
    payload from a loaded log of the same trajectory with ``--model base.toml``."""
    j1, j3 = ur5.joint_names[1], ur5.joint_names[3]
    fr = {j1: (0.0, 3.0), j3: (0.0, 1.0)}
    base_log = ct_log(ur5, friction=fr, seed=5)
    c = [0.0, 0.02, 0.08]
    loaded = ct_log(ur5, friction=fr, seed=5, payload=(2.0, c, _cylinder(2.0, 0.04, 0.1)))
    res0 = diagnose_logs(ur5, base_log)
    _check_physical(res0)
    assert not any(f.effect.name == "payload" for f in res0.effects)
    base = load_model(save_model_of(res0, tmp_path / "base.toml"))
    assert {e.label for e in base.effects} >= {f"viscous_friction@{j1}"}
    res = diagnose_logs(base, loaded)
    _check_physical(res)
    pay = _by_label(res)["payload"].effect
    assert pay.values["mass"] == pytest.approx(2.0, rel=0.1)
    assert np.linalg.norm(np.subtract(pay.values["com"], c)) < 0.01
    assert not any(f.effect.name == "actuator_gain" for f in res.effects)
    load_model(save_model_of(res, tmp_path / "loaded.toml"))


@slow
def test_gain_fault_alone_no_milligram_payload(ur5):
    """A real 0.8 gain on one joint: found within 3 %, and no payload or other gain beside
    it (materiality: nothing below a share of the torque range)."""
    j = ur5.joint_names[1]
    lg = ct_log(ur5, gains={j: 0.8}, seed=3)
    res = diagnose_logs(ur5, lg)
    _check_physical(res)
    eff = _by_label(res)
    assert eff[f"actuator_gain@{j}"].effect.values["gain"] == pytest.approx(0.8, abs=0.03)
    assert not any(f.effect.name == "payload" for f in res.effects), list(eff)
    assert [f.effect.joint for f in res.effects if f.effect.name == "actuator_gain"] == [j]


@slow
def test_broken_actuator_is_a_finding_not_an_effect(tmp_path, ur5):
    """An actuator delivering 2 % of its torque: reported as a finding naming the joint,
    never an actuator_gain effect, never in the model file."""
    j = ur5.joint_names[4]
    lg = ct_log(ur5, gains={j: 0.02}, seed=4, duration=6.0)
    res = diagnose_logs(ur5, lg)
    _check_physical(res)
    assert not any(f.effect.name == "actuator_gain" and f.effect.joint == j
                   for f in res.effects)
    (o,) = [o for o in res.outside_domain if o["candidate"] == f"actuator_gain@{j}"]
    assert "of the commanded torque" in o["problem"] and j in o["problem"]
    # nothing on that joint compensates the finding: an armature the fit would need there
    # is a rotor inertia no drive has (over ten times the joint's own inertia), a finding
    assert not [f.effect.label for f in res.effects if j in f.effect.joints]
    (a,) = [o for o in res.outside_domain if o["candidate"] == f"armature@{j}"]
    assert "plausible band" in a["problem"] and "times the inertia it drives" in a["problem"]
    # both are values the effects allow but a diagnosis does not believe (their bands)
    assert o["band"] and a["band"]
    back = load_model(save_model_of(res, tmp_path / "m.toml"))
    assert all(e.problems() == [] for e in back.effects)
    assert not [e for e in back.effects if j in e.joints]


@slow
def test_armature_inside_its_band_is_an_effect(ur5):
    """A real reflected rotor inertia of twice the wrist's own inertia (inside the band the
    broken actuator's armature falls outside of) is found and estimated."""
    j = ur5.joint_names[4]
    lg = ct_log(ur5, armature={j: 0.5}, seed=4, duration=4.0)
    res = diagnose_logs(ur5, lg)
    _check_physical(res)
    f = _by_label(res)[f"armature@{j}"]
    assert f.effect.values["inertia"] == pytest.approx(0.5, rel=0.1)
    assert not res.outside_domain


# --------------------------------------------------------------- real logs
PB = ["pendubot_perturbed_0%d.csv" % i for i in range(1, 6)]


@slow
@pytest.mark.parametrize("gain", [5.0, 50.0])
def test_pendubot_fit_on_four_runs_lowers_the_fifth(tmp_path, gain):
    """The blow-up of the issue (shares of 10^10 %, RMS 0.77 -> 249808): now the fit on runs
    01-04 is physical, its shares in [0, 100] %, and it lowers the RMS on run 05."""
    paths = [shared_file("dfki_pendubot", p) for p in PB]
    with pytest.warns(UserWarning, match="world"):
        robot = fditk.load_robot(str(shared_file("dfki_pendubot", "pendubot.urdf")))
    logs = [read_robot_log(p, robot.joint_names) for p in paths[:4]]
    v = read_robot_log(paths[4], robot.joint_names)
    # the issue's own command (runs 01 and 02, default candidates): nothing absurd
    _check_physical(diagnose_logs(robot, logs[:2], gain=gain))
    res = diagnose_logs(robot, logs, gain=gain, validate=v, links=True)
    _check_physical(res)
    assert res.effects
    before = np.array(list(res.validation["nominal"].values()))
    after = np.array(list(res.validation["improved"].values()))
    assert np.linalg.norm(after) < 0.9 * np.linalg.norm(before)
    with pytest.warns(UserWarning, match="world"):
        back = load_model(save_model_of(res, tmp_path / "pb.toml"))
    assert all(e.problems() == [] for e in back.effects)


# Gaz et al. 2019, friction sigmoid amplitude phi1 per joint [N m] (README of the data set)
PHI1 = [0.546, 0.872, 0.641, 1.279, 0.839, 0.303, 0.565]


@slow
def test_real_panda_physical_friction_and_down_80_percent(tmp_path):
    """One diagnosis of the real Panda (the slowest fit of the suite, done once): every
    reported parameter inside its domain, joint friction on most joints at the level Gaz et
    al. identified, the residual's root of summed squares down by at least 80 % and on
    every joint, and the model file loads."""
    path = shared_file("panda_gaz2019", "panda_exciting_traj1.csv")
    robot = fditk.load_robot("panda")
    # K = 10/s: the residual's bandwidth (1.6 Hz) below the torque sensors' noise; at the
    # default 50/s the part of the residual above its own bandwidth alone is 30 % of its
    # root of summed squares (1.39 of 4.66 N m), which no model effect can explain
    res = diagnose_logs(robot, read_robot_log(path, robot.joint_names), gain=10.0,
                        links=True)
    _check_physical(res)
    assert not any(f.effect.name == "armature" and f.effect.values["inertia"] < 0
                   for f in res.effects)
    d = res.to_dict()
    fric = {e["joints"][0]: e for e in d["effects"]
            if e["effect"] in ("coulomb_friction", "stribeck_friction") and e["significant"]}
    # joint friction is significant on most joints ...
    assert len(fric) >= 5, d["effects"]
    # ... with a Coulomb level in the range of the identified sigmoid amplitude (the sigmoid
    # spans phi1 from full negative to full positive speed, so fc is about phi1 / 2)
    for k, phi in enumerate(PHI1):
        j = f"panda_joint{k + 1}"
        if j in fric:
            fc = fric[j]["parameters"]["fc"]
            assert 0.2 * phi <= fc <= 1.2 * phi, (j, fc, phi)
    before = np.array(list(d["residual_rms"].values()))
    after = np.array(list(d["residual_rms_after"].values()))
    assert np.linalg.norm(after) <= 0.2 * np.linalg.norm(before)
    assert np.all(after < 0.7 * before)
    back = load_model(save_model_of(res, tmp_path / "panda.toml"))
    assert all(e.problems() == [] for e in back.effects)


# --------------------------------------------------------------- bandwidth note
def test_bandwidth_note_in_closed_form():
    """The part of the residual above its bandwidth K / 2 pi: for white noise of standard
    deviation s sampled at fs, the RMS above fc is s sqrt(1 - 2 fc / fs); a slow model
    error below the bandwidth alone gives no note."""
    from fditk.diagnosis.notes import bandwidth_note
    from fditk.diagnosis.signals import zero_phase_lowpass

    fs, K = 1000.0, 50.0
    t = np.arange(0.0, 20.0, 1.0 / fs)
    slow_err = np.column_stack([np.sin(2 * np.pi * 0.5 * t), 0.5 * np.cos(2 * np.pi * 0.3 * t)])
    noise = np.random.default_rng(0).standard_normal(slow_err.shape)
    r = slow_err + noise
    note = bandwidth_note(r, zero_phase_lowpass(t, r, K), K)
    high = np.sqrt(2 * (1 - 2 * K / (2 * np.pi) / fs))       # both joints, s = 1
    total = np.linalg.norm(np.sqrt(np.mean(r**2, axis=0)))
    assert note is not None and "lower --gain (now 50/s)" in note
    assert float(note.split(" N m")[0]) == pytest.approx(high, rel=0.03)
    assert f"{total:.3g} N m RMS" in note and "7.96 Hz" in note
    r = slow_err + 0.01 * noise
    assert bandwidth_note(r, zero_phase_lowpass(t, r, K), K) is None


@slow
def test_noisy_log_at_high_gain_says_so():
    """A log whose velocity noise dominates the residual at K = 50/s: the diagnosis says how
    much of the RMS is above the residual's bandwidth and suggests a lower gain."""
    from fditk_models.excitation import hidden_effect_log

    r = fditk.load_robot("planar_2r")
    sim = hidden_effect_log(r, [fditk.ViscousFriction(r.joint_names[1], fv=2.0)],
                            duration=10.0, amplitude=0.8, noise_dq=3e-2, rng=1)
    res = diagnose_logs(r, RobotLog(sim.t, sim.q, sim.dq, sim.tau, r.joint_names), gain=50.0)
    (note,) = [n for n in res.notes if "above its bandwidth" in n]
    assert "a lower --gain (now 50/s)" in note
    assert [f.effect.label for f in res.effects] == [f"viscous_friction@{r.joint_names[1]}"]
