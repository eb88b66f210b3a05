"""Greedy, grouped selection of the effects a log's residual needs.

An effect is kept only when (i) it lowers the held-out error consistently across
the blocks, (ii) an F-test with the effective sample size finds it significant,
(iii) it explains a minimum share of its joints' residual, or most of what is left of
it once the effects already selected are in by more than a torque sensor resolves
(``SelectionRules.residual_materiality``), and (iv) it changes the residual by a material
amount relative to that joint's measurement noise, and its estimate lies
within every parameter's domain; a fit that passes (i)-(iv) but needs a value outside a
domain is a finding (``outside``), never an effect.  Candidates the log does not excite
(``Candidate.unexcited``) are never tried.  The rules of
each effect (physical admissibility of an estimate, which effect it refines, its
priority among look-alikes) are read from the effect class.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from fditk.diagnosis.statistics import (
    explained_fraction,
    f_test,
    heldout_test,
    rms_change,
)

__all__ = ["SelectionRules", "select", "on_bound", "confusions", "rejected", "domain_problem", "admissible"]

logger = logging.getLogger("fditk")


@dataclass(frozen=True)
class SelectionRules:
    """The thresholds of :func:`select` (see :class:`~fditk.diagnosis.Diagnosis`)."""

    alpha: float = 0.01
    consistency: float = 0.05
    min_fraction: float = 0.01
    min_effect: float = 0.2
    collinearity: float = 0.98
    max_effects: int | None = None
    materiality: float = 0.001
    #: An effect that explains less than ``min_fraction`` of its joints' nominal residual
    #: is still material when it is most (half or more) of what is left there once the
    #: effects already selected are in, and changes the residual's RMS by at least this
    #: share of the joint's torque range: the half percent of range that joint-torque
    #: sensors and current-based torque estimates resolve (a 0.6 N m Coulomb term behind
    #: a payload and a gain on a joint that spans 40 N m is 1.5 %; what a residual
    #: generator's own discretization leaves behind a payload is a few tenths of one).
    residual_materiality: float = 0.005


def on_bound(problem, S, th, k) -> bool:
    """True if a coordinate of candidate k's constrained estimate in the set S sits on a
    finite bound of its domain (or plausible band): the effect is then not significant."""
    pos = {g: i for i, g in enumerate(problem.cols(S))}
    for g in problem.cands[k].cols:
        x, lo, hi = th[pos[g]], problem.lo[g], problem.hi[g]
        tol = 1e-7 * max(1.0, abs(x))
        if (np.isfinite(lo) and x <= lo + tol) or (np.isfinite(hi) and x >= hi - tol):
            return True
    return False


def _bound_finding(problem, trial, k):
    """Why the plain least squares of ``trial`` puts candidate k outside its domain or
    plausible band (None: it does not), with that fit's theta and whether it is the band
    (a value the effect allows but a diagnosis does not believe) rather than the domain."""
    cols = problem.cols(trial)
    thu = problem.unconstrained(cols)
    c = problem.cands[k]
    pos = {g: i for i, g in enumerate(cols)}
    x = thu[[pos[g] for g in c.cols]]
    if c.cls.inertial_body is not None and problem.is_body(k):
        # a body: its mass and centre of mass decide; an indefinite rotational inertia of
        # the plain fit is what the PSD-constrained estimate is there to correct
        msg, band = c.cls.linear_problem(c.joint, x[:4], **c.fixed), False
    else:
        msg, band = c.cls.linear_problem(c.joint, x, **c.fixed), False
        if msg is None:
            msg = c.cls.band_problem(c.joint, x, **c.fixed) or _data_band_problem(c, x)
            band = msg is not None
    return msg, [float(v) for v in x], band


def _data_band_problem(c, x) -> str | None:
    """The finding when ``x`` leaves the band the robot and the log set (``c.band``)."""
    if c.band is None:
        return None
    lo, hi, why = c.band
    for v, a, b in zip(x, lo, hi):
        if not a <= v <= b:
            return (f"{c.cls.main_parameter or c.cls.linear_names[0]} = {v:.3g} is outside "
                    f"the plausible band [{a:.3g}, {b:.3g}]: " + why.format(v=v, hi=b))
    return None


def domain_problem(problem, S, th, k) -> str | None:
    """Why candidate k's estimate in the set S (fit ``th``) is not a valid effect, or None."""
    pos = {g: i for i, g in enumerate(problem.cols(S))}
    c = problem.cands[k]
    x = th[[pos[g] for g in c.cols]]
    msg = c.cls.linear_problem(c.joint, x, **c.fixed)
    if msg is None and not c.cls.admissible_linear(x):
        msg = f"{c.label}: the estimate is not physical ({c.cls.title} far from its link)"
    return msg


def admissible(problem, S, th) -> str | None:
    """None if every estimate of the set is a valid effect (its parameters within their
    domains, the effect class decides), else the first problem."""
    for k in S:
        msg = domain_problem(problem, S, th, k)
        if msg:
            return msg
    return None


def _comparable(c, c2) -> bool:
    """Two single-joint candidates on one joint where one does not refine the other."""
    return (c.single and c2.single and c.joint == c2.joint
            and c.cls.refines != c2.name and c2.cls.refines != c.name)


def collinear_with(problem, k, S, collinearity) -> bool:
    """True if candidate k cannot be told from an already selected effect on its joint."""
    c = problem.cands[k]
    for s in S:
        c2 = problem.cands[s]
        if s == c.replaces or c2.replaces == k or not _comparable(c, c2):
            continue
        if c.cls.refines or c2.cls.refines:
            continue
        if problem.cos(k, s) > collinearity:
            return True
    return False


def confusions(problem, k, S, collinearity) -> list:
    """Labels of other candidates nearly collinear with candidate k's response on this log."""
    cands = problem.cands
    c = cands[k]
    if not c.single:
        return []
    out = []
    for k2, c2 in enumerate(cands):
        if (k2 == k or k2 in S or c2.replaces is not None or k2 == c.replaces
                or c2.unexcited or not _comparable(c, c2)):
            continue
        if problem.cos(k, k2) > collinearity:
            out.append(c2.name + f"@{c2.joint}")
    return out


def _prefer(problem, k, gain_cv, trials, S, trace, collinearity, cur_cv=None):
    """Among look-alikes that explain as much, the effect of lowest declared priority.

    "As much": the held-out error left by the look-alike is at most 10 % above the one
    left by ``k`` (``cur_cv`` the held-out error before either), so a bias never replaces
    a gain that leaves a residual many times smaller."""
    cands = problem.cands
    c = cands[k]
    if c.replaces is not None:
        return k
    if len(c.joints_idx) != 1:
        # a body on the same joints that explains as much (a payload and the last link's
        # correction are the same ten parameters): the lower priority, when admissible
        for g, k2, *_ in trials:
            c2 = cands[k2]
            if (k2 != k and c2.replaces is None and c2.joints_idx == c.joints_idx
                    and c2.cls.priority < c.cls.priority and g >= (1 - 1e-3) * gain_cv):
                trace.append(dict(trace[-1], candidate=c2.label, preferred_over=c.label))
                return k2
        return k
    confused = set(confusions(problem, k, S, collinearity))
    best, best_rank = k, c.cls.priority
    for g, k2, *_ in trials:
        c2 = cands[k2]
        close = g >= 0.95 * gain_cv if cur_cv is None else \
            (cur_cv - g) <= 1.1 * (cur_cv - gain_cv)
        if (c2.name + f"@{c2.joint}") in confused and close and \
                c2.cls.priority < best_rank:
            best, best_rank = k2, c2.cls.priority
    if best != k:
        trace.append(dict(trace[-1], candidate=cands[best].label, preferred_over=c.label))
    return best


def select(problem, rules: SelectionRules, noise_w, torque_range_w=None, start=()):
    """Greedy forward selection.

    Parameters
    ----------
    problem : FitProblem
    rules : SelectionRules
    noise_w : (nv,) array
        Weighted measurement-noise RMS of the residual per joint.
    torque_range_w : (nv,) array, optional
        Weighted torque range per joint (1st to 99th percentile): an effect must change the
        residual's RMS by ``rules.materiality`` of it (no 0.76 g payloads).
    start : sequence of int
        Candidates selected from the start, untested (effects the user gave, whose
        parameters the log is to estimate).

    Returns
    -------
    S : list of int
        Selected candidate ids.
    sse_nominal : (nv,) array
        Train SSE per joint with no effect.
    trace : list of dict
        Every test made (candidate, cv_gain, p-values, fraction, accepted).
    outside : list of dict
        Candidates that would pass every test, and fit better than what was accepted,
        but whose estimate lies outside a parameter's domain (``{"candidate", "problem",
        "band", "explained_fraction", "theta"}``, ``theta`` its linear coordinates,
        ``band`` True when the value is one the effect allows but outside its plausible
        band, e.g. an actuator delivering 2 % of its torque): findings, not effects.  Candidates the log does not excite (``unexcited``) are never
        tried.
    """
    cands = problem.cands
    noise_w = np.asarray(noise_w, float)
    # materiality: above the residual's noise and a share of the joint's torque range
    floor_w = rules.min_effect * noise_w
    left_floor_w = floor_w
    if torque_range_w is not None:
        floor_w = np.maximum(floor_w, rules.materiality * np.asarray(torque_range_w, float))
        left_floor_w = np.maximum(floor_w, rules.residual_materiality
                                  * np.asarray(torque_range_w, float))
    S = []
    sse_nominal = problem.scores_folds(S)[1]
    S = list(start)
    cur_cvf, cur_tr, _ = problem.scores_folds(S)
    trace = []
    limit = rules.max_effects or len(cands)
    outside = []
    while len(S) < limit:
        trials, bad = [], []
        for k, c in enumerate(cands):
            if k in S or c.unexcited:
                continue
            if c.replaces is not None and c.replaces not in S:
                continue
            if c.replaces is None and any(cands[s].replaces == k for s in S):
                continue
            if c.single and collinear_with(problem, k, S, rules.collinearity):
                continue
            trial = [s for s in S if s != c.replaces] + [k]
            cvf, tr, th = problem.scores_folds(trial)
            J = c.joints_idx
            item = (cur_cvf[:, J].sum() - cvf[:, J].sum(), k, cvf, tr, trial)
            msg = domain_problem(problem, trial, th, k)
            # the plain least squares needing a value outside the domain (or band) makes
            # the constrained estimate a compensator: a finding, never an effect; an
            # estimate on its bound is not significant
            msg_u, theta_u, band = _bound_finding(problem, trial, k)
            if msg_u is not None:
                cvu, tru, _ = problem.scores_folds(trial, constrained=False)
                bad.append((cur_cvf[:, J].sum() - cvu[:, J].sum(), k, cvu, tru, trial,
                            msg_u, theta_u, band))
            elif msg is not None:
                pos = {g: i for i, g in enumerate(problem.cols(trial))}
                bad.append(item + (msg, [float(th[pos[g]]) for g in c.cols], False))
            elif not on_bound(problem, trial, th, k) and \
                    admissible(problem, trial, th) is None:
                trials.append(item)
        trials.sort(key=lambda x: -x[0])

        def passes(gain_cv, k, cvf, tr, trial):
            c = cands[k]
            J = c.joints_idx
            extra = c.ncols - (cands[c.replaces].ncols if c.replaces is not None else 0)
            p_val = heldout_test(cur_cvf[:, J].sum(axis=1) - cvf[:, J].sum(axis=1))
            p_f = f_test(problem, cur_tr[J].sum(), tr[J].sum(), extra, trial, J)
            frac = explained_fraction(cur_tr, tr, sse_nominal, J)
            # materiality on what is left: the share of its joints' residual once the
            # effects already selected are in (a small Coulomb term behind a payload and
            # a gain is most of what remains on its joint), and an RMS change above that
            # joint's own noise floor
            left = explained_fraction(cur_tr, tr, cur_tr, J)
            gain_rms = rms_change(cur_tr, tr, problem.n_samples, J)
            material = frac >= rules.min_fraction or (
                left >= 0.5 and gain_rms >= left_floor_w[J].mean())
            ok = (p_f < rules.alpha and p_val < rules.consistency and material
                  and gain_rms >= floor_w[J].mean())
            return ok, p_val, p_f, frac

        accepted, best = None, 0.0
        for gain_cv, k, cvf, tr, trial in trials[:8]:
            if gain_cv <= 0:
                break
            c = cands[k]
            ok, p_val, p_f, frac = passes(gain_cv, k, cvf, tr, trial)
            trace.append({"candidate": c.label, "cv_gain": float(gain_cv),
                          "p_value": float(p_val), "p_value_f": float(p_f),
                          "fraction": float(frac), "accepted": bool(ok)})
            logger.debug("diagnosis trial %s", trace[-1])
            if ok:
                accepted = _prefer(problem, k, gain_cv, trials, S, trace, rules.collinearity,
                                   cur_cvf[:, c.joints_idx].sum())
                best = gain_cv
                break
        # fits better than what was accepted (or than nothing) that need a value outside a
        # domain: findings, not effects
        bad.sort(key=lambda x: -x[0])
        for gain_cv, k, cvf, tr, trial, msg, theta, band in bad[:8]:
            label = cands[k].label
            if gain_cv > best and passes(gain_cv, k, cvf, tr, trial)[0]:
                frac = explained_fraction(cur_tr, tr, sse_nominal, cands[k].joints_idx)
                outside = [o for o in outside if o["candidate"] != label]
                outside.append({"candidate": label, "problem": msg, "band": band,
                                "explained_fraction": float(np.clip(frac, 0.0, 1.0)),
                                "theta": theta})
        if accepted is None:
            break
        S = [s for s in S if s != cands[accepted].replaces] + [accepted]
        cur_cvf, cur_tr, _ = problem.scores_folds(S)
    return S, sse_nominal, trace, outside


def rejected(problem, S, sse_nominal) -> list:
    """Candidates not selected, with the share of the residual energy over all joints
    [N m²] each would remove added to the effects found, best first (the measure of
    :attr:`FittedEffect.explained_fraction`)."""
    cands = problem.cands
    cur_tr = problem.scores(S)[1]
    u = 1.0 / np.maximum(problem.w, 1e-300) ** 2
    total = max(float(np.sum(sse_nominal * u)), 1e-300)
    out = []
    for k, c in enumerate(cands):
        if k in S or c.replaces is not None or c.unexcited:
            continue
        if any(cands[s].replaces == k for s in S):
            continue
        tr = problem.scores(S + [k])[1]
        frac = float(np.sum((cur_tr - tr) * u)) / total
        out.append((c.label, float(np.clip(frac, 0.0, 1.0)) if np.isfinite(frac) else 0.0))
    out.sort(key=lambda x: -x[1])
    return out


def fitted_theta(problem, S):
    """Fitted linear coordinates of each selected candidate: ``{k: (ncols,) array}``."""
    cols = problem.cols(S)
    th = problem.fit(cols)
    pos = {g: i for i, g in enumerate(cols)}
    return {k: th[[pos[g] for g in problem.cands[k].cols]] for k in S}


def accepted_p_value(trace, label) -> float:
    """The held-out p-value with which ``label`` was last accepted (NaN if never)."""
    return next((tr["p_value"] for tr in reversed(trace)
                 if tr["candidate"] == label and tr["accepted"]), np.nan)
