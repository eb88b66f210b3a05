"""The model that predicts best: every correction the log supports, chosen by held-out error.

The greedy selection (:mod:`~fditk.diagnosis.selection`) names the few effects that
matter most: the story a user reads.  A full identification keeps, beside them, every
correction a rigid-body identification fits (Gaz et al. 2019, FIGAROH): each link's
inertial parameters (inside the pseudo-inertia cone, with the URDF as a weak prior in the
directions the log does not determine), and per joint viscous and Coulomb friction (its
transition velocity profiled), armature and a torque offset.  The named effects keep
the values they have alone (the story the user reads, and what the model file holds); the
further corrections are the constrained estimate on the residual those leave
(:func:`fit_given`: a correction confounded with a named effect, such as a wrist link's
mass with a payload on the flange's axis, cannot take its share).  The full set is what
the model file holds when it predicts the held-out blocks of the log better, consistently
across them (:func:`~fditk.diagnosis.statistics.heldout_test`), than the named effects
alone.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fditk.diagnosis.statistics import heldout_test

__all__ = ["FULL_FAMILY", "FullModel", "full_set", "compare_full", "fit_given",
           "scores_given", "prune"]

#: Per-joint effects a full identification adds (with each link's inertial correction).
FULL_FAMILY = ("viscous_friction", "coulomb_friction", "armature", "torque_bias")


@dataclass
class FullModel:
    """Whether the model file holds the full identification, and the evidence.

    Attributes
    ----------
    chosen : bool
        True when the full set predicts the held-out blocks better than the named effects.
    members : list of int
        Candidate ids of the full set (the named effects among them).
    heldout_named, heldout_full : float, N m
        Root of the summed held-out mean squares over the joints (unweighted residual
        units) of the named effects and of the full set.
    p_value : float
        One-sided p-value, over the blocks, that the full set predicts better.
    reason : str
    """

    chosen: bool
    members: list = field(default_factory=list)
    heldout_named: float = float("nan")
    heldout_full: float = float("nan")
    p_value: float = float("nan")
    reason: str = ""

    def to_dict(self, problem=None) -> dict:
        return {"chosen": "full identification" if self.chosen else "named effects",
                "heldout_rss_named": _finite(self.heldout_named),
                "heldout_rss_full": _finite(self.heldout_full),
                "p_value": _finite(self.p_value), "reason": self.reason}


def _finite(x):
    x = float(x)
    return x if np.isfinite(x) else None


def full_set(problem, S, last_joint=None) -> list:
    """The named effects ``S`` plus every excited candidate of the full identification
    that none of them refines or replaces (a Stribeck on a joint keeps its Coulomb out; a
    payload keeps the correction of the body moved by ``last_joint`` out)."""
    cands = problem.cands
    taken = {(cands[s].name, cands[s].joint) for s in S}
    refined = {(cands[cands[s].replaces].name, cands[s].joint) for s in S
               if cands[s].replaces is not None}
    has_payload = any(cands[s].name == "payload" for s in S)
    out = list(S)
    for k, c in enumerate(cands):
        if k in S or c.unexcited or c.replaces is not None:
            continue
        key = (c.name, c.joint)
        if key in taken or key in refined:
            continue
        if c.name in FULL_FAMILY and c.single:
            out.append(k)
        elif c.name == "link_inertia" and problem.is_body(k) and \
                not (has_payload and c.joint == last_joint):
            out.append(k)
    return out


def prune(problem, S, F, admissible) -> list:
    """``F`` without its added members (not in ``S``) whose estimate (:func:`fit_given`)
    sits on a bound of their domain (not significant) or outside it, all of them at once
    per round."""
    from fditk.diagnosis.selection import on_bound

    F = list(F)
    while len(F) > len(S):
        th = np.concatenate(fit_given(problem, S, [k for k in F if k not in S]))
        F = list(S) + [k for k in F if k not in S]
        drop = [k for k in F if k not in S and
                (on_bound(problem, F, th, k) or not admissible(problem, F, th, k))]
        if not drop:
            break
        F = [k for k in F if k not in drop]
    return F


def _solve_given(problem, S, E, A, b):
    """The named effects' estimate from ``S`` alone, then the further corrections ``E``
    on what they leave: ``(theta_S, theta_E)`` from the Gram data ``A (P, P)``, ``b (P,)``
    of the global columns."""
    cs, ce = problem.cols(S), problem.cols(E)
    th_s = problem.solve(cs, A[np.ix_(cs, cs)], b[cs]) if cs.size else np.zeros(0)
    b_e = b[ce] + (A[np.ix_(ce, cs)] @ th_s if cs.size else 0.0)
    return th_s, problem.solve(ce, A[np.ix_(ce, ce)], b_e)


def fit_given(problem, S, E):
    """Over the whole log: the named effects ``S`` as they are fitted alone (their values
    are the story the user reads and stay what the model file holds), the further
    corrections ``E`` fitted to the residual they leave.  ``(theta_S, theta_E)``."""
    A, b = problem.A_tot.sum(axis=0), problem.b_tot.sum(axis=0)
    return _solve_given(problem, S, E, A, b)


def scores_given(problem, S, E):
    """Held-out SSE per fold and joint ``(folds, nv)`` of :func:`fit_given`, each fold
    fitted without itself."""
    cols = np.concatenate([problem.cols(S), problem.cols(E)]).astype(int)
    Aall, ball = problem.A_tot.sum(axis=0), problem.b_tot.sum(axis=0)
    cv = np.empty_like(problem.c)
    for f in range(problem.folds):
        th = np.concatenate(_solve_given(problem, S, E, Aall - problem.A_tot[f],
                                         ball - problem.b_tot[f]))
        Af = problem.A[f][:, cols][:, :, cols]
        bf = problem.b[f][:, cols]
        cv[f] = problem.c[f] + 2 * bf @ th + np.einsum("m,imn,n->i", th, Af, th)
    return cv


def _heldout_rss(problem, cvf):
    """Root of the summed (over joints) held-out mean squares, in residual units."""
    per_joint = cvf.sum(axis=0) / problem.n_samples / np.maximum(problem.w, 1e-300) ** 2
    return float(np.sqrt(per_joint.sum()))


def compare_full(problem, S, F, level=0.05) -> FullModel:
    """Choose between the named effects ``S`` and the full set ``F`` by held-out error."""
    if len(F) == len(S):
        return FullModel(False, list(S), reason="no further correction is excited")
    cv_s = problem.scores_folds(S)[0]
    cv_f = scores_given(problem, S, [k for k in F if k not in S])
    d = cv_s.sum(axis=1) - cv_f.sum(axis=1)            # per block, all joints (weighted)
    p = heldout_test(d)
    named, full = _heldout_rss(problem, cv_s), _heldout_rss(problem, cv_f)
    chosen = bool(p < level and full < named)
    if chosen:
        reason = (f"the full identification ({len(F) - len(S)} corrections beside the "
                  f"named effects) predicts the held-out blocks better: {named:.3g} -> "
                  f"{full:.3g} N m (root of summed squares), p = {p:.2g}")
    else:
        reason = (f"the further corrections do not predict the held-out blocks better "
                  f"({named:.3g} vs {full:.3g} N m, p = {p:.2g}): the model file holds the "
                  "named effects only")
    return FullModel(chosen, list(F) if chosen else list(S), named, full, p, reason)
