"""Online FI: the bank's observers one sample at a time, as generated C."""
from __future__ import annotations

import numpy as np

from fditk.bank.inputdyn import OnlineInputFilter
from fditk.bank.observers import generic_step
from fditk.errors import BankError

__all__ = ["OnlineBank"]


class OnlineBank:
    """Online FI: feed samples one by one, get the FI signals and the isolated mode.

    Same numbers as :meth:`ObserverBank.isolate` on the whole log (the same trailing
    trapezoidal window).  The step is the CasADi graph of
    :func:`fditk.bank.observers.generic_step`, compiled to C (``backend="auto"``) or
    run in CasADi's virtual machine (``backend="vm"``), called through
    ``Function.buffer()``.  Uses only the bank's public fitted attributes and
    :meth:`ObserverBank.scaling`, :meth:`ObserverBank.decide`.

    Parameters
    ----------
    bank : ObserverBank
        Fitted, without sensor hypotheses.
    backend : {"auto", "vm"}

    Examples
    --------
    >>> online = bank.online()
    >>> for k in range(n):
    ...     signals, mode = online.step(t[k], y[k], u[k])
    """

    def __init__(self, bank, backend="auto"):
        from fditk.codegen.build import compiled

        if getattr(bank, "model_class_", "rbf") != "rbf" or bank.fi_signal != "sum":
            raise BankError("online bank: only the RBF form with the summed FI signal runs "
                            "one sample at a time (this bank: model_class "
                            f"{getattr(bank, 'model_class_', 'rbf')!r}, fi_signal "
                            f"{bank.fi_signal!r}); isolate whole logs with "
                            "ObserverBank.isolate, or learn with model_class='rbf'",
                            parameter="model_class")
        if bank.hypotheses_:
            raise BankError("online bank: the sensor-fault hypotheses are evaluated by "
                            "ObserverBank.isolate on a log; build the bank without "
                            "sensor_faults for online stepping")
        self.bank = bank
        p, m, K = len(bank.y_names_), len(bank.u_names_), len(bank.modes_)
        f = generic_step(bank.lattice_, p, m, K, bank.gain_)
        if backend != "vm":
            f = compiled([f], "fditk_bank_", warn=True)[0]
        self._f = f
        # weights of all modes side by side (column-major: W_k occupies columns k p..)
        W = np.asfortranarray(np.hstack([bank.weights_[mm] for mm in bank.modes_]))
        self._W_c = np.ascontiguousarray(W.T)   # CasADi reads column-major data
        self._sc = bank.scaling()
        # CasADi is column-major: a (p x K) matrix is this (K, p) C-ordered array
        self._zb = np.zeros((K, p))
        self._yp = np.zeros(p)
        self._up = np.zeros(m)
        self._dt = np.zeros(1)
        self._y = np.zeros(p)
        self._zb_next = np.zeros((K, p))
        self._l1 = np.zeros(K)
        self._inputs = OnlineInputFilter(bank.input_dynamics_)
        self._buf, self._trigger = f.buffer()
        for i, a in enumerate((self._zb, self._yp, self._up, self._dt, self._y, self._W_c,
                               self._sc)):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate((self._zb_next, self._l1)):
            self._buf.set_res(i, memoryview(a))
        self.reset()

    def reset(self) -> None:
        """Forget the past (the next sample starts the observers at the measurement)."""
        self._t = None
        self._t0 = None
        self._ts = []
        self._cs = []
        self._l1_prev = None
        self._big_end = -np.inf
        self.mode = None
        self._inputs.reset()

    def _window_mean(self, t, c):
        """``(c(t) - c(t - T)) / T`` with ``c`` the running integral, interpolated."""
        T = self.bank.T_
        tq = t - T
        ts, cs = self._ts, self._cs
        if tq <= ts[0]:
            c_at = cs[0]
        else:
            j = 0
            while j + 1 < len(ts) and ts[j + 1] < tq:
                j += 1
            w = (tq - ts[j]) / (ts[j + 1] - ts[j])
            c_at = cs[j] + w * (cs[j + 1] - cs[j])
        return (c - c_at) / T

    def _checked(self, t, y, u):
        """``(t, y, u)`` as a float and arrays of the bank's sizes, or a BankError."""
        b = self.bank
        try:
            t = float(t)
            y = np.asarray(y, float).reshape(-1)
            u = np.asarray(u, float).reshape(-1)
        except (TypeError, ValueError):
            raise BankError(f"online bank: the sample (t={t!r}, y={y!r}, u={u!r}) is not "
                            "numbers; refused, the observers keep their state") from None
        for name, arr, names in (("y", y, b.y_names_), ("u", u, b.u_names_)):
            if arr.size != len(names):
                raise BankError(f"online bank: {name} has {arr.size} values at t={t:g} s; "
                                f"the bank takes {len(names)} ({[name + '_' + n for n in names]})")
        if not np.isfinite(t):
            raise BankError(f"online bank: t={t} is not finite; refused, the observers keep "
                            "their state")
        for name, arr, names in (("y", y, b.y_names_), ("u", u, b.u_names_)):
            bad = [f"{name}_{n}" for n, v in zip(names, arr) if not np.isfinite(v)]
            if bad:
                raise BankError(f"online bank: the sample at t={t:g} s has a NaN or infinite "
                                f"value in {bad}; refused, the observers keep their state "
                                "(skip it and feed the next sample)")
        return t, y, u

    def step(self, t, y, u):
        """Feed one sample.

        Parameters
        ----------
        t : float, s
            Strictly after the previous sample's.
        y : (p,) array
            Outputs, physical units.
        u : (m,) array
            Inputs (commands; the bank's input dynamics are applied here).

        Returns
        -------
        signals : (K,) array
            FI signals (NaN before a full window).
        mode : str or None
            The isolated mode (also in ``self.mode``).

        Raises
        ------
        BankError
            A sample that cannot be used: ``y`` or ``u`` of the wrong length or not
            numbers, a NaN or infinite value, or ``t`` not after the previous sample's.
            It is refused *before* any state changes (observers, window, input filter):
            the next valid sample continues as if the refused one had not been fed.
        """
        b = self.bank
        t, y, u = self._checked(t, y, u)
        if self._t is not None and not t > self._t:
            raise BankError(f"online bank: t must increase, got {t} after {self._t}")
        self._y[:] = y
        u = self._inputs.step(t, u)
        if self._t is None:
            self._zb[:] = ((self._y - b.y_center_) / b.y_scale_)[None, :]
            self._yp[:] = y
            self._up[:] = u
            self._dt[0] = 0.0
            self._t0 = t
        else:
            self._dt[0] = t - self._t
            if t - self._t > b.T_ / 2:
                self._big_end = t
        self._trigger()
        self._zb[:] = self._zb_next
        self._yp[:] = y
        self._up[:] = u
        l1 = self._l1.copy()
        c = np.zeros_like(l1) if not self._cs else \
            self._cs[-1] + 0.5 * (l1 + self._l1_prev) * (t - self._t)
        self._l1_prev = l1
        self._ts.append(t)
        self._cs.append(c)
        tq = t - b.T_
        # keep the last sample at or before t - T (needed to interpolate there)
        while len(self._ts) > 2 and self._ts[1] <= tq:
            self._ts.pop(0)
            self._cs.pop(0)
        self._t = t
        K = len(b.modes_)
        if t - self._t0 < b.T_ - 1e-9 or self._big_end > tq:
            sig = np.full(K, np.nan)
        else:
            sig = self._window_mean(t, c)
        below = np.isfinite(sig) & (sig <= b.thresholds_)
        k = int(b.decide(below[None, :])[0]) if t - self._t0 >= b.settle_ - 1e-9 else -1
        self.mode = b.modes_[k] if k >= 0 else None
        return sig, self.mode
