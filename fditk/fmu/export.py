"""Robot plants as FMUs: FMI 3.0 model exchange, built by CasADi's ``DaeBuilder``.

A plant is :func:`fditk.model.plant.robot_plant` (the robot's symbolic dynamics, rigid
bodies plus its effects) with the actuator faults and a contact force as inputs:

    inputs   tau_<joint>             commanded torque [N m]
             scale_<joint>           actuator effectiveness (1 healthy, 0 lost), start 1
             bias_<joint>            added actuator torque [N m], start 0
             F_x, F_y, F_z           force on the contact link at its centre of mass,
                                     world axes [N] (optional)
             Fbias_x, Fbias_y, Fbias_z  force-sensor fault: the sensor reads F + Fbias
    outputs  F_meas_x, F_meas_y, F_meas_z  the force sensor at the contact link (optional)
    states   q_<joint>, dq_<joint>   (outputs as well)
    outputs  tau_applied_<joint>

The FMU is built from one CasADi ``DaeBuilder`` (``export_fmu``, ``compile_fmu``); the C
compiler gets fmpy's FMI 3 headers, and fditk zips the archive itself.  CasADi's
``export_fmu`` and ``compile_fmu`` write into the current working directory (they take no
directory option), so they run in a child process started in a temporary build folder
(:mod:`fditk.fmu._build`): the caller's working directory never changes.  The export
names helper variables ``__assign__der(x)__``, which are not legal under the
"structured" naming convention; they are renamed ``assign_der_x`` in
``modelDescription.xml`` (the C code uses value references only), so
``fmpy.validation.validate_fmu`` passes.

Stepping FMUs (:class:`FMUPlant`, :class:`CoSimPlant`, :func:`open_plant`) lives in
:mod:`fditk.fmu.stepping`; the names are re-exported here.
"""
from __future__ import annotations

import io
import json
import logging
import os
import pickle
import re
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Callable

import casadi as ca

from fditk.errors import FMUError
from fditk.io.files import atomic_write, check_output_path
from fditk.model.plant import robot_plant
from fditk.model.robots import Robot

from fditk.fmu.stepping import CoSimPlant, FMUPlant, open_plant  # noqa: E402  (re-export)

__all__ = ["FMUError", "robot_plant_dae", "export_robot_fmu", "export_dae_fmu",
           "FMUPlant", "CoSimPlant", "open_plant"]

log = logging.getLogger("fditk")


def _ident(s: str) -> str:
    """``s`` with every character that is not a letter, digit or ``_`` replaced by ``_``."""
    return re.sub(r"[^A-Za-z0-9_]", "_", s)


def robot_plant_dae(robot: Robot, name: str | None = None,
                    contact_link: str | None = None) -> ca.DaeBuilder:
    """The robot plant as a CasADi ``DaeBuilder`` (variables: see the module docstring).

    Parameters
    ----------
    robot : Robot
        The plant (rigid bodies and effects).
    name : str, optional
        Model name (default ``fditk_<robot name>``), made a C identifier.
    contact_link : str, optional
        Link that takes the contact force ``F_x..F_z`` at its centre of mass, with a force
        sensor there (outputs ``F_meas_x..z``).
    """
    nv = robot.nv
    plant = robot_plant(robot, contact_link=contact_link)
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
    dx, tapp = plant(ca.vertcat(*q, *dq), ca.vertcat(*tau), ca.vertcat(*scale),
                     ca.vertcat(*bias), ca.DM.inf(nv), ca.MX.zeros(nv), ca.vertcat(*F))
    tout = [dae.add(f"tau_applied_{j}", "output", {}) for j in J]
    for i in range(nv):
        dae.eq(dae.der(q[i]), dq[i])
        dae.eq(dae.der(dq[i]), dx[nv + i])
        dae.eq(tout[i], tapp[i])
    return dae


def _fmi3_include() -> str:
    import fmpy

    inc = Path(fmpy.__file__).parent / "c-code"
    if not (inc / "fmi3Functions.h").is_file():
        raise FMUError(f"fmpy's FMI 3 headers are missing in {inc}; reinstall fmpy")
    return str(inc)


def export_robot_fmu(robot: Robot, path, *, contact_link: str | None = None,
                     force: bool = False) -> Path:
    """Build an FMI 3.0 model-exchange FMU of the robot plant at ``path``.

    The fditk model (robot source and effects) travels inside the archive as
    ``extra/org.fditk/model.toml``, so :func:`fditk.fmu.cosimulate` can build the
    controller and the residual generator for it.

    Parameters
    ----------
    robot : Robot
    path : path-like
        The ``.fmu`` file; its stem names the model.
    contact_link : str, optional
        See :func:`robot_plant_dae`.
    force : bool
        Replace an existing file (else :class:`fditk.errors.OutputExistsError`).

    Returns
    -------
    Path
        The FMU written.
    """
    from fditk.model.modelfile import model_toml

    path = check_output_path(Path(path).resolve(), force=force)
    text = model_toml(robot, header=f"contact_link = {contact_link or ''}")
    return export_dae_fmu(robot_plant_dae, path, args=(robot, path.stem, contact_link),
                          extra={"model.toml": text}, force=force)


def export_dae_fmu(build: Callable[..., ca.DaeBuilder], path, *, args=(), kwargs=None,
                   extra: dict | None = None, force: bool = False) -> Path:
    """Any CasADi ``DaeBuilder`` as an FMI 3.0 model-exchange FMU at ``path``.

    Parameters
    ----------
    build : callable
        A module-level function (importable by name, e.g. :func:`robot_plant_dae`) that
        returns the ``DaeBuilder``: ``build(*args, **kwargs)``.  It is called in the build
        process, since CasADi's export writes into the working directory and a
        ``DaeBuilder`` cannot be handed over; ``args`` and ``kwargs`` are pickled.
    path : path-like
        The ``.fmu`` file.
    args, kwargs
        Arguments of ``build``.
    extra : dict, optional
        File name -> text, stored under ``extra/org.fditk/`` in the archive.
    force : bool
        Replace an existing file (else :class:`fditk.errors.OutputExistsError`).

    Returns
    -------
    Path
        The FMU written.  Helper variable names are made legal for the structured naming
        convention.
    """
    if isinstance(build, ca.DaeBuilder):
        raise TypeError("export_dae_fmu takes the function that builds the DaeBuilder "
                        "(e.g. robot_plant_dae) and its args, not a DaeBuilder")
    path = check_output_path(Path(path).resolve(), force=force)
    with tempfile.TemporaryDirectory(prefix="fditk-fmu-") as tmp:
        tmp = Path(tmp)
        files = _export_in(tmp, build, tuple(args), dict(kwargs or {}))
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for local, arcname in files.items():
                arcname = arcname[2:] if arcname.startswith("./") else arcname
                if arcname == "modelDescription.xml":
                    z.writestr(arcname, _fix_names((tmp / local).read_text()))
                else:
                    z.write(tmp / local, arcname)
            for name, text in (extra or {}).items():
                z.writestr(f"extra/org.fditk/{name}", text)
    atomic_write(path, buf.getvalue(), force=force)
    log.info("FMU written to %s", path)
    return path


def _export_in(tmp: Path, build, args, kwargs) -> dict:
    """Run CasADi's ``export_fmu`` and ``compile_fmu`` in a child process in ``tmp``.

    Returns the ``{local file: archive path}`` map (local names relative to ``tmp``).
    """
    job = tmp / "fditk_job.pkl"
    try:
        job.write_bytes(pickle.dumps({"build": build, "args": args, "kwargs": kwargs,
                                      "include_dirs": [_fmi3_include()]}))
    except (pickle.PicklingError, AttributeError, TypeError) as exc:
        raise FMUError(f"cannot hand the plant to the FMU build process ({exc}); `build` must "
                       "be a module-level function and its arguments picklable") from None
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    proc = subprocess.run([sys.executable, "-m", "fditk.fmu._build", job.name], cwd=tmp,
                          env=env, capture_output=True, text=True)
    result = tmp / "fditk_result.json"
    raised = tmp / "fditk_exception.pkl"
    if raised.is_file():
        raise pickle.loads(raised.read_bytes())
    if not result.is_file():
        raise FMUError("the FMU build process failed: "
                       + (proc.stderr.strip().splitlines() or ["no output"])[-1])
    out = json.loads(result.read_text())
    if out.get("error"):
        raise FMUError(out["error"])
    return out["files"]


def _fix_names(text: str) -> str:
    """``modelDescription.xml`` with CasADi's helper names made structured-legal."""
    text = re.sub(r'__assign__der\(([A-Za-z0-9_]+)\)__', r"assign_der_\1", text)
    return re.sub(r'__assign__([A-Za-z0-9_]+)__', r"assign_\1", text)
