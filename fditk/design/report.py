"""PNG figures and one self-contained HTML page (``index.html``) of an excitation design;
it draws only what the :class:`~fditk.design.excite.ExcitationResult` holds."""
from __future__ import annotations

from pathlib import Path

from fditk.report import Report, new_figure

__all__ = ["write_report"]


def write_report(result, folder, *, command: str | None = None) -> Path:
    """Write ``trajectory.png``, ``regressors.png`` and ``index.html`` into ``folder``.

    Parameters
    ----------
    result : ExcitationResult
    folder : path-like
        Created if missing; the files named above are replaced.
    command : str, optional
        The command line that made it, shown at the top.

    Returns
    -------
    Path
        ``index.html``.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rep = Report(folder, f"Excitation design: {result.robot}")
    if command:
        rep.preformatted(command)
    rep.text(f"A periodic Fourier-series motion of every joint ({result.trajectory.harmonics} "
             f"harmonics of {result.trajectory.base_frequency:g} Hz, "
             f"{result.trajectory.duration:g} s, at rest at both ends) optimised so that the "
             f"momentum-residual regressors of {', '.join(result.effects)} are as far from "
             "collinear as the joint limits allow; compared with a plain multi-sine of the "
             "same limits.")
    rep.heading("Criterion")
    b, c = result.baseline_criterion, result.criterion
    rows = [["log det of the regressors' correlation (0 best)", b["log_det_correlation"],
             c["log_det_correlation"]],
            ["condition number (1 best)", b["condition_number"], c["condition_number"]]]
    for pb, pc in zip(b["pairs"], c["pairs"]):
        rows.append([f"cosine {' / '.join(pc['effects'])} (the diagnosis cannot tell them "
                     "apart above 0.98)", pb["cosine"], pc["cosine"]])
    rep.table(["", "multi-sine", "designed"], rows)
    if result.pairs:
        rep.text("Pairs weighted in the criterion: " + "; ".join(
            f"{' / '.join(p['effects'])} (weight {p['weight']:g})" for p in result.pairs))
    for note in result.notes:
        rep.text(f"Note: {note}")
    rep.heading("Limits")
    rows = []
    for j in result.joints:
        u = result.limits["utilisation"][j]
        rows.append([j] + ["-" if u[k] is None else f"{100 * u[k]:.1f} %"
                           for k in ("position", "velocity", "effort")])
    rep.table(["joint", "position", "velocity", "effort"], rows,
              caption=f"largest share of each URDF limit used (margin "
                      f"{result.limits['margin']:g} kept free)")
    fig = new_figure(figsize=(9, 7))
    axes = fig.subplots(3, 1, sharex=True)
    result.plot_trajectory(axes)
    rep.figure(fig, "trajectory", "the designed motion and the model's torque for it")
    n = len(result.columns)
    fig = new_figure(figsize=(9, 1.6 * n + 1))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    result.plot_regressors(axes)
    rep.figure(fig, "regressors", "each effect's regressor on the joint it acts on most "
               "(normalised to its peak): designed (solid) vs multi-sine (dotted)")
    return rep.write("index.html")
