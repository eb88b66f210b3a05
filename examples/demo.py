"""The main job on bundled data (``make demo``): compare a model with a log, see where it fails,
learn which physical effects are missing, add them and watch the error fall.

1. ``fditk diagnose examples/data/ur5_hidden_effects.csv --robot ur5 --report OUT/diagnosis``
   on a UR5 log whose plant has effects the URDF lacks: the nominal residual,
   where and how it fails, the ranked effects with estimates, a suggested model file.
2. ``fditk diagnose ... --model OUT/diagnosis/model.toml --report OUT/rerun``: the
   re-run with the effects added; the error falls to the noise.
3. The answer key (``ur5_hidden_effects.json``) against what was found (a constant the
   diagnosis holds, not estimates, shows as "fixed"), and the residual RMS per joint with the
   URDF and with the model file, and its fall.
4. The lecture's actuator-fault example (planar 2R robot): ``fditk detect`` on
   ``examples/data/planar_2r_faults.csv`` (thresholds from its fault-free first 10 s; the
   residuals with thresholds and the events) and the lecture's plots.

``python examples/demo.py [OUT] [--fast]``; open ``OUT/index.html``.
"""
import html
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")     # the demo writes files; it opens no window

from fditk.cli import main as fditk_main
from fditk.io.files import write_text

HERE = Path(__file__).resolve().parent


def run(args):
    print("$ fditk " + " ".join(str(a) for a in args))
    code = fditk_main([str(a) for a in args])
    if code:
        raise SystemExit(code)


def main(out="out/demo", fast=False):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = HERE / "data"
    log = data / "ur5_hidden_effects.csv"

    print("== 1. compare and diagnose (the model: example-robot-data's UR5 URDF)")
    run(["diagnose", log, "--robot", "ur5", "--report", out / "diagnosis",
         "--json", out / "diagnosis.json", "--force"])
    d1 = json.loads((out / "diagnosis.json").read_text())

    print("\n== 2. add the effects found (the model file it wrote) and re-run")
    run(["diagnose", log, "--model", out / "diagnosis" / "model.toml",
         "--report", out / "rerun", "--json", out / "rerun.json", "--force"])
    d2 = json.loads((out / "rerun.json").read_text())

    print("\n== 3. the answer key of the simulated plant vs what the diagnosis found")
    key = json.loads((data / "ur5_hidden_effects.json").read_text())
    rows = answer_key_rows(key, d1["effects"])
    for eff, joints, par, val, est in rows:
        print(f"  {eff:18s} {joints:22s} {par:7s} true {val:>22s}   found {est:>22s}")
    # before/after: the re-run's result holds both, the URDF alone (its nominal) and the
    # model file the diagnosis wrote
    fall = before_after(d2)
    print("\n  residual RMS [N m]: URDF -> with the model file the diagnosis wrote (fall)")
    for j, a, b, pct in fall:
        print(f"  {j:22s} {a:8.4f} -> {b:8.4f}  ({pct:5.1f} %)")

    print("\n== 4. the lecture's actuator faults on the planar 2R robot")
    run(["detect", data / "planar_2r_faults.csv", "--robot", "planar_2r", "--gain", "50",
         "--nominal-until", "10", "--report", out / "faults", "--json",
         out / "faults.json", "--force"])
    sys.path.insert(0, str(HERE))
    import lecture_2r_faults

    lecture_2r_faults.main(out / "lecture_2r", fast=fast)

    index = out / "index.html"
    lecture = "".join(f"<li><a href='lecture_2r/{png.name}'>{html.escape(png.stem)}</a></li>"
                      for png in sorted((out / "lecture_2r").glob("*.png")))
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>"
                   for row in rows)
    rms = "".join(f"<tr><td>{html.escape(j)}</td><td>{a:.4f}</td><td>{b:.4f}</td>"
                  f"<td>{pct:.1f} %</td></tr>" for j, a, b, pct in fall[:-1])
    j, a, b, pct = fall[-1]
    rms += (f"<tr><th>{html.escape(j)}</th><th>{a:.4f}</th><th>{b:.4f}</th>"
            f"<th>{pct:.1f} %</th></tr>")
    write_text(index,
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>fditk demo</title></head>"
        "<body style='font-family:sans-serif;max-width:900px;margin:2em auto'>"
        "<h1>fditk demo</h1><ol>"
        "<li><a href='diagnosis/report.html'>Diagnosis</a> of a UR5 log against its URDF</li>"
        "<li><a href='rerun/report.html'>Re-run</a> with the model file it suggested</li>"
        "<li><a href='faults/report.html'>Actuator faults</a> of the lecture's 2R robot</li>"
        f"<li>The lecture's 2R plots: <ul>{lecture}</ul></li>"
        "</ol><h2>Before and after: residual RMS per joint</h2>"
        "<table id='before-after' border=1 cellpadding=4><caption>the torque the model "
        "cannot explain, with the URDF alone and with the model file the diagnosis wrote "
        "(<code>diagnosis/model.toml</code>), from the re-run's result; the total is the "
        "root of the summed squares</caption><tr><th>joint</th><th>URDF [N m]</th>"
        f"<th>with the model file [N m]</th><th>fall</th></tr>{rms}</table>"
        "<h2>Answer key vs found</h2><table id='answer-key' border=1 cellpadding=4>"
        "<caption>the simulated plant's hidden effects against the diagnosis's estimates "
        "(\"fixed\": a constant the diagnosis holds, not an estimate)</caption><tr>"
        "<th>effect</th><th>joint</th><th>parameter</th><th>true</th><th>found</th></tr>"
        f"{body}</table>"
        "</body></html>")
    print(f"\nopen {index}")
    return d1, d2


def answer_key_rows(key, effects):
    """``[(effect, joints, parameter, true, found)]`` (text) of an answer key against the
    effects of a diagnosis's JSON.  A parameter the diagnosis holds at its value (the
    effect's ``fixed``, e.g. Stribeck friction's ``v_scale``) is "fixed (not estimated)",
    never a finding; an effect not found is "NOT FOUND"; all-zero vectors are left out."""
    found = {(e["effect"], tuple(e["joints"])): e for e in effects}
    rows = []
    for h in key["hidden_effects"]:
        f = found.get((h["effect"], tuple(h["joints"])))
        for par, val in h["parameters"].items():
            if isinstance(val, list) and not any(val):
                continue
            est = ("NOT FOUND" if f is None else "fixed (not estimated)"
                   if par in f["fixed"] else _s(f["parameters"][par]))
            rows.append((h["effect"], ",".join(h["joints"]) or "(robot)", par, _s(val), est))
    return rows


def before_after(rerun):
    """``[(joint, URDF RMS, model file RMS, fall %)]`` [N m] from the JSON of a diagnosis
    re-run with a model file (its ``residual_rms_nominal``: the URDF alone; its
    ``residual_rms``: the model file), then ``("total", ...)``: the root of the summed
    squares over the joints."""
    urdf, model = rerun["residual_rms_nominal"], rerun["residual_rms"]
    rows = [(j, urdf[j], model[j]) for j in rerun["joints"]]
    rows.append(("total (root of summed squares)", sum(a * a for _, a, _ in rows) ** 0.5,
                 sum(b * b for _, _, b in rows) ** 0.5))
    return [(j, a, b, 100.0 * (1.0 - b / a) if a > 0 else 0.0) for j, a, b in rows]


def _s(v):
    if v is None:
        return "-"
    if isinstance(v, list):
        return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"
    return f"{v:.4g}"


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(*args[:1], fast="--fast" in sys.argv)
