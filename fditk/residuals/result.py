"""The result of a residual run: numbers, text, JSON, plot and report."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fditk.result import Result, report_folder

__all__ = ["ResidualResult", "residual_report"]


def _num(x):
    """A JSON-safe float: None for NaN or infinity."""
    x = float(x)
    return x if math.isfinite(x) else None


class ResidualResult(Result):
    """Residuals of a log, with what made them (parameters are kept as attributes).

    Parameters
    ----------
    t : (n,) array, s
    r : (n, nv) array, N m (N for prismatic joints)
    joints : list of str
    gain : (nv,) array, 1/s
        Diagonal of ``K``.
    method : {"trapezoid", "euler"}
    robot : str, optional
        Name of the robot model.
    backend : {"c", "casadi"}, optional
        What computed the residual.
    """

    def __init__(self, t, r, joints, gain, method: str = "trapezoid", *,
                 robot: str | None = None, backend: str | None = None):
        self.t = np.asarray(t, float)
        self.r = np.asarray(r, float)
        self.joints = list(joints)
        self.gain = np.broadcast_to(np.asarray(gain, float), (len(self.joints),)).copy()
        self.method = method
        self.robot = robot
        self.backend = backend

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]``, s (0 for an empty log)."""
        return float(self.t[-1] - self.t[0]) if self.n_samples else 0.0

    @property
    def rms(self) -> dict:
        """RMS of each residual over the log, N m (0 for an empty log)."""
        if not self.n_samples:
            return {j: 0.0 for j in self.joints}
        return {j: float(np.sqrt(np.mean(self.r[:, i] ** 2))) for i, j in enumerate(self.joints)}

    @property
    def peak(self) -> dict:
        """Largest absolute residual of each joint, N m (0 for an empty log)."""
        if not self.n_samples:
            return {j: 0.0 for j in self.joints}
        return {j: float(np.max(np.abs(self.r[:, i]))) for i, j in enumerate(self.joints)}

    def columns(self) -> dict:
        """``{"t": t, "r_<joint>": r[:, i], ...}``: the CSV columns of the residual."""
        cols = {"t": self.t}
        cols.update({f"r_{j}": self.r[:, i] for i, j in enumerate(self.joints)})
        return cols

    def _gain_text(self) -> str:
        g = self.gain
        return f"{g[0]:g}" if np.all(g == g[0]) else "[" + ", ".join(f"{v:g}" for v in g) + "]"

    def summary(self) -> str:
        """The text the command line prints: one line of context, then RMS and peak per joint."""
        who = f"robot {self.robot}: " if self.robot else ""
        head = (f"{who}{self.n_samples} samples, {self.duration:.3f} s, gain "
                f"{self._gain_text()} 1/s, method {self.method}")
        if self.backend:
            head += f", backend {self.backend}"
        rms, peak = self.rms, self.peak
        lines = [head, f"{'joint':28s} {'RMS [N m]':>10s} {'peak [N m]':>11s}"]
        lines += [f"{j:28s} {rms[j]:10.4f} {peak[j]:11.4f}" for j in self.joints]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready summary (strict JSON: a non-finite number becomes None).

        Keys: ``robot, joints, samples, duration_s, gain`` (a number when all joints
        share it, else a list), ``method, backend, residual_rms, residual_peak``.
        """
        g = self.gain
        gain = _num(g[0]) if g.size and np.all(g == g[0]) else [_num(v) for v in g]
        return {"robot": self.robot, "joints": list(self.joints), "samples": self.n_samples,
                "duration_s": _num(self.duration), "gain": gain, "method": self.method,
                "backend": self.backend,
                "residual_rms": {j: _num(v) for j, v in self.rms.items()},
                "residual_peak": {j: _num(v) for j, v in self.peak.items()}}

    def plot(self, ax=None, *, joints=None, **kwargs) -> list:
        """Plot the residuals against time; returns the line artists.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            New figure when None.
        joints : sequence of str, optional
            Which joints (default all).
        **kwargs
            Passed to ``ax.plot``.
        """
        if ax is None:
            import matplotlib.pyplot as plt

            _, ax = plt.subplots(figsize=(8, 4))
        names = self.joints if joints is None else list(joints)
        cols = [self.joints.index(j) for j in names]
        lines = ax.plot(self.t, self.r[:, cols], **kwargs)
        for ln, j in zip(lines, names):
            ln.set_label(f"r[{j}]")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("residual [N m]")
        ax.legend(loc="best", fontsize="small")
        ax.grid(True, alpha=0.3)
        return lines

    def report(self, folder, *, force: bool = False, title: str | None = None,
               text: str | None = None) -> Path:
        """Write ``residuals.png`` and ``report.html`` into ``folder``
        (:func:`residual_report`; ``folder`` and ``force`` as in
        :meth:`fditk.result.Result.report`), with ``title`` (default ``"Momentum residual:
        <robot>"``) and a paragraph ``text`` before the table."""
        return residual_report(self, report_folder(folder, force),
                               title or f"Momentum residual: {self.robot or 'robot'}", text)


def residual_report(result: ResidualResult, folder, title: str, text: str | None = None) -> Path:
    """Write ``folder/report.html`` (and ``residuals.png``) for a residual result.

    Parameters
    ----------
    result : ResidualResult
    folder : path
        Created if needed.
    title : str
    text : str, optional
        A paragraph before the table (default: the samples, gain and method).

    Returns
    -------
    Path
        The HTML page.
    """
    from matplotlib.figure import Figure

    from fditk.report import Report

    rep = Report(folder, title)
    rep.text(text or (f"{result.n_samples} samples over {result.duration:.3f} s; K = "
                      f"{result._gain_text()} 1/s ({result.method}). The residual estimates "
                      "the joint torque the model lacks."))
    rms, peak = result.rms, result.peak
    rep.table(["joint", "RMS [N m]", "peak [N m]"], [[j, rms[j], peak[j]] for j in result.joints])
    nv = len(result.joints)
    fig = Figure(figsize=(9, 1.6 * nv + 1))
    axes = fig.subplots(nv, 1, sharex=True, squeeze=False)
    for i, j in enumerate(result.joints):
        ax = axes[i, 0]
        result.plot(ax, joints=[j], lw=0.8)
        ax.set_ylabel(f"r {j}\n[N m]", fontsize="small")
        ax.set_xlabel("")
    axes[-1, 0].set_xlabel("t [s]")
    rep.figure(fig, "residuals", "momentum residual per joint")
    return rep.write()
