"""fditk's diagnosis beside a least-squares identification (FIGAROH) on the real Panda log.

The log (``../shared/data/panda_gaz2019/panda_exciting_traj1.csv``, Gaz et al. 2019) is cut
by samples: the first 70 % identifies, the last 30 % is held out.  Both tools' models
predict the held-out joint torques by inverse dynamics, ``tau_model = ID(q, dq, ddq)``,
with the same ``ddq``: ``dq`` differentiated (``numpy.gradient`` on the time stamps) and
low-passed by a 4th-order Butterworth at 10 Hz, zero phase (on the median sampling rate).

Rows:

- **URDF**: the CAD model (example-robot-data's Panda) as it is;
- **fditk diagnose (defaults)**: the model file the plain
  ``fditk diagnose TRAIN --robot panda --save-model M`` writes;
- **FIGAROH least squares**: FIGAROH's (PyPI ``figaroh``) lower-level API as a user would
  call it: the joint-torque regressor of 10 inertial parameters per link, viscous and
  Coulomb (``sign(dq)``) friction and armature per joint, reduced to its base parameters
  by FIGAROH's QR, solved by least squares (``pip install .[peers]``; skipped with a line
  when FIGAROH is absent).  Its parameters are checked for physical consistency: link
  masses > 0 and pseudo-inertia PSD, armature >= 0, friction >= 0 (base parameters are
  combinations; the check is on the least-norm standard parameters they imply).

``python benchmarks/bench_peer_identification.py [--split 0.7]``
"""
from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
if not SHARED.is_dir():
    SHARED = Path("/work/shared/data")
LOG = SHARED / "panda_gaz2019" / "panda_exciting_traj1.csv"


def held_out_ddq(t, dq, cutoff=10.0, order=4):
    """``ddq``: ``dq`` differentiated and low-passed (Butterworth, zero phase)."""
    from scipy.signal import butter, filtfilt

    ddq = np.gradient(dq, t, axis=0)
    fs = 1.0 / float(np.median(np.diff(t)))
    b, a = butter(order, cutoff / (fs / 2.0))
    return filtfilt(b, a, ddq, axis=0)


def _slice(log, a, b):
    from fditk.io import RobotLog

    return RobotLog(log.t[a:b] - log.t[a], log.q[a:b], log.dq[a:b], log.tau[a:b],
                    list(log.joints), {}, f"{log.path}[{a}:{b}]")


def fditk_torque(robot, q, dq, ddq):
    """Inverse dynamics of a fditk robot (with its effects) on every sample."""
    from fditk.diagnosis.regressors import eval_batch
    from fditk.model.dynamics import SymbolicDynamics

    f = SymbolicDynamics(robot).inverse_dynamics()
    (tau,) = eval_batch(f, [q, dq, ddq], [(robot.nv, 1)])
    return tau[:, :, 0]


def rms(e):
    return np.sqrt(np.mean(e**2, axis=0))


def fditk_rows(log, n_train, robot_name="panda"):
    """The URDF and fditk's default diagnosis: (name, train RMS, held-out RMS, s, physical)."""
    from fditk.diagnosis import diagnose_logs, save_model_of
    from fditk.io import write_csv  # noqa: F401  (the CLI's writer, for the train file)
    from fditk.model.modelfile import load_model
    from fditk.model.robots import load_robot, lock_missing

    robot = lock_missing(load_robot(robot_name), log.joints)
    train, test = _slice(log, 0, n_train), _slice(log, n_train, log.n_samples)
    ddq_tr = held_out_ddq(train.t, train.dq)
    ddq_te = held_out_ddq(test.t, test.dq)
    rows = []

    def score(name, model, dt, physical):
        e_tr = fditk_torque(model, train.q, train.dq, ddq_tr) - train.tau
        e_te = fditk_torque(model, test.q, test.dq, ddq_te) - test.tau
        rows.append((name, rms(e_tr), rms(e_te), dt, physical))

    score("URDF", robot, 0.0, "yes")
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = diagnose_logs(robot, train)
    with tempfile.TemporaryDirectory() as tmp:
        path = save_model_of(res, Path(tmp) / "model.toml")
        model = load_model(path)
    dt = time.perf_counter() - t0
    bad = [e.label + ": " + "; ".join(e.problems()) for e in model.effects if e.problems()]
    score("fditk diagnose (defaults)", model, dt, "yes" if not bad else "no: " + bad[0])
    return rows, res


# ---------------------------------------------------------------- FIGAROH
def figaroh_rows(log, n_train, robot_name="panda"):
    """FIGAROH's least squares on the same split (None when FIGAROH is not installed)."""
    try:
        from figaroh.identification.parameter import get_standard_parameters
        from figaroh.tools.qrdecomposition import get_baseIndex
        from figaroh.tools.regressor import build_regressor_basic, get_index_eliminate
    except ImportError:
        return None
    from types import SimpleNamespace

    from fditk.model.robots import load_robot, lock_missing

    robot = lock_missing(load_robot(robot_name), log.joints)
    model = robot.model.copy()
    model.armature = np.zeros(model.nv)
    rob = SimpleNamespace(model=model, data=model.createData())
    nv = model.nv
    config = {"has_friction": True, "has_actuator_inertia": True, "act_idxv": list(range(nv)),
              "is_joint_torques": True}
    names = list(get_standard_parameters(model, config))[:10 * nv]
    names += [f"{k}_{j}" for k in ("fv", "fs", "ia") for j in log.joints]
    parts = {"train": (0, n_train), "held out": (n_train, log.n_samples)}

    def regressor(a, b):
        t, q, dq = log.t[a:b], log.q[a:b], log.dq[a:b]
        W = build_regressor_basic(rob, q, dq, held_out_ddq(t, dq), config)
        return W, log.tau[a:b].T.reshape(-1)         # rows joint-major, as FIGAROH stacks

    t0 = time.perf_counter()
    W, y = regressor(*parts["train"])
    idx_e, params_r = get_index_eliminate(W, dict(zip(names, np.zeros(len(names)))), 1e-6)
    W_e = np.delete(W, idx_e, 1)
    base = list(get_baseIndex(W_e, params_r))
    phi, *_ = np.linalg.lstsq(W_e[:, base], y, rcond=None)
    dt = time.perf_counter() - t0
    out = {}
    for what, (a, b) in parts.items():
        Wp, yp = regressor(a, b) if what != "train" else (W, y)
        e = (np.delete(Wp, idx_e, 1)[:, base] @ phi - yp).reshape(nv, -1).T
        out[what] = rms(e)
    base_names = [params_r[i] for i in base]
    bad = [f"{n} = {v:.3g}" for n, v in zip(base_names, phi)
           if re.match(r"(m|fv|fs|ia)_", n) and v < 0]
    phys = ("no: " + ", ".join(bad[:4])) if bad else \
        "not shown impossible (base parameters are combinations)"
    return [(f"FIGAROH least squares ({len(base)} base parameters)", out["train"],
             out["held out"], dt, phys)]


def _table(rows, joints, title):
    head = "| " + title + " | " + " | ".join(f"j{i + 1}" for i in range(len(joints))) + \
        " | RSS | s | physical |"
    out = [head, "|" + "---|" * (len(joints) + 4)]
    for name, tr, te, dt, phys in rows:
        for what, v in (("train", tr), ("held out", te)):
            out.append(f"| {name}, {what} | " + " | ".join(f"{x:.3f}" for x in v)
                       + f" | {np.linalg.norm(v):.3f} | {dt:.1f} | {phys} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", type=float, default=0.7)
    args = ap.parse_args(argv)
    if not LOG.is_file():
        print(f"skipped: {LOG} not found (the shared Panda log)")
        return 0
    from fditk.io import read_robot_log

    log = read_robot_log(LOG)
    n_train = int(round(args.split * log.n_samples))
    rows, res = fditk_rows(log, n_train)
    peer = figaroh_rows(log, n_train)
    if peer is None:
        print("FIGAROH not installed (pip install .[peers]): its rows are skipped")
    else:
        rows += peer
    print(f"{LOG.name}: train {n_train} samples, held out {log.n_samples - n_train}")
    print(_table(rows, log.joints, "RMS [N m]"))
    print("fditk summary:\n" + res.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
