"""The rule for every output (fditk.io.files.plan_outputs) and the atomic writer."""
import json
import os

import numpy as np
import pytest

from fditk.errors import OutputExistsError
from fditk.io.files import atomic_write, plan_outputs, write_json


def test_an_output_is_never_an_input_even_through_links(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("t\n0\n")
    hard = tmp_path / "hard.csv"
    os.link(log, hard)
    soft = tmp_path / "soft.csv"
    soft.symlink_to(log)
    for out in (log, hard, soft, tmp_path / "." / "log.csv"):
        with pytest.raises(OutputExistsError, match="input file of this command"):
            plan_outputs({"--json": out}, [log], force=True)
    assert log.read_text() == "t\n0\n"


def test_two_outputs_on_one_path(tmp_path):
    with pytest.raises(OutputExistsError, match="name the same file"):
        plan_outputs({"--out": tmp_path / "a.csv", "--json": tmp_path / "a.csv"}, [])


def test_existing_file_needs_force_and_special_files_never(tmp_path):
    f = tmp_path / "r.json"
    f.write_text("{}")
    with pytest.raises(OutputExistsError, match="pass --force"):
        plan_outputs({"--json": f}, [], force_hint="--force")
    assert plan_outputs({"--json": f}, [], force=True)["--json"] == f
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(OutputExistsError, match="not a regular file"):
        plan_outputs({"--json": fifo}, [], force=True)
    with pytest.raises(OutputExistsError, match="is a folder"):
        plan_outputs({"--json": tmp_path}, [], force=True)
    assert fifo.exists() and not fifo.is_file()


def test_report_folders(tmp_path):
    log = tmp_path / "data" / "log.csv"
    log.parent.mkdir()
    log.write_text("t\n0\n")
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    with pytest.raises(OutputExistsError, match="not a folder"):
        plan_outputs({"--report": a_file}, [log], folders=["--report"])
    with pytest.raises(OutputExistsError, match="is a file, so no folder"):
        plan_outputs({"--report": a_file / "rep"}, [log], folders=["--report"])
    full = tmp_path / "rep"
    full.mkdir()
    (full / "report.html").write_text("old")
    with pytest.raises(OutputExistsError, match="not empty"):
        plan_outputs({"--report": full}, [log], folders=["--report"])
    assert plan_outputs({"--report": full}, [log], folders=["--report"], force=True)
    with pytest.raises(OutputExistsError, match="holds an input file"):
        plan_outputs({"--report": log.parent}, [log], folders=["--report"], force=True)
    assert plan_outputs({"--report": tmp_path / "new" / "rep"}, [log], folders=["--report"])


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    f = tmp_path / "x.json"
    write_json(f, {"a": 1})
    with pytest.raises(TypeError):
        write_json(f, {"a": object()})              # not serialisable: nothing written
    assert json.loads(f.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]   # no temporary left behind
    with pytest.raises(FileExistsError):
        atomic_write(f, b"new", force=False)
    atomic_write(f, np.arange(3).tobytes())
    assert f.read_bytes() == np.arange(3).tobytes()


def test_json_is_strict():
    from fditk.io.files import dumps_json

    text = dumps_json({"rms": np.array([1.0, np.nan]), "peak": np.float32(np.inf),
                       "n": np.int64(3), "ok": np.bool_(True)})
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"rms": [1.0, None], "peak": None, "n": 3, "ok": True}


def test_written_files_get_the_mode_a_plain_open_gives(tmp_path):
    """Atomic writes go through a private temporary file; the published file is not private:
    0666 less the umask, or the mode of the file it replaces."""
    import os
    import stat

    from fditk.io.files import write_text

    mask = os.umask(0o022)
    try:
        new = write_text(tmp_path / "new.json", "{}")
        assert stat.S_IMODE(new.stat().st_mode) == 0o644
        old = tmp_path / "old.txt"
        old.write_text("x")
        old.chmod(0o640)
        write_text(old, "y", force=True)
        assert stat.S_IMODE(old.stat().st_mode) == 0o640 and old.read_text() == "y"
    finally:
        os.umask(mask)


# ------------------------------------------------- every input in the output plan (CLI)
def _cli(*args, cwd=None):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "fditk.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


def _sha(paths):
    import hashlib
    from pathlib import Path

    return {str(p): hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in paths}


@pytest.fixture
def arm_inputs(tmp_path):
    """A model file naming a URDF beside it, a plugin file and a log."""
    import shutil
    from pathlib import Path

    from fditk_models import model_path

    root = Path(__file__).resolve().parents[1]
    shutil.copy(model_path("planar_2r.urdf"), tmp_path / "arm.urdf")
    (tmp_path / "m.toml").write_text('[robot]\nsource = "arm.urdf"\nlock = []\n')
    (tmp_path / "plug.py").write_text("PLUGIN_LOADED = True\n")
    shutil.copy(root / "examples" / "data" / "planar_2r_faults.csv", tmp_path / "log.csv")
    return tmp_path


@pytest.mark.parametrize("args, victim", [
    (["--plugin", "plug.py", "residual", "log.csv", "--robot", "planar_2r"], "plug.py"),
    (["residual", "log.csv", "--model", "m.toml"], "arm.urdf"),
    (["residual", "log.csv", "--model", "m.toml"], "m.toml"),
])
def test_plugins_and_the_urdf_a_model_file_names_are_inputs(arm_inputs, args, victim):
    files = [arm_inputs / n for n in ("arm.urdf", "m.toml", "plug.py", "log.csv")]
    before = _sha(files)
    p = _cli(*args, "--json", victim, "--force", cwd=arm_inputs)
    assert p.returncode == 2, p.stderr
    assert "input file of this command" in p.stderr and "Traceback" not in p.stderr
    assert _sha(files) == before


def test_an_input_folder_is_not_walked(tmp_path):
    """`fditk residual /` is refused at once (the folder is not a log), not after walking
    the whole tree (PermissionError on /proc)."""
    p = _cli("residual", "/", "--robot", "planar_2r", cwd=tmp_path)
    assert p.returncode == 2 and "is a directory" in p.stderr and "Traceback" not in p.stderr
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------- interrupted and failing runs leave nothing
_SLOW_WRITER = """
import os, time
import fditk.io.files as files

_write = files.atomic_write_with

def slow(path, fill, **kw):
    def fill_then_wait(tmp):
        fill(tmp)
        if str(path).endswith({suffix!r}):
            open({marker!r}, "w").close()         # the .part file exists now
            time.sleep(60)
    return _write(path, fill_then_wait, **kw)

files.atomic_write_with = slow
"""


def _interrupted(tmp_path, argv, suffix, sig):
    """Run ``fditk --plugin slow.py ARGV`` (the plugin holds the write of the file ending in
    ``suffix`` open once its ``.part`` is written), send ``sig`` then; the process."""
    import signal
    import subprocess
    import sys
    import time

    marker = tmp_path / "writing"
    plugin = tmp_path / "slow.py"
    plugin.write_text(_SLOW_WRITER.format(suffix=suffix, marker=str(marker)))
    proc = subprocess.Popen([sys.executable, "-m", "fditk.cli", "--plugin", str(plugin),
                             *map(str, argv)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=tmp_path)
    t0 = time.monotonic()
    while not marker.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < 120, "the slow write never came"
        time.sleep(0.05)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    return proc.returncode, out, err


@pytest.mark.slow
@pytest.mark.parametrize("sig, code, name, suffix", [
    ("SIGTERM", 143, "SIGTERM", "r.csv"),
    ("SIGINT", 130, "SIGINT", "report.html"),
    ("SIGTERM", 143, "SIGTERM", "report.html"),
])
def test_an_interrupted_run_leaves_nothing_half_written(arm_inputs, sig, code, name, suffix):
    """Ctrl-C or SIGTERM while the residual's CSV or its report is being written: exit
    130/143 with one line, no traceback, no hidden .part files, no report folder with some
    files, nothing of the run left; the inputs unchanged."""
    import signal

    files = [arm_inputs / n for n in ("arm.urdf", "m.toml", "log.csv")]
    before = _sha(files)
    listing = sorted(p.name for p in arm_inputs.iterdir())
    rc, out, err = _interrupted(arm_inputs, ["residual", "log.csv", "--model", "m.toml",
                                             "--out", "r.csv", "--report", "rep", "--json",
                                             "r.json"], suffix, getattr(signal, sig))
    assert rc == code, (rc, err)
    assert err.strip().splitlines() == [f"fditk residual: interrupted ({name}); no output "
                                        "was left half-written"], err
    left = sorted(p.name for p in arm_inputs.iterdir() if p.name not in ("slow.py", "writing"))
    assert left == listing, left
    assert _sha(files) == before


@pytest.mark.slow
def test_an_interrupted_diagnosis_leaves_no_report(arm_inputs):
    import signal

    rc, out, err = _interrupted(arm_inputs, ["diagnose", "log.csv", "--model", "m.toml",
                                             "--report", "rep", "--json", "d.json"],
                                "report.html", signal.SIGINT)
    assert rc == 130 and "Traceback" not in err and "interrupted (SIGINT)" in err, err
    assert not (arm_inputs / "rep").exists() and not (arm_inputs / "d.json").exists()
    assert not [p for p in arm_inputs.iterdir() if p.name.startswith(".")]


def test_a_report_folder_appears_whole(arm_inputs):
    """The report is written into a hidden sibling and renamed at the end; the paths the
    command prints and records are the final ones."""
    import json

    p = _cli("residual", "log.csv", "--model", "m.toml", "--report", "rep", "--json", "r.json",
             cwd=arm_inputs)
    assert p.returncode == 0, p.stderr
    d = json.loads((arm_inputs / "r.json").read_text())
    assert d["report"] == "rep/report.html" and (arm_inputs / "rep" / "report.html").is_file()
    assert "report written to rep/report.html" in p.stdout
    assert not [q for q in arm_inputs.iterdir() if q.name.startswith(".")]
    # again into the same folder with --force: its other files are kept
    (arm_inputs / "rep" / "notes.txt").write_text("mine")
    p = _cli("residual", "log.csv", "--model", "m.toml", "--report", "rep", "--force",
             cwd=arm_inputs)
    assert p.returncode == 0, p.stderr
    assert (arm_inputs / "rep" / "notes.txt").read_text() == "mine"
    assert not [q for q in arm_inputs.iterdir() if q.name.startswith(".")]


def test_a_full_disk_is_an_error_and_leaves_nothing(arm_inputs):
    """A file size limit (as a full disk: EFBIG/ENOSPC) while the outputs are written:
    exit 2 naming the output, no traceback, no partial folder or file."""
    import resource
    import signal
    import subprocess
    import sys

    def small_files():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    listing = sorted(p.name for p in arm_inputs.iterdir())
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "residual", "log.csv", "--model",
                        "m.toml", "--out", "r.csv", "--report", "rep", "--json", "r.json"],
                       capture_output=True, text=True, cwd=arm_inputs, preexec_fn=small_files)
    assert p.returncode == 2, p.stderr
    assert "fditk residual: error: r.csv: cannot be written (" in p.stderr
    assert "File too large" in p.stderr
    assert "Traceback" not in p.stderr
    assert sorted(q.name for q in arm_inputs.iterdir()) == listing


def test_a_transaction_undoes_what_a_failed_command_wrote(tmp_path):
    from fditk.io.files import OutputTransaction, write_text

    (tmp_path / "old.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with OutputTransaction([tmp_path / "rep"]):
            write_text(tmp_path / "new.txt", "new")
            write_text(tmp_path / "old.txt", "replaced")
            write_text(tmp_path / "rep" / "a.png", "png")
            write_text(tmp_path / "deep" / "er" / "b.txt", "b")
            assert not (tmp_path / "rep").exists()       # staged in a hidden sibling
            raise RuntimeError("the command failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.txt"]
    assert (tmp_path / "old.txt").read_text() == "replaced"     # whole, as with --force
    with OutputTransaction([tmp_path / "rep"]):
        write_text(tmp_path / "rep" / "a.png", "png")
    assert (tmp_path / "rep" / "a.png").read_text() == "png"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.txt", "rep"]


@pytest.mark.parametrize("args, victim", [
    (["excite", "--robot", "planar_2r", "--from", "d.json", "--duration", "5"], "d.json"),
    (["detect", "log.csv", "--robot", "planar_2r", "--nominal", "nominal.csv"],
     "nominal.csv"),
    (["bank", "isolate", "b.npz", "log.csv"], "b.npz"),
    (["residual", "log.csv", "--robot", "meshed.urdf"], "link1.stl"),
    (["residual", "log.csv", "--model", "meshed.toml"], "link1.stl"),
])
def test_bank_files_nominal_logs_from_json_and_meshes_are_inputs(arm_inputs, args, victim):
    import shutil

    shutil.copy(arm_inputs / "log.csv", arm_inputs / "nominal.csv")
    (arm_inputs / "d.json").write_text('{"effects": []}')
    (arm_inputs / "b.npz").write_bytes(b"PK")
    (arm_inputs / "link1.stl").write_text("solid link1\nendsolid link1\n")
    text = (arm_inputs / "arm.urdf").read_text()
    k = text.index("<visual>") if "<visual>" in text else text.index("</link>")
    (arm_inputs / "meshed.urdf").write_text(
        text[:k] + '<visual><geometry><mesh filename="link1.stl"/></geometry></visual>'
        + text[k:])
    (arm_inputs / "meshed.toml").write_text('[robot]\nsource = "meshed.urdf"\n')
    files = sorted(p for p in arm_inputs.iterdir() if p.is_file())
    before = _sha(files)
    p = _cli(*args, "--json", victim, "--force", cwd=arm_inputs)
    assert p.returncode == 2, p.stderr
    assert "input file of this command" in p.stderr and "Traceback" not in p.stderr
    assert _sha(files) == before


def test_the_logs_of_a_training_folder_are_inputs(tmp_path):
    log = tmp_path / "train" / "nominal" / "run.csv"
    log.parent.mkdir(parents=True)
    log.write_text("t,y_a,u_b\n0,0,0\n0.1,1,1\n")
    before = _sha([log])
    p = _cli("bank", "learn", "train", "--out", "train/nominal/run.csv", "--force", cwd=tmp_path)
    assert p.returncode == 2 and "input file of this command" in p.stderr, p.stderr
    assert _sha([log]) == before


def test_a_report_folder_behind_a_link_is_filled_in_place(tmp_path):
    from fditk.io.files import OutputTransaction, write_text

    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    with OutputTransaction([tmp_path / "link"]):
        write_text(tmp_path / "link" / "report.html", "page")
    assert (tmp_path / "link").is_symlink() and (real / "report.html").read_text() == "page"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]


def test_a_run_that_exits_2_after_writing_leaves_nothing(arm_inputs):
    """The residual CSV is written, then the report fails (a plugin makes it): exit 2, and
    the CSV, the report's first figure and the folders made are gone."""
    (arm_inputs / "fail.py").write_text(
        "import fditk.residuals as r\nfrom fditk.errors import ResidualInputError\n"
        "from fditk.io.files import write_text\n"
        "def broken(res, folder, title):\n"
        "    write_text(f'{folder}/half.png', 'x')\n"
        "    raise ResidualInputError('the report failed half-way')\n"
        "r.residual_report = broken\n")
    listing = sorted(p.name for p in arm_inputs.iterdir())
    p = _cli("--plugin", "fail.py", "residual", "log.csv", "--model", "m.toml", "--out",
             "new/r.csv", "--report", "rep", "--json", "r.json", cwd=arm_inputs)
    assert p.returncode == 2 and "the report failed half-way" in p.stderr, p.stderr
    assert "residuals written to new/r.csv" in p.stdout
    assert sorted(q.name for q in arm_inputs.iterdir()) == listing
