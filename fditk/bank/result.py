"""The bank's verdict on one log (:class:`IsolationResult`) and FI statistics over
test cases (:func:`fi_statistics`)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fditk.errors import BankError
from fditk.result import Result, report_folder, stacked_axes

__all__ = ["IsolationResult", "fi_statistics", "final_stretch_start"]


def final_stretch_start(below_k) -> int:
    """Index of the first sample of the final run of ``True`` in ``below_k`` (n,) bool
    (the last sample when it alone is ``True``; call with ``below_k[-1]`` true)."""
    col = np.asarray(below_k, bool)
    j = len(col) - 1
    while j > 0 and col[j - 1]:
        j -= 1
    return j


@dataclass
class IsolationResult(Result):
    """The bank's verdict on one log.

    Attributes
    ----------
    t : (n,) array, s
    modes : list of str
        Learned modes, then sensor hypotheses.
    signals : (n, K) array
        FI signals ``||e^k||_1`` (normalised, no units; NaN before a full window).
    thresholds : (K,) array
        ``rho^k``, same units as ``signals``.
    below : (n, K) bool
    isolated : (n,) int
        Index of the unique mode below its threshold, -1 when none is unique or the
        window is not full yet.
    decisions : list of dict
        ``{"time": t, "mode": name or None}`` each time ``isolated`` changes (the
        online view: at each sample, the mode that alone is below its threshold).
    path : str
        The log's file.
    rule : callable or None
        ``rule(below_rows) -> indices``: the bank's decision rule (default: the one mode
        below its threshold).
    """

    t: np.ndarray
    modes: list
    signals: np.ndarray
    thresholds: np.ndarray
    below: np.ndarray
    isolated: np.ndarray
    decisions: list
    path: str = ""
    rule: object = None

    def isolated_mode(self):
        """``(mode, t0)`` by the paper's rule at the end of the log: the one mode whose
        FI signal stays at or below its threshold from ``t0`` [s] to the end (other modes
        may dip below for a while after ``t0``); ``(None, None)`` if none or several
        are below at the end (with a nominal mode: a fault needs nominal above)."""
        last = self.below[-1]
        if self.rule is not None:
            k = int(self.rule(last[None, :])[0])
            if k < 0:
                return None, None
        else:
            cand = list(np.flatnonzero(last))
            if len(cand) != 1:
                return None, None
            k = int(cand[0])
        return self.modes[k], float(self.t[final_stretch_start(self.below[:, k])])

    def mode_table(self) -> list:
        """Per mode: ``(mode, threshold, min FI signal or None, share of samples below)``."""
        rows = []
        for k, (m, r) in enumerate(zip(self.modes, self.thresholds)):
            s = self.signals[:, k]
            lo = float(np.nanmin(s)) if np.any(np.isfinite(s)) else None
            rows.append((m, float(r), lo, float(np.mean(self.below[:, k]))))
        return rows

    def to_dict(self) -> dict:
        """The JSON of ``fditk bank isolate``: modes, thresholds, decisions, the
        isolated mode and since when [s], the log."""
        from fditk.io.files import jsonable

        mode, t0 = self.isolated_mode()
        return jsonable({"modes": list(self.modes),
                         "thresholds": {m: float(r) for m, r in zip(self.modes,
                                                                    self.thresholds)},
                         "decisions": [dict(d) for d in self.decisions],
                         "isolated": {"mode": mode, "since": t0},
                         "log": self.path})

    def summary(self) -> str:
        """The decisions and the verdict, as ``fditk bank isolate`` prints them."""
        lines = [f"{'time [s]':>10}  isolated mode"]
        for d in self.decisions:
            lines.append(f"{d['time']:>10.3f}  "
                         f"{d['mode'] if d['mode'] is not None else '(none unique)'}")
        mode, t0 = self.isolated_mode()
        if mode is None:
            lines.append("at the end of the log no mode is isolated (none or several below "
                         "threshold)")
        else:
            lines.append(f"isolated: {mode} (from {t0:.3f} s to the end of the log)")
        return "\n".join(lines)

    def plot(self, ax=None, t_fault=None, true_mode=None) -> list:
        """The FI signals with their thresholds, one panel per mode (the paper's Fig. 5).

        Parameters
        ----------
        ax : sequence of K matplotlib Axes, optional
            One per mode; default: a new figure with K stacked axes.
        t_fault : float, s, optional
            Fault onset, drawn as a dotted line.
        true_mode : str, optional
            Named in the title.

        Returns
        -------
        list of matplotlib artists
        """
        K = len(self.modes)
        axes = stacked_axes(ax, K, height=1.6)
        if len(axes) != K:
            raise BankError(f"ax must be {K} Axes (one per mode: {self.modes}), got "
                            f"{len(axes)}")
        mode, t0 = self.isolated_mode()
        artists = []
        for k, ax in enumerate(axes):
            artists += ax.plot(self.t, self.signals[:, k], lw=1.0, label=r"$\|e^k\|_1$")
            artists.append(ax.axhline(self.thresholds[k], color="r", ls="--", lw=1.0,
                                      label=r"threshold $\rho^k$"))
            ax.set_ylabel(self.modes[k], rotation=0, ha="right", fontsize=8)
            if t_fault is not None:
                artists.append(ax.axvline(t_fault, color="k", ls=":", lw=1.0,
                                          label=f"fault onset {t_fault:.2f} s"))
            if t0 is not None:
                artists.append(ax.axvline(t0, color="g", ls="-.", lw=1.0,
                                          label=f"isolated {mode} at {t0:.2f} s"))
            ax.set_yscale("log")
        axes[0].legend(loc="upper right", fontsize=7, ncol=2)
        title = "FI signals and thresholds"
        if true_mode:
            title += f" (true mode {true_mode})"
        axes[0].set_title(title)
        axes[-1].set_xlabel("t [s]")
        return artists

    def report(self, folder, *, force: bool = False, title: str | None = None,
               description: str | None = None) -> Path:
        """Write ``fi_signals.png`` and ``report.html`` into ``folder``
        (:func:`~fditk.bank.report.isolation_report`; ``folder`` and ``force`` as in
        :meth:`fditk.result.Result.report`), with ``title`` and a ``description`` above
        the figure (e.g. from :meth:`ObserverBank.describe`)."""
        from fditk.bank.report import isolation_report

        return isolation_report(self, report_folder(folder, force), title=title,
                                description=description)


def fi_statistics(results, true_mode, t_fault) -> dict:
    """FI outcome of test cases: rate, times and the failures.

    A case is correctly isolated when ``true_mode`` is the mode isolated at the end of
    the log, no other fault mode was isolated before (``nominal`` before the onset is
    fine), and the isolation starts after the fault; the FI time is ``t0 - t_c`` with
    ``t0`` the start of the final stretch.

    Parameters
    ----------
    results : list of IsolationResult
    true_mode : str or collection of str
        The mode (or the modes) that count as correct.
    t_fault : list of float, s
        Fault onset ``t_c`` of each case.

    Returns
    -------
    dict with ``n``, ``isolated``, ``early`` (a fault isolated before it happened),
    ``times`` (list, s), ``mean``, ``max``, ``sd`` (s, None without enough cases).
    """
    times, early, ok = [], 0, 0
    for res, tc in zip(results, t_fault):
        pre = res.isolated[res.t < tc]
        faults = [k for k, m in enumerate(res.modes) if m != "nominal"]
        if np.isin(pre, faults).any():
            early += 1
            continue
        mode, t0 = res.isolated_mode()
        ok_modes = {true_mode} if isinstance(true_mode, str) else set(true_mode)
        if mode in ok_modes and t0 is not None and t0 >= tc:
            ok += 1
            times.append(t0 - tc)
    times = np.array(times)
    return {"n": len(results), "isolated": ok, "early": early, "times": times.tolist(),
            "mean": float(times.mean()) if times.size else None,
            "max": float(times.max()) if times.size else None,
            "sd": float(times.std(ddof=1)) if times.size > 1 else None}
