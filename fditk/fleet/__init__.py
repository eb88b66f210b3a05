"""Fleets of logs on Dask: many logs of many robots over weeks, each log a task on a
``dask.distributed`` cluster; one row per log and the drift of every identified parameter.

Modules: :mod:`~fditk.fleet.tasks` (what a worker runs on one log),
:mod:`~fditk.fleet.drift` (trends, uncertainties, alarms), :mod:`~fditk.fleet.result`
(:class:`FleetResult`: JSON, Parquet, summary, report), :mod:`~fditk.fleet.core`
(:func:`run_fleet`).
"""
from fditk.fleet.core import KINDS, FleetError, check_fleet_out, run_fleet
from fditk.fleet.drift import DRIFT_ALPHA, DRIFT_K, DriftSeries, drift_series
from fditk.fleet.result import ROW_KEYS, FleetResult
from fditk.fleet.tasks import detect_task, diagnose_task, log_time

__all__ = ["run_fleet", "FleetResult", "FleetError", "DriftSeries", "drift_series", "DRIFT_K",
           "DRIFT_ALPHA",
           "KINDS", "ROW_KEYS", "diagnose_task", "detect_task", "log_time", "check_fleet_out"]
