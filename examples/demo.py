"""The main job on bundled data (``make demo``): compare a model with a log, see where it fails,
learn which physical effects are missing, add them and watch the error fall.

1. ``fditk diagnose examples/data/ur5_hidden_effects.csv --robot ur5 --report OUT/diagnosis``
   on a UR5 log whose plant has effects the URDF lacks: the nominal residual,
   where and how it fails, the ranked effects with estimates, a suggested model file.
2. ``fditk diagnose ... --model OUT/diagnosis/model.toml --report OUT/rerun``: the
   re-run with the effects added; the error falls to the noise.
3. The answer key (``ur5_hidden_effects.json``) against what was found.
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
    found = {(e["effect"], tuple(e["joints"])): e for e in d1["effects"]}
    rows = []
    for h in key["hidden_effects"]:
        f = found.get((h["effect"], tuple(h["joints"])))
        for par, val in h["parameters"].items():
            if isinstance(val, list) and not any(val):
                continue
            est = f["parameters"][par] if f else None
            rows.append((h["effect"], ",".join(h["joints"]) or "(robot)", par, val, est))
            print(f"  {h['effect']:18s} {','.join(h['joints']) or '(robot)':22s} {par:6s} "
                  f"true {_s(val):>22s}   found {_s(est) if f else 'NOT FOUND':>22s}")
    print("\n  residual RMS per joint [N m]: nominal -> with the model file")
    for j in d1["joints"]:
        print(f"  {j:22s} {d1['residual_rms'][j]:8.4f} -> {d2['residual_rms'][j]:8.4f}")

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
    body = "".join(f"<tr><td>{html.escape(a)}</td><td>{html.escape(b)}</td><td>{p}</td>"
                   f"<td>{_s(v)}</td><td>{_s(e)}</td></tr>" for a, b, p, v, e in rows)
    write_text(index,
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>fditk demo</title></head>"
        "<body style='font-family:sans-serif;max-width:900px;margin:2em auto'>"
        "<h1>fditk demo</h1><ol>"
        "<li><a href='diagnosis/report.html'>Diagnosis</a> of a UR5 log against its URDF</li>"
        "<li><a href='rerun/report.html'>Re-run</a> with the model file it suggested</li>"
        "<li><a href='faults/report.html'>Actuator faults</a> of the lecture's 2R robot</li>"
        f"<li>The lecture's 2R plots: <ul>{lecture}</ul></li>"
        "</ol><h2>Answer key vs found</h2><table border=1 cellpadding=4><tr><th>effect</th>"
        f"<th>joint</th><th>parameter</th><th>true</th><th>found</th></tr>{body}</table>"
        "</body></html>")
    print(f"\nopen {index}")
    return d1, d2


def _s(v):
    if v is None:
        return "-"
    if isinstance(v, list):
        return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"
    return f"{v:.4g}"


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(*args[:1], fast="--fast" in sys.argv)
