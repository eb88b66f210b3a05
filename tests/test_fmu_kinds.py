"""The three FMU kinds (FMI 3.0 model exchange, FMI 3.0 and FMI 2.0 co-simulation) as any
tool sees them: a C host without -lm loads them with dlopen(RTLD_NOW), fmpy alone (no
fditk in the environment) simulates them, parameters and start values are settable, and
the results agree with fditk.simulate (the plant's own RK4) and Pinocchio."""
import importlib.metadata
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import fditk
from fditk.fmu.export import export_robot_fmu

KINDS = ("me3", "cs3", "cs2")


@pytest.fixture(scope="module")
def fmus_2r(tmp_path_factory):
    """The 2R robot with viscous friction on joint 1, in every kind."""
    from fditk.model.effects import ViscousFriction

    robot = fditk.load_robot("planar_2r").with_effects(ViscousFriction("joint1", fv=0.3))
    d = tmp_path_factory.mktemp("kinds")
    return robot, {k: export_robot_fmu(robot, d / f"r2_{k}.fmu", kind=k) for k in KINDS}


def _binary(path, tmp):
    with zipfile.ZipFile(path) as z:
        so = [n for n in z.namelist() if n.startswith("binaries/") and n.endswith(".so")]
        assert len(so) == 1
        out = tmp / Path(so[0]).name
        out.write_bytes(z.read(so[0]))
        return out, z.namelist()


_HOST = r"""
#include <dlfcn.h>
#include <stdio.h>
typedef void *(*inst2)(const char *, int, const char *, const char *, const void *, int, int);
typedef int (*rw)(void *, const unsigned int *, size_t, double *);
typedef int (*step2)(void *, double, double, int);
int main(int argc, char **argv) {
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) { printf("dlopen failed: %s\n", dlerror()); return 1; }
    if (argc > 2) {          /* FMI 2.0 co-simulation: instantiate, step, read q_joint1 */
        inst2 inst = (inst2)dlsym(h, "fmi2Instantiate");
        rw get = (rw)dlsym(h, "fmi2GetReal");
        step2 step = (step2)dlsym(h, "fmi2DoStep");
        unsigned int vr = 1;
        double q;
        void *c = inst("host", 1, NULL, "", NULL, 0, 0);
        if (!c || step(c, 0.0, 0.1, 1) != 0 || get(c, &vr, 1, &q) != 0) return 2;
        printf("q_joint1 %.12f\n", q);
    }
    printf("loaded\n");
    return 0;
}
"""


def test_binaries_link_libm_and_load_in_a_c_host_without_it(fmus_2r, tmp_path):
    """readelf lists libm as NEEDED; a gcc-built host without -lm dlopens each binary with
    RTLD_NOW and steps the FMI 2.0 one (sin/cos resolved at run time)."""
    if shutil.which("gcc") is None or shutil.which("readelf") is None:
        pytest.skip("gcc/readelf not installed")
    host = tmp_path / "host"
    (tmp_path / "host.c").write_text(_HOST)
    subprocess.run(["gcc", str(tmp_path / "host.c"), "-o", str(host), "-ldl"], check=True)
    assert "libm" not in subprocess.run(["readelf", "-d", str(host)], capture_output=True,
                                        text=True).stdout
    robot, fmus = fmus_2r
    for kind, path in fmus.items():
        so, names = _binary(path, tmp_path)
        needed = subprocess.run(["readelf", "-d", str(so)], capture_output=True,
                                text=True).stdout
        assert "libm.so" in needed, (kind, needed)
        assert not any(lib in needed for lib in ("libpython", "libcasadi", "libstdc++"))
        assert {"sources/fditk_fmu.c", "sources/fditk_model.c",
                "sources/fditk_config.h"} <= set(names)
        args = [str(host), str(so)] + (["step"] if kind == "cs2" else [])
        p = subprocess.run(args, capture_output=True, text=True)
        assert p.returncode == 0 and "loaded" in p.stdout, (kind, p.stdout, p.stderr)
        if kind == "cs2":
            q = float(p.stdout.split("q_joint1")[1].split()[0])
            # from rest at q = 0 the arm falls: after 0.1 s it has moved, finitely
            assert np.isfinite(q) and 1e-4 < abs(q) < 1.0


def test_parameters_units_and_start_values_declared(fmus_2r):
    import fmpy
    from fmpy.validation import validate_fmu

    robot, fmus = fmus_2r
    for kind, path in fmus.items():
        assert validate_fmu(str(path)) == [], kind
        md = fmpy.read_model_description(str(path))
        v = {x.name: x for x in md.modelVariables}
        assert md.fmiVersion == ("2.0" if kind == "cs2" else "3.0")
        assert (md.modelExchange is not None) == (kind == "me3")
        fv = v["viscous_friction_joint1_fv"]
        assert fv.causality == "parameter" and fv.variability == "tunable"
        assert float(fv.start) == 0.3 and fv.unit == "N m s/rad"
        assert v["payload_mass"].unit == "kg" and float(v["payload_mass"].start) == 0.0
        assert v["link_mass_joint2"].unit == "kg" and float(v["link_mass_joint2"].min) == 0.0
        for j in robot.joint_names:
            assert v[f"q_{j}"].initial == "exact" and v[f"q_{j}"].unit == "rad"
            assert v[f"dq_{j}"].initial == "exact" and v[f"dq_{j}"].unit == "rad/s"
        assert ("rk4_step" in v) == (kind != "me3")


def _fmpy_only_path(dest: Path) -> Path:
    """A folder of links to fmpy and its requirements only (not fditk, casadi, pinocchio)."""
    import re

    dest.mkdir(exist_ok=True)
    todo, seen = ["fmpy"], set()
    while todo:
        name = todo.pop()
        key = re.sub(r"[-_.]+", "-", name).lower()
        if key in seen:
            continue
        seen.add(key)
        dist = importlib.metadata.distribution(name)
        for f in dist.files or []:
            top = f.parts[0]
            if top.endswith((".dist-info", ".pth")) or top in ("..", "__pycache__") or \
                    top.endswith(".py") and top.startswith("_"):
                continue
            src = Path(dist.locate_file(top))
            if src.exists() and not (dest / top).exists():
                (dest / top).symlink_to(src)
        for req in dist.requires or []:
            if "extra ==" in req:
                continue
            todo.append(re.split(r"[ ;<>=!~\[]", req, maxsplit=1)[0])
    assert not (dest / "fditk").exists() and not (dest / "casadi").exists()
    return dest


_RUN = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
try:
    import fditk
    raise SystemExit("fditk is importable here")
except ImportError:
    pass
import fmpy
out = {}
for kind, path in json.loads(sys.argv[2]).items():
    opts = dict(solver="CVode", relative_tolerance=1e-10) if kind == "me3" else {}
    r = fmpy.simulate_fmu(path, stop_time=1.0, output_interval=1e-3,
                          start_values=json.loads(sys.argv[3]), output=json.loads(sys.argv[4]),
                          **opts)
    out[kind] = {n: r[n].tolist() for n in r.dtype.names}
print(json.dumps(out))
"""


@pytest.mark.slow
def test_every_kind_runs_in_fmpy_alone_and_matches_fditk_simulate(fmus_2r, tmp_path):
    """fmpy in an isolated interpreter (-I -S, fmpy and its requirements only) simulates
    each kind from settable start values and a tuned parameter; the co-simulation FMUs
    (RK4 at rk4_step = 1 ms / 4) agree with fditk.simulate (the same RK4, 4 substeps) to
    round-off, the model-exchange FMU under CVode (rtol 1e-10) to RK4's error."""
    from fditk.model.effects import ViscousFriction

    robot, fmus = fmus_2r
    site = _fmpy_only_path(tmp_path / "site")
    start = {"q_joint1": 0.5, "dq_joint2": -0.3, "tau_joint1": 4.0, "tau_joint2": 1.0,
             "viscous_friction_joint1_fv": 0.8}
    names = ["q_joint1", "q_joint2", "dq_joint1", "dq_joint2"]
    p = subprocess.run([sys.executable, "-I", "-S", "-c", _RUN, str(site),
                        json.dumps({k: str(v) for k, v in fmus.items()}), json.dumps(start),
                        json.dumps(names)], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    runs = json.loads(p.stdout)
    # the reference: fditk's own simulation of the plant with the tuned friction
    plant = fditk.load_robot("planar_2r").with_effects(ViscousFriction("joint1", fv=0.8))
    t = np.arange(0, 1.0 + 5e-4, 1e-3)
    tau = np.tile([4.0, 1.0], (t.size, 1))
    ref = fditk.simulate(plant, t, q0=[0.5, 0.0], dq0=[0.0, -0.3], tau_ff=tau, substeps=4)
    for kind, r in runs.items():
        tt = np.array(r["time"])
        assert np.allclose(tt, t[:tt.size]) and tt.size == t.size, kind
        Q = np.column_stack([r["q_joint1"], r["q_joint2"]])
        DQ = np.column_stack([r["dq_joint1"], r["dq_joint2"]])
        assert abs(Q[0, 0] - 0.5) < 1e-12 and abs(DQ[0, 1] + 0.3) < 1e-12
        tol = 1e-9 if kind != "me3" else 1e-6
        assert np.abs(Q - ref.q_true).max() < tol, (kind, np.abs(Q - ref.q_true).max())
        assert np.abs(DQ - ref.dq_true).max() < 10 * tol, kind
    # the arm moved: the comparison is not of two resting states
    assert np.ptp(ref.q_true[:, 1]) > 0.1


def test_cosimulation_fmu_substeps_are_rk4_at_its_step(fmus_2r):
    """A 10 ms communication step taken in ceil(10 ms / rk4_step) RK4 substeps: with
    rk4_step = 2.5 ms it is fditk's RK4 with 4 substeps per 10 ms sample; Pinocchio's ABA
    integrated by scipy agrees to RK4's error."""
    import pinocchio as pin
    from scipy.integrate import solve_ivp

    from fditk.fmu.stepping import CoSimPlant

    robot, fmus = fmus_2r
    plant = CoSimPlant(fmus["cs3"])
    try:
        plant.set(["rk4_step", "q_joint1", "dq_joint1"], [2.5e-3, -0.4, 0.2])
        X = []
        for _ in range(50):
            plant.set(["tau_joint1", "tau_joint2"], [3.0, -1.0])
            plant.step(0.01)
            X.append(plant.get(["q_joint1", "q_joint2"]))
        X = np.array(X)
    finally:
        plant.close()
    t = np.arange(0, 0.5 + 5e-3, 0.01)
    ref = fditk.simulate(robot, t, q0=[-0.4, 0.0], dq0=[0.2, 0.0],
                         tau_ff=np.tile([3.0, -1.0], (t.size, 1)), substeps=4)
    assert np.abs(X - ref.q_true[1:]).max() < 1e-10
    m, d = robot.model, robot.model.createData()

    def f(_, y):
        tau = np.array([3.0, -1.0]) - np.array([0.3 * y[2], 0.0])
        return np.concatenate([y[2:], pin.aba(m, d, y[:2], y[2:], tau)])

    sol = solve_ivp(f, (0, 0.5), [-0.4, 0.0, 0.2, 0.0], t_eval=t[1:], rtol=1e-11, atol=1e-12)
    err = np.abs(X - sol.y[:2].T).max()
    assert 1e-12 < err < 1e-5, err


def test_payload_parameter_is_the_payload_effect(fmus_2r):
    """payload_mass and payload_com_x set on the FMU give the dynamics of the robot with a
    Payload effect of that mass and centre of mass (fditk.simulate)."""
    from fditk.fmu.stepping import CoSimPlant
    from fditk.model.effects_inertial import Payload

    robot, fmus = fmus_2r
    plant = CoSimPlant(fmus["cs2"])
    try:
        plant.set(["payload_mass", "payload_com_x", "rk4_step"], [1.5, 0.2, 2.5e-4])
        Q = [plant.get(["q_joint1", "q_joint2"])]
        for _ in range(300):
            plant.step(1e-3)
            Q.append(plant.get(["q_joint1", "q_joint2"]))
    finally:
        plant.close()
    t = np.arange(301) * 1e-3
    heavy = robot.with_effects(Payload(mass=1.5, com=[0.2, 0.0, 0.0]))
    ref = fditk.simulate(heavy, t, q0=[0.0, 0.0], dq0=[0.0, 0.0], substeps=4)
    light = fditk.simulate(robot, t, q0=[0.0, 0.0], dq0=[0.0, 0.0], substeps=4)
    assert np.abs(np.array(Q) - ref.q_true).max() < 1e-9
    assert np.abs(ref.q_true - light.q_true).max() > 1e-2


@pytest.mark.slow
def test_cli_cosim_runs_the_soft_trunk_fmu(tmp_path):
    """`fditk cosim` on the soft trunk FMU fditk exported: an open-loop I/O log."""
    fmu, log, js = tmp_path / "trunk.fmu", tmp_path / "trunk.csv", tmp_path / "c.json"
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "fmu", "export", "soft_trunk",
                        "--kind", "cs2", "--out", str(fmu)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "cosim", str(fmu), "--duration",
                        "2", "--out", str(log), "--json", str(js)], capture_output=True,
                       text=True)
    assert p.returncode == 0, p.stderr
    assert "not made by fditk" not in p.stdout + p.stderr
    head = log.read_text().splitlines()[0].split(",")
    assert head == ["t", "u_1", "u_2", "u_3", "y_x", "y_z", "y_vx", "y_vz"]
    d = json.loads(js.read_text())
    assert d["samples"] == 201 and d["plant"] == "soft_trunk.toml"
    # the valves open: the trunk extends (y_z > 0), a physically sized few centimetres
    assert 1e-3 < d["output_range"]["y_z"][1] < 0.2


def test_fmu_and_cosim_help_name_every_kind_and_explain_every_option():
    import argparse

    from fditk.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    fmu_help = sub.choices["fmu"].format_help()
    for s in ("FMI 3.0 model exchange", "FMI 3.0 co-simulation", "FMI 2.0 co-simulation"):
        assert s in fmu_help
    fsub = next(a for a in sub.choices["fmu"]._actions
                if isinstance(a, argparse._SubParsersAction))
    for cmd in (fsub.choices["export"], sub.choices["cosim"]):
        for action in cmd._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help and len(action.help) > 10, (cmd.prog, action.dest)
    kind = next(a for a in fsub.choices["export"]._actions if a.dest == "kind")
    assert set(kind.choices) == {"me3", "cs3", "cs2"}


def test_link_mass_parameter_is_pinocchio_with_that_link_scaled(fmus_2r):
    """link_mass_joint2 = 1.5 x its URDF mass: the FMU's derivatives are Pinocchio's ABA of
    the model whose link-2 inertia (mass, first moment, rotational inertia) is scaled 1.5x."""
    import pinocchio as pin

    from fditk.fmu.stepping import FMUPlant

    robot, fmus = fmus_2r
    m = robot.model.copy()
    I = pin.Inertia(m.inertias[2])          # a copy: inertias[2] is a reference
    m.inertias[2] = pin.Inertia(1.5 * I.mass, I.lever, 1.5 * I.inertia)
    d = m.createData()
    plant = FMUPlant(fmus["me3"])
    try:
        assert abs(plant.get(["link_mass_joint2"])[0] - I.mass) < 1e-12
        plant.set(["link_mass_joint2"], [1.5 * I.mass])
        rng = np.random.default_rng(3)
        names = plant.state_names
        for _ in range(5):
            q, dq, tau = rng.normal(size=2), rng.normal(size=2), 3 * rng.normal(size=2)
            x = dict(zip(["q_joint1", "q_joint2", "dq_joint1", "dq_joint2"], [*q, *dq]))
            plant.set(["tau_joint1", "tau_joint2"], tau)
            f = plant._f(0.0, np.array([x[n] for n in names]))
            ddq = [f[names.index("dq_joint1")], f[names.index("dq_joint2")]]
            ref = pin.aba(m, d, q, dq, tau - np.array([0.3 * dq[0], 0.0]))
            np.testing.assert_allclose(ddq, ref, rtol=1e-9, atol=1e-9)
    finally:
        plant.close()
