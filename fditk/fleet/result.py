"""The result of a fleet: one row per log, the parameters' drift, the alarms; JSON, Parquet
table, text summary and report (PNG per effect + one HTML page)."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.result import Result, artist_list, report_folder

__all__ = ["FleetResult", "ROW_KEYS"]

#: The keys of a row (the JSON's ``logs`` entries, the Parquet table's columns).
ROW_KEYS = ("path", "time", "robot", "samples", "effects", "residual_rms",
            "residual_rms_after", "events", "error")
#: Row values kept as JSON text in the Parquet table (nested, of varying shape).
_NESTED = ("effects", "residual_rms", "residual_rms_after", "events")


def _finite(x) -> bool:
    import math

    return isinstance(x, (int, float)) and math.isfinite(x)


@dataclass
class FleetResult(Result):
    """What :func:`~fditk.fleet.run_fleet` found.

    Attributes
    ----------
    kind : {"diagnose", "detect"}
    rows : list of dict
        One per log, in the given order: ``path, time`` (ISO 8601, UTC), ``time_unix``
        (s), ``robot, samples, effects`` (as in ``fditk diagnose``), ``residual_rms``,
        ``residual_rms_after`` (N m per joint), ``events`` (as in ``fditk detect``),
        ``error`` (None, or the log's error).
    drift : list of DriftSeries
    scheduler : str
        The Dask scheduler's address (``"serial"`` without Dask).
    workers : int
    """

    kind: str
    rows: list
    drift: list = field(default_factory=list)
    scheduler: str = ""
    workers: int = 0
    source: str = ""
    gain: float = 50.0

    @property
    def alarms(self) -> list:
        return [s for s in self.drift if s.alarm]

    @property
    def failed(self) -> list:
        return [r for r in self.rows if r["error"]]

    def to_dict(self) -> dict:
        """The fleet JSON (strict, no NaN): a row per log, the drift alarms and tracks."""
        from fditk.io.files import jsonable

        return jsonable({"logs": [dict(r) for r in self.rows],
                         "drift_alarms": [s.to_alarm() for s in self.alarms],
                         "scheduler": self.scheduler, "workers": self.workers,
                         "kind": self.kind, "drift": [s.to_dict() for s in self.drift]})

    def to_arrow(self):
        """The rows as a pyarrow Table: one row per log, nested values as JSON text."""
        import pyarrow as pa

        from fditk.io.files import jsonable

        cols = {"path": pa.array([r["path"] for r in self.rows], pa.string()),
                "time": pa.array([None if not _finite(r.get("time_unix")) else
                                  int(round(r["time_unix"] * 1e6)) for r in self.rows],
                                 pa.timestamp("us", tz="UTC")),
                "time_unix": pa.array([r.get("time_unix") if _finite(r.get("time_unix"))
                                       else None for r in self.rows], pa.float64()),
                "robot": pa.array([r.get("robot") for r in self.rows], pa.string()),
                "samples": pa.array([r.get("samples") for r in self.rows], pa.int64())}
        for k in _NESTED:
            cols[k] = pa.array([json.dumps(jsonable(r.get(k)), allow_nan=False)
                                for r in self.rows], pa.string())
        cols["error"] = pa.array([r.get("error") for r in self.rows], pa.string())
        return pa.table(cols, metadata={b"fditk.fleet": json.dumps(
            {"kind": self.kind, "scheduler": self.scheduler, "workers": self.workers,
             "drift_alarms": jsonable([s.to_alarm() for s in self.alarms])}).encode()})

    def write_parquet(self, path, *, force=True) -> Path:
        """The table (:meth:`to_arrow`) as Parquet, atomically."""
        import pyarrow.parquet as pq

        from fditk.io.files import atomic_write_with

        table = self.to_arrow()
        return atomic_write_with(path, lambda tmp: pq.write_table(table, tmp), force=force)

    @staticmethod
    def read_rows(path) -> list:
        """The rows of a fleet Parquet table, nested values decoded (as in the JSON)."""
        import pyarrow.parquet as pq

        rows = pq.read_table(path).to_pylist()
        for r in rows:
            for k in _NESTED:
                r[k] = json.loads(r[k])
            r["time"] = None if r["time"] is None else r["time"].isoformat()
        return rows

    def summary(self) -> str:
        ok = len(self.rows) - len(self.failed)
        lines = [f"fleet {self.kind}: {len(self.rows)} logs ({ok} done, {len(self.failed)} "
                 f"failed) on {self.workers} worker(s), scheduler {self.scheduler}"]
        for r in self.rows:
            if r["error"]:
                lines.append(f"  FAILED {r['path']}: {r['error']}")
                continue
            what = ", ".join(f"{e['effect']}@{','.join(e['joints'])}" if e.get("joints")
                             else e["effect"] for e in r["effects"]) if self.kind == "diagnose" \
                else f"{len(r['events'])} event(s)"
            lines.append(f"  {r['time'][:19] if r['time'] else '?':19s}  {r['path']}: "
                         f"{what or 'no effect found'}")
        n_tested = sum(s.p_value is not None for s in self.drift)
        for s in self.drift:
            if s.slope_per_day is None:
                continue
            flag = "DRIFT ALARM" if s.alarm else "steady"
            lines.append(f"{flag}: {s.label} {s.parameter} {s.first:.4g} -> {s.last:.4g} "
                         f"({s.slope_per_day:+.3g}/day +- {s.slope_se:.2g}, identification "
                         f"sigma {s.typical_sigma:.2g}, {len(s.logs)} logs; trend p = "
                         f"{s.p_value:.2g}, {s.p_adjusted:.2g} after Holm over "
                         f"{n_tested} parameters, alarm at {s.alpha:g}"
                         + ("" if s.material else f", change below {s.k:g} sigma")
                         + ")")
        if not self.drift and self.kind == "diagnose":
            lines.append("no effect found in any log: nothing to trend")
        return "\n".join(lines)

    def plot(self, ax=None) -> list:
        """The residual RMS of each log per joint against the log's time (days since the
        first log; the log's place in the fleet when a log has no time), failed logs left
        out, on ``ax`` (default: a new figure); returns the lines, one per joint."""
        if ax is None:
            import matplotlib.pyplot as plt

            _, ax = plt.subplots(figsize=(7, 3.2))
        rows = [r for r in self.rows if not r["error"] and r.get("residual_rms")]
        joints = list(dict.fromkeys(j for r in rows for j in r["residual_rms"]))
        times = [r.get("time_unix") for r in rows]
        if rows and all(_finite(x) for x in times):
            x = (np.array(times, float) - min(times)) / 86400.0
            ax.set_xlabel("days since the first log")
        else:
            x = np.arange(len(rows), dtype=float)
            ax.set_xlabel("log (in the fleet's order)")
        arts = []
        for j in joints:
            y = [r["residual_rms"].get(j) for r in rows]
            arts += ax.plot(x, [np.nan if v is None else v for v in y], "o-", lw=0.8,
                            label=j)
        ax.set_ylabel("residual RMS [N m]")
        ax.set_title(f"fleet {self.kind}: the model's residual per log", fontsize="small")
        if joints:
            ax.legend(loc="best", fontsize=7)
        ax.grid(True, alpha=0.3)
        return arts

    def report(self, folder, *, force: bool = False) -> Path:
        """Write ``residual_rms.png``, a PNG per effect (its parameters over time) and
        ``report.html`` into ``folder`` (:meth:`write_report`;
        :meth:`fditk.result.Result.report`)."""
        return self.write_report(report_folder(folder, force))

    def plot_drift(self, series, ax=None) -> list:
        """Plot one parameter over time: estimates +- sigma and the trend; returns the
        artists."""
        if ax is None:
            from fditk.report import new_figure

            ax = new_figure(figsize=(7, 3.2)).add_subplot()
        days = (series.time_unix - series.time_unix.min()) / 86400.0
        arts = artist_list(ax.errorbar(days, series.value, yerr=np.nan_to_num(series.sigma),
                                       fmt="o", capsize=3, label="identified +- 1 sigma"))
        if series.slope_per_day is not None:
            x = np.array([days.min(), days.max()])
            arts += ax.plot(x, series.intercept + series.slope_per_day * x,
                            "r-" if series.alarm else "k--",
                            label=f"trend {series.slope_per_day:+.3g}/day")
        ax.set_xlabel("days since the first log")
        ax.set_ylabel(series.parameter)
        ax.set_title(f"{series.label}: {series.parameter}"
                     + ("  DRIFT ALARM" if series.alarm else ""))
        ax.legend(loc="best", fontsize=8)
        return arts

    def write_report(self, folder) -> Path:
        """``residual_rms.png`` (:meth:`plot`), a PNG per effect (its parameters over time)
        and ``report.html`` in ``folder``."""
        from fditk.report import Report, new_figure

        rep = Report(folder, f"fditk fleet {self.kind}")
        rep.preformatted(self.summary())
        rows = [[r["time"] or "", r["path"], r.get("samples") or "",
                 len(r["effects"]) if self.kind == "diagnose" else len(r["events"]),
                 r["error"] or ""] for r in self.rows]
        rep.table(["time (UTC)", "log", "samples",
                   "effects" if self.kind == "diagnose" else "events", "error"], rows)
        fig = new_figure(figsize=(7, 3.2))
        self.plot(fig.add_subplot())
        rep.figure(fig, "residual_rms", "the model's residual RMS per joint, log by log")
        by_effect: dict = {}
        for s in self.drift:
            by_effect.setdefault(s.label, []).append(s)
        if by_effect:
            rep.heading("drift of the identified parameters")
        for label, group in by_effect.items():
            fig = new_figure(figsize=(7, 2.8 * len(group)))
            for i, s in enumerate(group):
                self.plot_drift(s, fig.add_subplot(len(group), 1, i + 1))
            fig.tight_layout()
            name = "drift_" + "".join(c if c.isalnum() else "_" for c in label)
            rep.figure(fig, name, caption=f"{label}: each parameter per log with its "
                       "identification uncertainty, and the weighted trend (red: drift alarm)")
        return rep.write()
