"""One call per question: detection on a log (:func:`detect_log`) and the structural
isolability of a robot's residuals (:func:`isolability_analysis`)."""
from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np

from fditk.errors import NominalDataWarning
from fditk.fdi.detector import FaultDetector
from fditk.fdi.isolability import (
    isolation_matrix,
    robot_signatures,
    structural_analysis,
)
from fditk.fdi.result import DetectionResult, IsolabilityResult
from fditk.fdi.thresholds import (
    CALIBRATION_TIME_CONSTANTS,
    STARTUP_TIME_CONSTANTS,
    TORQUE_RESOLUTION,
    DetectionError,
    calibrate_thresholds,
    check_filter_times,
    check_number,
    nominal_requirements,
    suspicious_message,
)
from fditk.model.robots import Robot

__all__ = ["detect_log", "isolability_analysis"]


def _as_log(log, robot, what="log"):
    """A log with ``t, q, dq, tau`` in the robot's joint order (read from a path if given),
    its positions checked against the joint limits."""
    import os

    from fditk.io import RobotLog, read_robot_log
    from fditk.model.log_checks import check_positions

    if isinstance(log, (str, os.PathLike)):
        log = read_robot_log(log, robot.joint_names, extra=False)
    elif isinstance(log, RobotLog):
        log = log if log.joints == robot.joint_names else log.select(robot.joint_names)
    elif not all(hasattr(log, a) for a in ("t", "q", "dq", "tau")):
        raise DetectionError(f"{what} must be a path, a RobotLog or have t, q, dq, tau "
                             f"(e.g. a SimulationResult); got {type(log).__name__}")
    elif list(getattr(log, "joints", robot.joint_names)) != robot.joint_names:
        raise DetectionError(f"the {what}'s joints {log.joints} are not the robot's "
                             f"{robot.joint_names}; read it with read_robot_log(path, "
                             "robot.joint_names)")
    # degrees, or another unit, in any log: the same check as for a file
    check_positions(robot, log if isinstance(log, RobotLog) else SimpleNamespace(
        joints=robot.joint_names, q=np.asarray(log.q, float), t=np.asarray(log.t, float),
        dq=np.asarray(log.dq, float), path=_name(log, what)))
    if len(log.t) == 0:
        raise DetectionError(f"{what} {_name(log, '')} holds no samples".replace("  ", " "))
    return log


def _name(log, default):
    return str(getattr(log, "path", "") or "") or default


def _span(t) -> str:
    return f"[{t[0]:.6g}, {t[-1]:.6g}] s"


def detect_log(robot: Robot, log, *, nominal=None, nominal_until: float | None = None,
               gain=50.0, method: str = "trapezoid", t_set: float = 0.02,
               t_reset: float = 0.03, rule: str = "peak", margin: float = 1.5,
               collision_factor: float | None = None, q: float = 0.999,
               resolution: float = TORQUE_RESOLUTION, filter_gain=None,
               adaptive: bool = False, spike_window: int = 1,
               reset_ratio: float | None = None, cusum: bool = False,
               cusum_drift: float = 0.3, nominal_windows=None,
               compensate: bool = False, design=None, pulse: float = 0.3,
               identify: bool = False, quiet: float = 1.0) -> DetectionResult:
    """Thresholds from fault-free data, then the events of a log.

    The residual of ``robot`` (with its effects) runs on the log; thresholds come from
    its fault-free start (``nominal_until``) or from a separate fault-free log
    (``nominal``).  When the model has effects, the thresholds the bare model would
    need on the same data are computed too (what the effects bought).  Events that
    start inside the nominal segment are dropped.

    The nominal data (rules in :mod:`fditk.fdi.thresholds`): its first ``5/min(K)`` s
    are the observer's start-up and left out; after them it must span at least
    ``10/min(K)`` s and hold 40 samples.  Each threshold is at least
    ``resolution * max|tau_j|`` of the nominal data (a real actuator's torque
    resolution), which also covers the residual's own discretisation error.

    Parameters
    ----------
    robot : Robot
    log : path, RobotLog or SimulationResult
        The log to monitor (``t, q, dq, tau`` of the robot's joints).
    nominal : path, RobotLog or SimulationResult, or a list of them, optional
        Fault-free log(s) for the thresholds: other runs of the same robot, other
        trajectories too (the adaptive terms are what makes the thresholds transfer);
        each one's observer start-up is left out.
    nominal_until : float, s, optional
        The log is fault-free up to this time, which must lie inside the log (before
        its last sample).  Give exactly one of ``nominal`` and ``nominal_until``.
    gain : float or (nv,) array, 1/s
        Residual gain ``K``.
    method : {"trapezoid", "euler"}
        Residual discretization.
    t_set, t_reset : float, s
        Dynamic filtering times, finite, >= 0.
    rule : {"peak", "quantile"}
    margin : float
        Finite, > 0.
    collision_factor : float, optional
        Second (collision) threshold level = factor x the first; finite, >= 1.
    q : float
        Quantile for ``rule="quantile"``, ``0 < q < 1``.
    resolution : float
        Relative actuator torque resolution for the thresholds' floor (default 1e-3).
    filter_gain : float or (nv,) array, 1/s, optional
        Second-order observer: the residual is low-passed by ``K2/(s + K2)``
        (:class:`~fditk.residuals.filtered.FilteredMomentumResidual`) and the filtered
        residual is thresholded (``DetectionResult.r``; the first stage is
        ``DetectionResult.r_raw``).
    adaptive, spike_window, reset_ratio, cusum, cusum_drift :
        See :func:`~fditk.fdi.thresholds.calibrate_thresholds`: thresholds that follow
        the model's error, robust to single-sample spikes, the two-level hysteresis and
        the sequential (CUSUM) detector.
    nominal_windows : list of list of (start, end), optional
        Per nominal log, time windows [s] known to hold faults, left out of the
        calibration (e.g. the known perturbations of a test campaign).
    compensate : bool, "table" or "regressor"
        Learn the model's systematic error on the nominal data and take it off the
        residual (:mod:`fditk.fdi.compensation`); the thresholds are set on the
        cross-fitted nominal residual (each log predicted from the others).  ``True``:
        linear in each joint's own physical terms
        (:class:`~fditk.fdi.compensation.ModelErrorCompensator`); ``"regressor"``: the
        model's parameters re-identified (``terms="regressor"``: the inertial-parameter
        regressor, rotor inertia, friction, offset, actuator gain);
        ``"table"``: a table over the state
        (:class:`~fditk.fdi.compensation.StateErrorTable`, two or more ``nominal`` logs).
    design : "auto" or AutoDesign, optional
        ``"auto"``: the detector is designed on the nominal data
        (:func:`~fditk.fdi.auto.design_detector`: leave-one-log-out, or over blocks of the
        nominal segment, the design with the smallest minimum detectable ``pulse`` s pulse
        at <= 1 false alarm/min held out); its ``gain``, ``filter_gain``, ``compensate``,
        ``adaptive``, ``cusum``, ``spike_window``, ``reset_ratio`` and ``margin`` replace
        the arguments of those names.  An :class:`~fditk.fdi.auto.AutoDesign`: its options.
        ``DetectionResult.auto_design`` holds it.
    pulse : float, s
        The pulse ``design="auto"`` is chosen for (default 0.3).
    identify : bool
        Name the physical effect that changed at each event, and how much
        (:func:`~fditk.fdi.identify.identify_events`): the diagnosis' candidate effects
        the event's hypotheses allow, switched on at its start and fitted on the window up
        to the next event it does not explain (or the log's end) against the model before
        it; an event after which the residual returns to its nominal level is
        ``"transient"`` and not identified.  Fills the events' ``persistence``,
        ``identified``, ``identifiable``, ... (see :class:`~fditk.fdi.detector.Event`).
        On the momentum residual of ``robot`` (first stage of a second-order observer;
        without the learned model error of ``compensate``).
    quiet : float, s
        With ``identify``: how long the residual must stay nominal after an event for it
        to be transient (default 1).

    Returns
    -------
    DetectionResult

    Raises
    ------
    DetectionError
        Neither or both of ``nominal`` / ``nominal_until``; ``nominal_until`` not a
        number, past the log's end or leaving too little fault-free data to calibrate
        (the message gives the log's span and what would work); a parameter outside its
        range (the message gives the range).
    LogFormatError
        Positions outside the joint limits (e.g. degrees), and any problem reading a log.

    Warns
    -----
    NominalDataWarning
        The nominal data does not look fault-free (also in ``thresholds.suspicious``).
    """
    if (nominal_until is None) == (nominal is None):
        raise DetectionError("give exactly one of nominal_until (seconds: a fault-free start "
                             "of the log) and nominal (a fault-free log) for the thresholds")
    # every parameter before any computation
    t_set, t_reset = check_filter_times(t_set, t_reset)
    if identify:
        quiet = check_number("quiet", quiet, low=0.0, example=1.0,
                             what="s the residual must stay nominal after an event for it to "
                                  "be transient")
    auto = None
    if design is not None:
        log = _as_log(log, robot)
        auto = _auto_design(robot, design, log, nominal, nominal_until, nominal_windows,
                            t_set, t_reset, pulse)
        o = auto.options
        gain, filter_gain, compensate, adaptive = (o["gain"], o["filter_gain"],
                                                   o["compensate"], o["adaptive"])
        cusum, spike_window, reset_ratio, margin = (o["cusum"], o["spike_window"],
                                                    o["reset_ratio"], o["margin"])
    _check_options(rule, margin, q, collision_factor, resolution, compensate, nominal)
    shown = nominal_until                 # as given, for messages
    if nominal_until is not None:
        nominal_until = check_number("nominal_until", nominal_until, example=5.0,
                                     what="s: the log is fault-free up to this time")
    gen = _generator(robot, gain, filter_gain, method)
    bw = _bandwidth(gen)
    need = nominal_requirements(bw)
    log = _as_log(log, robot)
    if nominal_until is not None:
        _check_nominal_until(log, nominal_until, shown, need)
    else:
        nlogs = _checked_nominal_logs(robot, nominal, need)
    r_raw = None
    if filter_gain is not None:
        r_raw = gen.residual.run(log.t, log.q, log.dq, log.tau)
        r = gen.filter(np.asarray(log.t, float), r_raw)
    else:
        r = gen.run(log.t, log.q, log.dq, log.tau)
    # the bare model's residual on the same data: what the effects bought
    gen0 = (_generator(robot.without_effects(), gain, filter_gain, method)
            if robot.effects else None)
    if nominal_until is not None:
        nd = _segment_data(robot, gen, gen0, compensate, log, r, nominal_until, need)
    else:
        nd = _logs_data(robot, gen, gen0, compensate, log, nlogs, nominal_windows, need)
    comp, model_error, runs, where, nom = nd.comp, nd.model_error, nd.runs, nd.where, nd.nom
    t_nom, r_nom, tau_nom, dq_nom, r0 = nd.t, nd.r, nd.tau, nd.dq, nd.r0
    if model_error is not None:
        r = r - model_error
    opts = dict(rule=rule, margin=margin, q=q, warn=False, tau=tau_nom,
                resolution=resolution, gain=bw, dq=dq_nom, adaptive=adaptive,
                spike_window=spike_window, runs=runs)
    thr = calibrate_thresholds(t_nom, r_nom, robot.joint_names,
                               collision_factor=collision_factor, reset_ratio=reset_ratio,
                               cusum=cusum, cusum_drift=cusum_drift, **opts)
    if thr.suspicious:                  # warned here, to point at the caller's line
        warnings.warn(suspicious_message(thr.suspicious), NominalDataWarning, stacklevel=2)
    thr0 = (calibrate_thresholds(t_nom, r0, robot.joint_names, **opts)
            if r0 is not None else None)
    det = FaultDetector(robot, thr, t_set=t_set, t_reset=t_reset)
    events = det.detect(log.t, r, log.q, log.dq, log.tau)
    if nominal_until is not None:
        events = [e for e in events if e.start > nominal_until]
    sig = det.signals(log.t, r, log.dq, log.tau)
    r_mom = r_id = None
    if identify:
        r_mom, r_id = _identify(robot, log, events, thr, gen, method, nominal_until, need,
                                None if nominal_until is not None else nlogs, quiet)
    return DetectionResult(
        robot.name, list(robot.joint_names), events, thr, thr0, where, nom, gain, method,
        t_set, t_reset, log.t, r, _name(log, ""), r_raw=r_raw,
        filter_gain=None if filter_gain is None else gen.K2, thr_t=sig["thr"],
        cusum_g=sig["g"], model_error=model_error,
        compensation=None if comp is None else getattr(comp, "theta_", None),
        compensation_kind=(None if comp is None else "state table" if compensate == "table"
                           else "regressor" if compensate == "regressor" else "linear"),
        auto_design=auto, r_momentum=r_mom, r_identified=r_id)


def _generator(robot, gain, filter_gain, method):
    """The momentum residual of ``robot`` (second order with ``filter_gain``)."""
    if filter_gain is not None:
        from fditk.residuals.filtered import FilteredMomentumResidual

        return FilteredMomentumResidual(robot, gain, filter_gain, method=method)
    from fditk.residuals.momentum import MomentumResidual

    return MomentumResidual(robot, gain, method=method)


def _identify(robot, log, events, thr, gen, method, nominal_until, need, nlogs, quiet):
    """:func:`~fditk.fdi.identify.identify_events` on the log, the change's share measured
    above the low-passed momentum residual's level on the nominal data: ``(momentum
    residual, the same with the identified effects on)``."""
    from fditk.diagnosis.signals import zero_phase_lowpass
    from fditk.fdi.identify import identify_events
    from fditk.residuals.momentum import MomentumResidual

    K = gen.K
    mom = MomentumResidual(robot, K, method=method)
    parts = []
    for x in ([log] if nlogs is None else nlogs):
        t = np.asarray(x.t, float)
        keep = t >= t[0] + need["startup"] - 1e-12
        if nlogs is None:
            keep &= t <= nominal_until
        if keep.sum() > 20:
            rf = zero_phase_lowpass(t, mom.run(x.t, x.q, x.dq, x.tau), K)
            parts.append(rf[keep] ** 2)
    ms = np.vstack(parts).mean(axis=0) if parts else None
    r_id = identify_events(robot, log, events, thr, K, method, nominal_ms=ms, quiet=quiet)
    return mom.run(log.t, log.q, log.dq, log.tau), r_id


def nominal_logs(robot, log, nominal=None, nominal_until=None) -> list:
    """The fault-free data as logs of the robot's joints: the ``nominal`` log(s), or the
    part of ``log`` up to ``nominal_until`` [s]."""
    if nominal is not None:
        many = isinstance(nominal, (list, tuple))
        return [_as_log(x, robot, "nominal log") for x in (nominal if many else [nominal])]
    log = _as_log(log, robot)
    until = check_number("nominal_until", nominal_until, example=5.0,
                         what="s: the log is fault-free up to this time")
    m = np.asarray(log.t) <= until
    return [SimpleNamespace(t=np.asarray(log.t)[m], q=np.asarray(log.q)[m],
                            dq=np.asarray(log.dq)[m], tau=np.asarray(log.tau)[m],
                            path=f"{_name(log, 'the log')} up to {until:g} s")]


def _auto_design(robot, design, log, nominal, nominal_until, windows, t_set, t_reset, pulse):
    """The :class:`~fditk.fdi.auto.AutoDesign` of ``design``: as given, or designed on the
    nominal logs (or on the log's nominal segment)."""
    from fditk.fdi.auto import AutoDesign, design_detector

    if isinstance(design, AutoDesign):
        return design
    if design != "auto":
        raise DetectionError(f"design must be 'auto' or an AutoDesign, got {design!r}")
    logs = nominal_logs(robot, log, nominal, nominal_until)
    return design_detector(robot, logs, windows=windows, duration=pulse, t_set=t_set,
                           t_reset=t_reset)


def _check_options(rule, margin, q, collision_factor, resolution, compensate, nominal):
    """Every threshold option in its range (the message gives the range)."""
    if rule not in ("peak", "quantile"):
        raise DetectionError(f"rule must be 'peak' or 'quantile', got {rule!r}")
    check_number("margin", margin, low=0.0, low_open=True, example=1.5,
                 what="the factor on the fault-free residual")
    # q is checked whatever the rule: no NaN anywhere
    check_number("q", q, low=0.0, high=1.0, low_open=True, high_open=True, example=0.999,
                 what="the quantile of |r|; for q=1 use the peak rule")
    if collision_factor is not None:
        check_number("collision_factor", collision_factor, low=1.0, example=3.0,
                     what="the collision level in multiples of the contact level, which it "
                          "cannot lie below")
    check_number("resolution", resolution, low=0.0, high=1.0, high_open=True,
                 example=TORQUE_RESOLUTION, what="the actuators' relative torque resolution")
    if compensate not in (True, False, "table", "regressor"):
        raise DetectionError(f"compensate must be True, False or 'table' or 'regressor' (True: "
                             f"each joint's own terms, 'table': a table over the state, "
                             f"'regressor': the robot's inertial-parameter regressor), got "
                             f"{compensate!r}")
    if compensate == "table" and nominal is None:
        raise DetectionError("compensate='table' needs at least two nominal logs "
                             "(nominal=[FILE, FILE, ...]), not nominal_until",
                             parameter=("compensate", "nominal"))


def _check_nominal_until(log, nominal_until, shown, need):
    """``nominal_until`` inside the log and leaving enough fault-free data after the
    observer's start-up (the message gives the log's span and what would work)."""
    name = _name(log, "the log")
    t = log.t
    least = t[0] + need["startup"] + need["span"]
    if len(t) > need["samples"]:
        least = max(least, t[min(len(t) - 1, int(np.searchsorted(
            t, t[0] + need["startup"] - 1e-12)) + need["samples"] - 1)])
    fix = (f"give nominal_until={least:.6g} or more, up to the first fault (it must end "
           f"before the log's last sample, {t[-1]:.6g} s), or a separate fault-free log "
           "(nominal=FILE)")
    if least >= t[-1]:
        least_log = need["startup"] + need["span"]
        fix = (f"the log is too short to hold fault-free data and a fault: give a "
               f"separate fault-free log (nominal=FILE) of at least {least_log:.3g} s")
    if nominal_until >= t[-1]:
        raise DetectionError(
            f"nominal_until={shown} lies at or past the end of {name}, which "
            f"spans {_span(t)}: the thresholds would be set on the whole log, faults "
            f"included, and nothing would be left to monitor; {fix}",
            parameter=("nominal_until", "nominal"))
    m = t <= nominal_until
    after = int(np.sum(m & (t >= t[0] + need["startup"] - 1e-12)))
    if nominal_until < least - 1e-9:
        raise DetectionError(
            f"nominal_until={shown}: only {int(m.sum())} samples of {name} lie "
            f"before it ({_span(t)} in all), {after} after the observer's start-up "
            f"(the first {need['startup']:.3g} s = {STARTUP_TIME_CONSTANTS:g}/K, left "
            f"out); too short to calibrate: the thresholds need at least "
            f"{need['span']:.3g} s ({CALIBRATION_TIME_CONSTANTS:g}/K) and "
            f"{need['samples']} samples of fault-free data after it; {fix}",
            parameter=("nominal_until", "nominal"))


def _checked_nominal_logs(robot, nominal, need) -> list:
    """The nominal log(s), each long enough after the observer's start-up (one log: the
    whole calibration span; several: at least two samples each)."""
    many = isinstance(nominal, (list, tuple))
    nlogs = [_as_log(x, robot, "nominal log") for x in (nominal if many else [nominal])]
    if not nlogs:
        raise DetectionError("nominal: give at least one fault-free log")
    for nlog in nlogs:
        tn = nlog.t
        after = tn[tn >= tn[0] + need["startup"] - 1e-12]
        if (not many and (after.size < need["samples"] or after.size == 0
                          or after[-1] - after[0] < need["span"] - 1e-9)) or after.size < 2:
            raise DetectionError(
                f"nominal={_name(nlog, '<log object>')}: the fault-free log spans "
                f"{_span(tn)} ({tn.size} samples), {after.size} samples after the "
                f"observer's start-up (the first {need['startup']:.3g} s = "
                f"{STARTUP_TIME_CONSTANTS:g}/K, left out); too short to calibrate: the "
                f"thresholds need at least {need['span']:.3g} s "
                f"({CALIBRATION_TIME_CONSTANTS:g}/K) and {need['samples']} samples "
                f"after it; give a fault-free log of at least "
                f"{need['startup'] + need['span']:.3g} s", parameter="nominal")
    return nlogs


def _segment_data(robot, gen, gen0, compensate, log, r, nominal_until, need):
    """The nominal data of the log's fault-free start: its ``t, r, tau, dq``, the bare
    model's residual ``r0``, and with ``compensate`` the model's error learned on it."""
    m = log.t <= nominal_until
    nd = SimpleNamespace(t=log.t[m], r=r[m], tau=log.tau[m], dq=log.dq[m], runs=None,
                         comp=None, model_error=None,
                         where=f"{_name(log, 'the log')} up to t = {nominal_until:g} s",
                         nom={"log": None, "until": float(nominal_until),
                              "samples": int(m.sum())},
                         r0=gen0.run(log.t, log.q, log.dq, log.tau)[m] if gen0 is not None
                         else None)
    if compensate:
        keep = log.t[m] >= log.t[0] + need["startup"] - 1e-12
        nd.comp, rc, nd.model_error = _learn_model_error(
            robot, gen, compensate, log, lambda Phi: [(Phi[m], r[m], keep)])
        nd.r = rc[0]
    return nd


def _logs_data(robot, gen, gen0, compensate, log, nlogs, windows, need):
    """The nominal data of separate fault-free logs (their ``windows`` left out), as
    :func:`_segment_data`; ``runs`` marks each sample's log (each log's start-up is left
    out; after a left-out window the residual only decays from the fault, which the
    window's end margin covers)."""
    parts = []
    for u, nlog in enumerate(nlogs):
        keep = np.ones(nlog.t.shape, bool)
        for a, b in (windows[u] if windows else ()):
            keep &= ~((nlog.t >= a) & (nlog.t <= b))
        rn = gen.run(nlog.t, nlog.q, nlog.dq, nlog.tau)
        r0n = gen0.run(nlog.t, nlog.q, nlog.dq, nlog.tau) if gen0 is not None else None
        parts.append((nlog.t, rn, nlog.tau, nlog.dq, r0n, keep, u))
    names = [_name(x, "the nominal log") for x in nlogs]
    nd = SimpleNamespace(
        t=np.concatenate([p[0][p[5]] for p in parts]),
        r=np.vstack([p[1][p[5]] for p in parts]),
        tau=np.vstack([p[2][p[5]] for p in parts]),
        dq=np.vstack([p[3][p[5]] for p in parts]),
        r0=np.vstack([p[4][p[5]] for p in parts]) if gen0 is not None else None,
        runs=np.concatenate([np.full(int(p[5].sum()), p[6]) for p in parts]),
        comp=None, model_error=None, where=", ".join(names),
        nom={"log": names[0] if len(names) == 1 else names, "until": None,
             "samples": int(sum(x.t.shape[0] for x in nlogs))})
    if compensate == "table" and len(nlogs) < 2:
        raise DetectionError("compensate='table' needs at least two nominal logs (each "
                             "one's threshold is set with the table of the others)",
                             parameter="compensate")
    if compensate:
        nominal_parts = [(p[1], p[5] & (p[0] >= p[0][0] + need["startup"] - 1e-12))
                         for p in parts]
        nd.comp, rc, nd.model_error = _learn_model_error(
            robot, gen, compensate, log, None, nlogs, nominal_parts)
        nd.r = np.vstack([x[p[5]] for x, p in zip(rc, parts)])
    return nd


def _learn_model_error(robot, gen, compensate, log, own=None, nlogs=(), nominal_parts=()):
    """The model's error learned on the nominal data (:mod:`fditk.fdi.compensation`):
    ``(model, held-out nominal residuals, the error predicted on the log)``.

    The nominal data are the log's own segment (``own(features of the log)`` gives its
    parts) or the logs ``nlogs`` with ``nominal_parts`` ``(r, keep)`` each; each nominal
    part's residual is predicted by a model fitted on the others."""
    from fditk.fdi.compensation import compensation_learner, held_out_errors

    features, new = compensation_learner(robot, compensate, gen.K, getattr(gen, "K2", None))
    F_log = features(log.t, log.q, log.dq, log.tau)
    if own is not None:
        cparts = own(F_log)
    else:
        cparts = [(features(x.t, x.q, x.dq, x.tau), r, keep)
                  for x, (r, keep) in zip(nlogs, nominal_parts)]
    rc = held_out_errors(new, cparts)
    model = new().fit(cparts)
    return model, rc, model.predict(F_log)


def _bandwidth(gen):
    """The residual's bandwidth [1/s] for the start-up and calibration spans: ``K``, or for the
    second-order observer the slower of ``K1``, ``K2`` halved (its rise is about twice as
    long)."""
    if hasattr(gen, "K2"):
        return np.minimum(gen.K, gen.K2) / 2.0
    return gen.K


def isolability_analysis(robot: Robot, ft_frame: str | None = None,
                         ft_axes=(0, 2)) -> IsolabilityResult:
    """Signature table, detectability, isolability and isolation matrix of a robot's faults.

    Faults: actuator faults, collisions on each link and (with ``ft_frame``) F/T-sensor
    faults; residuals: the momentum residual and, with a sensor, the adjoint residual
    ``r_F`` (see :func:`fditk.fdi.isolability.robot_signatures`).

    Parameters
    ----------
    robot : Robot
    ft_frame : str, optional
        Frame of a force sensor.
    ft_axes : sequence of int
        Measured world force axes (0 = x, 1 = y, 2 = z), one per joint.

    Returns
    -------
    IsolabilityResult
    """
    names, sig = robot_signatures(robot, ft_frame, tuple(ft_axes))
    return IsolabilityResult(robot.name, names, sig, structural_analysis(sig),
                             isolation_matrix(sig))
