"""What a diagnosis says in words: excitation of the joints, effects the log cannot
tell apart, and residual that no candidate explains.  The pairs of look-alike
effects and how to tell them apart come from the effects' ``confusions``."""
from __future__ import annotations

import numpy as np

from fditk.diagnosis.signals import zero_phase_lowpass
from fditk.model.effects import EFFECTS, NEVER_REVERSES

__all__ = ["excitation_notes", "outside_domain_note", "model_correction", "identifiability_note",
           "last_body_notes", "remaining_residual", "bandwidth_note"]

#: share of the residual's RMS above its bandwidth beyond which the gain is worth lowering
BANDWIDTH_SHARE = 0.25


def _never_reverses_pairs(candidates):
    """(effect, other) pairs, both among ``candidates``, alike when a joint never reverses."""
    out = []
    for name in candidates:
        cls = EFFECTS.get(name)
        for cf in getattr(cls, "confusions", ()):
            if cf.when == NEVER_REVERSES and cf.other in candidates and \
                    (cf.other, name) not in out:
                out.append((name, cf.other))
    return out


def excitation_notes(exc, candidates) -> list:
    """Joints that move but never reverse (and what that leaves undetermined).

    Joints that do not move, or whose torque is zero, are the unexcited notes'
    (:func:`~fditk.diagnosis.excitation.unexcited_notes`).

    Parameters
    ----------
    exc : list of JointExcitation
    candidates : list of str
    """
    notes = []
    pairs = _never_reverses_pairs(candidates)
    for e in exc:
        if e.moves and not e.reverses and not e.torque_zero:
            alike = "; ".join(f"{_title(a)} cannot be told from {_title(b)} on it"
                              for a, b in pairs) or "its friction is poorly determined"
            notes.append(f"joint {e.joint} never reverses (its velocity keeps one sign): "
                         f"{alike}")
    return notes


def outside_domain_note(finding) -> str:
    """A fit that would need a parameter outside its domain: a finding, not an effect."""
    share = finding.get("explained_fraction")
    share = "" if share is None else f"; it would explain {100 * share:.1f} %"
    own = finding.get("model_correction")
    if not own:
        fix = ""
    elif own["value"] is None:
        fix = (f"; the log shows no {own['effect']} ({own['parameter']} = "
               f"{own['model_value']:.4g} in the model): remove it from the model")
    else:
        fix = (f"; the model's own {own['effect']} is too large: with {own['parameter']} = "
               f"{own['value']:.4g} instead of {own['model_value']:.4g} it fits (correct the "
               "model)")
    return (f"a fit of {finding['candidate']} needs a value outside its domain "
            f"({finding['problem']}): not a physical effect, neither reported as one nor "
            f"saved{share}{fix}")


def model_correction(robot, finding):
    """When the model already has the effect of an out-of-domain finding (same joint), what
    the log says of the model's own effect: its corrected main parameter (if valid), or
    that the effect is not there at all (the correction cancels it).

    Returns
    -------
    dict or None
        ``{"effect", "parameter", "model_value", "value"}`` (``value`` None: remove it).
    """
    name, _, joint = finding["candidate"].partition("@")
    joint = joint.split("(")[0] or None
    theta = finding.get("theta")
    cls = EFFECTS.get(name)
    if cls is None or theta is None:
        return None
    main = cls.main_parameter or cls.param_names[0]
    for e in robot.effects:
        if e.name != name or e.joint != joint:
            continue
        try:
            own = np.asarray(e.to_linear(e.values), float)
        except (KeyError, TypeError, ValueError):
            return None
        if own.size != len(theta) or main not in cls.linear_names:
            return None
        total = own + np.asarray(theta, float)
        k = cls.linear_names.index(main)
        model_value = float(e.values[main])
        if abs(total[k]) <= 0.05 * abs(own[k]):
            value = None       # the log cancels the model's own effect (linear null is 0)
        elif cls.linear_problem(joint, total) is None:
            value = float(cls.from_linear(joint, total).values[main])
        else:
            return None
        return {"effect": e.label, "parameter": main, "model_value": model_value,
                "value": value}
    return None


def _title(name):
    return EFFECTS[name].title


def identifiability_note(fitted) -> str:
    """Why ``fitted`` (a FittedEffect not identifiable) is ambiguous and how to fix it."""
    cls = type(fitted.effect)
    others = {c.split("@")[0] for c in fitted.confused_with}
    fixes = [cf.fix for cf in cls.confusions if cf.other in others]
    fix = fixes[0] if fixes else "excite it differently"
    return (f"{fitted.effect.label} explains the residual, but this log cannot tell it from "
            f"{', '.join(fitted.confused_with)}: excite the joint differently (e.g. {fix}) "
            "to tell them apart")


def bandwidth_note(residual, residual_lowpass, gain) -> str | None:
    """A note when the part of the residual above its own bandwidth is a large share of it.

    The momentum observer's residual follows the model error up to ``K / 2 pi`` Hz; above
    that it carries the sensors' noise and vibration, which no model effect explains and
    which hides the model error.  A lower gain ``K`` narrows that band.

    Parameters
    ----------
    residual, residual_lowpass : (n, nv) array, N m
        The residual and its part below ``K / 2 pi`` Hz.
    gain : float, 1/s

    Returns
    -------
    str or None
        None when the part above the bandwidth is below ``BANDWIDTH_SHARE`` of the root
        of summed squares of the per-joint RMS.
    """
    total = float(np.linalg.norm(np.sqrt(np.mean(residual**2, axis=0))))
    high = float(np.linalg.norm(np.sqrt(np.mean((residual - residual_lowpass) ** 2, axis=0))))
    if not total > 0 or high < BANDWIDTH_SHARE * total:
        return None
    return (f"{high:.3g} N m of the residual's {total:.3g} N m RMS (root of summed squares "
            f"over the joints, {100 * high / total:.0f} %) is above its bandwidth "
            f"K / 2 pi = {gain / (2 * np.pi):.3g} Hz: noise or vibration that no effect "
            f"explains; a lower --gain (now {gain:g}/s) shows the model error more clearly")


def remaining_residual(t, logs, splits, residual_before, residual_after, joints, K,
                       floor=None) -> list:
    """Joints where an in-band residual well above the measurement noise remains.

    Well above: three times the noise (measured above the band, scaled to it), a twentieth
    of the residual before (``residual_before``: the URDF's, when the model has effects, so
    a correct model's small residual is not measured against itself), and ``floor``.

    Parameters
    ----------
    t : (n,) array, s
        Time of the logs joined end to end.
    logs : list of RobotLog
    splits : list of (start, stop)
        Sample ranges of each log in the stacked arrays.
    residual_before, residual_after : (n, nv) arrays, N m
    joints : list of str
    K : (nv,) array, 1/s
    floor : (nv,) array, N m, optional
        Per joint, the smallest residual worth a note (the torque resolution the diagnosis
        can claim: a share of the joint's torque range).
    """
    def lp(x):
        return np.concatenate([zero_phase_lowpass(lg.t, x[a:b], K)
                               for lg, (a, b) in zip(logs, splits)], axis=0)

    fs = (len(t) - 1) / (t[-1] - t[0])
    r = residual_after
    low = lp(r)
    fc = float(np.min(K)) / (2 * np.pi)
    noise = np.sqrt(np.mean((r - low) ** 2, axis=0)) * np.sqrt(min(1.0, fc / (0.5 * fs)))
    band = np.sqrt(np.mean(low**2, axis=0))
    before = np.sqrt(np.mean(lp(residual_before) ** 2, axis=0))
    floor = np.zeros(len(joints)) if floor is None else np.asarray(floor, float)
    return [j for j, b, nz, b0, f in zip(joints, band, noise, before, floor)
            if b > 3 * nz and b > 0.05 * b0 and b > max(f, 1e-9)]


def last_body_notes(robot, candidates, fitted) -> list:
    """A payload and a correction of the last link's inertia are the same ten parameters of
    one body: joint torques cannot tell them apart.  Say so when both were candidates, and
    which was kept: a payload adds a positive mass; a body that must lose mass (a URDF that
    carries a hand the robot lacks) is a link correction, never a negative payload."""
    if "payload" not in candidates or "link_inertia" not in candidates:
        return []
    last = robot.joint_names[-1]
    kept = [f for f in fitted if f.effect.name == "payload" or
            (f.effect.name == "link_inertia" and f.effect.joint == last)]
    if not kept:
        return []
    f = kept[0]
    why = ("a positive mass added at the flange" if f.effect.name == "payload" else
           "the last body's own parameters corrected, within what a physical body allows")
    return [f"payload and link_inertia@{last} are confounded (both are the ten inertial "
            f"parameters of the last body; joint torques cannot tell a carried load from an "
            f"error of the URDF's last link): kept {f.effect.label}, {why}"]


#: A given value fits the log when within this many SDs of the estimate, or within
#: ``CHECK_RELATIVE`` of it (relative to the larger of the two, for lengths at least
#: ``CHECK_LENGTH`` m): resolution, not significance, decides for well-determined values.
CHECK_SDS = 3.0
CHECK_RELATIVE = 0.05
CHECK_LENGTH = 0.005


def _fits(given, est, sd) -> bool:
    g, x = np.atleast_1d(np.asarray(given, float)), np.atleast_1d(np.asarray(est, float))
    s = np.broadcast_to(np.atleast_1d(np.asarray(sd, float)), x.shape) if sd is not None \
        else np.zeros_like(x)
    s = np.where(np.isfinite(s), s, np.inf)
    tol = np.maximum(CHECK_SDS * s, np.maximum(CHECK_RELATIVE * np.maximum(abs(g), abs(x)),
                                               CHECK_LENGTH if g.size == 3 else 0.0))
    return bool(np.all(np.abs(g - x) <= tol))


def _vals(params) -> str:
    out = []
    for k, v in params.items():
        if isinstance(v, list):
            out.append(f"{k}=[{', '.join(f'{x:.3g}' for x in v)}]")
        else:
            out.append(f"{k}={v:.4g}")
    return ", ".join(out)


def check_of(given, fitted) -> dict:
    """What the log says of an effect the user gave (``--add``): its estimate beside the
    given values, and whether they fit (each reported parameter within ``CHECK_SDS``
    standard deviations or ``CHECK_RELATIVE`` of the estimate)."""
    gv = given.reported_parameters()
    out = {"effect": given.name, "joints": given.joints, "given": gv}
    if fitted is None:
        out.update(estimated=None, sd=None, fits=None, note=(
            f"the added {given.label} ({_vals(gv)}) is not supported by this log (its "
            "estimate is not significant or leaves its domain): it is not in the model "
            "file"))
        return out
    ev = fitted.effect.reported_parameters()
    sd = {k: fitted.std.get(k) for k in ev}
    ok = all(_fits(gv[k], ev[k], sd.get(k)) for k in gv if k in ev)
    out.update(estimated=ev, sd={k: v for k, v in sd.items() if v is not None}, fits=ok)
    if ok:
        out["note"] = (f"the added {given.label} ({_vals(gv)}) fits this log: estimated "
                       f"{_vals(ev)}")
    else:
        out["note"] = (f"the added {given.label} ({_vals(gv)}) does not fit this log: "
                       f"estimated {_vals(ev)}; the model file holds the estimate")
    return out
