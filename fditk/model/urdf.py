"""URDF files: parsing into Pinocchio, repairing an undeclared world link, and checking
that every body is physically possible."""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from fditk.errors import RobotModelError

__all__ = ["check_link_inertias", "check_body"]


_JOINT_KINDS = {
    "JointModelRX": "revolute", "JointModelRY": "revolute", "JointModelRZ": "revolute",
    "JointModelRevoluteUnaligned": "revolute",
    "JointModelRUBX": "continuous", "JointModelRUBY": "continuous", "JointModelRUBZ": "continuous",
    "JointModelRevoluteUnboundedUnaligned": "continuous",
    "JointModelPX": "prismatic", "JointModelPY": "prismatic", "JointModelPZ": "prismatic",
    "JointModelPrismaticUnaligned": "prismatic",
}


def _repair_world_link(text: str) -> tuple[str, bool]:
    """Declare a ``<link name="world"/>`` that joints name as parent but the file never declares."""
    if re.search(r'<parent\s+link\s*=\s*"world"', text) and not re.search(
            r'<link\s+name\s*=\s*"world"', text):
        text = re.sub(r"(<robot[^>]*>)", r'\1\n  <link name="world"/>', text, count=1)
        return text, True
    return text, False


def check_link_inertias(inertias: dict, source="") -> None:
    """Refuse bodies no robot has: ``{link: pinocchio.Inertia}`` as read from a URDF.

    Every body needs a finite mass ``m >= 0`` (0 only for a massless frame with zero
    inertia), a finite centre of mass, and a rotational inertia about its centre of mass
    that is symmetric positive semi-definite and satisfies the triangle inequality of its
    principal moments (``I1 + I2 >= I3``, within a relative tolerance of 1e-6 of the trace):
    the conditions for a physically realisable rigid body.

    Raises
    ------
    RobotModelError
        Naming the file, the link, the value and what a valid one is.
    """
    for link, I in inertias.items():
        check_body(link, I.mass, I.lever, I.inertia, source)


def check_body(link, mass, com, inertia, source="") -> None:
    """:func:`check_link_inertias` for one body: ``mass`` [kg], ``com`` (3,) [m], rotational
    ``inertia`` (3, 3) about the centre of mass [kg m^2]."""
    where = f"{source}: " if source else ""
    m = float(mass)
    c = np.asarray(com, float)
    Ic = np.asarray(inertia, float)
    if not np.isfinite(m) or m < 0:
        raise RobotModelError(f"{where}link {link!r} has mass {m!r}; a body's mass must be a "
                              "finite number >= 0 kg (fix <mass value=...> in the URDF)")
    if not np.all(np.isfinite(c)) or not np.all(np.isfinite(Ic)):
        raise RobotModelError(f"{where}link {link!r} has a non-finite centre of mass or "
                              f"inertia (com {c.tolist()}, inertia {Ic.tolist()}); fix its "
                              "<inertial> element in the URDF")
    tr = float(np.trace(Ic))
    tol = 1e-6 * max(abs(tr), 1e-12)
    if m == 0:
        if abs(tr) > tol:
            raise RobotModelError(f"{where}link {link!r} has zero mass but a rotational "
                                  f"inertia of trace {tr:g} kg m^2; give it a mass or zero "
                                  "inertia")
        return
    ev = np.linalg.eigvalsh(0.5 * (Ic + Ic.T))
    if ev[0] < -tol:
        raise RobotModelError(f"{where}link {link!r}: its inertia matrix has a negative "
                              f"principal moment ({ev[0]:g} kg m^2); a body's inertia is "
                              "positive semi-definite (fix ixx..izz in the URDF)")
    if ev[0] + ev[1] < ev[2] - tol:
        raise RobotModelError(f"{where}link {link!r}: principal moments "
                              f"{np.round(ev, 12).tolist()} kg m^2 break the triangle "
                              "inequality (I1 + I2 >= I3) that every rigid body satisfies; "
                              "fix ixx..izz in the URDF")


def _urdf_link_inertias(text: str) -> dict:
    """``{link: pinocchio.Inertia in the link frame}`` parsed from URDF text."""
    import xml.etree.ElementTree as ET

    import pinocchio as pin

    out = {}
    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return out
    for link in root.iter("link"):
        iner = link.find("inertial")
        if iner is None:
            continue
        org = iner.find("origin")
        m_el, i_el = iner.find("mass"), iner.find("inertia")
        try:
            xyz = [float(v) for v in (org.get("xyz", "0 0 0") if org is not None
                                      else "0 0 0").split()]
            rpy = [float(v) for v in (org.get("rpy", "0 0 0") if org is not None
                                      else "0 0 0").split()]
            mass = float(m_el.get("value", 0.0)) if m_el is not None else 0.0
            g = (lambda k: float(i_el.get(k, 0.0))) if i_el is not None else (lambda k: 0.0)
            I = np.array([[g("ixx"), g("ixy"), g("ixz")], [g("ixy"), g("iyy"), g("iyz")],
                          [g("ixz"), g("iyz"), g("izz")]])
        except ValueError as exc:
            raise RobotModelError(f"link {link.get('name')!r}: a number in its <inertial> "
                                  f"element cannot be read ({exc})") from None
        if len(xyz) != 3 or len(rpy) != 3:
            raise RobotModelError(f"link {link.get('name')!r}: <origin xyz/rpy> of its "
                                  "<inertial> element needs three numbers each")
        R = pin.rpy.rpyToMatrix(*rpy)
        check_body(link.get("name"), mass, xyz, R @ I @ R.T)
        out[link.get("name")] = pin.Inertia(mass, np.array(xyz), R @ I @ R.T)
    return out


def _build_pin_model(urdf: Path):
    import pinocchio as pin

    text = urdf.read_text()
    text, repaired = _repair_world_link(text)
    if repaired:
        warnings.warn(f"{urdf}: a joint names parent link 'world' that is never declared; "
                      "fditk declared it (the base is fixed to the world)", stacklevel=3)
    try:
        inertias = _urdf_link_inertias(text)
    except RobotModelError as exc:
        raise RobotModelError(f"{urdf}: {exc}") from None
    check_link_inertias(inertias, urdf)
    try:
        if repaired:
            return pin.buildModelFromXML(text), text
        return pin.buildModelFromUrdf(str(urdf)), text
    except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError
        raise RobotModelError(f"{urdf}: Pinocchio could not parse this URDF ({exc}); "
                              "check that it is valid URDF") from exc
