"""Export a named plant as a validated FMU, and every registered plant at once.

:func:`export_plant` is what ``fditk fmu export`` runs: a registered FMU plant (entry
point group ``fditk.fmu_plants``, e.g. ``soft_trunk``) or a robot (name, URDF or model
file) exported as one of the three kinds (:data:`fditk.fmu.cgen.KINDS`: FMI 3.0 model
exchange, FMI 3.0 co-simulation, FMI 2.0 co-simulation), then checked with
``fmpy.validation.validate_fmu``.  :func:`export_all` exports every plant the installed
plant packages register (``fditk.robots`` and ``fditk.fmu_plants``, see
:mod:`fditk.registry`) in every kind: what ``make fmus`` runs through ``fmu/export_all.py``.
A registered plant's ``export(path)`` is called within :func:`fditk.fmu.export.fmu_kind`,
so any plant built through :func:`fditk.fmu.export.export_dae_fmu` comes in every kind.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

from fditk.errors import FMUError

__all__ = ["FMUExport", "export_plant", "export_all", "run_check", "SUFFIX"]

log = logging.getLogger("fditk")


@dataclass
class FMUExport:
    """One exported FMU and what fmpy's validation said about it.

    Attributes
    ----------
    path : Path
    name : str
        The plant or robot name.
    fmi_version : {"3.0", "2.0"}
    kind : {"model exchange", "co-simulation"}
    validation : list of str
        fmpy's problems (empty: valid).
    joints : list of str, optional
        A robot plant's joints (None for a registered FMU plant).
    contact_link : str, optional
    notes : list of str
        What a master must know (e.g. a dead time the FMU does not hold).
    runs : str, optional
        Result of a short run here (:func:`export_all`): ``"ok"`` or what went wrong;
        None if not tried.
    fmu_kind : {"me3", "cs3", "cs2"}, optional
        The kind's short name (``fditk fmu export --kind``).
    """

    path: Path
    name: str
    fmi_version: str
    kind: str
    validation: list = field(default_factory=list)
    joints: list | None = None
    contact_link: str | None = None
    notes: list = field(default_factory=list)
    runs: str | None = None
    fmu_kind: str | None = None

    @property
    def ok(self) -> bool:
        """True if fmpy found no problem (and the short run, if tried, went through)."""
        return not self.validation and self.runs in (None, "ok")

    def summary(self) -> str:
        """The text ``fditk fmu export`` prints."""
        what = f"{self.name}" if self.joints is not None else f"the {self.name} plant"
        lines = [f"FMU (FMI {self.fmi_version} {self.kind}) of {what} written to {self.path}",
                 "fmpy validation: " + ("no problems" if self.ok
                                        else "; ".join(self.validation))]
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The JSON of ``fditk fmu export``."""
        d = {"fmu": str(self.path)}
        if self.joints is None:
            d["plant"] = self.name
        else:
            d.update(robot=self.name, joints=list(self.joints))
        d.update(fmi_version=self.fmi_version, kind=self.kind)
        if self.fmu_kind is not None:
            d["fmu_kind"] = self.fmu_kind
        if self.joints is not None:
            d["contact_link"] = self.contact_link
        d.update(validation=list(self.validation), notes=list(self.notes))
        if self.runs is not None:
            d["runs"] = self.runs
        return d


def run_check(path, steps: int = 20, h: float = 1e-3) -> str:
    """Instantiate the FMU here and step it ``steps`` times by ``h`` [s] at its start values.

    Returns ``"ok"`` or what went wrong (an FMUError's message, non-finite states).
    """
    import numpy as np

    from fditk.fmu.stepping import FMUPlant, open_plant

    try:
        plant = open_plant(path)
    except FMUError as exc:
        return str(exc)
    try:
        for _ in range(steps):
            plant.step(h)
        if isinstance(plant, FMUPlant) and not np.all(np.isfinite(plant.x)):
            return "non-finite states after a short run"
    except Exception as exc:         # an FMU's own failure, reported in the table
        return f"{type(exc).__name__}: {exc}"
    finally:
        plant.close()
    return "ok"


def _validate(path: Path) -> list:
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(path)))


#: file name suffix of each kind in :func:`export_all`
SUFFIX = {"me3": "", "cs3": "_cs3", "cs2": "_cs2"}


def export_plant(spec, out, *, kind: str = "me3", fmi: int | None = None,
                 contact_link: str | None = None, force: bool = False) -> FMUExport:
    """Export a plant as an FMU at ``out`` and validate it with fmpy.

    Parameters
    ----------
    spec : str or Robot
        A registered FMU plant (``fditk.fmu_plants``, e.g. ``"soft_trunk"``), a robot
        name or URDF path, a model file (``.toml``), or a :class:`fditk.model.robots.Robot`.
    out : path-like
        The ``.fmu`` file.
    kind : {"me3", "cs3", "cs2"}
        FMI 3.0 model exchange (default), FMI 3.0 co-simulation, FMI 2.0 co-simulation;
        all self-contained C.
    fmi : {3, 2}, optional
        Older spelling: ``fmi=2`` is ``kind="cs2"``.
    contact_link : str, optional
        Robots: the link that takes a contact force (at its centre of mass).
    force : bool
        Replace an existing file.

    Returns
    -------
    FMUExport
    """
    from fditk.fmu.cgen import KINDS
    from fditk.fmu.export import fmu_kind
    from fditk.model.robots import Robot
    from fditk.registry import fmu_plant

    if fmi is not None:
        if fmi not in (2, 3):
            raise ValueError(f"fmi must be 2 or 3, got {fmi!r}")
        if fmi == 2:
            kind = "cs2"
    if kind not in KINDS:
        raise ValueError(f"kind={kind!r}; choose one of {sorted(KINDS)}")
    version, interface = KINDS[kind]
    plant = None if isinstance(spec, Robot) else fmu_plant(str(spec))
    if plant is not None:
        if contact_link is not None:
            raise FMUError(f"the {spec} plant takes no contact link")
        with fmu_kind(kind):
            path = plant.export(out, force=force)
        return FMUExport(Path(path), str(spec), version, interface, _validate(path),
                         notes=list(plant.notes), fmu_kind=kind)
    if isinstance(spec, Robot):
        robot = spec
    elif str(spec).endswith(".toml"):
        from fditk.model.modelfile import load_model
        robot = load_model(spec)
    else:
        from fditk.model.robots import load_robot
        robot = load_robot(spec)
    from fditk.fmu.export import export_robot_fmu
    path = export_robot_fmu(robot, out, contact_link=contact_link, kind=kind, force=force)
    return FMUExport(Path(path), robot.name, version, interface, _validate(path),
                     joints=list(robot.joint_names), contact_link=contact_link,
                     fmu_kind=kind)


def export_all(out_dir, *, force: bool = False, kinds=("me3", "cs3", "cs2"),
               run: bool = True) -> list:
    """Export every registered plant into ``out_dir`` in every kind, validate each and run
    it briefly.

    For each robot of ``fditk.robots``: ``<name><suffix>.fmu`` and
    ``<name>_contact<suffix>.fmu`` (the same with a contact force and force sensor on the
    link the last joint moves); for each plant of ``fditk.fmu_plants``:
    ``<name><suffix>.fmu``; the suffix is :data:`SUFFIX` of the kind (``""`` for FMI 3.0
    model exchange, ``_cs3``, ``_cs2``).

    Parameters
    ----------
    out_dir : path-like
    force : bool
        Replace existing files.
    kinds : sequence of {"me3", "cs3", "cs2"}
    run : bool
        Also instantiate and step each FMU here (:func:`run_check`).

    Returns
    -------
    list of FMUExport
        In export order; check ``.ok`` (or ``.validation``) of each.
    """
    from fditk.model.contact import body_frame_of_joint
    from fditk.model.robots import load_robot
    from fditk.registry import registered_fmu_plants, registered_robots

    out_dir = Path(out_dir)
    done = []
    for name in sorted(registered_robots()):
        robot = load_robot(name)
        link = body_frame_of_joint(robot, robot.joint_names[-1])
        for kind in kinds:
            for stem, cl in ((name, None), (f"{name}_contact", link)):
                done.append(export_plant(robot, out_dir / f"{stem}{SUFFIX[kind]}.fmu",
                                         kind=kind, contact_link=cl, force=force))
    for name in sorted(registered_fmu_plants()):
        for kind in kinds:
            done.append(export_plant(name, out_dir / f"{name}{SUFFIX[kind]}.fmu", kind=kind,
                                     force=force))
    for res in done:
        if run:
            res.runs = run_check(res.path)
        log.info("exported %s (%s)", res.path, "valid" if res.ok else "PROBLEMS")
    return done
