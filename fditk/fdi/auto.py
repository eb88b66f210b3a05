"""The detector designed from the nominal logs: leave-one-log-out over the existing designs.

Given fault-free logs, :func:`design_detector` chooses the observer (``K``, ``K2``), the
compensation of the model's error (none, linear, regressor), the threshold form (constant
or adaptive), the sequential test (CUSUM or not) and the margin, by **leave-one-log-out**:
each nominal log in turn is monitored with thresholds set on the others, and each design is
judged on the held-out logs by

* its **false-alarm rate** there, at most ``false_alarms_per_minute``: the smallest margin
  of :data:`MARGINS` whose rate, **extrapolated from the tail** of the held-out detection
  statistic, is allowed at :data:`CONFIDENCE` (and whose counted held-out false alarms are
  too).  The held-out time is seconds to a minute: no alarm in it says little about one
  per minute (the peak of a noise grows with the time watched), so the maxima of the
  statistic over short blocks (:func:`_block_maxima`: the residual over its threshold, the
  CUSUM over its alarm level, sustained for ``T_set``) are fitted by an exponential tail
  and the rate of maxima above the alarm level is read off it, with the uncertainty of
  the tail's scale (:func:`_tail_rate`).  Too few blocks to fit a tail: the design is
  not offered;
* its **minimum detectable pulse** there: a sin^2 torque pulse of ``duration`` s on one
  joint leaves ``A s(t)`` on the residual (``s`` the pulse through the observer), added to
  the held-out residual at onsets every :data:`ONSET_STEP` s; per onset and sign the
  smallest ``A`` whose residual stays above the threshold for ``T_set`` (or whose CUSUM
  reaches its alarm level ``T_set`` before the end), declared **by the pulse's end**;
  ``A50`` per joint is the median over the onsets (half of such pulses caught), ``A90``
  nine in ten.

The score is the :data:`CRITERION_QUANTILE` quantile of those amplitudes (a model's error
comes in bursts: what a detector catches of small faults is what it catches in the quiet
phases), geometric mean over the joints; the simplest design within :data:`SIMPLER_WITHIN`
of the best score wins (with a few held-out logs a design that learns more must be clearly
better).  With one log (or ``nominal_until``) its blocks are the held-out units.  The
search is staged to stay cheap: every observer x compensation with adaptive thresholds and
CUSUM, then the best of them with each threshold form and the CUSUM off.  Options the user
fixed (``fixed``) are not searched.

The result also says whether the thresholds are set by the **model's error** or by the
sensors: the residual that the estimated velocity and torque noise alone would leave
(:func:`~fditk.fdi.observer_design.estimate_noise`, white noise through the observer's
``K s/(s+K)`` times the joint's inertia) against the thresholds chosen; when the model's
error dominates, identifying it (``fditk diagnose NOMINAL --save-model M``, then
``--model M``) is what lowers them, not tuning.

With a compensation, everything about a held-out log is learned without it: its
residual's compensation on the other logs, and its thresholds on the other logs' residuals
compensated without it (each of them by the remaining ones,
:func:`~fditk.fdi.compensation.cross_fitted`).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from fditk.fdi.observer_design import check_pulse
from fditk.fdi.thresholds import (
    STARTUP_TIME_CONSTANTS,
    TORQUE_RESOLUTION,
    DetectionError,
    calibrate_thresholds,
    check_number,
    hysteresis,
)

__all__ = ["design_detector", "AutoDesign", "OBSERVERS", "MARGINS"]

log = logging.getLogger("fditk")

#: Observer candidates ``(K, K2)`` [1/s] (``K2`` None: first order).
OBSERVERS = ((5.0, 10.0), (10.0, 20.0), (20.0, 40.0), (50.0, None))
#: Compensations of the model's error tried (``detect_log(compensate=...)``).
COMPENSATIONS = (False, True, "regressor")
#: Margins tried, smallest first (5 % apart): the first whose false-alarm rate, extrapolated
#: from the tail of the held-out detection statistic, is allowed at :data:`CONFIDENCE`.
MARGINS = tuple(round(1.05 ** k, 4) for k in range(34))
#: The held-out statistic's maxima are taken over blocks of this many time constants of the
#: observer's slower pole (``1/min(K, K2)``), at least :data:`MIN_BLOCK` s: longer than the
#: residual's memory, so that the blocks' maxima are about independent.
BLOCK_TIME_CONSTANTS = 2.0
MIN_BLOCK = 0.2
#: The tail is fitted to the blocks' maxima above this quantile of them.
TAIL_QUANTILE = 0.5
#: The false-alarm rate a margin is judged by: its upper confidence bound at this level
#: (the tail's scale at its chi-square bound).
CONFIDENCE = 0.9
#: Fewer held-out blocks than this: no tail can be fitted (the rate is unknown).
MIN_BLOCKS = 10
#: Pulse onsets on each held-out log every this many seconds.
ONSET_STEP = 0.05
#: Fixed choices of the automatic design (the lecture's T_set/T_reset stay the user's).
SPIKE_WINDOW = 5
RESET_RATIO = 0.5
#: The thresholds are "set by the model's error" when they exceed what the sensors' noise
#: alone would need by this factor.
MODEL_ERROR_FACTOR = 3.0
#: The design's score is this quantile of the held-out pulse amplitudes caught by the end
#: (0.5: A50), geometric mean over the joints.
CRITERION_QUANTILE = 0.1
#: A simpler design within this factor of the best score is preferred.
SIMPLER_WITHIN = 1.15
#: Blocks a single nominal log is cut into for the leave-one-out.
BLOCKS = 3


@dataclass
class AutoDesign:
    """The design chosen on the nominal logs and what it reaches there, held out.

    Attributes
    ----------
    joints : list of str
    options : dict
        The :func:`~fditk.fdi.detect_log` keyword arguments chosen (``gain``,
        ``filter_gain``, ``compensate``, ``adaptive``, ``cusum``, ``spike_window``,
        ``reset_ratio``, ``margin``).
    min_detectable : dict joint -> float, N m
        ``A50`` of a ``duration`` s pulse caught by its end, on the held-out logs.
    min_detectable_90 : dict joint -> float, N m
        The same, caught nine times in ten.
    false_alarms : int
        On the held-out logs, at the chosen design.
    held_out_minutes : float
    thresholds : dict joint -> float, N m
        The constant part of the thresholds on the held-out logs (median over the folds).
    noise_threshold : dict joint -> float, N m
        What the estimated sensor noise alone would set the thresholds to.
    model_error_dominates : dict joint -> bool
    why : str
        One line: what won and by how much.
    candidates : list of dict
        Every design tried: its options, ``A50`` per joint, false alarms, the score.
    duration, t_set, false_alarms_per_minute : float
    held_out : str
        ``"logs"`` or ``"blocks"`` (of one log).
    """

    joints: list
    options: dict
    min_detectable: dict
    min_detectable_90: dict
    false_alarms: int
    held_out_minutes: float
    thresholds: dict
    noise_threshold: dict
    model_error_dominates: dict
    why: str
    duration: float
    t_set: float
    false_alarms_per_minute: float
    held_out: str = "logs"
    candidates: list = field(default_factory=list, repr=False)
    #: The chosen margin's false-alarm rate extrapolated from the held-out tail: ``rate``
    #: and ``upper`` (at :data:`CONFIDENCE`) per minute, ``blocks``, ``block_s``, the
    #: tail's ``tail_level`` and ``tail_scale`` (threshold units), ``counted_blocks``.
    false_alarm_rate: dict | None = None

    def label(self) -> str:
        """The design in words: ``K 5, K2 10, regressor compensation, adaptive, CUSUM``."""
        return describe(self.options)

    def to_dict(self) -> dict:
        from fditk.io.files import jsonable

        return jsonable({
            "chosen": self.label(), "options": dict(self.options),
            "criterion": (f"the simplest design within {SIMPLER_WITHIN:g} x the smallest "
                          f"{100 * CRITERION_QUANTILE:g} % quantile (geometric mean over the "
                          f"joints) of a {self.duration:g} s sin^2 pulse caught by its end, "
                          f"at <= {self.false_alarms_per_minute:g} false alarm/min, "
                          f"leave-one-{'log' if self.held_out == 'logs' else 'block'}-out"),
            "why": self.why, "min_detectable_fault": dict(self.min_detectable),
            "min_detectable_fault_90": dict(self.min_detectable_90),
            "held_out_false_alarms": self.false_alarms,
            "held_out_minutes": self.held_out_minutes,
            "thresholds_held_out": dict(self.thresholds),
            "noise_only_thresholds": dict(self.noise_threshold),
            "model_error_dominates": dict(self.model_error_dominates),
            "pulse_duration": self.duration, "t_set": self.t_set, "held_out": self.held_out,
            "candidates": self.candidates,
            # added: the margin's rate extrapolated from the held-out tail
            "false_alarm_rate": self.false_alarm_rate,
            "margin_rule": (f"the smallest margin whose false-alarm rate, extrapolated from "
                            f"an exponential tail of the held-out maxima of the detection "
                            f"statistic, is <= {self.false_alarms_per_minute:g}/min at "
                            f"{100 * CONFIDENCE:g} % confidence")})

    def summary(self) -> str:
        unit = "log" if self.held_out == "logs" else "block"
        lines = [f"detector designed on the nominal data (leave-one-{unit}-out, "
                 f"{self.held_out_minutes:.2f} min held out): {self.label()}",
                 f"  why: {self.why}"]
        fr = self.false_alarm_rate
        if fr and fr.get("upper") is not None:
            lines.append(f"  margin {self.options['margin']:.3g}: false alarms extrapolated "
                         f"from the held-out tail {fr['rate']:.2g}/min (<= {fr['upper']:.2g}"
                         f"/min at {100 * CONFIDENCE:g} % confidence; {fr['blocks']} blocks "
                         f"of {fr['block_s']:.2g} s), {self.false_alarms} counted in "
                         f"{self.held_out_minutes:.2f} min")
        for j in self.joints:
            lines.append(f"  {j:20s} minimum detectable {self.duration:g} s pulse (caught by "
                         f"its end) A50 {self.min_detectable[j]:.3g} N m, A90 "
                         f"{self.min_detectable_90[j]:.3g} N m; threshold "
                         f"{self.thresholds[j]:.3g} N m, sensors' noise alone "
                         f"{self.noise_threshold[j]:.3g} N m")
        return "\n".join(lines)


def describe(o: dict) -> str:
    """A design's options in words."""
    K, K2 = o.get("gain"), o.get("filter_gain")
    k = f"K {_num(K)}" + ("" if K2 is None else f", K2 {_num(K2)}")
    comp = {False: "no compensation", True: "linear compensation",
            "regressor": "regressor compensation", "table": "state-table compensation"}
    parts = [k, comp.get(o.get("compensate", False), str(o.get("compensate"))),
             "adaptive thresholds" if o.get("adaptive") else "constant thresholds"]
    if o.get("cusum"):
        parts.append("CUSUM")
    if o.get("spike_window", 1) > 1:
        parts.append(f"spike window {o['spike_window']}")
    if o.get("margin") is not None:
        parts.append(f"margin {o['margin']:g}")
    return ", ".join(parts)


def _num(x):
    a = np.atleast_1d(np.asarray(x, float))
    return f"{a[0]:g}" if np.all(a == a[0]) else "/".join(f"{v:g}" for v in a)


def design_detector(robot, logs, *, windows=None, duration: float = 0.3, t_set: float = 0.02,
                    t_reset: float = 0.03, false_alarms_per_minute: float = 1.0,
                    fixed: dict | None = None, observers=OBSERVERS,
                    compensations=COMPENSATIONS, margins=MARGINS,
                    resolution: float = TORQUE_RESOLUTION) -> AutoDesign:
    """Choose the detector on fault-free logs by leave-one-log-out (see the module).

    Parameters
    ----------
    robot : Robot
    logs : sequence of fault-free logs (``t, q, dq, tau`` in the robot's joint order)
        Two or more: each held out in turn; one: cut into :data:`BLOCKS` blocks.
    windows : list of list of (start, end), optional
        Per log, windows [s] holding known faults, left out.
    duration : float, s
        The pulse to catch (by its end).
    t_set, t_reset : float, s
    false_alarms_per_minute : float
        Allowed on the held-out logs.
    fixed : dict, optional
        ``detect_log`` options the user gave (``gain``, ``filter_gain``, ``compensate``,
        ``adaptive``, ``cusum``, ``spike_window``, ``reset_ratio``, ``margin``): kept, not
        searched.
    observers, compensations, margins : sequences
        The candidates.
    resolution : float

    Returns
    -------
    AutoDesign

    Raises
    ------
    DetectionError
        No log, a pulse not longer than ``t_set``, or logs too short for every observer.
    """
    duration = check_pulse("pulse", duration, t_set, "to be caught by its end", logs,
                           "design_detector")
    far = check_number("false_alarms_per_minute", false_alarms_per_minute, low=0.0,
                       example=1.0)
    fixed = dict(fixed or {})
    units, wins, how = _held_out_units(list(logs), windows)
    obs = _observer_candidates(fixed, observers, units)
    comps = ([fixed["compensate"]] if "compensate" in fixed else
             [c for c in compensations if c != "table" or len(units) >= 2])
    forms = ([fixed["adaptive"]] if "adaptive" in fixed else [True, False])
    cusums = ([fixed["cusum"]] if "cusum" in fixed else [True, False])
    margins = [fixed["margin"]] if fixed.get("margin") is not None else list(margins)
    base = {"spike_window": fixed.get("spike_window", SPIKE_WINDOW),
            "reset_ratio": fixed.get("reset_ratio", RESET_RATIO)}
    ctx = SimpleNamespace(robot=robot, units=units, wins=wins, duration=duration,
                          t_set=t_set, t_reset=t_reset, far=far, resolution=resolution,
                          margins=margins, cache={})
    cands = []
    # stage 1: every observer x compensation, with the first threshold form and CUSUM choice
    for K, K2 in obs:
        for comp in comps:
            cands.append(_evaluate(ctx, {**base, "gain": K, "filter_gain": K2,
                                         "compensate": comp, "adaptive": forms[0],
                                         "cusum": cusums[0]}))
    best = min(cands, key=_score)
    # stage 2: the best of them with the other threshold forms and sequential tests
    for a in forms:
        for c in cusums:
            o = {**best["options"], "adaptive": a, "cusum": c}
            if not any(x["options"] == {**o, "margin": x["options"]["margin"]}
                       for x in cands):
                cands.append(_evaluate(ctx, o))
    best = _simplest_near_best(cands)
    if not np.isfinite(_score(best)):
        raise DetectionError("no design keeps the held-out false alarms within "
                             f"{far:g}/min at any margin up to {max(margins):g}: the nominal "
                             "logs disagree too much (are they fault-free?) or are too short "
                             f"to extrapolate the rate from (at least {MIN_BLOCKS} blocks of "
                             "held-out time are needed): give longer fault-free logs")
    return _result(ctx, best, cands, how)


def _held_out_units(logs, windows):
    """The logs (or the blocks of a single log) held out in turn, their windows."""
    wins = list(windows) if windows else [[] for _ in logs]
    if len(logs) >= 2:
        return logs, wins, "logs"
    lg = logs[0]
    t = np.asarray(lg.t, float)
    edges = np.linspace(t[0], t[-1], BLOCKS + 1)
    units, uw = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (t >= a) & (t <= b)
        units.append(SimpleNamespace(t=t[m], q=np.asarray(lg.q)[m], dq=np.asarray(lg.dq)[m],
                                     tau=np.asarray(lg.tau)[m],
                                     path=f"{getattr(lg, 'path', '') or 'log'}[{a:.3g}, "
                                          f"{b:.3g}] s"))
        uw.append([(x, y) for x, y in wins[0] if y >= a and x <= b])
    return units, uw, "blocks"


def _bandwidth(K, K2):
    return K if K2 is None else min(K, K2) / 2.0


def _observer_candidates(fixed, observers, units):
    """The ``(K, K2)`` pairs to try: the user's, or those whose start-up (``5/bw``) fits in
    a fifth of the shortest held-out unit and leaves calibration data."""
    if "gain" in fixed:
        return [(fixed["gain"], fixed.get("filter_gain"))]
    if "filter_gain" in fixed:
        observers = [(K, fixed["filter_gain"]) for K, _ in observers]
    shortest = min(float(u.t[-1] - u.t[0]) for u in units)
    ok = [(K, K2) for K, K2 in observers
          if STARTUP_TIME_CONSTANTS / _bandwidth(K, K2) <= 0.4 * shortest]
    if not ok:
        raise DetectionError(f"the nominal logs (the shortest {shortest:.3g} s) are too short "
                             f"for every observer tried: each needs 5/K s of start-up; give "
                             f"longer fault-free logs or --gain")
    return ok


def _residuals(ctx, K, K2, comp):
    """Per unit ``(t, r, keep, others)``: the residual (compensated with what the other
    units taught), the samples after the start-up and outside the windows, and the other
    units' residuals compensated without this unit (what its thresholds are set on)
    (cached per observer and compensation)."""
    key = (K, K2, comp)
    if key in ctx.cache:
        return ctx.cache[key]
    from fditk.residuals.filtered import FilteredMomentumResidual
    from fditk.residuals.momentum import MomentumResidual

    base = ctx.cache.get((K, K2, None))
    if base is None:
        gen = (MomentumResidual(ctx.robot, K) if K2 is None
               else FilteredMomentumResidual(ctx.robot, K, K2))
        startup = STARTUP_TIME_CONSTANTS / _bandwidth(K, K2)
        base = []
        for u, w in zip(ctx.units, ctx.wins):
            t = np.asarray(u.t, float)
            keep = t >= t[0] + startup - 1e-12
            for a, b in w:
                keep &= ~((t >= a) & (t <= b))
            base.append((t, gen.run(t, u.q, u.dq, u.tau), keep))
        ctx.cache[(K, K2, None)] = base
    if not comp:
        out = [(t, r, keep, [base[v] for v in range(len(base)) if v != u])
               for u, (t, r, keep) in enumerate(base)]
    else:
        out = _compensated(ctx, base, K, K2, comp)
    ctx.cache[key] = out
    return out


def _compensated(ctx, base, K, K2, comp):
    from fditk.fdi.compensation import compensation_learner, held_out_errors

    nv = len(ctx.robot.joint_names)
    features, new = compensation_learner(ctx.robot, comp, np.full(nv, float(K)),
                                         None if K2 is None else np.full(nv, float(K2)))
    parts = [(features(u.t, u.q, u.dq, u.tau), r, keep)
             for u, (_, r, keep) in zip(ctx.units, base)]

    def held_out(ps):
        return held_out_errors(new, ps)
    rc = held_out(parts)
    out = []
    for u, (t, _, keep) in enumerate(base):
        idx = [v for v in range(len(base)) if v != u]
        # the others' residuals, each compensated by a fit on neither it nor unit u
        inner = held_out([parts[v] for v in idx]) if len(idx) >= 2 else [parts[idx[0]][1]]
        out.append((t, rc[u], keep, [(base[v][0], x, base[v][2]) for v, x in zip(idx, inner)]))
    return out


def _evaluate(ctx, opts):
    """Leave-one-out of one design: the smallest margin whose false-alarm rate extrapolated
    from the held-out tail (and whose counted held-out false alarms) are allowed, and the
    held-out ``A50`` there; a design the data cannot calibrate (too short
    after its start-up) is kept with its reason and an infinite score."""
    try:
        return _evaluate_margins(ctx, opts)
    except DetectionError as exc:
        inf = {j: np.inf for j in ctx.robot.joint_names}
        return {"options": {**opts, "margin": None}, "false_alarms": None, "allowed": None,
                "minutes": 0.0, "rate": None, "min_detectable": inf, "min_detectable_90": inf,
                "thresholds": {j: np.nan for j in ctx.robot.joint_names}, "score": np.inf,
                "refused": str(exc)}


def _evaluate_margins(ctx, opts):
    res = _residuals(ctx, opts["gain"], opts["filter_gain"], opts["compensate"])
    minutes = sum(float(np.sum(np.diff(t)[keep[1:]])) for t, _, keep, _ in res) / 60.0
    allowed = int(np.floor(ctx.far * minutes + 1e-9))
    rec = {"options": {**opts, "margin": None}, "false_alarms": None, "allowed": allowed,
           "minutes": minutes, "rate": None}
    stats = [_unit_statistic(ctx, res, u, opts) for u in range(len(res))]
    for margin in ctx.margins:
        rate = _tail_rate(ctx, opts, stats, margin)
        rec.update({"options": {**opts, "margin": margin}, "rate": rate})
        if rate["upper"] > ctx.far and len(ctx.margins) > 1:
            continue
        # the extrapolated rate allowed: the false alarms counted there too
        fa, folds = _held_out_alarms(ctx, res, opts, margin, allowed)
        rec["false_alarms"] = fa
        if fa <= allowed:
            rec.update(_detectable(ctx, opts, folds))
            break
    if rec["false_alarms"] is None or rec["false_alarms"] > allowed or (
            rec["rate"]["upper"] > ctx.far and len(ctx.margins) > 1):
        inf = {j: np.inf for j in ctx.robot.joint_names}
        rec.update({"min_detectable": inf, "min_detectable_90": dict(inf), "criterion":
                    dict(inf), "thresholds": {j: np.nan for j in ctx.robot.joint_names}})
    rec["score"] = _score(rec)
    log.info("design %s: %s false alarms, rate <= %.3g/min, A50 %s", describe(rec["options"]),
             rec["false_alarms"], rec["rate"]["upper"], rec["min_detectable"])
    return rec


def _unit_statistic(ctx, res, u, opts):
    """Unit ``u`` held out at margin 1 (its thresholds set on the other units): its
    spike-filtered residual in threshold units ``x`` on each stretch of kept samples, the
    stretches' blocks, and the other units' ``x`` (what the CUSUM's alarm level is set on)."""
    from fditk.fdi.adaptive import spike_filter

    joints = ctx.robot.joint_names
    thr = _calibrate(ctx, res, u, {**opts, "cusum": False}, 1.0)
    t, r, keep, _ = res[u]
    unit = ctx.units[u]
    sw = opts["spike_window"]
    x = spike_filter(np.asarray(r, float), sw) / thr.at(joints, t, unit.dq, unit.tau)
    slow = np.min(opts["gain"] if opts["filter_gain"] is None
                  else np.minimum(opts["gain"], opts["filter_gain"]))
    block = max(BLOCK_TIME_CONSTANTS / float(slow), MIN_BLOCK)
    segs = []
    for a, b in _stretches(keep):
        ts = t[a:b] - t[a]
        n = max(int(round(ts[-1] / block)), 1)
        segs.append((t[a:b], x[a:b], np.minimum((ts / (ts[-1] / n + 1e-300)).astype(int),
                                                n - 1), n))
    cal_x = []
    if opts["cusum"]:
        for v, tv, rv, m in _calibration_parts(ctx, res, u, opts):
            tt = tv[m]
            xx = spike_filter(rv[m], sw) / thr.at(joints, tt, np.asarray(ctx.units[v].dq)[m],
                                                  np.asarray(ctx.units[v].tau)[m])
            xx[tt < tt[0] + thr.startup - 1e-12] = 0.0
            cal_x.append((tt, xx))
    dt = float(np.median(np.diff(t)))
    return {"segments": segs, "cal": cal_x, "n_set": int(round(ctx.t_set / dt)) + 1,
            "seconds": float(sum(s[0][-1] - s[0][0] + dt for s in segs))}


def _stretches(keep):
    """``(start, end)`` index ranges of the runs of True in ``keep`` (two samples or more)."""
    e = np.flatnonzero(np.diff(np.concatenate([[0], keep.astype(int), [0]])))
    return [(a, b) for a, b in zip(e[::2], e[1::2]) if b - a >= 2]


def _block_maxima(stat, margin, cusum_drift=0.3):
    """The detection statistics' maxima in each held-out block at ``margin``, per joint:
    ``|x|/margin`` and (with the CUSUM) ``g/h`` (``g`` the CUSUM on ``x/margin`` from each
    stretch's start, ``h`` its alarm level set on the other units at that margin), each
    its running minimum over ``T_set`` (an alarm must last that long); above 1 is an alarm.
    ``(threshold (blocks, nv), CUSUM (blocks, nv) or None)``."""
    from fditk.fdi.sequential import calibrate_cusum, cusum

    h = None
    if stat["cal"]:
        h = np.max([calibrate_cusum(tt, xx / margin, nu=cusum_drift)
                    for tt, xx in stat["cal"]], axis=0)
    thr, cus = [], []
    for ts, xs, blk, n in stat["segments"]:
        parts = [np.abs(xs) / margin]
        if h is not None:
            parts.append(cusum(ts, xs / margin, cusum_drift) / h)
        for s, out in zip(parts, (thr, cus)):
            out.append(_per_block(_sustained(s, stat["n_set"]), blk, n))
    nv = stat["segments"][0][1].shape[1] if stat["segments"] else 0
    cat = (lambda x: np.vstack(x) if x else np.zeros((0, nv)))
    return cat(thr), (cat(cus) if h is not None else None)


def _sustained(s, k):
    """The running minimum of ``s`` over ``k`` samples (a level held that long).

    Sample ``i`` is the minimum of the ``k`` samples ending at ``i`` (the first sample
    repeated before the start); from minima over windows doubled ``log2 k`` times, the
    last two overlapping (a minimum is exact in any order, so this is the plain
    window's minimum, in ``O(n log k)``).
    """
    if k <= 1 or s.shape[0] < k:
        return s
    n = s.shape[0]
    m = np.concatenate([np.repeat(s[:1], k - 1, axis=0), s], axis=0)
    w = 1
    while 2 * w <= k:               # m[i]: the minimum of pad[i:i + 2w]
        m = np.minimum(m[:-w], m[w:])
        w *= 2
    return np.minimum(m[:n], m[k - w:k - w + n])


def _per_block(s, blk, n):
    """The maximum of ``s`` in each of the ``n`` blocks (``blk``: each sample's block,
    ascending), ``-inf`` in a block without samples."""
    m = np.full((n, s.shape[1]), -np.inf)
    if len(blk) and np.all(blk[1:] >= blk[:-1]):
        starts = np.flatnonzero(np.concatenate([[True], blk[1:] != blk[:-1]]))
        m[blk[starts]] = np.maximum(m[blk[starts]], np.maximum.reduceat(s, starts, axis=0))
    else:
        np.maximum.at(m, blk, s)
    return m


def _tail_rate(ctx, opts, stats, margin):
    """The false-alarm rate per minute of ``margin`` extrapolated from the held-out blocks'
    maxima ``w`` of the detection statistics (alarm: ``w > 1``), per joint and statistic
    (the threshold's, the CUSUM's) and summed over them (a union bound): an exponential
    tail (the tail of the Gumbel law of maxima) fitted to the maxima above their
    :data:`TAIL_QUANTILE` quantile ``u``, ``P(w > 1) = P(w > u) exp(-(1 - u)/sigma)``; the
    upper bound at :data:`CONFIDENCE` takes ``sigma`` at its chi-square bound
    (``2 k sigma_hat / sigma ~ chi2(2k)`` for ``k`` exceedances).  Counting the alarms of a
    few seconds cannot tell 1 per minute from 0; the tail can.  A statistic that is zero
    in most blocks (a CUSUM the nominal data hardly make accumulate: its alarm level is
    then the floor, not the data's) has no tail to fit, and its rate is unknown."""
    parts = [_block_maxima(s, margin) for s in stats]
    seconds = sum(s["seconds"] for s in stats)
    cols = [np.vstack([p[0] for p in parts])]
    if parts and parts[0][1] is not None:
        cols.append(np.vstack([p[1] for p in parts]))
    n = cols[0].shape[0]
    out = {"margin": float(margin), "blocks": int(n), "block_s": seconds / max(n, 1),
           "counted_blocks": int(np.sum(np.max([c.max(axis=1) for c in cols], axis=0) > 1.0))
           if n else 0}
    if n < MIN_BLOCKS:
        return {**out, "rate": np.inf, "upper": np.inf, "unknown": "too few held-out blocks"}
    per_min = 60.0 * n / seconds
    rate = upper = 0.0
    for c, what in zip(cols, ("threshold", "CUSUM")):
        for i in range(c.shape[1]):
            p, pu = _exceedance(c[:, i])
            if not np.isfinite(pu):
                return {**out, "rate": np.inf, "upper": np.inf,
                        "unknown": f"the {what} statistic of joint {i + 1} is zero in most "
                                   "held-out blocks: no tail to extrapolate"}
            rate, upper = rate + p * per_min, upper + pu * per_min
    return {**out, "rate": float(rate), "upper": float(upper)}


def _exceedance(w):
    """``(P(w > 1), its upper bound at CONFIDENCE)`` per block, from the exponential tail of
    the blocks' maxima ``w`` above their :data:`TAIL_QUANTILE` quantile (see
    :func:`_tail_rate`); ``inf`` when that quantile is 0 (no tail)."""
    from scipy.special import betaincinv, gammaincinv

    n = w.size
    u = float(np.quantile(w, TAIL_QUANTILE))
    exc = w[w > u] - u
    k = exc.size
    if u <= 0.0:
        return np.inf, np.inf
    if u >= 1.0 or k < 2:
        # the empirical fraction; its upper bound (Clopper-Pearson)
        x = int(np.sum(w > 1.0))
        up = 1.0 if x >= n else float(betaincinv(x + 1, n - x, CONFIDENCE))
        return x / n, up
    sigma = float(exc.mean())
    # the chi-square quantile of 2k degrees of freedom: 2 x the Gamma(k) quantile
    sigma_up = k * sigma / float(gammaincinv(k, 1.0 - CONFIDENCE))
    frac = k / n
    return frac * np.exp(-(1.0 - u) / sigma), frac * np.exp(-(1.0 - u) / sigma_up)


def _held_out_alarms(ctx, res, opts, margin, allowed):
    """``(false alarms, folds)`` of every unit held out at ``margin`` (stops counting once
    more than ``allowed``)."""
    fa, folds = 0, []
    for u in range(len(res)):
        folds.append(_fold(ctx, res, u, opts, margin))
        t, sig, keep, _ = folds[-1]
        fa += _false_alarms(t, sig, keep, ctx.t_set, ctx.t_reset)
        if fa > allowed:
            break
    return fa, folds


def _fold(ctx, res, u, opts, margin):
    """``(t, signals, keep, thresholds)`` of unit ``u`` held out."""
    from fditk.fdi.detector import FaultDetector

    thr = _calibrate(ctx, res, u, opts, margin)
    t, r, keep, _ = res[u]
    sig = FaultDetector(ctx.robot, thr, t_set=ctx.t_set, t_reset=ctx.t_reset).signals(
        t, r, ctx.units[u].dq, ctx.units[u].tau)
    return t, sig, keep, thr


def _calibration_parts(ctx, res, u, opts):
    """``(unit, t, r, mask)`` of every unit but ``u``: its residual (compensated without
    ``u``) and the samples outside its windows.  The start-up stays in: the thresholds leave
    out each unit's first ``5/bw`` s themselves, as :func:`~fditk.fdi.detect_log` does
    (the held-out ``keep`` masks leave it out already; given those, the start-up would be
    left out twice)."""
    startup = STARTUP_TIME_CONSTANTS / float(np.min(_bandwidth(opts["gain"],
                                                                 opts["filter_gain"])))
    others = [v for v in range(len(res)) if v != u]
    return [(v, tv, rv, kv | (tv < tv[0] + startup - 1e-12))
            for v, (tv, rv, kv) in zip(others, res[u][3])]


def _calibrate(ctx, res, u, opts, margin):
    """Thresholds of ``opts`` at ``margin`` on every unit but ``u``."""
    parts = _calibration_parts(ctx, res, u, opts)
    t = np.concatenate([tv[m] for _, tv, _, m in parts])
    r = np.vstack([rv[m] for _, _, rv, m in parts])
    dq = np.vstack([np.asarray(ctx.units[v].dq)[m] for v, _, _, m in parts])
    tau = np.vstack([np.asarray(ctx.units[v].tau)[m] for v, _, _, m in parts])
    runs = np.concatenate([np.full(int(m.sum()), v) for v, _, _, m in parts])
    bw = _bandwidth(opts["gain"], opts["filter_gain"])
    bw = np.full(len(ctx.robot.joint_names), bw) if np.ndim(bw) == 0 else bw
    return calibrate_thresholds(t, r, ctx.robot.joint_names, rule="peak", margin=margin,
                                warn=False, tau=tau, resolution=ctx.resolution, gain=bw,
                                dq=dq, adaptive=opts["adaptive"],
                                spike_window=opts["spike_window"],
                                reset_ratio=opts["reset_ratio"], runs=runs,
                                cusum=opts["cusum"])


def _false_alarms(t, sig, keep, t_set, t_reset):
    """Faults declared on a fault-free unit whose exceedance starts after the start-up and
    outside its windows (one that starts inside a window belongs to the fault there, as
    :func:`~fditk.fdi.score_detections` counts it); joints declared within 0.1 s of each
    other count once."""
    times = []
    for i in range(sig["above"].shape[1]):
        _, on = hysteresis(t, sig["above"][:, i], t_set, t_reset, below=sig["below"][:, i])
        times += [t[d] for a, d in on if keep[a]]
    times.sort()
    n, last = 0, -np.inf
    for x in times:
        if x - last > 0.1:
            n += 1
        last = x
    return n


def _signature(t, K, K2, duration):
    """A unit sin^2 pulse of ``duration`` s through the observer, on ``t - t[0]``."""
    from fditk.residuals.filtered import lowpass

    ts = t - t[0]
    bell = np.where(ts < duration, np.sin(np.pi * ts / duration) ** 2, 0.0)[:, None]
    s = lowpass(ts, bell, K)
    if K2 is not None:
        s = lowpass(ts, s, K2)
    return s[:, 0]


def _detectable(ctx, opts, folds):
    """``A50``, ``A90`` per joint of a pulse caught by its end, over the held-out units'
    onsets and both signs; the thresholds' median constant part."""
    joints = ctx.robot.joint_names
    nv = len(joints)
    K = np.broadcast_to(np.asarray(opts["gain"], float), (nv,))
    K2 = (None if opts["filter_gain"] is None
          else np.broadcast_to(np.asarray(opts["filter_gain"], float), (nv,)))
    per = [[] for _ in joints]
    for t, sig, keep, thr in folds:
        dt = float(np.median(np.diff(t)))
        m = int(np.ceil(ctx.duration / dt))
        n_set = max(int(np.ceil(ctx.t_set / dt)), 1)
        starts = np.arange(0, len(t) - m, max(int(round(ONSET_STEP / dt)), 1))
        starts = starts[[keep[a:a + m].all() for a in starts]]
        if starts.size == 0:
            continue
        idx = starts[:, None] + np.arange(m)[None, :]
        for i in range(nv):
            s = _signature(np.arange(m) * dt, K[i], None if K2 is None else K2[i],
                           ctx.duration)
            rr, th = sig["r"][idx, i], sig["thr"][idx, i]
            h = thr.cusum["h"][joints[i]] if thr.cusum else None
            for sign in (1.0, -1.0):
                a = _amplitude(sign * rr, th, s, n_set, t[idx] - t[idx[:, :1]], h,
                               thr.cusum["drift"] if thr.cusum else None, ctx.t_set, dt)
                per[i].append(a)
    a50, a90, crit = {}, {}, {}
    for i, j in enumerate(joints):
        x = np.concatenate(per[i]) if per[i] else np.array([np.inf])
        a50[j], a90[j] = float(np.median(x)), float(np.quantile(x, 0.9))
        crit[j] = float(np.quantile(x, CRITERION_QUANTILE))
    # the thresholds along the held-out logs (adaptive ones move): their median
    thr_c = {j: float(np.median(np.concatenate([f[1]["thr"][f[2], i] for f in folds])))
             for i, j in enumerate(joints)}
    return {"min_detectable": a50, "min_detectable_90": a90, "criterion": crit,
            "thresholds": thr_c}


def _amplitude(r, thr, s, n_set, tau, h, drift, t_set, dt):
    """Per onset (rows), the smallest pulse amplitude declared by the pulse's end: the
    residual ``r + A s`` above ``thr`` for ``n_set`` samples, or the CUSUM on
    ``(r + A s)/thr`` above ``h`` ``t_set`` before the end."""
    with np.errstate(divide="ignore", invalid="ignore"):
        need = np.where(s[None, :] > 1e-9, (thr - r) / s[None, :], np.inf)
    need = np.maximum(need, 0.0)
    if n_set > 1:
        pad = np.concatenate([np.full((need.shape[0], n_set - 1), np.inf), need], axis=1)
        need = np.lib.stride_tricks.sliding_window_view(pad, n_set, axis=1).max(axis=2)
    best = need.min(axis=1)
    if h is None:
        return best
    # CUSUM: bisection on A (the statistic grows with A), from a zero statistic at onset
    hi = np.where(np.isfinite(best), best, 1e3 * np.nanmax(thr))
    lo = np.zeros_like(hi)
    last = max(s.size - int(np.ceil(t_set / dt)), 1)
    step = np.diff(tau, axis=1, prepend=0.0)
    for _ in range(14):
        A = 0.5 * (lo + hi)
        g = np.zeros_like(A)
        hit = np.zeros(A.shape, bool)
        for k in range(last):
            g = np.maximum(0.0, g + ((r[:, k] + A * s[k]) / thr[:, k] - drift) * step[:, k])
            hit |= g > h
        hi = np.where(hit, A, hi)
        lo = np.where(hit, lo, A)
    return np.minimum(best, hi)


def _complexity(o) -> int:
    """How much a design learns from the nominal logs: a compensation (linear 1, regressor
    or table 2), adaptive thresholds and the CUSUM (1 each)."""
    comp = {False: 0, True: 1}.get(o.get("compensate"), 2)
    return comp + int(bool(o.get("adaptive"))) + int(bool(o.get("cusum")))


def _simplest_near_best(cands):
    """The simplest design whose score is within :data:`SIMPLER_WITHIN` of the best (with a
    few held-out logs, a design that learns more is chosen only when it is clearly
    better: the one-standard-error rule of model selection)."""
    best = min(cands, key=_score)
    if not np.isfinite(_score(best)):
        return best
    near = [c for c in cands if _score(c) <= SIMPLER_WITHIN * _score(best)]
    return min(near, key=lambda c: (_complexity(c["options"]), _score(c)))


def _score(rec):
    a = np.array(list(rec.get("criterion", rec["min_detectable"]).values()), float)
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        return np.inf
    return float(np.exp(np.mean(np.log(a))))


def _noise_thresholds(ctx, opts, margin):
    """What the sensors' noise alone would set each threshold to [N m]: white ``dq`` noise
    (its standard deviation estimated from the logs) through ``K s/(s+K)`` (and ``K2``)
    times the joint's mean inertia ``M_jj``, plus the torque noise through the observer;
    ``margin`` x the peak over the held-out time."""
    import pinocchio as pin

    from fditk.fdi.adaptive import spike_filter
    from fditk.fdi.observer_design import estimate_noise
    from fditk.residuals.filtered import lowpass

    robot = ctx.robot
    joints = robot.joint_names
    noise = estimate_noise(ctx.units, joints)
    data = robot.model.createData()
    qs = np.vstack([np.asarray(u.q) for u in ctx.units])[::50]
    Mjj = np.mean([np.diag(pin.crba(robot.model, data, robot.configuration(q)))
                   for q in qs], axis=0)
    rng = np.random.default_rng(0)
    t = np.concatenate([u.t - u.t[0] + (k * 1e3) for k, u in enumerate(ctx.units)])
    t = np.sort(t)
    dt = float(np.median(np.diff(t)))
    t = np.arange(t.size) * dt
    nv = len(joints)
    K = np.broadcast_to(np.asarray(opts["gain"], float), (nv,))
    sd_dq = np.array([noise["dq"][j] for j in joints])
    sd_tau = np.array([noise["tau"][j] for j in joints])
    n_dq = rng.normal(size=(t.size, nv)) * sd_dq * Mjj
    n_tau = rng.normal(size=(t.size, nv)) * sd_tau
    # K s/(s+K) of the momentum noise is K (n - K/(s+K) n); the torque noise through K/(s+K)
    r = K * (n_dq - lowpass(t, n_dq, K)) + lowpass(t, n_tau, K)
    if opts["filter_gain"] is not None:
        r = lowpass(t, r, opts["filter_gain"])
    startup = STARTUP_TIME_CONSTANTS / _bandwidth(opts["gain"], opts["filter_gain"])
    peak = spike_filter(np.abs(r[t > startup]), opts["spike_window"]).max(axis=0)
    return {j: float(margin * p) for j, p in zip(joints, peak)}


def _result(ctx, best, cands, how):
    o = dict(best["options"])
    joints = ctx.robot.joint_names
    noise_thr = _noise_thresholds(ctx, o, o["margin"])
    dominated = {j: bool(best["thresholds"][j] > MODEL_ERROR_FACTOR * noise_thr[j])
                 for j in joints}
    ranked = sorted(cands, key=_score)
    top = ranked[0]
    why = (f"held-out score {_score(best):.3g} N m (the {100 * CRITERION_QUANTILE:g} % "
           f"quantile of the pulses caught by their end, geometric mean over the joints) at "
           f"{best['false_alarms']} held-out false alarm(s) in {best['minutes']:.2f} min "
           f"(allowed {best['allowed']}), of {len(cands)} designs tried")
    fr = best.get("rate") or {}
    if fr.get("upper") is not None and np.isfinite(fr["upper"]):
        why += (f"; margin {o['margin']:.3g}, the smallest whose false-alarm rate extrapolated "
                f"from the held-out tail is <= {ctx.far:g}/min at {100 * CONFIDENCE:g} % "
                f"confidence ({fr['rate']:.2g}/min, <= {fr['upper']:.2g}/min)")
    if top is not best:
        why += (f"; the simplest within {100 * (SIMPLER_WITHIN - 1):.0f} % of the best "
                f"({describe(top['options'])}: {_score(top):.3g} N m)")
    else:
        runner = next((c for c in ranked[1:] if np.isfinite(_score(c))), None)
        if runner is not None:
            why += f"; next best {describe(runner['options'])}: {_score(runner):.3g} N m"
    plain = [c for c in cands if not c["options"]["compensate"]]
    if o["compensate"] and plain:
        p = min(plain, key=_score)
        why += (f"; without compensation the best is {_score(p):.3g} N m"
                if np.isfinite(_score(p)) else "; without compensation no design keeps the "
                "false alarms allowed")
    cl = [{"design": describe(c["options"]), "options": c["options"],
           "min_detectable": c["min_detectable"], "false_alarms": c["false_alarms"],
           "score": _score(c), "refused": c.get("refused"),
           "false_alarm_rate": c.get("rate")} for c in cands]
    return AutoDesign(list(joints), o, best["min_detectable"], best["min_detectable_90"],
                      int(best["false_alarms"]), float(best["minutes"]),
                      best["thresholds"], noise_thr, dominated, why, ctx.duration, ctx.t_set,
                      ctx.far, how, cl, false_alarm_rate=best.get("rate"))
