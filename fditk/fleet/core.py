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

__all__ = ["FleetError", "run_fleet", "KINDS", "check_scheduler", "check_options",
           "probe_scheduler"]

log = logging.getLogger("fditk")

#: What a fleet runs on each log.
KINDS = {"diagnose": diagnose_task, "detect": detect_task}


class FleetError(FditkError, ValueError):
    """A fleet that cannot run as asked (no logs, both a scheduler and a worker count, an
    unreachable scheduler, every log failing)."""


#: The schemes of Dask scheduler addresses.
SCHEMES = ("tcp", "tls", "ws", "wss", "ucx", "inproc")
#: Seconds a scheduler has to answer before it is declared unreachable.
CONNECT_TIMEOUT = 10.0
#: The largest first message a Dask scheduler sends (its handshake), bytes.
_HANDSHAKE_MAX = 1 << 20
_START = ("start one with `dask scheduler` (and workers with `dask worker ADDRESS`) or "
          "leave the scheduler out for a cluster on this machine")


def check_scheduler(address) -> str:
    """A Dask scheduler address ``SCHEME://HOST:PORT`` (``tcp://10.0.0.5:8786``), or a
    FleetError that says how to write one."""
    import re

    if isinstance(address, str) and re.fullmatch(r"inproc://\S+", address.strip()):
        return address.strip()                   # a scheduler of this process
    if not isinstance(address, str) or not re.fullmatch(
            r"(?:(%s)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})" % "|".join(SCHEMES),
            address.strip()):
        raise FleetError(f"scheduler={address!r} is not a Dask scheduler address; give "
                         "SCHEME://HOST:PORT, e.g. tcp://10.0.0.5:8786 (schemes: "
                         f"{', '.join(SCHEMES)})", parameter="scheduler")
    port = int(address.strip().rsplit(":", 1)[1])
    if not 0 < port < 65536:
        raise FleetError(f"scheduler={address!r}: port {port} is not in 1..65535",
                         parameter="scheduler")
    return address.strip()


def probe_scheduler(address, timeout=None) -> None:
    """Check that a ``tcp://`` address answers as a Dask scheduler before Dask connects:
    a Dask server sends its handshake first, a length-prefixed message of a few hundred
    bytes.  A server that sends nothing (an HTTP server waiting for a request) or
    something else (a length of exabytes) is refused here, instead of hanging past the
    timeout or having Dask allocate what the junk says."""
    import socket
    import struct

    timeout = CONNECT_TIMEOUT if timeout is None else timeout
    scheme, _, rest = address.rpartition("://")
    if scheme not in ("", "tcp"):
        return                                   # TLS, websockets: Dask's own handshake
    host, _, port = rest.rpartition(":")
    host = host.strip("[]")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout) as sock:
            sock.settimeout(timeout)
            head = b""
            while len(head) < 8:
                chunk = sock.recv(8 - len(head))
                if not chunk:
                    raise FleetError(f"scheduler={address}: the server closed the connection "
                                     f"without a Dask handshake; is it a Dask scheduler? "
                                     f"{_START}", parameter="scheduler")
                head += chunk
    except socket.timeout:
        raise FleetError(f"scheduler={address}: connected, but no Dask handshake came within "
                         f"{timeout:g} s (another kind of server, e.g. HTTP, on that port?); "
                         f"{_START}", parameter="scheduler") from None
    except OSError as exc:
        raise FleetError(f"scheduler={address}: cannot connect ({exc.strerror or exc}); "
                         f"{_START}", parameter="scheduler") from None
    (n,) = struct.unpack("<Q", head)
    if not 0 < n <= _HANDSHAKE_MAX:
        raise FleetError(f"scheduler={address}: the server answered, but not as a Dask "
                         f"scheduler (its first message claims {n} bytes); {_START}",
                         parameter="scheduler")


def _client(scheduler, workers, processes):
    try:
        from distributed import Client, LocalCluster
    except ImportError:                                   # pragma: no cover - a dependency
        raise FleetError("fleets run on Dask: pip install 'dask[distributed]'") from None
    if scheduler is not None:
        probe_scheduler(scheduler)
        try:
            return Client(scheduler, timeout=f"{CONNECT_TIMEOUT:g}s"), None
        except Exception as exc:              # OSError, TimeoutError, a protocol error
            raise FleetError(f"scheduler={scheduler}: cannot connect ({type(exc).__name__}: "
                             f"{exc}); {_START}", parameter="scheduler") from None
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
        For ``detect``: ``nominal_until`` (s) or ``nominal`` (a path or a list of paths)
        and the detector's options; for both: ``topic`` (of ROS bags), ``columns`` and
        ``velocity_from_position`` (as :func:`fditk.io.read_robot_log` takes them); for
        ``diagnose``: ``candidates``, ``links``.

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
        raise FleetError(f"kind={kind!r}: a fleet runs {' or '.join(KINDS)}", parameter="kind")
    logs = [str(p) for p in logs]
    if not logs:
        raise FleetError("no logs: give the fleet's log files")
    if (robot is None) == (model is None):
        raise FleetError("give exactly one of robot=NAME|URDF and model=model.toml",
                         parameter=("robot", "model"))
    if scheduler is not None and workers is not None:
        raise FleetError("give scheduler=ADDRESS (an existing cluster) or workers=N (a local "
                         "one), not both", parameter=("scheduler", "workers"))
    if scheduler is not None:
        scheduler = check_scheduler(scheduler)
    check_options(gain, {**options, "drift_k": drift_k})
    _check_source(robot, model)
    if workers is not None and (int(workers) != workers or workers < 0):
        raise FleetError(f"workers={workers}: a number of workers >= 1 (0: no Dask, serial)",
                         parameter="workers")
    if kind == "detect" and (options.get("nominal_until") is None) == \
            (options.get("nominal") is None):
        raise FleetError("fleet detect: give exactly one of nominal_until=SECONDS (each log "
                         "is fault-free up to then) and nominal=FILE (a fault-free log)",
                         parameter=("nominal_until", "nominal"))
    spec = {"robot": robot, "model": None if model is None else str(model), "gain": gain,
            **{k: (_nominal_spec(v) if k == "nominal" and v is not None else v)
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


#: Options of a fleet that must be finite and > 0, and finite and >= 0, when given.
_POSITIVE = ("gain", "margin", "drift_k")
_NOT_NEGATIVE = ("t_set", "t_reset", "nominal_until")


def _nominal_spec(v):
    """A task's ``nominal``: one path as a string, several as a list of strings."""
    return str(v) if isinstance(v, (str, Path)) else [str(x) for x in v]


def check_options(gain, options) -> None:
    """The numbers of a fleet, checked before any cluster starts or any log is read: the
    gain (None: diagnose chooses it from each log, detect uses 50), ``margin`` and
    ``drift_k`` finite and > 0, ``t_set``, ``t_reset`` and
    ``nominal_until`` finite and >= 0 (s), a ``nominal`` log an existing file."""
    from fditk._validation import in_range, is_real

    values = dict(options, gain=gain)
    for name in _POSITIVE + _NOT_NEGATIVE:
        v = values.get(name)
        if v is None:
            continue
        if not (is_real(v) and in_range(v, 0, low_open=name in _POSITIVE)):
            what = "> 0" if name in _POSITIVE else ">= 0 s"
            raise FleetError(f"{name}={v!r}: must be a finite number {what}"
                             + (" (the residual gain K, 1/s)" if name == "gain" else ""),
                             parameter=name)
    nominal = options.get("nominal")
    for n in ([] if nominal is None else [nominal] if isinstance(nominal, (str, Path))
              else nominal):
        if not Path(n).is_file():
            raise FleetError(f"nominal={n}: no such file (a fault-free log for the "
                             "thresholds)", parameter="nominal")


def _check_source(robot, model) -> None:
    """Load the robot (or model file) once here, so a bad one is named before a cluster
    starts, not once per log."""
    if model is not None:
        from fditk.model.modelfile import load_model

        load_model(model)
    else:
        from fditk.model.robots import load_robot

        load_robot(robot)


def check_fleet_out(path):
    """A fleet table is Parquet: ``--out`` must end in ``.parquet``."""
    from fditk.io.files import is_stdout

    if path is not None and not is_stdout(path) and \
            Path(path).suffix.lower() not in (".parquet", ".pq"):
        raise FleetError(f"out={path}: the fleet table is a Parquet file; name it "
                         "fleet.parquet", parameter="out")
