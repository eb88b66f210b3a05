"""Figures and the HTML report of a diagnosis (compute in :mod:`fditk.diagnosis`, plot here)."""
from __future__ import annotations

import numpy as np

from fditk.diagnosis.core import binned, cross_correlation

__all__ = ["large_windows", "plot_residuals", "plot_binned", "plot_xcorr", "plot_effects",
           "write_report"]


def large_windows(t, r, joints, factor=2.0, min_len=0.05, top=3):
    """Time windows where ``|r|`` exceeds ``factor`` times its RMS, largest peaks first."""
    out = []
    for i, j in enumerate(joints):
        x = np.abs(r[:, i])
        thr = factor * np.sqrt(np.mean(x**2))
        if thr == 0:
            continue
        on = x > thr
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        wins = []
        for a, b in zip(edges[::2], edges[1::2]):
            if t[b - 1] - t[a] >= min_len:
                wins.append({"joint": j, "start_s": float(t[a]), "end_s": float(t[b - 1]),
                             "peak": float(r[a:b, i][np.argmax(x[a:b])])})
        wins.sort(key=lambda w: -abs(w["peak"]))
        out += wins[:top]
    return out


def plot_residuals(t, before, after, joints, label_before="nominal model",
                   label_after="with the effects found", windows=()):
    import matplotlib.pyplot as plt

    nv = len(joints)
    fig, axes = plt.subplots(nv, 1, figsize=(10, 1.7 * nv + 1), sharex=True, squeeze=False)
    for i, j in enumerate(joints):
        ax = axes[i, 0]
        ax.plot(t, before[:, i], lw=0.7, color="tab:red", label=label_before)
        if after is not None:
            ax.plot(t, after[:, i], lw=0.7, color="tab:blue", label=label_after)
        for w in windows:
            if w["joint"] == j:
                ax.axvspan(w["start_s"], w["end_s"], color="orange", alpha=0.2)
        ax.set_ylabel(f"{j}\n[N m]", fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize="small")
    axes[0, 0].set_title("momentum residual: torque the model cannot explain "
                         "(shaded: where it is largest)")
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def plot_binned(log, before, after, joints):
    """Residual against dq, q and tau per joint (binned means ± SD)."""
    import matplotlib.pyplot as plt

    nv = len(joints)
    fig, axes = plt.subplots(nv, 3, figsize=(11, 1.9 * nv + 1), squeeze=False)
    for i, j in enumerate(joints):
        for col, (x, name) in enumerate(((log.dq[:, i], "dq [rad/s]"), (log.q[:, i], "q [rad]"),
                                         (log.tau[:, i], "tau [N m]"))):
            ax = axes[i, col]
            for r, colr, lab in ((before, "tab:red", "nominal"), (after, "tab:blue", "after")):
                if r is None:
                    continue
                c, m, s = binned(x, r[:, i])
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


def plot_xcorr(log, r, joints, max_lag_s=0.5):
    """Cross-correlation of the residual with dq, sign(dq), q and tau, with 99 % bounds."""
    import matplotlib.pyplot as plt

    nv = len(joints)
    n = log.n_samples
    dt = log.duration / max(n - 1, 1)
    L = max(1, int(max_lag_s / dt))
    stride = max(1, L // 50)
    fig, axes = plt.subplots(nv, 1, figsize=(9, 1.6 * nv + 1), sharex=True, squeeze=False)
    bound = 2.576 / np.sqrt(n)
    out = {}
    for i, j in enumerate(joints):
        ax = axes[i, 0]
        out[j] = {}
        for x, name in ((log.dq[:, i], "dq"), (np.sign(log.dq[:, i]), "sign(dq)"),
                        (log.q[:, i], "q"), (log.tau[:, i], "tau")):
            lags, c = cross_correlation(r[:, i], x, L)
            ax.plot(lags[::stride] * dt, c[::stride], lw=0.9, label=name)
            out[j][name] = float(c[L])
        ax.axhspan(-bound, bound, color="0.8", alpha=0.6, label="99 % bounds (white)")
        ax.set_ylabel(j, fontsize="small")
        ax.set_ylim(-1, 1)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize="x-small", ncol=5, loc="upper right")
    axes[0, 0].set_title("cross-correlation of the residual with the signals (lag [s])")
    axes[-1, 0].set_xlabel("lag [s]")
    fig.tight_layout()
    return fig, out


def plot_effects(diag):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 0.4 * max(len(diag.fitted_), 1) + 1.2))
    labels = [f.effect.label for f in diag.fitted_]
    vals = [100 * f.explained_fraction for f in diag.fitted_]
    colors = ["tab:green" if f.identifiable else "tab:orange" for f in diag.fitted_]
    ax.barh(labels[::-1], vals[::-1], color=colors[::-1])
    ax.set_xlabel("explained share of its joints' residual [%] (orange: not identifiable)")
    ax.set_xlim(0, 100)
    ax.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    return fig


def write_report(diag, folder, *, nominal_residual=None, command=None, model_text=None,
                 rerun_command=None):
    """Write PNGs and ``report.html`` for a fitted :class:`~fditk.diagnosis.Diagnosis`."""
    import matplotlib
    matplotlib.use("Agg")

    from fditk.report import Report

    log = diag.log_
    joints = diag.joints
    rep = Report(folder, f"Model vs measurement: {diag.robot_.name}")
    if command:
        rep.preformatted(command)
    rep.text(f"{log.n_samples} samples over {log.duration:.2f} s. The momentum residual is the "
             "joint torque the model cannot explain; the diagnosis fits a library of named "
             "physical effects to it and keeps those that lower the error on held-out "
             "stretches of the log and pass the significance tests.")
    rep.heading("Verdict")
    if diag.fitted_:
        rows = []
        for f in diag.fitted_:
            pars = "; ".join(f"{k} = {_fmt(v)}" + (f" ± {_fmt(f.std[k])}" if k in f.std and
                                                      not isinstance(v, list) else "")
                             for k, v in f.effect.public_parameters().items()
                             if k != "v_scale")
            rows.append([f.effect.name, ", ".join(f.effect.joints) or "(robot)", pars,
                         f"{100 * f.explained_fraction:.1f} %",
                         "yes" if f.identifiable else "no: or " + ", ".join(f.confused_with)])
        rep.table(["effect", "joints", "estimate", "explains", "identifiable"], rows,
                  "significant missing effects, most explanatory first")
    for note in diag.notes_:
        rep.text("Note: " + note)
    rep.heading("Error per joint")
    hdr = ["joint"]
    cols = []
    if nominal_residual is not None:
        hdr.append("nominal RMS [N m]")
        cols.append(np.sqrt(np.mean(nominal_residual**2, axis=0)))
    hdr += ["this model RMS [N m]", "with effects found RMS [N m]", "after / before"]
    cols += [diag.rms_before_, diag.rms_after_, diag.rms_after_ / np.maximum(diag.rms_before_,
                                                                           1e-300)]
    rep.table(hdr, [[j] + [float(c[i]) for c in cols] for i, j in enumerate(joints)])
    before = nominal_residual if nominal_residual is not None else diag.residual_
    wins = large_windows(log.t, diag.residual_, joints)
    rep.heading("Where the model fails")
    rep.figure(plot_residuals(log.t, before, diag.residual_after_, joints, windows=wins,
                              label_after="this model with the effects found"
                              if nominal_residual is not None else "with the effects found"),
               "residuals", "residual per joint: the nominal model (red) and the model with "
               "every effect added (blue)")
    if wins:
        rep.table(["joint", "from [s]", "to [s]", "peak [N m]"],
                  [[w["joint"], w["start_s"], w["end_s"], w["peak"]] for w in wins],
                  "stretches where the residual exceeds twice its RMS")
    rep.figure(plot_binned(log, diag.residual_, diag.residual_after_, joints), "binned",
               "how the residual depends on velocity, position and torque")
    fig, xc = plot_xcorr(log, diag.residual_, joints)
    rep.figure(fig, "xcorr", "cross-correlation of the residual with the signals, with the 99 % "
               "bounds of a white residual")
    if diag.fitted_:
        rep.figure(plot_effects(diag), "effects", "share of the residual each effect explains")
    if diag.rejected_:
        rep.table(["candidate (not significant)", "would explain"],
                  [[lab, f"{100 * fr:.2f} %"] for lab, fr in diag.rejected_[:10]],
                  "best candidates that did not pass")
    if model_text:
        rep.heading("Suggested model file")
        rep.preformatted(model_text)
    if rerun_command:
        rep.text("Re-run with it:")
        rep.preformatted(rerun_command)
    path = rep.write()
    return path, {"large_residual": wins, "xcorr_lag0": xc}


def _fmt(v):
    if isinstance(v, list):
        return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"
    return f"{v:.4g}"
