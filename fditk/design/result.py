"""The result of an excitation design: the motion, how it compares with a plain multi-sine,
and what the report and ``traj.csv`` show."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.design.fourier import FourierTrajectory
from fditk.result import Result, report_folder

__all__ = ["ExcitationResult"]


@dataclass
class ExcitationResult(Result):
    """A designed excitation and how it compares with a plain multi-sine.

    Attributes
    ----------
    robot : str
    joints : list of str
    effects : list of str
        Effect labels designed for.
    pairs : list of dict
        ``{"effects": [a, b], "weight"}``: pairs weighted in the criterion.
    trajectory, baseline : FourierTrajectory
        The design and the plain multi-sine of the same limits.
    criterion, baseline_criterion : dict
        :meth:`InformationModel.metrics` of each on the output samples, with
        ``objective`` (the optimised ``J``).
    t : (n,) array, s
    q, dq, ddq, tau : (n, nv) arrays
        The designed motion on the output grid and the model's torque for it [N m].
    limits : dict
        The limits kept (:func:`joint_limits`) and ``utilisation`` (largest share of each
        raw URDF limit used, per joint).
    regressors : (m, nv, k) array
        Effect torques per unit of their coordinates at ``t_regressors`` (for plots).
    t_regressors : (m,) array, s
    columns : list of str
        Label of each regressor column.
    solver : dict
        Ipopt's status, iterations and time.
    """

    robot: str
    joints: list
    effects: list
    pairs: list
    trajectory: FourierTrajectory
    baseline: FourierTrajectory
    criterion: dict
    baseline_criterion: dict
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    limits: dict
    regressors: np.ndarray
    t_regressors: np.ndarray
    columns: list
    baseline_regressors: np.ndarray | None = None
    notes: list = field(default_factory=list)
    solver: dict = field(default_factory=dict)

    def log_columns(self) -> dict:
        """Columns of ``traj.csv``: ``t, q_<joint>, dq_<joint>, ddq_<joint>``."""
        cols = {"t": self.t}
        for kind, arr in (("q", self.q), ("dq", self.dq), ("ddq", self.ddq)):
            for i, j in enumerate(self.joints):
                cols[f"{kind}_{j}"] = arr[:, i]
        return cols

    def save(self, path, *, force=True):
        """Write ``traj.csv`` (``t, q_*, dq_*, ddq_*``)."""
        from fditk.io.files import write_csv

        return write_csv(path, self.log_columns(), 12, force=force)

    def to_dict(self) -> dict:
        """The JSON of ``fditk excite`` (strict: no NaN)."""
        from fditk.io.files import jsonable

        def lim(a):
            return [None if not np.isfinite(x) else float(x) for x in a]

        return jsonable({
            "robot": self.robot, "joints": list(self.joints), "effects": list(self.effects),
            "pairs": [dict(p) for p in self.pairs],
            "duration_s": float(self.trajectory.duration),
            "samples": int(len(self.t)),
            "criterion": self.criterion, "baseline_criterion": self.baseline_criterion,
            "improvement": {
                "log_det_correlation": self.criterion["log_det_correlation"]
                - self.baseline_criterion["log_det_correlation"],
                "condition_number_ratio": self.baseline_criterion["condition_number"]
                / self.criterion["condition_number"]},
            "trajectory": self.trajectory.to_dict(), "baseline": self.baseline.to_dict(),
            "limits": {"lower": lim(self.limits["lower"]), "upper": lim(self.limits["upper"]),
                       "velocity": lim(self.limits["velocity"]),
                       "effort": lim(self.limits["effort"]), "margin": self.limits["margin"],
                       "utilisation": self.limits["utilisation"]},
            "notes": list(self.notes), "solver": dict(self.solver)})

    def summary(self) -> str:
        """What ``fditk excite`` prints: the criterion of the design against the multi-sine,
        the share of each limit used."""
        c, b = self.criterion, self.baseline_criterion
        lines = [f"robot {self.robot}: excitation of {', '.join(self.effects)} over "
                 f"{self.trajectory.duration:g} s ({self.trajectory.harmonics} harmonics of "
                 f"{self.trajectory.base_frequency:g} Hz), solver {self.solver.get('status')}"
                 f" in {self.solver.get('iterations')} iterations",
                 f"{'criterion':44s} {'multi-sine':>11s} {'designed':>11s}",
                 f"{'log det (correlation of regressors)':44s} {b['log_det_correlation']:11.3f} "
                 f"{c['log_det_correlation']:11.3f}",
                 f"{'condition number':44s} {b['condition_number']:11.4g} "
                 f"{c['condition_number']:11.4g}"]
        for pb, pc in zip(b["pairs"], c["pairs"]):
            name = "cos " + " / ".join(pc["effects"])
            lines.append(f"{name:44s} {pb['cosine']:11.4f} {pc['cosine']:11.4f}")
        lines.append("largest share of each URDF limit used (position, velocity, effort):")
        for j in self.joints:
            u = self.limits["utilisation"][j]
            lines.append(f"  {j:28s} " + "  ".join(
                "-" if u[k] is None else f"{100 * u[k]:5.1f} %" for k in
                ("position", "velocity", "effort")))
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)

    def plot(self, ax=None) -> list:
        """The designed motion: :meth:`plot_trajectory` (``ax``: three Axes, for ``q``,
        ``dq`` and the model's ``tau``; default a new figure); returns the lines."""
        return self.plot_trajectory(ax)

    def report(self, folder, *, force: bool = False, command: str | None = None) -> Path:
        """Write ``trajectory.png``, ``regressors.png`` and ``index.html`` into ``folder``
        (:func:`~fditk.design.report.write_report`; ``folder`` and ``force`` as in
        :meth:`fditk.result.Result.report`), with the ``command`` that made the design
        at the top."""
        from fditk.design.report import write_report

        return write_report(self, report_folder(folder, force), command=command)

    def plot_trajectory(self, axes=None):
        """q, dq and tau of the design over time (one axis each); returns the lines."""
        if axes is None:
            import matplotlib.pyplot as plt
            _, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        lines = []
        for ax, arr, lab in zip(axes, (self.q, self.dq, self.tau),
                                ("q [rad]", "dq [rad/s]", "tau (model) [N m]")):
            for i, j in enumerate(self.joints):
                lines += ax.plot(self.t, arr[:, i], lw=1, label=j)
            ax.set_ylabel(lab)
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize="x-small", ncol=min(4, len(self.joints)))
        axes[-1].set_xlabel("t [s]")
        return lines

    def plot_regressors(self, axes=None):
        """Each effect's regressor on its joint (normalised), design vs multi-sine."""
        n = len(self.columns)
        if axes is None:
            import matplotlib.pyplot as plt
            _, axes = plt.subplots(n, 1, figsize=(9, 1.6 * n + 1), sharex=True, squeeze=False)
            axes = axes[:, 0]
        lines = []
        for k, (ax, lab) in enumerate(zip(axes, self.columns)):
            i = self._column_joint(k)
            for Y, style, name in ((self.baseline_regressors, ":", "multi-sine"),
                                   (self.regressors, "-", "designed")):
                if Y is None:
                    continue
                y = Y[:, i, k]
                s = np.max(np.abs(y)) or 1.0
                lines += ax.plot(self.t_regressors, y / s, style, lw=1, label=name)
            name = lab.replace("@", "\n@") if "@" in lab else f"{lab}\n(on {self.joints[i]})"
            ax.set_ylabel(name, fontsize="x-small")
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize="x-small")
        axes[-1].set_xlabel("t [s]")
        return lines

    def _column_joint(self, k):
        Y = self.regressors
        return int(np.argmax(np.sqrt(np.mean(Y[:, :, k] ** 2, axis=0))))
