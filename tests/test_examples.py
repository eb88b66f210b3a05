"""The examples run (fast mode) and produce what they promise; bundled data is reproducible."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def assert_picture(path):
    """A real PNG: decodes, has a plot's size and is not blank."""
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] >= 200 and img.shape[1] >= 300, (path, img.shape)
    assert float(np.std(img[..., :3])) > 0.02, f"{path} looks blank"


def assert_log(path, columns):
    """A CSV log with the given columns (among others; these finite), strictly increasing t."""
    header = path.read_text().split("\n", 1)[0].split(",")
    assert set(columns) <= set(header), (path, header)
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    idx = [header.index(c) for c in columns]
    assert data.shape[0] > 10 and np.all(np.isfinite(data[:, idx])), path
    assert np.all(np.diff(data[:, header.index("t")]) > 0)
    return header, data


def assert_fmu(path):
    """An FMU: a zip holding a model description that fmpy reads, and a binary or sources."""
    import zipfile

    from fmpy import read_model_description

    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    assert "modelDescription.xml" in names
    assert any(n.startswith("binaries/") or n.startswith("sources/") for n in names)
    assert read_model_description(str(path)).modelVariables


def test_lecture_example(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "lecture_2r_faults.py"),
                        str(tmp_path), "--fast"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    for f in ("torques.png", "residuals.png", "decoupling.png"):
        assert_picture(tmp_path / f)
    header, data = assert_log(tmp_path / "planar_2r_faults.csv",
                              ["t", "q_joint1", "q_joint2", "dq_joint1", "dq_joint2",
                               "tau_joint1", "tau_joint2"])
    t = data[:, header.index("t")]
    assert t[-1] > 15.0        # covers both fault windows (joint 2 from 12 s, joint 1 from 15 s)


@pytest.mark.slow
def test_demo(tmp_path):
    """make demo's story: diagnose, add the effects, re-run, error falls; answer key met."""
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "demo.py"), str(tmp_path),
                        "--fast"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    d1 = json.loads((tmp_path / "diagnosis.json").read_text())
    d2 = json.loads((tmp_path / "rerun.json").read_text())
    key = json.loads((ROOT / "examples" / "data" / "ur5_hidden_effects.json").read_text())
    found = {(e["effect"], tuple(e["joints"])): e for e in d1["effects"]}
    assert set(found) == {(h["effect"], tuple(h["joints"])) for h in key["hidden_effects"]}
    for h in key["hidden_effects"]:
        est = found[(h["effect"], tuple(h["joints"]))]["parameters"]
        for par, val in h["parameters"].items():
            np.testing.assert_allclose(est[par], val, rtol=0.05, atol=0.005)
    assert d2["effects"] == []
    for j in d1["joints"]:
        assert d2["residual_rms"][j] == pytest.approx(d1["residual_rms_after"][j], rel=1e-9)
    assert d2["residual_rms"]["shoulder_lift_joint"] < 0.05 * d1["residual_rms"]["shoulder_lift_joint"]
    for f in ("index.html", "diagnosis/report.html", "diagnosis/model.toml", "rerun/report.html",
              "faults/report.html", "lecture_2r/residuals.png"):
        assert (tmp_path / f).is_file(), f
    s = json.loads((tmp_path / "faults.json").read_text())
    assert [(e["kind"], e["joints"]) for e in s["events"]] == \
        [("actuator", ["joint2"]), ("actuator", ["joint1"])]
    # the bundled log's faults: joint 2 in [12, 18] s, joint 1 in [15, 20] s
    assert [round(e["start"]) for e in s["events"]] == [12, 15]


def test_bundled_data_is_what_the_script_makes(tmp_path):
    sys.path.insert(0, str(ROOT / "examples"))
    import make_demo_data

    made = make_demo_data.make(tmp_path)
    assert sorted(p.name for p in made) == sorted(make_demo_data.NAMES)
    for new in (p for p in made if p.suffix == ".csv"):
        a = np.loadtxt(new, delimiter=",", skiprows=1)
        b = np.loadtxt(ROOT / "examples" / "data" / new.name, delimiter=",", skiprows=1)
        np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-7)
    assert (tmp_path / "ur5_hidden_effects.json").read_text() == \
        (ROOT / "examples" / "data" / "ur5_hidden_effects.json").read_text()


def test_fmu_cosim_example(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "fmu_cosim_2r.py"), str(tmp_path),
                        "--fast"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "fmpy validation: no problems" in p.stdout
    assert "actuator  joint2" in p.stdout and "collision joint1, joint2 on link2" in p.stdout
    assert_fmu(tmp_path / "planar_2r.fmu")
    assert_log(tmp_path / "cosim.csv", ["t", "q_joint1", "dq_joint1", "tau_joint1"])
    assert_picture(tmp_path / "residuals.png")


@pytest.mark.slow
def test_soft_trunk_example(tmp_path):
    """Learn the bank, isolate one case per fault, co-simulate the trunk FMU online."""
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "soft_trunk_fi.py"),
                        str(tmp_path), "--fast"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    out = json.loads((tmp_path / "summary.json").read_text())
    for mode, case in out["cases"].items():
        assert case["isolated"] == mode and case["t0"] > case["t_c"], (mode, case)
    cs = out["cosim"]
    assert cs["validation"] == [] and cs["final_mode"] == "tube2_blocked"
    assert cs["t_fault"] < cs["isolated_at"] < cs["t_fault"] + 3.0
    for f in ("fig5_tube2_blocked.png", "cosim_fi.png"):
        assert_picture(tmp_path / f)
    assert_log(tmp_path / "cosim.csv", ["t", "y_x", "y_z", "u_1"])
    from fditk.bank import ObserverBank

    bank = ObserverBank.load(tmp_path / "bank.npz")
    assert "tube2_blocked" in bank.modes_


@pytest.mark.slow
def test_fault_identification_example(tmp_path):
    """A UR5 picks up 2.5 kg at 10.4 s: detected there, identified as a payload of 2.5 kg."""
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "fault_identification.py"),
                        str(tmp_path), "--fast"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "payload picked up: " in p.stdout, p.stdout
    ev = json.loads((tmp_path / "events.json").read_text())["events"][0]
    assert 10.4 <= ev["detected"] <= 10.5 and ev["persistence"] == "persistent"
    top = ev["identified"][0]
    assert top["effect"] == "payload" and abs(top["parameters"]["mass"] - 2.5) < 0.5
    assert_log(tmp_path / "ur5_pick.csv", ["t", "q_elbow_joint", "tau_elbow_joint"])


def test_make_demo_data_help_and_refusal(tmp_path):
    """``--help`` makes no folder; existing files are replaced only with ``--force``."""
    script = str(ROOT / "examples" / "make_demo_data.py")
    p = subprocess.run([sys.executable, script, "--help"], capture_output=True, text=True,
                       cwd=tmp_path)
    assert p.returncode == 0 and "--force" in p.stdout and not any(tmp_path.iterdir())
    (tmp_path / "planar_2r_faults.csv").write_text("mine\n")
    p = subprocess.run([sys.executable, script, str(tmp_path)], capture_output=True, text=True)
    assert p.returncode == 2 and "--force" in p.stderr and "Traceback" not in p.stderr
    assert (tmp_path / "planar_2r_faults.csv").read_text() == "mine\n"
