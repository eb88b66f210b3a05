"""Fleets of logs on Dask: each log a task on a ``dask.distributed`` cluster (a
``LocalCluster`` of this machine, or an existing scheduler), the rows gathered in log order.
"""
from __future__ import annotations

import logging
import os
import uuid
from pathlib import Path
from typing import Callable, Sequence

from fditk.errors import FditkError
from fditk.fleet.drift import DRIFT_K, drift_series
from fditk.fleet.result import FleetResult
from fditk.fleet.tasks import detect_task, diagnose_task

__all__ = ["FleetError", "run_fleet", "KINDS"]

log = logging.getLogger("fditk")

#: What a fleet runs on each log.
KINDS = {"diagnose": diagnose_task, "detect": detect_task}


class FleetError(FditkError, ValueError):
    """A fleet that cannot run as asked (no logs, both a scheduler and a worker count, an
    unreachable scheduler, every log failing)."""


def _client(scheduler, workers, processes):
    try:
        from distributed import Client, LocalCluster
    except ImportError:                                   # pragma: no cover - a dependency
        raise FleetError("fleets run on Dask: pip install 'dask[distributed]'") from None
    if scheduler is not None:
        try:
            return Client(scheduler, timeout="10s"), None
        except (OSError, TimeoutError) as exc:
            raise FleetError(f"scheduler={scheduler}: cannot connect ({exc}); start one with "
                             "`dask scheduler` (and workers with `dask worker ADDRESS`) or "
                             "leave the scheduler out for a cluster on this machine") from None
    n = workers or max(1, min(4, os.cpu_count() or 1))
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=processes,
                           dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), cluster


def run_fleet(kind: str, logs: Sequence, *, robot: str | None = None, model=None,
              gain: float | None = None, scheduler: str | None = None,
              workers: int | None = None,
              processes: bool = True, progress: Callable | None = None,
              drift_k: float = DRIFT_K, **options) -> FleetResult:
    """Diagnose (or detect on) many logs, each a Dask task, and trend the parameters.

    Parameters
    ----------
    kind : {"diagnose", "detect"}
    logs : sequence of path
        Logs in any format :func:`fditk.io.read_robot_log` reads.
    robot : str, optional
        Robot name or URDF; or ``model``, a model file (give exactly one).
    gain : float, 1/s, optional
        Residual gain (default: ``diagnose`` chooses it from each log, as
        :func:`~fditk.diagnosis.diagnose_logs` does; ``detect`` uses 50).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); default a
        ``LocalCluster`` of ``workers`` processes on this machine.
    workers : int, optional
        Workers of the local cluster (default ``min(4, cpus)``); ``0`` runs the logs one
        after the other in this process, without Dask (the serial reference).
    processes : bool
        Local workers as processes (default) or threads of this process.
    progress : callable, optional
        ``progress(done, total, path)`` after each log.
    drift_k : float
        Alarm threshold in standard uncertainties (:mod:`fditk.fleet.drift`).
    **options
        For ``detect``: ``nominal_until`` (s) or ``nominal`` (path) and the detector's
        options; for both: ``topic`` (of ROS bags); for ``diagnose``: ``candidates``,
        ``links``.

    Returns
    -------
    FleetResult
        Rows in the order of ``logs``; a log that failed has its ``error`` and no result.

    Raises
    ------
    FleetError
        Unknown kind, no logs, not exactly one of robot/model, both scheduler and workers,
        an unreachable scheduler.
    """
    if kind not in KINDS:
        raise FleetError(f"kind={kind!r}: a fleet runs {' or '.join(KINDS)}")
    logs = [str(p) for p in logs]
    if not logs:
        raise FleetError("no logs: give the fleet's log files")
    if (robot is None) == (model is None):
        raise FleetError("give exactly one of robot=NAME|URDF and model=model.toml")
    if scheduler is not None and workers is not None:
        raise FleetError("give scheduler=ADDRESS (an existing cluster) or workers=N (a local "
                         "one), not both")
    if workers is not None and (int(workers) != workers or workers < 0):
        raise FleetError(f"workers={workers}: a number of workers >= 1 (0: no Dask, serial)")
    if kind == "detect" and (options.get("nominal_until") is None) == \
            (options.get("nominal") is None):
        raise FleetError("fleet detect: give exactly one of nominal_until=SECONDS (each log "
                         "is fault-free up to then) and nominal=FILE (a fault-free log)")
    spec = {"robot": robot, "model": None if model is None else str(model), "gain": gain,
            **{k: (str(v) if k == "nominal" and v is not None else v)
               for k, v in options.items()}}
    task = KINDS[kind]
    rows = [None] * len(logs)
    if workers == 0:
        for i, p in enumerate(logs):
            rows[i] = task(p, spec)
            if progress:
                progress(i + 1, len(logs), p)
        address, n_workers = "serial", 0
    else:
        from distributed import as_completed

        client, cluster = _client(scheduler, workers, processes)
        try:
            address = client.scheduler.address
            n_workers = len(client.scheduler_info().get("workers", {}))
            run = uuid.uuid4().hex[:12]          # keys unique on a shared scheduler
            futures = {client.submit(task, p, spec, pure=False,
                                     key=f"fditk-{kind}-{run}-{i}"): i
                       for i, p in enumerate(logs)}
            for done, fut in enumerate(as_completed(futures), start=1):
                i = futures[fut]
                try:
                    rows[i] = fut.result()
                except Exception as exc:         # a worker lost: that log failed, go on
                    from fditk.fleet.tasks import empty_row

                    rows[i] = empty_row(logs[i], robot or model)
                    rows[i]["error"] = f"{type(exc).__name__}: {exc}"
                if progress:
                    progress(done, len(logs), logs[i])
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    failed = [r for r in rows if r["error"]]
    for r in failed:
        log.warning("%s: %s", r["path"], r["error"])
    series = drift_series(rows, drift_k) if kind == "diagnose" else []
    return FleetResult(kind=kind, rows=rows, drift=series, scheduler=address,
                       workers=n_workers, source=robot or str(model), gain=gain)


def check_fleet_out(path):
    """A fleet table is Parquet: ``--out`` must end in ``.parquet``."""
    if path is not None and Path(path).suffix.lower() not in (".parquet", ".pq"):
        raise FleetError(f"out={path}: the fleet table is a Parquet file; name it "
                         "fleet.parquet")
