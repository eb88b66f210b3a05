"""The plain diagnosis on plants it did not make and on the real Panda: the residual gain
and the model class chosen from the log, Coulomb friction's transition estimated, and the
model file predicting held-out torques as well as a full least-squares identification
with every parameter physical.  Plants: ``tests/plants/computed_torque.py`` (Pinocchio's
``aba``, not fditk's dynamics)."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import fditk  # noqa: E402
from conftest import shared_file  # noqa: E402
from fditk.diagnosis import diagnose_logs, save_model_of  # noqa: E402
from fditk.io import RobotLog, read_robot_log  # noqa: E402
from fditk.model.modelfile import load_model  # noqa: E402
from plants.computed_torque import ct_log  # noqa: E402


@pytest.fixture(scope="module")
def ur5():
    return fditk.load_robot("ur5")


@pytest.mark.slow
def test_a_soft_coulomb_transition_is_estimated(ur5):
    """Friction that turns over at 0.05 rad/s (five times the old fixed 0.01): fc and fv
    within 10 % (the fixed transition gave fc 28 % low and fv 60 % high), and the
    transition velocity estimated near the plant's."""
    j = "elbow_joint"
    log = ct_log(ur5, duration=8.0, seed=2, friction={j: (1.5, 1.0)}, v_transition=0.05)
    res = diagnose_logs(ur5, log, links=False)
    by = {f.effect.label: f.effect.values for f in res.effects}
    c = next(v for k, v in by.items() if k.startswith(f"coulomb_friction@{j}"))
    fv = [e.values["fv"] for e in res.improved_robot.effects
          if e.name == "viscous_friction" and e.joint == j]
    assert c["fc"] == pytest.approx(1.5, rel=0.1)
    assert fv and fv[0] == pytest.approx(1.0, rel=0.1)
    assert c["v_scale"] == pytest.approx(0.05, rel=0.35)
    assert not any("stribeck" in o["candidate"] and j in o["candidate"]
                   for o in res.outside_domain)


def test_the_gain_is_chosen_from_the_log_and_reported(ur5):
    """A noisy velocity makes a high gain carry mostly noise: the chosen gain is lower than
    the highest candidate, the reason names the shares, and --gain overrides."""
    log = ct_log(ur5, duration=4.0, seed=4, friction={"elbow_joint": (0.0, 2.0)},
                 noise_dq=2e-2)
    res = diagnose_logs(ur5, log, candidates=["viscous_friction"])
    ch = res.gain_choice
    assert ch["chosen_from_data"] and res.gain == ch["gain"] < 100.0
    shares = {float(k): v for k, v in ch["candidates"].items()}
    assert shares[res.gain] <= min(shares.values()) + 0.02 < shares[100.0]
    assert "chosen from the log" in ch["reason"] and "residual gain:" in res.summary()
    fixed = diagnose_logs(ur5, log, candidates=["viscous_friction"], gain=50.0)
    assert fixed.gain == 50.0 and not fixed.gain_choice["chosen_from_data"]
    assert res.to_dict()["gain_choice"]["gain"] == res.gain


def _split(log, frac=0.7):
    n = int(round(frac * log.n_samples))

    def part(a, b):
        return RobotLog(log.t[a:b] - log.t[a], log.q[a:b], log.dq[a:b], log.tau[a:b],
                        list(log.joints), {}, f"{log.path}[{a}:{b}]")
    return part(0, n), part(n, log.n_samples)


def _ddq(t, dq):
    """dq differentiated, 4th-order Butterworth at 10 Hz, zero phase."""
    from scipy.signal import butter, filtfilt

    b, a = butter(4, 10.0 / (0.5 / float(np.median(np.diff(t)))))
    return filtfilt(b, a, np.gradient(dq, t, axis=0), axis=0)


def _least_squares_identification(robot, train, test):
    """The textbook identification, written here from Pinocchio's regressor: 10 inertial
    parameters per link, viscous and sign-Coulomb friction and armature per joint, plain
    (minimum-norm) least squares on inverse dynamics; its held-out RMS per joint."""
    import pinocchio as pin

    m = robot.model
    d = m.createData()
    nv = m.nv

    def regressor(lg):
        ddq = _ddq(lg.t, lg.dq)
        Y = np.stack([pin.computeJointTorqueRegressor(m, d, q, v, a)
                      for q, v, a in zip(lg.q, lg.dq, ddq)])
        X = np.zeros((lg.n_samples, nv, 3 * nv))
        for j in range(nv):
            X[:, j, j], X[:, j, nv + j], X[:, j, 2 * nv + j] = \
                lg.dq[:, j], np.sign(lg.dq[:, j]), ddq[:, j]
        return np.concatenate([Y, X], axis=2).reshape(-1, 13 * nv), lg.tau.reshape(-1)

    A, y = regressor(train)
    phi, *_ = np.linalg.lstsq(A, y, rcond=None)
    At, yt = regressor(test)
    return np.sqrt(np.mean((At @ phi - yt).reshape(-1, nv) ** 2, axis=0))


@pytest.mark.slow
def test_real_panda_plain_diagnosis(tmp_path):
    """The plain diagnosis of the real Panda (Gaz et al. 2019): no actuator gain (the
    CAD inertias are wrong, not the actuators), friction named on at least 5 of 7 joints,
    every effect physical, the residual cut by >= 80 %; and the model file it writes,
    fitted on the first 70 % of the log, predicts the last 30 % by inverse dynamics no
    worse than a full least-squares identification (whose parameters need not be
    physical)."""
    from bench_peer_identification import fditk_torque

    log = read_robot_log(shared_file("panda_gaz2019", "panda_exciting_traj1.csv"))
    robot = fditk.lock_missing(fditk.load_robot("panda"), log.joints)
    res = diagnose_logs(robot, log)
    names = [f.effect.name for f in res.effects]
    assert "actuator_gain" not in names
    assert not any(e.name == "actuator_gain" for e in res.improved_robot.effects)
    friction = {f.effect.joint for f in res.effects if "friction" in f.effect.name}
    assert len(friction) >= 5
    assert all(e.problems() == [] for e in res.improved_robot.effects)
    cut = 1 - np.linalg.norm(res.rms_after) / np.linalg.norm(res.rms_before)
    assert cut >= 0.8
    # held out
    train, test = _split(log)
    fit = diagnose_logs(robot, train)
    model = load_model(save_model_of(fit, tmp_path / "m.toml"))
    assert all(e.problems() == [] for e in model.effects)
    ours = np.sqrt(np.mean((fditk_torque(model, test.q, test.dq, _ddq(test.t, test.dq))
                            - test.tau) ** 2, axis=0))
    ls = _least_squares_identification(robot, train, test)
    urdf = np.sqrt(np.mean((fditk_torque(robot, test.q, test.dq, _ddq(test.t, test.dq))
                            - test.tau) ** 2, axis=0))
    assert np.linalg.norm(ours) <= 1.01 * np.linalg.norm(ls) < 0.25 * np.linalg.norm(urdf)


@pytest.mark.slow
def test_a_small_effect_behind_large_ones_is_found():
    """A Panda carrying 1.2 kg whose joint 4 delivers 85 % of its torque and has 0.6 N m of
    Coulomb friction: the payload and the gain are large, the Coulomb term is a fraction of
    a percent of the log's residual but nearly all that is left on joint 4 (noise there
    ~0.01 N m); it is found, with the payload and gain exact, and the shares add up to
    what the three explain together."""
    panda = fditk.load_robot("panda")
    j4 = "panda_joint4"
    log = ct_log(panda, duration=8.0, seed=5, gains={j4: 0.85}, friction={j4: (0.6, 0.0)},
                 payload=(1.2, [0.0, 0.0, 0.05], np.diag([1e-3, 1e-3, 1e-3])))
    res = diagnose_logs(panda, log)
    got = {(f.effect.name, f.effect.joint): f.effect.values for f in res.effects}
    assert set(got) == {("payload", None), ("actuator_gain", j4), ("coulomb_friction", j4)}
    assert got[("payload", None)]["mass"] == pytest.approx(1.2, rel=0.02)
    assert got[("payload", None)]["com"][2] == pytest.approx(0.05, abs=0.005)
    assert got[("actuator_gain", j4)]["gain"] == pytest.approx(0.85, abs=0.01)
    assert got[("coulomb_friction", j4)]["fc"] == pytest.approx(0.6, rel=0.1)
    total = 1 - np.sum(res.rms_after**2) / np.sum(res.rms_before**2)
    assert sum(f.explained_fraction for f in res.effects) == pytest.approx(total, abs=0.01)
    # the model file holds the effects the plant has, at the values named
    assert res.model_choice["chosen"] == "named effects"


@pytest.fixture(scope="module")
def payload_plant(ur5, tmp_path_factory):
    """A UR5 carrying 1.2 kg at [0, 0.02, 0.06] m with viscous friction on its elbow."""
    from fditk.io import write_csv  # noqa: F401

    log = ct_log(ur5, duration=6.0, seed=6, friction={"elbow_joint": (0.0, 1.5)},
                 payload=(1.2, [0.0, 0.02, 0.06], np.zeros((3, 3))))
    path = tmp_path_factory.mktemp("payload") / "ur5_payload.csv"
    cols = {"t": log.t}
    for k, j in enumerate(log.joints):
        cols[f"q_{j}"], cols[f"dq_{j}"], cols[f"tau_{j}"] = log.q[:, k], log.dq[:, k], \
            log.tau[:, k]
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",",
               header=",".join(cols), comments="")
    return log, path


@pytest.mark.slow
def test_an_added_payload_without_com_is_checked_not_trusted(ur5, payload_plant):
    """``--add payload=1.2`` with no centre of mass: the log estimates the com, says the
    given one (the flange origin) does not fit, keeps the elbow friction right and invents
    no actuator gain to make up for the wrong com."""
    log, _ = payload_plant
    given = fditk.Payload(mass=1.2)
    res = diagnose_logs(ur5.with_effects(given), log, check=[given])
    (chk,) = res.checked
    assert chk["fits"] is False and "does not fit" in chk["note"]
    assert chk["estimated"]["mass"] == pytest.approx(1.2, rel=0.05)
    assert chk["estimated"]["com"] == pytest.approx([0.0, 0.02, 0.06], abs=0.006)
    assert not any(f.effect.name == "actuator_gain" for f in res.effects)
    fv = [f.effect.values["fv"] for f in res.effects
          if f.effect.name == "viscous_friction" and f.effect.joint == "elbow_joint"]
    assert fv and fv[0] == pytest.approx(1.5, rel=0.1)
    (p,) = [e for e in res.improved_robot.effects if e.name == "payload"]
    assert p.values["com"][2] == pytest.approx(0.06, abs=0.006)
    # the right payload fits
    right = fditk.Payload(mass=1.2, com=[0.0, 0.02, 0.06])
    res2 = diagnose_logs(ur5.with_effects(right), log, check=[right])
    assert res2.checked[0]["fits"] is True and "fits this log" in res2.checked[0]["note"]


@pytest.mark.slow
def test_cli_add_is_checked(payload_plant, tmp_path, capsys):
    import json

    from fditk.cli import main

    _, path = payload_plant
    js = tmp_path / "d.json"
    assert main(["diagnose", str(path), "--robot", "ur5", "--add", "payload=1.2",
                 "--json", str(js)]) in (0, None)
    out = capsys.readouterr().out
    assert "the added payload (mass=1.2, com=[0, 0, 0]) does not fit this log" in out
    d = json.loads(js.read_text())
    assert d["checked"][0]["fits"] is False and d["checked"][0]["effect"] == "payload"


@pytest.mark.slow
def test_a_rerun_with_its_own_model_gives_one_consistent_verdict(ur5, payload_plant, tmp_path):
    """Re-diagnosed with the model file it wrote, the log shows nothing missing and no note
    that a residual remains (the residual is at the resolution the diagnosis claims); the
    table shows URDF -> model -> now; shares of the first run sum to at most 100 %."""
    log, _ = payload_plant
    first = diagnose_logs(ur5, log)
    assert sum(f.explained_fraction for f in first.effects) <= 1.0 + 1e-9
    model = load_model(save_model_of(first, tmp_path / "m.toml"))
    assert model.diagnosis_gain == first.gain
    again = diagnose_logs(model, log)
    assert again.effects == [] and again.gain == first.gain
    assert not any("residual well above" in n for n in again.notes), again.notes
    assert any(n.startswith("no significant effect is missing") for n in again.notes)
    text = again.summary()
    assert "URDF" in text and "(URDF alone; the model given; with the effects found)" in text
    np.testing.assert_allclose(again.rms_before, first.rms_after, rtol=1e-9)
