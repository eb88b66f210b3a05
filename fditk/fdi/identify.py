"""What changed at a detected event, and how much: the diagnosis' named effects fitted to
the residual after the event, against the model before it.

A detected event says *when* the residual left its nominal band and *where* (an actuator
on a joint, a collision on a link).  When the change persists, the effect that started at
the event is a model change, and the diagnosis' machinery names it: each candidate effect
(:mod:`fditk.model.effects`, with its domain) is switched on from the event's start
``t_e``.  The momentum residual is linear in the effect's coordinates ``theta`` and its
response to an effect switched on at ``t_e`` is the residual generator run from ``t_e``
on the effect's regressor (:func:`~fditk.diagnosis.regressors.responses`); so both the
residual and the responses are restarted at ``t_e`` (the observer's state then holds
nothing of the time before), and on the window ``[t_e, t_end)``

    r_w(t) = r_nominal(t) + G(t) theta,

which is fitted as :class:`~fditk.diagnosis.Diagnosis` fits a log: residual and
responses low-passed at the observer's bandwidth, each joint weighted by its residual's
RMS, the estimate constrained to the effect's domain (a payload's pseudo-inertia kept
physical), its standard deviation the HAC sandwich of
:func:`~fditk.diagnosis.statistics.parameter_std`.

* **The change, not the model's old error.** The same effect is fitted on the stretch of
  the log before the event (up to :data:`BASE_SECONDS`, from the previous event's end on)
  and the change reported: the difference of the two estimates (a gain's ratio), their
  standard deviations combined.  A friction the model always lacked is not a rise.
* **Transient or persistent.** An event that ended, after which the residual of its
  joints stays at its nominal level (below threshold and its RMS within
  :data:`NOMINAL_RMS_FACTOR` of the nominal one, from :data:`SETTLE` time constants after
  its end) for ``quiet`` seconds (before the log ends), is a contact that came and went:
  ``transient``, not identified; inside a later change's window it is left out of that
  change's fit.
* **Candidates follow the isolation.** The joint effects (:data:`JOINT_EFFECTS`) of each
  joint an actuator hypothesis names, and for a collision hypothesis on a link the link's
  inertia; a payload on the last link always (a flange load's residual crosses where the
  motion loads it first, often on one joint).  Ranked by the share of what the event
  added to the residual (the window's low-passed residual energy over all joints minus
  its nominal level) each explains alone.
* **One change, several events.** A persistent change's residual can dip below its
  threshold (a friction rise at every velocity reversal) and cross again: the later events
  inside the window that the identified effect explains (it removes at least half of
  their peak or brings it below threshold) are the same change (``continues``); the
  window ends at the first one it does not explain, and is fitted again.
* **Identifiable.** The best effect explains at least :data:`MIN_SHARE` of the change,
  its main parameter is known within :data:`RELATIVE_SD` (one standard deviation
  relative to its size, a gain's relative to ``|gain - 1|``), and it predicts the window's
  held-out blocks consistently better than every other effect (:data:`CONFUSED_LEVEL`);
  else the reason, and the window that would be needed (the standard deviation falls as
  ``1/sqrt(T)``).
"""
from __future__ import annotations

import numpy as np

from fditk.diagnosis.statistics import heldout_test
from fditk.errors import EffectError

__all__ = ["identify_events", "ChangeTracker", "JOINT_EFFECTS", "MIN_SHARE", "RELATIVE_SD", "CONFUSED_LEVEL",
           "NOMINAL_RMS_FACTOR", "change_text"]

#: Per-joint effects tried for an actuator hypothesis on a joint.
JOINT_EFFECTS = ("actuator_gain", "torque_bias", "viscous_friction", "coulomb_friction",
                 "armature")
#: Least share of the change the best effect must explain to be the identification.
MIN_SHARE = 0.5
#: Largest standard deviation of the main parameter relative to its size.
RELATIVE_SD = 0.1
#: Another effect is told apart from the best one when the best predicts the window's
#: held-out blocks better at this one-sided level (:func:`heldout_test`); else confused.
CONFUSED_LEVEL = 0.05
#: A residual at its nominal level has an RMS within this factor of the nominal one.
NOMINAL_RMS_FACTOR = 3.0
#: Shortest window, in observer time constants 1/K (and at least 100 samples).
MIN_WINDOW_TIME_CONSTANTS = 10.0
#: Time constants 1/K after an earlier event before the stretch the change is measured from.
SETTLE = 5.0
#: Longest stretch before the event the change is measured from [s].
BASE_SECONDS = 10.0
#: Effects below this share are not listed.
LIST_SHARE = 0.02


def identify_events(robot, log, events, thresholds, gain, method="trapezoid", *,
                    nominal_ms=None, quiet=1.0, folds=10):
    """Identify, for each event, the effect that changed at it (in place).

    Parameters
    ----------
    robot : Robot
        The model before the events (with its effects).
    log : RobotLog or object with ``t, q, dq, tau``
        The log the events were detected on, in the robot's joint order.
    events : list of Event
        Its events (:meth:`FaultDetector.detect`); each gets ``persistence``
        (``"transient"``, ``"persistent"`` or ``"continues"``), and a persistent one
        ``identified``, ``identifiable``, ``identifiable_reason``, ``window``,
        ``needed_window`` and ``hypotheses_identified`` (see :class:`Event`).
    thresholds : Thresholds
        The detection's (constant levels used).
    gain : float or (nv,) array, 1/s
        The momentum observer's gain ``K``.
    method : {"trapezoid", "euler"}
    nominal_ms : (nv,) array, N m², optional
        Mean square of the low-passed nominal residual per joint: the level the change's
        share is measured above (default 0).
    quiet : float, s
        How long the residual must stay nominal after an event for it to be transient.
    folds : int
        Blocks of the window's held-out scores.

    Returns
    -------
    r_identified : (n, nv) array, N m
        The momentum residual of ``robot`` on the log, and in the window of each persistent
        event with an identified effect, the residual restarted at the event's start with
        that effect on (the error the identified model leaves); ``events`` are annotated in
        place.
    """
    from fditk.io import RobotLog
    from fditk.residuals.momentum import MomentumResidual

    t = np.asarray(log.t, float)
    n = t.size
    joints = robot.joint_names
    if not isinstance(log, RobotLog):
        log = RobotLog(t, np.asarray(log.q, float), np.asarray(log.dq, float),
                       np.asarray(log.tau, float), list(joints))
    gen = MomentumResidual(robot, gain, method=method)
    K = gen.K
    r_full = gen.run(log.t, log.q, log.dq, log.tau)
    r_id = r_full.copy()
    from fditk.diagnosis.signals import zero_phase_lowpass

    # judged at the observer's bandwidth (the thresholds may be of a filtered residual)
    r_lp = zero_phase_lowpass(t, r_full, K)
    thr = thresholds.array(joints)
    noise = np.array([(thresholds.noise or {}).get(j, np.nan) for j in joints], float)
    noise = np.where(np.isfinite(noise) & (noise > 0), noise, thr / 3.0)
    nominal_ms = np.zeros(robot.nv) if nominal_ms is None else np.asarray(nominal_ms, float)
    evs = sorted(events, key=lambda e: e.start)
    transient = set()
    for a, ev in enumerate(evs):
        nxt = evs[a + 1].start if a + 1 < len(evs) else None
        own = [joints.index(j) for j in ev.joints]
        if _transient(ev, t, r_lp[:, own], thr[own], noise[own], nxt, quiet,
                      SETTLE / float(np.min(K))):
            transient.add(id(ev))
    dyn = None
    for a, ev in enumerate(evs):
        if ev.persistence is not None:
            continue
        k0 = int(np.searchsorted(t, ev.start - 1e-12))
        if id(ev) in transient:
            ev.persistence = "transient"
            ev.identifiable = False
            ev.identifiable_reason = ("transient: the residual returned to its nominal level "
                                      f"at {ev.end:.3f} s and stayed there (a contact that "
                                      "came and went, not a model change)")
            continue
        ev.persistence = "persistent"
        if dyn is None:
            from fditk.model.dynamics import SymbolicDynamics

            dyn = SymbolicDynamics(robot)
        # a later event the change explains is part of it; one it does not explain that
        # is transient (a contact during the change) is left out of the fit; any other ends
        # the window, which is fitted again
        later = list(evs[a + 1:])
        tau = 1.0 / float(np.min(K))
        left_out = []
        base = _base(t, evs[:a], ev, K, thresholds.startup, n_min=max(100, 10 * folds))
        k1 = n
        for _ in range(2 * len(later) + 1):
            skip = [(e.start - max(0.1, 5.0 * tau), e.end + SETTLE * tau) for e in left_out]
            fit = _fit_window(robot, dyn, log, k0, k1, ev, K, method, nominal_ms, folds,
                              base, skip)
            bad = None
            for e in later:
                if e.start >= t[k1 - 1] or any(e is x for x in left_out) or \
                        _explains(fit, e, t, thr, joints, K):
                    continue
                bad = e
                break
            if bad is None:
                break
            if id(bad) in transient:
                left_out.append(bad)
            else:
                k1 = int(np.searchsorted(t, bad.start - 1e-12))
        for e in later:
            if e.start < t[k1 - 1] and e.persistence is None and \
                    not any(e is x for x in left_out):
                e.persistence = "continues"
                e.continues = ev.start
        _annotate(ev, fit, t, k0, k1)
        best = _best(fit)
        if best is not None and ev.identified:
            r_id[k0:k1] = fit["corrected"] if "corrected" in fit else _corrected(fit, best)
    return r_id


def _base(t, before, ev, K, startup, n_min):
    """``(b0, b1)``: the stretch of the log before ``ev`` the change is measured from (from
    the observer's start-up or :data:`SETTLE` time constants after the previous event, to
    ``max(0.1 s, 5/K)`` before ``ev``'s start, where the change may already have begun; at
    most :data:`BASE_SECONDS`), or None when it is shorter than the shortest window."""
    tau = 1.0 / float(np.min(K))
    lo = t[0] + (startup if startup is not None else 5.0 * tau)
    for e in before:
        lo = max(lo, e.end + SETTLE * tau)
    hi = ev.start - max(0.1, 5.0 * tau)
    lo = max(lo, hi - BASE_SECONDS)
    b0, b1 = int(np.searchsorted(t, lo)), int(np.searchsorted(t, hi))
    if b1 - b0 < n_min or hi - lo < MIN_WINDOW_TIME_CONSTANTS * tau:
        return None
    return b0, b1


def _transient(ev, t, r, thr, noise, nxt, quiet, settle=0.0) -> bool:
    """The event ended and the residual of its joints (``r`` with their thresholds and
    nominal spreads; another joint may still carry an earlier change) stayed at its nominal
    level after it (below threshold, RMS within :data:`NOMINAL_RMS_FACTOR` of the nominal
    spread) for ``quiet`` s, with no event and no end of the log in between (too soon to
    tell: persistent)."""
    if ev.end >= t[-1] - 1e-9:
        return False
    stop = t[-1] if nxt is None else nxt
    if stop - ev.end < quiet:              # the next event or the log's end too soon to tell
        return False
    # from ``settle`` s after the end: the residual's decay and the low-pass's spread of
    # the edge
    m = (t > ev.end + settle) & (t <= min(stop, ev.end + max(quiet, settle)))
    if not m.any():
        return True
    seg = r[m]
    below = bool(np.all(np.abs(seg) <= thr))
    rms = np.sqrt(np.mean(seg ** 2, axis=0))
    return below and bool(np.all(rms <= NOMINAL_RMS_FACTOR * noise))


def _candidate_names(robot, ev):
    """``[(effect name, joint or None)]`` the event's hypotheses allow."""
    from fditk.model.contact import body_frame_of_joint

    joints = robot.joint_names
    acts, links = [], []
    for h in ev.hypotheses or []:
        if h["kind"] == "actuator" and h.get("explains", True):
            acts.append(h["joint"])
        elif h["kind"] == "collision" and h.get("explains", True):
            links.append(h["link"])
    if not acts and ev.kind in ("actuator", "unknown"):
        acts = [ev.joint] if ev.joint else list(ev.joints)
    if ev.link:
        links.append(ev.link)
    out = [(nm, j) for j in joints if j in acts for nm in JOINT_EFFECTS]
    frames = {body_frame_of_joint(robot, j): j for j in joints}
    out += [("link_inertia", frames[L]) for L in dict.fromkeys(links) if L in frames
            and frames[L] != joints[-1]]
    out.append(("payload", None))
    return out


def _problem(robot, dyn, lg, cands, K, method, folds, skip=()):
    """The diagnosis' fit data of ``cands`` on the log ``lg`` (residual and responses
    started at its first sample): ``(FitProblem, r, unfiltered responses, weights)``.
    The samples inside the spans ``skip`` ``[(t0, t1)]`` (transient events) are left out
    of the fit (their low-passed residual and responses set to zero)."""
    from fditk.diagnosis.estimation import FitProblem
    from fditk.diagnosis.regressors import responses
    from fditk.diagnosis.signals import zero_phase_lowpass
    from fditk.residuals.momentum import MomentumResidual

    r = MomentumResidual(robot, K, method=method).run(lg.t, lg.q, lg.dq, lg.tau)
    parts = responses(dyn, cands, lg, K, method)
    raw = [(ids, R.copy()) for ids, R in parts]
    per_joint = [(ids, zero_phase_lowpass(lg.t, R, K)) for ids, R in parts]
    rf = zero_phase_lowpass(lg.t, r, K)
    out = np.zeros(lg.t.shape, bool)
    for a, b in skip:
        out |= (lg.t >= a) & (lg.t <= b)
    if out.any():
        rf[out] = 0.0
        for _, R in per_joint:
            R[out] = 0.0
    rms = np.sqrt(np.mean(r[~out] ** 2, axis=0))
    w = 1.0 / np.maximum(rms, 1e-6 * max(rms.max(), 1e-12))
    bodies = []
    for c in cands:
        body = c.cls.inertial_body(robot, c.joint)
        if body is not None:
            bodies.append(([c.cols[i] for i in body[0]], np.asarray(body[1], float)))
    return FitProblem(cands, per_joint, rf, w, folds, bodies), r, raw, w


def _change(c, th, th_b):
    """Linear coordinates of the change from ``th_b`` (before) to ``th`` (after): the
    difference, for a gain the ratio of the gains (``gain_after / gain_before - 1``)."""
    th, th_b = np.asarray(th, float), np.asarray(th_b, float)
    if c.name == "actuator_gain":
        return (1.0 + th) / (1.0 + th_b) - 1.0
    return th - th_b


def _quad(a, b):
    """``sqrt(a^2 + b^2)``, elementwise for lists."""
    if b is None:
        return a
    if isinstance(a, (list, tuple)):
        return [float(np.hypot(x, y)) for x, y in zip(a, b)]
    return float(np.hypot(a, b))


def _fit_window(robot, dyn, log, k0, k1, ev, K, method, nominal_ms, folds, base=None,
                skip=()):
    """Every candidate of ``ev`` fitted alone on the window ``[k0, k1)``, residual and
    responses restarted at ``k0``; with ``base`` ``(b0, b1)``, the same candidates fitted
    on that stretch before the event too, and the change reported."""
    from fditk.diagnosis.excitation import joint_excitation, unexcited_reason
    from fditk.diagnosis.regressors import build_candidates
    from fditk.diagnosis.selection import on_bound
    from fditk.diagnosis.statistics import parameter_std
    from fditk.io import RobotLog
    from fditk.model.contact import body_frame_of_joint

    sl = slice(k0, k1)
    w_log = RobotLog(log.t[sl], log.q[sl], log.dq[sl], log.tau[sl], list(robot.joint_names))
    n = w_log.n_samples
    T = float(w_log.t[-1] - w_log.t[0]) if n > 1 else 0.0
    out = {"k0": k0, "k1": k1, "duration": T, "fits": [], "short": None, "raw": None,
           "last_link": body_frame_of_joint(robot, robot.joint_names[-1])}
    t_min = MIN_WINDOW_TIME_CONSTANTS / float(np.min(K))
    if n < max(100, 10 * folds) or T < t_min:
        dt = float(np.median(np.diff(log.t))) if log.t.size > 1 else 1e-3
        out["short"] = max(t_min, 100 * dt)
        return out
    wanted = _candidate_names(robot, ev)
    names = list(dict.fromkeys(nm for nm, _ in wanted))
    cands = [c for c in build_candidates(robot, names) if (c.name, c.joint) in set(wanted)]
    exc = joint_excitation([w_log], robot.joint_names)
    for c in cands:
        c.unexcited = unexcited_reason(c, exc)
        c.band = c.cls.data_band(robot, c.joint, w_log.q)
    problem, r, raw, w = _problem(robot, dyn, w_log, cands, K, method, folds, skip)
    n -= int(sum(np.sum((w_log.t >= a) & (w_log.t <= b)) for a, b in skip))
    pb = None
    if base is not None:
        b_log = RobotLog(log.t[base[0]:base[1]], log.q[base[0]:base[1]],
                         log.dq[base[0]:base[1]], log.tau[base[0]:base[1]],
                         list(robot.joint_names))
        pb = _problem(robot, dyn, b_log, cands, K, method, folds)[0]
        out["base"] = [float(b_log.t[0]), float(b_log.t[-1])]
    u = 1.0 / w ** 2                                   # weighted SSE -> N m^2
    e0 = problem.c.sum(axis=0) * u                     # per joint, N m^2
    added = np.maximum(e0 - n * nominal_ms, 0.0)
    total = max(float(added.sum()), 1e-300)
    out.update(raw=raw, r=r, problem=problem, added=added, total=total)
    for k, c in enumerate(cands):
        if c.unexcited:
            out["fits"].append({"k": k, "cand": c, "unexcited": c.unexcited})
            continue
        cvf, tr, th = problem.scores_folds([k])
        drop = float(((problem.c.sum(axis=0) - tr) * u).sum())
        share = float(np.clip(drop / total, 0.0, 1.0))
        try:
            eff = c.cls.from_linear(c.joint, th, **c.fixed)
        except EffectError as exc:             # e.g. a payload's com off the link
            out["fits"].append({"k": k, "cand": c, "outside": str(exc)})
            continue
        sd = parameter_std(problem, k, [k], problem.current_residual([k]))
        if pb is not None:
            # the change: the estimate after the event less the same effect's estimate on
            # the stretch before it (what the model already lacked there)
            th_b = pb.fit(pb.cols([k]))
            try:
                eff = c.cls.from_linear(c.joint, _change(c, th, th_b), **c.fixed)
                sd_b = parameter_std(pb, k, [k], pb.current_residual([k]))
                sd = {p: _quad(v, sd_b.get(p)) for p, v in sd.items()}
            except EffectError:                # a change outside the absolute domain
                pass
        out["fits"].append({"k": k, "cand": c, "theta": th, "effect": eff, "sd": sd,
                            "share": share, "cv": (cvf * u).sum(axis=1),
                            "on_bound": on_bound(problem, [k], th, k),
                            "problems": eff.problems(),
                            "frame": (body_frame_of_joint(robot, c.joint)
                                      if c.name == "link_inertia" else None)})
    out["fits"].sort(key=lambda f: -f.get("share", -1.0))
    return out


def _corrected(fit, f):
    """The restarted residual with the fit ``f`` on, unfiltered ``(n, nv)``."""
    r = fit["r"].copy()
    cols = list(f["cand"].cols)
    for i, (ids, R) in enumerate(fit["raw"]):
        loc = [m for m, g in enumerate(ids) if g in cols]
        if loc:
            r[:, i] += R[:, loc] @ f["theta"][[cols.index(ids[m]) for m in loc]]
    return r


def _best(fit):
    ok = [f for f in fit["fits"] if "share" in f and not f["on_bound"] and not f["problems"]]
    return ok[0] if ok else None


def _explains(fit, e, t, thr, joints, K) -> bool:
    """Whether the best effect of ``fit`` explains the later event ``e``: on its joints it
    removes at least half of the peak of the residual or brings it below threshold (both
    low-passed at the observer's bandwidth, as the fit sees them: the thresholds may be of a
    filtered residual)."""
    from fditk.diagnosis.signals import zero_phase_lowpass

    f = _best(fit)
    if f is None or fit["raw"] is None:
        return False
    if "corrected" not in fit:
        fit["corrected"] = _corrected(fit, f)
    tw = t[fit["k0"]:fit["k1"]]
    if "lp" not in fit:
        fit["lp"] = (fit["problem"].rf, zero_phase_lowpass(tw, fit["corrected"], K))
    m = (tw >= e.start) & (tw <= e.end)
    if not m.any():
        return True
    idx = [joints.index(j) for j in e.joints]
    before = np.abs(fit["lp"][0][m][:, idx]).max(axis=0)
    after = np.abs(fit["lp"][1][m][:, idx]).max(axis=0)
    return bool(np.all((after <= 0.5 * before) | (after <= thr[idx])))


def _relative_sd(eff, sd) -> float:
    """One standard deviation of the main parameter relative to its size (a gain's
    relative to ``|gain - 1|``, the change)."""
    p = eff.main_parameter
    v = eff.values[p]
    s = sd.get(p, np.inf)
    if eff.name == "actuator_gain":
        v = v - 1.0
    return float(abs(s) / max(abs(v), 1e-300))


def _finite(x):
    """``x`` with every non-finite number as None (strict JSON)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    return x


def _entry(f) -> dict:
    eff, c = f["effect"], f["cand"]
    return _finite({"effect": eff.name, "joints": [c.joint] if c.joint else [],
                    "parameters": eff.reported_parameters(), "sd": dict(f["sd"]),
                    "share": f["share"]})


def _annotate(ev, fit, t, k0, k1):
    """Write the fit's outcome into the event."""
    T = fit["duration"]
    ev.window = [float(t[k0]), float(t[k1 - 1])]
    ev.identified = []
    ev.hypotheses_identified = None
    if fit["short"] is not None:
        ev.identifiable = False
        ev.needed_window = float(fit["short"])
        ev.identifiable_reason = (f"window too short: {T:.3g} s from the event to "
                                  f"{'the next event' if k1 < t.size else 'the log end'}; "
                                  f"identification needs at least {fit['short']:.3g} s")
        return
    listed = [f for f in fit["fits"] if "share" in f and not f["on_bound"]
              and not f["problems"] and f["share"] >= LIST_SHARE]
    ev.identified = [_entry(f) for f in listed]
    unexcited = [f for f in fit["fits"] if "unexcited" in f]
    best = listed[0] if listed else None
    reason, need = None, None
    if best is None:
        why = "; ".join(f"{f['cand'].label}: {f['unexcited']}" for f in unexcited)
        reason = ("no candidate effect explains the change inside its domain"
                  + (f" (not excited: {why})" if why else ""))
    else:
        rel = _relative_sd(best["effect"], best["sd"])
        other = next((f for f in listed[1:] if f["effect"].name != best["effect"].name
                      or f["cand"].joint != best["cand"].joint), None)
        if best["share"] < MIN_SHARE:
            reason = (f"the best effect, {best['cand'].label}, explains only "
                      f"{100 * best['share']:.0f} % of the change (at least "
                      f"{100 * MIN_SHARE:.0f} % needed): the change is none of the candidates "
                      "alone")
        elif other is not None and heldout_test(other["cv"] - best["cv"]) >= CONFUSED_LEVEL:
            reason = (f"{best['cand'].label} and {other['cand'].label} explain the window "
                      f"alike ({100 * best['share']:.0f} % vs {100 * other['share']:.0f} %; "
                      "held out, neither predicts the window's blocks consistently better): "
                      "the motion after the event does not tell them apart")
        elif not rel <= RELATIVE_SD:
            need = T * (rel / RELATIVE_SD) ** 2 if np.isfinite(rel) else None
            reason = (f"not excited enough: {best['cand'].label}'s "
                      f"{best['effect'].main_parameter} is known to {100 * rel:.0f} % (one "
                      f"standard deviation; at most {100 * RELATIVE_SD:.0f} % needed)"
                      + (f"; a window of about {need:.3g} s would be needed" if need else ""))
    ev.identifiable = reason is None
    ev.identifiable_reason = reason
    ev.needed_window = None if need is None or not np.isfinite(need) else float(need)
    _rerank(ev, listed, fit.get("last_link"))


def _rerank(ev, listed, last):
    """Each of the event's hypotheses with the share of the change its effects explain,
    best first (``Event.hypotheses_identified``); ``explained_share`` added to each of
    ``Event.hypotheses``."""
    if not ev.hypotheses:
        return
    rows = []
    for h in ev.hypotheses:
        if h["kind"] == "actuator":
            mine = [f for f in listed if f["cand"].joint == h["joint"]
                    and f["cand"].name != "link_inertia"]
        else:
            # a payload is a lasting load on the last link
            mine = [f for f in listed if (f["cand"].name == "payload" and h["link"] == last)
                    or (f["cand"].name == "link_inertia" and h["link"] == f["frame"])]
        share = max((f["share"] for f in mine), default=0.0)
        h["explained_share"] = share
        row = {"kind": h["kind"], "share": share,
               "effect": mine[0]["effect"].name if mine else None}
        row["joint" if h["kind"] == "actuator" else "link"] = h.get("joint") or h.get("link")
        rows.append(row)
    ev.hypotheses_identified = sorted(rows, key=lambda x: -x["share"])


def _pm(v, s, unit="", sign=False) -> str:
    """``v ± s unit`` with as many decimals as the standard deviation holds (2 to 4)."""
    if s is None or not np.isfinite(s) or s <= 0:
        d = 3
    else:
        d = int(np.clip(1 - np.floor(np.log10(s)), 2, 4))
    sd = ("?" if s is None or not np.isfinite(s) else
          f"{s:.{d}f}" if s >= 10.0 ** -d else f"{s:.1g}")
    return f"{v:{'+' if sign else ''}.{d}f} ± {sd}" + (f" {unit}" if unit else "")


def change_text(ev) -> str | None:
    """One line for an identified event: ``12.004 s  payload picked up: 3.02 ± 0.04 kg at
    [0.00, 0.00, 0.05] m`` (None when identification did not run on it)."""
    p = getattr(ev, "persistence", None)
    if p is None or p == "continues":
        return None
    head = f"{ev.start:9.3f} s  "
    if p == "transient":
        return head + f"transient ({ev.end - ev.start:.3g} s, came and went): not a model change"
    if not ev.identified:
        return head + f"not identified: {ev.identifiable_reason}"
    e = ev.identified[0]
    par, sd = e["parameters"], e["sd"]
    j = e["joints"][0] if e["joints"] else None
    name = e["effect"]
    if name == "payload":
        c = ", ".join(f"{x:.2f}" for x in par["com"])
        text = f"payload picked up: {_pm(par['mass'], sd['mass'], 'kg')} at [{c}] m"
    elif name == "actuator_gain":
        text = (f"actuator on {j} delivers {_pm(par['gain'], sd['gain'])} of its commanded "
                "torque (gain)")
    elif name == "torque_bias":
        text = f"torque offset on {j}: {_pm(par['bias'], sd['bias'], 'N m', True)}"
    elif name == "viscous_friction":
        text = f"viscous friction on {j} rose: fv {_pm(par['fv'], sd['fv'], 'N m s/rad', True)}"
    elif name == "coulomb_friction":
        text = f"Coulomb friction on {j} rose: fc {_pm(par['fc'], sd['fc'], 'N m', True)}"
    elif name == "armature":
        text = f"inertia at {j} rose: {_pm(par['inertia'], sd['inertia'], 'kg m^2', True)}"
    elif name == "link_inertia":
        text = f"inertia of the body moved by {j} changed: mass {par['mass']:+.3g} kg"
    else:
        text = f"{name} on {j}: {par}"
    text += f" ({100 * e['share']:.0f} % of the change)"
    if not ev.identifiable:
        text += f"; not identifiable: {ev.identifiable_reason}"
    return head + text


class ChangeTracker:
    """The change at an event, estimated online as samples arrive (recursive least squares
    on the diagnosis' regressors, within the effects' domains).

    For a controller that wants the identified model while it runs: from ``t_event`` on,
    each stretch of samples fed (:meth:`update`) advances the momentum residual and the
    candidates' responses, both started at ``t_event`` (:class:`~fditk.residuals.recursion.
    ColumnScan`, the recursion the batch uses), and adds them to the Gram sums
    ``A = sum G^T W G``, ``b = sum G^T W r`` (exactly the recursive least squares of the
    samples so far); :meth:`estimates` solves each candidate alone inside its domain
    (:func:`~fditk.diagnosis.estimation.solve_constrained`).  Causal, so unfiltered (the
    batch identification low-passes zero-phase): leave ``armature`` out on noisy
    velocities.  The change is against the model as it is (no stretch before the event is
    subtracted).

    Parameters
    ----------
    robot : Robot
        The model before the event.
    t_event : float, s
        The event's start (samples before it are ignored).
    effects : sequence of (name, joint or None)
        Candidates, e.g. ``[("torque_bias", "wrist_1_joint"), ("payload", None)]``.
    gain : float or (nv,) array, 1/s
    method : {"trapezoid", "euler"}
    weights : (nv,) array, optional
        Per joint weights (default ``1 / threshold`` is a good choice; ones).

    Examples
    --------
    >>> tr = ChangeTracker(robot, ev.start, [("actuator_gain", "joint2")])
    >>> for stretch in stream:                        # (t, q, dq, tau) stretches
    ...     tr.update(*stretch)
    >>> tr.estimates()[0]["parameters"]
    """

    def __init__(self, robot, t_event, effects, *, gain=50.0, method="trapezoid",
                 weights=None):
        from fditk.diagnosis.regressors import build_candidates, response_function
        from fditk.model.dynamics import SymbolicDynamics
        from fditk.residuals.momentum import MomentumResidual

        self.robot = robot
        self.t_event = float(t_event)
        wanted = [(str(n), j) for n, j in effects]
        names = list(dict.fromkeys(n for n, _ in wanted))
        self.cands = [c for c in build_candidates(robot, names) if (c.name, c.joint) in wanted]
        if not self.cands:
            raise EffectError(f"effects={list(effects)}: none is a candidate of {robot.name} "
                              "(give (name, joint) pairs of fditk.model.effects, e.g. "
                              "('torque_bias', 'joint1'), or ('payload', None))",
                              parameter="effects")
        k = 0
        for c in self.cands:
            c.cols = list(range(k, k + c.ncols))
            k += c.ncols
        self.P = k
        nv = robot.nv
        self.ids = [np.array([g for c in self.cands if i in c.joints_idx for g in c.cols],
                             dtype=int) for i in range(nv)]
        self.gen = MomentumResidual(robot, gain, method=method)
        self.K = self.gen.K
        self.method = method
        self._f = response_function(SymbolicDynamics(robot), self.cands, self.ids)
        self.w = np.ones(nv) if weights is None else np.asarray(weights, float)
        self.A = np.zeros((self.P, self.P))
        self.b = np.zeros(self.P)
        self.c = 0.0
        self.n = 0
        self.t_last = None
        self._scan_r = self._scan_g = None

    def update(self, t, q, dq, tau) -> ChangeTracker:
        """Feed a stretch of samples ``t (m,)``, ``q, dq, tau (m, nv)``; returns self."""
        from fditk.diagnosis.regressors import eval_batch
        from fditk.residuals.recursion import ColumnScan

        t = np.asarray(t, float)
        keep = t >= self.t_event - 1e-12
        if self.t_last is not None:
            keep &= t > self.t_last
        if not keep.any():
            return self
        t = t[keep]
        q, dq, tau = (np.asarray(x, float)[keep] for x in (q, dq, tau))
        p, a, h = self.gen.ingredients_batch(q, dq, tau)
        L = sum(len(x) for x in self.ids)
        outs = eval_batch(self._f, [q, dq, tau], [(L, 1)] * 3)
        Pg, Ag, Hg = (o[:, :, 0] for o in outs)
        if self._scan_r is None:
            Kc = np.concatenate([np.full(len(x), self.K[i]) for i, x in enumerate(self.ids)])
            self._scan_r = ColumnScan(t, self.K, self.method)
            self._scan_g = ColumnScan(t, Kc, self.method)
        r = self._scan_r.feed(t, p, a, h)
        G = self._scan_g.feed(t, Pg, Ag, Hg)
        off = 0
        for i, ids in enumerate(self.ids):
            Gi = G[:, off:off + len(ids)] * self.w[i]
            ri = r[:, i] * self.w[i]
            off += len(ids)
            self.A[np.ix_(ids, ids)] += Gi.T @ Gi
            self.b[ids] += Gi.T @ ri
            self.c += float(ri @ ri)
        self.n += t.size
        self.t_last = float(t[-1])
        return self

    def estimates(self) -> list:
        """Each candidate alone at the samples so far, best first: ``{"effect", "joints",
        "parameters", "share"}`` (``share``: of the weighted residual energy since the
        event); candidates whose estimate leaves their domain are left out."""
        from fditk.diagnosis.estimation import solve_constrained

        out = []
        for c in self.cands:
            cols = np.array(c.cols)
            A, b = self.A[np.ix_(cols, cols)], self.b[cols]
            if not np.any(np.diag(A) > 0):
                continue
            lo, hi = c.cls.linear_bounds(**c.fixed)
            body = c.cls.inertial_body(self.robot, c.joint)
            bodies = [] if body is None else [(np.asarray(body[0]), np.asarray(body[1], float))]
            th = solve_constrained(A, b, lo, hi, bodies)
            sse = self.c + 2 * b @ th + th @ A @ th
            try:
                eff = c.cls.from_linear(c.joint, th, **c.fixed)
            except EffectError:
                continue
            out.append(_finite({"effect": c.name, "joints": [c.joint] if c.joint else [],
                                "parameters": eff.reported_parameters(),
                                "share": float(np.clip(1 - sse / max(self.c, 1e-300), 0, 1))}))
        return sorted(out, key=lambda x: -x["share"])
