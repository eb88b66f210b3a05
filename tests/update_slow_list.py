"""Measure the fast suite and add every test over 1 s (call + setup) to ``slow_tests.txt``,
which ``conftest.py`` marks slow: ``python tests/update_slow_list.py [--limit S]``."""
import argparse
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIST = ROOT / "tests" / "slow_tests.txt"
LINE = re.compile(r"^([0-9.]+)s (call|setup|teardown)\s+(\S+)")


def measured(output: str) -> dict:
    """``{test id: seconds}`` from pytest's ``--durations=0`` output."""
    total = defaultdict(float)
    for line in output.splitlines():
        m = LINE.match(line)
        if m:
            total[m.group(3)] += float(m.group(1))
    return dict(total)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--limit", type=float, default=1.0, help="seconds (default 1)")
    args = ap.parse_args(argv)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-m", "not slow", "-n",
                           "auto", "--durations=0", "-p", "no:cacheprovider", "tests"],
                          cwd=ROOT, capture_output=True, text=True)
    new = sorted(k for k, v in measured(proc.stdout).items() if v > args.limit)
    text = LIST.read_text(encoding="utf-8") if LIST.is_file() else ""
    have = {line.strip() for line in text.splitlines() if line.strip()}
    add = [k for k in new if k not in have]
    with LIST.open("a", encoding="utf-8") as f:
        f.writelines(k + "\n" for k in add)
    print(f"{len(add)} test(s) over {args.limit:g} s added to {LIST.name}")
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
