"""Bad input: every case gets a clear error naming the file, column or parameter, and no
input file changes (issue "nothing lost, nothing silent").

Here: outputs (never an input, never two on one path, never replaced without --force,
never a special file, folders checked first), log formats, time units, gaps, degrees and
URDF bodies, through the API and the ``fditk`` command in a subprocess. Each room keeps
its own cases beside it: ``test_residual_bad_input.py`` (gains, non-finite samples, the
online residual, damaged cached libraries in ``test_codegen.py``),
``test_detect_bad_input.py`` (nominal windows, detection parameters, the lecture
example's exact events), ``test_diagnose_bad_input.py`` (unexcited logs, effect domains
however a model is given), ``test_cosim_bank_bad_input.py`` (co-simulation steps, windows
and faults; bank parameters and unexcited modes), ``test_outputs.py`` (the output rule
and the atomic, strict-JSON writer)."""
import gzip
import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fditk
from fditk.errors import LogFormatError, RobotModelError
from fditk_models import model_path
from conftest import shared_file

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "examples" / "data"
LOG = DATA / "planar_2r_faults.csv"


def digest(paths):
    return {str(p): hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in paths}


def fditk_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "fditk.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


# ------------------------------------------------------------------ URDF bodies
def _edited_urdf(tmp_path, old, new):
    text = Path(model_path("planar_2r.urdf")).read_text()
    assert old in text
    f = tmp_path / "arm.urdf"
    f.write_text(text.replace(old, new, 1))
    return f


@pytest.mark.parametrize("old, new, match", [
    ('<mass value="3.0"/>', '<mass value="-3"/>', r"link 'link2' has mass -3\.0.*>= 0 kg"),
    ('iyy="0.04"', 'iyy="nan"', r"link 'link2' has a non-finite"),
    ('iyy="0.1042"', 'iyy="-0.5"', r"link 'link1'.*negative principal moment"),
    ('ixx="0.0001" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.04"',
     'ixx="0.0001" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.04"',
     r"link 'link2'.*triangle inequality"),
    ('<mass value="5.0"/>', '<mass value="five"/>', r"link 'link1'.*cannot be read"),
])
def test_impossible_bodies_are_refused_naming_the_link(tmp_path, old, new, match):
    f = _edited_urdf(tmp_path, old, new)
    before = digest([f])
    with pytest.raises(RobotModelError, match=match):
        fditk.load_robot(str(f))
    p = fditk_cli("residual", LOG, "--robot", f)
    assert p.returncode == 2 and "link" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert digest([f]) == before


# ------------------------------------------------------------------ log formats
def _write(tmp_path, name, data: bytes):
    f = tmp_path / name
    f.write_bytes(data)
    return f


def test_gzip_and_bom_read_like_plain_csv(tmp_path):
    plain = fditk.read_robot_log(LOG)
    gz = _write(tmp_path, "log.csv.gz", gzip.compress(LOG.read_bytes()))
    bom = _write(tmp_path, "bom.csv", b"\xef\xbb\xbf" + LOG.read_bytes())
    odd = _write(tmp_path, "noext", gzip.compress(LOG.read_bytes()))   # gzip by content
    for f in (gz, bom, odd):
        log = fditk.read_robot_log(f)
        assert log.joints == plain.joints
        np.testing.assert_array_equal(log.q, plain.q)
        np.testing.assert_array_equal(log.t, plain.t)


@pytest.mark.parametrize("name, data, match", [
    ("semi.csv", b"t;q_joint1;dq_joint1;tau_joint1\n0;0;0;0\n", r"separated by ';'"),
    ("tab.csv", b"t\tq_joint1\tdq_joint1\n0\t0\t0\n", r"separated by tab"),
    ("empty.csv", b"", r"empty file"),
    ("bin.csv", bytes(range(256)) * 4, r"binary file"),
    ("latin.csv", "t,q_joint1\n0,\xe9\n".encode("latin-1"), r"not UTF-8"),
    ("badgz.csv.gz", b"\x1f\x8b\x08\x00garbage", r"damaged gzip|cannot be read"),
])
def test_unreadable_files_are_named(tmp_path, name, data, match):
    f = _write(tmp_path, name, data)
    with pytest.raises(LogFormatError, match=match) as exc:
        fditk.read_robot_log(f)
    assert str(f) in str(exc.value)


def test_directory_and_missing_file(tmp_path):
    with pytest.raises(LogFormatError, match="is a directory"):
        fditk.read_robot_log(tmp_path)
    with pytest.raises(LogFormatError, match="no such file"):
        fditk.read_robot_log(tmp_path / "nope.csv")


# ------------------------------------------------------------------ time and units
def _log_columns(**change):
    log = fditk.read_robot_log(LOG)
    cols = {"t": log.t}
    for i, j in enumerate(log.joints):
        cols[f"q_{j}"], cols[f"dq_{j}"], cols[f"tau_{j}"] = log.q[:, i], log.dq[:, i], log.tau[:, i]
    cols.update(change)
    return cols


def test_time_in_milliseconds_is_refused(tmp_path):
    cols = _log_columns()
    cols["t"] = cols["t"] * 1000.0
    f = fditk.write_csv(tmp_path / "ms.csv", cols)
    with pytest.raises(LogFormatError, match=r"column 't'.*median sample interval is 2 s.*"
                                             r"milliseconds"):
        fditk.read_robot_log(f)


def test_a_gap_is_refused_with_its_line(tmp_path):
    cols = _log_columns()
    t = cols["t"].copy()
    t[5000:] += 1000.0
    cols["t"] = t
    f = fditk.write_csv(tmp_path / "gap.csv", cols)
    with pytest.raises(LogFormatError, match=r"line 5002: a gap of 1000 s.*split the log"):
        fditk.read_robot_log(f)


def test_degrees_are_recognised():
    from fditk.model.log_checks import check_positions

    robot = fditk.load_robot("panda")
    panda = shared_file("panda_gaz2019", "panda_exciting_traj1.csv")
    log = fditk.read_robot_log(panda, robot.joint_names)
    check_positions(robot, log)                      # the real log is in radians
    log.q = np.rad2deg(log.q)
    with pytest.raises(LogFormatError, match=r"q_panda_joint\d.*outside the joint limits.*"
                                             r"looks like it holds degrees"):
        check_positions(robot, log)


# ------------------------------------------------------------------ outputs
def _copy_log(tmp_path, name="v.csv"):
    f = tmp_path / name
    f.write_bytes(LOG.read_bytes())
    return f


@pytest.mark.parametrize("args", [
    ["residual", "{log}", "--robot", "planar_2r", "--json", "{log}"],
    ["residual", "{log}", "--robot", "planar_2r", "--json", "{log}", "--force"],
    ["residual", "{log}", "--robot", "planar_2r", "--out", "{link}", "--force"],
    ["residual", "{log}", "--robot", "planar_2r", "--out", "{hard}", "--force"],
    ["detect", "{log}", "--robot", "planar_2r", "--nominal", "{log}", "--json", "{log}",
     "--force"],
    ["diagnose", "{log}", "--robot", "planar_2r", "--save-model", "{log}", "--force"],
    ["bank", "isolate", "{log}", "{log}", "--json", "{log}", "--force"],
    ["bank", "learn", "{tmp}", "--out", "{log}", "--force"],
])
def test_an_output_never_replaces_an_input(tmp_path, args):
    log = _copy_log(tmp_path)
    (tmp_path / "link.csv").symlink_to(log)
    import os
    os.link(log, tmp_path / "hard.csv")
    before = digest([log])
    subs = {"{log}": str(log), "{link}": str(tmp_path / "link.csv"),
            "{hard}": str(tmp_path / "hard.csv"), "{tmp}": str(tmp_path)}
    p = fditk_cli(*[subs.get(a, a) for a in args])
    assert p.returncode == 2, p.stderr
    assert "input file" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert digest([log]) == before


def test_outputs_are_checked_before_the_computation(tmp_path):
    log = _copy_log(tmp_path)
    a_file = tmp_path / "file.txt"
    a_file.write_text("keep")
    cases = [
        (["--out", tmp_path / "same.csv", "--json", tmp_path / "same.csv"], "name the same file"),
        (["--report", a_file / "rep"], "is a file, so no folder"),
        (["--report", a_file], "not a folder"),
        (["--json", a_file], "exists; pass --force"),
    ]
    for extra, match in cases:
        p = fditk_cli("residual", log, "--robot", "planar_2r", *extra)
        assert p.returncode == 2 and match in p.stderr and "Traceback" not in p.stderr, \
            (extra, p.stderr)
        assert not (tmp_path / "same.csv").exists()
    assert a_file.read_text() == "keep"
    fifo = tmp_path / "fifo"
    import os
    os.mkfifo(fifo)
    p = fditk_cli("residual", log, "--robot", "planar_2r", "--json", fifo, "--force")
    assert p.returncode == 2 and "not a regular file" in p.stderr
    assert not fifo.is_file()


def test_every_command_has_force_and_keeps_existing_json(tmp_path):
    log = _copy_log(tmp_path)
    js = tmp_path / "d.json"
    js.write_text("{}")
    p = fditk_cli("detect", log, "--robot", "planar_2r", "--nominal-until", "10",
                  "--json", js)
    assert p.returncode == 2 and "--force" in p.stderr and js.read_text() == "{}"
    p = fditk_cli("isolability", "--robot", "planar_2r", "--json", js, "--force")
    assert p.returncode == 0, p.stderr
    assert "isolation_matrix" in js.read_text()


def test_residual_of_a_log_in_degrees_is_refused(tmp_path):
    cols = _log_columns()
    for j in ("joint1", "joint2"):
        cols[f"q_{j}"] = np.rad2deg(cols[f"q_{j}"]) + 400.0      # well outside +-6.3 rad
    f = fditk.write_csv(tmp_path / "deg.csv", cols)
    before = digest([f])
    p = fditk_cli("residual", f, "--robot", "planar_2r", "--json", tmp_path / "r.json")
    assert p.returncode == 2 and "outside the joint limits" in p.stderr, p.stderr
    assert not (tmp_path / "r.json").exists() and digest([f]) == before


@pytest.mark.parametrize("command", ["residual", "diagnose", "detect"])
@pytest.mark.parametrize("make, match", [
    ("ms", r"median sample interval is 2 s.*milliseconds"),
    ("gap", r"line 5002: a gap of 1000 s"),
    ("semicolon", r"separated by ';'"),
    ("empty", r"empty file"),
    ("binary", r"binary file"),
    ("folder", r"is a directory"),
])
def test_the_commands_refuse_unusable_logs(tmp_path, command, make, match):
    cols = _log_columns()
    if make == "ms":
        cols["t"] = cols["t"] * 1000.0
        f = fditk.write_csv(tmp_path / "log.csv", cols)
    elif make == "gap":
        cols["t"] = np.where(np.arange(cols["t"].size) >= 5000, cols["t"] + 1000.0, cols["t"])
        f = fditk.write_csv(tmp_path / "log.csv", cols)
    elif make == "semicolon":
        f = _write(tmp_path, "log.csv", LOG.read_bytes().replace(b",", b";"))
    elif make == "empty":
        f = _write(tmp_path, "log.csv", b"")
    elif make == "binary":
        f = _write(tmp_path, "log.csv", bytes(range(256)) * 8)
    else:
        f = tmp_path / "logs"
        f.mkdir()
    before = digest([f]) if f.is_file() else {}
    extra = ["--nominal-until", "5"] if command == "detect" else []
    p = fditk_cli(command, f, "--robot", "planar_2r", *extra, "--json", tmp_path / "o.json")
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr and str(f) in p.stderr, p.stderr
    import re
    assert re.search(match, p.stderr), p.stderr
    assert not (tmp_path / "o.json").exists()
    if before:
        assert digest([f]) == before


def test_gzip_log_through_the_command_line(tmp_path):
    gz = _write(tmp_path, "log.csv.gz", gzip.compress(LOG.read_bytes()))
    p = fditk_cli("residual", gz, "--robot", "planar_2r", "--json", tmp_path / "gz.json")
    q = fditk_cli("residual", LOG, "--robot", "planar_2r", "--json", tmp_path / "plain.json")
    assert p.returncode == 0 and q.returncode == 0, p.stderr + q.stderr
    import json
    a = json.loads((tmp_path / "gz.json").read_text())
    b = json.loads((tmp_path / "plain.json").read_text())
    assert a["residual_rms"] == b["residual_rms"] and a["samples"] == b["samples"]


def test_an_unwritable_folder_is_named_before_the_computation(tmp_path, monkeypatch):
    """(As root every folder is writable, so the permission answer is simulated.)"""
    import os

    from fditk.errors import OutputExistsError
    from fditk.io.files import plan_outputs

    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p) == str(tmp_path)
                        else real(p, mode))
    with pytest.raises(OutputExistsError, match=r"--json: the folder .* is not writable"):
        plan_outputs({"--json": tmp_path / "sub" / "x.json"}, [])
