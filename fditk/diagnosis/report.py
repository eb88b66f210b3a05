"""Figures and the HTML report of a diagnosis, drawn from a :class:`DiagnosisResult` only
(the report computes nothing the result does not hold).  The caller picks the
matplotlib backend."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fditk.io.files import write_text
from fditk.report import line_points

__all__ = ["plot_residuals", "plot_binned", "plot_xcorr", "plot_effects", "write_report",
           "rerun_command"]


def plot_residuals(result):
    """Residual per joint: the model's (and the URDF's when the model has effects of its own)
    and with the effects found; shaded where the model fails most
    (:meth:`~fditk.diagnosis.DiagnosisResult.worst_residual`: the stretches where the
    model's residual reaches 80 % of the peak of the largest misfit, on any joint)."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    joints = result.joints
    t = result.before.t
    worst = result.worst_residual()
    nv = len(joints)
    fig, axes = plt.subplots(nv, 1, figsize=(10, 1.7 * nv + 1), sharex=True, squeeze=False)
    for i, j in enumerate(joints):
        ax = axes[i, 0]
        if result.nominal is not None:
            ax.plot(*line_points(t, result.nominal.r[:, i]), lw=0.6, color="0.6",
                    label="URDF alone")
            ax.plot(*line_points(t, result.before.r[:, i]), lw=0.7, color="tab:red",
                    label="this model (the model given)")
        else:
            ax.plot(*line_points(t, result.before.r[:, i]), lw=0.7, color="tab:red",
                    label="this model")
        ax.plot(*line_points(t, result.after.r[:, i]), lw=0.7, color="tab:blue",
                label="with the effects found")
        for w in (worst or {}).get("windows", ()):
            if w["joint"] == j:
                ax.axvspan(w["start_s"], w["end_s"], color="orange", alpha=0.25, lw=0)
        ax.set_ylabel(f"{j}\n[N m]", fontsize="small")
        ax.grid(True, alpha=0.3)
    # above the plots, where they hide no data: the lines in a row, what is shaded below
    ax0 = axes[0, 0]
    handles, labels = ax0.get_legend_handles_labels()
    shaded = bool(worst and worst["windows"])
    row = 0.2 / (ax0.get_position().height * fig.get_figheight())    # a legend row, 0.2 in
    lines = ax0.legend(handles, labels, loc="lower left", ncol=len(handles),
                       bbox_to_anchor=(0.0, 1.0 + (row if shaded else 0.0)),
                       fontsize="x-small", frameon=False, borderaxespad=0.1,
                       title="momentum residual: torque the model cannot explain",
                       title_fontsize="medium", alignment="left")
    if shaded:
        ax0.add_artist(lines)
        lines.set_clip_on(False)            # (unclipped, the layout makes room for it too)
        ax0.legend([Patch(color="orange", alpha=0.25)], [_shaded_text(worst)],
                   loc="lower left", bbox_to_anchor=(0.0, 1.0), fontsize="x-small",
                   frameon=False, borderaxespad=0.1)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def _shaded_text(worst) -> str:
    """What the residual figure shades, in words (from ``result.worst_residual()``)."""
    return (f"shaded: where the model fails most, |r| >= {worst['level']:.3g} N m "
            f"({100 * worst['fraction']:.0f} % of the peak of {worst['joint']}, the largest "
            f"misfit: {worst['rms']:.3g} N m RMS)")


def plot_binned(result):
    """Residual against dq, q and tau per joint (binned means ± SD, from the result)."""
    import matplotlib.pyplot as plt

    joints = result.joints
    bins = result.diagnostics["binned"]
    # the residual before is that of the model given: a model file's (with its own
    # effects) or the bare URDF's
    before_label = "model file" if result.nominal is not None else "URDF"
    nv = len(joints)
    fig, axes = plt.subplots(nv, 3, figsize=(11, 1.9 * nv + 1), squeeze=False)
    for i, j in enumerate(joints):
        for col, (sig, name) in enumerate((("dq", "dq [rad/s]"), ("q", "q [rad]"),
                                           ("tau", "tau [N m]"))):
            ax = axes[i, col]
            for key, colr, lab in (("before", "tab:red", before_label),
                                   ("after", "tab:blue", "refitted (with the effects found)")):
                cms = bins[j][sig][key]
                if cms is None:
                    continue
                c, m, s = cms
                ax.errorbar(c, m, yerr=s, fmt="o-", ms=2.5, lw=0.8, color=colr, label=lab,
                            capsize=0, alpha=0.85)
            ax.axhline(0, color="0.5", lw=0.5)
            ax.grid(True, alpha=0.3)
            if i == nv - 1:
                ax.set_xlabel(name)
            if col == 0:
                ax.set_ylabel(f"{j}\nr [N m]", fontsize="small")
    axes[0, 0].legend(fontsize="small")
    axes[0, 0].set_title("residual vs velocity\n(a step at 0: Coulomb; a slope: viscous)",
                         fontsize="small")
    axes[0, 1].set_title("residual vs position\n(gravity / mass errors)", fontsize="small")
    axes[0, 2].set_title("residual vs torque\n(gain errors)", fontsize="small")
    fig.tight_layout()
    return fig


def plot_xcorr(result):
    """Cross-correlation of the residual with dq, sign(dq), q and tau, with 99 % bounds."""
    import matplotlib.pyplot as plt

    joints = result.joints
    d = result.diagnostics
    lags = d["xcorr_lags_s"]
    bound = d["xcorr_bound"]
    nv = len(joints)
    fig, axes = plt.subplots(nv, 1, figsize=(9, 1.6 * nv + 1), sharex=True, squeeze=False)
    for i, j in enumerate(joints):
        ax = axes[i, 0]
        for name, c in d["xcorr"][j].items():
            ax.plot(lags, c, lw=0.9, label=name)
        ax.axhspan(-bound, bound, color="0.8", alpha=0.6, label="99 % bounds (white)")
        ax.set_ylabel(j, fontsize="small")
        ax.set_ylim(-1, 1)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize="x-small", ncol=5, loc="upper right")
    axes[0, 0].set_title("cross-correlation of the residual with the signals (lag [s])")
    axes[-1, 0].set_xlabel("lag [s]")
    fig.tight_layout()
    return fig


def plot_effects(result):
    """Share of its joints' residual each effect found explains."""
    import matplotlib.pyplot as plt

    fitted = result.effects
    fig, ax = plt.subplots(figsize=(8, 0.4 * max(len(fitted), 1) + 1.2))
    labels = [f.effect.label for f in fitted]
    vals = [100 * f.explained_fraction for f in fitted]
    colors = ["tab:green" if f.identifiable else "tab:orange" for f in fitted]
    ax.barh(labels[::-1], vals[::-1], color=colors[::-1])
    orange = " (orange: not identifiable)" if any(not f.identifiable for f in fitted) else ""
    ax.set_xlabel(f"explained share of its joints' residual [%]{orange}")
    ax.set_xlim(0, 100)
    ax.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    return fig


def write_report(result, folder, *, command: str | None = None,
                 read_options: str = "") -> Path:
    """Write ``model.toml``, PNGs and ``report.html`` of a diagnosis into ``folder``.

    Parameters
    ----------
    result : DiagnosisResult
        From :func:`~fditk.diagnosis.diagnose_logs` (``diagnostics`` and ``model_text``
        filled in).
    folder : path-like
        Created if missing; its files are replaced.
    command : str, optional
        The command line that made it, shown at the top.
    read_options : str
        Command-line options the logs need to be read again (``--columns ...``,
        ``--velocity-from-position``), added to the re-run command.

    Returns
    -------
    Path
        ``report.html``; the model file beside it is ``model.toml``
        (:func:`rerun_command` re-runs the diagnosis with it).
    """
    from fditk.report import Report

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    model_path = folder / "model.toml"
    write_text(model_path, result.model_text)
    rerun = rerun_command(result, model_path, read_options)
    joints = result.joints
    rep = Report(folder, f"Model vs measurement: {result.robot}")
    if command:
        rep.preformatted(command)
    rep.text(f"{result.samples} samples over {result.duration_s:.2f} s. The momentum residual "
             "is the joint torque the model cannot explain; the diagnosis fits a library of "
             "named physical effects to it and keeps those that lower the error on held-out "
             "stretches of the log and pass the significance tests.")
    rep.heading("Verdict")
    if result.effects:
        rows = []
        for f in result.effects:
            pars = "; ".join(f"{k} = {_fmt(v)}" + (f" ± {_fmt(f.std[k])}" if k in f.std and
                                                      not isinstance(v, list) else "")
                             for k, v in f.effect.reported_parameters().items())
            rows.append([f.effect.name, ", ".join(f.effect.joints) or "(robot)", pars,
                         f"{100 * f.explained_fraction:.1f} %",
                         "yes" if f.identifiable else "no: or " + ", ".join(f.confused_with)])
        rep.table(["effect", "joints", "estimate", "explains", "identifiable"], rows,
                  "significant missing effects, most explanatory first")
    if result.corrections:
        rep.table(["further correction", "joints", "estimate"],
                  [[e.name, ", ".join(e.joints) or "(robot)",
                    "; ".join(f"{k} = {_fmt(v)}" for k, v in e.reported_parameters().items())]
                   for e in result.corrections],
                  "the full identification's further corrections the model file holds")
    for key, what in (("model_choice", "Model file"), ("gain_choice", "Residual gain")):
        reason = getattr(result, key, {}).get("reason")
        if reason:
            rep.text(f"{what}: {reason}")
    for c in result.checked:
        rep.text("Checked: " + c["note"])
    for note in result.notes:
        if not any(note == c["note"] for c in result.checked):
            rep.text("Note: " + note)
    rep.heading("Error per joint")
    hdr = ["joint"]
    cols = []
    if result.nominal is not None:
        hdr.append("nominal RMS [N m]")
        cols.append([result.nominal.rms[j] for j in joints])
    hdr += ["this model RMS [N m]", "with effects found RMS [N m]", "after / before"]
    cols += [result.rms_before, result.rms_after,
             result.rms_after / np.maximum(result.rms_before, 1e-300)]
    rep.table(hdr, [[j] + [float(c[i]) for c in cols] for i, j in enumerate(joints)])
    wins = result.large_residual
    rep.heading("Where the model fails")
    mis = result.misfits()
    if mis:
        rep.table(["joint", "residual RMS [N m]", "relative to its torque RMS"],
                  [[j, a, "-" if r is None else f"{100 * r:.3g} %"] for j, a, r in mis],
                  "largest misfits of the model, in absolute and relative terms")
    worst = result.worst_residual()
    cap = ("residual per joint: " + ("the URDF alone (grey), " if result.nominal is not None
                                     else "") +
           "this model (red) and the model with every effect found added (blue)")
    if worst and worst["windows"]:
        cap += "; " + _shaded_text(worst)
    rep.figure(plot_residuals(result), "residuals", cap)
    if worst and worst["windows"]:
        rep.table(["joint", "from [s]", "to [s]", "peak [N m]", "at [s]"],
                  [[w["joint"], w["start_s"], w["end_s"], w["peak"], w["peak_s"]]
                   for w in worst["windows"]],
                  f"the shaded stretches: this model's |r| >= {worst['level']:.3g} N m, "
                  f"largest first")
    if wins:
        rep.table(["joint", "from [s]", "to [s]", "peak [N m]"],
                  [[w["joint"], w["start_s"], w["end_s"], w["peak"]] for w in wins],
                  "stretches where each joint's residual exceeds twice its own RMS "
                  "(relative to the joint: not shaded)")
    rep.figure(plot_binned(result), "binned",
               "how the residual depends on velocity, position and torque")
    rep.figure(plot_xcorr(result), "xcorr", "cross-correlation of the residual with the "
               "signals, with the 99 % bounds of a white residual")
    if result.effects:
        rep.figure(plot_effects(result), "effects", "share of the residual each effect explains")
    if result.rejected:
        rep.table(["candidate (not significant)", "would explain"],
                  [[lab, f"{100 * fr:.2f} %"] for lab, fr in result.rejected[:10]],
                  "best candidates that did not pass")
    rep.heading("Suggested model file")
    rep.preformatted(result.model_text)
    rep.text("Re-run with it:")
    rep.preformatted(rerun)
    return rep.write()


def rerun_command(result, model_path, read_options: str = "") -> str:
    """The command line re-running the diagnosis of ``result``'s logs with the model file
    ``model_path`` (``read_options``: what the logs need to be read, e.g. ``--columns``)."""
    return f"fditk diagnose {' '.join(result.logs)} --model {model_path}" + \
        (f" {read_options}" if read_options else "")


def _fmt(v):
    if isinstance(v, list):
        return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"
    return f"{v:.4g}"
