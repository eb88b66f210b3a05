"""Export every plant of the installed plant packages as an FMU and validate each with fmpy.

Every plant comes in the three kinds, all C linked with libm only: ``<stem>.fmu`` (FMI
3.0 model exchange), ``<stem>_cs3.fmu`` (FMI 3.0 co-simulation) and ``<stem>_cs2.fmu``
(FMI 2.0 co-simulation).  The robots of entry point group ``fditk.robots``
(``fditk_models``: the lecture's planar 2R) give the stems ``<name>`` and
``<name>_contact`` (with a contact force and force sensor on the last link); the FMU
plants of ``fditk.fmu_plants`` (``soft_trunk``, ``soft_trunk_lagged``, and any plant a
package registers) give ``<name>``.  Each is checked with ``fmpy.validation.validate_fmu``
and instantiated and stepped here for 20 ms.  Prints one table row per FMU; the exit
code is 1 if any of them has a problem.

``python fmu/export_all.py [OUT] [--force] [--kinds me3,cs3,cs2]``  (``make fmus``:
OUT = fmu/build)
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fditk.fmu.catalog import export_all


def main(out="fmu/build", force=False, kinds=("me3", "cs3", "cs2")) -> int:
    """Export, validate and briefly run every plant into ``out``; print the table; return
    the exit code (1 if any FMU has a problem)."""
    results = export_all(Path(out), force=force, kinds=kinds)
    rows = [("FMU", "FMI", "kind", "plant", "fmpy validation", "runs here")]
    for r in results:
        plant = r.name + (f" (contact {r.contact_link})" if r.contact_link else "")
        rows.append((r.path.name, r.fmi_version, r.kind, plant,
                     "; ".join(r.validation) or "ok", r.runs or "not tried"))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    for k, row in enumerate(rows):
        print("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip())
        if k == 0:
            print("  ".join("-" * w for w in widths))
    for r in results:
        for note in r.notes:
            print(f"note ({r.path.name}): {note}")
    bad = [r for r in results if not r.ok]
    print(f"{len(results)} FMUs in {out}: " + ("all valid" if not bad else
                                               f"{len(bad)} with problems"))
    return 1 if bad else 0


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", default="fmu/build", help="output folder")
    ap.add_argument("--force", action="store_true", help="replace existing FMUs")
    ap.add_argument("--kinds", default="me3,cs3,cs2", help="comma-separated kinds: me3 (FMI "
                    "3.0 model exchange), cs3 (FMI 3.0 co-simulation), cs2 (FMI 2.0 "
                    "co-simulation); default all three")
    a = ap.parse_args()
    sys.exit(main(a.out, a.force, tuple(k.strip() for k in a.kinds.split(",") if k.strip())))
