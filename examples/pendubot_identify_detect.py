"""Real pendubot (dfki): identify the model on some runs, save it, detect the torque pulses on
the others with the nominal URDF and with the saved model, side by side.

The logs hold the controller's command ``tau_*`` without the perturbation and the
perturbation itself ``pert_*`` (the answer key). The residual should reconstruct
``pert``; what else it holds is model error and velocity noise (the velocities are
differentiated encoder positions at ~500 Hz).

A third row runs the issue-15 detection design on the saved model through
:func:`fditk.detect_log`: the second-order (filtered) observer, spike filter, thresholds that
follow the model's error (adaptive), two-level hysteresis and CUSUM, thresholds set on the
training runs with their perturbation windows left out.  What it shows: the plain rows catch
almost none of the 0.2-0.5 N m pulses (their thresholds sit above them); the design row
catches some, on the right joint, without false alarms; the goal of the issue (80 %) is not
reached (see ``benchmarks/bench_detect_real.py``).

``python examples/pendubot_identify_detect.py [OUT] [--fast]``; needs ``../shared/data``;
``--fast`` leaves out the design row.
"""
import os
import sys
import warnings
from pathlib import Path

import numpy as np

import fditk
from fditk.diagnosis import DEFAULT_CANDIDATES, Diagnosis
from fditk.fdi import FaultDetector, calibrate_thresholds, detect_log, score_detections
from fditk.io.files import write_json
from fditk.model.modelfile import load_model, save_model

HERE = Path(__file__).resolve().parent
DATA = Path(os.environ.get("FDITK_SHARED", HERE.parents[1] / "shared")) / "data" / "dfki_pendubot"
TRAIN, TEST = (1, 2, 3), (4, 5)
GAIN = 5.0           # 1/s: the differentiated velocities are too noisy for K = 50


def load_runs(robot, runs, data):
    out = []
    for k in runs:
        log = fditk.read_robot_log(data / f"pendubot_perturbed_0{k}.csv", robot.joint_names)
        pert = np.column_stack([log.extra["pert_Joint1"], log.extra["pert_Joint2"]])
        out.append((log, pert))
    return out


def schedule_of(t, pert, joints, level=0.05):
    """Ground truth: one fault per pulse (|pert| above ``level`` of its peak)."""
    sched = []
    for i, j in enumerate(joints):
        on = np.abs(pert[:, i]) > level * max(np.abs(pert[:, i]).max(), 1e-12)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            sched.append({"type": "bias", "joints": [j], "start": float(t[a]),
                          "end": float(t[b - 1]), "value": float(pert[a:b, i][np.argmax(
                              np.abs(pert[a:b, i]))])})
    return sorted(sched, key=lambda f: f["start"])


def evaluate(robot, train, test, label):
    gen = fditk.MomentumResidual(robot, GAIN, method="trapezoid")
    # thresholds: the training runs where no perturbation acts
    rs, ts = [], []
    for log, pert in train:
        r = gen.run(log.t, log.q, log.dq, log.tau)
        quiet = np.all(np.abs(pert) < 1e-3, axis=1)
        rs.append(r[quiet])
        ts.append(log.t[quiet])
    thr = calibrate_thresholds(np.concatenate(ts), np.vstack(rs), robot.joint_names,
                               rule="quantile", q=0.99, margin=1.0, warn=False)
    det = FaultDetector(robot, thr, t_set=0.05, t_reset=0.05)
    scores, rms_err = [], []
    for log, pert in test:
        r = gen.run(log.t, log.q, log.dq, log.tau)
        rms_err.append(np.sqrt(np.mean((r - pert) ** 2, axis=0)))
        sched = schedule_of(log.t, pert, robot.joint_names)
        scores.append(score_detections(det.detect(log.t, r, log.q), sched, log.t[0], log.t[-1]))
    n = sum(len(s["faults"]) for s in scores)
    det_n = sum(len(s["faults"]) - s["missed"] for s in scores)
    delays = [f["delay"] for s in scores for f in s["faults"] if f["delay"] is not None]
    iso = sum(s["isolation_correct"] for s in scores)
    fa = sum(s["false_alarms"] for s in scores)
    hours = sum(s["nominal_hours"] for s in scores)
    return {"model": label, "thresholds": thr.values, "pulses": n, "detected": det_n,
            "isolated": iso, "mean_delay_s": float(np.mean(delays)) if delays else None,
            "false_alarms": fa, "false_alarms_per_hour": fa / hours if hours else None,
            "residual_minus_pulse_rms": {j: float(v) for j, v in zip(
                robot.joint_names, np.mean(rms_err, axis=0))}}


DESIGN = dict(gain=5.0, filter_gain=10.0, spike_window=5, adaptive=True, reset_ratio=0.5,
              cusum=True, margin=1.2, t_set=0.02, t_reset=0.05)


def evaluate_design(robot, train, test, label):
    """The issue-15 design (``DESIGN``) through :func:`fditk.detect_log`."""
    windows = [[(f["start"] - 0.05, f["end"] + 0.3) for f in schedule_of(
        log.t, pert, robot.joint_names)] for log, pert in train]
    scores = []
    for log, pert in test:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = detect_log(robot, log, nominal=[lg for lg, _ in train],
                             nominal_windows=windows, **DESIGN)
        sched = schedule_of(log.t, pert, robot.joint_names)
        scores.append(score_detections(res.events, sched, log.t[0], log.t[-1], grace=0.3))
    n = sum(len(s["faults"]) for s in scores)
    det_n = sum(len(s["faults"]) - s["missed"] for s in scores)
    delays = [f["delay"] for s in scores for f in s["faults"] if f["delay"] is not None]
    fa = sum(s["false_alarms"] for s in scores)
    return {"model": label, "thresholds": res.thresholds.values, "pulses": n,
            "detected": det_n, "isolated": sum(s["isolation_correct"] for s in scores),
            "mean_delay_s": float(np.mean(delays)) if delays else None, "false_alarms": fa,
            "design": {k: v for k, v in DESIGN.items()}}


def main(out="examples/out/pendubot", fast=False, data=None):
    """Identify, save, reload, detect; returns the two rows of the comparison.

    ``data``: the folder of the pendubot logs (default ``$FDITK_SHARED/data/dfki_pendubot``
    or ``../shared/data/dfki_pendubot`` beside the repository)."""
    data = Path(data) if data else DATA
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # the URDF's undeclared world link is repaired
        nominal = fditk.load_robot(str(data / "pendubot.urdf"))
    train = load_runs(nominal, TRAIN, data)
    test = load_runs(nominal, TEST, data)
    # identify on the training runs together (the short pulses are a small part of them)
    diag = Diagnosis(nominal, gain=GAIN,
                     candidates=DEFAULT_CANDIDATES + ("link_inertia",)).fit(
        [log for log, _ in train])
    print(diag.summary())
    model_path = out / "pendubot_model.toml"
    save_model(diag.improved_robot(), model_path, source=str(data / "pendubot.urdf"),
               force=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        saved = load_model(model_path)
    rows = [evaluate(nominal, train, test, "nominal URDF"),
            evaluate(saved, train, test, "saved model")]
    design = None if fast else evaluate_design(saved, train, test, "saved, design")
    print(f"\ntorque pulses on runs {TEST} (answer key pert_*), K = {GAIN} 1/s:")
    print(f"{'model':14s} {'pulses':>6s} {'detected':>8s} {'isolated':>8s} {'delay [s]':>9s} "
          f"{'false al.':>9s} {'thr J1':>7s} {'thr J2':>7s} {'|r-pert| J1':>11s} {'J2':>6s}")
    for r in rows:
        d = "-" if r["mean_delay_s"] is None else f"{r['mean_delay_s']:.3f}"
        th = list(r["thresholds"].values())
        e = list(r["residual_minus_pulse_rms"].values())
        print(f"{r['model']:14s} {r['pulses']:6d} {r['detected']:8d} {r['isolated']:8d} {d:>9s} "
              f"{r['false_alarms']:9d} {th[0]:7.3f} {th[1]:7.3f} {e[0]:11.3f} {e[1]:6.3f}")
    if design is not None:
        r = design
        d = "-" if r["mean_delay_s"] is None else f"{r['mean_delay_s']:.3f}"
        th = list(r["thresholds"].values())
        print(f"{r['model']:14s} {r['pulses']:6d} {r['detected']:8d} {r['isolated']:8d} {d:>9s} "
              f"{r['false_alarms']:9d} {th[0]:7.3f} {th[1]:7.3f}  (constant part; K2 = 10, "
              "adaptive, CUSUM)")
    write_json(out / "pendubot.json", {"train_runs": TRAIN, "test_runs": TEST, "gain": GAIN,
                                       "results": rows, "design": design})
    print("What limits it: even with the link inertias corrected, the residual left by the "
          "model during the swing-up (|r - pert| above, with peaks of several N m) is larger "
          "than the 0.2-0.5 N m pulses, so thresholds that keep false alarms away stay above "
          "most pulses.")
    return rows


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(*args[:1], fast="--fast" in sys.argv)
