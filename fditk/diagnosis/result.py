"""The result of a diagnosis: effects found with their evidence, the residual before and
after, notes, and what the report shows."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.model.effects import Effect
from fditk.result import Result, artist_list, report_folder

__all__ = ["FittedEffect", "DiagnosisResult"]


def _share(x):
    """A share in [0, 1] (None if undefined)."""
    x = _finite(x)
    return None if x is None else min(max(x, 0.0), 1.0)


def _finite(x):
    """JSON-safe: a non-finite number becomes None (lists element-wise)."""
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass
class FittedEffect:
    """One effect of a diagnosis, with its estimate and evidence.

    Attributes
    ----------
    effect : fditk.effects.Effect
        The effect at its estimated parameters.
    std : dict
        One standard deviation of each fitted parameter (autocorrelation-aware).
    explained_fraction : float
        Share of the model's residual energy over all joints [N m²] that goes when the
        effect is added to the named effects selected before it; the shares of a
        diagnosis sum to what its effects explain together (at most 1).
    significant : bool
    identifiable : bool
        False when the log cannot tell it from the effects in ``confused_with``.
    confused_with : list of str
        Labels (``effect@joint``) of the look-alike effects.
    p_value : float
        Held-out consistency p-value with which it was accepted.
    """

    effect: Effect
    std: dict
    explained_fraction: float
    significant: bool
    identifiable: bool = True
    confused_with: list = field(default_factory=list)
    p_value: float = float("nan")

    @property
    def size(self):
        """The value of the effect's main parameter (what it is reported by)."""
        return self.effect.values[self.effect.main_parameter or self.effect.param_names[0]]

    def to_dict(self) -> dict:
        return {"effect": self.effect.name, "joints": self.effect.joints,
                "parameters": self.effect.public_parameters(),
                "std": {k: _finite(v) for k, v in self.std.items()},
                "explained_fraction": _share(self.explained_fraction),
                "significant": bool(self.significant), "identifiable": bool(self.identifiable),
                "confused_with": list(self.confused_with),
                "p_value": _finite(self.p_value),
                "main_parameter": self.effect.main_parameter,
                "fixed": list(self.effect.fixed_parameters())}


@dataclass
class DiagnosisResult(Result):
    """What :func:`~fditk.diagnosis.diagnose_logs` (or :class:`Diagnosis`) found.

    Attributes
    ----------
    robot : str
    joints : list of str
    samples : int
    duration_s : float, s
    gain : float, 1/s
    method : str
        Residual discretization (``"trapezoid"`` or ``"euler"``).
    before, after : ResidualResult
        Residual of the model, and of the model with the effects found (N m), on the
        logs joined end to end.
    effects : list of FittedEffect
        Significant effects, most explanatory first.
    notes : list of str
    rejected : list of (str, float)
        Candidates not significant and the share each would explain, best first.
    unexplained : list of str
        Joints where a residual well above the noise remains.
    improved_robot : Robot
        The model with every effect found added.
    nominal : ResidualResult or None
        Residual of the model without its own effects (when it has some).
    large_residual : list of dict
        Stretches where the model's residual exceeds twice its RMS.
    diagnostics : dict
        Binned means and cross-correlations of the residual (what the report plots).
    model_text : str
        The model file of ``improved_robot``.
    logs : list of str
    validation : dict or None
        Residual RMS per joint on a held-out log: ``nominal``, ``model``, ``improved``.
    unexcited : list of dict
        Candidate effects the log does not excite (``{"effect", "joint", "reason"}``):
        nothing is claimed about them.
    outside_domain : list of dict
        Fits that would need a parameter outside its domain (``{"candidate", "problem",
        "band", "explained_fraction"}``, ``band`` True for a value the effect allows but
        outside its plausible band): findings, never effects.
    excitation : dict
        Per joint what the log shows: ``moves``, ``reverses``, ``torque_zero``,
        ``torque_varies``.
    torque_rms : dict
        Per joint the RMS of the measured torque [N m] (what relative misfits refer to).
    corrections : list of Effect
        The further corrections of the full identification the model file holds beside
        ``effects`` (empty when the named effects predict the held-out blocks as well).
    model_choice : dict
        What ``improved_robot`` holds and why: ``chosen`` ("named effects" or "full
        identification"), the held-out errors of both, the p-value and the reason.
    gain_choice : dict
        How the residual gain was chosen (``gain``, ``candidates``, ``reason``).
    checked : list of dict
        The effects given to be checked (``--add``): ``effect``, ``joints``, ``given``,
        ``estimated``, ``sd``, ``fits`` (None when the log did not support an estimate)
        and ``note``.
    timings : dict
        Where the diagnosis spent its time: ``{phase: {"wall_s", "cpu_s"}}``
        (:mod:`~fditk.diagnosis.timing`), phases in the order they ran.
    """

    robot: str
    joints: list
    samples: int
    duration_s: float
    gain: float
    method: str
    before: object
    after: object
    effects: list
    notes: list
    rejected: list
    unexplained: list
    improved_robot: object
    nominal: object = None
    large_residual: list = field(default_factory=list)
    diagnostics: dict = field(default_factory=dict)
    model_text: str = ""
    logs: list = field(default_factory=list)
    validation: dict | None = None
    unexcited: list = field(default_factory=list)
    outside_domain: list = field(default_factory=list)
    excitation: dict = field(default_factory=dict)
    torque_rms: dict = field(default_factory=dict)
    corrections: list = field(default_factory=list)
    model_choice: dict = field(default_factory=dict)
    gain_choice: dict = field(default_factory=dict)
    checked: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)

    def misfits(self) -> list:
        """Where the model fails most: per joint ``(joint, rms, relative)``, the residual RMS
        of the model [N m] and its ratio to the joint's measured torque RMS (None without
        one), largest absolute first."""
        out = []
        for j in self.joints:
            a = float(self.before.rms[j])
            t = self.torque_rms.get(j)
            out.append((j, a, a / t if t else None))
        return sorted(out, key=lambda x: -x[1])

    def worst_residual(self, fraction: float = 0.8) -> dict | None:
        """Where the model fails most, in time: the stretches where the model's residual
        reaches ``fraction`` of the peak ``|r|`` of the largest misfit (the joint
        :meth:`misfits` ranks first and the summary names), on any joint.

        Returns
        -------
        dict or None
            ``{"joint", "rms", "level", "fraction", "windows"}`` (``rms`` and ``level`` in
            N m; ``windows`` as :func:`~fditk.diagnosis.signals.worst_windows`); None
            without joints.  What the report's residual figure shades.
        """
        mis = self.misfits()
        if not mis:
            return None
        from fditk.diagnosis.signals import worst_windows

        j, a, _ = mis[0]
        out = worst_windows(self.before.t, self.before.r, self.joints, j, fraction=fraction)
        return {"joint": j, "rms": a, **{k: v for k, v in out.items() if k != "joint"}}

    @property
    def rms_before(self) -> np.ndarray:
        """(nv,) residual RMS of the model per joint, N m."""
        return np.array([self.before.rms[j] for j in self.joints])

    @property
    def rms_after(self) -> np.ndarray:
        """(nv,) residual RMS with the effects found, N m."""
        return np.array([self.after.rms[j] for j in self.joints])

    def to_dict(self) -> dict:
        """The JSON of ``fditk diagnose`` (strict: no NaN)."""
        out = {
            "robot": self.robot,
            "joints": list(self.joints),
            "samples": int(self.samples),
            "duration_s": float(self.duration_s),
            "residual_rms": self.before.rms,
            "effects": [f.to_dict() for f in self.effects],
            "residual_rms_after": self.after.rms,
            "notes": list(self.notes),
            "not_significant": [{"candidate": lab, "explained_fraction": _share(fr)}
                                for lab, fr in self.rejected[:10]],
            "unexcited": [dict(u) for u in self.unexcited],
            "outside_domain": [{k: (_share(v) if k == "explained_fraction" and v is not None
                                    else v) for k, v in o.items() if k != "theta"}
                               for o in self.outside_domain],
            "excitation": {j: dict(e) for j, e in self.excitation.items()},
            "misfits": [{"joint": j, "residual_rms": a, "relative_to_torque_rms": _finite(r)
                         if r is not None else None} for j, a, r in self.misfits()],
            "gain": float(self.gain),
            "method": self.method,
        }
        if len(self.logs) > 1:
            out["logs"] = list(self.logs)
        if self.nominal is not None:
            out["residual_rms_nominal"] = self.nominal.rms
        if self.validation is not None:
            v = self.validation
            out["validation"] = {"log": v["log"], "residual_rms_nominal": v["nominal"],
                                 "residual_rms_model": v["model"],
                                 "residual_rms_after": v["improved"]}
        out["model_corrections"] = [{"effect": e.name, "joints": e.joints,
                                     "parameters": e.public_parameters()}
                                    for e in self.corrections]
        out["saved_model"] = dict(self.model_choice)
        out["checked"] = [dict(c) for c in self.checked]
        if self.gain_choice:
            out["gain_choice"] = dict(self.gain_choice)
        out["large_residual"] = list(self.large_residual)
        worst = self.worst_residual()
        if worst is not None:
            worst.update(rms=_finite(worst["rms"]), level=_finite(worst["level"]))
        out["worst_residual"] = worst
        return out

    def summary(self) -> str:
        """The text ``fditk diagnose`` prints."""
        lines = [f"robot {self.robot}: {self.samples} samples, {self.duration_s:.2f} s"]
        if self.effects:
            lines.append("missing effects, most explanatory first:")
            for f in self.effects:
                pars = ", ".join(_fmt_param(k, v, f.std.get(k))
                                 for k, v in f.effect.reported_parameters().items())
                flag = "" if f.identifiable else "  (NOT identifiable: or " + \
                    ", ".join(f.confused_with) + ")"
                lines.append(f"  {f.effect.label:40s} {pars:40s} explains "
                             f"{100 * f.explained_fraction:5.1f} %{flag}")
            lines.append("  (explains: the share of the residual energy over all joints that "
                         "goes when the effect is added to those selected before it; the "
                         "shares sum to what the effects explain together)")
        if self.corrections:
            kinds = {}
            for e in self.corrections:
                kinds.setdefault(e.title, []).append(e.joint or "robot")
            lines.append("the model file also holds the full identification's further "
                         "corrections (" + "; ".join(f"{t} on {len(js)}"
                                                     f" {'joint' if len(js) == 1 else 'joints'}"
                                                     for t, js in kinds.items()) + ")")
        if self.model_choice.get("reason"):
            lines.append(f"model file: {self.model_choice['reason']}")
        if self.gain_choice.get("reason"):
            lines.append(f"residual gain: {self.gain_choice['reason']}")
        for note in self.notes:
            lines.append(f"note: {note}")
        mis = self.misfits()
        if mis:
            j, a, _ = mis[0]
            rel = [m for m in mis if m[2] is not None]
            text = f"where the model fails most: {j} ({a:.3g} N m residual RMS)"
            if rel:
                jr, _, r = max(rel, key=lambda m: m[2])
                text += f"; relative to its torque, {jr} ({100 * r:.3g} % of its torque RMS)"
            lines.append(text)
        if self.nominal is not None:
            # the model has effects (a re-run with a model file): URDF -> model -> now
            lines.append(f"{'joint':28s} {'URDF':>9s} {'RMS before':>11s} {'RMS after':>10s}"
                         "  [N m]  (URDF alone; the model given; with the effects found)")
            for jn, a, b in zip(self.joints, self.rms_before, self.rms_after):
                lines.append(f"{jn:28s} {self.nominal.rms[jn]:9.4f} {a:11.4f} {b:10.4f}")
        else:
            lines.append(f"{'joint':28s} {'RMS before':>11s} {'RMS after':>10s}  [N m]")
            for jn, a, b in zip(self.joints, self.rms_before, self.rms_after):
                lines.append(f"{jn:28s} {a:11.4f} {b:10.4f}")
        if self.validation is not None:
            v = self.validation
            lines.append(f"validation on {v['log']} (not used for fitting), residual RMS [N m]:")
            lines.append(f"{'joint':28s} {'nominal':>9s} {'with effects found':>19s}")
            for j in self.joints:
                lines.append(f"{j:28s} {v['nominal'][j]:9.4f} {v['improved'][j]:19.4f}")
        return "\n".join(lines)

    def plot(self, ax=None) -> list:
        """Residual RMS per joint before and after adding the effects, on ``ax`` (default:
        a new figure); returns the bars, the model's per joint, then those with the
        effects found."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(8, 3.5))
        x = np.arange(len(self.joints))
        bars = [ax.bar(x - 0.2, self.rms_before, 0.4, color="tab:red", label="model"),
                ax.bar(x + 0.2, self.rms_after, 0.4, color="tab:blue",
                       label="with the effects found")]
        ax.set_xticks(x, self.joints, rotation=30, ha="right", fontsize="small")
        ax.set_ylabel("residual RMS [N m]")
        ax.legend(fontsize="small")
        ax.grid(True, axis="y", alpha=0.3)
        return artist_list(bars)

    def report(self, folder, *, force: bool = False, command: str | None = None,
               read_options: str = "") -> Path:
        """Write ``model.toml``, the PNG figures and ``report.html`` into ``folder``
        (:func:`~fditk.diagnosis.report.write_report`; ``folder`` and ``force`` as in
        :meth:`fditk.result.Result.report`), with the ``command`` that made the result
        at the top and the ``read_options`` the logs need in the re-run command."""
        from fditk.diagnosis.report import write_report

        return write_report(self, report_folder(folder, force), command=command,
                            read_options=read_options)


def _fmt_param(k, v, s):
    if isinstance(v, list):
        vals = ", ".join(f"{x:.3g}" for x in v)
        return f"{k}=[{vals}]"
    if s is not None and (not np.isfinite(s) or s > 1e3 * max(abs(v), 1e-6)):
        return f"{k}=(not determined by this log)"
    if s is not None and np.isfinite(s):
        return f"{k}={v:.4g}±{s:.2g}"
    return f"{k}={v:.4g}"
