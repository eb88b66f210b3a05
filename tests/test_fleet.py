"""Fleets on Dask: simulated fleets of the 2R robot (plant by Pinocchio's ``pin.aba``, a
viscous friction the model lacks, logs weeks apart), the drift alarm when the friction grows
and none when it is constant, failing logs reported, rows identical to serial runs, the
JSON layout, the Parquet table with the same rows, the report; the drift statistics
against closed-form cases."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import fditk
from fditk.fleet import DRIFT_ALPHA, DriftSeries, FleetError, FleetResult, drift_series, run_fleet
from fditk.fleet.drift import holm
from fditk.io import RobotLog
from fditk.io.arrow import write_robot_log
from plants.computed_torque import ct_log

DAY = 86400.0
T0 = 1.7e9                         # a Unix time (Nov 2023)


def pin_plant_log(robot, fv, *, duration=2.0, dt=1e-3, seed=0, noise_dq=2e-4):
    """The 2R robot as a plant integrated here (RK4 of ``pin.aba``) with a viscous friction
    ``fv`` [N m s/rad] on joint2 that the model lacks, tracking a sinusoid (``pin.rnea``
    feed-forward + PD); the log holds the commanded torque."""
    import pinocchio as pin

    m = robot.model
    d = m.createData()
    rng = np.random.default_rng(seed)
    n = int(round(duration / dt)) + 1
    t = np.arange(n) * dt
    w = np.array([1.3, 2.1]) * (1 + 0.1 * rng.random(2))
    A, ph = np.array([0.8, 1.0]), rng.random(2) * 6
    b = np.array([0.0, fv])
    q, v = A * np.sin(ph), A * w * np.cos(ph)
    Q, V, T = [], [], []
    for s in t:
        qr, dqr = A * np.sin(w * s + ph), A * w * np.cos(w * s + ph)
        tau = pin.rnea(m, d, q, v, -w ** 2 * qr) + 100 * (qr - q) + 20 * (dqr - v)
        Q.append(q.copy())
        V.append(v.copy())
        T.append(tau.copy())

        def f(q_, v_):
            return v_, pin.aba(m, d, q_, v_, tau - b * v_)
        k1 = f(q, v)
        k2 = f(q + dt / 2 * k1[0], v + dt / 2 * k1[1])
        k3 = f(q + dt / 2 * k2[0], v + dt / 2 * k2[1])
        k4 = f(q + dt * k3[0], v + dt * k3[1])
        q = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    V = np.array(V) + noise_dq * rng.standard_normal((n, 2))
    return RobotLog(t, np.array(Q), V, np.array(T), list(robot.joint_names))


def _fleet(folder, frictions, days, fmt="parquet"):
    """Logs of one robot ``days`` apart: Parquet with the start time in the file, CSV with
    it as the file's modification time."""
    robot = fditk.load_robot("planar_2r")
    paths = []
    for i, (fv, day) in enumerate(zip(frictions, days)):
        log = pin_plant_log(robot, fv, seed=i)
        log.start_time = T0 + day * DAY if fmt == "parquet" else None
        p = write_robot_log(folder / f"log{i:02d}.{fmt}", log)
        if fmt == "csv":
            os.utime(p, (T0 + day * DAY, T0 + day * DAY))
        paths.append(str(p))
    return robot, paths


def _rows(ts, vals, sig):
    return [{"path": f"l{i}", "time_unix": T0 + t * DAY, "error": None,
             "effects": [{"effect": "viscous_friction", "joints": ["j2"],
                          "parameters": {"fv": v}, "std": {"fv": s}}]}
            for i, (t, v, s) in enumerate(zip(ts, vals, sig))]


def test_drift_trend_is_the_weighted_line_and_alarms_only_on_change():
    days = np.array([0, 3, 7, 14, 21, 28.0])
    # a friction growing 0.05 N m s/rad per day, identified to +-0.01: the line exactly
    s = drift_series(_rows(days, 1.0 + 0.05 * days, [0.01] * 6))[0]
    assert s.slope_per_day == pytest.approx(0.05, rel=1e-9)
    assert (s.first, s.last) == (pytest.approx(1.0), pytest.approx(1.0 + 0.05 * 28))
    assert s.alarm and s.to_alarm()["logs"] == [f"l{i}" for i in range(6)]
    assert s.to_alarm()["sigma"] == pytest.approx(0.01)
    # constant within its uncertainty: no alarm (values scattered by +-sigma)
    rng = np.random.default_rng(1)
    vals = 2.0 + 0.01 * rng.standard_normal(6)
    s = drift_series(_rows(days, vals, [0.01] * 6))[0]
    assert not s.alarm
    # the slope is the weighted least-squares one (closed form, equal weights here)
    x = days - days[0]
    b = np.sum((x - x.mean()) * (vals - vals.mean())) / np.sum((x - x.mean()) ** 2)
    assert s.slope_per_day == pytest.approx(b, rel=1e-9)
    # a change smaller than the identification uncertainty is no alarm, however regular
    s = drift_series(_rows(days, 2.0 + 1e-4 * days, [0.01] * 6))[0]
    assert not s.alarm
    # two logs: no trend, no alarm; rows that failed are left out
    rows = _rows(days[:2], [1.0, 5.0], [0.01] * 2) + [{"path": "bad", "error": "x",
                                                       "time_unix": T0, "effects": []}]
    s = drift_series(rows)[0]
    assert s.slope_per_day is None and not s.alarm and "a trend needs 3" in s.notes[0]


def test_drift_t_test_has_n_minus_2_dof_and_holm_adjusts_over_the_parameters():
    # Holm's step-down on known p-values (closed form)
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(holm([0.5, 0.9]), [1.0, 1.0])        # monotone in the order
    # one series scattered about a line: the slope's t and its p-value with n - 2 dof
    from scipy import stats

    days = np.array([0, 7, 14, 21, 28.0])
    vals = np.array([1.0, 1.3, 1.1, 1.6, 1.5])
    s = drift_series(_rows(days, vals, [0.01] * 5))[0]
    x = days - days.mean()
    b = np.sum(x * (vals - vals.mean())) / np.sum(x ** 2)
    res = vals - vals.mean() - b * x
    se = np.sqrt(np.sum(res ** 2) / 3 / np.sum(x ** 2))     # scatter >> sigma: estimated
    assert s.dof == 3 and s.t_stat == pytest.approx(b / se, rel=1e-9)
    assert s.p_value == pytest.approx(2 * stats.t.sf(b / se, 3), rel=1e-9)
    assert s.p_adjusted == s.p_value             # one parameter tested: Holm changes nothing
    # t = 2.4 from five logs: p = 0.10 on 3 dof, no alarm at 5 %; the normal quantile would
    # say p = 0.016 and alarm
    assert 2.3 < s.t_stat < 2.5 and 2 * stats.norm.sf(s.t_stat) < DRIFT_ALPHA < s.p_value
    assert s.material and not s.alarm
    # two parameters in one fleet: each p-value is adjusted
    rows = _rows(days, vals, [0.01] * 5)
    for r, v in zip(rows, 2 * vals):
        r["effects"].append({"effect": "coulomb_friction", "joints": ["j2"],
                             "parameters": {"fc": v}, "std": {"fc": 0.01}})
    a, c = drift_series(rows)
    assert a.p_adjusted == pytest.approx(min(1.0, 2 * a.p_value))
    # the alarm's JSON: the keys it had, and its p-values and effect size
    d = s.to_alarm()
    assert set(d) >= {"effect", "joints", "parameter", "first", "last", "slope_per_day",
                      "sigma", "logs"}
    assert d["p_value"] == s.p_value and d["p_value_holm"] == s.p_adjusted
    assert (d["dof"], d["alpha"]) == (3, DRIFT_ALPHA)
    assert d["change"] == pytest.approx(d["last"] - d["first"])
    assert d["relative_change"] == pytest.approx(d["change"] / d["first"])
    assert d["change_sigmas"] == pytest.approx(d["change"] / 0.01)
    json.dumps(FleetResult("diagnose", rows, drift=[a, c]).to_dict(), allow_nan=False)
    with pytest.raises(ValueError, match="alpha=0: a false-alarm rate in"):
        drift_series(rows, alpha=0)


def test_drift_alarms_on_constant_fleets_at_the_stated_rate():
    """500 fleets of 5 weekly logs, 8 constant parameters each, whose estimates scatter 5x
    more than their identification sigma (a log-to-log error no single log shows): the
    family-wise false-alarm rate is at most alpha; the rule |change| > 3 se with a normal
    quantile and no correction raises an alarm in a large share of them."""
    rng = np.random.default_rng(7)
    days = np.array([0, 7, 14, 21, 28.0])
    fleets, params, sigma = 500, 8, 0.01
    alarms = naive = 0
    for _ in range(fleets):
        vals = 1.0 + 5 * sigma * rng.standard_normal((params, days.size))
        rows = [{"path": f"l{i}", "time_unix": T0 + t * DAY, "error": None,
                 "effects": [{"effect": "viscous_friction", "joints": [f"j{k}"],
                              "parameters": {"fv": vals[k, i]}, "std": {"fv": sigma}}
                             for k in range(params)]}
                for i, t in enumerate(days)]
        series = drift_series(rows)
        alarms += any(s.alarm for s in series)
        naive += any(s.material and abs(s.t_stat) > 3 for s in series)
    rate = alarms / fleets
    assert rate <= DRIFT_ALPHA + 3 * np.sqrt(DRIFT_ALPHA * (1 - DRIFT_ALPHA) / fleets)
    assert naive / fleets > 0.2


def _ct_fleet(folder, growth, days=(0, 7, 14, 21, 28)):
    """Five weekly Parquet logs of the 2R arm (Pinocchio's ``aba``, computed-torque tracking
    of a different multisine each week, measurement noise on q and dq) with viscous and
    Coulomb friction on both joints scaled by ``1 + growth * day / 28``."""
    robot = fditk.load_robot("planar_2r")
    paths = []
    for i, day in enumerate(days):
        g = 1.0 + growth * day / days[-1]
        log = ct_log(robot, duration=4.0, seed=i, friction={"joint1": (0.4 * g, 0.8 * g),
                                                            "joint2": (0.3 * g, 0.5 * g)})
        log.start_time = T0 + day * DAY
        paths.append(str(write_robot_log(folder / f"week{i}.parquet", log)))
    return paths


@pytest.mark.slow
def test_fleet_of_five_constant_logs_raises_no_alarm_and_a_growing_one_does(tmp_path):
    """The default level: a constant friction raises no alarm (the estimates scatter by their
    noise and by the week's motion); a friction that grows 10 % over the four weeks raises
    one on each of the four friction parameters, each with its p-value and effect size."""
    (tmp_path / "c").mkdir()
    (tmp_path / "g").mkdir()
    steady = run_fleet("diagnose", _ct_fleet(tmp_path / "c", 0.0), robot="planar_2r",
                       workers=0)
    assert not steady.failed
    tested = [s for s in steady.drift if s.p_value is not None]
    assert len(tested) >= 4 and steady.to_dict()["drift_alarms"] == []
    grow = run_fleet("diagnose", _ct_fleet(tmp_path / "g", 0.1), robot="planar_2r",
                     workers=0)
    alarms = grow.to_dict()["drift_alarms"]
    got = {(a["effect"], a["joints"][0]): a for a in alarms}
    assert set(got) >= {(e, j) for e in ("viscous_friction", "coulomb_friction")
                        for j in ("joint1", "joint2")}
    for a in got.values():
        assert a["p_value_holm"] <= DRIFT_ALPHA and a["p_value"] <= a["p_value_holm"]
        assert a["relative_change"] == pytest.approx(0.1, abs=0.04)
        assert a["change_sigmas"] > 3
    assert "DRIFT ALARM" in grow.summary() and "after Holm" in grow.summary()


def test_fleet_refuses_what_it_cannot_run(tmp_path):
    with pytest.raises(FleetError, match="exactly one of robot"):
        run_fleet("diagnose", ["a.csv"])
    with pytest.raises(FleetError, match="no logs"):
        run_fleet("diagnose", [], robot="planar_2r")
    with pytest.raises(FleetError, match="kind='fit'"):
        run_fleet("fit", ["a.csv"], robot="planar_2r")
    with pytest.raises(FleetError, match="not both"):
        run_fleet("diagnose", ["a.csv"], robot="planar_2r", scheduler="tcp://x:1", workers=2)
    with pytest.raises(FleetError, match="nominal_until=SECONDS"):
        run_fleet("detect", ["a.csv"], robot="planar_2r", workers=0)
    # a log that does not exist is a row with its error, not a crash
    res = run_fleet("diagnose", [tmp_path / "none.csv"], robot="planar_2r", workers=0)
    assert res.rows[0]["error"].startswith("LogFormatError:") and "no such file" in \
        res.rows[0]["error"]


@pytest.mark.slow
def test_fleet_growing_friction_raises_drift_alarm_on_local_dask(tmp_path):
    """An existing cluster of 2 in-process Dask workers; friction 1.0 -> 2.0 over four
    weeks; one broken log."""
    from fditk.diagnosis import diagnose_logs
    from fditk.io import read_robot_log

    days = [0, 9, 18, 27]
    robot, paths = _fleet(tmp_path, [1.0, 4 / 3, 5 / 3, 2.0], days)
    bad = tmp_path / "broken.csv"
    bad.write_text("t,q_joint1,dq_joint1,tau_joint1\n0,0,0,0\n0.001,0,0,0\n0.0005,0,0,0\n")
    logs = paths[:2] + [str(bad)] + paths[2:]
    seen = []
    from distributed import LocalCluster

    # an existing cluster, reached through its scheduler's address
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        res = run_fleet("diagnose", logs, robot="planar_2r",
                        scheduler=cluster.scheduler_address,
                        progress=lambda k, n, p: seen.append((k, n)))
    assert res.workers == 2 and res.scheduler == cluster.scheduler_address
    assert seen[-1] == (5, 5)
    out = res.to_dict()
    json.dumps(out, allow_nan=False)
    assert set(out) >= {"logs", "drift_alarms", "scheduler", "workers"}
    assert [r["path"] for r in out["logs"]] == logs
    for r in out["logs"]:
        assert set(r) >= {"path", "time", "robot", "samples", "effects", "residual_rms",
                          "residual_rms_after", "events", "error"}
    broken = out["logs"][2]
    assert broken["error"].startswith("LogFormatError:") and "strictly increasing" in \
        broken["error"]
    good = [r for r in out["logs"] if not r["error"]]
    assert len(good) == 4 and good[0]["time"].startswith("2023-11-14")
    # each row is what a serial diagnosis of that log gives
    for i in (0, 3):
        ref = diagnose_logs(robot, [read_robot_log(paths[i])]).to_dict()
        assert good[i]["effects"] == ref["effects"]
        assert good[i]["residual_rms_after"] == ref["residual_rms_after"]
    fv = [r["effects"][0]["parameters"]["fv"] for r in good]
    np.testing.assert_allclose(fv, [1.0, 4 / 3, 5 / 3, 2.0], rtol=0.05)
    [alarm] = out["drift_alarms"]
    assert (alarm["effect"], alarm["joints"], alarm["parameter"]) == \
        ("viscous_friction", ["joint2"], "fv")
    assert alarm["slope_per_day"] == pytest.approx(1.0 / 27, rel=0.1)
    assert alarm["last"] - alarm["first"] > 3 * alarm["sigma"] and len(alarm["logs"]) == 4
    # the Parquet table holds the same rows
    table = res.write_parquet(tmp_path / "fleet.parquet")
    rows = FleetResult.read_rows(table)
    assert len(rows) == 5
    for a, b in zip(rows, out["logs"]):
        for k in ("path", "robot", "samples", "effects", "residual_rms", "residual_rms_after",
                  "events", "error"):
            assert a[k] == b[k], k
        assert (a["time"] is None) == (b["time"] is None)
    rep = res.write_report(tmp_path / "rep")
    html = rep.read_text()
    assert "DRIFT ALARM" in html and "data:image/png;base64," in html
    assert (tmp_path / "rep" / "drift_viscous_friction_joint2.png").is_file()


@pytest.mark.slow
def test_cli_fleet_constant_friction_no_alarm_on_process_cluster(tmp_path):
    """The command line on a LocalCluster of 2 worker processes; CSV logs dated by their
    files, a constant friction: no drift alarm; then fleet detect."""
    _, paths = _fleet(tmp_path, [1.5] * 3, [0, 9, 18], fmt="csv")
    cmd = [sys.executable, "-m", "fditk.cli", "fleet", "diagnose", *paths, "--robot", "planar_2r",
           "--workers", "2", "--out", str(tmp_path / "f.parquet"), "--report",
           str(tmp_path / "rep"), "--json", str(tmp_path / "f.json")]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    out = json.loads((tmp_path / "f.json").read_text())
    assert out["workers"] == 2 and out["scheduler"].startswith("tcp://")
    assert out["drift_alarms"] == []
    assert all(not r["error"] for r in out["logs"]) and len(out["logs"]) == 3
    assert out["logs"][1]["time"].startswith("2023-11-23")       # the file's date
    fv = [r["effects"][0]["parameters"]["fv"] for r in out["logs"]]
    np.testing.assert_allclose(fv, 1.5, rtol=0.05)
    assert "steady: viscous_friction@joint2 fv" in p.stdout
    assert (tmp_path / "rep" / "report.html").is_file()
    # the table is not replaced without --force
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 2 and "exists; pass --force" in p.stderr
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "fleet", "detect", paths[0],
                        "--robot", "planar_2r", "--nominal-until", "1.2", "--workers", "2",
                        "--json", str(tmp_path / "d.json")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    d = json.loads((tmp_path / "d.json").read_text())
    assert [r["error"] for r in d["logs"]] == [None]
    assert all(set(r["residual_rms"]) == {"joint1", "joint2"} for r in d["logs"])


# ------------------------------------------------- options before the cluster, schedulers
class _Server:
    """A TCP server on this machine that is not Dask: it sends junk, or waits silently
    (as an HTTP server waits for a request)."""

    def __init__(self, junk):
        import socket
        import threading

        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.conns = []

        def serve():
            while True:
                try:
                    c, _ = self.sock.accept()
                except OSError:
                    return
                self.conns.append(c)
                if junk:
                    c.sendall(b"\xff" * 64)
        threading.Thread(target=serve, daemon=True).start()

    def close(self):
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.mark.parametrize("junk, match", [
    (True, r"answered, but not as a Dask scheduler \(its first message claims "
           r"18446744073709551615 bytes\)"),
    (False, r"no Dask handshake came within 1 s \(another kind of server, e.g. HTTP")])
def test_a_server_that_is_not_dask_is_refused_quickly(monkeypatch, junk, match):
    """Before: junk made Dask try to allocate 3 EiB, a silent server hung past the
    timeout."""
    import time

    import fditk.fleet.core as fc

    monkeypatch.setattr(fc, "CONNECT_TIMEOUT", 1.0)
    server = _Server(junk)
    try:
        t0 = time.monotonic()
        with pytest.raises(FleetError, match=match):
            run_fleet("diagnose", ["a.csv"], robot="planar_2r", scheduler=server.address)
        assert time.monotonic() - t0 < 10
    finally:
        server.close()


@pytest.mark.parametrize("address", ["notaurl", "http://host:8786", "tcp://host",
                                     "tcp://host:99999", "tcp://a b:1"])
def test_a_scheduler_that_is_not_an_address_is_refused(tmp_path, address):
    with pytest.raises(FleetError, match=r"not a Dask scheduler address|port 99999"):
        run_fleet("diagnose", ["a.csv"], robot="planar_2r", scheduler=address)
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "fleet", "diagnose", "a.csv",
                        "--robot", "planar_2r", "--scheduler", address, "--json",
                        tmp_path / "f.json"], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2 and "--scheduler" in p.stderr and "Traceback" not in p.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kw, match", [
    (dict(gain=float("nan")), r"gain=nan: must be a finite number > 0"),
    (dict(gain=-3.0), r"gain=-3.0: must be"),
    (dict(kind="detect", nominal_until=float("inf")), r"nominal_until=inf: must be a finite "
                                                      r"number >= 0 s"),
    (dict(kind="detect", nominal_until=1.0, margin=float("nan")), r"margin=nan"),
    (dict(kind="detect", nominal_until=1.0, t_set=-0.5), r"t_set=-0.5: must be a finite number "
                                                         r">= 0 s"),
    (dict(kind="detect", nominal="missing.csv"), r"nominal=missing.csv: no such file"),
    (dict(model="missing.toml", robot=None), r"missing.toml: no such model file"),
])
def test_fleet_options_are_checked_before_any_cluster_starts(monkeypatch, kw, match):
    import fditk.fleet.core as fc

    def no_cluster(*a, **k):
        raise AssertionError("a cluster was started")
    monkeypatch.setattr(fc, "_client", no_cluster)
    kind = kw.pop("kind", "diagnose")
    kw.setdefault("robot", "planar_2r")
    with pytest.raises(fditk.errors.FditkError, match=match):
        run_fleet(kind, ["a.csv"], workers=2, **kw)


def test_cli_fleet_with_a_nan_gain_runs_nothing_and_writes_nothing(tmp_path):
    """Before: the whole fleet ran, then exit 2 with its JSON and Parquet written."""
    import shutil
    from pathlib import Path

    log = tmp_path / "log.csv"
    shutil.copy(Path(__file__).resolve().parents[1] / "examples" / "data" /
                "planar_2r_faults.csv", log)
    for gain in ("nan", "inf", "-1"):
        p = subprocess.run([sys.executable, "-m", "fditk.cli", "fleet", "diagnose", log,
                            "--robot", "planar_2r", f"--gain={gain}", "--out",
                            tmp_path / "f.parquet", "--json", tmp_path / "f.json"],
                           capture_output=True, text=True)
        assert p.returncode == 2 and "--gain" in p.stderr and "Traceback" not in p.stderr
        assert sorted(tmp_path.iterdir()) == [log]


def test_cli_fleet_where_every_log_fails_writes_nothing(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q_joint1,dq_joint1,tau_joint1\n0,0,0,0\n0.001,0,0,0\n0.0005,0,0,0\n")
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "fleet", "diagnose", bad, "--robot",
                        "planar_2r", "--workers", "1", "--out", tmp_path / "f.parquet",
                        "--json", tmp_path / "f.json"], capture_output=True, text=True)
    assert p.returncode == 2 and "every log of the fleet failed" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr and sorted(tmp_path.iterdir()) == [bad]


@pytest.mark.parametrize("value", [b"nan", b"inf"])
def test_a_nan_start_time_is_that_log_failing_not_the_fleet(tmp_path, value):
    """Before: a Parquet ``fditk.start_time`` of nan/inf killed the fleet after all its
    compute (writing the table)."""
    import pyarrow.parquet as pq

    robot = fditk.load_robot("planar_2r")
    good = write_robot_log(tmp_path / "good.parquet", pin_plant_log(robot, 1.0, duration=1.0))
    table = pq.read_table(good)
    bad = tmp_path / "bad.parquet"
    pq.write_table(table.replace_schema_metadata({b"fditk.start_time": value}), bad)
    res = run_fleet("diagnose", [good, bad], robot="planar_2r", workers=0)
    assert res.rows[0]["error"] is None
    assert "fditk.start_time" in res.rows[1]["error"] and "not a Unix time" in \
        res.rows[1]["error"]
    res.write_parquet(tmp_path / "f.parquet")
    assert len(FleetResult.read_rows(tmp_path / "f.parquet")) == 2
