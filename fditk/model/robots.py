"""Robot models: loading URDFs (example-robot-data or any file), locking joints, editing.

A :class:`Robot` wraps a Pinocchio ``pin.Model`` restricted to the joints that
the residual generators use (the *active* joints), plus the list of physical
effects (:mod:`fditk.effects`) that the symbolic layer adds to the rigid-body
dynamics.  The model and its working data are kept apart: residual generators
are built once from a robot, then run on many logs.
"""
from __future__ import annotations

import copy
import hashlib
import logging
import os
import warnings
from pathlib import Path

import numpy as np

from fditk.errors import RobotModelError
from fditk.model.known_robots import ROBOTS, robots_dir
from fditk.model.urdf import _JOINT_KINDS, _build_pin_model, _urdf_link_inertias
from fditk.registry import registered_robots, robot_plugin

__all__ = ["ROBOTS", "Robot", "RobotModelError", "load_robot", "robots_dir"]

_log = logging.getLogger("fditk")



class Robot:
    """A fixed-base robot model for fault diagnosis.

    Parameters
    ----------
    model : pinocchio.Model
        The model of the *active* joints (locked joints already removed).
    name : str
        Short name or URDF stem.
    source : str
        The example-robot-data name or the URDF path it was loaded from.
    locked : dict
        Locked joint name -> value it is locked at [rad or m].
    effects : sequence of fditk.effects.Effect, optional
        Physical effects added to the rigid-body dynamics.

    Use :func:`load_robot` rather than this constructor.
    """

    def __init__(self, model, name, source, locked=None, effects=(), link_inertias=None):
        self.model = model
        self.link_inertias = dict(link_inertias or {})
        self.name = name
        self.source = source
        self.locked = dict(locked or {})
        self.effects = tuple(effects)
        self.joint_kinds = []
        for j in range(1, model.njoints):
            short = model.joints[j].shortname()
            kind = _JOINT_KINDS.get(short)
            if kind is None:
                raise RobotModelError(
                    f"robot {name!r}: joint {model.names[j]!r} is of type {short}, which fditk "
                    "does not support (revolute, continuous and prismatic only); lock it with "
                    f"load_robot(..., lock=[{model.names[j]!r}])")
            self.joint_kinds.append(kind)

    # ----------------------------------------------------------------- info
    @property
    def joint_names(self) -> list[str]:
        """Names of the active joints, in model order (as in the URDF)."""
        return list(self.model.names[1:])

    @property
    def nv(self) -> int:
        """Number of active joints (velocity dimension)."""
        return self.model.nv

    @property
    def nq(self) -> int:
        """Pinocchio configuration size (> nv with continuous joints)."""
        return self.model.nq

    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector in the base frame, m/s²."""
        return np.array(self.model.gravity.linear)

    @gravity.setter
    def gravity(self, value):
        import pinocchio as pin
        value = np.asarray(value, dtype=float).reshape(3)
        self.model.gravity = pin.Motion(value, np.zeros(3))

    @property
    def limits(self) -> dict:
        """Per-joint limits: ``{joint: {"lower", "upper", "velocity", "effort"}}``.

        Continuous joints have ``lower = -inf`` and ``upper = inf``.
        """
        out = {}
        m = self.model
        for j, name in enumerate(self.joint_names, start=1):
            iq, iv = m.joints[j].idx_q, m.joints[j].idx_v
            cont = self.joint_kinds[j - 1] == "continuous"
            out[name] = {
                "lower": -np.inf if cont else float(m.lowerPositionLimit[iq]),
                "upper": np.inf if cont else float(m.upperPositionLimit[iq]),
                "velocity": float(m.velocityLimit[iv]),
                "effort": float(m.effortLimit[iv]),
            }
        return out

    def joint_index(self, joint) -> int:
        """Index (0-based, velocity order) of a joint given by name or index."""
        names = self.joint_names
        if isinstance(joint, (int, np.integer)):
            if not 0 <= joint < len(names):
                raise RobotModelError(f"joint index {joint} out of range 0..{len(names) - 1}")
            return int(joint)
        if joint not in names:
            raise RobotModelError(f"robot {self.name!r} has no joint {joint!r}; "
                                  f"its joints are {names}")
        return names.index(joint)

    def __repr__(self):
        eff = f", effects={[e.label for e in self.effects]}" if self.effects else ""
        lk = f", locked={sorted(self.locked)}" if self.locked else ""
        return f"Robot({self.name!r}, joints={self.joint_names}{lk}{eff})"

    # --------------------------------------------------------- configuration
    def configuration(self, q) -> np.ndarray:
        """Pinocchio configuration(s) from joint angles/positions.

        Parameters
        ----------
        q : (nv,) or (n, nv) array, rad or m
            One coordinate per joint; continuous joints as an angle.

        Returns
        -------
        (nq,) or (n, nq) array
            Continuous joints become ``(cos q, sin q)``.

        Raises
        ------
        RobotModelError
            ``q`` has not one column per joint (a ValueError too).
        """
        q = np.asarray(q, dtype=float)
        if q.ndim == 0 or q.shape[-1] != self.nv:
            raise RobotModelError(f"q has {q.shape[-1] if q.ndim else 0} columns, robot "
                                  f"{self.name!r} has {self.nv} joints "
                                  f"({', '.join(self.joint_names)})")
        if self.nq == self.nv:
            return q.copy()
        cols = []
        for j, kind in enumerate(self.joint_kinds):
            if kind == "continuous":
                cols += [np.cos(q[..., j]), np.sin(q[..., j])]
            else:
                cols.append(q[..., j])
        return np.stack(cols, axis=-1)

    def random_state(self, rng=None, n=None):
        """Random joint positions and velocities within the limits (clipped to ±π rad, ±2 rad/s)."""
        rng = np.random.default_rng(rng)
        shape = (self.nv,) if n is None else (n, self.nv)
        lo, hi = [], []
        for lim in self.limits.values():
            lo.append(max(lim["lower"], -np.pi))
            hi.append(min(lim["upper"], np.pi))
        q = rng.uniform(lo, hi, size=shape)
        dq = rng.uniform(-2.0, 2.0, size=shape)
        return q, dq

    # --------------------------------------------------------------- editing
    def copy(self) -> "Robot":
        """A deep copy (model and effects) that can be edited independently."""
        new = copy.copy(self)
        new.model = self.model.copy()
        new.locked = dict(self.locked)
        new.effects = tuple(self.effects)
        new.joint_kinds = list(self.joint_kinds)
        new.link_inertias = dict(self.link_inertias)
        return new

    def with_effects(self, *effects) -> "Robot":
        """A copy of this robot with physical effects added to its dynamics.

        Parameters
        ----------
        *effects : fditk.effects.Effect
            E.g. ``ViscousFriction("panda_joint1", fv=0.3)``.
        """
        from fditk.model.effects import Effect

        new = self.copy()
        for e in effects:
            if not isinstance(e, Effect):
                raise TypeError(f"with_effects takes fditk.effects.Effect objects, got {e!r}")
            e.check(new)
        new.effects = self.effects + tuple(effects)
        return new

    def without_effects(self) -> "Robot":
        """The same rigid-body model (locked joints, link inertias) with no effects."""
        new = self.copy()
        new.effects = ()
        return new

    def set_armature(self, joint, inertia: float) -> None:
        """Set the reflected rotor inertia of a joint [kg m²] (enters M(q) on the diagonal)."""
        iv = self.model.joints[self.joint_index(joint) + 1].idx_v
        if not np.isfinite(inertia) or inertia < 0:
            raise RobotModelError(f"armature of {joint!r} must be a finite value >= 0 kg m², "
                                  f"got {inertia}")
        arm = np.array(self.model.armature)
        arm[iv] = inertia
        self.model.armature = arm

    def link_names(self) -> list[str]:
        """Names of the links (Pinocchio BODY frames) of the model."""
        import pinocchio as pin
        return [f.name for f in self.model.frames if f.type == pin.FrameType.BODY]

    def set_link_inertia(self, link: str, mass=None, com=None, inertia=None) -> None:
        """Replace the inertial parameters of one link.

        Parameters
        ----------
        link : str
            URDF link name (see :meth:`link_names`).
        mass : float, kg, optional
        com : (3,) array, m, optional
            Centre of mass in the link frame.
        inertia : (3, 3) array, kg m², optional
            Rotational inertia about the centre of mass, in the link frame.

        Unset arguments keep the link's current values.  The change enters
        every generator built afterwards.
        """
        import pinocchio as pin

        fid = self.model.getFrameId(link, pin.FrameType.BODY)
        if fid >= len(self.model.frames):
            raise RobotModelError(f"robot {self.name!r} has no link {link!r}; "
                                  f"its links are {self.link_names()}")
        frame = self.model.frames[fid]
        old = self.link_inertias.get(link, pin.Inertia.Zero())
        mass = old.mass if mass is None else float(mass)
        com = np.array(old.lever) if com is None else np.asarray(com, float).reshape(3)
        inertia = np.array(old.inertia) if inertia is None else np.asarray(inertia, float)
        if inertia.shape != (3, 3) or not np.allclose(inertia, inertia.T):
            raise RobotModelError(f"inertia of link {link!r} must be a symmetric 3x3 matrix")
        if mass < 0 or np.any(np.linalg.eigvalsh(inertia) < -1e-12):
            raise RobotModelError(f"link {link!r}: mass must be >= 0 and inertia positive "
                                  "semi-definite")
        new = pin.Inertia(mass, com, inertia)
        place = frame.placement
        j = frame.parentJoint
        dyn = (self.model.inertias[j].toDynamicParameters()
               - place.act(old).toDynamicParameters() + place.act(new).toDynamicParameters())
        self.model.inertias[j] = pin.Inertia.FromDynamicParameters(dyn)
        self.link_inertias[link] = new

    def motion_subspaces(self) -> list:
        """Per joint of the model (``1 .. njoints - 1``), its motion subspace ``S`` in its
        own frame: a ``(6, nv_j)`` array, linear part first (a revolute joint's axis is
        ``S[3:, 0]``, a prismatic joint's ``S[:3, 0]``)."""
        import pinocchio as pin

        m = self.model
        d = m.createData()
        pin.forwardKinematics(m, d, pin.neutral(m))
        return [np.asarray(d.joints[j].S, dtype=float).reshape(6, -1)
                for j in range(1, m.njoints)]

    def fingerprint(self) -> str:
        """A hash of everything that enters the dynamics (for code-generation caches)."""
        h = hashlib.sha256()
        m = self.model
        for j, S in enumerate(self.motion_subspaces(), start=1):
            h.update(m.names[j].encode())
            h.update(m.joints[j].shortname().encode())
            h.update(S.tobytes())                           # the joint's axis
            h.update(np.asarray(m.jointPlacements[j].homogeneous).tobytes())
            h.update(np.asarray(m.inertias[j].toDynamicParameters()).tobytes())
        h.update(np.asarray(m.armature).tobytes())
        h.update(np.asarray(m.gravity.linear).tobytes())
        for e in self.effects:
            h.update(repr(e).encode())
        return h.hexdigest()[:16]


def load_robot(name_or_urdf, *, lock=None, keep=None, verbose=False) -> Robot:
    """Load a fixed-base robot by example-robot-data short name or URDF path.

    Parameters
    ----------
    name_or_urdf : str or path
        A short name from :data:`ROBOTS` (``"panda"``, ``"ur5"``, ...) or a URDF file.
    lock : sequence of str, optional
        Joints to lock at their neutral value, in addition to the robot's default
        locked joints (the Panda's fingers, grippers).
    keep : sequence of str, optional
        Default-locked joints to keep active (e.g. ``keep=["panda_finger_joint1"]``).
    verbose : bool
        Log which joints were locked on the ``"fditk"`` logger at INFO level (at DEBUG
        level otherwise).

    Returns
    -------
    Robot

    Examples
    --------
    >>> robot = load_robot("panda")
    >>> robot.joint_names[:2]
    ['panda_joint1', 'panda_joint2']
    """

    key = str(name_or_urdf)
    if key in ROBOTS:
        entry = ROBOTS[key]
        urdf = robots_dir() / entry.path
        default_lock, name = entry.lock, key
    elif (plugin := robot_plugin(key)) is not None:
        urdf = Path(plugin.urdf)
        default_lock, name = tuple(plugin.lock), key
    else:
        urdf = Path(os.path.expanduser(key))
        if not urdf.is_file():
            known = ", ".join(sorted([*ROBOTS, *registered_robots()]))
            raise RobotModelError(
                f"{key!r} is neither a known robot name ({known}) nor an existing URDF file")
        default_lock, name = (), urdf.stem
    full, text = _build_pin_model(urdf)
    all_joints = list(full.names[1:])
    keep = set(keep or ())
    lock = list(lock or ())
    for j in list(keep) + lock:
        if j not in all_joints:
            raise RobotModelError(f"robot {name!r} has no joint {j!r} (in lock/keep); "
                                  f"its joints are {all_joints}")
    to_lock = [j for j in default_lock if j in all_joints and j not in keep]
    to_lock += [j for j in lock if j not in to_lock]
    robot = _reduce(full, name, key if name == key else str(urdf), to_lock, verbose)
    robot.link_inertias = _urdf_link_inertias(text)
    return robot


def _reduce(full, name, source, to_lock, verbose=False, locked_values=None) -> Robot:
    import pinocchio as pin

    locked_values = dict(locked_values or {})
    q_ref = pin.neutral(full)
    locked = {}
    for jn in to_lock:
        jid = full.getJointId(jn)
        jm = full.joints[jid]
        val = float(locked_values.get(jn, 0.0))
        if jm.nq == 1:
            q_ref[jm.idx_q] = val
        elif jm.nq == 2:
            q_ref[jm.idx_q:jm.idx_q + 2] = [np.cos(val), np.sin(val)]
        locked[jn] = val
    if to_lock:
        ids = [full.getJointId(j) for j in to_lock]
        model = _reduced_model(full, ids, q_ref)
        _log.log(logging.INFO if verbose else logging.DEBUG,
                 "%s: locked %s at their neutral values", name, ", ".join(to_lock))
    else:
        model = full
    return Robot(model, name, source, locked)


def _reduced_model(full, joint_ids, q_ref):
    """``pin.buildReducedModel`` that tolerates a link named like a locked joint.

    Pinocchio's reduction looks frames up by the joint's name and fails when a
    BODY frame has the same name (the SO-100's ``gripper``); such frames are
    renamed for the reduction and given their names back afterwards.
    """
    import pinocchio as pin

    full = full.copy()
    joint_names = {full.names[j] for j in joint_ids}
    renamed = {}
    for i, f in enumerate(full.frames):
        if f.name in joint_names and f.type != pin.FrameType.JOINT:
            renamed[f.name + "__fditk_link"] = f.name
            f.name = f.name + "__fditk_link"
            full.frames[i] = f
    model = pin.buildReducedModel(full, list(joint_ids), q_ref)
    for i, f in enumerate(model.frames):
        if f.name in renamed:
            f.name = renamed[f.name]
            model.frames[i] = f
    return model


def lock_missing(robot: Robot, present, *, where="log") -> Robot:
    """Lock the joints of ``robot`` that ``present`` (joint names) lacks, telling the user.

    Returns ``robot`` itself when every joint is present.
    """
    import pinocchio as pin

    missing = [j for j in robot.joint_names if j not in set(present)]
    if not missing:
        return robot
    if len(missing) == robot.nv:
        raise RobotModelError(
            f"the {where} has no column for any joint of robot {robot.name!r} "
            f"(expected q_<joint> for joints {robot.joint_names}); if the log names its "
            "columns otherwise (position_*, q1..q6, time), rename them with "
            "columns='time=t,position_*=q_*,velocity_*=dq_*,effort_*=tau_*' (matching "
            "the log's names to the robot's joints)", parameter="columns")
    warnings.warn(f"the {where} has no columns for joints {missing} of robot {robot.name!r}; "
                  "they are locked at their neutral value", stacklevel=2)
    ids = [robot.model.getJointId(j) for j in missing]
    model = _reduced_model(robot.model, ids, pin.neutral(robot.model))
    locked = dict(robot.locked, **{j: 0.0 for j in missing})
    return Robot(model, robot.name, robot.source, locked, robot.effects, robot.link_inertias)
