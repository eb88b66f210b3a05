"""What a diagnosis says in words: excitation of the joints, effects the log cannot
tell apart, and residual that no candidate explains.  The pairs of look-alike
effects and how to tell them apart come from the effects' ``confusions``."""
from __future__ import annotations

import numpy as np

from fditk.diagnosis.signals import lowpass
from fditk.model.effects import EFFECTS, NEVER_REVERSES, V_SCALE

__all__ = ["excitation_notes", "identifiability_note", "remaining_residual"]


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


def excitation_notes(log, joints, candidates) -> list:
    """Joints that do not move, or never reverse (and what that leaves undetermined)."""
    notes = []
    dq = log.dq
    pairs = _never_reverses_pairs(candidates)
    for i, j in enumerate(joints):
        pos = np.mean(dq[:, i] > 3 * V_SCALE)
        neg = np.mean(dq[:, i] < -3 * V_SCALE)
        if np.ptp(log.q[:, i]) < 1e-3 and np.abs(dq[:, i]).max() < 3 * V_SCALE:
            notes.append(f"joint {j} does not move in this log: its friction, inertia and "
                         "gain cannot be identified")
        elif min(pos, neg) < 0.01:
            way = "positive" if pos > neg else "negative"
            alike = "; ".join(f"{_title(a)} cannot be told from {_title(b)} on it"
                              for a, b in pairs) or "its friction is poorly determined"
            notes.append(f"joint {j} never reverses (velocity {way} throughout): {alike}")
    return notes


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


def remaining_residual(t, logs, splits, residual_before, residual_after, joints, K) -> list:
    """Joints where an in-band residual well above the measurement noise remains.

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
    """
    def lp(x):
        return np.concatenate([lowpass(lg.t, x[a:b], K) for lg, (a, b) in zip(logs, splits)],
                              axis=0)

    fs = (len(t) - 1) / (t[-1] - t[0])
    r = residual_after
    low = lp(r)
    fc = float(np.min(K)) / (2 * np.pi)
    noise = np.sqrt(np.mean((r - low) ** 2, axis=0)) * np.sqrt(min(1.0, fc / (0.5 * fs)))
    band = np.sqrt(np.mean(low**2, axis=0))
    before = np.sqrt(np.mean(lp(residual_before) ** 2, axis=0))
    return [j for j, b, nz, b0 in zip(joints, band, noise, before)
            if b > 3 * nz and b > 0.05 * b0 and b > 1e-9]
