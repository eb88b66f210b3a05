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


def pin_reference_residual(robot, t, q, dq, tau, K, method="trapezoid"):
    """Residual from Pinocchio's numeric crba / Coriolis / gravity, sample by sample.

    The recursion is written here, from its definition and independently of fditk:
    with ``p = M dq``, ``beta = g - C^T dq`` and ``dp/dt = tau - beta + tau_ext``,
    ``r_k = K (p_k - s_k)``, ``s_0 = p_0`` and

    * euler:     ``s_k = s_{k-1} + dt (tau_{k-1} - beta_{k-1} + r_{k-1})``;
    * trapezoid: ``s_k = s_{k-1} + dt (tau_{k-1} - (beta_{k-1} + beta_k) / 2
      + (r_{k-1} + r_k) / 2)`` (torque held over the step), solved for the implicit
      ``r_k = K (p_k - s_k)``.
    """
    import pinocchio as pin

    m = robot.model
    d = m.createData()
    qc = robot.configuration(q)
    K = np.broadcast_to(np.asarray(K, float), (robot.nv,))
    r = np.zeros((len(t), robot.nv))
    s = beta_prev = None
    for k in range(len(t)):
        M = pin.crba(m, d, qc[k])
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(m, d, qc[k], dq[k])
        g = pin.computeGeneralizedGravity(m, d, qc[k])
        p = M @ dq[k]
        beta = g - C.T @ dq[k]
        if k == 0:
            s = p.copy()
        else:
            dt = t[k] - t[k - 1]
            if method == "euler":
                s = s + dt * (tau[k - 1] - beta_prev + r[k - 1])
            elif method == "trapezoid":
                # s (1 + dt K / 2) = s_prev + dt (tau_prev - (beta_prev + beta) / 2
                #                                 + r_prev / 2 + K p / 2)
                s = (s + dt * (tau[k - 1] - 0.5 * (beta_prev + beta) + 0.5 * r[k - 1]
                               + 0.5 * K * p)) / (1 + 0.5 * dt * K)
            else:
                raise ValueError(method)
        r[k] = K * (p - s)
        beta_prev = beta
    return r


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


@pytest.fixture(scope="module")
def fmu_2r(tmp_path_factory):
    """The lecture's 2R robot and its FMI 3.0 model-exchange FMU with a contact link."""
    import fditk
    from fditk.fmu.export import export_robot_fmu

    robot = fditk.load_robot("planar_2r")
    path = export_robot_fmu(robot, tmp_path_factory.mktemp("fmu") / "planar_2r.fmu",
                            contact_link="link2")
    return robot, path


#: test ids measured above 1 s (tests/update_slow_list.py): slow, as if marked so
SLOW_LIST = Path(__file__).with_name("slow_tests.txt")


def slow_ids(path=SLOW_LIST) -> set:
    """The test ids of ``slow_tests.txt`` (comments and blank lines skipped)."""
    if not path.is_file():
        return set()
    return {line.strip() for line in path.read_text(encoding="utf-8").splitlines()
            if line.strip() and not line.startswith("#")}


def pytest_collection_modifyitems(config, items):
    ids = slow_ids()
    for item in items:
        if item.nodeid in ids:
            item.add_marker(pytest.mark.slow)
