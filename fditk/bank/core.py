"""A bank of learned RBF fault-isolation observers (Zhang et al., the soft-trunk paper).

For any plant with measured outputs ``y`` and inputs ``u``:

1. **learn** - for every fault mode ``k`` and each of its training logs, the adaptive
   RBF identifier (eq. 6) gives constant weights (eq. 7); the local models of a mode
   are merged by maximum neuron excitation (eq. 11) into one global model
   ``dy/dt = f^k(y) + g^k(y) u``;
2. **observe** - one observer per mode (eq. 12),
   ``dybar^k/dt = -a (ybar^k - y) + W1^k' S(y) + W2^k' S(y) u``, and the FI signals
   ``||e^k||_1(t) = 1/T int_{t-T}^t sum_i |e_i^k| / y_scale_i``, ``e^k = ybar^k - y``
   (each output normalised by its training half-range so the sum has no units);
3. **decide** - mode ``l`` is isolated when its FI signal alone is at or below its
   threshold ``rho^l``; for a whole log, from the time ``t0`` after which it stays
   below (the paper's rule).  With a ``nominal`` mode in the bank, a fault is isolated
   only while the nominal observer is above its threshold.

Beyond the paper (for real pneumatic plants): the inputs can pass through an
estimated dead time and lag per input before the observers see them
(:mod:`fditk.inputdyn`); the constant weights come from batch least squares where the
adaptive weights do not settle; and sensor-fault hypotheses (an unknown offset or
scale of a group of outputs, estimated per window, on the nominal model) sit beside
the learned modes.

Thresholds (documented rule): for every mode and each of its training logs the mode's
model is merged again *without* that log and its observer run on it (leave-one-out,
so the threshold sees unseen data, as in use); ``rho^k`` = ``threshold_margin`` x the
largest FI signal over those runs after the first ``settle`` seconds of each log.
"""
from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.bank.inputdyn import (
    InputDynamics,
    OnlineInputFilter,
    estimate_input_dynamics,
)
from fditk.bank.rbf import RBFLattice, features_u, learn_batch, learn_local, merge
from fditk.errors import BankError
from fditk.io.files import atomic_write

__all__ = ["BankError", "IOLog", "read_io_log", "read_training_dir", "ObserverBank",
           "IsolationResult", "fi_statistics"]



@dataclass
class IOLog:
    """An input/output log: ``t`` (n,), ``y`` (n, p), ``u`` (n, m), column names."""

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    y_names: list
    u_names: list
    path: str = ""
    extra: dict = field(default_factory=dict)


def read_io_log(path, y_names=None, u_names=None) -> IOLog:
    """Read a log with ``t``, ``y_<name>`` and ``u_<name>`` columns.

    Other columns are kept in ``extra`` (unused).  With ``y_names``/``u_names`` given,
    those columns are read in that order and a missing one is an error.
    """
    from fditk.io import LogFormatError, read_timed_table

    header, data, t = read_timed_table(path)
    ys = [h[2:] for h in header if h.startswith("y_")]
    us = [h[2:] for h in header if h.startswith("u_")]
    if y_names is None:
        y_names = ys
    if u_names is None:
        u_names = us
    if not y_names:
        raise LogFormatError(f"{path}: no output columns; expected y_<name> columns (and "
                             "u_<name> inputs)")
    if not u_names:
        raise LogFormatError(f"{path}: no input columns; expected u_<name> columns")
    for kind, names in (("y", y_names), ("u", u_names)):
        missing = [f"{kind}_{n}" for n in names if f"{kind}_{n}" not in header]
        if missing:
            raise LogFormatError(f"{path}: column(s) {missing} missing; the bank was learned "
                                 f"on {[f'{kind}_{n}' for n in names]}")
    Y = data[:, [header.index(f"y_{n}") for n in y_names]]
    U = data[:, [header.index(f"u_{n}") for n in u_names]]
    used = {"t"} | {f"y_{n}" for n in y_names} | {f"u_{n}" for n in u_names}
    extra = {h: data[:, i] for i, h in enumerate(header) if h not in used}
    return IOLog(t, Y, U, list(y_names), list(u_names), str(path), extra)


def _check_same_columns(lg, ref, what=""):
    """All training logs need the outputs and inputs of the first one."""
    if (lg.y_names, lg.u_names) != (ref.y_names, ref.u_names):
        raise BankError(
            f"{lg.path or what or 'a log'}: columns y={['y_' + n for n in lg.y_names]} "
            f"u={['u_' + n for n in lg.u_names]} differ from {ref.path or 'the first log'}'s "
            f"y={['y_' + n for n in ref.y_names]} u={['u_' + n for n in ref.u_names]}; "
            "all training logs need the same outputs and inputs")


def read_training_dir(root) -> dict:
    """``root/<mode>/*.csv`` -> ``{mode: [IOLog, ...]}`` with one column set throughout."""
    root = Path(root)
    if not root.is_dir():
        raise BankError(f"{root}: no such folder; expected TRAIN_DIR/<mode>/*.csv")
    dirs = sorted((d for d in root.iterdir() if d.is_dir()),
                  key=lambda d: (d.name != "nominal", d.name))
    if not dirs:
        raise BankError(f"{root}: no mode folders; expected TRAIN_DIR/<mode>/*.csv, e.g. "
                        f"{root}/nominal/run_00.csv")
    out = {}
    ref = None
    for d in dirs:
        files = sorted(d.glob("*.csv"))
        if not files:
            raise BankError(f"{d}: mode folder {d.name!r} holds no .csv logs; add its logs "
                            "or remove the folder")
        logs = []
        for f in files:
            lg = read_io_log(f)
            if ref is None:
                ref = lg
            _check_same_columns(lg, ref)
            logs.append(lg)
        out[d.name] = logs
    return out


def _observer_scan(t, Z, model, a):
    """``zbar_{k+1} = phi_k zbar_k + (1 - phi_k) z_k + (1 - phi_k) / a model_k``, zbar_0 = z_0.

    ``Z`` (n, p), ``model`` (n, K, p) -> (n, K, p).  Uniform steps use a linear filter.
    """
    n, K, p = model.shape
    dt = np.diff(t)
    phi = np.exp(-a * dt)
    gain = (1 - phi) / a
    drive = (1 - phi)[:, None, None] * Z[:-1, None, :] + gain[:, None, None] * model[:-1]
    zb = np.empty((n, K, p))
    zb[0] = Z[0]
    if n > 1 and np.ptp(dt) <= 1e-9 * dt.mean():
        from scipy.signal import lfilter
        x = drive.reshape(n - 1, -1)
        zi = (phi[0] * np.broadcast_to(Z[0], (K, p)).reshape(-1))[None, :]
        zb[1:] = lfilter([1.0], [1.0, -phi[0]], x, axis=0, zi=zi)[0].reshape(n - 1, K, p)
    else:
        for k in range(n - 1):
            zb[k + 1] = phi[k] * zb[k] + drive[k]
    return zb


def _moving_average(t, x, T):
    """``1/T int_{t-T}^t x`` for samples ``x`` (n, k) (trapezoidal integrand, the
    integral interpolated at ``t - T``), and where it is valid: a full window after
    the log's start with no gap longer than ``T/2`` inside it."""
    dt = np.diff(t)
    inc = 0.5 * (x[1:] + x[:-1]) * dt[:, None]
    c = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(inc, axis=0)])
    tq = t - T
    c_at = np.column_stack([np.interp(tq, t, c[:, i]) for i in range(x.shape[1])])
    out = (c - c_at) / T
    valid = _full_windows(t, T)
    out[~valid] = np.nan
    return out, valid


def _full_windows(t, T):
    """Samples whose window ``[t - T, t]`` lies in the log and holds no gap over ``T/2``."""
    valid = (t - t[0]) >= T - 1e-9
    big = np.flatnonzero(np.diff(t) > T / 2)
    if big.size:
        ends = t[big + 1]
        k = np.searchsorted(ends, t, side="right") - 1
        last_end = np.where(k >= 0, ends[np.clip(k, 0, None)], -np.inf)
        valid &= ~(last_end > t - T)
    return valid


def _check_iolog(log, what):
    """Shapes, finiteness and time order of an IOLog (``what`` names it in errors)."""
    name = log.path or what
    t = np.asarray(log.t, float)
    y = np.asarray(log.y, float)
    u = np.asarray(log.u, float)
    if t.ndim != 1 or y.ndim != 2 or u.ndim != 2:
        raise BankError(f"{name}: t must be 1-D and y, u 2-D (n_samples, n_signals); got "
                        f"shapes {t.shape}, {y.shape}, {u.shape}")
    if not (len(t) == len(y) == len(u)):
        raise BankError(f"{name}: t, y and u have {len(t)}, {len(y)} and {len(u)} rows; they "
                        "must be equal")
    if len(t) < 3:
        raise BankError(f"{name}: needs at least 3 samples, has {len(t)}")
    for nm, arr in (("t", t), ("y", y), ("u", u)):
        if not np.all(np.isfinite(arr)):
            row = int(np.argwhere(~np.isfinite(arr))[0][0])
            raise BankError(f"{name}: {nm} has a NaN or infinite value at row {row}")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 1
        raise BankError(f"{name}: t must be strictly increasing (row {k}: {t[k]} after "
                        f"{t[k - 1]})")


@dataclass
class IsolationResult:
    """The bank's verdict on one log.

    Attributes
    ----------
    t : (n,) array, s
    modes : list of str
    signals : (n, K) array
        FI signals ``||e^k||_1`` (NaN before a full window).
    thresholds : (K,) array
    below : (n, K) bool
    isolated : (n,) int
        Index of the unique mode below its threshold, -1 when none is unique or the
        window is not full yet.
    decisions : list of dict
        ``{"time": t, "mode": name or None}`` each time ``isolated`` changes (the
        online view: at each sample, the mode that alone is below its threshold).
    """

    t: np.ndarray
    modes: list
    signals: np.ndarray
    thresholds: np.ndarray
    below: np.ndarray
    isolated: np.ndarray
    decisions: list
    path: str = ""
    rule: object = None

    def isolated_mode(self):
        """``(mode, t0)`` by the paper's rule at the end of the log: the one mode whose
        FI signal stays at or below its threshold from ``t0`` to the end (other modes
        may dip below for a while after ``t0``); ``(None, None)`` if none or several
        are below at the end (with a nominal mode: a fault needs nominal above)."""
        last = self.below[-1]
        rule = getattr(self, "rule", None)
        if rule is not None:
            k = int(rule(last[None, :])[0])
            if k < 0:
                return None, None
        else:
            cand = list(np.flatnonzero(last))
            if len(cand) != 1:
                return None, None
            k = int(cand[0])
        col = self.below[:, k]
        j = len(col) - 1
        while j > 0 and col[j - 1]:
            j -= 1
        return self.modes[k], float(self.t[j])

    def to_json(self) -> dict:
        mode, t0 = self.isolated_mode()
        return {"modes": list(self.modes),
                "thresholds": {m: float(r) for m, r in zip(self.modes, self.thresholds)},
                "decisions": self.decisions,
                "isolated": {"mode": mode, "since": t0},
                "log": self.path}

    def plot(self, axes=None, t_fault=None, true_mode=None):
        """The FI signals with their thresholds, one panel per mode (the paper's Fig. 5)."""
        import matplotlib.pyplot as plt

        K = len(self.modes)
        if axes is None:
            fig, axes = plt.subplots(K, 1, figsize=(8, 1.6 * K + 0.6), sharex=True)
        axes = np.atleast_1d(axes)
        mode, t0 = self.isolated_mode()
        artists = []
        for k, ax in enumerate(axes):
            artists += ax.plot(self.t, self.signals[:, k], lw=1.0, label=r"$\|e^k\|_1$")
            artists.append(ax.axhline(self.thresholds[k], color="r", ls="--", lw=1.0,
                                      label=r"threshold $\rho^k$"))
            ax.set_ylabel(self.modes[k], rotation=0, ha="right", fontsize=8)
            if t_fault is not None:
                artists.append(ax.axvline(t_fault, color="k", ls=":", lw=1.0,
                                          label=f"fault onset {t_fault:.2f} s"))
            if t0 is not None:
                artists.append(ax.axvline(t0, color="g", ls="-.", lw=1.0,
                                          label=f"isolated {mode} at {t0:.2f} s"))
            ax.set_yscale("log")
        axes[0].legend(loc="upper right", fontsize=7, ncol=2)
        title = "FI signals and thresholds"
        if true_mode:
            title += f" (true mode {true_mode})"
        axes[0].set_title(title)
        axes[-1].set_xlabel("t [s]")
        return artists


class ObserverBank:
    """A bank of learned RBF FI observers (estimator API).

    Parameters
    ----------
    n_centers : int or sequence of int, optional
        Lattice centres per output (default: the largest count per dimension with at
        most ``max_neurons`` neurons, between 3 and 9).
    max_neurons : int
        Neuron budget for the automatic lattice (default 300: 4 centres per output for
        4 outputs).
    width : float
        Gaussian width as a multiple of the centre spacing (default 1).
    region_margin : float
        The lattice covers the training data's range widened by this fraction on each
        side (default 0.1).
    a : float, 1/s
        Identifier and observer gain (default 5).
    gamma : float or (float, float)
        Learning rates ``Gamma_1`` (f) and ``Gamma_2`` (g), normalised units
        (default 10).
    sigma : float or (float, float)
        sigma-modification (default 1e-3).
    average_window : (float, float)
        Fractions of each training log over which the weights are averaged (eq. 7;
        default the second half, after the transient).
    T : float, s
        FI signal window (default 0.5).
    merge_rule : {"excitation", "mean", "first"}
        eq. (11) (default); the plain average; or one local model per mode (no merging).
    threshold_margin : float
        ``rho^k`` = margin x the largest leave-one-out FI signal (default 1.2).
    settle : float, s
        Start of each log left out of the thresholds (default ``T + 3/a``).
    extrapolation : float
        Largest share of samples of an isolated log allowed outside the learned
        region before :meth:`isolate` refuses it (default 0.02).
    learning : {"auto", "adaptive", "batch"}
        ``"adaptive"``: the paper's identifier (6) and time averages (7).  ``"batch"``:
        the constant weights by regularised least squares on the observer's own
        equation (:func:`fditk.rbf.learn_batch`).  ``"auto"`` (default): adaptive, and
        where its weights did not settle (median drift over the averaging window above
        ``drift_tol``) the batch estimate, with a note in ``notes_``.
    drift_tol : float
        Largest median relative weight drift accepted as settled (default 0.1).
    ridge : float
        Ridge factor of the batch estimate (default 1e-3).
    input_dynamics : "auto", "none", dict or InputDynamics
        Dead time and lag of each input: ``"auto"`` (default) estimates them from the
        training logs (:func:`fditk.inputdyn.estimate_input_dynamics`; kept only when
        they clearly improve a held-out fit), ``"none"`` uses the commands as they
        are, a dict ``{"delay": [...], "lag": [...]}`` [s] gives them.  The observers
        then see ``u~ = lag(u(t - d))`` in place of ``u``.
    sensor_faults : None, "offset", "scale" or a sequence of them
        Sensor-fault hypotheses next to the learned modes (needs a ``nominal`` mode):
        the nominal model explains the data once the outputs of a group are corrected
        by unknown constants, an offset ``y_i = x_i + b_i`` or a scale
        ``y_i = (1 + s_i) x_i``, estimated by least squares over each FI window
        (linearised at 0 through the observer's sensitivity).  Named
        ``offset(y_a,y_b)`` / ``scale(y_a)``; thresholds leave-one-out on the nominal
        logs.
    sensor_groups : None or sequence of sequences of output names
        Channels that one sensor measures together (e.g. ``[["x", "z"]]`` for a
        marker's position); default each output on its own.
    rbf_inputs : "auto" or sequence of output names
        The outputs the RBF lattice reads (the model still predicts every output).
        ``"auto"`` (default): all of them while a lattice of 3 centres each fits in
        ``max_neurons``; beyond that a greedy forward selection by held-out fit
        (:func:`fditk.rbf.select_inputs`), reported in ``notes_``.
    threshold_rule : {"peak", "quantile", "robust"}
        ``rho = threshold_margin x`` the largest leave-one-out FI signal (default); x
        its 99.9 % quantile over all leave-one-out samples; or (``"robust"``) x the
        largest per-log peak after dropping logs whose peak is an outlier
        (above median + 5 x 1.4826 MAD of the per-log peaks), so one glitching
        training log does not lift the threshold.
    backend : {"auto", "c", "numpy"}
        Identifier evaluation: the compiled kernel (default where a compiler exists) or
        NumPy (same numbers).
    progress : bool
        Progress bar while learning.
    """

    def __init__(self, *, n_centers=None, max_neurons=300, width=1.0, region_margin=0.1, a=5.0,
                 gamma=10.0, sigma=1e-3, average_window=(0.5, 1.0), T=0.5,
                 merge_rule="excitation", threshold_margin=1.2, settle=None,
                 extrapolation=0.02, learning="auto", drift_tol=0.1, ridge=1e-3,
                 input_dynamics="auto", sensor_faults=None, sensor_groups=None,
                 threshold_rule="peak", rbf_inputs="auto", backend="auto", progress=False):
        self.n_centers = n_centers
        self.max_neurons = max_neurons
        self.width = width
        self.region_margin = region_margin
        self.a = a
        self.gamma = gamma
        self.sigma = sigma
        self.average_window = average_window
        self.T = T
        self.merge_rule = merge_rule
        self.threshold_margin = threshold_margin
        self.settle = settle
        self.extrapolation = extrapolation
        self.learning = learning
        self.drift_tol = drift_tol
        self.ridge = ridge
        self.input_dynamics = input_dynamics
        self.sensor_faults = sensor_faults
        self.sensor_groups = sensor_groups
        self.threshold_rule = threshold_rule
        self.rbf_inputs = rbf_inputs
        self.backend = backend
        self.progress = progress

    # -- parameters ---------------------------------------------------------------------
    def _check_params(self):
        for name in ("a", "T", "threshold_margin", "width", "gamma", "sigma", "ridge",
                     "max_neurons"):
            v = np.atleast_1d(np.asarray(getattr(self, name), float))
            if v.size not in (1, 2) or not (np.all(np.isfinite(v)) and np.all(v > 0)):
                raise BankError(f"ObserverBank: parameter {name}={getattr(self, name)!r} must "
                                "be positive")
        if not (np.isfinite(self.region_margin) and self.region_margin >= 0):
            raise BankError(f"ObserverBank: region_margin={self.region_margin!r} must be >= 0")
        aw = np.atleast_1d(np.asarray(self.average_window, float))
        if aw.size != 2:
            raise BankError(f"ObserverBank: average_window={self.average_window!r} must be "
                            "two fractions (t1, t2)")
        if self.merge_rule not in ("excitation", "mean", "first"):
            raise BankError(f"ObserverBank: merge_rule={self.merge_rule!r}; choose "
                            "'excitation', 'mean' or 'first'")
        w0, w1 = aw
        if not 0 <= w0 < w1 <= 1:
            raise BankError(f"ObserverBank: average_window={self.average_window!r} must be "
                            "fractions 0 <= t1 < t2 <= 1 of each log")
        kinds = self.sensor_faults
        kinds = [] if kinds is None else [kinds] if isinstance(kinds, str) else list(kinds)
        bad = [k for k in kinds if k not in ("offset", "scale")]
        if bad:
            raise BankError(f"ObserverBank: sensor_faults={self.sensor_faults!r}: unknown "
                            f"kind(s) {bad}; use 'offset', 'scale' or both "
                            "(--sensor-faults offset,scale)")
        if self.sensor_groups is not None:
            if not kinds:
                raise BankError("ObserverBank: sensor_groups given without sensor_faults; "
                                "add sensor_faults='offset' (--sensor-faults offset)")
            if isinstance(self.sensor_groups, str) or any(
                    isinstance(g, str) for g in self.sensor_groups):
                raise BankError(f"ObserverBank: sensor_groups={self.sensor_groups!r} must be "
                                "a list of lists of output names, e.g. [['x', 'z']]")
        if isinstance(self.rbf_inputs, (list, tuple)) and \
                len(set(self.rbf_inputs)) != len(self.rbf_inputs):
            raise BankError(f"ObserverBank: rbf_inputs={self.rbf_inputs!r} repeats an output")
        if self.threshold_rule not in ("peak", "quantile", "robust"):
            raise BankError(f"ObserverBank: threshold_rule={self.threshold_rule!r}; choose "
                            "peak, quantile or robust")
        if self.learning not in ("auto", "adaptive", "batch"):
            raise BankError(f"ObserverBank: learning={self.learning!r}; choose auto, adaptive "
                            "or batch")
        if self.backend not in ("auto", "c", "numpy"):
            raise BankError(f"ObserverBank: backend={self.backend!r}; choose auto, c or numpy")

    @staticmethod
    def _pair(v):
        v = np.atleast_1d(np.asarray(v, float))
        return (float(v[0]), float(v[-1]))

    @property
    def settle_(self):
        return self.T + 3.0 / self.a if self.settle is None else float(self.settle)

    # -- fitting --------------------------------------------------------------------------
    def fit(self, logs_by_mode) -> "ObserverBank":
        """Learn one global model per mode and the thresholds.

        Parameters
        ----------
        logs_by_mode : dict
            ``{mode: [IOLog, ...]}`` (e.g. from :func:`read_training_dir`); every log
            with the same ``y``/``u`` columns.

        Returns
        -------
        self
        """
        self._check_params()
        if not logs_by_mode:
            raise BankError("ObserverBank.fit: no modes given")
        ref = None
        for mode, logs in logs_by_mode.items():
            if not logs:
                raise BankError(f"ObserverBank.fit: mode {mode!r} has no logs")
            if len(logs) < 2:
                raise BankError(f"ObserverBank.fit: mode {mode!r} has 1 training log; the "
                                "thresholds are measured leave-one-out and need at least 2 "
                                "logs per mode (record another run, or split the log)")
            for j, lg in enumerate(logs):
                _check_iolog(lg, f"mode {mode!r} log {j}")
                med = float(np.median(np.diff(lg.t)))
                if med > self.T / 2:
                    raise BankError(f"{lg.path or f'mode {mode!r} log {j}'}: sample interval "
                                    f"{med:.4g} s; the FI window T={self.T} s must span at "
                                    "least 2 samples (raise T)")
                ref = lg if ref is None else ref
                _check_same_columns(lg, ref, f"mode {mode!r} log {j}")
        self.modes_ = list(logs_by_mode)
        self.y_names_ = list(ref.y_names)
        self.u_names_ = list(ref.u_names)
        allY = np.vstack([lg.y for logs in logs_by_mode.values() for lg in logs])
        allU = np.vstack([lg.u for logs in logs_by_mode.values() for lg in logs])
        lo, hi = allY.min(0), allY.max(0)
        flat = np.flatnonzero(hi - lo <= 1e-12 * np.maximum(1.0, np.abs(hi)))
        if flat.size:
            raise BankError(f"output column 'y_{ref.y_names[flat[0]]}' is constant in every "
                            "training log; it carries no dynamics: drop it")
        span = hi - lo
        self.y_center_ = 0.5 * (lo + hi)
        self.y_scale_ = 0.5 * span
        m = len(self.u_names_)
        ulo, uhi = allU.min(0), allU.max(0)
        # centred inputs: the same model class (f absorbs g u_center) with [1; v] far less
        # collinear, so the identifier's weights settle
        self.u_center_ = 0.5 * (ulo + uhi)
        self.u_scale_ = np.where(uhi > ulo, 0.5 * (uhi - ulo), 1.0)
        p = len(self.y_names_)
        self.notes_ = []
        sel = self._rbf_inputs(logs_by_mode, p)
        d = len(sel)
        if self.n_centers is None:
            n = int(np.clip(np.floor(self.max_neurons ** (1.0 / max(d, 1)) + 1e-9), 2, 9))
            if n ** d > max(self.max_neurons, 2 ** d) or (n == 2 and 2 ** d > 20000):
                raise BankError(f"{d} lattice inputs: even 2 centres each make {2 ** d} "
                                f"neurons (max_neurons={self.max_neurons}); choose fewer "
                                "rbf_inputs or raise max_neurons")
            n = [n] * d
        else:
            n = np.atleast_1d(np.asarray(self.n_centers, int))
            if n.size not in (1, d) or np.any(n < 2):
                raise BankError(f"ObserverBank: n_centers={self.n_centers!r} must be one "
                                f"count >= 2 or {d} of them (one per lattice input)")
            n = list(np.broadcast_to(n, (d,)))
        ext = 1.0 + 2 * self.region_margin
        self.lattice_ = RBFLattice(-ext * np.ones(d), ext * np.ones(d), n, self.width,
                                   inputs=sel)
        self.input_dynamics_ = self._input_dynamics(logs_by_mode, m)
        gamma, sigma = self._pair(self.gamma), self._pair(self.sigma)
        total = sum(len(v) for v in logs_by_mode.values())
        bar = _progress(total, "learning", self.progress)
        done = [0]
        self.local_models_ = {}
        self.learning_ = {}
        self.adaptive_drift_ = {}
        for mode, logs in logs_by_mode.items():
            data = [(lg.t, self._z(lg.y), self._v(self._u_eff(lg))) for lg in logs]

            def prog(k, tot, base=done[0]):
                bar(base + k)
            how = "batch" if self.learning == "batch" else "adaptive"
            if how == "adaptive":
                models = learn_local(self.lattice_, data, a=self.a, gamma=gamma, sigma=sigma,
                                     window=self.average_window, backend=self.backend,
                                     progress=prog)
                drift = float(np.nanmedian([lm.drift for lm in models]))
                self.adaptive_drift_[mode] = drift
                if self.learning == "auto" and not drift <= self.drift_tol:
                    self.notes_.append(
                        f"mode {mode!r}: the adaptive identifier's weights did not settle "
                        f"(median drift {drift:.2f} over the averaging window > drift_tol "
                        f"{self.drift_tol}); using the batch least-squares weights")
                    how = "batch"
            if how == "batch":
                models = learn_batch(self.lattice_, data, a=self.a, ridge=self.ridge,
                                     progress=prog if self.learning == "batch" else None)
            for lm, lg in zip(models, logs):
                lm.source = lg.path
            self.local_models_[mode] = models
            self.learning_[mode] = how
            done[0] += len(logs)
        bar(None)
        self.weights_ = {}
        for mode in self.modes_:
            self.weights_[mode] = merge(self.local_models_[mode], rule=self.merge_rule)[0]
        self.hypotheses_ = self._make_hypotheses()
        self._fit_thresholds(logs_by_mode)
        self.drift_ = {m: [lm.drift for lm in v] for m, v in self.local_models_.items()}
        return self

    def _make_hypotheses(self):
        kinds = self.sensor_faults
        if kinds is None or kinds == () or kinds == []:
            return []
        kinds = [kinds] if isinstance(kinds, str) else list(kinds)   # checked in fit
        if "nominal" not in self.modes_:
            raise BankError("ObserverBank: sensor_faults need a 'nominal' mode (the sensor "
                            "hypotheses use the fault-free model)")
        groups = self.sensor_groups
        if groups is None:
            groups = [[n] for n in self.y_names_]
        hyps = []
        for kind in kinds:
            for g in groups:
                g = [str(x)[2:] if str(x).startswith("y_") else str(x) for x in g]
                bad = [x for x in g if x not in self.y_names_]
                if bad or not g:
                    raise BankError(f"ObserverBank: sensor group {g!r} names outputs {bad} "
                                    f"that the logs do not have (outputs {self.y_names_})")
                idx = [self.y_names_.index(x) for x in g]
                hyps.append({"name": f"{kind}(" + ",".join(f"y_{x}" for x in g) + ")",
                             "kind": kind, "channels": idx})
        return hyps

    def _threshold(self, sigs):
        if self.threshold_rule == "robust":
            peaks = np.array([float(np.max(s_)) for s_ in sigs])
            med = float(np.median(peaks))
            mad = 1.4826 * float(np.median(np.abs(peaks - med)))
            keep = peaks <= med + 5.0 * max(mad, 0.05 * med)
            return self.threshold_margin * float(np.max(peaks[keep]))
        if self.threshold_rule == "quantile":
            allv = np.concatenate([s_ for s_ in sigs])
            return self.threshold_margin * float(np.quantile(allv, 0.999))
        return self.threshold_margin * max(float(np.max(s_)) for s_ in sigs)

    def _fit_thresholds(self, logs_by_mode):
        thr = []
        self.loo_peaks_ = {}
        hyp_sigs = [[] for _ in self.hypotheses_]
        hyp_beta = [[] for _ in self.hypotheses_]
        for mode in self.modes_:
            models = self.local_models_[mode]
            peaks, sigs = [], []
            for j, lg in enumerate(logs_by_mode[mode]):
                rest = models[:j] + models[j + 1:]
                if self.merge_rule == "first":
                    W = (rest[0] if j == 0 else models[0]).W
                else:
                    W = merge(rest, rule=self.merge_rule)[0]
                ue = self._u_eff(lg)
                sig = self._signals(lg.t, lg.y, ue, [W])[0][:, 0]
                keep = (lg.t - lg.t[0]) >= self.settle_
                if not keep.any():
                    raise BankError(f"{lg.path or f'mode {mode!r} log {j}'}: the log "
                                    f"({lg.t[-1] - lg.t[0]:.2f} s) is shorter than "
                                    f"settle={self.settle_:.2f} s; use longer training logs")
                ok = keep & np.isfinite(sig)
                if not ok.any():
                    raise BankError(f"{lg.path or f'mode {mode!r} log {j}'}: no full FI "
                                    f"window (T={self.T} s) after settle; check the time "
                                    "stamps for gaps")
                peaks.append(float(np.max(sig[ok])))
                sigs.append(sig[ok])
                if mode == "nominal" and self.hypotheses_:
                    hs, hb = self._hypothesis_signals(lg.t, lg.y, ue, W)
                    for h in range(len(self.hypotheses_)):
                        okh = keep & np.isfinite(hs[:, h])
                        hyp_sigs[h].append(hs[okh, h])
                        hyp_beta[h].append(hb[okh, h])
            self.loo_peaks_[mode] = peaks
            thr.append(self._threshold(sigs))
        for h in range(len(self.hypotheses_)):
            thr.append(self._threshold(hyp_sigs[h]))
        self.thresholds_ = np.array(thr)
        # a sensor fault must also be larger than any correction fault-free data needs
        self.correction_thresholds_ = np.array(
            [self.threshold_margin * max(float(np.max(b)) for b in hyp_beta[h])
             for h in range(len(self.hypotheses_))])

    def _hypothesis_signals(self, t, y, u, W):
        """FI signals of the sensor hypotheses on one log with nominal weights ``W``:
        ``(n, H)``, and the size of the estimated correction (normalised), ``(n, H)``.
        For each FI window the correction ``beta`` (offsets in output units, or
        relative scales) minimises the squared observer error ``e0_k + J_k beta``
        (``J`` the sensitivity of the error to the correction)."""
        H = len(self.hypotheses_)
        t = np.asarray(t, float)
        Z, V = self._z(y), self._v(u)
        n, p = Z.shape
        lat = self.lattice_
        S = lat.features(Z)
        Phi = features_u(S, V)
        model = Phi @ W
        zb = _observer_scan(t, Z, model[:, None, :], self.a)[:, 0, :]
        e0 = zb - Z
        # the model's Jacobian in z: dS_i/dz_d = -2 (z_d - c_id) / eta_d^2 S_i
        grid = lat.center_grid()
        M = np.zeros((n, p, p))
        for d, i in enumerate(lat.inputs):
            gd = -2.0 * (Z[:, i:i + 1] - grid[None, :, d]) / lat.eta[d] ** 2
            M[:, :, i] += features_u(S * gd, V) @ W
        dt = np.diff(t)
        phi = np.exp(-self.a * dt)
        gain = (1 - phi) / self.a
        out = np.full((n, H), np.nan)
        bnorm = np.full((n, H), np.nan)
        tq = t - self.T
        start = np.searchsorted(t, tq, side="left")
        valid = _full_windows(t, self.T)
        wq = np.zeros(n)          # trapezoid weights of each sample's two half-intervals
        wq[:-1] += 0.5 * dt
        wq[1:] += 0.5 * dt
        for h, hyp in enumerate(self.hypotheses_):
            ch = hyp["channels"]
            q = len(ch)
            R = np.zeros((n, p, q))          # dz_true / d beta = -R
            for c, i in enumerate(ch):
                R[:, i, c] = (1.0 / self.y_scale_[i]) if hyp["kind"] == "offset" else \
                    y[:, i] / self.y_scale_[i]
            Sig = np.empty((n, p, q))
            Sig[0] = -R[0]
            for k in range(n - 1):
                Sig[k + 1] = phi[k] * Sig[k] - (1 - phi[k]) * R[k] - gain[k] * (M[k] @ R[k])
            J = Sig + R
            # cumulative windowed normal equations (sample weights wq)
            JJ = np.einsum("npq,npr->nqr", J, J) * wq[:, None, None]
            Je = np.einsum("npq,np->nq", J, e0) * wq[:, None]
            cJJ = np.concatenate([np.zeros((1, q, q)), np.cumsum(JJ, axis=0)])
            cJe = np.concatenate([np.zeros((1, q)), np.cumsum(Je, axis=0)])
            ks = np.flatnonzero(valid)
            if not ks.size:
                continue
            j0 = start[ks]
            A = cJJ[ks + 1] - cJJ[j0]
            bvec = cJe[ks + 1] - cJe[j0]
            A = A + 1e-9 * (np.trace(A, axis1=1, axis2=2)[:, None, None] / q + 1e-300) * \
                np.eye(q)[None]
            beta = -np.linalg.solve(A, bvec[:, :, None])[:, :, 0]        # (nk, q)
            wb = np.array([1.0 / self.y_scale_[i] if hyp["kind"] == "offset" else 1.0
                           for i in ch])
            bnorm[ks, h] = np.linalg.norm(beta * wb[None, :], axis=1)
            L = int(np.max(ks - j0)) + 1
            off = np.arange(-L + 1, 1)
            for c0 in range(0, len(ks), 2000):      # bounded memory on long logs
                kc, jc, bc = ks[c0:c0 + 2000], j0[c0:c0 + 2000], beta[c0:c0 + 2000]
                idx = kc[:, None] + off[None, :]                          # (nk, L)
                inwin = idx >= jc[:, None]
                idc = np.clip(idx, 0, None)
                ek = e0[idc] + np.einsum("nlpq,nq->nlp", J[idc], bc)
                l1 = np.abs(ek).sum(axis=2)
                tw = t[idc]
                seg = 0.5 * (l1[:, 1:] + l1[:, :-1]) * np.diff(tw, axis=1)
                seg = np.where(inwin[:, 1:] & inwin[:, :-1], seg, 0.0)
                span = t[kc] - t[jc]
                with np.errstate(invalid="ignore", divide="ignore"):
                    out[kc, h] = np.where(span > 0, seg.sum(axis=1) / span, np.nan)
        return out, bnorm

    def _rbf_inputs(self, logs_by_mode, p):
        """Indices of the outputs the lattice reads (``rbf_inputs``)."""
        from fditk.bank.rbf import select_inputs

        spec = self.rbf_inputs
        if spec is None or spec == "auto":
            max_dims = int(np.floor(np.log(max(self.max_neurons, 1)) / np.log(3) + 1e-9))
            if p <= max_dims:
                return list(range(p))
            logs = logs_by_mode.get("nominal") or [lg for v in logs_by_mode.values()
                                                   for lg in v]
            chosen, hist = select_inputs(logs[:6], self._z, self._v, max_dims=max_dims)
            if not chosen:
                chosen = [int(np.argmax(self.y_scale_))]
            self.notes_.append(
                f"{p} outputs but a lattice of at least 3 centres on more than {max_dims} "
                f"exceeds max_neurons={self.max_neurons}: the RBFs read "
                f"{['y_' + self.y_names_[i] for i in chosen]} (chosen by held-out fit; "
                "misfit " + " -> ".join(f"{h:.3g}" for h in hist) + ")")
            return chosen
        names = [str(x)[2:] if str(x).startswith("y_") else str(x) for x in spec]
        bad = [x for x in names if x not in self.y_names_]
        if bad or not names:
            raise BankError(f"ObserverBank: rbf_inputs={spec!r} names outputs {bad} the logs "
                            f"do not have (outputs {self.y_names_})")
        return [self.y_names_.index(x) for x in names]

    def _input_dynamics(self, logs_by_mode, m):
        spec = self.input_dynamics
        if isinstance(spec, InputDynamics):
            return spec
        if isinstance(spec, dict):
            extra = set(spec) - {"delay", "lag"}
            if extra:
                raise BankError(f"ObserverBank: input_dynamics has unknown key(s) "
                                f"{sorted(extra)}; use 'delay' and 'lag' [s]")
            out = []
            for key in ("delay", "lag"):
                v = np.atleast_1d(np.asarray(spec.get(key, 0.0), float))
                if v.size not in (1, m):
                    raise BankError(f"ObserverBank: input_dynamics[{key!r}] has {v.size} "
                                    f"values; give one or {m} (one per input)")
                if not (np.all(np.isfinite(v)) and np.all(v >= 0)):
                    raise BankError(f"ObserverBank: input_dynamics[{key!r}]={v.tolist()}: "
                                    "must be finite and >= 0 s")
                out.append(np.broadcast_to(v, (m,)).copy())
            return InputDynamics(*out)
        if spec == "none":
            return InputDynamics.none(m)
        if spec != "auto":
            raise BankError(f"ObserverBank: input_dynamics={spec!r}; choose 'auto', 'none' "
                            "or {'delay': [...], 'lag': [...]}")
        bar = _progress(1, "input dynamics", self.progress)
        dyn = estimate_input_dynamics(
            logs_by_mode, self._z, lambda u: (u - self.u_center_) / self.u_scale_,
            inputs=list(self.lattice_.inputs),
            progress=(lambda k, tot: bar(k / tot)) if self.progress else None)
        bar(None)
        return dyn

    def _u_eff(self, log):
        """The inputs the observers see: the commands through the input dynamics."""
        dyn = getattr(self, "input_dynamics_", None)
        if dyn is None or dyn.is_identity:
            return log.u
        return dyn.apply(log.t, log.u)

    # -- coordinates ----------------------------------------------------------------------
    def _z(self, y):
        return (np.asarray(y, float) - self.y_center_) / self.y_scale_

    def _v(self, u):
        return (np.asarray(u, float) - self.u_center_) / self.u_scale_

    def _check_fitted(self):
        if not hasattr(self, "weights_"):
            raise BankError("ObserverBank: call fit() (or ObserverBank.load) first")

    # -- observers ------------------------------------------------------------------------
    def model_derivative(self, y, u, mode) -> np.ndarray:
        """The learned ``f^k(y) + g^k(y) u`` of ``mode`` in physical units, ``(n, p)``."""
        self._check_fitted()
        Z, V = self._z(np.atleast_2d(y)), self._v(np.atleast_2d(u))
        Phi = features_u(self.lattice_.features(Z), V)
        return (Phi @ self.weights_[mode]) * self.y_scale_

    def _signals(self, t, y, u, Ws):
        """FI signals of observers with weights ``Ws`` on one log: ``(n, K)``, valid mask,
        errors ``(n, K, p)`` (normalised)."""
        t = np.asarray(t, float)
        Z, V = self._z(y), self._v(u)
        n, p = Z.shape
        S = self.lattice_.features(Z)
        m = V.shape[1]
        N = S.shape[1]
        Wst = np.stack(Ws)  # (K, nq, p)
        K = Wst.shape[0]
        # model = sum_j v_j S W_j  with W_j the rows of input j (j = 0 the f block)
        Wr = Wst.reshape(K, 1 + m, N, p).transpose(2, 0, 1, 3).reshape(N, -1)
        SW = (S @ Wr).reshape(n, K, 1 + m, p)
        vv = np.hstack([np.ones((n, 1)), V])
        model = np.einsum("nkjp,nj->nkp", SW, vv)
        zb = _observer_scan(t, Z, model, self.a)
        e = zb - Z[:, None, :]
        l1 = np.abs(e).sum(axis=2)
        sig, valid = _moving_average(t, l1, self.T)
        sig[~valid] = np.nan
        return sig, valid, e

    def fi_signals(self, log: IOLog, modes=None):
        """``(signals (n, K), valid (n,))`` of the bank's observers on ``log``."""
        self._check_fitted()
        modes = self.modes_ if modes is None else list(modes)
        sig, valid, _ = self._signals(log.t, log.y, self._u_eff(log),
                                      [self.weights_[m] for m in modes])
        return sig, valid

    def _check_log(self, log: IOLog):
        _check_iolog(log, "the log")
        if (list(log.y_names), list(log.u_names)) != (self.y_names_, self.u_names_):
            raise BankError(f"{log.path or 'the log'}: columns y={log.y_names} u={log.u_names}"
                            f" but the bank was learned on y={self.y_names_} u={self.u_names_}")
        Z = self._z(log.y)
        lim = 1.0 + 2 * self.region_margin
        out = np.abs(Z) > lim
        frac = out.mean(axis=0)
        bad = np.flatnonzero(frac > self.extrapolation)
        if bad.size:
            i = bad[0]
            lo = self.y_center_[i] - lim * self.y_scale_[i]
            hi = self.y_center_[i] + lim * self.y_scale_[i]
            raise BankError(
                f"{log.path or 'the log'}: column 'y_{self.y_names_[i]}' leaves the learned "
                f"region [{lo:.6g}, {hi:.6g}] in {100 * frac[i]:.1f} % of the samples (range "
                f"{log.y[:, i].min():.6g} .. {log.y[:, i].max():.6g}); the models are not "
                "valid there: learn with training logs that cover it, or raise "
                "extrapolation (--extrapolation)")

    @property
    def hypothesis_names_(self):
        return [h["name"] for h in getattr(self, "hypotheses_", [])]

    def isolate(self, log: IOLog) -> IsolationResult:
        """Run the bank on a log and apply the FI decision rule.

        Decisions start after ``settle`` seconds (the start-up the thresholds leave
        out).  At each sample: with a ``nominal`` mode, nominal is isolated when it alone of
        the learned modes is below its threshold; a fault needs nominal above its
        threshold, and among the fault candidates below theirs the learned modes come
        first (fixed signatures; sensor hypotheses have free corrections), then the
        sensor hypotheses of the smallest channel sets whose estimated correction is
        larger than any the fault-free training logs needed (``correction_thresholds_``);
        a unique candidate is isolated.
        """
        self._check_fitted()
        self._check_log(log)
        ue = self._u_eff(log)
        sig, valid, _ = self._signals(log.t, log.y, ue, [self.weights_[m] for m in self.modes_])
        bsize = None
        if self.hypotheses_:
            hs, bsize = self._hypothesis_signals(log.t, log.y, ue, self.weights_["nominal"])
            sig = np.hstack([sig, hs])
            valid = valid & np.all(np.isfinite(sig), axis=1)
        # the thresholds hold after the observers' start-up (``settle``), so do decisions
        valid = valid & ((log.t - log.t[0]) >= self.settle_ - 1e-9)
        names = self.modes_ + self.hypothesis_names_
        below = (sig <= self.thresholds_[None, :]) & valid[:, None]
        if bsize is not None:
            K = len(self.modes_)
            below[:, K:] &= bsize > self.correction_thresholds_[None, :]
        with np.errstate(invalid="ignore"):
            ratio = sig / self.thresholds_[None, :]
        iso = self._decide(below, ratio)
        iso[~valid] = -1
        decisions = []
        prev = object()
        for k in np.flatnonzero(valid):
            cur = int(iso[k])
            if cur != prev:
                decisions.append({"time": float(log.t[k]),
                                  "mode": names[cur] if cur >= 0 else None})
                prev = cur
        res = IsolationResult(np.asarray(log.t, float), names, sig, self.thresholds_.copy(),
                              below, iso, decisions, log.path)
        res.rule = lambda rows: self._decide(rows, ratio[-1:] if len(rows) == 1 else None)
        return res

    def _decide(self, below, ratio=None):
        """Isolated index per row of ``below`` (n, K + H) by the rule of :meth:`isolate`;
        ``ratio`` (signal / threshold, same shape) breaks ties between hypotheses on the
        same channels (offset vs scale): the lower ratio wins."""
        K = len(self.modes_)
        below = np.atleast_2d(below)
        n = below.shape[0]
        iso = np.full(n, -1)
        learned = below[:, :K]
        hyp = below[:, K:]
        if "nominal" not in self.modes_:
            cnt = below.sum(axis=1)
            iso = np.where(cnt == 1, np.argmax(below, axis=1), -1)
            return iso
        k0 = self.modes_.index("nominal")
        faults = [k for k in range(K) if k != k0]
        nom = learned[:, k0]
        nf = learned[:, faults].sum(axis=1) if faults else np.zeros(n, int)
        iso[nom & (nf == 0)] = k0
        one = ~nom & (nf == 1)
        if faults:
            iso[one] = np.array(faults)[np.argmax(learned[one][:, faults], axis=1)]
        rest = ~nom & (nf == 0) & hyp.any(axis=1) if hyp.shape[1] else np.zeros(n, bool)
        if rest.any():
            sets = [set(h["channels"]) for h in self.hypotheses_]
            for k in np.flatnonzero(rest):
                cand = list(np.flatnonzero(hyp[k]))
                minimal = [c for c in cand if not any(sets[o] < sets[c] for o in cand if o != c)]
                if len(minimal) > 1 and ratio is not None and \
                        all(sets[c] == sets[minimal[0]] for c in minimal):
                    minimal = [min(minimal, key=lambda c: ratio[k, K + c])]
                if len(minimal) == 1:
                    iso[k] = K + minimal[0]
        return iso

    # -- symbolic / online ----------------------------------------------------------------
    def casadi_step(self, modes=None):
        """The bank's observers (12) over one sample interval as a CasADi function.

        ``bank_step(zbar[p x K], y_prev[p], u_prev[m], dt, y[p]) -> (zbar_next[p x K],
        l1[K])``: the observers are carried from the previous sample (held ``y_prev``,
        ``u_prev``) over ``dt`` and compared with the new sample ``y``,
        ``l1_k = sum_i |zbar_i^k - z_i|`` (normalised coordinates; ``dt = 0`` only
        compares).  :class:`OnlineBank` code-generates it.
        """
        import casadi as ca

        self._check_fitted()
        modes = self.modes_ if modes is None else list(modes)
        g = self._generic_step(len(modes))
        args = g.mx_in()[:5]
        W = ca.DM(np.hstack([self.weights_[mm] for mm in modes]))
        zn, l1 = g.call(args + [W, ca.DM(self._scaling())])
        return ca.Function("fi_observer_bank_step", args, [zn, l1],
                           ["zbar", "y_prev", "u_prev", "dt", "y"], ["zbar_next", "l1"])

    def _scaling(self):
        """The ``scaling`` input of :meth:`_generic_step`: y centre, y scale, u centre, u scale."""
        return np.concatenate([self.y_center_, self.y_scale_, self.u_center_,
                               self.u_scale_]).astype(float)

    def _generic_step(self, K=None):
        """The observers of ``K`` modes (default all) with the weights ``W`` (modes side by
        side) and the scalings as inputs (MX, so the C code loops over them): one compiled
        library serves every bank of the same shapes."""
        import casadi as ca

        p, m = len(self.y_names_), len(self.u_names_)
        K = len(self.modes_) if K is None else K
        nq = self.lattice_.n_neurons * (1 + m)
        zb = ca.MX.sym("zbar", p, K)
        yp = ca.MX.sym("y_prev", p)
        up = ca.MX.sym("u_prev", m)
        dt = ca.MX.sym("dt")
        y = ca.MX.sym("y", p)
        W = ca.MX.sym("W", nq, p * K)
        sc = ca.MX.sym("scaling", 2 * p + 2 * m)
        yc, ys = sc[:p], sc[p:2 * p]
        uc, us = sc[2 * p:2 * p + m], sc[2 * p + m:]
        zp = (yp - yc) / ys
        z = (y - yc) / ys
        v = (up - uc) / us
        Phi = ca.kron(ca.vertcat(1, v), self.lattice_.casadi(zp))
        model = ca.reshape(ca.mtimes(W.T, Phi), p, K)
        phi = ca.exp(-self.a * dt)
        zn = phi * zb + (1 - phi) * ca.repmat(zp, 1, K) + (1 - phi) / self.a * model
        l1 = ca.sum1(ca.fabs(zn - ca.repmat(z, 1, K))).T
        return ca.Function("fi_observer_bank_generic", [zb, yp, up, dt, y, W, sc], [zn, l1],
                           ["zbar", "y_prev", "u_prev", "dt", "y", "W", "scaling"],
                           ["zbar_next", "l1"])

    def online(self, backend="auto") -> "OnlineBank":
        """A one-sample-at-a-time isolator (generated C where a compiler exists)."""
        return OnlineBank(self, backend=backend)

    # -- persistence ----------------------------------------------------------------------
    def params(self) -> dict:
        return {k: getattr(self, k) for k in (
            "n_centers", "max_neurons", "width", "region_margin", "a", "gamma", "sigma",
            "average_window", "T", "merge_rule", "threshold_margin", "settle",
            "extrapolation", "learning", "drift_tol", "ridge", "sensor_faults",
            "sensor_groups", "threshold_rule", "rbf_inputs")} | {
            "input_dynamics": self.input_dynamics if isinstance(self.input_dynamics, str)
            else self.input_dynamics.to_dict() if isinstance(self.input_dynamics, InputDynamics)
            else dict(self.input_dynamics)}

    def summary(self) -> dict:
        """What was learned (the JSON of ``fditk bank learn``)."""
        self._check_fitted()
        names = self.modes_ + self.hypothesis_names_
        return {
            "modes": names,
            "thresholds": {m: float(r) for m, r in zip(names, self.thresholds_)},
            "sensor_hypotheses": [dict(h, channels=[f"y_{self.y_names_[i]}" for i in
                                                    h["channels"]],
                                       correction_threshold=float(c))
                                  for h, c in zip(self.hypotheses_,
                                                  self.correction_thresholds_)],
            "outputs": [f"y_{n}" for n in self.y_names_],
            "inputs": [f"u_{n}" for n in self.u_names_],
            "n_logs": {m: len(v) for m, v in self.local_models_.items()},
            "lattice": {"inputs": [f"y_{self.y_names_[i]}" for i in self.lattice_.inputs],
                        "centers_per_output": [int(k) for k in self.lattice_.n],
                        "neurons": self.lattice_.n_neurons,
                        "width": self.lattice_.width},
            "region": {f"y_{n}": [float(self.y_center_[i] - self.y_scale_[i]),
                                  float(self.y_center_[i] + self.y_scale_[i])]
                       for i, n in enumerate(self.y_names_)},
            "weight_drift": {m: [float(d) for d in v] for m, v in self.drift_.items()},
            "learning": dict(self.learning_),
            "input_delays": {f"u_{n}": float(d) for n, d in
                             zip(self.u_names_, self.input_dynamics_.delay)},
            "input_lags": {f"u_{n}": float(g) for n, g in
                           zip(self.u_names_, self.input_dynamics_.lag)},
            "adaptive_drift": {m: float(d) for m, d in self.adaptive_drift_.items()},
            "notes": list(self.notes_),
            "parameters": _jsonable(self.params()),
        }

    def save(self, path, force=False):
        """Write the bank to an ``.npz`` file (no pickles)."""
        self._check_fitted()
        path = Path(path)
        if path.exists() and not force:
            raise FileExistsError(f"{path} exists; pass --force to replace it")
        meta = {"format": "fditk-observer-bank-1", "modes": self.modes_,
                "y_names": self.y_names_, "u_names": self.u_names_,
                "params": _jsonable(self.params()),
                "lattice": _jsonable(self.lattice_.to_dict()),
                "drift": self.drift_, "loo_peaks": self.loo_peaks_,
                "learning_used": self.learning_, "adaptive_drift": self.adaptive_drift_,
                "notes": self.notes_, "hypotheses": self.hypotheses_,
                "n_logs": {m: len(v) for m, v in self.local_models_.items()},
                "sources": {m: [lm.source for lm in v] for m, v in self.local_models_.items()}}
        arrays = {"y_center": self.y_center_, "y_scale": self.y_scale_,
                  "u_scale": self.u_scale_, "u_center": self.u_center_,
                  "input_delay": self.input_dynamics_.delay,
                  "input_lag": self.input_dynamics_.lag,
                  "correction_thresholds": getattr(self, "correction_thresholds_",
                                                   np.zeros(0)), "thresholds": self.thresholds_}
        for i, m in enumerate(self.modes_):
            arrays[f"W_{i}"] = self.weights_[m]
        buf = io.BytesIO()
        np.savez_compressed(buf, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8),
                            **arrays)
        return atomic_write(path, buf.getvalue())

    @classmethod
    def load(cls, path) -> "ObserverBank":
        path = Path(path)
        if not path.is_file():
            raise BankError(f"{path}: no such file; make one with `fditk bank learn`")
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(bytes(z["meta"]).decode())
                arrays = {k: z[k] for k in z.files if k != "meta"}
        except (OSError, ValueError, KeyError) as exc:
            raise BankError(f"{path}: not an fditk observer bank ({exc})") from None
        if meta.get("format") != "fditk-observer-bank-1":
            raise BankError(f"{path}: not an fditk observer bank (format "
                            f"{meta.get('format')!r})")
        prm = meta["params"]
        prm["average_window"] = tuple(prm["average_window"])
        bank = cls(**prm)
        bank.modes_ = meta["modes"]
        bank.y_names_ = meta["y_names"]
        bank.u_names_ = meta["u_names"]
        bank.lattice_ = RBFLattice.from_dict(meta["lattice"])
        bank.y_center_ = arrays["y_center"]
        bank.y_scale_ = arrays["y_scale"]
        bank.u_scale_ = arrays["u_scale"]
        bank.u_center_ = arrays["u_center"]
        m = len(meta["u_names"])
        bank.input_dynamics_ = InputDynamics(arrays.get("input_delay", np.zeros(m)),
                                             arrays.get("input_lag", np.zeros(m)))
        bank.thresholds_ = arrays["thresholds"]
        bank.weights_ = {m: arrays[f"W_{i}"] for i, m in enumerate(bank.modes_)}
        bank.drift_ = meta["drift"]
        bank.loo_peaks_ = meta["loo_peaks"]
        bank.learning_ = meta["learning_used"]
        bank.adaptive_drift_ = meta["adaptive_drift"]
        bank.notes_ = meta["notes"]
        bank.hypotheses_ = meta.get("hypotheses", [])
        bank.correction_thresholds_ = arrays.get("correction_thresholds", np.zeros(0))
        bank.local_models_ = {m: [None] * k for m, k in meta["n_logs"].items()}
        return bank


class OnlineBank:
    """Online FI: feed samples one by one, get the FI signals and the isolated mode.

    Same numbers as :meth:`ObserverBank.isolate` on the whole log (the same trailing
    trapezoidal window).  The step is the CasADi graph of
    :meth:`ObserverBank.casadi_step`, compiled to C and called through
    ``Function.buffer()``.

    Examples
    --------
    >>> online = bank.online()
    >>> for k in range(n):
    ...     signals, mode = online.step(t[k], y[k], u[k])
    """

    def __init__(self, bank: ObserverBank, backend="auto"):
        from fditk.codegen.build import compiled

        if getattr(bank, "hypotheses_", []):
            raise BankError("online bank: the sensor-fault hypotheses are evaluated by "
                            "ObserverBank.isolate on a log; build the bank without "
                            "sensor_faults for online stepping")
        self.bank = bank
        f = bank._generic_step()
        if backend != "vm":
            f = compiled([f], "fditk_bank_", warn=True)[0]
        self._f = f
        # weights of all modes side by side (column-major: W_k occupies columns k p..)
        self._W = np.asfortranarray(np.hstack([bank.weights_[mm] for mm in bank.modes_]))
        self._W_c = np.ascontiguousarray(self._W.T)   # CasADi reads column-major data
        self._sc = bank._scaling()
        p, m, K = len(bank.y_names_), len(bank.u_names_), len(bank.modes_)
        # CasADi is column-major: a (p x K) matrix is this (K, p) C-ordered array
        self._zb = np.zeros((K, p))
        self._yp = np.zeros(p)
        self._up = np.zeros(m)
        self._dt = np.zeros(1)
        self._y = np.zeros(p)
        self._zb_next = np.zeros((K, p))
        self._l1 = np.zeros(K)
        self._inputs = OnlineInputFilter(bank.input_dynamics_)
        self._buf, self._trigger = f.buffer()
        for i, a in enumerate((self._zb, self._yp, self._up, self._dt, self._y, self._W_c,
                               self._sc)):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate((self._zb_next, self._l1)):
            self._buf.set_res(i, memoryview(a))
        self.reset()

    def reset(self):
        """Forget the past (the next sample starts the observers at the measurement)."""
        self._t = None
        self._t0 = None
        self._ts = []
        self._cs = []
        self._l1_prev = None
        self._big_end = -np.inf
        self.mode = None
        if hasattr(self, "_inputs"):
            self._inputs.reset()

    def step(self, t, y, u):
        """Feed one sample; returns ``(signals (K,), mode or None)``."""
        b = self.bank
        t = float(t)
        if self._t is not None and not t > self._t:
            raise ValueError(f"online bank: t must increase, got {t} after {self._t}")
        self._y[:] = y
        u = self._inputs.step(t, u)
        if self._t is None:
            self._zb[:] = ((self._y - b.y_center_) / b.y_scale_)[None, :]
            self._yp[:] = y
            self._up[:] = u
            self._dt[0] = 0.0
            self._t0 = t
        else:
            self._dt[0] = t - self._t
            if t - self._t > b.T / 2:
                self._big_end = t
        self._trigger()
        self._zb[:] = self._zb_next
        self._yp[:] = y
        self._up[:] = u
        l1 = self._l1.copy()
        c = np.zeros_like(l1) if not self._cs else \
            self._cs[-1] + 0.5 * (l1 + self._l1_prev) * (t - self._t)
        self._l1_prev = l1
        self._ts.append(t)
        self._cs.append(c)
        tq = t - b.T
        # keep the last sample at or before t - T (needed to interpolate there)
        while len(self._ts) > 2 and self._ts[1] <= tq:
            self._ts.pop(0)
            self._cs.pop(0)
        self._t = t
        K = len(b.modes_)
        if t - self._t0 < b.T - 1e-9 or self._big_end > tq:
            sig = np.full(K, np.nan)
        else:
            ts, cs = self._ts, self._cs
            if tq <= ts[0]:
                c_at = cs[0]
            else:
                j = 0
                while j + 1 < len(ts) and ts[j + 1] < tq:
                    j += 1
                w = (tq - ts[j]) / (ts[j + 1] - ts[j])
                c_at = cs[j] + w * (cs[j + 1] - cs[j])
            sig = (c - c_at) / b.T
        below = np.isfinite(sig) & (sig <= b.thresholds_)
        k = int(b._decide(below[None, :])[0]) if t - self._t0 >= b.settle_ - 1e-9 else -1
        self.mode = b.modes_[k] if k >= 0 else None
        return sig, self.mode


def _jsonable(d):
    out = {}
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            v = v.tolist()
        elif isinstance(v, tuple):
            v = list(v)
        elif isinstance(v, (np.integer,)):
            v = int(v)
        elif isinstance(v, (np.floating,)):
            v = float(v)
        out[k] = v
    return out


def _progress(total, desc, enabled):
    if not enabled:
        return lambda k: None
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="log", leave=False)

    def update(k):
        if k is None:
            bar.close()
        else:
            bar.n = min(total, k)
            bar.refresh()
    return update


def fi_statistics(results, true_mode, t_fault):
    """FI outcome of test cases: rate, times and the failures.

    A case is correctly isolated when ``true_mode`` is the mode isolated at the end of
    the log, no other fault mode was isolated before (``nominal`` before the onset is
    fine), and the isolation starts after the fault; the FI time is ``t0 - t_c`` with
    ``t0`` the start of the final stretch.

    Parameters
    ----------
    results : list of IsolationResult
    true_mode : str or collection of str
        The mode (or the modes) that count as correct.
    t_fault : list of float

    Returns
    -------
    dict with ``n``, ``isolated``, ``early`` (a fault isolated before it happened),
    ``times`` (list), ``mean``, ``max``, ``sd``.
    """
    times, early, ok = [], 0, 0
    for res, tc in zip(results, t_fault):
        pre = res.isolated[res.t < tc]
        faults = [k for k, m in enumerate(res.modes) if m != "nominal"]
        if np.isin(pre, faults).any():
            early += 1
            continue
        mode, t0 = res.isolated_mode()
        ok_modes = {true_mode} if isinstance(true_mode, str) else set(true_mode)
        if mode in ok_modes and t0 is not None and t0 >= tc:
            ok += 1
            times.append(t0 - tc)
    times = np.array(times)
    return {"n": len(results), "isolated": ok, "early": early, "times": times.tolist(),
            "mean": float(times.mean()) if times.size else None,
            "max": float(times.max()) if times.size else None,
            "sd": float(times.std(ddof=1)) if times.size > 1 else None}
