"""The FMU build process: ``python -m fditk.fmu._build JOB`` run in a build folder.

CasADi's ``DaeBuilder.export_fmu`` and ``compile_fmu`` write their files into the current
working directory; :func:`fditk.fmu.export.export_dae_fmu` starts this module as a child
process with its working directory set to a temporary build folder, so the caller's
working directory never changes.  ``JOB`` is a pickle of ``{"build", "args", "kwargs",
"include_dirs"}``; the result (``{"files": {local: archive path}}`` or ``{"error": ...}``)
is written to ``fditk_result.json`` next to it, and an exception of the builder is pickled
to ``fditk_exception.pkl`` for the parent to raise.
"""
from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path


def main(job: str) -> int:
    job = Path(job)
    result = job.with_name("fditk_result.json")
    spec = pickle.loads(job.read_bytes())
    try:
        dae = spec["build"](*spec["args"], **spec["kwargs"])
    except Exception as exc:          # the parent raises it as if it had built the plant
        try:
            data = pickle.dumps(exc)
        except Exception:
            data = pickle.dumps(RuntimeError(f"{type(exc).__name__}: {exc}"))
        job.with_name("fditk_exception.pkl").write_bytes(data)
        return 1
    files = dae.export_fmu({"no_warning": True})
    try:
        files = dae.compile_fmu(files, {"include_dirs": spec["include_dirs"]})
    except RuntimeError as exc:
        result.write_text(json.dumps({"error": "compiling the FMU sources failed (is gcc "
                                      f"installed?): {exc}"}))
        return 1
    result.write_text(json.dumps({"files": dict(files)}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
