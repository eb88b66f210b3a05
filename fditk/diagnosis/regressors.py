"""Effect candidates and their momentum-residual regressors.

Every candidate effect is linear in its coordinates ``theta``; its contribution to
the momentum residual is the residual generator run on its regressor (the momentum
term ``dp/dtheta`` and the force term ``df/dtheta``).  What a candidate is (its
columns, the joints it acts on, the effect it refines, the grid of its fixed
non-linear parameters) is read from the effect class's declarations.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from fditk.errors import EffectError
from fditk.model.effects import EFFECTS
from fditk.residuals.recursion import scan_columns

__all__ = ["Candidate", "build_candidates", "regressor_function", "responses",
           "joint_responses", "eval_batch"]


def eval_batch(f, inputs, out_shapes, chunk=2048):
    """Evaluate a CasADi function on every sample: inputs ``(n, k)``, outputs ``(n, r, c)``.

    Uses ``Function.map`` and ``Function.buffer`` so arrays are read and written in
    place (no per-sample Python calls, no DM conversion).
    """
    n = inputs[0].shape[0]
    outs = [np.empty((n, r, c)) for r, c in out_shapes]
    cache = {}
    for a in range(0, n, chunk):
        b = min(a + chunk, n)
        m = b - a
        if m not in cache:
            cache[m] = f.map(m).buffer()
        buf, trig = cache[m]
        ins = [np.ascontiguousarray(x[a:b], dtype=float) for x in inputs]
        # a (m, k) C-order array is the column-major (k, m) matrix CasADi expects
        res = [np.empty((m, c, r)) for r, c in out_shapes]   # column-major (r, m*c)
        for i, x in enumerate(ins):
            buf.set_arg(i, memoryview(x))
        for i, y in enumerate(res):
            buf.set_res(i, memoryview(y))
        trig()
        for o, y in zip(outs, res):
            o[a:b] = y.transpose(0, 2, 1)
    return outs


@dataclass
class Candidate:
    """One effect instance tried by the diagnosis: a group of regressor columns."""

    name: str                 # effect interface name
    joint: str | None
    cls: type
    ncols: int
    joints_idx: list          # joints whose residual it changes
    fixed: dict = field(default_factory=dict)   # non-linear parameters held fixed (vs)
    replaces: int | None = None                 # candidate id it refines (stribeck)
    cols: list = field(default_factory=list)     # global column ids
    unexcited: str | None = None                 # why the log does not excite it
    band: tuple | None = None     # (low, high, why) set by the robot and the log

    @property
    def label(self) -> str:
        base = f"{self.name}@{self.joint}" if self.joint else self.name
        fixed = ", ".join(f"{k}={v:.3g}" for k, v in self.fixed.items()
                          if k not in self.cls.shape)
        return f"{base}({fixed})" if fixed else base

    @property
    def single(self) -> bool:
        """Acts on its own joint only (collinearity with other effects is defined)."""
        return len(self.joints_idx) == 1 and self.cls.acts_on == "joint"

    def terms(self, dyn, theta, fixed=None):
        return self.cls.linear_terms(dyn, self.joint, theta, **(self.fixed if fixed is None
                                                                 else fixed))


def build_candidates(robot, names) -> list:
    """Candidates for the effect ``names`` on ``robot`` (a refining effect only beside the
    effect it refines, once per value of its grid)."""
    for n in names:
        if n not in EFFECTS:
            raise EffectError(f"unknown candidate effect {n!r}; known: {sorted(EFFECTS)}")
    cands = []
    for name in names:
        cls = EFFECTS[name]
        if cls.refines is not None:
            continue
        ncols = len(cls.linear_names)
        if cls.acts_on == "robot":
            cands.append(Candidate(name, None, cls, ncols, list(range(robot.nv))))
            continue
        # shape parameters start at their default and are estimated once selected
        shape = {k: float(cls.parameters[k].default) for k in cls.shape}
        for i, j in enumerate(robot.joint_names):
            if cls.acts_on == "supports":
                jid = robot.model.getJointId(j)
                idx = [int(x) - 1 for x in robot.model.supports[jid] if int(x) > 0]
            else:
                idx = [i]
            cands.append(Candidate(name, j, cls, ncols, idx, dict(shape)))
    for name in names:
        cls = EFFECTS[name]
        if cls.refines is None or cls.refines not in names:
            continue
        base = {c.joint: k for k, c in enumerate(cands) if c.name == cls.refines}
        (par, values), = cls.grid.items()
        for j, k in base.items():
            for v in values:
                cands.append(Candidate(name, j, cls, len(cls.linear_names), cands[k].joints_idx,
                                       {par: float(v)}, k))
    return cands


def regressor_function(dyn, cands):
    """CasADi function (q, dq, tau) -> (Pi, Phi, Phi_h), nv x total columns."""
    cols_p, cols_f = [], []
    for c in cands:
        th = ca.SX.sym("th", c.ncols)
        pe, fe = c.terms(dyn, [th[i] for i in range(c.ncols)])
        z = ca.DM.zeros(c.ncols)
        cols_p.append(ca.substitute(ca.jacobian(pe, th), th, z))
        cols_f.append(ca.substitute(ca.jacobian(fe, th), th, z))
    Pi = ca.horzcat(*cols_p)
    Phi = ca.horzcat(*cols_f)
    Phi_h = ca.substitute(Phi, dyn.tau, ca.SX.zeros(dyn.nv))
    return ca.Function("regressors", [dyn.q, dyn.dq, dyn.tau],
                       [ca.densify(Pi), ca.densify(Phi), ca.densify(Phi_h)],
                       ["q", "dq", "tau"], ["Pi", "Phi", "Phi_h"])


def responses(dyn, cands, log, K, method):
    """Per joint: ``(ids, R)``, the global column ids acting on it and their responses
    ``R (n, len(ids))`` [N m per unit of theta]; sets each candidate's ``cols``."""
    f = regressor_function(dyn, cands)
    ncol = sum(c.ncols for c in cands)
    k = 0
    for c in cands:
        c.cols = list(range(k, k + c.ncols))
        k += c.ncols
    nv = log.q.shape[1]
    Pi, Phi, Phh = eval_batch(f, [log.q, log.dq, log.tau], [(nv, ncol)] * 3)
    ids = [np.array([g for c in cands if i in c.joints_idx for g in c.cols], dtype=int)
           for i in range(nv)]
    # one scan over every (joint, column) pair
    Pc = np.concatenate([Pi[:, i, ids[i]] for i in range(nv)], axis=1)
    Ac = np.concatenate([Phi[:, i, ids[i]] for i in range(nv)], axis=1)
    Hc = np.concatenate([Phh[:, i, ids[i]] for i in range(nv)], axis=1)
    Kc = np.concatenate([np.full(len(ids[i]), K[i]) for i in range(nv)])
    R = scan_columns(log.t, Pc, Ac, Hc, Kc, method)
    out, k = [], 0
    for i in range(nv):
        out.append((ids[i], R[:, k:k + len(ids[i])]))
        k += len(ids[i])
    return out


def joint_responses(f, log, K, method, ncols, joints):
    """Responses of a CasADi regressor ``f`` (q, dq, tau) -> (Pi, Phi, Phi_h) of ``ncols``
    columns on each joint in ``joints``: ``(n, len(joints), ncols)``."""
    nv = log.q.shape[1]
    P, A, H = eval_batch(f, [log.q, log.dq, log.tau], [(nv, ncols)] * 3)
    return np.stack([scan_columns(log.t, P[:, i], A[:, i], H[:, i], np.full(ncols, K[i]),
                                  method) for i in joints], axis=1)
