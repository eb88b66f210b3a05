"""The isolation report: ``fi_signals.png`` and ``report.html`` from an
:class:`~fditk.bank.result.IsolationResult` (draws what the result holds, computes
nothing else)."""
from __future__ import annotations

from pathlib import Path

__all__ = ["isolation_report"]


def isolation_report(result, folder, title=None, description=None) -> Path:
    """Write the FI signals figure and an HTML page with the decisions and a per-mode table.

    Parameters
    ----------
    result : IsolationResult
    folder : path-like
        Created if needed; ``fi_signals.png`` and ``report.html`` there are replaced.
    title : str, optional
        Default ``"Fault isolation: <log file name>"``.
    description : str, optional
        A paragraph above the figure (e.g. from :meth:`ObserverBank.describe`).

    Returns
    -------
    Path
        The HTML page.
    """
    from matplotlib.figure import Figure

    from fditk.report import Report

    if title is None:
        title = f"Fault isolation: {Path(result.path).name or 'log'}"
    rep = Report(folder, title)
    if description:
        rep.text(description)
    K = len(result.modes)
    fig = Figure(figsize=(9, 1.5 * K + 1))
    axes = fig.subplots(K, 1, sharex=True, squeeze=False)[:, 0]
    result.plot(axes)
    rep.figure(fig, "fi_signals", "FI signals ||e^k||_1 with thresholds rho^k (red); a "
               "mode is isolated while it alone is below its threshold.")
    rep.table(["time [s]", "isolated mode"],
              [(d["time"], d["mode"] or "(none unique)") for d in result.decisions],
              "Decisions (each change of the isolated mode)")
    rep.table(["mode", "threshold", "min FI signal", "share of time below"],
              [(m, r, "-" if lo is None else lo, share)
               for m, r, lo, share in result.mode_table()], "Per mode")
    return rep.write()
