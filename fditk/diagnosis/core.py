"""Model-discrepancy diagnosis: which physical effect does the model lack, and how large is it?

Acceleration-free: every candidate effect is linear in its coordinates
``theta``, so its contribution to the momentum residual is the residual
generator run on the effect's regressor (its momentum term ``dp/dtheta`` and its
force term ``df/dtheta``).  With ``G`` those responses (one column per
coordinate), the model with the effects added has the residual

    r(theta) = r_nominal + G theta,

and the diagnosis looks for the few effects whose ``theta`` make it small.
Selection is greedy and grouped (an effect instance is a group of columns),
scored on held-out contiguous blocks of the log (block cross-validation); an
effect is kept only when (i) it lowers the held-out error, consistently across
the blocks (one-sided t-test over blocks), (ii) an F-test with the effective
sample size of the autocorrelated residual finds it significant, and (iii) it
explains a minimum share of its joints' residual.  Effects whose responses are nearly collinear on this log (a joint
that never reverses cannot tell Coulomb friction from a bias) are reported as
not identifiable, with what they are confused with.

Residual and responses are low-pass filtered (zero-phase Butterworth, cut-off
``K / 2 pi`` Hz, the residual's own bandwidth) before fitting: above it they hold
only measurement noise, and the same velocity noise enters both the residual
(``p = M dq``) and some responses (armature), which would otherwise be fitted as
an effect.  RMS values are always reported on the unfiltered residual.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from fditk.io import RobotLog
from fditk.model.dynamics import SymbolicDynamics
from fditk.model.effects import EFFECTS, V_SCALE, Effect, Payload, StribeckFriction
from fditk.model.robots import Robot
from fditk.residuals.momentum import MomentumResidual
from fditk.residuals.recursion import scan_columns

__all__ = ["Diagnosis", "FittedEffect", "DEFAULT_CANDIDATES",
           "cross_correlation", "binned"]

#: Effects tried by default (stribeck_friction is tried as an upgrade of a found Coulomb).
DEFAULT_CANDIDATES = ("viscous_friction", "coulomb_friction", "stribeck_friction", "armature",
                      "payload", "torque_bias", "actuator_gain")
_STRIBECK_GRID = np.geomspace(0.02, 1.0, 9)


def _eval_batch(f, inputs, out_shapes, chunk=2048):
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


def _solve(A, b):
    """``theta = argmin |r + G theta|²`` from ``A = G^T G``, ``b = G^T r`` (tiny ridge)."""
    m = A.shape[0]
    ridge = 1e-10 * (np.trace(A) / max(m, 1) + 1e-300)
    return -np.linalg.solve(A + ridge * np.eye(m), b)


def _heldout_test(d):
    """One-sided p-value that held-out SSE improvements ``d`` (one per fold) are positive.

    The smaller of a t-test and a sign test over the contiguous blocks: blocks of a
    few seconds are close to independent even when samples are not, which a
    sample-level test cannot assume.
    """
    from scipy import stats

    d = np.asarray(d, float)
    if d.size < 3:
        return 0.0 if np.all(d > 0) else 1.0
    m, sd = d.mean(), d.std(ddof=1)
    if m <= 0:
        return 1.0
    p_t = 0.0 if sd == 0 else float(stats.t.sf(m / (sd / np.sqrt(d.size)), d.size - 1))
    # the sign test is robust to one block carrying most of the excitation (a swing-up)
    p_sign = float(stats.binom.sf(int(np.sum(d > 0)) - 1, d.size, 0.5))
    return min(p_t, p_sign)


def _acf_time(x, max_lag=None):
    """Integrated autocorrelation time (samples) with Geyer's initial positive sequence."""
    x = np.asarray(x, float) - np.mean(x)
    n = x.size
    if n < 4 or not np.any(x):
        return 1.0
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    acf /= acf[0]
    max_lag = n // 4 if max_lag is None else max_lag
    tau = 1.0
    for k in range(1, max_lag):
        if acf[k] <= 0.0:
            break
        tau += 2 * acf[k]
    return float(min(tau, n / 20.0))


def cross_correlation(r, x, max_lag):
    """Normalised cross-correlation ``corr(r[k], x[k - lag])`` for lags ``-max_lag..max_lag``."""
    r = np.asarray(r, float) - np.mean(r)
    x = np.asarray(x, float) - np.mean(x)
    den = np.sqrt(np.sum(r * r) * np.sum(x * x))
    lags = np.arange(-max_lag, max_lag + 1)
    if den == 0:
        return lags, np.zeros(lags.size)
    out = np.array([np.sum(r[max(l, 0):r.size + min(l, 0)] * x[max(-l, 0):x.size - max(l, 0)])
                    for l in lags]) / den
    return lags, out


def binned(x, y, bins=20):
    """Mean and standard deviation of ``y`` in equal-count bins of ``x``."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, max(len(edges) - 2, 0))
    centres, means, stds = [], [], []
    for b in range(max(len(edges) - 1, 1)):
        m = idx == b
        if m.sum() < 3:
            continue
        centres.append(float(np.mean(x[m])))
        means.append(float(np.mean(y[m])))
        stds.append(float(np.std(y[m])))
    return np.array(centres), np.array(means), np.array(stds)


@dataclass
class _Candidate:
    name: str                 # effect interface name
    joint: str | None
    cls: type
    ncols: int
    joints_idx: list          # joints whose residual it changes
    fixed: dict = field(default_factory=dict)   # non-linear parameters held fixed (vs)
    replaces: int | None = None                 # candidate id it upgrades (stribeck)
    cols: list = field(default_factory=list)     # global column ids

    @property
    def label(self):
        if self.name == "stribeck_friction":
            return f"{self.name}@{self.joint}(vs={self.fixed['vs']:.3g})"
        return f"{self.name}@{self.joint}" if self.joint else self.name


@dataclass
class FittedEffect:
    """One effect of a diagnosis, with its estimate and evidence.

    Attributes
    ----------
    effect : fditk.effects.Effect
        The effect at its estimated parameters.
    std : dict
        One standard deviation of each fitted parameter (autocorrelation-aware).
    explained_fraction : float
        Share of the residual energy of the effect's joints (all joints for a
        payload) that the effect explains, given the other significant effects.
    significant : bool
    identifiable : bool
        False when the log cannot tell it from the effects in ``confused_with``.
    p_value : float
    """

    effect: Effect
    std: dict
    explained_fraction: float
    significant: bool
    identifiable: bool = True
    confused_with: list = field(default_factory=list)
    p_value: float = float("nan")

    def to_dict(self):
        return {"effect": self.effect.name, "joints": self.effect.joints,
                "parameters": self.effect.public_parameters(),
                "std": self.std, "explained_fraction": float(self.explained_fraction),
                "significant": bool(self.significant), "identifiable": bool(self.identifiable),
                "confused_with": list(self.confused_with),
                "p_value": float(self.p_value)}


class Diagnosis:
    """Fit a library of named physical effects to a log's momentum residual.

    Parameters
    ----------
    robot : Robot
        The user's model (with any effects it already has).
    gain : float
        Residual gain K [1/s].
    method : {"trapezoid", "euler"}
        Residual discretization; the default keeps the generator's own
        discretization error from looking like a missing effect.
    candidates : sequence of str, optional
        Effect names to try (default :data:`DEFAULT_CANDIDATES`).
    folds : int
        Contiguous blocks for cross-validation.
    alpha : float
        Significance level of the F-test for adding an effect, with the effective
        sample size taken from the residual's autocorrelation (conservative while
        other smooth model errors remain unexplained).
    consistency : float
        Level of the one-sided t-test, over the held-out blocks, that the effect
        lowers the held-out error in general rather than in one block.
    min_fraction : float
        Smallest share of its joints' residual energy an effect must explain.
    min_effect : float
        Smallest RMS change of the residual an effect must make, relative to the
        residual's measurement noise on its joints: the guard against effects that are
        statistically detectable but immaterial (e.g. on a log already explained).
    collinearity : float
        |cosine| between two effects' responses above which they are not told apart.

    Examples
    --------
    >>> d = Diagnosis(robot).fit(log)
    >>> d.summary()
    >>> better = d.improved_robot()
    """

    def __init__(self, robot, *, gain=50.0, method="trapezoid", candidates=None, folds=10,
                 alpha=0.01, consistency=0.05, min_fraction=0.01, min_effect=0.2,
                 collinearity=0.98, max_effects=None, verbose=False):
        self.robot = robot
        self.gain = gain
        self.method = method
        self.candidates = candidates
        self.folds = folds
        self.alpha = alpha
        self.consistency = consistency
        self.min_fraction = min_fraction
        self.min_effect = min_effect
        self.collinearity = collinearity
        self.max_effects = max_effects
        self.verbose = verbose

    # ------------------------------------------------------------ regressors
    def _build_candidates(self, robot):
        names = list(DEFAULT_CANDIDATES if self.candidates is None else self.candidates)
        for n in names:
            if n not in EFFECTS:
                raise ValueError(f"unknown candidate effect {n!r}; known: {sorted(EFFECTS)}")
        cands = []
        for name in names:
            cls = EFFECTS[name]
            if name == "stribeck_friction":
                continue
            if name == "link_inertia":
                for i, j in enumerate(robot.joint_names):
                    jid = robot.model.getJointId(j)
                    sup = [int(x) - 1 for x in robot.model.supports[jid] if int(x) > 0]
                    cands.append(_Candidate(name, j, cls, 10, sup))
            elif cls.per_joint:
                for i, j in enumerate(robot.joint_names):
                    cands.append(_Candidate(name, j, cls, len(cls.linear_names), [i]))
            else:
                cands.append(_Candidate(name, None, cls, len(cls.linear_names),
                                        list(range(robot.nv))))
        if "stribeck_friction" in names and "coulomb_friction" in names:
            base = {c.joint: k for k, c in enumerate(cands) if c.name == "coulomb_friction"}
            for j, k in base.items():
                for vs in _STRIBECK_GRID:
                    cands.append(_Candidate("stribeck_friction", j, StribeckFriction, 2,
                                            cands[k].joints_idx, {"vs": float(vs)}, k))
        return cands

    def _regressor_function(self, dyn, cands):
        """CasADi function (q, dq, tau) -> (Pi, Phi, Phi_h), nv x total columns."""
        cols_p, cols_f = [], []
        for c in cands:
            th = ca.SX.sym("th", c.ncols)
            if c.cls is StribeckFriction:
                pe, fe = c.cls.linear_terms(dyn, c.joint, [th[0], th[1]], c.fixed["vs"], V_SCALE)
            else:
                pe, fe = c.cls.linear_terms(dyn, c.joint, [th[i] for i in range(c.ncols)])
            Jp = ca.jacobian(pe, th)
            Jf = ca.jacobian(fe, th)
            z = ca.DM.zeros(c.ncols)
            cols_p.append(ca.substitute(Jp, th, z))
            cols_f.append(ca.substitute(Jf, th, z))
        Pi = ca.horzcat(*cols_p)
        Phi = ca.horzcat(*cols_f)
        Phi_h = ca.substitute(Phi, dyn.tau, ca.SX.zeros(dyn.nv))
        return ca.Function("regressors", [dyn.q, dyn.dq, dyn.tau],
                           [ca.densify(Pi), ca.densify(Phi), ca.densify(Phi_h)])

    def _responses(self, dyn, cands, t, q, dq, tau, K):
        """Per joint: (n, ncols_i) responses and the global column ids acting on it."""
        f = self._regressor_function(dyn, cands)
        ncol = sum(c.ncols for c in cands)
        k = 0
        for c in cands:
            c.cols = list(range(k, k + c.ncols))
            k += c.ncols
        n, nv = q.shape
        Pi, Phi, Phh = _eval_batch(f, [q, dq, tau], [(nv, ncol)] * 3)
        ids = [np.array([g for c in cands if i in c.joints_idx for g in c.cols], dtype=int)
               for i in range(nv)]
        # one scan over every (joint, column) pair
        Pc = np.concatenate([Pi[:, i, ids[i]] for i in range(nv)], axis=1)
        Ac = np.concatenate([Phi[:, i, ids[i]] for i in range(nv)], axis=1)
        Hc = np.concatenate([Phh[:, i, ids[i]] for i in range(nv)], axis=1)
        Kc = np.concatenate([np.full(len(ids[i]), K[i]) for i in range(nv)])
        R = scan_columns(t, Pc, Ac, Hc, Kc, self.method)
        out, k = [], 0
        for i in range(nv):
            out.append((ids[i], R[:, k:k + len(ids[i])]))
            k += len(ids[i])
        return out

    # ------------------------------------------------------------ statistics
    def _grams(self, per_joint, r, folds):
        """Per fold and joint, the Gram matrices of the weighted responses, embedded in the
        global column space: ``A (F, nv, P, P)``, ``b (F, nv, P)``, ``c (F, nv)``."""
        n, nv = r.shape
        P = sum(c.ncols for c in self._cands)
        edges = np.linspace(0, n, folds + 1).astype(int)
        A = np.zeros((folds, nv, P, P))
        b = np.zeros((folds, nv, P))
        c = np.zeros((folds, nv))
        for i, (ids, R) in enumerate(per_joint):
            w = self._w[i]
            for f in range(folds):
                lo, hi = edges[f], edges[f + 1]
                Rf, rf = R[lo:hi] * w, r[lo:hi, i] * w
                A[f, i][np.ix_(ids, ids)] = Rf.T @ Rf
                b[f, i, ids] = Rf.T @ rf
                c[f, i] = rf @ rf
        self._A, self._b, self._c = A, b, c
        self._A_tot = A.sum(axis=1)          # (F, P, P): all joints
        self._b_tot = b.sum(axis=1)
        return None, edges

    def _cols(self, S):
        return np.array([g for k in S for g in self._cands[k].cols], dtype=int)

    def _fit(self, cols, train_folds):
        """Least squares over ``train_folds``: theta for the global columns ``cols``."""
        cols = np.asarray(cols, dtype=int)
        if cols.size == 0:
            return np.zeros(0)
        tf = list(train_folds)
        A = self._A_tot[tf][:, cols][:, :, cols].sum(axis=0)
        b = self._b_tot[tf][:, cols].sum(axis=0)
        return _solve(A, b)

    def _scores_folds(self, S):
        """Held-out SSE per fold and joint ``(folds, nv)``, train SSE per joint, theta."""
        cols = self._cols(S)
        F = self.folds
        if cols.size == 0:
            return self._c.copy(), self._c.sum(axis=0), np.zeros(0)
        At = self._A_tot[:, cols][:, :, cols]               # (F, m, m)
        bt = self._b_tot[:, cols]                           # (F, m)
        Aall, ball = At.sum(axis=0), bt.sum(axis=0)
        th_f = np.stack([_solve(Aall - At[f], ball - bt[f]) for f in range(F)])   # (F, m)
        Aij = self._A[:, :, cols][:, :, :, cols]            # (F, nv, m, m)
        bij = self._b[:, :, cols]                           # (F, nv, m)
        cv = (self._c + 2 * np.einsum("fim,fm->fi", bij, th_f)
              + np.einsum("fm,fimn,fn->fi", th_f, Aij, th_f))
        th = _solve(Aall, ball)
        tr = (self._c.sum(axis=0) + 2 * bij.sum(axis=0) @ th
              + np.einsum("m,imn,n->i", th, Aij.sum(axis=0), th))
        return cv, tr, th

    def _scores(self, S):
        cv_f, tr, th = self._scores_folds(S)
        return cv_f.sum(axis=0), tr, th

    # ------------------------------------------------------------------- fit
    def fit(self, log, *, progress=None):
        """Diagnose a log, or several logs of the same robot at once.

        Parameters
        ----------
        log : RobotLog or sequence of RobotLog
            With the robot's joints.  Several logs (different trajectories) share the
            effects' parameters, which conditions them better; each log keeps its own
            residual generator run (no motion is assumed between logs).
        progress : callable, optional
            ``progress(step, total, text)`` for progress bars.

        Returns
        -------
        self
        """
        robot = self.robot
        if not isinstance(robot, Robot):
            raise TypeError("robot must be a fditk Robot")
        logs = [log] if isinstance(log, RobotLog) else list(log)
        if not logs:
            raise ValueError("fit needs at least one log")
        logs = [lg.select(robot.joint_names) for lg in logs]
        self.robot_ = robot
        self.logs_ = logs
        self.log_ = _concatenate(logs)
        n = self.log_.n_samples
        if n < 10 * self.folds:
            raise ValueError(f"log {logs[0].path}: {n} samples are too few to diagnose "
                             f"(need at least {10 * self.folds})")
        ends = np.cumsum([lg.n_samples for lg in logs])
        self._splits = list(zip(np.concatenate([[0], ends[:-1]]), ends))
        gen = MomentumResidual(robot, self.gain, method=self.method)
        self.K_ = gen.K
        r = self._per_log(lambda lg: gen.run(lg.t, lg.q, lg.dq, lg.tau))
        self.residual_ = r
        self.rms_before_ = np.sqrt(np.mean(r**2, axis=0))
        scale = np.maximum(self.rms_before_, 1e-6 * max(self.rms_before_.max(), 1e-12))
        self._w = 1.0 / scale
        step = (lambda k, tot, txt: progress(k, tot, txt)) if progress else (lambda *a: None)
        step(1, 4, "regressors")
        dyn = SymbolicDynamics(robot)
        self._dyn = dyn
        self._cands = self._build_candidates(robot)
        parts = [self._responses(dyn, self._cands, lg.t, lg.q, lg.dq, lg.tau, self.K_)
                 for lg in logs]
        self._rf = self._lowpass_logs(r)
        # measurement-noise RMS of the residual (its out-of-band part), weighted like the fit
        self._noise_w = np.sqrt(np.mean((r - self._rf) ** 2, axis=0)) * self._w
        self._per_joint = [
            (parts[0][i][0], np.vstack([self._lowpass(lg.t, pj[i][1])
                                        for lg, pj in zip(logs, parts)]))
            for i in range(robot.nv)]
        _, self._edges = self._grams(self._per_joint, self._rf, self.folds)
        self._cos_cache = {}
        step(2, 4, "selection")
        self._select()
        step(3, 4, "refinement")
        self._refine(dyn)
        step(4, 4, "re-run")
        self._finish(gen)
        return self

    def _per_log(self, fn):
        """``fn(log)`` for every log, stacked along time."""
        return np.concatenate([fn(lg) for lg in self.logs_], axis=0)

    def _lowpass_logs(self, x):
        """:meth:`_lowpass` log by log of a time-stacked array."""
        return np.concatenate([self._lowpass(lg.t, x[a:b])
                               for lg, (a, b) in zip(self.logs_, self._splits)], axis=0)

    def _lowpass(self, t, x):
        """Zero-phase 4th-order Butterworth at K / 2 pi Hz (mean sample rate)."""
        from scipy.signal import butter, sosfiltfilt

        fs = (len(t) - 1) / (t[-1] - t[0])
        fc = float(np.min(self.K_)) / (2 * np.pi)
        if fc >= 0.45 * fs:
            return x
        sos = butter(4, fc, fs=fs, output="sos")
        return sosfiltfilt(sos, x, axis=0)

    def _excitation_notes(self):
        notes = []
        dq = self.log_.dq
        for i, j in enumerate(self.robot_.joint_names):
            pos = np.mean(dq[:, i] > 3 * V_SCALE)
            neg = np.mean(dq[:, i] < -3 * V_SCALE)
            if np.ptp(self.log_.q[:, i]) < 1e-3 and np.abs(dq[:, i]).max() < 3 * V_SCALE:
                notes.append(f"joint {j} does not move in this log: its friction, inertia and "
                             "gain cannot be identified")
            elif min(pos, neg) < 0.01:
                way = "positive" if pos > neg else "negative"
                notes.append(f"joint {j} never reverses (velocity {way} throughout): Coulomb "
                             "friction cannot be told from a torque bias on it")
        return notes

    def _select(self):
        cands = self._cands
        alpha = self.alpha
        S = []
        cur_cvf, cur_tr, _ = self._scores_folds(S)
        self._sse_nominal = cur_tr
        self.trace_ = []
        limit = self.max_effects or len(cands)
        while len(S) < limit:
            trials = []
            for k, c in enumerate(cands):
                if k in S:
                    continue
                if c.replaces is not None and c.replaces not in S:
                    continue
                if c.replaces is None and any(cands[s].replaces == k for s in S):
                    continue
                if self._collinear_with(k, S):
                    continue
                trial = [s for s in S if s != c.replaces] + [k]
                cvf, tr, th = self._scores_folds(trial)
                if not self._admissible(trial, th):
                    continue
                J = c.joints_idx
                trials.append((cur_cvf[:, J].sum() - cvf[:, J].sum(), k, cvf, tr, trial))
            trials.sort(key=lambda x: -x[0])
            accepted = None
            for gain_cv, k, cvf, tr, trial in trials[:8]:
                if gain_cv <= 0:
                    break
                c = cands[k]
                J = c.joints_idx
                extra = c.ncols - (cands[c.replaces].ncols if c.replaces is not None else 0)
                p_val = _heldout_test(cur_cvf[:, J].sum(axis=1) - cvf[:, J].sum(axis=1))
                p_f = self._f_test(cur_tr[J].sum(), tr[J].sum(), extra, trial, J)
                frac = (cur_tr[J].sum() - tr[J].sum()) / max(self._sse_nominal[J].sum(), 1e-300)
                rms_gain = np.sqrt(max(cur_tr[J].sum() - tr[J].sum(), 0.0)
                                   / (self.log_.n_samples * len(J)))
                ok = (p_f < alpha and p_val < self.consistency and frac >= self.min_fraction
                      and rms_gain >= self.min_effect * self._noise_w[J].mean())
                self.trace_.append({"candidate": c.label, "cv_gain": float(gain_cv),
                                    "p_value": float(p_val), "p_value_f": float(p_f),
                                    "fraction": float(frac), "accepted": bool(ok)})
                if self.verbose:
                    print(self.trace_[-1])
                if ok:
                    accepted = self._prefer(k, gain_cv, trials, S)
                    break
            if accepted is None:
                break
            k = accepted
            S = [s for s in S if s != cands[k].replaces] + [k]
            cur_cvf, cur_tr, _ = self._scores_folds(S)
        self._S = S
        self._alpha_used = alpha

    #: When two effects explain a joint equally well and the log cannot tell them apart,
    #: the more common physical explanation is named (and flagged as not identifiable).
    PRIORITY = ("coulomb_friction", "viscous_friction", "stribeck_friction", "torque_bias",
                "armature", "actuator_gain", "payload", "link_inertia")

    def _prefer(self, k, gain_cv, trials, S):
        cands = self._cands
        c = cands[k]
        if len(c.joints_idx) != 1 or c.replaces is not None:
            return k
        confused = set(self._confusions(k, S))
        best, best_rank = k, self._rank(c.name)
        for g, k2, *_ in trials:
            c2 = cands[k2]
            if (c2.name + f"@{c2.joint}") in confused and g >= 0.95 * gain_cv and \
                    self._rank(c2.name) < best_rank:
                best, best_rank = k2, self._rank(c2.name)
        if best != k:
            self.trace_.append(dict(self.trace_[-1], candidate=cands[best].label,
                                    preferred_over=c.label))
        return best

    #: Friction parameters must oppose the motion.
    NONNEGATIVE = {"viscous_friction": (0,), "coulomb_friction": (0,),
                   "stribeck_friction": (0, 1)}

    def _admissible(self, S, th):
        """Physically admissible estimates: friction >= 0, a payload's centre of mass
        within 2 m of the link (else it is a first-moment error, not a payload)."""
        pos = {g: i for i, g in enumerate(self._cols(S))}
        for k in S:
            c = self._cands[k]
            vals = th[[pos[g] for g in c.cols]]
            if any(vals[i] < 0 for i in self.NONNEGATIVE.get(c.name, ())):
                return False
            if c.name == "payload" and np.linalg.norm(vals[1:4]) > 2.0 * abs(vals[0]):
                return False
        return True

    def _cos(self, k1, k2):
        """Largest |cosine| between two single-joint candidates' responses (cached)."""
        key = (min(k1, k2), max(k1, k2))
        if key not in self._cos_cache:
            c1, c2 = self._cands[k1], self._cands[k2]
            i = c1.joints_idx[0]
            ids, R = self._per_joint[i]
            where = {g: j for j, g in enumerate(ids)}
            qx, _ = np.linalg.qr(R[:, [where[g] for g in c1.cols]])
            qy, _ = np.linalg.qr(R[:, [where[g] for g in c2.cols]])
            self._cos_cache[key] = float(np.linalg.svd(qx.T @ qy, compute_uv=False).max())
        return self._cos_cache[key]

    def _single(self, k):
        c = self._cands[k]
        return len(c.joints_idx) == 1 and c.name not in ("payload", "link_inertia")

    def _collinear_with(self, k, S):
        """True if candidate k cannot be told from an already selected effect on its joint."""
        c = self._cands[k]
        if not self._single(k):
            return False
        for s in S:
            c2 = self._cands[s]
            if s == c.replaces or c2.replaces == k or not self._single(s) or c2.joint != c.joint:
                continue
            if c.name == "stribeck_friction" or c2.name == "stribeck_friction":
                continue
            if self._cos(k, s) > self.collinearity:
                return True
        return False

    def _rank(self, name):
        return self.PRIORITY.index(name) if name in self.PRIORITY else len(self.PRIORITY)

    def _f_test(self, sse0, sse1, extra, S, J):
        """p-value of adding ``extra`` parameters (effective sample size from the residual)."""
        from scipy import stats

        if sse1 <= 0 or extra <= 0:
            return 0.0 if sse1 < sse0 else 1.0
        e = self._current_residual(S)
        n_eff = 0.0
        for i in J:
            n_eff += e.shape[0] / _acf_time(e[:, i])
        p_tot = sum(self._cands[s].ncols for s in S if set(self._cands[s].joints_idx) & set(J))
        dof = max(n_eff - p_tot, 1.0)
        F = ((sse0 - sse1) / extra) / (sse1 / dof)
        if F <= 0:
            return 1.0
        return float(stats.f.sf(F, extra, dof))

    def _current_residual(self, S):
        cols = [g for c in S for g in self._cands[c].cols]
        th = self._fit(cols, range(self.folds))
        pos = {g: k for k, g in enumerate(cols)}
        e = self._rf.copy()
        for i, (ids, R) in enumerate(self._per_joint):
            loc = [k for k, g in enumerate(ids) if g in pos]
            if loc:
                e[:, i] += R[:, loc] @ th[[pos[ids[k]] for k in loc]]
        return e

    def _refine(self, dyn):
        """Refine Stribeck velocities (1-D search); estimates of the selected set."""
        from scipy.optimize import minimize_scalar

        S = self._S
        cands = self._cands
        self._vs = {}
        changed = False
        for k in S:
            c = cands[k]
            if c.name != "stribeck_friction":
                continue
            i = c.joints_idx[0]
            others = [s for s in S if s != k]

            def columns(logvs, c=c, i=i):
                cc = _Candidate(c.name, c.joint, c.cls, 2, [i], {"vs": float(np.exp(logvs))})
                f = self._regressor_function(dyn, [cc])

                def one(lg):
                    P, A, H = _eval_batch(f, [lg.q, lg.dq, lg.tau], [(self.robot_.nv, 2)] * 3)
                    return self._lowpass(lg.t, scan_columns(lg.t, P[:, i], A[:, i], H[:, i],
                                                            np.full(2, self.K_[i]),
                                                            self.method))
                return self._per_log(one)

            def sse_for(logvs, i=i, others=others):
                R = columns(logvs)
                e = self._current_residual(others)[:, i]
                th, *_ = np.linalg.lstsq(R, -e, rcond=None)
                return float(np.sum((e + R @ th) ** 2)), th
            g = np.log(_STRIBECK_GRID)
            b = int(np.argmin([sse_for(x)[0] for x in g]))     # best on the whole log
            lo, hi = g[max(b - 1, 0)], g[min(b + 1, len(g) - 1)]
            res = minimize_scalar(lambda x: sse_for(x)[0], bounds=(lo, hi), method="bounded",
                                  options={"xatol": 0.01})
            self._vs[k] = float(np.exp(res.x))
            # the responses at the refined vs replace the grid's, so every estimate uses it
            ids, R = self._per_joint[i]
            where = {g: j for j, g in enumerate(ids)}
            R[:, [where[g] for g in c.cols]] = columns(res.x)
            c.fixed = {"vs": self._vs[k]}
            changed = True
        if changed:
            self._grams(self._per_joint, self._rf, self.folds)
            self._cos_cache = {}
        self._refine_payload(dyn)

    def _refine_payload(self, dyn, iterations=5):
        """Add a point-mass payload's own rotational inertia to its fit (fixed point).

        The payload's linear coordinates (m, m c) leave out the rotational inertia of
        the point mass about the link origin, ``(|h|² I - h h^T) / m``; its response is
        linear in those 6 entries, so each iteration moves it to the target side and
        refits.
        """
        S = self._S
        ks = [k for k in S if self._cands[k].name == "payload"]
        if not ks:
            return
        k = ks[0]
        nv = self.robot_.nv
        I6 = ca.SX.sym("I6", 6)
        pe, fe = Payload.body_terms(dyn, [0.0, 0.0, 0.0, 0.0], [I6[i] for i in range(6)])
        f = ca.Function("rot", [dyn.q, dyn.dq, dyn.tau],
                        [ca.densify(ca.jacobian(pe, I6)), ca.densify(ca.jacobian(fe, I6)),
                         ca.densify(ca.substitute(ca.jacobian(fe, I6), dyn.tau,
                                                  ca.SX.zeros(nv)))])
        def one(lg):
            P, A, H = _eval_batch(f, [lg.q, lg.dq, lg.tau], [(nv, 6)] * 3)
            return np.stack([self._lowpass(lg.t, scan_columns(lg.t, P[:, i], A[:, i], H[:, i],
                                                              np.full(6, self.K_[i]),
                                                              self.method))
                             for i in range(nv)], axis=1)        # (n, nv, 6)
        Rrot = self._per_log(one)
        rf0 = self._rf.copy()
        for _ in range(iterations):
            cols = self._cols(S)
            th = self._fit(cols, range(self.folds))
            c = self._cands[k]
            pos = {g: i for i, g in enumerate(cols)}
            m, h = th[pos[c.cols[0]]], th[[pos[g] for g in c.cols[1:]]]
            if abs(m) < 1e-9:
                break
            Io = (h @ h * np.eye(3) - np.outer(h, h)) / m
            i6 = np.array([Io[0, 0], Io[0, 1], Io[0, 2], Io[1, 1], Io[1, 2], Io[2, 2]])
            self._rf = rf0 + Rrot @ i6
            self._grams(self._per_joint, self._rf, self.folds)

    def _finish(self, gen):
        robot = self.robot_
        S = self._S
        cands = self._cands
        cols = [g for k in S for g in cands[k].cols]
        th = self._fit(cols, range(self.folds))
        pos = {g: i for i, g in enumerate(cols)}
        e = self._current_residual(S)
        # parameter covariance, autocorrelation-aware
        effects, fitted = [], []
        self._projection_notes = []
        for k in S:
            c = cands[k]
            theta = th[[pos[g] for g in c.cols]]
            fixed = {}
            if c.name == "stribeck_friction":
                fixed = {"vs": self._vs.get(k, c.fixed["vs"])}
            if c.name == "link_inertia":
                A = self._A_tot[:, c.cols][:, :, c.cols].sum(axis=0)
                theta = self._consistent_link(c.joint, theta, A)
            eff = c.cls.from_linear(c.joint, theta, **fixed)
            effects.append(eff)
            fitted.append((k, c, eff, theta))
        self.effects_ = effects
        self.improved_ = robot.with_effects(*effects) if effects else robot
        gen2 = MomentumResidual(self.improved_, self.gain, method=self.method)
        self.residual_after_ = self._per_log(lambda lg: gen2.run(lg.t, lg.q, lg.dq, lg.tau))
        self.rms_after_ = np.sqrt(np.mean(self.residual_after_**2, axis=0))
        # evidence per effect: drop-one explained fraction, std, identifiability
        full_tr = self._scores(S)[1]
        results = []
        for k, c, eff, theta in fitted:
            J = c.joints_idx
            rest = [s for s in S if s != k]       # drop-one (a Stribeck drops to nothing)
            tr_rest = self._scores(rest)[1]
            frac = (tr_rest[J].sum() - full_tr[J].sum()) / max(self._sse_nominal[J].sum(), 1e-300)
            std = self._std(k, c, S, th, pos, e)
            confused = self._confusions(k, S)
            p = next((tr["p_value"] for tr in reversed(self.trace_)
                      if tr["candidate"] == c.label and tr["accepted"]), np.nan)
            results.append(FittedEffect(eff, std, float(frac), True, not confused, confused,
                                        float(p)))
        results.sort(key=lambda f: -f.explained_fraction)
        self.fitted_ = results
        self.notes_ = self._excitation_notes() + self._projection_notes
        for f in results:
            if not f.identifiable:
                self.notes_.append(f"{f.effect.label} explains the residual, but this log cannot "
                                   f"tell it from {', '.join(f.confused_with)}: excite the joint "
                                   "differently (e.g. reverse it) to tell them apart")
        if not results:
            self.notes_.insert(0, "no significant effect is missing: the residual is "
                               "consistent with noise for every candidate effect")
        self._remaining_note()
        # candidates that were not significant, best single-add first (for the report)
        self.rejected_ = self._rejected(S)

    def _remaining_note(self):
        """Say where a large in-band residual remains, far above the measurement noise."""
        t, r = self.log_.t, self.residual_after_
        lp = self._lowpass_logs(r)
        fs = (len(t) - 1) / (t[-1] - t[0])
        fc = float(np.min(self.K_)) / (2 * np.pi)
        noise = np.sqrt(np.mean((r - lp) ** 2, axis=0)) * np.sqrt(min(1.0, fc / (0.5 * fs)))
        band = np.sqrt(np.mean(lp**2, axis=0))
        before = np.sqrt(np.mean(self._lowpass_logs(self.residual_) ** 2, axis=0))
        bad = [j for j, b, nz, b0 in zip(self.joints, band, noise, before)
               if b > 3 * nz and b > 0.05 * b0 and b > 1e-9]
        self.unexplained_ = bad
        if bad:
            hint = ("" if "link_inertia" in (self.candidates or ()) else
                    "; if the URDF's link inertias are CAD guesses, try the link inertial "
                    "corrections (--links)")
            self.notes_.append(f"a residual well above the measurement noise remains on "
                               f"{', '.join(bad)}: the model still lacks something there that "
                               f"no candidate effect describes{hint}")

    def _consistent_link(self, joint, theta, A):
        """A physically consistent link-inertia correction with the same fit.

        ``theta`` (10 linear coordinates) holds only what the log determines (the base
        parameters; the rest is zero).  The corrected body (URDF + correction) must have a
        positive-definite pseudo-inertia ``[[tr(I)/2 1 - I, m c], [(m c)^T, m]]``
        (positive mass, inertia obeying the triangle inequality).  If it does not, a
        consistent body is searched along the directions the log cannot see (the null
        space of the responses, ``A`` their Gram matrix), which leaves the fit unchanged;
        failing that, the body is projected (eigenvalues clipped) and a note says so.
        """
        from scipy.optimize import minimize

        jid = self.robot_.model.getJointId(joint)
        nom = self.robot_.model.inertias[jid]
        m0 = float(nom.mass)
        c0 = np.array(nom.lever)
        I0 = np.array(nom.inertia) + m0 * (c0 @ c0 * np.eye(3) - np.outer(c0, c0))
        base = np.concatenate([[m0], m0 * c0, [I0[0, 0], I0[0, 1], I0[0, 2], I0[1, 1],
                                               I0[1, 2], I0[2, 2]]])
        eps = 1e-6 * max(m0, 1e-3)

        def pseudo(x):
            m, h = x[0], x[1:4]
            a = x[4:]
            Io = np.array([[a[0], a[1], a[2]], [a[1], a[3], a[4]], [a[2], a[4], a[5]]])
            P = np.zeros((4, 4))
            P[:3, :3] = 0.5 * np.trace(Io) * np.eye(3) - Io
            P[:3, 3] = P[3, :3] = h
            P[3, 3] = m
            return P

        def violation(x):
            w = np.linalg.eigvalsh(pseudo(x))
            return float(np.sum(np.minimum(w - eps, 0.0) ** 2))

        total = base + theta
        if violation(total) == 0.0:
            return theta
        w, V = np.linalg.eigh(A)
        N = V[:, w < 1e-9 * max(w.max(), 1e-300)]
        if N.shape[1]:
            # lambda_min of the pseudo-inertia is concave along the null space: push it
            # above a margin with the smallest move
            target = 1e-3 * max(m0, 1e-3) * max(np.trace(I0), 1e-6)
            sc = max(np.abs(base).max(), 1e-3)

            def obj(z):
                lam = np.linalg.eigvalsh(pseudo(total + N @ z)).min()
                return 1e4 * max(0.0, target - lam) ** 2 / target**2 + 1e-6 * (z @ z) / sc**2

            z = np.zeros(N.shape[1])
            for _ in range(3):
                z = minimize(obj, z, method="Powell",
                             options={"xtol": 1e-12, "ftol": 1e-14, "maxiter": 40000}).x
            cand = total + N @ z
            if np.linalg.eigvalsh(pseudo(cand)).min() > 0:
                self._projection_notes.append(
                    f"link_inertia@{joint}: among the corrections this log cannot tell apart, "
                    "the physically consistent one was chosen (positive mass, triangle "
                    "inequality); only its base parameters are determined")
                return cand - base
        wP, VP = np.linalg.eigh(pseudo(total))
        Pc = (VP * np.maximum(wP, eps)) @ VP.T
        Sc = Pc[:3, :3]
        Ic = np.trace(Sc) * np.eye(3) - Sc
        proj = np.concatenate([[Pc[3, 3]], Pc[:3, 3], [Ic[0, 0], Ic[0, 1], Ic[0, 2], Ic[1, 1],
                                                        Ic[1, 2], Ic[2, 2]]])
        self._projection_notes.append(
            f"link_inertia@{joint}: no physically consistent body fits this log exactly; the "
            "estimate was projected to the nearest consistent one (the error after is larger "
            "than the unconstrained fit)")
        return proj - base

    def _std(self, k, c, S, th, pos, e):
        cols = self._cols(S)
        m = len(cols)
        A = self._A_tot[:, cols][:, :, cols].sum(axis=0)
        J = c.joints_idx
        n = e.shape[0]
        sse = sum(np.sum((e[:, i] * self._w[i]) ** 2) for i in J)
        tau_i = np.mean([_acf_time(e[:, i]) for i in J])
        sigma2 = sse / max(n * len(J) - m, 1)
        try:
            cov = np.linalg.inv(A) * sigma2 * tau_i
        except np.linalg.LinAlgError:
            cov = np.full((m, m), np.inf)
        sd = np.sqrt(np.maximum(np.diag(cov)[[pos[g] for g in c.cols]], 0.0))
        names = c.cls.linear_names
        out = {}
        if c.name == "payload":
            m_est = th[pos[c.cols[0]]]
            out["mass"] = float(sd[0])
            out["com"] = [float(s / abs(m_est)) if abs(m_est) > 1e-9 else float("inf")
                          for s in sd[1:]]
        elif c.name == "actuator_gain":
            out["gain"] = float(sd[0])
        else:
            out = {nm: float(s) for nm, s in zip(names, sd)}
        return out

    def _confusions(self, k, S):
        """Other candidates whose response is nearly collinear with candidate k's on this log."""
        cands = self._cands
        c = cands[k]
        if not self._single(k):
            return []
        out = []
        for k2, c2 in enumerate(cands):
            if (k2 == k or k2 in S or c2.joint != c.joint or c2.replaces is not None
                    or k2 == c.replaces or not self._single(k2)):
                continue
            if c.name == "stribeck_friction" and c2.name == "coulomb_friction":
                continue
            if self._cos(k, k2) > self.collinearity:
                out.append(c2.name + f"@{c2.joint}")
        return out

    def _rejected(self, S):
        cands = self._cands
        cur_tr = self._scores(S)[1]
        out = []
        for k, c in enumerate(cands):
            if k in S or c.replaces is not None:
                continue
            if any(cands[s].replaces == k for s in S):
                continue
            tr = self._scores(S + [k])[1]
            J = c.joints_idx
            frac = (cur_tr[J].sum() - tr[J].sum()) / max(self._sse_nominal[J].sum(), 1e-300)
            out.append((c.label, float(frac)))
        out.sort(key=lambda x: -x[1])
        return out

    # ---------------------------------------------------------------- output
    @property
    def joints(self):
        return self.robot_.joint_names

    def to_dict(self) -> dict:
        """The diagnosis in the JSON layout of ``fditk diagnose``."""
        j = self.joints
        return {
            "robot": self.robot_.name,
            "joints": j,
            "samples": int(self.log_.n_samples),
            "duration_s": float(self.log_.duration),
            "residual_rms": {jn: float(v) for jn, v in zip(j, self.rms_before_)},
            "effects": [f.to_dict() for f in self.fitted_],
            "residual_rms_after": {jn: float(v) for jn, v in zip(j, self.rms_after_)},
            "notes": list(self.notes_),
            "not_significant": [{"candidate": lab, "explained_fraction": fr}
                                for lab, fr in self.rejected_[:10]],
            "gain": float(np.asarray(self.gain).ravel()[0]),
            "method": self.method,
        }

    def improved_robot(self) -> Robot:
        """The robot with every significant effect added at its estimate."""
        return self.improved_

    def summary(self) -> str:
        """Human-readable summary."""
        lines = [f"robot {self.robot_.name}: {self.log_.n_samples} samples, "
                 f"{self.log_.duration:.2f} s"]
        if self.fitted_:
            lines.append("missing effects, most explanatory first:")
            for f in self.fitted_:
                pars = ", ".join(_fmt_param(k, v, f.std.get(k))
                                 for k, v in f.effect.public_parameters().items()
                                 if k not in ("v_scale",) and not (k == "inertia" and
                                                                   f.effect.name == "payload"))
                flag = "" if f.identifiable else "  (NOT identifiable: or " + \
                    ", ".join(f.confused_with) + ")"
                lines.append(f"  {f.effect.label:40s} {pars:40s} explains "
                             f"{100 * f.explained_fraction:5.1f} %{flag}")
        for note in self.notes_:
            lines.append(f"note: {note}")
        lines.append(f"{'joint':28s} {'RMS before':>11s} {'RMS after':>10s}  [N m]")
        for jn, a, b in zip(self.joints, self.rms_before_, self.rms_after_):
            lines.append(f"{jn:28s} {a:11.4f} {b:10.4f}")
        return "\n".join(lines)


def _concatenate(logs):
    """One log of several (time shifted to continue; for plots and statistics only)."""
    if len(logs) == 1:
        return logs[0]
    ts, off = [], 0.0
    for lg in logs:
        dt = np.median(np.diff(lg.t)) if lg.n_samples > 1 else 1e-3
        ts.append(lg.t - lg.t[0] + off)
        off = ts[-1][-1] + dt
    cat = lambda name: np.concatenate([getattr(lg, name) for lg in logs], axis=0)  # noqa: E731
    return RobotLog(np.concatenate(ts), cat("q"), cat("dq"), cat("tau"), list(logs[0].joints),
                    {}, " + ".join(str(lg.path) for lg in logs))


def _fmt_param(k, v, s):
    if isinstance(v, list):
        vals = ", ".join(f"{x:.3g}" for x in v)
        return f"{k}=[{vals}]"
    if s is not None and (not np.isfinite(s) or s > 1e3 * max(abs(v), 1e-6)):
        return f"{k}=(not determined by this log)"
    if s is not None and np.isfinite(s):
        return f"{k}={v:.4g}±{s:.2g}"
    return f"{k}={v:.4g}"
