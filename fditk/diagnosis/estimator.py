"""Model-discrepancy diagnosis: which physical effect does the model lack, and how large is it?

Acceleration-free: every candidate effect is linear in its coordinates
``theta``, so its contribution to the momentum residual is the residual
generator run on the effect's regressor (:mod:`~fditk.diagnosis.regressors`).
With ``G`` those responses (one column per coordinate), the model with the
effects added has the residual

    r(theta) = r_nominal + G theta,

and the diagnosis looks for the few effects whose ``theta`` make it small.  Every
estimate is the joint constrained one (:func:`~fditk.diagnosis.estimation.solve_constrained`):
all selected effects at once, each inside its declared domain (friction >= 0, an actuator
gain in its plausible band, ...), every inertial body with a positive semi-definite
pseudo-inertia, certified before it is reported or saved.  A candidate the plain least
squares would put outside its domain is a finding, never an effect; one whose constrained
estimate sits on a bound is not significant.
Selection is greedy and grouped (an effect instance is a group of columns),
scored on held-out contiguous blocks of the log (:mod:`~fditk.diagnosis.estimation`,
:mod:`~fditk.diagnosis.selection`).  Effects whose responses are nearly collinear on
this log (a joint that never reverses cannot tell Coulomb friction from a bias) are
reported as not identifiable, with what they are confused with.

Residual and responses are low-pass filtered (zero-phase Butterworth, cut-off
``K / 2 pi`` Hz, the residual's own bandwidth) before fitting: above it they hold
only measurement noise, and the same velocity noise enters both the residual
(``p = M dq``) and some responses (armature), which would otherwise be fitted as
an effect.  RMS values are always reported on the unfiltered residual.
"""
from __future__ import annotations

import numpy as np

from fditk._validation import check_choice, check_in_range
from fditk.diagnosis import notes as _notes
from fditk.diagnosis.estimation import FitProblem, certify
from fditk.diagnosis.excitation import (
    DiagnosisError,
    check_excited,
    joint_excitation,
    unexcited_notes,
    unexcited_reason,
)
from fditk.diagnosis.gain import choose_gain
from fditk.diagnosis.fullmodel import compare_full, fit_given, full_set, prune
from fditk.diagnosis.refine import profile_shapes, refine_grid
from fditk.diagnosis.regressors import build_candidates, responses
from fditk.diagnosis.result import DiagnosisResult, FittedEffect
from fditk.diagnosis.selection import (
    SelectionRules,
    accepted_p_value,
    confusions,
    domain_problem,
    on_bound,
    rejected,
    select,
)
from fditk.diagnosis.signals import concatenate_logs, large_windows, zero_phase_lowpass
from fditk.diagnosis.statistics import parameter_std
from fditk.diagnosis.timing import PhaseClock
from fditk.io import RobotLog
from fditk.model.log_checks import check_positions
from fditk.model.dynamics import SymbolicDynamics
from fditk.model.effects import EFFECTS
from fditk.model.robots import Robot
from fditk.residuals.momentum import MomentumResidual, ResidualResult

__all__ = ["Diagnosis", "DEFAULT_CANDIDATES"]

#: Effects tried by default (stribeck_friction is tried as an upgrade of a found Coulomb).
DEFAULT_CANDIDATES = ("viscous_friction", "coulomb_friction", "stribeck_friction", "armature",
                      "payload", "torque_bias", "actuator_gain")


class Diagnosis:
    """Fit a library of named physical effects to a log's momentum residual.

    Parameters
    ----------
    robot : Robot
        The user's model (with any effects it already has).
    gain : float, optional
        Residual gain K [1/s]; default: chosen from the log
        (:func:`~fditk.diagnosis.gain.choose_gain`, the gain whose residual holds the
        least above its bandwidth), reported in ``result_.gain_choice``.
    method : {"trapezoid", "euler"}
        Residual discretization; the default keeps the generator's own
        discretization error from looking like a missing effect.
    candidates : sequence of str, optional
        Effect names to try (default :data:`DEFAULT_CANDIDATES`).
    folds : int
        Contiguous blocks for cross-validation.
    alpha : float
        Significance level of the F-test for adding an effect, with the effective
        sample size taken from the residual's autocorrelation.
    consistency : float
        Level of the one-sided test, over the held-out blocks, that the effect
        lowers the held-out error in general rather than in one block.
    min_fraction : float
        Smallest share of its joints' residual energy an effect must explain.
    min_effect : float
        Smallest RMS change of the residual an effect must make, relative to the
        residual's measurement noise on its joints.
    collinearity : float
        |cosine| between two effects' responses above which they are not told apart.
    max_effects : int, optional
        At most this many effects.
    materiality : float
        Smallest RMS change of the residual an effect must make, as a share of its joints'
        torque range (1st to 99th percentile of the measured torque, at least a tenth of
        the largest joint's).
    check : sequence of Effect, optional
        Effects of ``robot`` (e.g. those a user added by hand) that are parameters to
        check, not facts: they are fitted from the log with all their coordinates (a
        payload's centre of mass when only its mass was given) and ``result_.checked``
        says whether what was given fits; the improved model keeps what was given when it
        fits, else the estimate (neither is listed among the missing effects).

    Attributes
    ----------
    result_ : DiagnosisResult
    fitted_ : list of FittedEffect
    effects_ : list of Effect
    improved_ : Robot
    residual_, residual_after_ : (n, nv) arrays, N m
    rms_before_, rms_after_ : (nv,) arrays, N m
    notes_, unexplained_, rejected_, trace_ : lists
    unexcited_ : list of dict
        Candidates the log does not excite (``{"effect", "joint", "reason"}``), decided
        before fitting (:mod:`~fditk.diagnosis.excitation`): nothing is claimed about them.
    outside_domain_ : list of dict
        Fits that would need a parameter outside its domain: findings, never effects.
    excitation_ : list of JointExcitation
    K_ : (nv,) array, 1/s

    Raises
    ------
    DiagnosisError
        (from :meth:`fit`) options outside their ranges, no joint that moves, or no
        measured torque: nothing can be claimed.

    Examples
    --------
    >>> d = Diagnosis(robot).fit(log)
    >>> print(d.summary())
    >>> better = d.improved_robot()
    """

    def __init__(self, robot, *, gain=None, method="trapezoid", candidates=None, folds=10,
                 alpha=0.01, consistency=0.05, min_fraction=0.01, min_effect=0.2,
                 collinearity=0.98, max_effects=None, materiality=0.001, check=None):
        self.materiality = materiality
        self.check = check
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

    def fit(self, log, *, progress=None) -> Diagnosis:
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
        clock = PhaseClock()
        robot = self.robot
        if not isinstance(robot, Robot):
            raise TypeError("robot must be a fditk Robot")
        self._check_options()
        given, checked = robot, self._checked(robot)
        if checked:
            # effects the user added are parameters to check: fitted from the log (all their
            # linear coordinates, e.g. a payload's centre of mass when only its mass was
            # given), and compared with what was given
            robot = robot.without_effects().with_effects(
                *[e for e in robot.effects if e not in checked])
        logs = [log] if isinstance(log, RobotLog) else list(log)
        if not logs:
            raise DiagnosisError("fit needs at least one log")
        bad = [lg for lg in logs if not isinstance(lg, RobotLog)]
        if bad:
            raise DiagnosisError(f"log={bad[0]!r} is not a RobotLog (read it with "
                                 "fditk.read_robot_log)")
        logs = [lg.select(robot.joint_names) for lg in logs]
        for lg in logs:
            check_positions(robot, lg)
        cat = concatenate_logs(logs)
        if cat.n_samples < 10 * self.folds:
            raise DiagnosisError(f"log {logs[0].path}: {cat.n_samples} samples are too few to "
                                 f"diagnose with folds={self.folds} (need at least "
                                 f"{10 * self.folds}): record a longer log")
        exc = joint_excitation(logs, robot.joint_names)
        check_excited(exc, " + ".join(str(lg.path) for lg in logs))
        ends = np.cumsum([lg.n_samples for lg in logs])
        splits = list(zip(np.concatenate([[0], ends[:-1]]), ends))
        step = progress or (lambda *a: None)
        if self.gain is None and getattr(robot, "diagnosis_gain", None):
            gain = float(robot.diagnosis_gain)
            gain_choice = {"gain": gain, "chosen_from_data": False, "reason": (
                f"K = {gain:g}/s, the gain of the diagnosis that wrote the model file (a "
                "re-run compares like with like); --gain overrides")}
        elif self.gain is None:
            gain_choice = choose_gain(robot, logs, self.method)
            gain = gain_choice["gain"]
        else:
            gain, gain_choice = self.gain, {"gain": float(np.asarray(self.gain).ravel()[0]),
                                            "chosen_from_data": False,
                                            "reason": ""}
        clock.lap("gain choice")
        gen = MomentumResidual(robot, gain, method=self.method)
        K = gen.K
        r = np.concatenate([gen.run(lg.t, lg.q, lg.dq, lg.tau) for lg in logs], axis=0)

        def lp(x):
            return np.concatenate([zero_phase_lowpass(lg.t, x[a:b], K)
                                   for lg, (a, b) in zip(logs, splits)])

        rms = np.sqrt(np.mean(r**2, axis=0))
        w = 1.0 / np.maximum(rms, 1e-6 * max(rms.max(), 1e-12))
        clock.lap("residual")
        step(1, 4, "regressors")
        dyn = SymbolicDynamics(robot)
        names = list(DEFAULT_CANDIDATES if self.candidates is None else self.candidates)
        names += [e.name for e in checked if e.name not in names]
        cands = build_candidates(robot, names)
        keys = {(e.name, e.joint) for e in checked}
        forced = [k for k, c in enumerate(cands)
                  if (c.name, c.joint) in keys and c.replaces is None]
        for c in cands:
            c.unexcited = unexcited_reason(c, exc)
            c.band = c.cls.data_band(robot, c.joint, cat.q)
        parts = [responses(dyn, cands, lg, K, self.method) for lg in logs]
        _zero_regressors(cands, parts)
        clock.lap("regressors")
        rf = lp(r)
        noise_w = np.sqrt(np.mean((r - rf) ** 2, axis=0)) * w   # out-of-band RMS, weighted
        per_joint = []
        for i in range(robot.nv):
            per_joint.append((parts[0][i][0], _lowpassed(logs, [pj[i][1] for pj in parts], K)))
            for pj in parts:
                pj[i] = None                # the unfiltered responses are no longer held
        del parts
        clock.lap("filtering")
        bodies = []
        for c in cands:
            body = c.cls.inertial_body(robot, c.joint)
            if body is not None:
                bodies.append(([c.cols[i] for i in body[0]], np.asarray(body[1], float)))
        problem = FitProblem(cands, per_joint, rf, w, self.folds, bodies)
        clock.lap("gram")
        step(2, 4, "selection")
        rules = SelectionRules(self.alpha, self.consistency, self.min_fraction,
                               self.min_effect, self.collinearity, self.max_effects,
                               self.materiality)
        tau = cat.tau
        trange = np.percentile(tau, 99, axis=0) - np.percentile(tau, 1, axis=0)
        # a joint that hardly carries torque is judged on a tenth of the robot's torque scale
        # (a 0.6 % gain on a wrist that carries 0.3 N m is below any torque sensor's
        # resolution, not an effect)
        trange = np.maximum(trange, 0.1 * trange.max())
        S, sse_nominal, self.trace_, outside = select(problem, rules, noise_w, trange * w,
                                                      start=forced)
        S, suspect = _suspect_joints(problem, S, outside, self.trace_)
        clock.lap("selection")
        step(3, 4, "refinement")
        shapes = profile_shapes(problem, dyn, logs, S, K, self.method)
        refine_grid(problem, dyn, logs, S, K, self.method)
        clock.lap("refinement")

        step(4, 4, "re-run")
        S, late = _within_domains(problem, S)
        S, worse = _not_worse(problem, S, sse_nominal)
        outside, soft_notes = _softer_transition(problem, shapes, late + outside)
        for o in outside:
            fix = _notes.model_correction(robot, o)
            if fix:
                o["model_correction"] = fix
        clock.lap("joint estimate")
        full = self._full_model(problem, dyn, logs, S, K)
        clock.lap("full model")
        fitted, extra, proj_notes = self._estimates(problem, S, sse_nominal, full.members)
        # an effect given to check is not a missing one: the model keeps what was given
        # when the log agrees, else the estimate
        checks = [_notes.check_of(e, next((f for f in fitted if (f.effect.name, f.effect.joint)
                                           == (e.name, e.joint)), None)) for e in checked]
        kept = [e if c["fits"] else next(f.effect for f in fitted if (f.effect.name,
                                                                     f.effect.joint) ==
                                         (e.name, e.joint))
                for e, c in zip(checked, checks) if c["fits"] is not None]
        fitted = [f for f in fitted if (f.effect.name, f.effect.joint) not in keys]
        effects = kept + [f.effect for f in fitted] + extra
        improved = robot.with_effects(*effects) if effects else robot
        clock.lap("joint estimate")
        gen2 = MomentumResidual(improved, gain, method=self.method)
        r2 = np.concatenate([gen2.run(lg.t, lg.q, lg.dq, lg.tau) for lg in logs], axis=0)
        if fitted and np.sum(np.mean(r2**2, axis=0)) > np.sum(np.mean(r**2, axis=0)):
            # never report a fit that makes the model worse than it was
            proj_notes.append(
                "the effects fitted (" + ", ".join(f.effect.label for f in fitted) + ") "
                "would make the residual larger than the model's own on these logs: "
                "none is reported or saved")
            fitted, effects, improved, r2, extra = [], [], robot, r.copy(), []
            checks = [dict(c, fits=None, note=c["note"] + " (but the fit as a whole would "
                           "make the residual larger: nothing is saved)") for c in checks]
        clock.lap("residual after")
        fitted.sort(key=lambda f: -f.explained_fraction)
        unexcited = [{"effect": c.name, "joint": c.joint, "reason": c.unexcited}
                     for c in cands if c.unexcited and c.replaces is None]
        notes = (unexcited_notes(unexcited) + _notes.excitation_notes(exc, names)
                 + [_notes.outside_domain_note(o) for o in outside] + proj_notes)
        notes += soft_notes
        notes += [_notes.identifiability_note(f) for f in fitted if not f.identifiable]
        notes += _notes.last_body_notes(robot, names, fitted)
        bw = _notes.bandwidth_note(r, rf, float(np.min(np.asarray(gain, float))))
        if bw and gain_choice["chosen_from_data"]:
            bw = None       # the gain was chosen for the least of it: the choice says so
        if bw:
            notes.append(bw)
        for j, (finding, dropped) in suspect.items():
            notes.append(f"the torque of {j} is suspect ({finding} would explain it): "
                         f"{', '.join(dropped)} fitted there only as a compensator, not "
                         "reported or saved")
        if worse:
            notes.append("held out, the fit with " + ", ".join(worse) + " predicts worse than "
                         "the model without it: not reported or saved")
        if not fitted:
            which = "the log excites" if unexcited else "candidate"
            if all(c.unexcited for c in cands):
                text = ("the log excites none of the candidate effects: nothing can be "
                        "claimed about any of them")
            elif outside:
                text = "no physically valid effect explains the residual"
            else:
                text = (f"no significant effect is missing: the residual is consistent with "
                        f"noise for every {which} effect")
            notes.insert(len(unexcited_notes(unexcited)), text)
        ref = r
        if given.effects:           # measured against the URDF's residual, not the model's
            genu = MomentumResidual(given.without_effects(), gain, method=self.method)
            ref = np.concatenate([genu.run(lg.t, lg.q, lg.dq, lg.tau) for lg in logs], axis=0)
        bad = _notes.remaining_residual(cat.t, logs, splits, ref, r2, robot.joint_names, K,
                                        floor=rules.residual_materiality * trange)
        bad = [j for j, e in zip(robot.joint_names, exc) if j in bad and not e.torque_zero]
        if bad:
            hint = ("" if "link_inertia" in names else
                    "; if the URDF's link inertias are CAD guesses, try the link inertial "
                    "corrections (links=True, the link_inertia candidate)")
            notes.append(f"a residual well above the measurement noise remains on "
                         f"{', '.join(bad)}: the model still lacks something there that "
                         f"no candidate effect describes{hint}")
        notes = [c["note"] for c in checks] + notes
        if checked:       # the residual reported as "before" is the user's model's
            genb = MomentumResidual(given, gain, method=self.method)
            r = np.concatenate([genb.run(lg.t, lg.q, lg.dq, lg.tau) for lg in logs], axis=0)
            rms = np.sqrt(np.mean(r**2, axis=0))
        self.checked_ = checks
        joints = robot.joint_names
        self.robot_, self.logs_, self.log_, self.K_ = given, logs, cat, K
        self.residual_, self.residual_after_ = r, r2
        self.rms_before_ = rms
        self.rms_after_ = np.sqrt(np.mean(r2**2, axis=0))
        self.fitted_, self.effects_, self.improved_ = fitted, effects, improved
        self.notes_, self.unexplained_ = notes, bad
        self.unexcited_, self.outside_domain_, self.excitation_ = unexcited, outside, exc
        self.rejected_ = rejected(problem, S, sse_nominal)
        clock.lap("report")
        self.result_ = DiagnosisResult(
            robot=robot.name, joints=list(joints), samples=int(cat.n_samples),
            duration_s=float(cat.duration), gain=float(np.asarray(gain).ravel()[0]),
            method=self.method, before=ResidualResult(cat.t, r, joints, gain),
            after=ResidualResult(cat.t, r2, joints, gain), effects=fitted, notes=notes,
            rejected=self.rejected_, unexplained=bad, improved_robot=improved,
            large_residual=large_windows(cat.t, r, joints),
            logs=[str(lg.path) for lg in logs], unexcited=unexcited,
            outside_domain=outside, excitation={e.joint: e.to_dict() for e in exc},
            torque_rms={j: float(v) for j, v in zip(joints, np.sqrt(np.mean(cat.tau**2,
                                                                             axis=0)))},
            corrections=list(extra), model_choice=full.to_dict(), gain_choice=gain_choice,
            checked=checks, timings=clock.to_dict())
        return self

    def _checked(self, robot):
        """The effects of ``robot`` named by ``check`` (each must be one of its effects)."""
        checked = list(self.check or ())
        for e in checked:
            if not any(e is x for x in robot.effects):
                raise DiagnosisError(f"check={e!r}: not one of the model's effects "
                                     f"({[x.label for x in robot.effects]})")
        return checked

    def _check_options(self):
        """Refuse options outside their ranges (naming the parameter, value and range)."""
        def num(name, low, high=None, low_open=False, high_open=False, **kw):
            check_in_range(name, getattr(self, name), low=low, high=high, low_open=low_open,
                           high_open=high_open, error=DiagnosisError, **kw)

        num("folds", 3, integer=True, rng="(an integer >= 3)")
        num("alpha", 0, 1, low_open=True, high_open=True)
        num("consistency", 0, 1, low_open=True, high_open=True)
        num("min_fraction", 0, 1, high_open=True)
        num("min_effect", 0)
        num("collinearity", 0, 1, low_open=True)
        num("materiality", 0, 1, high_open=True)
        if self.max_effects is not None:
            num("max_effects", 1, integer=True, rng="(an integer >= 1, or None)")
        check_choice("method", self.method, ("trapezoid", "euler"), error=DiagnosisError)
        self.folds = int(self.folds)
        if self.candidates is not None and not list(self.candidates):
            raise DiagnosisError("candidates=[] names no effect to try: give at least one of "
                                 f"{sorted(EFFECTS)} (or None for the default)")

    def _full_model(self, problem, dyn, logs, S, K):
        """The full identification beside the named effects ``S``, chosen by held-out error
        (:mod:`~fditk.diagnosis.fullmodel`); its Coulomb transitions profiled."""
        F = full_set(problem, S, self.robot.joint_names[-1])
        if len(F) > len(S):
            profile_shapes(problem, dyn, logs, F, K, self.method,
                           only=[k for k in F if k not in S])
            F = prune(problem, S, F, lambda p, F, th, k: domain_problem(p, F, th, k) is None)
        full = compare_full(problem, S, F, self.consistency)
        self.full_model_ = full
        return full

    def _estimates(self, problem, S, sse_nominal, F=None):
        """The effects at the certified joint estimate, with their evidence and shares.

        Each effect's share is the drop of the nominal residual energy over all joints
        [N m²] when it is added, in the order the selection accepted them, to those before
        it (each refitted): the shares sum to what the effects explain together (at most
        1).
        ``F``: the full set the estimate is of (the named effects ``S`` among it); its
        other members are returned as effects only (the model file's further
        corrections).
        """
        F = list(S) if F is None else list(F)
        E = [k for k in F if k not in S]
        F = list(S) + E
        cols = problem.cols(F)
        th_all = np.concatenate(fit_given(problem, S, E))
        bad = certify(th_all, problem.lo[cols], problem.hi[cols], problem.local_bodies(cols))
        if bad:
            raise DiagnosisError("the joint estimate could not be certified physical ("
                                 + "; ".join(bad) + "): please report this log")
        pos = {g: i for i, g in enumerate(cols)}
        theta = {k: th_all[[pos[g] for g in problem.cands[k].cols]] for k in F}
        # evidence and shares are those of the named effects among themselves (the
        # further corrections would take a share of everything, and leave directions the
        # log does not determine); values are the full estimate's, as saved
        e = problem.current_residual(S)
        # shares: each effect's drop of the residual energy over all joints [N m^2] when
        # added in the order selected, so they sum to what the effects explain together
        u = 1.0 / np.maximum(problem.w, 1e-300) ** 2      # weighted SSE -> N m^2
        total0 = max(float(np.sum(sse_nominal * u)), 1e-300)
        prev = float(np.sum(sse_nominal * u))
        shares = {}
        for n, k in enumerate(S):
            now = float(np.sum(problem.scores(S[:n + 1])[1] * u))
            shares[k] = max(prev - now, 0.0) / total0
            prev = min(prev, now)
        fitted = []
        for k in S:
            c = problem.cands[k]
            eff = c.cls.from_linear(c.joint, theta[k], **c.fixed)
            frac = shares[k]
            confused = confusions(problem, k, S, self.collinearity)
            frac = float(np.clip(frac, 0.0, 1.0)) if np.isfinite(frac) else 0.0
            fitted.append(FittedEffect(eff, parameter_std(problem, k, S, e), frac, True,
                                       not confused, confused,
                                       float(accepted_p_value(self.trace_, c.label))))
        extra = [problem.cands[k].cls.from_linear(problem.cands[k].joint, theta[k],
                                                  **problem.cands[k].fixed)
                 for k in F if k not in S]
        return fitted, extra, []

    # ---------------------------------------------------------------- output
    @property
    def joints(self):
        return self.robot_.joint_names

    def to_dict(self) -> dict:
        """The diagnosis in the JSON layout of ``fditk diagnose``."""
        return self.result_.to_dict()

    def improved_robot(self) -> Robot:
        """The robot with every significant effect added at its estimate."""
        return self.improved_

    def summary(self) -> str:
        """Human-readable summary."""
        return self.result_.summary()


def _lowpassed(logs, Rs, K, group=16):
    """The responses ``Rs`` of each log low-passed and joined ``(n, m)``; one log's are
    filtered in place, ``group`` columns at a time (each column is filtered alone: the
    same numbers as all at once, in the memory of a few columns)."""
    if len(logs) > 1:
        return np.vstack([zero_phase_lowpass(lg.t, R, K) for lg, R in zip(logs, Rs)])
    (lg,), (R,) = logs, Rs
    for j in range(0, R.shape[1], group):
        R[:, j:j + group] = zero_phase_lowpass(lg.t, R[:, j:j + group], K)
    return R


def _zero_regressors(cands, parts):
    """Mark candidates whose responses are zero on every log (nothing excites them)."""
    for c in cands:
        if c.unexcited:
            continue
        peak = 0.0
        for part in parts:
            for i in c.joints_idx:
                ids, R = part[i]
                loc = np.isin(ids, c.cols)
                if loc.any():
                    peak = max(peak, float(np.max(np.abs(R[:, loc]))))
        if not peak > 1e-12:
            c.unexcited = "its regressor is zero throughout this log"


def _within_domains(problem, S):
    """Drop from ``S`` the effects whose final estimate (after refinement) lies outside a
    parameter's domain; return the rest and those findings."""
    out = []
    while S:
        th = problem.fit(problem.cols(S))
        # an effect the joint estimate puts on its bound is not significant: dropped
        at_bound = [k for k in S if on_bound(problem, S, th, k)]
        if at_bound:
            S = [s for s in S if s != at_bound[0]]
            continue
        msgs = [(k, domain_problem(problem, S, th, k)) for k in S]
        bad = [(k, m) for k, m in msgs if m]
        if not bad:
            break
        k, msg = bad[0]
        out.append({"candidate": problem.cands[k].label, "problem": msg, "band": False,
                    "explained_fraction": None})
        S = [s for s in S if s != k]
    return S, out


def _not_worse(problem, S, sse_nominal):
    """Drop effects, least useful first, while the held-out error of the set is worse than
    the model's own (never report a fit that predicts held-out data worse)."""
    dropped = []
    cv0 = problem.scores([])[0].sum()
    while S and problem.scores(S)[0].sum() > cv0:
        worst = min(S, key=lambda k: problem.scores([s for s in S if s != k])[0].sum())
        dropped.append(problem.cands[worst].label)
        S = [s for s in S if s != worst]
    return S, dropped


def _suspect_joints(problem, S, outside, trace):
    """A joint whose residual a finding outside an effect's plausible band explains (an
    actuator delivering 2 % of its torque: a broken actuator or a wrong tau column) has a
    suspect torque: an effect on that joint alone that explains clearly less than the
    finding (less than 90 % of its share) is only a compensator and is dropped.  A
    physically plausible look-alike that explains as much (Coulomb friction on a joint the
    model barely loads) stays."""
    suspect = {}
    for o in outside:
        frac = o.get("explained_fraction") or 0.0
        name, _, joint = o["candidate"].partition("@")
        if frac < 0.5 or not joint or not o.get("band"):
            continue
        for k in list(S):
            c = problem.cands[k]
            if not (c.single and c.joint == joint.split("(")[0]):
                continue
            own = next((t["fraction"] for t in reversed(trace)
                        if t["candidate"] == c.label and t["accepted"]), 0.0)
            if own < 0.9 * frac:
                S = [s for s in S if s != k]
                suspect.setdefault(c.joint, (o["candidate"], []))[1].append(c.label)
    return S, suspect


def _softer_transition(problem, shapes, outside):
    """Stribeck fits (tried at the default sharp transition) that want less friction near
    zero velocity (``fs < fc``, even ``fs < 0``) on a joint whose Coulomb transition the
    profile found softer than the default are what that softer transition looks like:
    evidence for it, not findings.  Returns ``(outside without them, notes)``."""
    soft = {problem.cands[k].joint: sh["value"] for k, sh in shapes.items()
            if sh["parameter"] == "v_scale"
            and sh["value"] > problem.cands[k].cls.parameters["v_scale"].default}
    keep, dropped = [], {}
    for o in outside:
        name, _, rest = o["candidate"].partition("@")
        joint = rest.split("(")[0]
        if name == "stribeck_friction" and joint in soft:
            dropped[joint] = soft[joint]
        else:
            keep.append(o)
    notes = [f"Stribeck fits on {j} at the default sharp transition wanted less friction "
             f"near zero velocity (fs < fc): what a softer Coulomb transition looks like; "
             f"its transition velocity is estimated at v_scale = {v:.3g} rad/s" for j, v in
             dropped.items()]
    return keep, notes
