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
