"""The result of fault detection on a log: events, thresholds and what they are made of."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.fdi.detector import Event
from fditk.result import Result, report_folder, stacked_axes
from fditk.fdi.thresholds import DetectionError, Thresholds, suspicious_message

__all__ = ["DetectionResult", "IsolabilityResult", "EVENT_COLORS"]

#: Colour of each event kind in plots.
EVENT_COLORS = {"actuator": "tab:red", "collision": "tab:purple", "sensor": "tab:green",
                "unknown": "0.5"}
#: A detection plot's y axis goes symlog (linear within +-threshold) when the residual's
#: peak exceeds this many thresholds: a linear axis would draw the threshold on zero.
SYMLOG_RATIO = 20.0


def _json_gain(gain):
    g = np.asarray(gain, float)
    return float(g) if g.ndim == 0 else [float(x) for x in g]


def _gain_text(gain):
    g = _json_gain(gain)
    return f"{g:g}" if isinstance(g, float) else "[" + ", ".join(f"{x:g}" for x in g) + "]"


@dataclass
class DetectionResult(Result):
    """Events found on a log, with the thresholds and the residual they came from.

    Attributes
    ----------
    robot : str
        Name of the robot model.
    joints : list of str
        The ``nv`` joints, column order of ``r``.
    events : list of Event
        Events after the nominal segment, by start time.
    thresholds : Thresholds
        Thresholds [N m] of the model (with its effects) on the nominal data.
    thresholds_nominal : Thresholds or None
        Thresholds of the bare model (without effects) on the same data; None when the
        model has no effects.
    thresholds_from : str
        Where the nominal data came from, in words.
    nominal : dict
        ``log`` (path of a separate fault-free log, or None), ``until`` (the log is
        fault-free up to this time [s], or None) and ``samples`` (how many samples).
    gain : float or (nv,) array, 1/s
        Residual gain ``K``.
    method : {"euler", "trapezoid"}
        Residual discretization.
    t_set, t_reset : float, s
        Dynamic filtering times.
    t : (n,) array, s
    r : (n, nv) array, N m
        The residual of the whole log (the model with its effects).
    log : str
        Path of the log.
    r_raw : (n, nv) array or None
        With the second-order observer: the first stage (the momentum residual); ``r`` is
        then the filtered residual, the signal the thresholds apply to.
    filter_gain : (nv,) array or None, 1/s
        ``K2`` of the second-order observer.
    thr_t : (n, nv) array or None, N m
        The thresholds along the log (they vary with adaptive thresholds).
    cusum_g : (n, nv) array or None
        The CUSUM statistic [threshold-seconds], with the sequential detector.
    model_error : (n, nv) array or None, N m
        With ``compensate``: the model error predicted from the nominal runs and taken off
        ``r`` (:mod:`fditk.fdi.compensation`).
    compensation : (m, nv) array or None
        Its coefficients (order of :mod:`fditk.fdi.compensation`'s Φ; None for the table).
    compensation_kind : {"linear", "state table"} or None
        How the model's error was learned.
    auto_design : AutoDesign or None
        The design chosen on the nominal data (``detect_log(design="auto")``).
    r_momentum, r_identified : (n, nv) arrays or None, N m
        With ``identify=True``: the momentum residual identification fitted, and the same
        with each identified effect switched on at its event (restarted there):
        :meth:`plot_identified`.
    """

    robot: str
    joints: list
    events: list
    thresholds: Thresholds
    thresholds_nominal: Thresholds | None
    thresholds_from: str
    nominal: dict
    gain: float
    method: str
    t_set: float
    t_reset: float
    t: np.ndarray = field(repr=False)
    r: np.ndarray = field(repr=False)
    log: str = ""
    r_raw: np.ndarray | None = field(default=None, repr=False)
    filter_gain: np.ndarray | None = None
    thr_t: np.ndarray | None = field(default=None, repr=False)
    cusum_g: np.ndarray | None = field(default=None, repr=False)
    model_error: np.ndarray | None = field(default=None, repr=False)
    compensation: np.ndarray | None = field(default=None, repr=False)
    compensation_kind: str | None = None
    auto_design: object = None
    r_momentum: np.ndarray | None = field(default=None, repr=False)
    r_identified: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Length of the log, s."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    def to_dict(self) -> dict:
        """The JSON of ``fditk detect`` (strict: no NaN)."""
        from fditk.io.files import jsonable

        thr, nom = self.thresholds, self.thresholds_nominal
        return jsonable({
                "thresholds": dict(thr.values),
                "events": [e.to_dict() for e in self.events],
                "threshold_rule": thr.rule, "thresholds_from": self.thresholds_from,
                "collision_thresholds": thr.collision,
                "suspicious_nominal": list(thr.suspicious),
                "thresholds_nominal_model": dict(nom.values) if nom else None,
                "thresholds_made_of": thr.made_of(),
                "t_set": self.t_set, "t_reset": self.t_reset, "gain": _json_gain(self.gain),
                "method": self.method, "joints": list(self.joints),
                "robot": self.robot, "log": self.log, "samples": self.n_samples,
                "duration": self.duration,
                "nominal": {**self.nominal, "rule": thr.kind, "margin": thr.margin, "q": thr.q,
                            "floor": thr.floor, "resolution": thr.resolution,
                            "startup": thr.startup, "collision_factor": thr.collision_factor},
                "filter_gain": None if self.filter_gain is None else _json_gain(self.filter_gain),
                "residual_filtered": self.filter_gain is not None,
                "adaptive": thr.adaptive, "spike_window": thr.spike_window,
                "reset_ratio": thr.reset_ratio,
                "reset_levels": None if thr.reset_ratio is None else {
                    j: thr.reset_ratio * v for j, v in thr.values.items()},
                "cusum": thr.cusum, "noise": thr.noise,
                "nominal_logs": self.nominal.get("log"),
                "compensated": self.model_error is not None,
                "compensation_kind": self.compensation_kind,
                "model_error_rms": None if self.model_error is None else {
                    j: float(np.sqrt(np.mean(self.model_error[:, i] ** 2)))
                    for i, j in enumerate(self.joints)},
                "auto_design": None if self.auto_design is None else self.auto_design.to_dict()})

    def threshold_rows(self) -> list:
        """``[joint, threshold, bare-model threshold or None, lowered by % or None]`` rows."""
        rows = []
        for j in self.joints:
            a = self.thresholds.values[j]
            b = self.thresholds_nominal.values[j] if self.thresholds_nominal else None
            rows.append([j, a, b, None if b is None else 100 * (1 - a / b)])
        return rows

    def summary(self) -> str:
        """What ``fditk detect`` prints: thresholds and one line per event."""
        thr = self.thresholds
        lines = []
        if thr.suspicious:
            lines.append(f"WARNING: {suspicious_message(thr.suspicious)}")
        lines.append(f"robot {self.robot}: {self.n_samples} samples, {self.duration:.3f} s; "
                     f"thresholds from {self.thresholds_from} ({thr.rule}); T_set {self.t_set} s, "
                     f"T_reset {self.t_reset} s; residual {self.method}, "
                     f"K = {_gain_text(self.gain)} 1/s"
                     + ("" if self.filter_gain is None else
                        f", filtered by K2 = {_gain_text(self.filter_gain)} 1/s "
                        "(second-order observer; the filtered residual is thresholded)"))
        if self.model_error is not None:
            lines.append("model error learned on the nominal data"
                         + (" (a table over the state)" if self.compensation_kind ==
                            "state table" else "") + " and taken off the residual (RMS " + ", ".join(
                             f"{j} {np.sqrt(np.mean(self.model_error[:, i] ** 2)):.3g} N m"
                             for i, j in enumerate(self.joints)) + ")")
        if thr.reset_ratio is not None:
            lines.append(f"two-level hysteresis: a fault clears below {thr.reset_ratio:g} x "
                         "the threshold (reset level)")
        if thr.cusum:
            lines.append(f"CUSUM on r/threshold, drift {thr.cusum['drift']:g}: alarm levels "
                         + ", ".join(f"{j} {h:.3g}" for j, h in thr.cusum["h"].items())
                         + " threshold-seconds")
        if thr.adaptive:
            for j, m in thr.made_of().items():
                c = m["adaptive"]["coefficients"]
                lines.append(f"adaptive threshold {j}: {thr.margin:g} x ({c[0]:.3g} N m + "
                             f"{c[1]:.3g} |ddq| + {c[2]:.3g} |dq| + {c[3]:.3g} |tau|)")
        parts = thr.made_of()
        head = (f"{'joint':28s} {'threshold [N m]':>16s} {'from data':>10s} {'floor':>10s} "
                f"{'set by':>6s}")
        if self.thresholds_nominal is not None:
            head += f" {'nominal model':>14s} {'lowered by':>11s}"
        lines.append(head)
        for j, a, b, pct in self.threshold_rows():
            p = parts[j]
            row = (f"{j:28s} {a:16.4g} {_num(p['from_data']):>10s} {_num(p['floor']):>10s} "
                   f"{p['set_by']:>6s}")
            if b is not None:
                row += f" {b:14.4g} {pct:10.1f}%"
            lines.append(row)
        floored = [j for j in self.joints if parts[j]["set_by"] == "floor"]
        for j in floored:
            lines.append(f"floor on {j}: {parts[j]['why']}")
        if not self.events:
            lines.append("no fault or collision detected")
        for e in self.events:
            lines.append(event_line(e))
        changes = []
        for e in self.events:
            x = change_text(e)
            if x:
                same = sum(1 for o in self.events if o.continues is not None
                           and o.continues == e.start)
                changes.append(x + (f"; the {same} later event(s) are the same change"
                                    if same else ""))
        if changes:
            lines.append("what changed at the events (fitted after each, against the model "
                         "before it):")
            lines += changes
        return "\n".join(lines)

    def plot_identified(self, ax=None) -> list:
        """The momentum residual with and without the identified effects (``identify=True``):
        after each identified event, the error the identified model leaves.

        Parameters
        ----------
        ax : sequence of ``nv`` matplotlib Axes, optional
            Default: a new figure with ``nv`` stacked axes.

        Returns
        -------
        list of matplotlib artists
        """
        if self.r_identified is None:
            raise DetectionError("no identification to draw: detect with identify=True "
                                 "(fditk detect --identify)", parameter="identify")
        nv = len(self.joints)
        axes = stacked_axes(ax, nv)
        if len(axes) != nv:
            raise DetectionError(f"ax must be {nv} Axes (one per joint), got {len(axes)}")
        artists = []
        for i, j in enumerate(self.joints):
            a = axes[i]
            artists += a.plot(self.t, self.r_momentum[:, i], lw=0.6, color="0.6",
                              label="model before the event")
            artists += a.plot(self.t, self.r_identified[:, i], lw=0.7, color="tab:blue",
                              label="with the identified change")
            a.set_ylabel(f"{j}\n[N m]", fontsize="small")
            a.grid(True, alpha=0.3)
            for e in self.events:
                if e.window and e.identified:
                    artists.append(a.axvline(e.window[0], color="tab:red", lw=0.8))
        axes[0].legend(loc="upper left", fontsize="x-small")
        axes[0].set_title("momentum residual after each identified change, with and without "
                          "it", fontsize="small")
        axes[-1].set_xlabel("t [s]")
        return artists

    def plot(self, ax=None, faults=None, title: str | None = None) -> list:
        """Residuals with their thresholds (dashed; they move with adaptive thresholds), the
        reset levels (dotted), known fault windows (hatched) and the events as spans.

        Parameters
        ----------
        ax : matplotlib Axes or sequence of ``nv`` Axes, optional
            One axes per joint (default: a new figure with ``nv`` stacked axes), or a
            single axes for all joints.
        faults : list of dict, optional
            Known fault windows ``{"start", "end", "joints"?}`` [s] (e.g. a schedule).
        title : str, optional
            Default: the log and robot.

        Returns
        -------
        list of matplotlib artists
            The residual lines, the threshold lines and the spans (each joint's threshold
            is also written on its axes).  An axes whose residual peaks above
            ``SYMLOG_RATIO`` thresholds gets a symlog y axis, linear within +-threshold
            (the smallest of its joints'), so the threshold stays visible.
        """
        nv = len(self.joints)
        axes = stacked_axes(ax, nv)
        if len(axes) not in (1, nv):
            raise DetectionError(f"ax must be one Axes or {nv} (one per joint), got "
                                 f"{len(axes)}")
        artists = []
        thr = self.thr_t
        rr = self.thresholds.reset_ratio
        for i, j in enumerate(self.joints):
            a = axes[i] if len(axes) == nv else axes[0]
            (line,) = a.plot(self.t, self.r[:, i], lw=0.7, label=f"r[{j}]")
            artists.append(line)
            col = "k" if len(axes) == nv else line.get_color()
            for sgn in (1, -1):
                if thr is not None:
                    artists += a.plot(self.t, sgn * thr[:, i], ls="--", lw=0.7, color=col)
                    if rr is not None:
                        artists += a.plot(self.t, sgn * rr * thr[:, i], ls=":", lw=0.6,
                                          color=col)
                else:
                    artists.append(a.axhline(sgn * self.thresholds.values[j], ls="--",
                                             lw=0.7, color=col))
            if len(axes) == nv:
                a.set_ylabel(f"{j}\n[N m]", fontsize="small")
                lab = f"threshold {self.thresholds.values[j]:.3g} N m"
                if self.thresholds.adaptive:
                    lab += " at rest (adaptive)"
                if rr is not None:
                    lab += f", reset {rr:g} x"
                a.text(0.005, 0.97, lab, transform=a.transAxes, va="top",
                       fontsize="x-small")
        for f in faults or ():
            for i, j in enumerate(self.joints):
                if j in f.get("joints", self.joints) and (len(axes) == nv or i == 0):
                    a = axes[i] if len(axes) == nv else axes[0]
                    artists.append(a.axvspan(f["start"], f["end"], facecolor="none",
                                             edgecolor="tab:orange", hatch="///", lw=0.0))
        for e in self.events:
            for i, j in enumerate(self.joints):
                if j in e.joints and (len(axes) == nv or j == e.joints[0]):
                    a = axes[i] if len(axes) == nv else axes[0]
                    artists.append(a.axvspan(e.start, e.end, color=EVENT_COLORS[e.kind],
                                             alpha=0.25))
        # a threshold tiny against the residual (0.03 N m on a +-60 N m axis) would be a
        # line on zero: the axis goes symlog, linear within +-threshold, logarithmic beyond
        groups = ([(axes[i], [i]) for i in range(nv)] if len(axes) == nv
                  else [(axes[0], list(range(nv)))])
        for a, idx in groups:
            lin = min((self.thresholds.values[self.joints[i]] for i in idx), default=0.0)
            peak = float(np.max(np.abs(self.r[:, idx]))) if self.r.size else 0.0
            if lin > 0 and np.isfinite(lin) and peak > SYMLOG_RATIO * lin:
                _symlog_axis(a, lin, peak)
                a.text(0.005, 0.03, f"y: symlog, linear within +-{lin:.3g} N m",
                       transform=a.transAxes, va="bottom", fontsize="x-small", color="0.3")
        for a in axes:
            a.grid(True, alpha=0.3)
        if len(axes) == 1:
            axes[0].set_ylabel("residual [N m]")
            axes[0].legend(loc="best", fontsize="small")
        from pathlib import Path as _P

        head = title or (f"{_P(self.log).name or 'log'} on {self.robot}: "
                         f"{len(self.events)} event(s)")
        axes[0].set_title(head + "\nresidual" + (" (filtered)" if self.filter_gain is not None
                                                 else "") + ", thresholds (dashed"
                          + (", reset level dotted" if rr is not None else "") + "), events "
                          "(red: actuator, purple: collision)"
                          + (", known faults (orange hatch)" if faults else ""),
                          fontsize="small")
        axes[-1].set_xlabel("t [s]")
        return artists

    def report(self, folder, *, force: bool = False, title: str | None = None,
               faults=None) -> Path:
        """Write ``detection.png`` (and ``identified.png`` with ``identify=True``) and
        ``report.html`` into ``folder`` (:func:`~fditk.fdi.report.detection_report`;
        ``folder`` and ``force`` as in :meth:`fditk.result.Result.report`), with
        ``title`` and the known fault windows ``faults`` (``{"start", "end",
        "joints"?}`` [s]) drawn in the figure."""
        from fditk.fdi.report import detection_report

        return detection_report(self, report_folder(folder, force), title=title,
                                faults=faults)


def _symlog_axis(ax, lin, peak):
    """Symlog y axis, linear within ``+-lin`` (the threshold), symmetric up to past ``peak``;
    ticks at 0, +-lin and at most two decades on each side (clear of +-lin), plainly
    labelled."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    top = 1.5 * peak
    ax.set_yscale("symlog", linthresh=lin, linscale=1.0)
    ax.set_ylim(-top, top)
    k0 = int(np.floor(np.log10(5.0 * lin))) + 1              # first decade well above lin
    ks = list(range(k0, int(np.floor(np.log10(top))) + 1))
    ks = ks[::-1][::max(1, -(-len(ks) // 2))][::-1]         # the top one kept
    ticks = sorted({0.0, lin, -lin, *(10.0 ** k for k in ks), *(-10.0 ** k for k in ks)})
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))


def _num(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def change_text(e: Event) -> str | None:
    """The identification line of an event (:func:`fditk.fdi.identify.change_text`)."""
    from fditk.fdi.identify import change_text as text

    return text(e)


def event_line(e: Event) -> str:
    """One line of text for an event."""
    extra = ""
    if e.kind == "collision":
        extra = f" on {e.link_text}, force ~ [{', '.join(f'{x:.3g}' for x in e.force)}] N"
        if e.force_sd:
            extra += f" +- [{', '.join(f'{x:.2g}' for x in e.force_sd)}] N"
    if getattr(e, "via", "threshold") == "cusum":
        extra += " (CUSUM)"
    if getattr(e, "ambiguous", False):
        extra += f" ({e.named})"
    return f"{e.start:9.3f}-{e.end:9.3f} s  {e.kind:9s} joints {', '.join(e.joints)}{extra}"


@dataclass
class IsolabilityResult(Result):
    """Which faults a robot's residuals can detect and isolate (structural analysis).

    Attributes
    ----------
    robot : str
    residuals : list of str
        Residual names.
    signatures : dict fault -> tuple of 0/1
        1 where the residual responds to the fault.
    analysis : dict
        :func:`fditk.fdi.isolability.structural_analysis` of the signatures.
    matrix : dict pattern -> str
        :func:`fditk.fdi.isolability.isolation_matrix` of the signatures.
    """

    robot: str
    residuals: list
    signatures: dict
    analysis: dict
    matrix: dict

    def not_isolable_from(self, fault: str) -> list:
        """The other faults with the same signature as ``fault``."""
        pair = self.analysis["isolability"][fault]
        return [g for g in self.signatures if g != fault and not pair[g]]

    def to_dict(self) -> dict:
        """The JSON of ``fditk isolability``."""
        from fditk.io.files import jsonable

        sa = self.analysis
        return jsonable({
                "residuals": list(self.residuals),
                "signatures": {f: list(s) for f, s in self.signatures.items()},
                "detectable": sa["detectable"], "isolable": sa["isolable"],
                "concurrent_isolable": sa["concurrent_isolable"],
                "isolation_matrix": {"".join(map(str, k)): v for k, v in self.matrix.items()
                                     if v != "NA"},
                "robot": self.robot,
                "not_isolable_from": {f: self.not_isolable_from(f) for f in self.signatures}})

    def summary(self) -> str:
        """What ``fditk isolability`` prints: the signature table and each fault's status."""
        sig, names, sa = self.signatures, self.residuals, self.analysis
        w = max(len(f) for f in sig)
        lines = [f"signature table (1: the residual responds), robot {self.robot}",
                 " " * w + "  " + " ".join(names)]
        for f, s in sig.items():
            lines.append(f"{f:{w}s}  " + " ".join(f"{x:^{len(n)}d}" for x, n in zip(s, names)))
        lines.append("")
        for f in sig:
            status = ("not detectable" if not sa["detectable"][f] else
                      "isolable" if sa["isolable"][f] else
                      "not isolable from " + ", ".join(self.not_isolable_from(f)))
            lines.append(f"{f:{w}s}  {status}")
        lines.append(f"\nall faults isolable even when concurrent: {sa['concurrent_isolable']}")
        return "\n".join(lines)

    def plot(self, ax=None) -> list:
        """The signature table as an image on ``ax`` (default: a new figure): one row per
        fault, one column per residual, dark where the residual responds, each fault's
        status in its row label; returns the image and the cell texts."""
        faults = list(self.signatures)
        if ax is None:
            import matplotlib.pyplot as plt

            _, ax = plt.subplots(figsize=(1.0 + 0.6 * len(self.residuals),
                                          0.8 + 0.35 * len(faults)))
        S = np.array([self.signatures[f] for f in faults], float).reshape(
            len(faults), len(self.residuals))
        artists = [ax.imshow(S, cmap="Greys", vmin=0, vmax=1.6, aspect="auto")]
        for i in range(S.shape[0]):
            for k in range(S.shape[1]):
                artists.append(ax.text(k, i, f"{S[i, k]:.0f}", ha="center", va="center",
                                       fontsize="x-small",
                                       color="w" if S[i, k] else "k"))
        sa = self.analysis
        labels = [f + ("" if sa["isolable"][f] else " (not isolable)" if sa["detectable"][f]
                       else " (not detectable)") for f in faults]
        ax.set_xticks(range(len(self.residuals)), self.residuals, rotation=45, ha="right",
                      fontsize="x-small")
        ax.set_yticks(range(len(faults)), labels, fontsize="x-small")
        ax.set_title(f"signatures of {self.robot} (1: the residual responds)",
                     fontsize="small")
        return artists

    def report(self, folder, *, force: bool = False) -> Path:
        """Write ``signatures.png`` and ``report.html`` (the signature table, each fault's
        status) into ``folder`` (:meth:`fditk.result.Result.report`)."""
        from fditk.fdi.report import isolability_report

        return isolability_report(self, report_folder(folder, force))
