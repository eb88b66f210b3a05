"""The checks of what a user passes, in one place: numbers, ranges, choices; and the two
small statistics every room needs the same way (the robust spread, the start-up mask).

Every check takes the error class of the room that calls it (``error=``: a
:class:`~fditk.errors.FditkError` subclass such as ``DetectionError``), so a caller keeps
raising what it documents.  The message spells the parameter as ``name=value``, says what
it must be and, where one helps, gives a valid value; the error's ``parameters`` field
names the parameter, which is how the command line knows to spell it as its flag
(``--name value``), whatever the wording around it.
"""
from __future__ import annotations

import numpy as np

from fditk.errors import FditkError

__all__ = ["MAD_TO_SD", "STARTUP_TIME_CONSTANTS", "is_real", "in_range", "range_text",
           "check_number", "check_in_range", "check_choice", "robust_sd", "after_startup"]

#: The median absolute deviation of Gaussian noise times this is its standard deviation
#: (``1 / Phi^-1(3/4)``).
MAD_TO_SD = 1.4826
#: Observer start-up excluded from nominal data, in residual time constants ``1/K``
#: (``K/(s + K)`` is 99.3 % settled after five of them).
STARTUP_TIME_CONSTANTS = 5.0


def is_real(value) -> bool:
    """True for a real number (Python or NumPy int/float), False for a bool or anything
    else."""
    return isinstance(value, (int, float, np.integer, np.floating)) and \
        not isinstance(value, (bool, np.bool_))


def in_range(x, low=None, high=None, low_open=False, high_open=False) -> bool:
    """True when every value of ``x`` is finite and within the bounds (``None``: no bound;
    ``low_open`` / ``high_open`` exclude the bound itself)."""
    try:
        a = np.asarray(x, float)
    except (TypeError, ValueError):
        return False
    if a.size == 0 or not np.all(np.isfinite(a)):
        return False
    if low is not None and not np.all(a > low if low_open else a >= low):
        return False
    return high is None or bool(np.all(a < high if high_open else a <= high))


def range_text(low=None, high=None, low_open=False, high_open=False) -> str:
    """An interval as messages write it: ``(0, 1)``, ``[0, inf)``, ``(0, 1]``."""
    lo = "(-inf" if low is None else f"{'(' if low_open else '['}{low:g}"
    hi = "inf)" if high is None else f"{high:g}{')' if high_open else ']'}"
    return f"{lo}, {hi}"


def check_number(name: str, value, *, error: type[FditkError], low=None, high=None,
                 low_open=False, high_open=False, what: str = "", example=None) -> float:
    """``value`` as a float, or ``error`` naming ``name=value``, the range and an example.

    Parameters
    ----------
    name : str
        The parameter's name (the CLI spells ``name=value`` as its flag).
    value : number
    error : FditkError subclass
        What to raise.
    low, high : float, optional
        Bounds; ``low_open`` / ``high_open`` exclude them.
    what : str
        What the parameter is, for the message.
    example : optional
        A valid value, for the message.
    """
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = None
    if x is None or not in_range(x, low, high, low_open, high_open):
        lo = "" if low is None else f"{'>' if low_open else '>='} {low:g}"
        hi = "" if high is None else f"{'<' if high_open else '<='} {high:g}"
        rng = " and ".join(s for s in (lo, hi) if s)
        raise error(f"{name}={value}: must be a finite number{' ' + rng if rng else ''}"
                    + (f" ({what})" if what else "")
                    + (f"; e.g. {name}={example}" if example is not None else ""),
                    parameter=name)
    return x


def check_in_range(name: str, value, *, error: type[FditkError], low=None, high=None,
                   low_open=False, high_open=False, integer=False, rng: str | None = None):
    """``value`` when it is a real number (an integer if ``integer``) within the bounds,
    else ``error``: ``name=value is outside its range RNG`` (``rng`` defaults to the
    interval, e.g. ``(0, 1)``; give it to say more, e.g. ``(an integer >= 3)``), or
    ``name=value is not a number``."""
    if not is_real(value):
        raise error(f"{name}={value!r} is not a number", parameter=name)
    ok = in_range(value, low, high, low_open, high_open) and \
        (not integer or float(value).is_integer())
    if not ok:
        raise error(f"{name}={value!r} is outside its range "
                    f"{rng or range_text(low, high, low_open, high_open)}", parameter=name)
    return value


def check_choice(name: str, value, choices, *, error: type[FditkError], message=None):
    """``value`` when it is one of ``choices``, else ``error``:
    ``name=value is not one of 'a', 'b'`` (or ``message``, spelled ``name=value`` too)."""
    if value in tuple(choices):
        return value
    raise error(message or f"{name}={value!r} is not one of "
                + ", ".join(repr(c) for c in choices), parameter=name)


def robust_sd(x, axis=0):
    """The standard deviation of Gaussian noise, estimated robustly along ``axis``:
    ``1.4826 * median(|x - median(x)|)`` (a float for 1-D ``x``)."""
    x = np.asarray(x, float)
    med = np.median(x, axis=axis, keepdims=True)
    return MAD_TO_SD * np.median(np.abs(x - med), axis=axis)


def after_startup(t, startup) -> np.ndarray:
    """``(n,)`` bool: the samples of ``t`` [s] at or after the observer's start-up, the
    first ``startup`` seconds (``STARTUP_TIME_CONSTANTS / min(K)``; 0 or None: none)."""
    t = np.asarray(t, float)
    if t.size == 0:
        return np.zeros(0, bool)
    return t >= t[0] + (startup or 0.0) - 1e-12

