"""The lecture's Pendubot experiments (De Luca, "Detection and isolation of robot actuation
faults"), simulated.

The Pendubot is a planar 2R arm under gravity with a motor on joint 1 only and encoders
on both joints.  Parameters: a Quanser-like Pendubot, chosen so that Spong and Block's
lumped parameters come out as published for it,
``theta1 = m1 d1² + I1 + m2 l1² = 0.0308``, ``theta2 = m2 d2² + I2 = 0.0106`` [kg m²],
``theta3 = m2 l1 d2 = 0.0095``, ``theta4 = m1 d1 + m2 l1 = 0.2087``,
``theta5 = m2 d2 = 0.0630`` [kg m] (link 2 a uniform rod).  In the lecture's notation of
:mod:`fditk_models.planar_2r`, ``a1 = theta1 + theta2``, ``a2 = theta3``, ``a3 = theta2``,
``a4 = g0 theta4``, ``a5 = g0 theta5``.  No friction: the residuals' closed forms hold
exactly.  Angles from the horizontal; hanging straight down is ``q = (-pi/2, 0)``.

The plant is integrated here with Pinocchio's ABA (``pin.aba``, classical RK4, the
torque held over each 1 ms sample as the slide's ``T_c = 1`` ms controller holds it),
independently of fditk's own dynamics.  The experiments, with the slide's settings
(``T_c = 1`` ms; the residual gains ``K_i = 50`` belong to the user of the logs):

* :func:`experiment_1` - motor 1 driven open loop by a sinusoid of period ``2 pi`` s;
  a bias fault on ``tau1`` in [3, 4] s; in [3.5, 4.5] s a constant 0.05 N m is requested
  of joint 2, which has no motor (a total fault); concurrent in [3.5, 4] s;
* :func:`experiment_2` - PID regulation of joint 1 at ``q_d1 = 30°``; 50 % loss of motor
  1's power in [1.7, 2] s; total fault on joint 2 (0.05 N m requested, no motor) in
  [1.9, 2.4] s; concurrent in [1.9, 2] s;  ``experiment_2(loss=0.1, pwm_noise=...)`` is
  the third experiment (10 % loss, noisy PWM torque on motor 1);
* :func:`ft_experiment` - no force sensor and no contact: emulated bias faults on the
  force measures, ``f_Fx = -1`` N in [1.8, 5.5] s and ``f_Fy = 0.05`` N in [1, 4] s, in
  the end-effector frame, on the regulated motion of :func:`experiment_2` without
  actuator faults.

What the slides do not state and is chosen here: the sinusoid's amplitude (0.5 N m), the
bias (0.1 N m), the torque requested of joint 2 in the second and third experiments
(0.05 N m, as in the first), the PID gains and start (at rest, link 1 horizontal, link 2
hanging), the PWM noise level.

A fault's signature in fditk's sign convention: the residual estimates the torque the
model lacks, ``tau_applied - tau_commanded`` (the lecture's ``-tau_f``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fditk_models import planar_2r

#: Physical parameters (kg, m, kg m², m/s²), see the module docstring.
PARAMS = dict(m1=4.0 / 3.0, m2=0.5, l1=0.1508, l2=0.252, d1=0.1, d2=0.126,
              I1=0.0308 - (4.0 / 3.0) * 0.01 - 0.5 * 0.1508**2, I2=0.5 * 0.252**2 / 12,
              g0=9.81)

JOINTS = ["joint1", "joint2"]
DT = 1e-3          #: the slide's sampling time T_c, s
K = 50.0           #: the slide's residual gains K_i, 1/s
REQUEST_2 = 0.05   #: torque requested of the missing joint-2 motor, N m


def spong_parameters(m1, m2, l1, l2, d1, d2, I1, I2, g0=9.81) -> dict:
    """Spong and Block's lumped ``theta1..theta5`` from the physical parameters."""
    return {"theta1": m1 * d1**2 + I1 + m2 * l1**2, "theta2": m2 * d2**2 + I2,
            "theta3": m2 * l1 * d2, "theta4": m1 * d1 + m2 * l1, "theta5": m2 * d2}


def urdf_text() -> str:
    """URDF of the Pendubot (the planar 2R generator with :data:`PARAMS`)."""
    return planar_2r.urdf(**PARAMS, name="pendubot",
                          source="models/pendubot.py: urdf_text()")


def robot():
    """The Pendubot as a fditk Robot (from the shipped ``pendubot.urdf``)."""
    import fditk
    from fditk_models import model_path

    return fditk.load_robot(model_path("pendubot.urdf"))


@dataclass
class PendubotRun:
    """One simulated experiment (time along axis 0).

    Attributes
    ----------
    t : (n,) array, s
    q, dq : (n, 2) arrays, rad, rad/s
    tau : (n, 2) array, N m
        Commanded torques (what the log holds; joint 2's is a request nobody serves).
    tau_applied : (n, 2) array, N m
        Torques the joints received, held over each sample.
    windows : dict
        Fault name -> (start, end) [s].
    F : (n, 2) array, N, optional
        Measured force (end-effector frame, components x and y of the lecture, i.e. the
        tip frame's x and z) for :func:`ft_experiment`.
    f_F : (n, 2) array, N, optional
        The sensor faults, ``F_true - F``.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    tau_applied: np.ndarray
    windows: dict = field(default_factory=dict)
    F: np.ndarray | None = None
    f_F: np.ndarray | None = None

    @property
    def tau_fault(self) -> np.ndarray:
        """``tau_applied - tau`` (N m): what the residual reconstructs."""
        return self.tau_applied - self.tau


def _pin_model():
    import pinocchio as pin

    return pin.buildModelFromXML(urdf_text())


def run(t, q0, dq0, control, model=None):
    """Integrate the Pendubot with ``pin.aba`` (RK4, 2 steps per sample, ZOH torque).

    ``control(k, q, dq) -> (tau_commanded, tau_applied)``, each ``(2,)``, evaluated at
    sample ``k`` on the measured state and held until sample ``k + 1``.
    """
    import pinocchio as pin

    model = _pin_model() if model is None else model
    data = model.createData()
    t = np.asarray(t, float)
    n = t.size
    q = np.zeros((n, 2))
    dq = np.zeros((n, 2))
    tau = np.zeros((n, 2))
    app = np.zeros((n, 2))
    x = np.concatenate([q0, dq0]).astype(float)

    def f(x, u):
        return np.concatenate([x[2:], pin.aba(model, data, x[:2], x[2:], u)])

    for k in range(n):
        q[k], dq[k] = x[:2], x[2:]
        tau[k], app[k] = control(k, x[:2].copy(), x[2:].copy())
        if k + 1 < n:
            h = (t[k + 1] - t[k]) / 2
            for _ in range(2):
                k1 = f(x, app[k])
                k2 = f(x + h / 2 * k1, app[k])
                k3 = f(x + h / 2 * k2, app[k])
                k4 = f(x + h * k3, app[k])
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return q, dq, tau, app


def _on(t, window):
    return (t >= window[0]) & (t < window[1])


def experiment_1(duration=6.0, dt=DT, amplitude=0.5, bias=0.1):
    """Open-loop sinusoid on motor 1, bias on tau1 in [3, 4] s, missing joint-2 motor in
    [3.5, 4.5] s (see the module docstring).  Starts at rest, hanging."""
    t = np.arange(0.0, duration + dt / 2, dt)
    w = {"bias_tau1": (3.0, 4.0), "total_joint2": (3.5, 4.5)}
    b = _on(t, w["bias_tau1"]) * bias
    req = _on(t, w["total_joint2"]) * REQUEST_2

    def control(k, q, dq):
        cmd = np.array([amplitude * np.sin(t[k]), req[k]])
        return cmd, np.array([cmd[0] + b[k], 0.0])        # no motor on joint 2

    q, dq, tau, app = run(t, np.array([-np.pi / 2, 0.0]), np.zeros(2), control)
    return PendubotRun(t, q, dq, tau, app, w)


def experiment_2(loss=0.5, duration=3.0, dt=DT, pwm_noise=0.0, rng=0, faults=True,
                 kp=5.0, ki=5.0, kd=0.5):
    """PID regulation of joint 1 at 30°; ``loss`` of motor 1's power in [1.7, 2] s, missing
    joint-2 motor in [1.9, 2.4] s.

    Parameters
    ----------
    loss : float
        Share of motor 1's power lost (0.5 second experiment, 0.1 third).
    pwm_noise : float, N m
        Standard deviation of white noise on motor 1's delivered torque (the third
        experiment's noisy PWM).
    faults : bool
        False: the same motion without faults (the F/T experiment's).
    kp, ki, kd : float
        PID gains [N m/rad, N m/(rad s), N m s/rad].
    """
    t = np.arange(0.0, duration + dt / 2, dt)
    w = {"power_loss_tau1": (1.7, 2.0), "total_joint2": (1.9, 2.4)} if faults else {}
    eff = 1.0 - (_on(t, w["power_loss_tau1"]) * loss if faults else 0.0 * t)
    req = _on(t, w["total_joint2"]) * REQUEST_2 if faults else 0.0 * t
    noise = np.random.default_rng(rng).standard_normal(t.size) * pwm_noise
    qd = np.deg2rad(30.0)
    integ = [0.0]

    def control(k, q, dq):
        e = qd - q[0]
        u = kp * e + ki * integ[0] - kd * dq[0]
        integ[0] += e * dt
        cmd = np.array([u, req[k]])
        return cmd, np.array([eff[k] * u + noise[k], 0.0])

    q, dq, tau, app = run(t, np.array([0.0, -np.pi / 2]), np.zeros(2), control)
    return PendubotRun(t, q, dq, tau, app, w)


def ft_experiment(duration=6.0, dt=DT):
    """Emulated F/T bias faults (no sensor, no contact) on the fault-free regulated motion:
    ``f_Fx = -1`` N in [1.8, 5.5] s, ``f_Fy = 0.05`` N in [1, 4] s, end-effector frame.

    No contact: the true force is zero, so the "measured" force is ``F = -f_F``.
    """
    r = experiment_2(duration=duration, dt=dt, faults=False)
    w = {"f_Fx": (1.8, 5.5), "f_Fy": (1.0, 4.0)}
    fF = np.column_stack([-1.0 * _on(r.t, w["f_Fx"]), 0.05 * _on(r.t, w["f_Fy"])])
    r.windows = w
    r.f_F = fF
    r.F = -fF
    return r


def ft_residual(robot=None, gain=K, adjugate=False, **kw):
    """The lecture's Pendubot F/T residual: tip frame, end-effector axes (x along link 2,
    the tip frame's ``z`` as the lecture's ``y``), premultiplier ``diag{s2, 1} J^{-T}``
    (``adjugate=True``: the adjoint ``adj(J^T)`` of the 2R slide instead)."""
    import fditk

    robot = robot or globals()["robot"]()
    pre = None if adjugate else planar_2r.lecture_ft_premultiplier(PARAMS["l1"], PARAMS["l2"])
    return fditk.ForceSensorResidual(robot, "tip", axes=(0, 2), gain=gain,
                                     expressed_in="sensor", premultiplier=pre, **kw)


#: The third experiment's detection (slide): the filtered residual must stay above the set
#: level for T_SET to declare a fault and below the reset level for T_RESET to clear it
#: [N m, N m, s, s].  The slide's "above [below] r_1,thres = 9e-3 [r_2,thres = 2e-3] for
#: T_set [T_reset]" read as one set and one reset level for every residual (the bracketed
#: words are the reset counterparts of the others), not as one level per joint.
SET_LEVEL, RESET_LEVEL = 9e-3, 2e-3
T_SET, T_RESET = 0.02, 0.03
PWM_NOISE = 0.02    #: N m, our level of the third experiment's PWM torque noise
FILTER_TIME = 0.02  #: s, time constant of the residual filter of the third experiment


def two_level_detection(t, x, set_level=SET_LEVEL, reset_level=RESET_LEVEL, t_set=T_SET,
                        t_reset=T_RESET):
    """Faults declared and cleared on one residual with two levels and two times.

    A fault is declared once ``|x|`` has stayed above ``set_level`` for ``t_set`` and
    cleared once it has stayed below ``reset_level`` for ``t_reset``.

    Returns
    -------
    list of (float, float or None)
        Time each fault was declared and cleared (None: still on at the end), s.
    """
    out, on, run, start = [], False, None, None
    for k in range(len(t)):
        cond = abs(x[k]) < reset_level if on else abs(x[k]) > set_level
        if not cond:
            run = None
            continue
        run = k if run is None else run
        if t[k] - t[run] >= (t_reset if on else t_set) - 1e-9:
            if on:
                out.append((float(t[start]), float(t[k])))
            else:
                start = k
            on, run = not on, None
    if on:
        out.append((float(t[start]), None))
    return out


def low_pass(t, x, time_constant=FILTER_TIME):
    """Causal first-order filter ``1/(1 + T s)`` of ``x`` ``(n, ...)`` (exact for a signal
    held over each sample); the third experiment's "dynamic filtering" of residuals."""
    x = np.asarray(x, float)
    y = np.zeros_like(x)
    for k in range(1, x.shape[0]):
        a = 1.0 - np.exp(-(t[k] - t[k - 1]) / time_constant)
        y[k] = y[k - 1] + a * (x[k - 1] - y[k - 1])
    return y


if __name__ == "__main__":  # regenerate pendubot.urdf
    import pathlib

    pathlib.Path(__file__).with_name("pendubot.urdf").write_text(urdf_text())
