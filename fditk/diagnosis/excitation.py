"""What a log can show, decided before fitting: per joint whether it moves, reverses and
carries a varying torque, and per candidate effect whether the log excites it.

A joint *moves* when its position or velocity varies beyond its own measurement noise
(and beyond a floor: 1e-3 rad, ``3 V_SCALE`` rad/s); its torque is *zero* when the
column stays within 1e-6 N m of 0 (a missing or dead sensor: a column of noise about zero
is a small torque, not a missing one); it *varies* when it changes beyond its noise.
The noise of a signal is estimated from its second differences (robust MAD): a smooth
motion hardly changes them, white noise of standard deviation ``sigma`` gives them
``sigma sqrt(6)``.

An effect is excited when its declared conditions (:attr:`Effect.excited_by
<fditk.model.effect_base.Effect.excited_by>`) hold on its joints, and every joint it
acts on has a measured (non-zero) torque: a joint whose torque column is zero carries no
information about its dynamics, whatever the residual shows.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from fditk._validation import robust_sd
from fditk.errors import DiagnosisError
from fditk.model.effect_base import MOVES, TORQUE_VARIES, V_SCALE

__all__ = ["DiagnosisError", "JointExcitation", "joint_excitation", "check_excited",
           "unexcited_reason", "unexcited_notes", "signal_noise"]

#: A signal varies when its range exceeds this many noise standard deviations (the range of
#: 10^5 samples of white noise is about 9 of them).
NOISE_RANGE = 12.0
#: Floors on the variation that counts as motion: position [rad or m], velocity [rad/s].
Q_FLOOR = 1e-3
DQ_FLOOR = 3 * V_SCALE
#: Torque floor [N m or N]: below it a torque column is zero (or does not vary).
TAU_FLOOR = 1e-6




def signal_noise(x) -> np.ndarray:
    """Noise standard deviation per column from second differences (robust), ``(k,)``."""
    x = np.asarray(x, float)
    if x.shape[0] < 4:
        return np.zeros(x.shape[1:])
    return robust_sd(np.diff(x, 2, axis=0)) / np.sqrt(6.0)


def _varies(x, floor):
    return np.ptp(x, axis=0) > NOISE_RANGE * signal_noise(x) + floor


@dataclass
class JointExcitation:
    """What one joint's signals show in a log (or several logs together).

    Attributes
    ----------
    joint : str
    moves : bool
        Position or velocity varies beyond its noise.
    reverses : bool
        The velocity takes both signs (each on at least 1 % of the samples).
    torque_zero : bool
        The torque column is zero throughout (within 1e-6: a missing or dead sensor).
    torque_varies : bool
        The torque changes beyond its noise.
    """

    joint: str
    moves: bool
    reverses: bool
    torque_zero: bool
    torque_varies: bool

    def to_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if k != "joint"}


def joint_excitation(logs, joints) -> list:
    """Per joint, what the logs show (a condition holds if it holds in any log; the
    torque is zero only if it is zero in every log).

    Parameters
    ----------
    logs : list of RobotLog
        Columns ordered by ``joints``.
    joints : list of str

    Returns
    -------
    list of JointExcitation
    """
    moves = np.zeros(len(joints), bool)
    varies = np.zeros(len(joints), bool)
    zero = np.ones(len(joints), bool)
    pos = np.zeros(len(joints))
    neg = np.zeros(len(joints))
    n = 0
    for lg in logs:
        moves |= _varies(lg.q, Q_FLOOR) | _varies(lg.dq, DQ_FLOOR)
        varies |= _varies(lg.tau, TAU_FLOOR)
        zero &= np.max(np.abs(lg.tau), axis=0) <= TAU_FLOOR
        pos += np.sum(lg.dq > 3 * V_SCALE, axis=0)
        neg += np.sum(lg.dq < -3 * V_SCALE, axis=0)
        n += lg.n_samples
    rev = np.minimum(pos, neg) >= 0.01 * max(n, 1)
    return [JointExcitation(j, bool(m), bool(r and m), bool(z), bool(v and not z))
            for j, m, r, z, v in zip(joints, moves, rev, zero, varies)]


def check_excited(exc, path) -> None:
    """Refuse logs from which nothing can be claimed: no joint moves, or every torque is zero.

    Raises
    ------
    DiagnosisError
    """
    if all(e.torque_zero for e in exc):
        raise DiagnosisError(
            f"{path}: every torque column is zero (tau_{', tau_'.join(e.joint for e in exc)}): "
            "the log does not excite the robot's dynamics and nothing can be claimed about "
            "any effect; record the measured or commanded joint torques")
    if not any(e.moves for e in exc):
        raise DiagnosisError(
            f"{path}: no joint moves (positions and velocities stay within their noise): the "
            "log does not excite friction, inertia, payload or gain and nothing can be "
            "claimed about any effect; diagnose a log in which the joints move (and reverse)")


def unexcited_reason(cand, exc) -> str | None:
    """Why the log does not excite candidate ``cand`` (None when it does).

    Parameters
    ----------
    cand : Candidate
    exc : list of JointExcitation
        Indexed like the robot's joints.
    """
    on = [exc[i] for i in cand.joints_idx]
    dead = [e.joint for e in on if e.torque_zero]
    if dead:
        return (f"the torque of {', '.join(dead)} is zero throughout (a missing or dead "
                "sensor)")
    needs = getattr(cand.cls, "excited_by", (MOVES,))
    if MOVES in needs and not any(e.moves for e in on):
        which = on[0].joint if len(on) == 1 else "any of " + ", ".join(e.joint for e in on)
        return f"{which} does not move (position and velocity stay within their noise)"
    if TORQUE_VARIES in needs and not any(e.torque_varies for e in on):
        return (f"the torque of {', '.join(e.joint for e in on)} does not vary beyond its "
                "noise")
    return None


def unexcited_notes(unexcited) -> list:
    """One note per reason: ``the log does not excite ...: nothing can be claimed about ...``.

    Parameters
    ----------
    unexcited : list of dict
        ``{"effect", "joint", "reason"}`` entries.
    """
    by_reason = {}
    for u in unexcited:
        by_reason.setdefault(u["reason"], []).append(u["effect"] if u["joint"] is None
                                                     else f"{u['effect']}@{u['joint']}")
    return [f"the log does not excite {', '.join(labels)}: {reason}; nothing can be claimed "
            "about them (none is reported or saved)" for reason, labels in by_reason.items()]
