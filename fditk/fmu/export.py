"""Robot plants as FMUs (FMI 3.0 model exchange through CasADi) and a stepping harness (fmpy).

A plant is the robot's symbolic dynamics (rigid bodies plus its effects) with the
actuator faults and a contact force as inputs:

    inputs   tau_<joint>             commanded torque [N m]
             scale_<joint>           actuator effectiveness (1 healthy, 0 lost), start 1
             bias_<joint>            added actuator torque [N m], start 0
             F_x, F_y, F_z           force on the contact link at its centre of mass,
                                     world axes [N] (optional)
             Fbias_x, Fbias_y, Fbias_z  force-sensor fault: the sensor reads F + Fbias
    outputs  F_meas_x, F_meas_y, F_meas_z  the force sensor at the contact link (optional)
    states   q_<joint>, dq_<joint>   (outputs as well)
    outputs  tau_applied_<joint>

The FMU is built from one CasADi ``DaeBuilder`` (``export_fmu``, ``compile_fmu``,
``pack_fmu``); the C compiler gets fmpy's FMI 3 headers.  The export names helper
variables ``__assign__der(x)__``, which are not legal under the "structured" naming
convention; they are renamed ``assign_der_x`` in ``modelDescription.xml`` (the C code
uses value references only), so ``fmpy.validation.validate_fmu`` passes.
"""
from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from fditk.errors import FMUError
from fditk.model.dynamics import SymbolicDynamics
from fditk.model.robots import Robot
from fditk.model.simulate import forward_dynamics

__all__ = ["FMUError", "robot_plant_dae", "export_robot_fmu", "export_dae_fmu",
           "FMUPlant", "CoSimPlant", "open_plant"]



def _ident(s):
    return re.sub(r"[^A-Za-z0-9_]", "_", s)


def robot_plant_dae(robot: Robot, name=None, contact_link=None) -> ca.DaeBuilder:
    """The robot plant as a CasADi ``DaeBuilder`` (see the module docstring for variables)."""
    dyn = SymbolicDynamics(robot)
    nv = robot.nv
    te = ca.SX.sym("te", nv)
    sc, bi, Fc = ca.SX.sym("sc", nv), ca.SX.sym("bi", nv), ca.SX.sym("Fc", 3)
    tau_app = sc * dyn.tau + bi
    ext = te
    if contact_link is not None:
        # the force acts at the link's centre of mass (as fditk.fdi assumes)
        from fditk.model.contact import contact_point
        Jc = dyn.point_jacobian(contact_link, contact_point(robot, contact_link))
        ext = te + Jc.T @ Fc
    ddq = forward_dynamics(dyn, tau_app, ext)
    f = ca.Function("f", [dyn.q, dyn.dq, dyn.tau, sc, bi, te, Fc], [ddq, tau_app])
    dae = ca.DaeBuilder(_ident(name or f"fditk_{robot.name}"))
    J = [_ident(j) for j in robot.joint_names]
    q = [dae.add(f"q_{j}", "output", {}) for j in J]
    dq = [dae.add(f"dq_{j}", "output", {}) for j in J]
    tau = [dae.add(f"tau_{j}", "input", {"start": 0.0}) for j in J]
    scale = [dae.add(f"scale_{j}", "input", {"start": 1.0}) for j in J]
    bias = [dae.add(f"bias_{j}", "input", {"start": 0.0}) for j in J]
    F = [dae.add(f"F_{a}", "input", {"start": 0.0}) for a in "xyz"] if contact_link else \
        [0.0, 0.0, 0.0]
    if contact_link:
        Fb = [dae.add(f"Fbias_{a}", "input", {"start": 0.0}) for a in "xyz"]
        Fm = [dae.add(f"F_meas_{a}", "output", {}) for a in "xyz"]
        for a in range(3):
            dae.eq(Fm[a], F[a] + Fb[a])
    acc, tapp = f(ca.vertcat(*q), ca.vertcat(*dq), ca.vertcat(*tau), ca.vertcat(*scale),
                  ca.vertcat(*bias), ca.MX.zeros(nv), ca.vertcat(*F))
    tout = [dae.add(f"tau_applied_{j}", "output", {}) for j in J]
    for i in range(nv):
        dae.eq(dae.der(q[i]), dq[i])
        dae.eq(dae.der(dq[i]), acc[i])
        dae.eq(tout[i], tapp[i])
    return dae


def _fmi3_include():
    import fmpy

    inc = Path(fmpy.__file__).parent / "c-code"
    if not (inc / "fmi3Functions.h").is_file():
        raise FMUError(f"fmpy's FMI 3 headers are missing in {inc}; reinstall fmpy")
    return str(inc)


def export_robot_fmu(robot: Robot, path, *, contact_link=None, force=False) -> Path:
    """Build an FMI 3.0 model-exchange FMU of the robot plant at ``path``.

    The fditk model (robot source and effects) travels inside the archive as
    ``extra/org.fditk/model.toml``, so ``fditk cosim`` can build the controller and the
    residual generator for it.
    """
    from fditk.model.modelfile import model_toml

    path = Path(path).resolve()
    if path.exists() and not force:
        raise FileExistsError(f"{path} exists; pass --force to replace it")
    dae = robot_plant_dae(robot, path.stem, contact_link)
    text = model_toml(robot, header=f"contact_link = {contact_link or ''}")
    return export_dae_fmu(dae, path, extra={"model.toml": text}, force=force)


def export_dae_fmu(dae: ca.DaeBuilder, path, *, extra=None, force=False) -> Path:
    """Any CasADi ``DaeBuilder`` as an FMI 3.0 model-exchange FMU at ``path``.

    ``extra`` maps file names to text stored under ``extra/org.fditk/`` in the archive.
    Helper variable names are made legal for the structured naming convention.
    """
    path = Path(path).resolve()
    if path.exists() and not force:
        raise FileExistsError(f"{path} exists; pass --force to replace it")
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="fditk-fmu-") as tmp:
        try:
            os.chdir(tmp)
            files = dae.export_fmu({"no_warning": True})
            try:
                files = dae.compile_fmu(files, {"include_dirs": [_fmi3_include()]})
            except RuntimeError as exc:
                raise FMUError(f"compiling the FMU sources failed (is gcc installed?): {exc}") \
                    from None
            _fix_names("modelDescription.xml")
            for name, text in (extra or {}).items():
                local = "fditk_" + name
                Path(local).write_text(text)
                files[local] = f"extra/org.fditk/{name}"
            out = dae.pack_fmu(files, {})
            path.parent.mkdir(parents=True, exist_ok=True)
            shutil.move(os.path.join(tmp, out), path)
        finally:
            os.chdir(cwd)
    return path


def _fix_names(xml_path):
    text = Path(xml_path).read_text()
    text = re.sub(r'__assign__der\(([A-Za-z0-9_]+)\)__', r"assign_der_\1", text)
    text = re.sub(r'__assign__([A-Za-z0-9_]+)__', r"assign_\1", text)
    Path(xml_path).write_text(text)


def _read_description(path: Path):
    """The model description of an FMU file, or an FMUError that names the file."""
    from fmpy import read_model_description

    if not path.is_file():
        raise FMUError(f"{path}: no such FMU")
    try:
        return read_model_description(str(path))
    except Exception as exc:     # fmpy raises plain exceptions on bad archives
        raise FMUError(f"{path}: not a readable FMU ({exc})") from None


def _require_binary(path, plat, hint=""):
    """An FMUError unless the FMU has a binary for ``plat`` (fmpy's platform name)."""
    import fmpy

    if not any(plat in p or "linux64" in p for p in fmpy.supported_platforms(str(path))):
        raise FMUError(f"{path}: no binary for this platform ({plat}){hint}")


class FMUPlant:
    """Step an FMI 3.0 model-exchange FMU (from fditk or another tool) with fixed-step RK4.

    Parameters
    ----------
    path : path
        The ``.fmu`` file.
    """

    def __init__(self, path):
        import fmpy

        path = Path(path)
        md = _read_description(path)
        if md.fmiVersion != "3.0" or md.modelExchange is None:
            raise FMUError(f"{path}: FMI {md.fmiVersion} "
                           f"{'model exchange' if md.modelExchange else 'co-simulation'}; "
                           "FMUPlant steps FMI 3.0 model-exchange FMUs")
        _require_binary(path, fmpy.platform_tuple, "; rebuild it here with `fditk fmu export`")
        self.path = path
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.unzipdir = fmpy.extract(str(path))
        from fmpy.fmi3 import FMU3Model
        self.fmu = FMU3Model(guid=md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=md.modelExchange.modelIdentifier,
                             instanceName="fditk")
        self.fmu.instantiate()
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.fmu.enterContinuousTimeMode()
        import ctypes

        self.nx = md.numberOfContinuousStates
        self._xb = np.zeros(self.nx)
        self._db = np.zeros(self.nx)
        dp = ctypes.POINTER(ctypes.c_double)
        self._xp = self._xb.ctypes.data_as(dp)
        self._dp = self._db.ctypes.data_as(dp)
        self.fmu.getContinuousStates(self._xp, self.nx)
        self.x = self._xb.copy()
        self.t = 0.0
        # the state order: the variables whose derivatives the FMU declares
        by_vr = {v.valueReference: v for v in md.modelVariables}
        self.state_names = [v.derivative.name for v in md.derivatives] \
            if md.derivatives and hasattr(md.derivatives[0], "derivative") else []
        if not self.state_names:
            self.state_names = [by_vr[d.variable.valueReference].derivative.name
                                for d in md.derivatives]

    def fditk_model(self):
        """The fditk model stored in the FMU (None for FMUs fditk did not make)."""
        p = Path(self.unzipdir) / "extra" / "org.fditk" / "model.toml"
        if not p.is_file():
            return None
        from fditk.model.modelfile import load_model
        return load_model(p)

    def ref(self, names):
        missing = [n for n in names if n not in self.vr]
        if missing:
            raise FMUError(f"{self.path}: no variable(s) {missing}; it has "
                           f"{sorted(self.vr)[:20]}...")
        return [self.vr[n] for n in names]

    def set(self, names, values):
        self.fmu.setFloat64(self.ref(names), [float(v) for v in values])

    def get(self, names):
        return np.array(self.fmu.getFloat64(self.ref(names)))

    def set_state(self, x):
        self.x = np.asarray(x, float).copy()
        self._put(self.x)

    def _put(self, x):
        self._xb[:] = x
        self.fmu.setContinuousStates(self._xp, self.nx)

    def _f(self, t, x):
        self.fmu.setTime(t)
        self._put(x)
        self.fmu.getContinuousStateDerivatives(self._dp, self.nx)
        return self._db.copy()

    def step(self, h, substeps=2):
        """Advance by ``h`` seconds, inputs held (zero-order hold), classic RK4."""
        hs = h / substeps
        x, t = self.x, self.t
        for _ in range(substeps):
            k1 = self._f(t, x)
            k2 = self._f(t + hs / 2, x + hs / 2 * k1)
            k3 = self._f(t + hs / 2, x + hs / 2 * k2)
            k4 = self._f(t + hs, x + hs * k3)
            x = x + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += hs
        self.x, self.t = x, t
        self.fmu.setTime(t)
        self._put(x)
        return x

    def set_initial(self, joints, q0, dq0):
        """Start the plant at ``q0, dq0`` (joint order ``joints``, identifier-safe names)."""
        x = []
        for nm in self.state_names:
            kind, jn = nm.split("_", 1)
            i = joints.index(jn)
            x.append(q0[i] if kind == "q" else dq0[i])
        self.set_state(x)

    def read(self, joints):
        """Current joint positions and velocities (order ``joints``)."""
        idx_q = [self.state_names.index(f"q_{j}") for j in joints]
        idx_dq = [self.state_names.index(f"dq_{j}") for j in joints]
        return self.x[idx_q], self.x[idx_dq]

    def close(self):
        try:
            self.fmu.terminate()
            self.fmu.freeInstance()
        finally:
            shutil.rmtree(self.unzipdir, ignore_errors=True)


class CoSimPlant:
    """A co-simulation FMU (FMI 2.0, e.g. one built with pythonfmu or another tool): inputs
    set, ``doStep``, outputs ``q_<joint>``, ``dq_<joint>`` read back."""

    def __init__(self, path):
        import fmpy

        path = Path(path)
        md = _read_description(path)
        if md.coSimulation is None:
            raise FMUError(f"{path}: not a co-simulation FMU")
        if md.fmiVersion != "2.0":
            raise FMUError(f"{path}: FMI {md.fmiVersion} co-simulation; CoSimPlant runs FMI 2.0 "
                           "co-simulation FMUs (FMI 3.0: export model exchange)")
        _require_binary(path, fmpy.platform)
        from fmpy.fmi2 import FMU2Slave

        self.path, self.md = path, md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.unzipdir = fmpy.extract(str(path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="fditk")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.t = 0.0
        self.state_names = None

    ref = FMUPlant.ref

    def set(self, names, values):
        self.fmu.setReal(self.ref(names), [float(v) for v in values])

    def get(self, names):
        return np.array(self.fmu.getReal(self.ref(names)))

    def fditk_model(self):
        """The fditk model inside an FMU that fditk exported (None for other tools')."""
        p = Path(self.unzipdir) / "resources" / "model.toml"
        if not p.is_file():
            return None
        from fditk.model.modelfile import load_model
        return load_model(p)

    def set_initial(self, joints, q0, dq0):
        """Start where the FMU allows: fditk's FMI 2.0 plants take q_/dq_ start values."""
        if self.md.generationTool and "PythonFMU" in self.md.generationTool and \
                self.fditk_model() is not None:
            self.set([f"q_{j}" for j in joints] + [f"dq_{j}" for j in joints],
                     list(q0) + list(dq0))

    def read(self, joints):
        return (self.get([f"q_{j}" for j in joints]), self.get([f"dq_{j}" for j in joints]))

    def step(self, h):
        self.fmu.doStep(self.t, h)
        self.t += h

    close = FMUPlant.close


def open_plant(path):
    """:class:`FMUPlant` for model-exchange FMUs, :class:`CoSimPlant` for co-simulation ones."""
    md = _read_description(Path(path))
    if md.modelExchange is not None and md.fmiVersion == "3.0":
        return FMUPlant(path)
    if md.coSimulation is not None:
        return CoSimPlant(path)
    return FMUPlant(path)           # raises the version/kind error
