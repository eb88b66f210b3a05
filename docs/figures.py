"""Regenerate the figures of the docs from what the code prints: ``make docs-figures``.

* Every fenced ``text`` block right after a line ``<!-- figure: COMMAND -->`` in
  ``docs/*.md`` is replaced by the standard output of ``COMMAND`` (run from the
  repository root with this Python first on ``PATH``), so a benchmark table in the docs is
  the one the benchmark printed.
* ``docs/img/before_after.png``: the residual of the bundled UR5 log against its URDF and
  against the model ``fditk diagnose`` writes for it (the README's picture).

``python docs/figures.py [--only PAGE.md] [--no-picture] [--dry-run]``.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"^<!-- figure: (.+?) -->\s*$")


def run_command(command: str) -> str:
    """Standard output of ``command`` run from the repository root (this Python first)."""
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}"
               f"{os.environ.get('PATH', '')}", MPLBACKEND="Agg")
    proc = subprocess.run(command, shell=True, cwd=ROOT, env=env, capture_output=True,
                          text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"figure command {command!r} failed with exit {proc.returncode}:"
                           f"\n{proc.stderr[-2000:]}")
    return proc.stdout


def refresh(text: str, run=run_command) -> tuple[str, list[str]]:
    """``text`` with every marked ``text`` block replaced by its command's output, and the
    commands run."""
    lines = text.splitlines(keepends=True)
    out, done, i = [], [], 0
    while i < len(lines):
        m = MARKER.match(lines[i])
        out.append(lines[i])
        i += 1
        if not m:
            continue
        if i >= len(lines) or lines[i].strip() != "```text":
            raise ValueError(f"line {i}: a figure marker must be followed by a ```text block")
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        if j == len(lines):
            raise ValueError(f"line {i + 1}: the ```text block is never closed")
        body = run(m.group(1)).rstrip("\n")
        out += ["```text\n", body + "\n", "```\n"]
        done.append(m.group(1))
        i = j + 1
    return "".join(out), done


def before_after_picture(path: Path) -> None:
    """The README's picture: the bundled UR5 log's residual, URDF and diagnosed model."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import fditk

    robot = fditk.load_robot("ur5")
    log = fditk.read_robot_log(ROOT / "examples/data/ur5_hidden_effects.csv",
                               robot.joint_names)
    d = fditk.Diagnosis(robot).fit(log)
    k = float(d.result_.gain_choice["gain"])
    before = fditk.MomentumResidual(robot, gain=k).run(log.t, log.q, log.dq, log.tau)
    after = fditk.MomentumResidual(d.improved_robot(), gain=k).run(log.t, log.q, log.dq,
                                                                  log.tau)
    lim = 1.05 * float(abs(before).max())
    fig, axes = plt.subplots(1, 2, figsize=(9, 2.8), sharey=True, dpi=90)
    for ax, r, title in ((axes[0], before, "URDF"), (axes[1], after, "URDF + effects found")):
        for j, name in enumerate(robot.joint_names):
            ax.plot(log.t, r[:, j], lw=0.7, label=name)
        rss = float((r ** 2).mean(axis=0).sum() ** 0.5)
        ax.set_title(f"{title}: residual RMS {rss:.2f} N m", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.set_ylim(-lim, lim)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("residual r [N m]")
    axes[1].legend(fontsize=6, ncol=2, loc="upper right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", metavar="PAGE.md", help="one page of docs/ only")
    ap.add_argument("--no-picture", action="store_true", help="leave the PNG alone")
    ap.add_argument("--dry-run", action="store_true", help="list the commands, run none")
    args = ap.parse_args(argv)
    pages = sorted((ROOT / "docs").glob("*.md"))
    if args.only:
        pages = [p for p in pages if p.name == Path(args.only).name]
        if not pages:
            ap.error(f"--only {args.only}: no such page in docs/")
    for page in pages:
        text = page.read_text(encoding="utf-8")
        if args.dry_run:
            for line in text.splitlines():
                m = MARKER.match(line)
                if m:
                    print(f"{page.name}: {m.group(1)}")
            continue
        new, done = refresh(text)
        if new != text:
            page.write_text(new, encoding="utf-8")
        for c in done:
            print(f"{page.name}: {c}")
    if not (args.no_picture or args.dry_run):
        before_after_picture(ROOT / "docs/img/before_after.png")
        print("docs/img/before_after.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
