"""Nothing lost, nothing silent: what the residual room refuses, and how (issue 13).

Every bad input is a :class:`fditk.errors.ResidualInputError` (a FditkError and a
ValueError) whose message names the parameter, the sample and the column; no run
returns NaN or infinity; a refused online sample leaves the observer as it was, so the
residual of the valid samples equals the Pinocchio reference on the clean log.
"""
import shutil
import subprocess
import sys

import numpy as np
import pytest

import fditk
from fditk.errors import FditkError, ResidualInputError
from fditk.residuals import scan
from fditk.residuals.ftsensor import ForceSensorResidual
from fditk.residuals.momentum import MomentumResidual

from conftest import pin_reference_residual, random_log

BACKENDS = ["c", "casadi"]


def _uniform_log(robot, n=300, dt=1e-3, seed=0):
    """``random_log``'s motion on a uniform grid (a 1 kHz log by default)."""
    _, q, dq, tau = random_log(robot, n, seed)
    return np.arange(n) * dt, q, dq, tau


def test_error_class_is_a_fditk_value_error():
    assert issubclass(ResidualInputError, FditkError)
    assert issubclass(ResidualInputError, ValueError)
    assert fditk.residuals.ResidualInputError is ResidualInputError


# ------------------------------------------------------------------ gain vs sampling
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("method", ["trapezoid", "euler"])
def test_gain_too_large_for_the_sampling_is_refused(method, backend):
    """gain 3000 on a 1 kHz log: K dt = 3 >= 2; the largest usable gain is
    2 / dt = 2000 rounded down to 3 digits and strictly usable: 1990 1/s."""
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = _uniform_log(robot)
    gen = MomentumResidual(robot, 3000.0, method=method, backend=backend)
    with pytest.raises(ResidualInputError,
                       match=r"gain 3000 1/s is too large .*\(0\.001 s\): K dt = 3 >= 2.*"
                             r"largest usable gain for this sampling is 1990 1/s"):
        gen.run(t, q, dq, tau)
    with pytest.raises(ResidualInputError, match="largest usable gain"):
        gen.residual(t, q, dq, tau)
    # the gain it names works, one more step of the third digit does not
    r = MomentumResidual(robot, 1990.0, method=method, backend=backend).run(t, q, dq, tau)
    assert np.all(np.isfinite(r))
    np.testing.assert_allclose(r, pin_reference_residual(robot, t, q, dq, tau, 1990.0, method),
                               atol=1e-6 * max(1.0, np.abs(r).max()))
    with pytest.raises(ResidualInputError, match="K dt = 2 >= 2"):
        MomentumResidual(robot, 2000.0, method=method, backend=backend).run(t, q, dq, tau)


def test_refused_gain_really_diverges_in_the_raw_recursion():
    """Why: on a 1.2 s log at 1 kHz with K dt = 3 the unchecked recursion (p = 0, a = 1:
    r -> -1) moves away from its fixed point by the Euler pole 1 - K dt = -2 per step,
    until it is NaN (what the CLI printed as the RMS); the trapezoid pole
    (1 - 1.5) / (1 + 1.5) = -0.2 is stable but negative: r alternates in sign."""
    n, dt, K = 1200, 1e-3, 3000.0
    t = np.arange(n) * dt
    p = np.zeros((n, 1))
    a = np.ones((n, 1))
    with np.errstate(over="ignore", invalid="ignore"):
        r_euler = scan(t, p, a, [K], "euler", None, np.zeros((n, 1)))[:, 0]
    assert not np.all(np.isfinite(r_euler))
    np.testing.assert_allclose((r_euler[2:30] + 1) / (r_euler[1:29] + 1), -2.0, rtol=1e-9)
    r_trap = scan(t, p, a, [K], "trapezoid", None, np.zeros((n, 1)))[:, 0]
    np.testing.assert_allclose((r_trap[2:12] + 1) / (r_trap[1:11] + 1), -0.2, rtol=1e-6)
    assert np.all(np.diff(np.sign(r_trap[1:12] + 1)) != 0)


def test_gain_check_takes_the_largest_sample_interval():
    robot = fditk.load_robot("ur5")
    t, q, dq, tau = _uniform_log(robot, n=100, dt=1e-3)
    t[60:] += 0.011                       # one 12 ms gap between samples 59 and 60
    gen = MomentumResidual(robot, np.linspace(10.0, 250.0, 6))
    with pytest.raises(ResidualInputError,
                       match=r"gain 250 1/s .*largest sample interval \(t\[60\] - t\[59\]\) "
                             r"\(0\.012 s\): K dt = 3 >= 2.*"
                             r"largest usable gain for this sampling is 166 1/s"):
        gen.run(t, q, dq, tau)
    assert np.all(np.isfinite(gen.run(t[:60], q[:60], dq[:60], tau[:60])))


def test_force_sensor_residual_checks_the_same():
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = _uniform_log(robot, n=50)
    F = np.zeros((50, 2))
    ft = ForceSensorResidual(robot, robot.model.frames[-1].name, gain=2500.0)
    with pytest.raises(ResidualInputError, match="largest usable gain for this sampling is 1990"):
        ft.run(t, q, dq, tau, F)
    F[7, 1] = np.inf
    ft = ForceSensorResidual(robot, robot.model.frames[-1].name, gain=20.0)
    with pytest.raises(ResidualInputError, match="F has a non-finite value at sample 7, column 1"):
        ft.run(t, q, dq, tau, F)
    with pytest.raises(ResidualInputError, match="square Jacobian"):
        ForceSensorResidual(robot, robot.model.frames[-1].name, axes=(0,))
    for axes in ((0, 3), (2, 2)):
        with pytest.raises(ResidualInputError, match=r"axes must be distinct .* got \["):
            ForceSensorResidual(robot, robot.model.frames[-1].name, axes=axes)
    for cls in (MomentumResidual, lambda r: ForceSensorResidual(r, "tool")):
        with pytest.raises(fditk.RobotModelError, match="robot must be a fditk Robot .*'panda'"):
            cls("panda")


# ------------------------------------------------------------------ batch inputs
@pytest.mark.parametrize("backend", BACKENDS)
def test_non_finite_inputs_name_array_sample_and_column(backend):
    robot = fditk.load_robot("ur5")
    t, q, dq, tau = random_log(robot, n=40)
    gen = MomentumResidual(robot, 30.0, backend=backend)
    for name, value in (("q", np.nan), ("dq", np.inf), ("tau", -np.inf)):
        arrays = {"q": q.copy(), "dq": dq.copy(), "tau": tau.copy()}
        arrays[name][9, 4] = value
        with pytest.raises(ResidualInputError,
                           match=rf"^{name} has a non-finite value at sample 9, column 4 "
                                 rf"\({value}\)"):
            gen.run(t, arrays["q"], arrays["dq"], arrays["tau"])
    tt = t.copy()
    tt[5] = np.nan
    with pytest.raises(ResidualInputError, match=r"^t has a non-finite value at sample 5 \(nan\)"):
        gen.run(tt, q, dq, tau)
    with pytest.raises(ResidualInputError, match=r"^s0 has a non-finite value at column 2"):
        gen.run(t, q, dq, tau, s0=[0, 0, np.nan, 0, 0, 0])
    with pytest.raises(ResidualInputError, match="s0 has 2 columns but the robot has 6"):
        gen.run(t, q, dq, tau, s0=[1.0, 2.0])
    for gain in (np.nan, np.inf, 0.0, [1, 2, 3, 4, 5, -6]):
        with pytest.raises(ResidualInputError, match="gain must be positive and finite"):
            MomentumResidual(robot, gain, backend=backend)
    with pytest.raises(ResidualInputError, match="gain must be a positive number or 6"):
        MomentumResidual(robot, [1.0, 2.0], backend=backend)
    with pytest.raises(ResidualInputError, match="q has 39 samples but t has 40"):
        gen.run(t, q[:-1], dq, tau)
    with pytest.raises(ResidualInputError, match="tau must be a 2-D array"):
        gen.run(t, q, dq, tau[:, 0])
    with pytest.raises(ResidualInputError, match="method must be one of"):
        MomentumResidual(robot, method="rk4")


@pytest.mark.parametrize("backend", BACKENDS)
def test_overflow_is_refused_naming_the_first_sample(backend):
    """dq1 = 1e200 is finite, but the Coriolis drift ~ dq1^2 overflows: an error naming
    sample 50, never a NaN/inf residual."""
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=120)
    dq = dq.copy()
    dq[50, 0] = 1e200
    gen = MomentumResidual(robot, 30.0, backend=backend)
    assert gen.backend == backend
    with pytest.raises(ResidualInputError,
                       match=r"residual is not finite from sample 50 \(t=.* s\).*overflowed.*"
                             r"\|dq\| = 1e\+200"):
        gen.run(t, q, dq, tau)
    with pytest.raises(ResidualInputError, match="from sample 50"):
        gen.residual(t, q, dq, tau)
    # the samples before it are fine, and equal the reference
    r = gen.run(t[:50], q[:50], dq[:50], tau[:50])
    np.testing.assert_allclose(r, pin_reference_residual(robot, t[:50], q[:50], dq[:50],
                                                         tau[:50], 30.0), atol=1e-9)


# ------------------------------------------------------------------ online
def _bad_samples(robot, t, q, dq, tau, k):
    """(sample, message) pairs fed between samples k and k + 1 of a clean log."""
    nv = robot.nv
    tm = 0.5 * (t[k] + t[k + 1])
    nan_q = q[k].copy()
    nan_q[1] = np.nan
    inf_dq = dq[k].copy()
    inf_dq[0] = np.inf
    nan_tau = tau[k].copy()
    nan_tau[nv - 1] = np.nan
    huge = dq[k].copy()
    huge[0] = 1e200
    # (sample, message of the Python online residual, code of the C online API or None
    # where a C caller cannot make the mistake)
    return [
        ((tm, nan_q, dq[k], tau[k]), r"q has a non-finite value at column 1 \(nan\)", -3),
        ((tm, q[k], inf_dq, tau[k]), r"dq has a non-finite value at column 0 \(inf\)", -3),
        ((tm, q[k], dq[k], nan_tau), rf"tau has a non-finite value at column {nv - 1}", -3),
        ((np.nan, q[k], dq[k], tau[k]), r"t is not finite \(nan\)", -3),
        ((t[k], q[k], dq[k], tau[k]), "t must increase", -4),
        ((t[k] - 1.0, q[k], dq[k], tau[k]), "t must increase", -4),
        ((tm, q[k][:-1], dq[k], tau[k]), rf"q must have {nv} values .*shape \({nv - 1},\)", None),
        ((tm, q[k], dq[k][None, :], tau[k]), rf"dq must have {nv} values .*\(1, {nv}\)", None),
        ((tm, q[k], dq[k], 0.5), r"tau must have .* shape \(\)", None),
        ((tm, q[k], dq[k][:, None], tau[k]), rf"dq must have {nv} values .*\({nv}, 1\)", None),
        (("soon", q[k], dq[k], tau[k]), "t must be a number", None),
        ((tm, ["a"] * nv, dq[k], tau[k]), rf"q, dq and tau must be {nv} numbers", None),
        ((t[k] + 0.07, q[k], dq[k], tau[k]),     # K dt = 40 * 0.07 = 2.8; 2 / 0.07 = 28.57
         r"gain 40 1/s is too large for the step from t=.* to t=.*: K dt = 2.8 >= 2.*"
         r"largest usable gain for this sampling is 28.5 1/s", -5),
        ((tm, q[k], huge, tau[k]), "the residual overflowed at t=.*1e\\+200", -6),
    ]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("method", ["trapezoid", "euler"])
def test_online_refuses_a_bad_sample_and_carries_on(method, backend):
    """Today one NaN sample made every later step NaN; now it is refused before the
    state changes, and the residual of the valid samples is the clean log's."""
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=80, seed=3)
    gen = MomentumResidual(robot, 40.0, method=method, backend=backend)
    assert gen.backend == backend
    online = gen.online()
    out = []
    refused = 0
    for k in range(len(t)):
        out.append(online.step(t[k], q[k], dq[k], tau[k]).copy())
        if k in (0, 30, 78):
            for sample, match, _ in _bad_samples(robot, t, q, dq, tau, k):
                state = online.state
                with pytest.raises(ResidualInputError, match=match):
                    online.step(*sample)
                np.testing.assert_array_equal(online.state, state)
                np.testing.assert_array_equal(online.r, out[-1])   # last result kept
                refused += 1
    assert refused == 3 * 14
    out = np.array(out)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(out, pin_reference_residual(robot, t, q, dq, tau, 40.0, method),
                               atol=1e-9)


def test_online_reset_refuses_a_bad_state():
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=10)
    online = MomentumResidual(robot, 40.0).online()
    for k in range(5):
        online.step(t[k], q[k], dq[k], tau[k])
    state = online.state
    with pytest.raises(ResidualInputError, match="s0 has a non-finite value at column 1"):
        online.reset([0.0, np.nan])
    with pytest.raises(ResidualInputError, match="s0 has 3 columns"):
        online.reset([0.0, 1.0, 2.0])
    np.testing.assert_array_equal(online.state, state)
    r = online.step(t[5], q[5], dq[5], tau[5])     # carries on after the refused reset
    np.testing.assert_allclose(r, pin_reference_residual(robot, t[:6], q[:6], dq[:6], tau[:6],
                                                         40.0)[5], atol=1e-9)


# ------------------------------------------------------------------ generated C online API
_HARNESS = r"""
#include <math.h>
#include <stdio.h>
#include "fditk_residual.h"

int main(int argc, char **argv) {
  double K[FDITK_NV], Kbad[FDITK_NV], s0[FDITK_NV], q[FDITK_NV], dq[FDITK_NV], tau[FDITK_NV];
  double r[FDITK_NV], t;
  fditk_residual_state st;
  int i, ok, code;
  for (i = 0; i < FDITK_NV; ++i) { K[i] = 40.0; Kbad[i] = 40.0; s0[i] = 0.0; }
  Kbad[FDITK_NV - 1] = -1.0;
  printf("init-bad-gain %d\n", fditk_residual_init(&st, Kbad, FDITK_EULER));
  fditk_residual_free(&st);
  printf("init-bad-method %d\n", fditk_residual_init(&st, K, 7));
  fditk_residual_free(&st);
  if (fditk_residual_init(&st, K, argv[1][0] == 'e' ? FDITK_EULER : FDITK_TRAPEZOID)) return 1;
  s0[0] = NAN;
  printf("start-nan %d\n", fditk_residual_start(&st, s0));
  for (;;) {
    ok = scanf("%lf", &t) == 1;
    for (i = 0; ok && i < FDITK_NV; ++i) ok = scanf("%lf", &q[i]) == 1;
    for (i = 0; ok && i < FDITK_NV; ++i) ok = scanf("%lf", &dq[i]) == 1;
    for (i = 0; ok && i < FDITK_NV; ++i) ok = scanf("%lf", &tau[i]) == 1;
    if (!ok) break;
    for (i = 0; i < FDITK_NV; ++i) r[i] = -12345.0;
    code = fditk_residual_step(&st, t, q, dq, tau, r);
    printf("%d", code);
    for (i = 0; i < FDITK_NV; ++i) printf(" %.17g", r[i]);
    printf("\n");
  }
  fditk_residual_free(&st);
  return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("method", ["trapezoid", "euler"])
def test_c_online_step_refuses_without_changing_the_state(tmp_path, method):
    from fditk.residuals import write_residual_sources

    robot = fditk.load_robot("planar_2r")
    src = write_residual_sources(robot, tmp_path / "src", 40.0, method)
    header = (tmp_path / "src" / "fditk_residual.h").read_text()
    for name, code in (("NONFINITE", -3), ("TIME", -4), ("GAIN_STEP", -5), ("OVERFLOW", -6),
                       ("GAIN", -7)):
        assert f"#define FDITK_ERR_{name} {code}" in header
    (tmp_path / "harness.c").write_text(_HARNESS)
    exe = tmp_path / "harness"
    build = subprocess.run(["gcc", "-O2", "-o", str(exe), str(tmp_path / "harness.c"),
                            str(tmp_path / "src" / "fditk_residual.c"), str(src.files["functions"]),
                            "-I", str(tmp_path / "src"), "-lm"], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    t, q, dq, tau = random_log(robot, n=60, seed=8)
    rows, expected = [], []
    for k in range(len(t)):
        rows.append((t[k], q[k], dq[k], tau[k]))
        expected.append(0)
        if k in (0, 20):
            for sample, _, code in _bad_samples(robot, t, q, dq, tau, k):
                if code is not None:
                    rows.append(sample)
                    expected.append(code)
    lines = "\n".join(" ".join(f"{float(v):.17g}" for v in np.concatenate([[s[0]], *s[1:]]))
                      for s in rows)
    run = subprocess.run([str(exe), method], input=lines, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    out = run.stdout.splitlines()
    assert out[:3] == ["init-bad-gain -7", "init-bad-method -2", "start-nan -3"]
    res = np.array([[float(x) for x in line.split()] for line in out[3:]])
    got = res[:, 0].astype(int)
    assert list(got) == expected
    r = res[got == 0, 1:]
    np.testing.assert_allclose(r, pin_reference_residual(robot, t, q, dq, tau, 40.0, method),
                               atol=1e-9)
    # refused input: r untouched; refused overflow: r is NaN
    assert np.all(res[(got != 0) & (got != -6), 1:] == -12345.0)
    assert np.all(np.isnan(res[got == -6, 1:]))


# ------------------------------------------------------------------ command line
def test_cli_gain_too_large_exits_2_with_the_fix(tmp_path):
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = _uniform_log(robot, n=200)
    cols = {"t": t}
    for kind, arr in (("q", q), ("dq", dq), ("tau", tau)):
        for i, j in enumerate(robot.joint_names):
            cols[f"{kind}_{j}"] = arr[:, i]
    fditk.write_csv(tmp_path / "log.csv", cols)
    proc = subprocess.run([sys.executable, "-m", "fditk.cli", "residual", str(tmp_path / "log.csv"),
                           "--robot", "planar_2r", "--gain", "3000"],
                          capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert "largest usable gain for this sampling is 1990 1/s" in proc.stderr
    assert "Traceback" not in proc.stderr
