"""The examples run (fast mode) and produce what they promise; bundled data is reproducible."""
import html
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
    index = (tmp_path / "index.html").read_text()
    # the before/after table: the first diagnosis's RMS (the URDF) and the re-run's (the
    # model file it wrote), their fall, and the root of the summed squares
    rows = _table_rows(index, "before-after")
    urdf, model = d1["residual_rms"], d2["residual_rms"]
    assert [r[0] for r in rows] == d1["joints"] + ["total (root of summed squares)"]
    for j, a, b, pct in rows[:-1]:
        assert float(a) == pytest.approx(urdf[j], abs=6e-5)
        assert float(b) == pytest.approx(model[j], abs=6e-5)
        assert float(pct.rstrip(" %")) == pytest.approx(100 * (1 - model[j] / urdf[j]), abs=0.06)
    tot_a = np.sqrt(sum(v**2 for v in urdf.values()))
    tot_b = np.sqrt(sum(v**2 for v in model.values()))
    _, a, b, pct = rows[-1]
    assert (float(a), float(b)) == pytest.approx((tot_a, tot_b), abs=6e-5)
    assert float(pct.rstrip(" %")) == pytest.approx(100 * (1 - tot_b / tot_a), abs=0.06)
    # the answer key: every estimate shown is the diagnosis's, and only of parameters it
    # estimates (a constant it holds is "fixed")
    from fditk.model.effects import EFFECTS

    key_rows = _table_rows(index, "answer-key")
    assert len(key_rows) == sum(1 for h in key["hidden_effects"] for v in
                                h["parameters"].values() if not (isinstance(v, list)
                                                                  and not any(v)))
    for eff, joints, par, _, shown in key_rows:
        if par in EFFECTS[eff].fixed_parameters():
            assert shown == "fixed (not estimated)", (eff, par, shown)
        else:
            assert shown not in ("fixed (not estimated)", "NOT FOUND"), (eff, par, shown)
    # the diagnosis figure shades the largest misfit the summary names, around its peak,
    # and no joint whose residual stays far below it (the wrists)
    worst = d1["worst_residual"]
    named = max(d1["residual_rms"], key=d1["residual_rms"].get)
    assert worst["joint"] == named == "shoulder_lift_joint"
    assert {w["joint"] for w in worst["windows"]} == {named}
    peak_t = worst["windows"][0]["peak_s"]
    assert any(w["start_s"] <= peak_t <= w["end_s"] for w in worst["windows"])
    assert "shaded: where the model fails most" in \
        (tmp_path / "diagnosis" / "report.html").read_text()


def _table_rows(page, table_id):
    """The text of the cells of each row (but the header) of the table ``table_id``."""
    import re

    m = re.search(rf"<table id='{table_id}'.*?</table>", page, re.S)
    assert m, f"no table {table_id!r} in the page"
    rows = re.findall(r"<tr>(.*?)</tr>", m.group(0), re.S)[1:]
    return [[html.unescape(c) for c in re.findall(r"<t[dh]>(.*?)</t[dh]>", r, re.S)]
            for r in rows]


def test_demo_answer_key_never_shows_a_fixed_constant_as_found():
    """The demo's answer key from a diagnosis's JSON (FittedEffect.to_dict): Stribeck
    friction's v_scale, a constant the diagnosis holds, is "fixed"; Coulomb friction's
    v_scale, which it profiles, is shown as found."""
    sys.path.insert(0, str(ROOT / "examples"))
    import demo

    from fditk.diagnosis.result import FittedEffect
    from fditk.model.effects import CoulombFriction, StribeckFriction

    effects = [FittedEffect(StribeckFriction("j1", fc=1.0, fs=1.5, vs=0.1, v_scale=0.01),
                            {"fc": 0.01, "fs": 0.02}, 0.5, True).to_dict(),
               FittedEffect(CoulombFriction("j2", fc=2.0, v_scale=0.012), {"fc": 0.01},
                            0.3, True).to_dict()]
    key = {"hidden_effects": [
        {"effect": "stribeck_friction", "joints": ["j1"],
         "parameters": {"fc": 1.0, "fs": 1.5, "vs": 0.1, "v_scale": 0.01}},
        {"effect": "coulomb_friction", "joints": ["j2"], "parameters": {"fc": 2.0,
                                                                       "v_scale": 0.01}},
        {"effect": "viscous_friction", "joints": ["j3"], "parameters": {"fv": 1.0}}]}
    shown = {(e, p): f for e, _, p, _, f in demo.answer_key_rows(key, effects)}
    assert shown == {("stribeck_friction", "fc"): "1", ("stribeck_friction", "fs"): "1.5",
                     ("stribeck_friction", "vs"): "0.1",
                     ("stribeck_friction", "v_scale"): "fixed (not estimated)",
                     ("coulomb_friction", "fc"): "2", ("coulomb_friction", "v_scale"): "0.012",
                     ("viscous_friction", "fv"): "NOT FOUND"}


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
