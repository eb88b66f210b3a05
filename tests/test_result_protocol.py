"""The result protocol (:mod:`fditk.result`), over every public result class: ``to_dict()``
strict JSON of plain values, ``summary()`` text, ``plot(ax=None)`` the artists it drew (on
the axes given, or a new figure), ``report(folder, *, force=False)`` PNGs and one
self-contained HTML page, never written into a folder that holds files without ``force``.

Each result is made by the function that returns it, on logs of plants simulated with
Pinocchio's ``aba`` (:func:`plants.computed_torque.ct_log`) or the package's test models.
"""
import ast
import json
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.artist import Artist
from matplotlib.figure import Figure

import fditk
from fditk.errors import OutputExistsError
from fditk.result import Result
from plants.computed_torque import ct_log

PACKAGE = Path(fditk.__file__).parent
FRICTION = {"joint1": (0.3, 0.6), "joint2": (0.2, 0.4)}


@pytest.fixture(scope="module")
def r2():
    return fditk.load_robot("planar_2r")


@pytest.fixture(scope="module")
def faulty_log(r2):
    """3 s of the 2R arm with friction the model lacks and, from 2 s, 2 N m more on
    joint 1 than commanded (an actuator fault)."""
    def bias(k, t, q, dq):
        return np.array([2.0 if t >= 2.0 else 0.0, 0.0])

    return ct_log(r2, duration=3.0, seed=1, friction=FRICTION, disturbance=bias)


def _simulation(r2, log, tmp):
    t = np.arange(0.0, 1.0, 2e-3)
    tau_add = np.zeros((t.size, 2))
    tau_add[t >= 0.5, 0] = 1.0
    return fditk.simulate(r2, t, q_ref=np.zeros((t.size, 2)), kp=50.0, kd=10.0,
                          tau_add=tau_add)


def _residual(r2, log, tmp):
    return fditk.MomentumResidual(r2, 50.0).residual(log.t, log.q, log.dq, log.tau)


def _detection(r2, log, tmp):
    return fditk.detect_log(r2, log, nominal_until=1.8)


def _isolability(r2, log, tmp):
    return fditk.isolability_analysis(r2)


def _diagnosis(r2, log, tmp):
    return fditk.diagnose_logs(r2, ct_log(r2, duration=3.0, seed=2, friction=FRICTION),
                               gain=50.0, candidates=["viscous_friction", "coulomb_friction"])


def _excitation(r2, log, tmp):
    return fditk.design_excitation(r2, "coulomb_friction@joint1,actuator_gain@joint1",
                                   duration=10.0, harmonics=2, samples=40, max_iter=25,
                                   rate=100.0)


def _fleet(r2, log, tmp):
    from fditk.fleet import run_fleet
    from fditk.io import write_robot_log

    paths = []
    for i in range(2):
        lg = ct_log(r2, duration=2.0, seed=10 + i, friction=FRICTION)
        lg.start_time = 1.7e9 + i * 86400.0
        paths.append(str(write_robot_log(tmp / f"day{i}.parquet", lg)))
    return run_fleet("detect", paths, robot="planar_2r", gain=50.0, workers=0,
                     nominal_until=1.0)


def _cosim(r2, log, tmp):
    path = fditk.export_robot_fmu(r2, tmp / "planar_2r.fmu", contact_link="link2")
    return fditk.cosimulate(path, duration=0.5, faults=["bias@joint1:0.2-0.4:1.0"])


def _iocosim(r2, log, tmp):
    from fditk.fmu.iocosim import cosimulate_io

    path = fditk.export_plant("soft_trunk", tmp / "trunk.fmu", kind="cs2").path
    return cosimulate_io(path, duration=2.0)


def _isolation(r2, log, tmp):
    from fditk_models import soft_trunk as st

    def iolog(cols):
        return fditk.IOLog(cols["t"], np.column_stack([cols["y_" + n] for n in st.OUTPUTS]),
                           np.column_stack([cols["u_" + n] for n in st.INPUTS]),
                           list(st.OUTPUTS), list(st.INPUTS), "case.csv")

    modes = ["nominal", "tube1_blocked"]
    train = {m: [iolog(st.trunk_log(m, seed=[3, k, j], duration=15.0)) for j in range(2)]
             for k, m in enumerate(modes)}
    bank = fditk.ObserverBank(model_class="rbf", T=0.5, learning="batch",
                              input_dynamics="none").fit(train)
    return bank.isolate(iolog(st.fault_case("tube1_blocked", 500, duration=20.0,
                                            t_fault=(8.0, 10.0))[0]))


#: every public result class, by module and name, and the call that makes one
MAKERS = {
    "fditk.model.simulate.SimulationResult": _simulation,
    "fditk.residuals.result.ResidualResult": _residual,
    "fditk.fdi.result.DetectionResult": _detection,
    "fditk.fdi.result.IsolabilityResult": _isolability,
    "fditk.diagnosis.result.DiagnosisResult": _diagnosis,
    "fditk.design.result.ExcitationResult": _excitation,
    "fditk.fleet.result.FleetResult": _fleet,
    "fditk.fmu.cosim.CosimResult": _cosim,
    "fditk.fmu.iocosim.IOCosimResult": _iocosim,
    "fditk.bank.result.IsolationResult": _isolation,
}
SLOW = {"fditk.fmu.cosim.CosimResult", "fditk.fmu.iocosim.IOCosimResult",
        "fditk.bank.result.IsolationResult", "fditk.design.result.ExcitationResult",
        "fditk.diagnosis.result.DiagnosisResult", "fditk.fleet.result.FleetResult"}


def _result_classes() -> set:
    """Every class of the package named ``...Result`` (not private), from the source."""
    found = set()
    for path in PACKAGE.rglob("*.py"):
        module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef) and node.name.endswith("Result") and \
                    not node.name.startswith("_") and node.name != "Result":
                found.add(f"{module}.{node.name}")
    return found


def _class(qualified):
    import importlib

    module, name = qualified.rsplit(".", 1)
    return getattr(importlib.import_module(module), name)


def test_every_result_class_follows_the_protocol():
    assert _result_classes() == set(MAKERS), "a result class without a test here"
    for name in MAKERS:
        cls = _class(name)
        assert issubclass(cls, Result), name
        for method in ("to_dict", "summary", "plot", "report"):
            assert getattr(cls, method) is not getattr(Result, method), (name, method)
        sig = __import__("inspect").signature
        assert list(sig(cls.plot).parameters)[:2] == ["self", "ax"], name
        assert sig(cls.plot).parameters["ax"].default is None, name
        rep = sig(cls.report).parameters
        assert list(rep)[:2] == ["self", "folder"], name
        assert rep["force"].kind is rep["force"].KEYWORD_ONLY and rep["force"].default is False


def _plain(x):
    """Only JSON's own types, all the way down."""
    if isinstance(x, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in x.items())
    if isinstance(x, list):
        return all(_plain(v) for v in x)
    return x is None or type(x) in (str, int, float, bool)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW
                                  else n for n in MAKERS])
def test_result_protocol(name, r2, faulty_log, tmp_path):
    res = MAKERS[name](r2, faulty_log, tmp_path)
    assert type(res) is _class(name)
    d = res.to_dict()
    assert _plain(d), name
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    text = res.summary()
    assert isinstance(text, str) and text.strip()

    # a new figure by default; the artists drawn, on its axes
    import matplotlib.pyplot as plt

    artists = res.plot()
    assert artists and all(isinstance(a, Artist) for a in artists), name
    fig = artists[0].axes.figure
    assert all(a.axes is not None and a.axes.figure is fig for a in artists)
    n_axes = len({id(a.axes) for a in artists})
    plt.close(fig)
    # on the axes given (as many as it drew on), nothing new opened
    given = list(Figure().subplots(n_axes, 1, squeeze=False)[:, 0])
    opened = plt.get_fignums()
    again = res.plot(given[0] if n_axes == 1 else given)
    assert plt.get_fignums() == opened
    assert {id(a.axes) for a in again} == {id(a) for a in given}
    assert len(again) == len(artists)

    # the report: PNGs and one page that embeds every one of them and links nothing
    before = json.dumps(d, sort_keys=True)
    folder = tmp_path / "report"
    page = res.report(folder)
    assert page.parent == folder and page.suffix == ".html"
    files = sorted(p.name for p in folder.iterdir())
    pngs = [f for f in files if f.endswith(".png")]
    assert [f for f in files if f.endswith(".html")] == [page.name] and pngs, files
    html = page.read_text(encoding="utf-8")
    for png in pngs:
        assert (folder / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert html.count('src="data:image/png;base64,') == len(pngs)
    assert not re.search(r"""(src|href)=["'](?!data:)""", html), "the page links a file"
    # never written into a folder that holds files without force, and nothing touched
    stamp = {f: (folder / f).read_bytes() for f in files}
    with pytest.raises(OutputExistsError, match=r"not empty.*force=True"):
        res.report(folder)
    assert {f: (folder / f).read_bytes() for f in files} == stamp
    assert res.report(folder, force=True) == page
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputExistsError, match="not a folder"):
        res.report(tmp_path / "file", force=True)
    # drawing and reporting leave the result as it was returned
    assert json.dumps(res.to_dict(), sort_keys=True) == before


@pytest.mark.slow
def test_diagnose_logs_returns_a_new_result_built_whole(r2, tmp_path):
    """diagnose_logs adds what only the whole diagnosis knows (the nominal residual, the
    validation, the model file) to a new result: the estimator's own stays as it was."""
    from fditk.diagnosis import Diagnosis

    log = ct_log(r2, duration=2.0, seed=4, friction=FRICTION)
    held = ct_log(r2, duration=2.0, seed=5, friction=FRICTION)
    robot = r2.with_effects(fditk.ViscousFriction("joint1", fv=0.1))
    res = fditk.diagnose_logs(robot, log, gain=50.0, candidates=["viscous_friction"],
                              validate=held)
    diag = Diagnosis(robot, gain=50.0, candidates=["viscous_friction"]).fit([log])
    own = diag.result_
    assert own.nominal is None and own.validation is None and own.model_text == ""
    assert res.nominal is not None and res.validation["log"] == str(held.path)
    (tmp_path / "m.toml").write_text(res.model_text)
    assert fditk.load_model(tmp_path / "m.toml").joint_names == r2.joint_names
    # the nominal residual is the bare model's: the URDF's error includes the friction
    bare = fditk.MomentumResidual(r2, res.gain).run(log.t, log.q, log.dq, log.tau)
    np.testing.assert_allclose(res.nominal.r, bare, rtol=1e-9, atol=1e-9)
