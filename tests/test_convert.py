"""``fditk convert``: between CSV, gzip CSV, Parquet and Feather, from ROS bags; outputs
follow the one output rule (never an input, not replaced without --force)."""
import json

import numpy as np
import pytest
from test_bags import JOINTS, T0, write_bag

from fditk.cli import main
from fditk.io import RobotLog, read_robot_log
from fditk.io.arrow import write_robot_log


def test_convert_chain_keeps_every_number(tmp_path, capsys):
    rng = np.random.default_rng(0)
    n = 300
    log = RobotLog(np.arange(n) * 2e-3, rng.normal(size=(n, 2)), rng.normal(size=(n, 2)),
                   rng.normal(size=(n, 2)), ["a", "b"], {"current_a": rng.normal(size=n)})
    src = write_robot_log(tmp_path / "log.csv", log)
    chain = [src] + [tmp_path / f"log.{s}" for s in ("parquet", "feather", "csv.gz")]
    for a, b in zip(chain, chain[1:]):
        assert main(["convert", str(a), str(b)]) == 0
    back = read_robot_log(chain[-1])
    for k in ("t", "q", "dq", "tau"):
        np.testing.assert_array_equal(getattr(back, k), getattr(log, k))
    np.testing.assert_array_equal(back.extra["current_a"], log.extra["current_a"])
    out = capsys.readouterr().out
    assert "300 samples of joints ['a', 'b']" in out


def test_convert_bag_keeps_its_start_time(tmp_path):
    bag = write_bag(tmp_path / "run.bag", "bag", n=200)
    out = tmp_path / "run.parquet"
    assert main(["convert", str(bag), str(out), "--topic", "/joint_states", "--json",
                 str(tmp_path / "c.json")]) == 0
    log = read_robot_log(out, JOINTS)
    assert log.start_time == T0 and log.n_samples == 200
    np.testing.assert_array_equal(log.q, read_robot_log(bag, JOINTS).q)
    d = json.loads((tmp_path / "c.json").read_text())
    assert d["samples"] == 200 and d["start_time"] == T0


def test_convert_refuses(tmp_path, capsys):
    src = tmp_path / "a.csv"
    src.write_text("t,q_a,dq_a,tau_a\n0,0,0,0\n0.001,0,0,0\n0.002,0,0,0\n")
    dst = tmp_path / "a.parquet"
    assert main(["convert", str(src), str(dst)]) == 0
    for argv, match in [
        (["convert", str(src), str(dst)], "exists; pass --force"),
        (["convert", str(src), str(src)], "that is an input file"),
        (["convert", str(src), str(tmp_path / "a.bag")], "does not write them"),
        (["convert", str(src), str(tmp_path / "a.xlsx")], "writes logs as .csv, .csv.gz"),
        (["convert", str(tmp_path / "none.csv"), str(tmp_path / "b.csv")], "no such file"),
        (["convert", str(src), str(tmp_path / "b.csv"), "--topic", "/js"],
         "names a stream of a ROS bag"),
    ]:
        capsys.readouterr()
        assert main(argv) == 2, argv
        assert match in capsys.readouterr().err
    assert main(["convert", str(src), str(dst), "--force"]) == 0


@pytest.mark.slow
def test_detect_and_diagnose_read_every_format_alike(tmp_path, capsys):
    """The commands read Parquet, Feather and gzip CSV as the CSV: the same JSON."""
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "examples" / "data" / "planar_2r_faults.csv"
    outs = {}
    for suffix in ("csv", "feather", "parquet", "csv.gz"):
        log = src if suffix == "csv" else tmp_path / f"faults.{suffix}"
        if suffix != "csv":
            assert main(["convert", str(src), str(log)]) == 0
        j = tmp_path / f"{suffix}.json"
        assert main(["detect", str(log), "--robot", "planar_2r", "--nominal-until", "10",
                     "--json", str(j)]) == 0
        d = json.loads(j.read_text())
        assert d.pop("log") == str(log)
        d["thresholds_from"] = d["thresholds_from"].replace(str(log), "LOG")
        outs[suffix] = d
    assert outs["csv"]["events"] and all(o == outs["csv"] for o in outs.values())
    j = tmp_path / "diag.json"
    assert main(["diagnose", str(tmp_path / "faults.parquet"), "--robot", "planar_2r",
                 "--json", str(j)]) == 0
    assert json.loads(j.read_text())["samples"] == outs["csv"]["samples"]
