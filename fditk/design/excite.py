"""Excitation design: the Fourier-series motion that makes given effects identifiable.

The trajectory of every joint is a Fourier series (:mod:`fditk.design.fourier`); its
coefficients ``x`` are optimised with CasADi ``nlpsol`` (Ipopt) to maximise

    J(x) = log det Fn(x) + sum_pairs w_p log det(I - rho_p(x)²)

where ``Fn`` is the information matrix of the effects' momentum-residual regressors
(:mod:`fditk.design.criterion`) sampled along the motion, normalised by its diagonal at
the starting motion, and ``rho_p`` the canonical correlations of each confounded pair of
effects (``log(1 - cos²)`` for two single-column effects: the pair the diagnosis could not
tell apart gets the weight ``w_p``).  Subject to, on every collocation sample, the joint
position, velocity and (through the model's inverse dynamics) effort limits of the URDF
shrunk by ``margin``, and rest at both ends (``dq = ddq = 0`` at ``t = 0`` and
``t = T``).  The starting motion is a plain multi-sine of the same limits (equal
harmonic amplitudes, Schroeder phases, filling each joint's range), which is also what
the design is compared with.
"""
from __future__ import annotations

import logging
import math
import time

import casadi as ca
import numpy as np

from fditk._validation import check_in_range, is_real
from fditk.design.criterion import EffectSpec, InformationModel, logdet_spd, parse_effects
from fditk.design.fourier import FourierTrajectory, fourier_basis
from fditk.design.result import ExcitationResult
from fditk.errors import FditkError
from fditk.model.effects import EFFECTS, NEVER_REVERSES

__all__ = ["ExcitationError", "ExcitationResult", "design_excitation", "effects_from_diagnosis",
           "joint_limits"]

logger = logging.getLogger("fditk")

#: Weight of a pair the diagnosis reported as confounded; of a pair the effects declare.
CONFOUNDED_WEIGHT = 10.0
DECLARED_WEIGHT = 1.0
_EPS = 1e-8
#: Share of a kept limit the motion may exceed between collocation samples.
OVERSHOOT = 5e-3
#: Expand the NLP to SX (faster, more memory) when the sampled graph is at most this large.
EXPAND_LIMIT = 300_000


class ExcitationError(FditkError, ValueError):
    """An excitation design that cannot be made as asked (an option out of its range,
    limits no motion satisfies, a diagnosis file without effects)."""


def joint_limits(robot, margin: float) -> dict:
    """The limits a designed motion keeps, per joint, shrunk by ``margin``.

    Positions keep ``margin`` of the range off each end (a joint without position limits,
    or a continuous one, is held within ``[-pi, pi]``); velocity and effort limits are
    multiplied by ``1 - margin`` (a URDF value of 0 or none means no limit).

    Returns
    -------
    dict
        ``{"lower", "upper", "velocity", "effort"}`` each an ``(nv,)`` array [rad, rad/s,
        N m] (``inf``: none).
    """
    lo, hi, vel, eff = [], [], [], []
    for j, lim in robot.limits.items():
        a, b = lim["lower"], lim["upper"]
        if not (np.isfinite(a) and np.isfinite(b) and b > a):
            a, b = -np.pi, np.pi
        elif max(a, -np.pi) < min(b, np.pi):          # keep a range within [-pi, pi]
            a, b = max(a, -np.pi), min(b, np.pi)
        span = b - a
        lo.append(a + margin * span)
        hi.append(b - margin * span)
        v, e = lim["velocity"], lim["effort"]
        vel.append((1 - margin) * v if np.isfinite(v) and v > 0 else np.inf)
        eff.append((1 - margin) * e if np.isfinite(e) and e > 0 else np.inf)
    return {k: np.array(v, float) for k, v in
            (("lower", lo), ("upper", hi), ("velocity", vel), ("effort", eff))}


def _check_diagnosis_layout(data) -> None:
    """The parts of a diagnosis JSON that are read, of the types ``fditk diagnose --json``
    writes (an ExcitationError naming the entry otherwise)."""
    def bad(where, what):
        raise ExcitationError(f"the diagnosis file's {where} {what}: give the JSON that "
                              "`fditk diagnose --json` writes")

    def strings(v):
        return isinstance(v, list) and all(isinstance(x, str) for x in v)

    if not isinstance(data["effects"], list):
        bad("'effects'", "is not a list")
    for k, e in enumerate(data["effects"], start=1):
        if not isinstance(e, dict) or not isinstance(e.get("effect"), str):
            bad(f"effects[{k}]", "has no effect name (\"effect\": \"viscous_friction\")")
        if e.get("joints") is not None and not strings(e["joints"]):
            bad(f"effects[{k}].joints", "is not a list of joint names")
        if e.get("confused_with") is not None and not strings(e["confused_with"]):
            bad(f"effects[{k}].confused_with", "is not a list of effect labels")
    exc = data.get("excitation", {})
    if not isinstance(exc, dict) or not all(isinstance(v, dict) for v in exc.values()):
        bad("'excitation'", "is not a table of joints")


def effects_from_diagnosis(data: dict, robot) -> tuple:
    """The effects and confounded pairs a diagnosis JSON (``fditk diagnose --json``) names.

    Every effect found is designed for, with every effect it is ``confused_with``; a pair
    of them is confounded.  A joint that moves but never reverses (``excitation``) makes
    the declared never-reverses confusions of those effects on it confounded too.

    Returns
    -------
    effects : list of EffectSpec
    confounded : list of (EffectSpec, EffectSpec)
    """
    if not isinstance(data, dict) or "effects" not in data:
        raise ExcitationError("the diagnosis file has no 'effects' list: give the JSON that "
                              "`fditk diagnose --json` writes")
    _check_diagnosis_layout(data)
    if data.get("robot") not in (None, robot.name):
        logger.info("diagnosis of robot %r used for %r", data.get("robot"), robot.name)
    effects, pairs = [], []

    def spec(label):
        s = EffectSpec.parse(label, robot)
        if s not in effects:
            effects.append(s)
        return s

    for e in data["effects"]:
        joints = e.get("joints") or []
        label = f"{e['effect']}@{joints[0]}" if joints else e["effect"]
        s = spec(label)
        for other in e.get("confused_with", []):
            o = spec(other)
            if (s, o) not in pairs and (o, s) not in pairs:
                pairs.append((s, o))
    exc = data.get("excitation", {})
    for s in list(effects):
        if s.joint is None:
            continue
        ej = exc.get(s.joint, {})
        if not (ej.get("moves") and not ej.get("reverses")):
            continue
        for cf in EFFECTS[s.name].confusions:
            if NEVER_REVERSES in cf.when:
                o = spec(f"{cf.other}@{s.joint}")
                if (s, o) not in pairs and (o, s) not in pairs:
                    pairs.append((s, o))
    if not effects:
        raise ExcitationError("the diagnosis found no effect to excite (its 'effects' list is "
                              "empty): give the effects with --effects instead")
    return effects, pairs


#: Sizes a design may ask for: the trajectory's samples (``duration * rate``), the
#: harmonics of each joint, the collocation samples of the optimisation.
MAX_TRAJECTORY_SAMPLES = 2_000_000
MAX_HARMONICS = 50
MAX_COLLOCATION = 5_000


def check_options(duration, harmonics, base_frequency, margin, samples, rate=None):
    """Every option of :func:`design_excitation` in its range, sizes bounded, before any
    work: ``duration`` and ``base_frequency`` finite and > 0, ``harmonics`` an integer in
    ``1..MAX_HARMONICS``, ``margin`` in ``[0, 0.5)``, ``samples`` an integer in
    ``20..MAX_COLLOCATION``, ``rate`` finite, above twice the highest frequency, with
    ``duration * rate`` at most :data:`MAX_TRAJECTORY_SAMPLES`.

    Raises
    ------
    ExcitationError
    """
    for name, v in (("duration", duration), ("harmonics", harmonics),
                    ("base_frequency", base_frequency), ("margin", margin),
                    ("samples", samples), ("rate", rate)):
        if v is not None and not is_real(v):
            raise ExcitationError(f"{name}={v!r} is not a number", parameter=name)

    def check(name, v, low, high=None, **kw):
        check_in_range(name, v, low=low, high=high, error=ExcitationError, **kw)

    check("duration", duration, 0, low_open=True,
          rng="(0, inf) s: give the length of the motion in seconds")
    check("harmonics", harmonics, 1, integer=True, rng="(an integer >= 1)")
    check("base_frequency", base_frequency, 0, low_open=True, rng="(0, inf) Hz")
    check("margin", margin, 0, 0.5, high_open=True,
          rng="[0, 0.5): the share of each limit kept free")
    if samples is not None:
        check("samples", samples, 20, MAX_COLLOCATION, integer=True,
              rng=f"(an integer in 20..{MAX_COLLOCATION})")
    check("harmonics", harmonics, 1, MAX_HARMONICS, integer=True,
          rng=f"(an integer in 1..{MAX_HARMONICS}: each joint's Fourier series; 5 to 10 is "
          "usual)")
    if rate is not None:
        if not (math.isfinite(rate) and rate > 2 * harmonics * base_frequency):
            raise ExcitationError(f"rate={rate!r} must exceed twice the highest frequency "
                                  f"{harmonics * base_frequency:g} Hz", parameter="rate")
        n = duration * rate
        if n > MAX_TRAJECTORY_SAMPLES:
            raise ExcitationError(f"duration={duration!r} s at rate={rate!r} Hz gives "
                                  f"{n:.3g} trajectory samples, more than "
                                  f"{MAX_TRAJECTORY_SAMPLES:,}; shorten the duration or "
                                  "lower the rate", parameter=("duration", "rate"))


def _rest_rows(T, f0, H):
    """Rows ``A`` with ``A c_i = 0`` meaning rest (dq = ddq = 0) at 0 and, unless the
    duration is a whole number of periods (then it follows), at T."""
    ends = [0.0]
    periods = T * f0
    if abs(periods - round(periods)) > 1e-9 * max(1.0, periods):
        ends.append(T)
    _, Bd, Ba = fourier_basis(np.array(ends), f0, H)
    return np.vstack([Bd, Ba])


def _baseline(robot, lim, T, f0, H, model, tk, Arest):
    """A plain multi-sine filling each joint's limits (then shrunk until its torque fits)."""
    nv = robot.nv
    ell = np.arange(1, H + 1)
    C = np.zeros((2 * H, nv))
    P = np.eye(2 * H) - Arest.T @ np.linalg.pinv(Arest @ Arest.T) @ Arest
    Bq, Bd, _ = fourier_basis(tk, f0, H)
    for i in range(nv):
        phi = -np.pi * ell * (ell - 1) / H + 2 * np.pi * i / max(nv, 1) / H
        # equal position amplitude per harmonic: velocity coefficient ~ l w_f
        c = np.concatenate([np.cos(phi), np.sin(phi)]) * np.tile(ell, 2)
        C[:, i] = P @ c
    exc_q = Bq @ C
    s = np.ones(nv)
    for i in range(nv):
        span = np.ptp(exc_q[:, i]) or 1.0
        s[i] = (lim["upper"][i] - lim["lower"][i]) / span
        vpk = np.max(np.abs(Bd @ C[:, i])) or 1.0
        s[i] = min(s[i], lim["velocity"][i] / vpk)
    centre = 0.5 * (lim["upper"] + lim["lower"])

    def traj(g):
        Cg = C * (g * s)[None, :]
        qe = Bq @ Cg
        q0 = centre - 0.5 * (qe.max(axis=0) + qe.min(axis=0))
        return q0, Cg

    def fits(g):
        q0, Cg = traj(g)
        q, dq, ddq = (fourier_basis(tk, f0, H)[0] @ Cg + q0, Bd @ Cg,
                      fourier_basis(tk, f0, H)[2] @ Cg)
        _, tau = model.regressors(q, dq, ddq)
        return bool(np.all(np.abs(tau) <= lim["effort"][None, :]))

    g = 1.0
    if not fits(g):
        lo_g, hi_g = 0.0, 1.0
        for _ in range(30):
            mid = 0.5 * (lo_g + hi_g)
            lo_g, hi_g = (mid, hi_g) if fits(mid) else (lo_g, mid)
        g = lo_g
    q0, Cg = traj(g)
    x = np.concatenate([q0, Cg.T.ravel()])
    return FourierTrajectory.from_vector(x, robot.joint_names, f0, T, H), g


class _Progress(ca.Callback):
    """Ipopt iteration callback calling ``progress(iteration, max_iter, text)``."""

    def __init__(self, nx, ng, max_iter, progress):
        ca.Callback.__init__(self)
        self.nx_, self.ng_, self.max_iter, self.progress, self.k = nx, ng, max_iter, progress, 0
        self.construct("excite_progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx_)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng_)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.k += 1
        self.progress(self.k, self.max_iter, f"J={-float(arg[1]):.4g}")
        return [0]


def design_excitation(robot, effects, *, duration: float, harmonics: int = 5,
                      base_frequency: float = 0.1, margin: float = 0.1, confounded=(),
                      samples: int | None = None, rate: float = 200.0, max_iter: int = 300,
                      progress=None) -> ExcitationResult:
    """Optimise a Fourier-series excitation that makes ``effects`` identifiable.

    Parameters
    ----------
    robot : Robot
        The model (its effects enter the inverse dynamics that checks the effort limits).
    effects : str or sequence of str/EffectSpec
        Effect labels in the diagnosis's vocabulary, e.g.
        ``"coulomb_friction@panda_joint4,actuator_gain@panda_joint4,payload"``.
    duration : float, s
    harmonics : int
        Harmonics ``H`` of the Fourier series of each joint.
    base_frequency : float, Hz
        Fundamental ``f0``; the highest frequency is ``H f0``.
    margin : float
        Share of every limit kept free (see :func:`joint_limits`).
    confounded : sequence of (label, label)
        Pairs a diagnosis could not tell apart: weighted most (``CONFOUNDED_WEIGHT``);
        pairs of effects of one joint that the effects declare as look-alikes get
        ``DECLARED_WEIGHT``.
    samples : int, optional
        Collocation samples of the criterion and the constraints (default ``12`` per
        period of the highest harmonic, between 80 and 240).
    rate : float, Hz
        Sampling of the returned motion (what ``traj.csv`` holds).
    max_iter : int
        Ipopt iterations at most.
    progress : callable, optional
        ``progress(iteration, max_iter, text)``.

    Returns
    -------
    ExcitationResult

    Raises
    ------
    EffectError
        An unknown effect, or one given without (or with) a joint it needs (or lacks).
    RobotModelError
        A joint the robot does not have.
    ExcitationError
        An option outside its range, or limits no motion at rest at both ends satisfies.
    """
    check_options(duration, harmonics, base_frequency, margin, samples, rate)
    harmonics = int(harmonics)
    T, f0, H, nv = float(duration), float(base_frequency), harmonics, robot.nv
    specs = parse_effects(effects, robot)
    conf = [tuple(EffectSpec.parse(x, robot) if not isinstance(x, EffectSpec) else x
                  for x in p) for p in confounded]
    for a, b in conf:
        for s in (a, b):
            if s not in specs:
                specs.append(s)
    model = InformationModel(robot, specs)
    k = model.ncols
    pairs = {}
    for a, b in conf:
        pairs[(specs.index(a), specs.index(b))] = CONFOUNDED_WEIGHT
    for e1, s1 in enumerate(specs):
        for e2, s2 in enumerate(specs):
            if e2 <= e1 or s1.joint is None or s1.joint != s2.joint:
                continue
            declared = any(cf.other == s2.name for cf in EFFECTS[s1.name].confusions) or \
                any(cf.other == s1.name for cf in EFFECTS[s2.name].confusions)
            if declared and (e1, e2) not in pairs and (e2, e1) not in pairs:
                pairs[(e1, e2)] = DECLARED_WEIGHT
    lim = joint_limits(robot, margin)
    if np.any(lim["upper"] <= lim["lower"]):
        raise ExcitationError(f"margin={margin} leaves no range to move in", parameter="margin")
    N = int(samples) if samples is not None else int(np.clip(12 * H * f0 * T, 80, 240))
    tk = np.linspace(0.0, T, N)
    Arest = _rest_rows(T, f0, H)
    base, gain = _baseline(robot, lim, T, f0, H, model, tk, Arest)
    if gain < 1e-3:
        raise ExcitationError(
            "infeasible limits: even a small multi-sine about the centre of the joint ranges "
            f"needs more torque than the effort limits {_fmt_lims(robot, lim['effort'])} N m "
            f"allow (with margin={margin}); check the URDF's effort limits or lower --margin",
            parameter="margin")
    Gb = model.grams(*base.evaluate(tk))
    Fb = Gb.sum(axis=0)
    dscale = np.sqrt(np.maximum(np.diag(Fb), 1e-12 * max(np.max(np.diag(Fb)), 1e-300)))
    norm_b = Fb / np.outer(dscale, dscale) / N
    eps = _EPS * max(1.0, float(np.max(np.diag(norm_b))))
    pair_list = list(pairs.items())
    x_init = base.to_vector()
    seconds = iterations = 0
    t_out = base.times(rate)
    for attempt in range(1, 4):
        xs, status, fval, stats = _solve(model, lim, np.linspace(0.0, T, N), f0, H, Arest,
                                         dscale, eps, pair_list, x_init, max_iter, progress,
                                         margin)
        seconds += stats["seconds"]
        iterations += stats["iterations"]
        design = FourierTrajectory.from_vector(xs, robot.joint_names, f0, T, H)
        q, dq, ddq = design.evaluate(t_out)
        Y, tau = model.regressors(q, dq, ddq)
        over = _overshoot(lim, q, dq, tau)
        if not over or "multi-sine" in status:
            break
        logger.info("excitation design: %s between the %d collocation samples; again with %d",
                    over, N, 2 * N)
        N, x_init = 2 * N, xs
    pair_idx = [p for p, _ in pair_list]
    crit = _criterion(model, Y, pair_idx, dscale, eps)
    crit["objective"] = fval
    nx = len(xs)
    qb, dqb, ddqb = base.evaluate(t_out)
    Yb, taub = model.regressors(qb, dqb, ddqb)
    bcrit = _criterion(model, Yb, pair_idx, dscale, eps)
    raw = robot.limits
    util = {}
    for i, j in enumerate(robot.joint_names):
        lo, hi = raw[j]["lower"], raw[j]["upper"]
        u_pos = None
        if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
            c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
            u_pos = float(np.max(np.abs(q[:, i] - c)) / h)
        v, e = raw[j]["velocity"], raw[j]["effort"]
        util[j] = {"position": u_pos,
                   "velocity": float(np.max(np.abs(dq[:, i])) / v) if v > 0 else None,
                   "effort": float(np.max(np.abs(tau[:, i])) / e) if e > 0 else None}
        over = [kk for kk, u in util[j].items() if u is not None and u > 1 + 1e-6]
        if over:
            raise ExcitationError(
                f"the designed motion exceeds the {', '.join(over)} limit of {j} between the "
                f"collocation samples: raise samples (now {N}) or margin (now {margin})")
    notes = _pair_notes(model, Y, Yb)
    for note in notes:
        logger.info("excitation design: %s", note)
    step = max(1, len(t_out) // 2000)
    labels = [f"{model.labels[e]}:{name}" if len(model.columns[e]) > 1 else model.labels[e]
              for e, c in enumerate(model.candidates) for name in c.cls.linear_names]
    return ExcitationResult(
        robot=robot.name, joints=list(robot.joint_names), effects=list(model.labels),
        pairs=[{"effects": [model.labels[a], model.labels[b]], "weight": w}
               for (a, b), w in pair_list],
        trajectory=design, baseline=base, criterion=crit, baseline_criterion=bcrit,
        t=t_out, q=q, dq=dq, ddq=ddq, tau=tau,
        limits={**lim, "margin": float(margin), "utilisation": util},
        regressors=Y[::step], baseline_regressors=Yb[::step], t_regressors=t_out[::step],
        columns=labels, notes=notes,
        solver={"status": status, "iterations": int(iterations),
                "seconds": float(seconds), "collocation_samples": N, "solves": attempt,
                "variables": int(nx), "constraints": int(stats["constraints"])})


def _solve(model, lim, tk, f0, H, Arest, dscale, eps, pair_list, x_init, max_iter, progress,
           margin):
    """One Ipopt solve on the collocation samples ``tk``: ``(x, status, J, stats)``."""
    nv, k, N = model.robot.nv, model.ncols, len(tk)
    # a peak between two samples exceeds the samples by up to 1 / cos(pi f_max / f_s) - 1:
    # keep the samples that much inside the limits
    shrink = math.cos(min(math.pi * H * f0 * (tk[-1] - tk[0]) / (N - 1), 1.0))
    centre, half = 0.5 * (lim["upper"] + lim["lower"]), 0.5 * (lim["upper"] - lim["lower"])
    lim = {"lower": centre - shrink * half, "upper": centre + shrink * half,
           "velocity": shrink * lim["velocity"], "effort": shrink * lim["effort"]}
    nx = nv + 2 * H * nv
    x = ca.MX.sym("x", nx)
    q0 = x[:nv]
    Cm = ca.reshape(x[nv:], 2 * H, nv)
    Bq, Bd, Ba = fourier_basis(tk, f0, H)
    Q = ca.repmat(q0, 1, N) + (ca.DM(Bq) @ Cm).T
    DQ = (ca.DM(Bd) @ Cm).T
    DDQ = (ca.DM(Ba) @ Cm).T
    Gs = model.information.map("information", "serial", N, [], [0])(Q, DQ, DDQ)
    TAU = model.inverse_dynamics.map(N)(Q, DQ, DDQ)
    Dinv = ca.DM(np.outer(1 / dscale, 1 / dscale))
    blocks = [Gs[i * k:(i + 1) * k, :] * Dinv / N for i in range(nv)]
    Fn = sum(blocks[1:], blocks[0])
    J = logdet_spd(Fn + eps * ca.DM.eye(k))
    for (e1, e2), wgt in pair_list:
        Gp = sum(blocks[i] for i in model.pair_scope(e1, e2))
        a, b = model.columns[e1], model.columns[e2]
        ab = a + b
        J = J + wgt * (logdet_spd(Gp[ab, ab] + eps * ca.DM.eye(len(ab)))
                       - logdet_spd(Gp[a, a] + eps * ca.DM.eye(len(a)))
                       - logdet_spd(Gp[b, b] + eps * ca.DM.eye(len(b))))
    g = ca.vertcat(ca.vec(Q), ca.vec(DQ), ca.vec(TAU), ca.vec(ca.DM(Arest) @ Cm))
    zeros = np.zeros(Arest.shape[0] * nv)
    lbg = np.concatenate([np.tile(lim["lower"], N), np.tile(-lim["velocity"], N),
                          np.tile(-lim["effort"], N), zeros])
    ubg = np.concatenate([np.tile(lim["upper"], N), np.tile(lim["velocity"], N),
                          np.tile(lim["effort"], N), zeros])
    lbg = np.where(np.isfinite(lbg), lbg, -1e20)
    ubg = np.where(np.isfinite(ubg), ubg, 1e20)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": int(max_iter), "ipopt.hessian_approximation": "limited-memory",
            "ipopt.tol": 1e-6, "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 10,
            "ipopt.constr_viol_tol": 1e-7,
            # SX is faster per iteration, but its memory grows with the samples: small only
            "expand": model.information.n_instructions() * N <= EXPAND_LIMIT}
    if progress is not None:
        opts["iteration_callback"] = _Progress(nx, g.shape[0], max_iter, progress)
    solver = ca.nlpsol("excite", "ipopt", {"x": x, "f": -J, "g": g}, opts)
    t0 = time.perf_counter()
    sol = solver(x0=x_init, lbg=lbg, ubg=ubg)
    elapsed = time.perf_counter() - t0
    st = solver.stats()
    status = st.get("return_status", "unknown")
    xs = np.array(sol["x"]).ravel()
    gv = np.array(sol["g"]).ravel()
    viol = float(np.max(np.maximum(lbg - gv, 0) + np.maximum(gv - ubg, 0)))
    fval = float(-np.array(sol["f"]).ravel()[0])
    if not np.all(np.isfinite(xs)) or viol > 1e-5 * max(1.0, float(np.max(np.abs(gv)))):
        if "Infeasible" in status:
            raise ExcitationError(
                f"infeasible limits: no motion at rest at both ends keeps within the position, "
                f"velocity and effort limits (with margin={margin}); Ipopt: {status}. Check the "
                "URDF's limits (effort limits below the gravity torque?) or lower --margin",
                parameter="margin")
        logger.warning("excitation design: Ipopt ended with %s (constraint violation %.3g); "
                       "the multi-sine is kept", status, viol)
        xs, status, fval = np.asarray(x_init, float), f"{status} (kept the multi-sine)", None
    return xs, status, fval, {"seconds": elapsed, "iterations": int(st.get("iter_count", 0)),
                              "constraints": int(g.shape[0])}


def _overshoot(lim, q, dq, tau, tol=OVERSHOOT):
    """What of the motion (``(n, nv)`` arrays) leaves the kept limits by more than ``tol`` of
    each limit ('' if nothing)."""
    span = np.where(np.isfinite(lim["upper"] - lim["lower"]), lim["upper"] - lim["lower"], 1.0)
    bad = []
    if np.any(q < lim["lower"] - tol * span) or np.any(q > lim["upper"] + tol * span):
        bad.append("position")
    if np.any(np.abs(dq) > lim["velocity"] * (1 + tol)):
        bad.append("velocity")
    if np.any(np.abs(tau) > lim["effort"] * (1 + tol)):
        bad.append("effort")
    return ", ".join(bad)


def _criterion(model, Y, pairs, dscale, eps):
    """Metrics of regressors ``Y (n, nv, k)`` on the output grid."""
    G = np.einsum("nia,nib->iab", Y, Y)
    out = model.metrics(G, pairs)
    Fn = G.sum(axis=0) / np.outer(dscale, dscale) / len(Y)
    out["log_det_normalised"] = float(np.linalg.slogdet(Fn + eps * np.eye(len(Fn)))[1])
    return out


#: Above this cosine the diagnosis does not tell two effects apart (its ``collinearity``).
COLLINEAR = 0.98


def _pair_notes(model, Y, Yb):
    """Notes on pairs of effects the design cannot separate (their regressors proportional
    for both motions), or leaves above the diagnosis's collinearity limit."""
    G = np.einsum("nia,nib->iab", Y, Y)
    Gb = np.einsum("nia,nib->iab", Yb, Yb)
    out = []
    n = len(model.labels)
    for e1 in range(n):
        for e2 in range(e1 + 1, n):
            c, cb = model.cosine(G, e1, e2), model.cosine(Gb, e1, e2)
            pair = f"{model.labels[e1]} and {model.labels[e2]}"
            if c > 0.999 and cb > 0.999:
                out.append(f"no motion tells {pair} apart: their regressors coincide (cosine "
                           f"{c:.4f} for the design and {cb:.4f} for the multi-sine), so a "
                           "diagnosis names one of them for both; drop one from the "
                           "candidates (e.g. diagnose without --links)")
            elif c > COLLINEAR:
                out.append(f"{pair} stay nearly collinear (cosine {c:.3f} > {COLLINEAR}): "
                           "lengthen the motion, add harmonics or lower --margin")
    return out


def _fmt_lims(robot, arr):
    return "{" + ", ".join(f"{j}: {v:g}" for j, v in zip(robot.joint_names, arr)) + "}"
