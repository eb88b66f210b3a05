"""Measure the fast suite and add every test over 1 s (call + setup) to ``slow_tests.txt``,
which ``conftest.py`` marks slow: ``python tests/update_slow_list.py [--limit S]``.

``--order LOG`` instead writes ``slowest.txt`` (the tests ``conftest.py`` starts first)
from the output of a whole run with ``--durations=0``: every test over ``--limit`` seconds
(default here 5), longest first."""
import argparse
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIST = ROOT / "tests" / "slow_tests.txt"
ORDER = ROOT / "tests" / "slowest.txt"
#: a line of ``--durations``; the test id is the rest of the line (parameters may hold spaces)
LINE = re.compile(r"^([0-9.]+)s (call|setup|teardown)\s+(.+?)\s*$")


def measured(output: str) -> dict:
    """``{test id: seconds}`` from pytest's ``--durations=0`` output."""
    total = defaultdict(float)
    for line in output.splitlines():
        m = LINE.match(line)
        if m:
            total[m.group(3)] += float(m.group(1))
    return dict(total)


def write_order(log: Path, limit: float) -> int:
    """``slowest.txt`` from a run's durations: the header kept, the tests over ``limit``."""
    times = measured(log.read_text(encoding="utf-8", errors="replace"))
    if not times:
        print(f"{log}: no durations found (run pytest with --durations=0)")
        return 1
    old = ORDER.read_text(encoding="utf-8").splitlines() if ORDER.is_file() else []
    head = [line for line in old if line.startswith("#")]
    rows = sorted(((v, k) for k, v in times.items() if v > limit), reverse=True)
    ORDER.write_text("\n".join(head + [f"{v:.0f} {k}" for v, k in rows]) + "\n",
                     encoding="utf-8")
    print(f"{len(rows)} test(s) over {limit:g} s written to {ORDER.name}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--limit", type=float, default=None,
                    help="seconds (default 1; 5 with --order)")
    ap.add_argument("--order", metavar="LOG", default=None,
                    help="write slowest.txt from this output of `pytest --durations=0 tests`")
    args = ap.parse_args(argv)
    if args.order:
        return write_order(Path(args.order), 5.0 if args.limit is None else args.limit)
    args.limit = 1.0 if args.limit is None else args.limit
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
