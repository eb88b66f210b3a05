"""The examples run (fast mode) and produce what they promise; bundled data is reproducible."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_lecture_example(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "lecture_2r_faults.py"),
                        str(tmp_path), "--fast"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    for f in ("torques.png", "residuals.png", "decoupling.png", "planar_2r_faults.csv"):
        assert (tmp_path / f).stat().st_size > 1000


def test_demo(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "demo.py"), str(tmp_path),
                        "--fast"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["robot"] == "planar_2r" and s["samples"] == 12501
    assert (tmp_path / "report.html").is_file()
    # the residual reconstructs the faults in the bundled log's answer key
    assert s["residual_peak"]["joint1"] > 40


def test_bundled_data_is_what_the_script_makes(tmp_path):
    sys.path.insert(0, str(ROOT / "examples"))
    import make_demo_data

    (new,) = make_demo_data.make(tmp_path)
    a = np.loadtxt(new, delimiter=",", skiprows=1)
    b = np.loadtxt(ROOT / "examples" / "data" / new.name, delimiter=",", skiprows=1)
    np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-8)
