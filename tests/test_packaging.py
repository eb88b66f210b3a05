"""Building fditk prints no packaging warnings, and the wheel holds its C sources (issue 21)."""
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_wheel_builds_without_warnings_and_ships_its_c_sources(tmp_path):
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-v", "-w",
                        str(tmp_path), str(ROOT)], capture_output=True, text=True,
                       timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    log = p.stdout + p.stderr
    for bad in ("BuildBackendWarning", "SetuptoolsDeprecationWarning",
                "is absent from the `packages` configuration"):
        assert bad not in log, [line for line in log.splitlines() if bad in line][:5]
    wheel, = tmp_path.glob("fditk-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for need in ("fditk/codegen/csrc/fditk_residual.c", "fditk/codegen/csrc/fditk_residual.h",
                 "fditk/fmu/fditk_fmu.c", "fditk/io/csrc/fastcsv.c",
                 "fditk_models/planar_2r.urdf", "fditk/py.typed"):
        assert need in names, need
