"""Log reading errors and the command line (through a subprocess)."""
import json
import subprocess
import sys

import numpy as np
import pytest

import fditk
from fditk.io import read_robot_log

from conftest import pin_reference_residual, random_log, shared_file


def _write_log(path, robot, n=200, seed=0):
    t, q, dq, tau = random_log(robot, n, seed)
    cols = {"t": t}
    for kind, arr in (("q", q), ("dq", dq), ("tau", tau)):
        for i, j in enumerate(robot.joint_names):
            cols[f"{kind}_{j}"] = arr[:, i]
    cols["temperature"] = np.full(n, 30.0)
    fditk.write_csv(path, cols)
    return t, q, dq, tau


def _fditk(*args):
    return subprocess.run([sys.executable, "-m", "fditk.cli", *map(str, args)],
                          capture_output=True, text=True)


def test_read_log_and_errors(tmp_path):
    robot = fditk.load_robot("planar_2r")
    f = tmp_path / "log.csv"
    t, q, dq, tau = _write_log(f, robot)
    log = read_robot_log(f)
    assert log.joints == ["joint1", "joint2"] and log.q.shape == (200, 2)
    np.testing.assert_array_equal(log.tau, tau)
    assert list(log.extra) == ["temperature"]
    text = f.read_text().splitlines()

    def bad(lines, match):
        g = tmp_path / "bad.csv"
        g.write_text("\n".join(lines) + "\n")
        with pytest.raises(fditk.LogFormatError, match=match):
            read_robot_log(g)

    row = text[5].split(",")
    row[3] = "nan"
    bad(text[:5] + [",".join(row)] + text[6:], r"bad.csv, line 6, column 'dq_joint1'.*NaN")
    row = text[5].split(",")
    row[2] = "abc"
    bad(text[:5] + [",".join(row)] + text[6:], r"line 6, column 'q_joint2': 'abc' is not a number")
    bad([text[0]] + text[1:4] + [text[2]] + text[5:], r"line 5, column 't'.*strictly increasing")
    bad([text[0].replace("tau_joint2", "torque2")] + text[1:], r"column 'tau_joint2' is missing")
    bad([text[0].replace("t,", "time,", 1)] + text[1:], r"no column 't'")
    bad([], "empty")
    with pytest.raises(fditk.LogFormatError, match="no such file"):
        read_robot_log(tmp_path / "missing.csv")


def test_cli_residual_matches_api(tmp_path):
    robot = fditk.load_robot("planar_2r")
    log = tmp_path / "log.csv"
    t, q, dq, tau = _write_log(log, robot)
    out, js, rep = tmp_path / "r.csv", tmp_path / "s.json", tmp_path / "rep"
    # the method explicit: the comparison holds whatever the default
    proc = _fditk("residual", log, "--robot", "planar_2r", "--gain", 30, "--method", "trapezoid",
                  "--out", out, "--json", js, "--report", rep)
    assert proc.returncode == 0, proc.stderr
    assert "temperature" in proc.stdout        # ignored columns are named
    s = json.loads(js.read_text())
    assert s["joints"] == ["joint1", "joint2"] and s["samples"] == 200
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    ref = pin_reference_residual(robot, t, q, dq, tau, 30.0, method="trapezoid")
    assert s["method"] == "trapezoid"
    np.testing.assert_allclose(data[:, 1:], ref, atol=1e-9)
    assert s["residual_rms"]["joint2"] == pytest.approx(np.sqrt(np.mean(ref[:, 1] ** 2)))
    html = (rep / "report.html").read_text()
    assert "data:image/png;base64," in html and (rep / "residuals.png").is_file()
    # no silent overwrite, never of the input
    proc = _fditk("residual", log, "--robot", "planar_2r", "--out", out)
    assert proc.returncode == 2 and "--force" in proc.stderr
    proc = _fditk("residual", log, "--robot", "planar_2r", "--out", log, "--force")
    assert proc.returncode == 2 and "input file" in proc.stderr
    assert read_robot_log(log).n_samples == 200


def test_cli_errors_name_the_problem(tmp_path):
    robot = fditk.load_robot("planar_2r")
    log = tmp_path / "log.csv"
    _write_log(log, robot)
    p = _fditk("residual", log, "--robot", "nosuchbot", "--out", tmp_path / "x.csv")
    assert p.returncode == 2 and "nosuchbot" in p.stderr and "Traceback" not in p.stderr
    p = _fditk("residual", log, "--robot", "ur5", "--out", tmp_path / "x.csv")
    assert p.returncode == 2 and "no column for any joint" in p.stderr
    p = _fditk("residual", log, "--robot", "planar_2r", "--gain", -3)
    assert p.returncode == 2 and "gain must be positive" in p.stderr
    p = _fditk("--help")
    assert p.returncode == 0 and "residual" in p.stdout and "codegen" in p.stdout
    p = _fditk("residual", "--help")
    assert p.returncode == 0 and "--robot" in p.stdout


def test_main_exit_codes(tmp_path, capsys, monkeypatch):
    """A FditkError exits 2 with ``fditk <cmd>: error: <msg>``; a bug surfaces as itself."""
    import fditk.cli.detect as detect_cmd
    from fditk.cli import UserError, main
    from fditk.errors import FditkError, OutputExistsError

    robot = fditk.load_robot("planar_2r")
    log = tmp_path / "log.csv"
    _write_log(log, robot)
    # a library error (DetectionError: no sample before nominal_until)
    assert main(["detect", str(log), "--robot", "planar_2r", "--nominal-until", "-1"]) == 2
    err = capsys.readouterr().err
    # ... with the library's parameter spelled as the command's flag
    assert err.startswith("fditk detect: error: --nominal-until -1.0: only 0 samples")
    # the CLI's own error and an OutputExistsError (a FileExistsError too) the same way
    assert issubclass(UserError, FditkError) and issubclass(UserError, ValueError)
    assert main(["detect", str(log), "--robot", "planar_2r"]) == 2
    assert "error: give exactly one of --nominal-until" in capsys.readouterr().err

    def refuse(args):
        raise OutputExistsError("x.json exists; pass force=True to replace it", parameter="force")

    monkeypatch.setattr(detect_cmd, "cmd_isolability", refuse)
    assert main(["isolability", "--robot", "planar_2r"]) == 2
    # (every command has --force: the library's parameter is spelled as the flag)
    assert capsys.readouterr().err == \
        "fditk isolability: error: x.json exists; pass --force to replace it\n"
    # a bug, even a plain ValueError, is not turned into a user error
    for exc in (ZeroDivisionError("division by zero"), ValueError("a bug")):
        def bug(args, exc=exc):
            raise exc
        monkeypatch.setattr(detect_cmd, "cmd_isolability", bug)
        with pytest.raises(type(exc)):
            main(["isolability", "--robot", "planar_2r"])


def test_library_parameters_spelled_as_flags():
    from fditk.cli import _flag_words, _flags_of, build_parser
    from fditk.errors import DetectionError, OutputExistsError, SimulationError

    flags = _flags_of(build_parser(), "residual")
    assert flags["force"] == "--force" and flags["gain"] == "--gain"
    assert "nominal_until" not in flags
    assert _flags_of(build_parser(), "bank")["force"] == "--force"      # a sub-command's
    exists = OutputExistsError("out.csv exists; pass force=True to replace it", parameter="force")
    assert _flag_words(exists, flags) == "out.csv exists; pass --force to replace it"
    until = DetectionError("nominal_until=-1.0: only 0 samples; give nominal_until=2",
                           parameter="nominal_until")
    assert _flag_words(until, {"nominal_until": "--nominal-until"}) == \
        "--nominal-until -1.0: only 0 samples; give --nominal-until 2"
    # the error says which words are parameters: others are left as they are, even when
    # the command has a flag of that name
    both = SimulationError("gain=50 1/s with dt=0.045 s", parameter="dt")
    assert _flag_words(both, flags | {"dt": "--dt"}) == "gain=50 1/s with --dt 0.045 s"
    # names the command has no flag for are left as they are
    axes = DetectionError("ft_axes=(0,): one axis per joint", parameter="ft_axes")
    assert _flag_words(axes, flags) == "ft_axes=(0,): one axis per joint"
    assert _flag_words(DetectionError("gain=5 is odd"), flags) == "gain=5 is odd"


_PATCHED_MAIN = """
import sys
import fditk.cli.detect as d
from fditk.cli import main
def bug(args):
    1 / 0
def chatty(args):
    for k in range(200000):
        print("line", k)
    open(sys.argv[1], "w").write("written after printing")
d.cmd_isolability = {func}
sys.exit(main(["isolability", "--robot", "planar_2r"]))
"""


def test_main_bug_traceback_and_broken_pipe(tmp_path):
    p = subprocess.run([sys.executable, "-c", _PATCHED_MAIN.format(func="bug")],
                       capture_output=True, text=True)
    assert p.returncode == 1 and "Traceback" in p.stderr and "ZeroDivisionError" in p.stderr
    assert "fditk isolability: error" not in p.stderr
    # output piped into a reader that stops (| head -1): no traceback, no noise, and the
    # command goes on to write what it writes after printing (its --json, reports)
    marker = tmp_path / "after.txt"
    proc = subprocess.Popen([sys.executable, "-c", _PATCHED_MAIN.format(func="chatty"),
                             str(marker)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline() == "line 0\n"
    proc.stdout.close()
    err = proc.stderr.read()
    proc.stderr.close()
    assert proc.wait(timeout=60) == 0
    assert err == ""
    assert marker.read_text() == "written after printing"


def test_cli_locks_joints_missing_from_log(tmp_path):
    robot = fditk.load_robot("ur5", lock=["wrist_3_joint"])
    log = tmp_path / "log.csv"
    _write_log(log, robot)
    p = _fditk("residual", log, "--robot", "ur5", "--json", tmp_path / "s.json")
    assert p.returncode == 0, p.stderr
    assert "wrist_3_joint" in p.stdout and "locked" in p.stdout
    s = json.loads((tmp_path / "s.json").read_text())
    assert "wrist_3_joint" in s["locked_joints"] and len(s["joints"]) == 5


def test_real_panda_log(tmp_path):
    """Real Panda log: the CLI, generated C and Pinocchio agree; the model explains most torque."""
    path = shared_file("panda_gaz2019", "panda_exciting_traj1.csv")
    js = tmp_path / "s.json"
    p = _fditk("residual", path, "--robot", "panda", "--method", "trapezoid", "--json", js)
    assert p.returncode == 0, p.stderr
    s = json.loads(js.read_text())
    assert s["samples"] == 20544 and s["backend"] == "c"
    robot = fditk.load_robot("panda")
    log = read_robot_log(path, robot.joint_names)
    r = fditk.MomentumResidual(robot, method="trapezoid").run(log.t, log.q, log.dq, log.tau)
    ref = pin_reference_residual(robot, log.t, log.q, log.dq, log.tau, 50.0, method="trapezoid")
    np.testing.assert_allclose(r, ref, atol=1e-9)
    for i, j in enumerate(robot.joint_names):
        assert s["residual_rms"][j] == pytest.approx(np.sqrt(np.mean(r[:, i] ** 2)), rel=1e-9)
    # the nominal model explains most of the measured torque, not all (friction, inertias)
    assert np.linalg.norm(r) < 0.3 * np.linalg.norm(log.tau)
    assert all(v > 0.1 for v in s["residual_rms"].values())


def test_all_names_exist():
    for name in fditk.__all__:
        assert hasattr(fditk, name), name
    assert len(set(fditk.__all__)) == len(fditk.__all__)


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["parquet", "feather"])
def test_cli_residual_names_the_columns_it_does_not_read(tmp_path, fmt):
    """The residual of a Parquet/Feather log with extra columns (read with them projected
    away) is that of the same log without them, and the note and the JSON name them."""
    import pyarrow as pa
    import pyarrow.feather as pf
    import pyarrow.parquet as pq

    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, 200, 1)
    cols = {"t": t}
    for kind, arr in (("q", q), ("dq", dq), ("tau", tau)):
        for i, j in enumerate(robot.joint_names):
            cols[f"{kind}_{j}"] = arr[:, i]
    wide = dict(cols, **{f"aux_{i}": np.full(200, float(i)) for i in range(30)})
    outs = {}
    for name, c in (("narrow", cols), ("wide", wide)):
        path = tmp_path / f"{name}.{fmt}"
        (pq.write_table if fmt == "parquet" else pf.write_feather)(pa.table(c), path)
        out, js = tmp_path / f"{name}_r.csv", tmp_path / f"{name}.json"
        proc = _fditk("residual", path, "--robot", "planar_2r", "--gain", 30, "--out", out,
                      "--json", js)
        assert proc.returncode == 0, proc.stderr
        outs[name] = (np.loadtxt(out, delimiter=",", skiprows=1), json.loads(js.read_text()),
                      proc.stdout)
    np.testing.assert_array_equal(outs["wide"][0], outs["narrow"][0])
    assert outs["narrow"][1]["ignored_columns"] == []
    assert outs["wide"][1]["ignored_columns"] == [f"aux_{i}" for i in range(30)]
    assert "aux_0" in outs["wide"][2] and "aux_29" in outs["wide"][2]
