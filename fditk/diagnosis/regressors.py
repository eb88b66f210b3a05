"""Effect candidates and their momentum-residual regressors.

Every candidate effect is linear in its coordinates ``theta``; its contribution to
the momentum residual is the residual generator run on its regressor (the momentum
term ``dp/dtheta`` and the force term ``df/dtheta``).  What a candidate is (its
columns, the joints it acts on, the effect it refines, the grid of its fixed
non-linear parameters) is read from the effect class's declarations.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from fditk.errors import EffectError
from fditk.model.effects import EFFECTS
from fditk.residuals.recursion import ColumnScan, scan_columns

__all__ = ["Candidate", "build_candidates", "regressor_function", "response_function", "responses",
           "joint_responses", "eval_batch"]


def eval_batch(f, inputs, out_shapes, chunk=256):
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
            cache[m] = f.map(m, "serial").buffer()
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


def response_function(dyn, cands, ids):
    """CasADi function ``(q, dq, tau) -> (P, A, H)``: for each joint ``i`` the entries of
    its row of ``(Pi, Phi, Phi_h)`` (:func:`regressor_function`) at the columns ``ids[i]``,
    joined (only what the responses need; common subexpressions merged)."""
    Pi, Phi, Phh = regressor_function(dyn, cands).call([dyn.q, dyn.dq, dyn.tau])
    outs = [ca.vertcat(*[X[i, int(g)] for i in range(len(ids)) for g in ids[i]])
            for X in (Pi, Phi, Phh)]
    outs = ca.cse([ca.densify(x) for x in outs])
    return ca.Function("responses", [dyn.q, dyn.dq, dyn.tau], outs,
                       ["q", "dq", "tau"], ["P", "A", "H"])


#: Samples of a log from which the responses run on generated C (the numbers are the same
#: as the CasADi virtual machine's).  Measured on a UR5 with the default candidates (4113
#: instructions): the virtual machine takes ~40 ns per instruction and sample with the
#: scan, gcc ~0.5 ms per instruction, so the library pays for itself from ~25k samples on
#: one log; it is cached on disk, and a robot's candidates give the same function on every
#: log (one build serves all its later diagnoses), hence a little below that.
COMPILE_SAMPLES = 20_000
#: The same for the small functions of one effect's columns (:func:`joint_responses`, ~90
#: instructions, e.g. the Coulomb-transition profile's): gcc's ~0.25 s start-up is paid back
#: from ~170k samples.
COMPILE_SAMPLES_SMALL = 200_000
#: Samples per stretch of :func:`responses` (a multiple of the scan's block).
STRETCH = 4096
#: Samples per call of the mapped regressor (building a CasADi map costs more than
#: linearly in its size; calling a small one often costs nothing).
_MAP = 256


#: The response functions built in this process, by robot, candidates, columns and form
#: (symbolic or compiled): a fleet, or a diagnosis repeated, builds each once.
_BUILT: "OrderedDict[tuple, ca.Function]" = OrderedDict()
_BUILT_KEPT = 16


def _built(dyn, cands, ids, compile_):
    """:func:`response_function` of ``cands`` at ``ids`` (compiled if ``compile_``), built
    once per process.  The key holds everything the function depends on: the robot's
    fingerprint (its dynamics and effects) and each candidate's effect, joint, fixed
    parameters, columns and joints."""
    key = (dyn.robot.fingerprint(),
           tuple((c.cls, c.joint, tuple(sorted(c.fixed.items())), c.ncols,
                  tuple(c.joints_idx)) for c in cands),
           tuple(tuple(int(g) for g in x) for x in ids), bool(compile_))
    try:
        hash(key)
    except TypeError:                   # a plugin's fixed parameter that is not a number
        key = None
    if key in _BUILT:
        _BUILT.move_to_end(key)
        return _BUILT[key]
    f = response_function(dyn, cands, ids)
    if compile_:
        from fditk.codegen.build import compiled

        f, = compiled([f], f"fditk_responses_{f.n_instructions()}_", warn=False)
    if key is None:
        return f
    _BUILT[key] = f
    while len(_BUILT) > _BUILT_KEPT:
        _BUILT.popitem(last=False)
    return f


def _response_evaluator(dyn, cands, ids, n_samples):
    return _built(dyn, cands, ids, n_samples >= COMPILE_SAMPLES)


def responses(dyn, cands, log, K, method, evaluator=None):
    """Per joint: ``(ids, R)``, the global column ids acting on it and their responses
    ``R (n, len(ids))`` [N m per unit of theta]; sets each candidate's ``cols``.

    Streamed: the regressors of a stretch of samples are evaluated (generated C on long
    logs, see :data:`COMPILE_SAMPLES`) and scanned (:class:`ColumnScan`) before the next,
    so only the responses themselves are held, never the full ``(n, nv, P)`` regressors.
    ``evaluator``: the :func:`response_function` (or its compiled form) to use.
    """
    k = 0
    for c in cands:
        c.cols = list(range(k, k + c.ncols))
        k += c.ncols
    nv = log.q.shape[1]
    n = log.n_samples
    ids = [np.array([g for c in cands if i in c.joints_idx for g in c.cols], dtype=int)
           for i in range(nv)]
    f = evaluator or _response_evaluator(dyn, cands, ids, n)
    return [(ids[i], R) for i, R in enumerate(_stream(f, ids, log, K, method))]


def _stream(f, ids, log, K, method):
    """Run the response function ``f`` on ``log`` stretch by stretch and scan it: per
    joint ``i`` its responses ``(n, len(ids[i]))``."""
    nv = len(ids)
    n = log.n_samples
    L = sum(len(x) for x in ids)
    Kc = np.concatenate([np.full(len(ids[i]), K[i]) for i in range(nv)])
    scan = ColumnScan(log.t, Kc, method)
    out = [np.empty((n, len(x))) for x in ids]
    offs = np.concatenate([[0], np.cumsum([len(x) for x in ids])])
    maps = {}
    a = 0
    while a < n:
        b = min(n, a + STRETCH + (1 if a == 0 else 0))
        ins = [np.ascontiguousarray(x[a:b], dtype=float) for x in (log.q, log.dq, log.tau)]
        res = [np.empty((b - a, L)) for _ in range(3)]       # column-major (L, m)
        for e0 in range(0, b - a, _MAP):
            e1 = min(e0 + _MAP, b - a)
            if e1 - e0 not in maps:
                maps[e1 - e0] = f.map(e1 - e0, "serial").buffer()
            buf, trig = maps[e1 - e0]
            for i, x in enumerate(ins):
                buf.set_arg(i, memoryview(x[e0:e1]))
            for i, y in enumerate(res):
                buf.set_res(i, memoryview(y[e0:e1]))
            trig()
        R = scan.feed(log.t[a:b], *res)
        for i in range(nv):
            out[i][a:b] = R[:, offs[i]:offs[i + 1]]
        a = b
    return out


def joint_responses(dyn, cands, log, K, method, joints):
    """Responses of the candidates ``cands`` (all their columns, in order) on each joint
    in ``joints``: ``(n, len(joints), ncols)`` (:func:`responses` with only those joints'
    regressor entries evaluated)."""
    ncols = sum(c.ncols for c in cands)
    nv = log.q.shape[1]
    ids = [np.arange(ncols) if i in joints else np.zeros(0, dtype=int) for i in range(nv)]
    f = _built(dyn, cands, ids, log.n_samples >= COMPILE_SAMPLES_SMALL)
    out = _stream(f, ids, log, K, method)
    return np.stack([out[i] for i in joints], axis=1)
