"""The HTML report of a detection: thresholds, events and the residual figure."""
from __future__ import annotations

from pathlib import Path

from fditk.report import Report, new_figure

__all__ = ["detection_report", "isolability_report"]


def detection_report(result, folder, title: str | None = None,
                     faults=None) -> Path:
    """Write ``folder/detection.png`` and ``folder/report.html`` for a detection.

    Everything shown comes from ``result`` (nothing is recomputed).

    Parameters
    ----------
    result : DetectionResult
    folder : path
        Created if needed; the files fditk writes there are replaced.
    title : str, optional
        Default ``"Fault detection: <log file> on <robot>"``.
    faults : list of dict, optional
        Known fault windows ``{"start", "end", "joints"?}`` drawn in the figure.

    Returns
    -------
    Path
        The HTML page.
    """
    thr = result.thresholds
    rep = Report(folder, title or f"Fault detection: {Path(result.log).name or 'log'} on "
                                  f"{result.robot}")
    gain = result.to_dict()["gain"]
    rep.text(f"Thresholds from {result.thresholds_from} ({thr.rule}); T_set = {result.t_set} s, "
             f"T_reset = {result.t_reset} s; K = {gain} 1/s; residual {result.method}.")
    if thr.suspicious:
        rep.text("WARNING: the fault-free data does not look fault-free: " +
                 "; ".join(f"{s['joint']} in [{s['start']:.2f}, {s['end']:.2f}] s"
                           for s in thr.suspicious[:5]))
    if result.thresholds_nominal is not None:
        rep.table(["joint", "threshold, this model [N m]", "threshold, nominal model [N m]",
                   "lowered by"],
                  [[j, a, b, f"{pct:.1f} %"] for j, a, b, pct in result.threshold_rows()],
                  "what the model's effects bought: thresholds on the same fault-free data")
    made = thr.made_of()
    rep.table(["joint", "threshold [N m]", "from data [N m]", "floor [N m]", "set by", "why"],
              [[j, m["threshold"], m["from_data"], m["floor"], m["set_by"], m["why"]]
               for j, m in made.items()], "what the thresholds are made of")
    rep.table(["start [s]", "end [s]", "kind", "named", "joints", "link", "force [N]",
               "force sd [N]", "via"],
              [[e.start, e.end, e.kind, e.named, ", ".join(e.joints), e.link_text or "",
                "" if e.force is None else "[" + ", ".join(f"{x:.3g}" for x in e.force) + "]",
                "" if not e.force_sd else "[" + ", ".join(f"{x:.2g}" for x in e.force_sd) + "]",
                e.via]
               for e in result.events], "events")
    nv = len(result.joints)
    fig = new_figure(figsize=(10, 1.7 * nv + 1))
    axes = fig.subplots(nv, 1, sharex=True, squeeze=False)[:, 0]
    result.plot(list(axes), faults=faults)
    rep.figure(fig, "detection", "residuals with thresholds and events")
    if result.r_identified is not None:
        from fditk.fdi.identify import change_text

        lines = [x for x in (change_text(e) for e in result.events) if x]
        if lines:
            rep.table(["what changed"], [[x.strip()] for x in lines],
                      "identified at the events (fitted after each against the model before "
                      "it)")
        fig = new_figure(figsize=(10, 1.7 * nv + 1))
        axes = fig.subplots(nv, 1, sharex=True, squeeze=False)[:, 0]
        result.plot_identified(list(axes))
        rep.figure(fig, "identified", "the residual after each identified change, with and "
                   "without it")
    return rep.write()


def isolability_report(result, folder) -> Path:
    """Write ``folder/signatures.png`` and ``folder/report.html`` for a structural
    isolability analysis (``result``: an IsolabilityResult): the signature table and each
    fault's status.

    Returns
    -------
    Path
        The HTML page.
    """
    sa = result.analysis
    rep = Report(folder, f"Structural isolability: {result.robot}")
    rep.text(f"Residuals {', '.join(result.residuals)}; all faults isolable even when "
             f"concurrent: {sa['concurrent_isolable']}.")
    rep.table(["fault", *result.residuals, "status"],
              [[f, *s, "not detectable" if not sa["detectable"][f] else "isolable"
                if sa["isolable"][f] else "not isolable from "
                + ", ".join(result.not_isolable_from(f))]
               for f, s in result.signatures.items()],
              "signature table (1: the residual responds to the fault)")
    fig = new_figure(figsize=(1.5 + 0.6 * len(result.residuals),
                              1.2 + 0.35 * len(result.signatures)))
    result.plot(fig.add_subplot())
    rep.figure(fig, "signatures", "the signature table (dark: the residual responds)")
    return rep.write()
