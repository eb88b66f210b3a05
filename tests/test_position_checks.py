"""Position checks of a log against its robot (``fditk.model.log_checks``): swing-ups, continuous
joints and positions a little past the URDF's limits are accepted with a warning naming the
joint and the amount; a log really in degrees (``q`` alone, or ``q`` and ``dq``) is refused."""
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import fditk
from fditk.errors import JointLimitWarning, LogFormatError
from fditk.model.log_checks import check_positions

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
if not DATA.is_dir():
    DATA = Path("/work/shared/data")
PENDUBOT = DATA / "dfki_pendubot"


def _log(t, q, dq, joints, path="sim.csv"):
    return SimpleNamespace(t=t, q=q, dq=dq, joints=list(joints), path=path)


@pytest.fixture(scope="module")
def pendubot():
    if not PENDUBOT.is_dir():
        pytest.fail(f"the shared pendubot data is missing: {PENDUBOT}")
    with pytest.warns(UserWarning):          # the undeclared world link, repaired
        return fditk.load_robot(str(PENDUBOT / "pendubot.urdf"))


def test_real_swing_ups_past_pi_are_accepted_with_a_warning(pendubot):
    # the real runs swing Joint1 up to 7.4 rad (URDF limits +-pi): normal, not degrees
    for k in (1, 2, 4):
        log = fditk.read_robot_log(PENDUBOT / f"pendubot_perturbed_0{k}.csv",
                                   pendubot.joint_names)
        assert np.abs(log.q[:, 0]).max() > np.pi + 0.5
        with pytest.warns(JointLimitWarning, match=r"column 'q_Joint1'; \d+ % of the samples "
                          r"lie outside the joint limits \[-3.14159, 3.14159\].*by up to "
                          r"\d.*accepted"):
            check_positions(pendubot, log)


def test_an_acrobot_balancing_upright_is_accepted(pendubot):
    # balancing about the upright q1 = pi: half of the samples beyond +pi, q1 wound by a
    # turn (continuous joint), dq the closed-form derivative
    t = np.arange(0.0, 10.0, 0.002)
    q1 = np.pi + 0.4 * np.sin(2.0 * t) + 2 * np.pi * (t > 5.0)
    dq1 = 0.8 * np.cos(2.0 * t)
    q2 = 0.3 * np.sin(3.0 * t)
    dq2 = 0.9 * np.cos(3.0 * t)
    log = _log(t, np.column_stack([q1, q2]), np.column_stack([dq1, dq2]),
               pendubot.joint_names)
    with pytest.warns(JointLimitWarning, match=r"'q_Joint1'; (7[5-9]|8\d) % .*by up to 6.68 "):
        check_positions(pendubot, log)


def test_an_elbow_overshooting_its_limit_is_accepted():
    robot = fditk.load_robot("ur5")
    t = np.arange(0.0, 4.0, 0.002)
    n = len(robot.joint_names)
    q = np.zeros((t.size, n))
    dq = np.zeros_like(q)
    # the elbow (limits +-pi) overshoots to pi + 0.6 rad and back
    q[:, 2] = (np.pi + 0.6) * np.sin(np.pi * t / 4.0)
    dq[:, 2] = (np.pi + 0.6) * np.pi / 4.0 * np.cos(np.pi * t / 4.0)
    with pytest.warns(JointLimitWarning, match=r"'q_elbow_joint'; \d+ % .*by up to 0.6"):
        check_positions(robot, _log(t, q, dq, robot.joint_names))


def test_degrees_are_still_refused(pendubot):
    log = fditk.read_robot_log(PENDUBOT / "pendubot_perturbed_02.csv", pendubot.joint_names)
    deg = _log(log.t, np.rad2deg(log.q), log.dq, pendubot.joint_names, "deg.csv")
    # q in degrees, dq in rad/s: the derivative of q is 57.3 x dq
    with pytest.raises(LogFormatError, match=r"deg.csv, column 'q_Joint1': the values cannot "
                       r"be radians: its derivative is 57.3 x dq.*looks like it holds degrees"):
        check_positions(pendubot, deg)
    # both in degrees: the derivative agrees, but most samples lie a turn past the limits
    deg.dq = np.rad2deg(log.dq)
    with pytest.raises(LogFormatError, match=r"more than a turn \(2 pi\) beyond the limits "
                       r"and divided by 180/pi they fit.*looks like it holds degrees"):
        check_positions(pendubot, deg)


def test_detect_accepts_the_real_swing_up(pendubot, recwarn):
    from fditk.fdi import detect_log

    runs = [PENDUBOT / f"pendubot_perturbed_0{k}.csv" for k in (1, 2)]
    res = detect_log(pendubot, runs[1], nominal=runs[0], gain=5.0)
    assert res.thresholds.values["Joint1"] > 0
    assert any(issubclass(w.category, JointLimitWarning) for w in recwarn)


@pytest.mark.slow
def test_cli_detect_says_a_log_past_its_limits_once(pendubot, capsys):
    # the nominal log is read by the automatic design, the bound and the detection: the
    # note about its swing-up past +-pi is printed once, not once per reading
    from fditk.cli import main

    run1, run2 = (str(PENDUBOT / f"pendubot_perturbed_0{k}.csv") for k in (1, 2))
    with pytest.warns(UserWarning):          # the undeclared world link, repaired
        assert main(["detect", run2, "--robot", str(PENDUBOT / "pendubot.urdf"),
                     "--nominal", run1]) == 0
    out = capsys.readouterr().out
    assert "detector designed on the nominal data" in out and "detectability bound" in out
    for run in (run1, run2):
        notes = [x for x in out.splitlines()
                 if x.startswith(f"note: {run}, column 'q_Joint1'") and "accepted" in x]
        assert len(notes) == 1, out
