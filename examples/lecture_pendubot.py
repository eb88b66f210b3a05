"""The lecture's Pendubot experiments (1 ms sampling, K = 50), simulated; one table of what
each residual does against what the slides state.

The Pendubot (:mod:`fditk_models.pendubot`: a planar 2R arm with a motor on joint 1
only, integrated with Pinocchio's ABA) runs

1. open loop, motor 1 driven by a sinusoid of period 2 pi s; bias on tau1 in [3, 4] s; a
   constant 0.05 N m requested of joint 2, which has no motor, in [3.5, 4.5] s;
2. PID regulation of joint 1 at 30°; 50 % loss of motor 1's power in [1.7, 2] s; joint 2
   (no motor) asked for 0.05 N m in [1.9, 2.4] s;
3. the same with a 10 % loss and noisy PWM torque on motor 1; the residuals filtered
   (first order, 0.02 s): a fault is declared once a filtered residual stays above
   9e-3 N m for T_set = 0.02 s and cleared once it stays below 2e-3 N m for
   T_reset = 0.03 s (the raw residual's noise would never let joint 1 clear);
4. the F/T variant: no sensor and no contact, emulated bias faults on the force
   measures (-1 N on F_x in [1.8, 5.5] s, 0.05 N on F_y in [1, 4] s, end-effector frame),
   residual with ``diag{s2, 1} J^-T`` in place of the adjoint.

The residual estimates the torque the model lacks (``tau_applied - tau_commanded``, the
lecture's ``-tau_f``): a bias ``b`` gives ``r1 -> b``, a loss of a share ``e`` of the
power ``r1 -> -e tau1``, the missing motor ``r2 -> -0.05`` N m, and the F/T residual
``r_Fx -> sin(q2) f_Fx``, ``r_Fy -> f_Fy``, each through ``50 / (s + 50)``.

Writes into OUT (default ``examples/out/lecture_pendubot``): ``experiment1.png`` ...
``experiment3.png``, ``ft_sensor.png`` (commanded torques, joint positions, residuals)
and ``report.html`` (all of them and the table).

Run ``python examples/lecture_pendubot.py [OUT] [--fast]``; ``--fast`` is accepted like
every example's but changes nothing: the slide's settings are the point, and the whole
run takes a few seconds.
"""
import sys
from pathlib import Path

import numpy as np

import fditk
from fditk.report import Report, new_figure
from fditk_models import pendubot as P


def _figure(run, r, title, labels=("r1", "r2"), filtered=None, thresholds=None):
    fig = new_figure(figsize=(9, 7))
    axes = fig.subplots(3 if filtered is None else 4, 1, sharex=True)
    for i, style in ((0, "-"), (1, "--")):
        axes[0].plot(run.t, run.tau[:, i], style, label=f"commanded tau{i + 1}")
        axes[1].plot(run.t, np.rad2deg(run.q[:, i]), style, label=f"q{i + 1}")
        axes[2].plot(run.t, r[:, i], style, label=labels[i])
        if filtered is not None:
            axes[3].plot(run.t, filtered[:, i], style, label=f"filtered {labels[i]}")
            for level in thresholds:
                axes[3].axhline(level, color="0.4", lw=0.8, ls=":")
                axes[3].axhline(-level, color="0.4", lw=0.8, ls=":")
    for ax, unit in zip(axes, ["[N m]", "[deg]", "[N m]", "[N m]"]):
        ax.set_ylabel(unit)
        ax.legend(loc="upper left", fontsize="small")
        ax.grid(True, alpha=0.3)
    for a, b in run.windows.values():
        axes[-1].axvspan(a, b, color="0.9", zorder=0)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    return fig


def _first_order(t, u, held=True):
    """``K/(s+K) u`` for a sampled ``u``: held over each sample (a torque, as the plant
    gets it) or, ``held=False``, its samples joined by straight lines (a measured force,
    as the residual's trapezoidal rule integrates it)."""
    if not held:
        u = 0.5 * (u + np.concatenate([u[1:], u[-1:]]))
    return P.low_pass(t, u, 1.0 / P.K)


def _response(t, r, u, window, gain, other, other_fault, held=True):
    """The slide's closed form on one fault window.

    ``u`` is the fault's shape (per unit of ``gain``): the residual should be
    ``gain * K/(s+K) u`` (:func:`_first_order`).  Returns the least-squares gain of
    ``r`` on ``K/(s+K) u`` over the window and 0.2 s after it, the largest deviation from
    the slide's closed form there, and the largest deviation of the other residual from
    its own fault's closed form ``K/(s+K) other_fault`` (the coupling; 0 when decoupled).
    """
    m = (t >= window[0]) & (t < window[1] + 0.2)
    y = _first_order(t, u, held)
    measured = float(np.sum(r[m] * y[m]) / np.sum(y[m] ** 2))
    err = float(np.abs(r[m] - gain * y[m]).max())
    coupling = float(np.abs(other[m] - _first_order(t, other_fault, held)[m]).max())
    return measured, err, coupling


def main(out="examples/out/lecture_pendubot", fast=False):   # noqa: ARG001 (see --fast)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    robot = P.robot()
    gen = fditk.MomentumResidual(robot, P.K)
    rows = []
    report = Report(out, "The lecture's Pendubot experiments (1 ms, K = 50)")

    def row(exp, fault, window, residual, gain, resp, other):
        measured, err, coupling = resp
        rows.append([exp, fault, f"[{window[0]:g}, {window[1]:g}]", residual, gain,
                     round(measured, 4), f"{err:.1e}", other, f"{coupling:.1e}"])

    def on(t, w):
        return ((t >= w[0]) & (t < w[1])).astype(float)

    # 1. open loop: bias on tau1 [3, 4], missing joint-2 motor [3.5, 4.5]
    e1 = P.experiment_1()
    r = gen.run(e1.t, e1.q, e1.dq, e1.tau)
    tf = e1.tau_fault
    w1, w2 = e1.windows["bias_tau1"], e1.windows["total_joint2"]
    row(1, "bias on tau1", w1, "r1 / unit step", 0.1,
        _response(e1.t, r[:, 0], on(e1.t, w1), w1, 0.1, r[:, 1], tf[:, 1]), "r2")
    row(1, "joint-2 motor missing", w2, "r2 / unit step", -P.REQUEST_2,
        _response(e1.t, r[:, 1], on(e1.t, w2), w2, -P.REQUEST_2, r[:, 0], tf[:, 0]), "r1")
    report.heading("1. Open loop, bias on tau1, missing joint-2 motor")
    report.figure(_figure(e1, r, "Experiment 1: open-loop sinusoid on motor 1"), "experiment1")

    # 2 and 3: PID at 30 deg, power loss on motor 1 [1.7, 2], missing joint-2 motor [1.9, 2.4]
    filt = None
    for exp, loss, noise in ((2, 0.5, 0.0), (3, 0.1, P.PWM_NOISE)):
        e = P.experiment_2(loss=loss, pwm_noise=noise)
        r = gen.run(e.t, e.q, e.dq, e.tau)
        tf = e.tau_fault          # with the PWM noise: r1 reconstructs that too
        w1, w2 = e.windows["power_loss_tau1"], e.windows["total_joint2"]
        row(exp, f"{loss:.0%} power loss on motor 1", w1, "r1 / tau1", -loss,
            _response(e.t, r[:, 0], on(e.t, w1) * e.tau[:, 0], w1, -loss, r[:, 1], tf[:, 1]),
            "r2")
        row(exp, "joint-2 motor missing", w2, "r2 / unit step", -P.REQUEST_2,
            _response(e.t, r[:, 1], on(e.t, w2), w2, -P.REQUEST_2, r[:, 0], tf[:, 0]), "r1")
        title = f"Experiment {exp}: PID at 30 deg, {loss:.0%} power loss"
        if exp == 2:
            report.heading("2. PID at 30°, 50 % power loss, missing joint-2 motor")
            report.figure(_figure(e, r, title), "experiment2")
            continue
        filt = P.low_pass(e.t, r)

        def spans(x):
            return "; ".join(f"{a:.3f}-{'on' if b is None else f'{b:.3f}'}"
                             for a, b in P.two_level_detection(e.t, x)) or "none"

        for i, w in ((0, w1), (1, w2)):
            rows.append([3, f"detection on r{i + 1}", f"[{w[0]:g}, {w[1]:g}]",
                         "filtered: declared-cleared [s]", "", spans(filt[:, i]), "",
                         "raw r", spans(r[:, i])])
        report.heading("3. The same, 10 % power loss, noisy PWM: filtered residuals")
        report.text(f"Set level {P.SET_LEVEL:g} N m for T_set = {P.T_SET:g} s, reset level "
                    f"{P.RESET_LEVEL:g} N m for T_reset = {P.T_RESET:g} s; filter time "
                    f"constant {P.FILTER_TIME:g} s; PWM noise {P.PWM_NOISE:g} N m (sd).")
        report.figure(_figure(e, r, title, filtered=filt,
                              thresholds=(P.SET_LEVEL, P.RESET_LEVEL)), "experiment3")

    # 4. F/T sensor variant, diag{s2, 1} J^-T
    ft = P.ft_experiment()
    res = P.ft_residual(robot)
    _, rF = res.run(ft.t, ft.q, ft.dq, ft.tau, ft.F)
    s2 = np.sin(ft.q[:, 1])
    wx, wy = ft.windows["f_Fx"], ft.windows["f_Fy"]
    gF = ft.f_F * np.column_stack([s2, np.ones_like(s2)])      # the closed form's input
    row(4, "F/T bias on F_x", wx, "r_Fx / sin(q2)", -1.0,
        _response(ft.t, rF[:, 0], on(ft.t, wx) * s2, wx, -1.0, rF[:, 1], gF[:, 1], held=False),
        "r_Fy")
    row(4, "F/T bias on F_y", wy, "r_Fy / unit step", 0.05,
        _response(ft.t, rF[:, 1], on(ft.t, wy), wy, 0.05, rF[:, 0], gF[:, 0], held=False),
        "r_Fx")
    report.heading("4. F/T sensor faults (emulated), diag{s2, 1} J^-T")
    report.figure(_figure(ft, rF, "F/T variant: emulated force-measure biases",
                          labels=("r_Fx", "r_Fy")), "ft_sensor")

    header = ["exp", "fault", "window [s]", "gain of", "slide", "measured",
              "max |r - slide|", "other", "its coupling"]
    report.table(header, rows)
    page = report.write()
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
    for line in [header, *rows]:
        print("  ".join(str(x).ljust(w) for x, w in zip(line, widths)).rstrip())
    print(f"wrote {page} and its figures")
    return {"rows": rows, "filtered": filt}


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(*args[:1], fast="--fast" in sys.argv)
