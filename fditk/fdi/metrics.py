"""Scoring detections against a ground-truth fault schedule."""
from __future__ import annotations

import numpy as np

__all__ = ["score_detections"]


def score_detections(events, schedule, t_start, t_end, *, grace=0.5, max_delay=None):
    """Detection delay, missed detections, false alarms and isolation of a run.

    Parameters
    ----------
    events : list of fditk.fdi.Event (or dicts with the same keys)
    schedule : list of dict
        Ground truth: ``{"type", "start", "end", "joints", "link"?}`` (as from
        :func:`fditk_models.faults.fault_log`); ``type == "collision"`` expects a
        collision event on ``link``, anything else an actuator event on ``joints``.
    t_start, t_end : float, s
        The monitored time span.
    grace : float, s
        An event starting within ``grace`` after a fault ends still belongs to it
        (the residual decays with time constant 1/K).
    max_delay : float, optional
        A detection later than this counts as missed.

    Returns
    -------
    dict
        ``faults``: per fault ``{"detected", "delay", "isolated", "event"}``;
        ``missed``; ``false_alarms`` (events matching no fault); ``nominal_hours``;
        ``false_alarms_per_hour``; ``isolation_correct`` / ``isolation_incorrect``.
    """
    evs = [e if isinstance(e, dict) else e.to_dict() for e in events]
    used = set()
    per = []
    for f in schedule:
        match = None
        for k, e in enumerate(evs):
            if f["start"] - 1e-9 <= e["detected"] <= f["end"] + grace and k not in used:
                match = k
                break
        rec = {"fault": f, "detected": match is not None, "delay": None, "isolated": False,
               "event": None}
        if match is not None:
            e = evs[match]
            delay = e["detected"] - f["start"]
            if max_delay is not None and delay > max_delay:
                rec["detected"] = False
            else:
                used.add(match)
                rec["delay"] = float(delay)
                rec["event"] = e
                if f["type"] == "collision":
                    rec["isolated"] = e["kind"] == "collision" and e["link"] == f["link"]
                else:
                    rec["isolated"] = e["kind"] == "actuator" and e["joints"] == f["joints"]
        per.append(rec)
    # events inside a fault window (e.g. a second detection of the same fault) are not false
    # alarms; events outside every window are
    def inside(e):
        return any(f["start"] - 1e-9 <= e["start"] <= f["end"] + grace for f in schedule)
    false = [e for k, e in enumerate(evs) if k not in used and not inside(e)]
    faulty = sum(min(f["end"] + grace, t_end) - max(f["start"], t_start) for f in schedule)
    hours = max(t_end - t_start - faulty, 0.0) / 3600.0
    delays = [r["delay"] for r in per if r["delay"] is not None]
    return {
        "faults": per,
        "missed": sum(not r["detected"] for r in per),
        "false_alarms": len(false),
        "false_alarm_events": false,
        "nominal_hours": hours,
        "false_alarms_per_hour": len(false) / hours if hours > 0 else float("nan"),
        "isolation_correct": sum(r["isolated"] for r in per),
        "isolation_incorrect": sum(r["detected"] and not r["isolated"] for r in per),
        "mean_delay": float(np.mean(delays)) if delays else float("nan"),
        "max_delay": float(np.max(delays)) if delays else float("nan"),
    }
