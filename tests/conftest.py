import os
from collections import defaultdict
from pathlib import Path

# The workers of ``pytest -n`` share the machine's cores: one BLAS thread each (set
# before numpy is imported; inherited by the commands the tests run). Two workers each
# running OpenBLAS on two threads over two cores fight for them: the bank's fits took
# 40 % longer so.
if os.environ.get("PYTEST_XDIST_WORKER"):
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
if not SHARED.is_dir():
    SHARED = Path(os.environ.get("FDITK_SHARED", "/work/shared"))
DATA = SHARED / "data"


def session_cache_dir(tmp_path_factory) -> Path:
    """The compiled-library cache of this test run, never the user's: one for the run,
    shared by the workers of ``pytest -n`` (each has its own ``basetemp`` inside the run's,
    so a library is compiled once, not once per worker; the cache publishes atomically)."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    return base / "cache"


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("FDITK_CACHE_DIR", str(session_cache_dir(tmp_path_factory)))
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


#: the longest tests of ``make test`` as measured, ``seconds test id`` a line
#: (``tests/update_slow_list.py --order``): they start first
SLOWEST = Path(__file__).with_name("slowest.txt")


def known_seconds(path=SLOWEST) -> dict:
    """``{test id: seconds}`` of ``slowest.txt`` (comments and blank lines skipped)."""
    if not path.is_file():
        return {}
    out = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.startswith("#"):
            sec, nodeid = line.strip().split(None, 1)
            out[nodeid] = float(sec)
    return out


def _shares_fixtures(item) -> bool:
    """Whether ``item`` uses a module-, class- or package-scoped fixture (made once for
    the tests beside it: they must stay together, in their order)."""
    info = getattr(item, "_fixtureinfo", None)
    return info is not None and any(d.scope in ("module", "class", "package")
                                    for defs in info.name2fixturedefs.values() for d in defs)


def longest_first(items, seconds) -> list:
    """``items`` with the files of the most known seconds first (the longest tests start
    first, so none is left for the end of a parallel run), each file's tests together and
    in their order, except that a file whose tests share no fixture has its longest first.

    ``pytest -n --dist worksteal`` (and ``load``) hand out tests in this order."""
    files = defaultdict(list)
    for i, item in enumerate(items):
        files[item.nodeid.split("::", 1)[0]].append(i)
    weight = {f: sum(seconds.get(items[i].nodeid, 0.0) for i in idx) for f, idx in files.items()}
    free = {f: not any(_shares_fixtures(items[i]) for i in idx) for f, idx in files.items()}
    first = {f: idx[0] for f, idx in files.items()}

    def key(i):
        f = items[i].nodeid.split("::", 1)[0]
        return (-weight[f], first[f], -seconds.get(items[i].nodeid, 0.0) if free[f] else 0.0, i)

    return [items[i] for i in sorted(range(len(items)), key=key)]


def pytest_collection_modifyitems(config, items):
    ids = slow_ids()
    for item in items:
        if item.nodeid in ids:
            item.add_marker(pytest.mark.slow)
    seconds = known_seconds()
    if seconds:
        items[:] = longest_first(items, seconds)
