import os
from pathlib import Path

import numpy as np
import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
if not SHARED.is_dir():
    SHARED = Path(os.environ.get("FDITK_SHARED", "/work/shared"))
DATA = SHARED / "data"


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    # one compiled-library cache per test session, never the user's
    monkeypatch.setenv("FDITK_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "cache"))
    monkeypatch.setenv("MPLBACKEND", "Agg")


def shared_file(*parts):
    p = DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"{p} not present (../shared is absent)")
    return p


def pin_reference_residual(robot, t, q, dq, tau, K, method="euler"):
    """Residual from Pinocchio's numeric crba / Coriolis / gravity, sample by sample."""
    import pinocchio as pin
    from fditk.residuals.recursion import scan

    m = robot.model
    d = m.createData()
    qc = robot.configuration(q)
    n = len(t)
    p = np.empty((n, robot.nv))
    a = np.empty((n, robot.nv))
    for k in range(n):
        M = pin.crba(m, d, qc[k])
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(m, d, qc[k], dq[k])
        g = pin.computeGeneralizedGravity(m, d, qc[k])
        p[k] = M @ dq[k]
        a[k] = tau[k] - (g - C.T @ dq[k])
    return scan(t, p, a, np.broadcast_to(K, (robot.nv,)).astype(float), method, h=a - tau)


def random_log(robot, n=400, seed=0):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5e-3, 2e-3, n))
    # smooth-ish random motion
    q0, _ = robot.random_state(rng)
    w = rng.uniform(0.5, 2.0, robot.nv)
    q = q0 + 0.5 * np.sin(w * t[:, None])
    dq = 0.5 * w * np.cos(w * t[:, None]) + 0.01 * rng.standard_normal((n, robot.nv))
    tau = rng.normal(size=(n, robot.nv))
    return t, q, dq, tau
