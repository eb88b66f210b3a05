"""Stepping FMUs from Python with fmpy: model exchange with fditk's RK4, co-simulation with
the FMU's own ``doStep``.

:class:`FMUPlant` runs FMI 3.0 model-exchange FMUs (fditk's or another tool's): inputs set,
the continuous states integrated with :func:`fditk.model.plant.rk4` (the integrator of
:func:`fditk.model.simulate.simulate`, inputs held over the step).  :class:`CoSimPlant` runs
FMI 2.0 and 3.0 co-simulation FMUs (fditk's RK4 in C, or another tool's solver).  :func:`open_plant` picks one by the FMU's kind.
"""
from __future__ import annotations

import contextlib
import ctypes
import shutil
from pathlib import Path

import numpy as np

from fditk.errors import FMUError
from fditk.fmu.archive import extract_fmu
from fditk.model.plant import rk4

__all__ = ["FMUPlant", "CoSimPlant", "open_plant"]


def _read_description(path: Path):
    """The model description of an FMU file, or an FMUError that names the file."""
    from fmpy import read_model_description

    from fditk.fmu.archive import check_fmu_archive

    check_fmu_archive(path)
    try:
        return read_model_description(str(path))
    except Exception as exc:     # fmpy raises plain exceptions on bad archives
        raise FMUError(f"{path}: not a readable FMU ({exc})") from None


def _require_binary(path, plat, hint=""):
    """An FMUError unless the FMU has a binary for ``plat`` (fmpy's platform name)."""
    import fmpy

    if not any(plat in p or "linux64" in p for p in fmpy.supported_platforms(str(path))):
        raise FMUError(f"{path}: no binary for this platform ({plat}){hint}")


def _fditk_file(unzipdir, name) -> Path:
    """Where fditk stores ``name`` in an unzipped FMU: ``extra/org.fditk/`` (FMI 3.0) or
    ``resources/`` (FMI 2.0)."""
    p = Path(unzipdir) / "extra" / "org.fditk" / name
    return p if p.is_file() else Path(unzipdir) / "resources" / name


def _recorded_contact_link(path: Path):
    """The ``# contact_link = NAME`` line fditk's export writes into the FMU's model file
    (None if absent or empty)."""
    if not path.is_file():
        return None
    for line in path.read_text().splitlines():
        key, _, value = line.lstrip("# ").partition("=")
        if key.strip() == "contact_link":
            return value.strip() or None
    return None


def _ranges(md, names) -> str:
    """The declared ranges of ``names`` in a model description, as text."""
    by_name = {v.name: v for v in md.modelVariables}
    out = []
    for n in names:
        v = by_name.get(n)
        lo, hi = getattr(v, "min", None), getattr(v, "max", None)
        out.append(f"{n} in [{lo if lo is not None else '-inf'}, "
                   f"{hi if hi is not None else 'inf'}]")
    return "declared " + ", ".join(out)


def _check_binary_loads(plant, plat, ident):
    """Load the FMU's shared library once before fmpy does: fmpy changes into the
    binary's folder to load it and stays there when loading fails (a garbage binary)."""
    import fmpy

    lib = Path(plant.unzipdir) / "binaries" / plat / (ident + fmpy.sharedLibraryExtension)
    if lib.is_file():
        try:
            ctypes.CDLL(str(lib))
        except OSError as exc:
            raise FMUError(f"{plant.path}: the FMU's binary {lib.relative_to(plant.unzipdir)} "
                           f"cannot be loaded here ({exc})") from None


@contextlib.contextmanager
def _removed_on_failure(plant):
    """Around loading an unpacked FMU: on any failure its folder is removed, and what the
    FMU's own code or fmpy raised (a binary that does not load, an instance refused)
    becomes an FMUError naming the file."""
    try:
        yield
    except BaseException as exc:
        try:
            if plant.fmu is not None:
                plant.fmu.freeInstance()
        except Exception:                 # the instance may never have been made
            pass
        shutil.rmtree(plant.unzipdir, ignore_errors=True)
        plant.unzipdir = None
        if isinstance(exc, Exception) and not isinstance(exc, FMUError):
            raise FMUError(f"{plant.path}: the FMU cannot be loaded or started here "
                           f"({type(exc).__name__}: {str(exc)[:300]})") from None
        raise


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
        self.unzipdir = None
        if md.fmiVersion != "3.0" or md.modelExchange is None:
            raise FMUError(f"{path}: FMI {md.fmiVersion} "
                           f"{'model exchange' if md.modelExchange else 'co-simulation'}; "
                           "FMUPlant steps FMI 3.0 model-exchange FMUs")
        _require_binary(path, fmpy.platform_tuple, "; rebuild it on this platform (fditk.fmu.export_robot_fmu)")
        self.path = path
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.unzipdir = extract_fmu(path)
        self.fmu = None
        with _removed_on_failure(self):
            _check_binary_loads(self, fmpy.platform_tuple, md.modelExchange.modelIdentifier)
            from fmpy.fmi3 import FMU3Model
            self.fmu = FMU3Model(guid=md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=md.modelExchange.modelIdentifier,
                                 instanceName="fditk")
            self.fmu.instantiate()
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
            self.fmu.enterContinuousTimeMode()
            self._start(md)

    def _start(self, md):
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
        p = self._model_toml()
        if not p.is_file():
            return None
        from fditk.model.modelfile import load_model
        return load_model(p)

    def contact_link(self):
        """The link that takes the FMU's contact force ``F_x..F_z``, as recorded by fditk's
        export (None when the FMU does not record it)."""
        return _recorded_contact_link(self._model_toml())

    def _model_toml(self):
        return _fditk_file(self.unzipdir, "model.toml")

    def fditk_plant_file(self):
        """The text of the plant file a plant package stored in the FMU (e.g. the soft
        trunk's ``soft_trunk.toml``) as ``(name, text)``, or None."""
        for where in (Path(self.unzipdir) / "extra" / "org.fditk",
                      Path(self.unzipdir) / "resources"):
            if where.is_dir():
                for p in sorted(where.glob("*.toml")):
                    if p.name != "model.toml":
                        return p.name, p.read_text()
        return None

    def ref(self, names):
        """Value references of the variables ``names`` (an FMUError names missing ones)."""
        missing = [n for n in names if n not in self.vr]
        if missing:
            raise FMUError(f"{self.path}: no variable(s) {missing}; it has "
                           f"{sorted(self.vr)[:20]}...")
        return [self.vr[n] for n in names]

    def set(self, names, values):
        """Set real variables (inputs) by name; they hold until set again.

        Raises
        ------
        FMUError
            The FMU refused a value (fditk's FMUs refuse one outside the variable's
            declared ``min``/``max``, and NaN): names the variable and its range.
        """
        values = [float(v) for v in values]
        refs = self.ref(names)
        try:
            if getattr(self, "fmi3", True):
                self.fmu.setFloat64(refs, values)
            else:
                self.fmu.setReal(refs, values)
        except Exception as exc:              # fmpy raises a plain Exception on fmiError
            raise FMUError(f"{self.path}: the FMU refused "
                           f"{', '.join(f'{n} = {v!r}' for n, v in zip(names, values))} "
                           f"({_ranges(self.md, names)}; {exc})") from None

    def get(self, names):
        """Real variables by name at the current state, as an array."""
        return np.array(self.fmu.getFloat64(self.ref(names)))

    def set_state(self, x):
        """Set the continuous states (order :attr:`state_names`)."""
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
        """Advance by ``h`` seconds, inputs held (zero-order hold), classic RK4.

        Parameters
        ----------
        h : float, s
        substeps : int
            RK4 steps of ``h / substeps`` (:func:`fditk.model.plant.rk4`).

        Returns
        -------
        x : (nx,) array
            The continuous states at the new time (order :attr:`state_names`).
        """
        x = rk4(self._f, self.x, h, substeps, t=self.t)
        self.x, self.t = x, self.t + h
        self.fmu.setTime(self.t)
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
        """Terminate and free the FMU instance and remove its unzipped folder."""
        try:
            if self.fmu is not None:
                self.fmu.terminate()
                self.fmu.freeInstance()
        finally:
            if self.unzipdir:
                shutil.rmtree(self.unzipdir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class CoSimPlant:
    """A co-simulation FMU (FMI 2.0 or 3.0; fditk's own, or another tool's such as a
    pythonfmu slave): inputs set, ``doStep``, outputs ``q_<joint>``, ``dq_<joint>`` read
    back."""

    def __init__(self, path):
        import fmpy

        path = Path(path)
        md = _read_description(path)
        if md.coSimulation is None:
            raise FMUError(f"{path}: not a co-simulation FMU")
        if md.fmiVersion not in ("2.0", "3.0"):
            raise FMUError(f"{path}: FMI {md.fmiVersion} co-simulation; CoSimPlant runs FMI "
                           "2.0 and 3.0 co-simulation FMUs")
        self.path, self.md = path, md
        self.fmi3 = md.fmiVersion == "3.0"
        _require_binary(path, fmpy.platform_tuple if self.fmi3 else fmpy.platform)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.unzipdir = extract_fmu(path)
        self.fmu = None
        kw = dict(guid=md.guid, unzipDirectory=self.unzipdir,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fditk")
        with _removed_on_failure(self):
            _check_binary_loads(self, fmpy.platform_tuple if self.fmi3 else fmpy.platform,
                                md.coSimulation.modelIdentifier)
            if self.fmi3:
                from fmpy.fmi3 import FMU3Slave
                self.fmu = FMU3Slave(**kw)
                self.fmu.instantiate()
                self.fmu.enterInitializationMode(startTime=0.0)
                self.fmu.exitInitializationMode()
            else:
                from fmpy.fmi2 import FMU2Slave
                self.fmu = FMU2Slave(**kw)
                self.fmu.instantiate()
                self.fmu.setupExperiment(startTime=0.0)
                self.fmu.enterInitializationMode()
                self.fmu.exitInitializationMode()
        self.t = 0.0
        self.state_names = None

    ref = FMUPlant.ref
    set = FMUPlant.set

    def get(self, names):
        """Real variables by name, as an array."""
        if self.fmi3:
            return np.array(self.fmu.getFloat64(self.ref(names)))
        return np.array(self.fmu.getReal(self.ref(names)))

    def _model_toml(self):
        return _fditk_file(self.unzipdir, "model.toml")

    contact_link = FMUPlant.contact_link
    fditk_model = FMUPlant.fditk_model
    fditk_plant_file = FMUPlant.fditk_plant_file

    def set_initial(self, joints, q0, dq0):
        """Start where the FMU allows: fditk's co-simulation FMUs (and pythonfmu slaves)
        take ``q_``/``dq_`` values at any time."""
        gen = self.md.generationTool or ""
        if (gen == "fditk" or "PythonFMU" in gen) and self.fditk_model() is not None:
            self.set([f"q_{j}" for j in joints] + [f"dq_{j}" for j in joints],
                     list(q0) + list(dq0))

    def read(self, joints):
        """Current outputs ``q_<joint>``, ``dq_<joint>`` (order ``joints``)."""
        return (self.get([f"q_{j}" for j in joints]), self.get([f"dq_{j}" for j in joints]))

    def step(self, h, substeps=None):
        """Advance by ``h`` seconds with the FMU's own solver (``substeps`` is ignored:
        fditk's co-simulation FMUs take their RK4 step from their ``rk4_step``)."""
        self.fmu.doStep(self.t, h)
        self.t += h

    close = FMUPlant.close
    __enter__ = FMUPlant.__enter__
    __exit__ = FMUPlant.__exit__


def open_plant(path):
    """:class:`FMUPlant` for model-exchange FMUs, :class:`CoSimPlant` for co-simulation ones."""
    md = _read_description(Path(path))
    if md.modelExchange is not None and md.fmiVersion == "3.0":
        return FMUPlant(path)
    if md.coSimulation is not None:
        return CoSimPlant(path)
    return FMUPlant(path)           # raises the version/kind error
