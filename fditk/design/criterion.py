"""The information a trajectory gives about effects: their momentum-residual regressors
sampled along it, and the criteria of an excitation design.

An effect linear in its coordinates ``theta`` adds ``Pi theta`` to the generalized
momentum and ``Phi theta`` to the generalized force
(:func:`fditk.diagnosis.regressors.regressor_function`); the residual of the model
without it estimates the torque it lacks,

    r  ~  K / (s + K) [ (Phi(q, dq, tau) - d/dt Pi(q, dq)) theta ]  =  Y(q, dq, ddq) theta,

with ``tau`` the model's inverse dynamics of the motion (what the controller commands)
and ``d/dt Pi = (dPi/dq) dq + (dPi/d dq) ddq``.  For a motion far below the residual's
bandwidth ``K`` the filter is the identity, so the information matrix of the effects'
coordinates is ``F = sum_k Y_k^T Y_k`` over the samples; the diagnosis tells two effects
of a joint apart when the cosine between their responses on that joint (their largest
canonical correlation) stays below its collinearity limit (0.98).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from fditk.diagnosis.regressors import build_candidates, regressor_function
from fditk.errors import EffectError
from fditk.model.dynamics import SymbolicDynamics
from fditk.model.effects import EFFECTS

__all__ = ["EffectSpec", "parse_effects", "InformationModel", "logdet_spd"]


@dataclass(frozen=True)
class EffectSpec:
    """One effect to make identifiable: ``name`` on ``joint`` (None: whole robot)."""

    name: str
    joint: str | None = None

    @property
    def label(self) -> str:
        return f"{self.name}@{self.joint}" if self.joint else self.name

    @classmethod
    def parse(cls, text: str, robot) -> EffectSpec:
        """``"coulomb_friction@panda_joint4"`` or ``"payload"`` (the diagnosis's labels)."""
        text = text.strip()
        name, at, joint = text.partition("@")
        name, joint = name.strip(), joint.strip().split("(")[0] or None
        if name not in EFFECTS:
            raise EffectError(f"unknown effect {name!r} in {text!r}; known effects are "
                              f"{sorted(EFFECTS)}")
        eff = EFFECTS[name]
        if eff.refines is not None:
            raise EffectError(f"{name} refines {eff.refines}: design for {eff.refines}@JOINT "
                              f"(a motion that identifies it identifies {name} too)")
        if eff.per_joint and joint is None:
            raise EffectError(f"{name} acts on a joint: give it as {name}@JOINT, one of "
                              f"{robot.joint_names}")
        if not eff.per_joint and joint is not None:
            raise EffectError(f"{name} acts on the whole robot: give it as {name}, without "
                              f"@{joint}")
        if joint is not None:
            robot.joint_index(joint)         # RobotModelError naming the robot's joints
        return cls(name, joint)


def parse_effects(text, robot) -> list:
    """Parse a comma-separated list of effect labels (duplicates dropped, order kept)."""
    items = text.split(",") if isinstance(text, str) else list(text)
    out = []
    for item in items:
        spec = item if isinstance(item, EffectSpec) else (
            EffectSpec.parse(item, robot) if str(item).strip() else None)
        if spec is not None and spec not in out:
            out.append(spec)
    if not out:
        raise EffectError(f"effects={text!r} names no effect: give a comma-separated list such "
                          "as coulomb_friction@JOINT,actuator_gain@JOINT,payload",
                          parameter="effects")
    return out


def logdet_spd(F):
    """``log det F`` of a small symmetric positive definite SX/MX matrix by Cholesky."""
    n = F.shape[0]
    L = [[None] * n for _ in range(n)]
    out = 0
    for j in range(n):
        s = F[j, j]
        for k in range(j):
            s = s - L[j][k] ** 2
        L[j][j] = ca.sqrt(s)
        out = out + ca.log(s)
        for i in range(j + 1, n):
            s = F[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s / L[j][j]
    return out


class InformationModel:
    """The regressors of some effects along a motion, and their information matrix.

    Parameters
    ----------
    robot : Robot
        The model (its own effects included in the inverse dynamics).
    effects : str or sequence of str/EffectSpec
        Effect labels (see :func:`parse_effects`).

    Attributes
    ----------
    candidates : list of Candidate
        One per effect, in the order of ``effects``.
    columns : list of list of int
        The regressor columns of each effect.
    labels : list of str
    """

    def __init__(self, robot, effects):
        self.robot = robot
        self.effects = parse_effects(effects, robot)
        dyn = SymbolicDynamics(robot)
        names = list(dict.fromkeys(e.name for e in self.effects))
        cands = [c for c in build_candidates(robot, names) if c.replaces is None]
        by_label = {(c.name, c.joint): c for c in cands}
        self.candidates = [by_label[(e.name, e.joint)] for e in self.effects]
        k = 0
        self.columns = []
        for c in self.candidates:
            self.columns.append(list(range(k, k + c.ncols)))
            k += c.ncols
        self.ncols = k
        self.labels = [e.label for e in self.effects]
        nv = robot.nv
        q, dq, tau = dyn.q, dyn.dq, dyn.tau
        ddq = ca.SX.sym("ddq", nv)
        Pi, Phi, _ = regressor_function(dyn, self.candidates)(q, dq, tau)
        # d/dt Pi along the motion: one forward sweep (no full Jacobian of Pi)
        dPi = ca.reshape(ca.jtimes(ca.vec(Pi), ca.vertcat(q, dq), ca.vertcat(dq, ddq)), nv, k)
        tau_id = dyn.inverse_dynamics()(q, dq, ddq)
        Y = ca.substitute(Phi, tau, tau_id) - dPi
        #: (q, dq, ddq) -> (Y, tau): effect torques per unit of theta [N m] and the torque
        self.torques = ca.Function("effect_torques", [q, dq, ddq], [Y, tau_id],
                                   ["q", "dq", "ddq"], ["Y", "tau"])
        grams = ca.vertcat(*[Y[i, :].T @ Y[i, :] for i in range(nv)])
        #: (q, dq, ddq) -> (G, tau): per-joint Gram blocks (nv k x k) and the torque
        self.sample = ca.Function("information_sample", [q, dq, ddq], [grams, tau_id],
                                  ["q", "dq", "ddq"], ["G", "tau"])
        #: (q, dq, ddq) -> G alone, and the inverse dynamics alone (the optimiser
        #: differentiates each apart: the torque's Jacobian is then a small graph's)
        self.information = ca.Function("information", [q, dq, ddq], [grams],
                                       ["q", "dq", "ddq"], ["G"])
        self.inverse_dynamics = ca.Function("inverse_dynamics", [q, dq, ddq], [tau_id],
                                            ["q", "dq", "ddq"], ["tau"])

    # ------------------------------------------------------------------ numeric
    def grams(self, q, dq, ddq) -> np.ndarray:
        """Per-joint information matrices ``(nv, k, k)`` summed over the samples (each
        ``(n, nv)``)."""
        n = len(q)
        f = self.sample.map(n)
        G, _ = f(np.asarray(q).T, np.asarray(dq).T, np.asarray(ddq).T)
        k = self.ncols
        G = np.array(G).reshape(self.robot.nv * k, k, n, order="F").sum(axis=2)
        return G.reshape(self.robot.nv, k, k)

    def regressors(self, q, dq, ddq):
        """Effect torques ``Y (n, nv, k)`` [N m per unit of theta] and the commanded torque
        ``tau (n, nv)`` [N m] along a motion (each ``(n, nv)``)."""
        n = len(q)
        Y, tau = self.torques.map(n)(np.asarray(q).T, np.asarray(dq).T, np.asarray(ddq).T)
        Y = np.array(Y).reshape(self.robot.nv, self.ncols, n, order="F").transpose(2, 0, 1)
        return Y, np.array(tau).T

    def pair_scope(self, e1: int, e2: int):
        """The joints on which effects ``e1`` and ``e2`` are compared: the joint of two
        effects of one joint (as the diagnosis compares them), else all joints."""
        c1, c2 = self.candidates[e1], self.candidates[e2]
        if c1.single and c2.single and c1.joint == c2.joint:
            return [c1.joints_idx[0]]
        return list(range(self.robot.nv))

    def metrics(self, G_joint, pairs=()) -> dict:
        """Criteria of per-joint Gram blocks ``(nv, k, k)`` (numbers, for reports).

        Returns
        -------
        dict
            ``log_det`` of the correlation matrix of all columns (0 at best, orthogonal
            regressors), ``condition_number`` of it, and per pair of effects ``cosine``
            (their largest canonical correlation on the joints they are compared on).
        """
        F = G_joint.sum(axis=0)
        d = np.sqrt(np.maximum(np.diag(F), 1e-300))
        R = F / np.outer(d, d)
        ev = np.linalg.eigvalsh(R + 1e-9 * np.eye(len(R)))
        out = {"log_det_correlation": float(np.sum(np.log(np.maximum(ev, 1e-300)))),
               "condition_number": float(ev[-1] / max(ev[0], 1e-16 * ev[-1])),
               "log_det_information": float(np.sum(np.log(np.maximum(np.linalg.eigvalsh(F),
                                                                     1e-300)))),
               "pairs": []}
        for e1, e2 in pairs:
            out["pairs"].append({"effects": [self.labels[e1], self.labels[e2]],
                                 "cosine": self.cosine(G_joint, e1, e2)})
        return out

    def cosine(self, G_joint, e1, e2) -> float:
        """Largest canonical correlation of effects ``e1``, ``e2`` (what the diagnosis
        compares with its collinearity limit)."""
        G = G_joint[self.pair_scope(e1, e2)].sum(axis=0)
        a, b = self.columns[e1], self.columns[e2]
        Gaa, Gbb, Gab = G[np.ix_(a, a)], G[np.ix_(b, b)], G[np.ix_(a, b)]
        try:
            La = np.linalg.cholesky(Gaa + 1e-12 * np.trace(Gaa) * np.eye(len(a)))
            Lb = np.linalg.cholesky(Gbb + 1e-12 * np.trace(Gbb) * np.eye(len(b)))
        except np.linalg.LinAlgError:
            return 1.0
        M = np.linalg.solve(La, Gab) @ np.linalg.inv(Lb).T
        return float(min(np.linalg.svd(M, compute_uv=False).max(), 1.0))
