"""The observer bank (estimator API): a bank of learned RBF fault-isolation observers
(Zhang et al., the soft-trunk paper).

For any plant with measured outputs ``y`` and inputs ``u``:

1. **learn** (:mod:`~fditk.bank.learning`) - for every fault mode ``k`` and each of its
   training logs, the adaptive RBF identifier (eq. 6) gives constant weights (eq. 7);
   the local models of a mode are merged by maximum neuron excitation (eq. 11) into one
   global model ``dy/dt = f^k(y) + g^k(y) u``;
2. **observe** (:mod:`~fditk.bank.observers`) - one observer per mode (eq. 12),
   ``dybar^k/dt = -a (ybar^k - y) + W1^k' S(y) + W2^k' S(y) u`` with ``a`` the
   observer gain (``observer_gain``), and the FI signals
   ``||e^k||_1(t) = 1/T int_{t-T}^t sum_i |e_i^k| / y_scale_i``, ``e^k = ybar^k - y``
   (each output normalised by its training half-range so the sum has no units);
3. **decide** (:mod:`~fditk.bank.decision`) - mode ``l`` is isolated when its FI signal
   alone is at or below its threshold ``rho^l`` (:mod:`~fditk.bank.thresholds`,
   leave-one-out); for a whole log, from the time ``t0`` after which it stays below
   (the paper's rule).  With a ``nominal`` mode in the bank, a fault is isolated only
   while the nominal observer is above its threshold.

Beyond the paper: the model class can be an output-error predictor from the input
history (:mod:`~fditk.bank.oe`), chosen by the training logs (:mod:`~fditk.bank.selection_cv`)
with the FI window (:mod:`~fditk.bank.tuning`), and a separability estimate
(:mod:`~fditk.bank.separability`) says which modes the outputs cannot tell apart.
For real pneumatic plants: the inputs can pass through an estimated
dead time and lag per input before the observers see them (:mod:`~fditk.bank.inputdyn`);
the constant weights come from batch least squares where the adaptive weights do not
settle; and sensor-fault hypotheses (:mod:`~fditk.bank.hypotheses`) sit beside the
learned modes.
"""
from __future__ import annotations

import copy

import numpy as np

from fditk.bank import learning as _learn
from fditk.bank.decision import decide, isolate_log
from fditk.bank.hypotheses import hypothesis_signals, make_hypotheses
from fditk.bank.inputdyn import InputDynamics
from fditk.bank.observers import bank_step
from fditk.bank.observers import fi_signals as _fi_signals
from fditk.bank.params import PARAMS, check_params
from fditk.bank.rbf import features_u, merge
from fditk.bank.result import IsolationResult, fi_statistics
from fditk.bank.thresholds import leave_one_out_thresholds
from fditk.errors import BankError, NotFittedError
from fditk.io.iolog import IOLog, read_io_log, read_training_dir

__all__ = ["ObserverBank", "BankError", "NotFittedError", "IOLog", "read_io_log",
           "read_training_dir", "IsolationResult", "fi_statistics"]

#: The FI window [s] the training logs' sampling is checked against with ``T="auto"``.
DEFAULT_T = 0.5


class ObserverBank:
    """A bank of learned FI observers, one per mode (scikit-learn's estimator contract:
    ``__init__`` stores the parameters, :meth:`fit` returns ``self``, the fitted
    attributes end in ``_`` and exist only after :meth:`fit`; asked before, they raise
    :class:`~fditk.errors.NotFittedError`, a :class:`BankError` and an
    ``AttributeError``).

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
    observer_gain : float, 1/s
        The observer gain ``a`` of eq. (6) and (12): the identifier's and the FI
        observers' error feedback (default 5).  Not the residual ``gain`` of
        :mod:`fditk.residuals`.
    gamma : float or (float, float)
        Learning rates ``Gamma_1`` (f) and ``Gamma_2`` (g), normalised units
        (default 10).
    sigma : float or (float, float)
        sigma-modification (default 1e-3).
    average_window : (float, float)
        Fractions of each training log over which the weights are averaged (eq. 7;
        default the second half, after the transient).
    T : float or "auto", s
        FI signal window.  ``"auto"`` (default, see Notes): the **self-tuning**: the
        window among 0.25, 0.5 and 1 s, the threshold rule (peak / robust) and margin
        (1.1, 1.2, 1.5) and, for the RBF form, the observer gain (0.5x, 1x, 2x
        ``observer_gain``) chosen by leave-logs-out isolation runs built from the
        training logs
        (:mod:`fditk.bank.tuning`: most runs correct, then fewest wrong early
        decisions, then shortest mean FI time, then the defaults); the values used are
        ``threshold_rule_``, ``threshold_margin_``, ``observer_gain_`` and every
        candidate's score is in ``tuning_``.  A number: that window, and the threshold
        rule, margin and gain as given.
    merge_rule : {"excitation", "mean", "first"}
        eq. (11) (default); the plain average; or one local model per mode (no merging).
    threshold_margin : float
        ``rho^k`` = margin x the largest leave-one-out FI signal (default 1.2).
    settle : float, s
        Start of each log left out of the thresholds (default ``T + 3 / observer_gain``).
    extrapolation : float
        Largest share of samples of an isolated log allowed outside the learned
        region before :meth:`isolate` refuses it (default 0.02).
    learning : {"auto", "adaptive", "batch"}
        ``"adaptive"``: the paper's identifier (6) and time averages (7).  ``"batch"``:
        the constant weights by regularised least squares on the observer's own
        equation (:func:`fditk.bank.identifier.learn_batch`).  ``"auto"`` (default): adaptive, and
        where its weights did not settle (median drift over the averaging window above
        ``drift_tol``) the batch estimate, with a note in ``notes_``.
    drift_tol : float
        Largest median relative weight drift accepted as settled (default 0.1).
    ridge : float
        Ridge factor of the batch estimate (default 1e-3).
    input_dynamics : "auto", "none", dict or InputDynamics
        Dead time and lag of each input: ``"auto"`` (default) estimates them from the
        training logs (:func:`fditk.bank.inputdyn.estimate_input_dynamics`; kept only when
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
        (:func:`fditk.bank.selection.select_inputs`), reported in ``notes_``.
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
        A tqdm progress bar while learning (default False; the CLI sets it).
    model_class : {"auto", "rbf", "oe"}
        The learned model: ``"rbf"`` the paper's ``dy/dt = f(y) + g(y) u`` on an RBF
        lattice; ``"oe"`` an output-error predictor of the outputs from the filtered,
        delayed inputs and their products (:mod:`fditk.bank.oe`; its filter, delays and
        degree chosen by leave-one-log-out prediction error); ``"auto"`` (default, see
        Notes): the class whose held-out training logs separate best
        (:mod:`fditk.bank.selection_cv`), reported in ``model_selection_``.  Options of
        the RBF form only (``sensor_faults``, ``n_centers``, a list of ``rbf_inputs``)
        make ``"auto"`` the RBF form.
    fi_signal : {"sum", "component"}
        ``"sum"`` (default): one FI signal per mode, the (noise-)normalised output errors
        summed, one threshold per mode; ``"component"``: the paper's per-output FI
        signals ``1/T int |e_i|`` with one threshold per mode and output
        (``component_thresholds_``), a mode below when every output is below its own.

    Attributes
    ----------
    T_ : float, s
        The FI window used (``T``, or the one chosen with ``T="auto"``).
    settle_ : float, s
        Start of each log left out of thresholds and decisions
        (:meth:`settle_time`: ``settle``, else ``T_ + 3 / gain_`` for the RBF class and
        the input history's warm-up plus ``T_`` for the output-error class).
    gain_ : float, 1/s
        The FI observers' gain used (reads ``observer_gain_``).
    modes_ : list of str
    y_names_, u_names_ : list of str
    y_center_, y_scale_ : (p,) arrays
        Output centre and half-range (the normalisation ``z = (y - y_center_) / y_scale_``).
    u_center_, u_scale_ : (m,) arrays
    lattice_ : RBFLattice
    input_dynamics_ : InputDynamics
    weights_ : dict ``{mode: (N (1 + m), p) array}``
    thresholds_ : (K + H,) array
    correction_thresholds_ : (H,) array
    hypotheses_ : list of dict
    y_resolution_ : (p,) array
        The outputs' measurement resolution over the training logs
        (:func:`fditk.bank.learning.output_resolution`): no threshold lies below
        ``threshold_margin x sum_i y_resolution_i / y_scale_i``
        (:mod:`~fditk.bank.thresholds`).
    model_class_ : {"rbf", "oe"}
    model_selection_ : dict or None
        The candidates' separability scores and why one was chosen (``"auto"``).
    separability_ : dict
        The pairwise mode confusion estimate on held-out training logs
        (:func:`fditk.bank.separability.separability`); its warnings are in ``notes_``.
    tuning_ : dict or None
        The self-tuning's candidates and their leave-logs-out isolation runs, the choice,
        the criterion, the defaults kept on ties and the seconds taken (``T="auto"``).
    threshold_rule_, threshold_margin_ : str, float
        The threshold rule and margin used (tuned with ``T="auto"``, else the parameters).
    observer_gain_ : float, 1/s
        The FI observers' gain used (tuned for the RBF form with ``T="auto"``; the
        identifier learns with ``observer_gain``); :attr:`gain_` reads it.
    oe_spec_, error_scale_ : the output-error class's features and noise per output
        (None for the RBF form)
    component_thresholds_ : (K, p) array (``fi_signal="component"``; else None)
    local_models_, learning_, adaptive_drift_, drift_, loo_peaks_, notes_

    Notes
    -----
    **Why the defaults search** (``model_class="auto"``, ``T="auto"``).  The paper's
    method alone (the RBF form), and the plain per-mode ridge model of the input history
    alone (``"oe"``), each with one fixed window and threshold (``T=0.5``,
    ``threshold_rule="peak"``, ``threshold_margin=1.2``, ``observer_gain=5``) and no
    search, fall short of Table I of the paper on one of the two soft plants
    (``benchmarks/bench_bank.py``: 20 training logs of 30 s per mode, 40 cases per
    fault; FI rate (wrong early decisions) for faults 1-4; Table I: 40/40, 40/40,
    36/40, 39/40 at 3.44, 3.34, 4.78, 1.28 s):

    * ``model_class="oe"`` on the plain trunk, the paper's four modes: 1/40 (39),
      4/40 (36), 2/40 (38), 2/40 (38); with a nominal mode 39/40, 31/40, 40/40, 34/40;
    * ``model_class="rbf"`` (the paper's method) on the 3D arm, with a nominal mode:
      0/40 on every fault (held-out separability 0 %), where on the plain trunk it
      isolates 40/40 of every fault in both setups (1.45, 1.22, 2.19, 0.67 s);
    * the class chosen (it takes ``"oe"`` on the arm) at the fixed window, on the arm,
      the paper's four modes: 39/40 (1), 39/40 (1), 39/40 (1), 38/40 (2); at
      ``T=0.25``: 36/40 (4), 36/40 (4), 35/40 (5), 35/40 (5).

    With both searches (the defaults) every fault of the plain trunk, the lagged trunk
    and the arm is isolated in 40/40 cases with no wrong early decision, in both setups
    (``docs/bank.md``).  On the arm, which the defaults were not tuned on, the actuator
    faults 1-3 take 1.50, 1.06, 0.82 s on average (1.13 s over the three; the paper's
    four modes 1.67, 1.46, 0.98 s, 1.37 s), against 1.59, 1.17, 0.94 s (1.23 s) for the
    plain ridge model at the fixed window.  Give ``model_class`` and a number ``T`` to
    search nothing.
    """

    def __init__(self, *, n_centers=None, max_neurons=300, width=1.0, region_margin=0.1,
                 observer_gain=5.0, gamma=10.0, sigma=1e-3, average_window=(0.5, 1.0), T="auto",
                 merge_rule="excitation", threshold_margin=1.2, settle=None,
                 extrapolation=0.02, learning="auto", drift_tol=0.1, ridge=1e-3,
                 input_dynamics="auto", sensor_faults=None, sensor_groups=None,
                 threshold_rule="peak", rbf_inputs="auto", backend="auto", progress=False,
                 model_class="auto", fi_signal="sum"):
        self.n_centers = n_centers
        self.max_neurons = max_neurons
        self.width = width
        self.region_margin = region_margin
        self.observer_gain = observer_gain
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
        self.model_class = model_class
        self.fi_signal = fi_signal

    def __getattr__(self, name):
        # only reached when normal lookup fails: a fitted attribute asked before fit
        if name.endswith("_") and not name.startswith("__"):
            raise NotFittedError(
                f"ObserverBank.{name} is a fitted attribute: it exists only after fit(); "
                "call bank.fit(logs_by_mode) (or ObserverBank.load(path)) first")
        raise AttributeError(f"'ObserverBank' object has no attribute {name!r}")

    @property
    def gain_(self) -> float:
        """The FI observers' gain used [1/s]: :attr:`observer_gain_` (the parameter
        ``observer_gain``, or the one chosen on the training logs with ``T="auto"``).  The
        identifier learns with ``observer_gain``."""
        return float(self.observer_gain_)

    @property
    def hypothesis_names_(self) -> list:
        return [h["name"] for h in self.hypotheses_]

    def settle_time(self, T=None, gain=None) -> float:
        """Start of each log [s] left out of thresholds and decisions for the FI window
        ``T`` [s] and observer gain ``gain`` [1/s] (default the fitted :attr:`T_` and
        :attr:`gain_`): ``settle`` when given, else ``T + 3 / gain`` for the RBF class
        and the input history's warm-up plus ``T`` for the output-error class."""
        T = self.T_ if T is None else float(T)
        if self.settle is not None:
            return float(self.settle)
        if self.model_class_ == "oe":
            return self.oe_spec_.warmup + T
        return T + 3.0 / (self.gain_ if gain is None else float(gain))

    def params(self) -> dict:
        """The constructor's parameters (``input_dynamics`` as a name or a dict)."""
        dyn = self.input_dynamics
        return {k: getattr(self, k) for k in PARAMS} | {
            "input_dynamics": dyn if isinstance(dyn, str) else dyn.to_dict()
            if isinstance(dyn, InputDynamics) else dict(dyn)}

    # -- fitting --------------------------------------------------------------------------
    def fit(self, logs_by_mode) -> "ObserverBank":
        """Learn one global model per mode and the thresholds.

        The helpers (:mod:`~fditk.bank.learning`, :mod:`~fditk.bank.oe`,
        :mod:`~fditk.bank.thresholds`, :mod:`~fditk.bank.tuning`,
        :mod:`~fditk.bank.selection_cv`, :mod:`~fditk.bank.separability`) are functions
        that return values; ``fit`` assigns them as the fitted attributes (trailing
        underscore), which exist only after it.  A second ``fit`` starts afresh.

        Parameters
        ----------
        logs_by_mode : dict
            ``{mode: [IOLog, ...]}`` (e.g. from :func:`read_training_dir`), at least 2
            logs per mode, every log with the same ``y``/``u`` columns.

        Returns
        -------
        self

        Raises
        ------
        BankError
            A parameter out of its range (:func:`fditk.bank.params.check_params`), a bad
            training log, a mode none of whose logs moves an output, or an input that
            never moves (:func:`fditk.bank.learning.check_excitation`).
        """
        check_params(self)
        for name in [k for k in vars(self) if k.endswith("_")]:
            delattr(self, name)                 # a refit starts afresh
        # with T="auto" the logs must carry DEFAULT_T; the tuning drops the candidates a
        # log's sampling cannot span
        ref = _learn.check_training_logs(logs_by_mode,
                                         DEFAULT_T if self.T == "auto" else float(self.T))
        modes, y_names = list(logs_by_mode), list(ref.y_names)
        # sensor hypotheses checked before the (long) learning
        hypotheses = make_hypotheses(self.sensor_faults, self.sensor_groups, modes, y_names)
        y_center, y_scale, u_center, u_scale = _learn.normalisation(logs_by_mode, y_names)
        y_resolution, notes = _learn.check_excitation(logs_by_mode, y_names,
                                                      list(ref.u_names))
        notes = list(notes)
        if "nominal" not in logs_by_mode and len(logs_by_mode) > 1:
            notes.append(
                "no 'nominal' mode (the paper's setup): a fault is isolated when its model "
                "alone is below its threshold; fault-free stretches are explained by none of "
                "the models, and a fault model close to fault-free behaviour (a small sensor "
                "offset) can be isolated on them: a 'nominal' folder of fault-free logs gates "
                "the decisions")
        cls = self.model_class
        rbf_only = [name for name, given in (
            ("sensor_faults", bool(hypotheses)), ("n_centers", self.n_centers is not None),
            ("rbf_inputs", self.rbf_inputs not in (None, "auto"))) if given]
        if cls == "auto" and rbf_only:
            # options of the RBF form only (the sensor hypotheses correct its state)
            cls = "rbf"
            notes.append(f"model class: rbf ({', '.join(rbf_only)} given: options of "
                         "the RBF form)")
        common = {"modes_": modes, "y_names_": y_names, "u_names_": list(ref.u_names),
                  "hypotheses_": hypotheses, "y_center_": y_center, "y_scale_": y_scale,
                  "u_center_": u_center, "u_scale_": u_scale, "y_resolution_": y_resolution,
                  "notes_": notes, "model_selection_": None}
        if cls == "auto":
            from fditk.bank import selection_cv

            fitted = {}
            for c in selection_cv.ORDER:
                fitted[c] = self._fit_class(c, logs_by_mode, common)
                if selection_cv.nothing_to_gain(c, fitted[c]["separability_"],
                                                fitted[c]["tuning_"], fitted[c]["T_"]):
                    break
            best, selection = selection_cv.choose_class(
                {c: f["separability_"] for c, f in fitted.items()})
            state = dict(fitted[best], model_selection_=selection)
        else:
            state = self._fit_class(cls, logs_by_mode, common)
        state["notes_"] = state["notes_"] + state["separability_"]["warnings"]
        return self._restore(state)

    def _restore(self, state) -> "ObserverBank":
        """Assign the fitted attributes ``state`` ``{name_: value}`` (of :meth:`fit`, or of
        a bank file: :func:`fditk.bank.persistence.fitted_state`) and ``settle_``."""
        for name, value in state.items():
            setattr(self, name, value)
        self.settle_ = self.settle_time()
        return self

    def _fit_class(self, cls, logs_by_mode, common) -> dict:
        """The fitted attributes of model class ``cls`` (``"rbf"`` or ``"oe"``) on top of
        ``common`` (modes, columns, normalisation): learned on a scratch copy of the bank
        (the helpers read a bank), returned as ``{name_: value}``; ``self`` is unchanged."""
        from fditk.bank.separability import separability

        b = copy.copy(self)
        b.__dict__ = {k: v for k, v in vars(self).items() if not k.endswith("_")}
        for name, value in common.items():
            setattr(b, name, copy.copy(value))
        b.model_class_ = cls
        b.oe_spec_ = b.oe_equations_ = b.error_scale_ = None
        b.oe_scores_ = []
        if cls == "rbf":
            sel, note = _learn.choose_rbf_inputs(b, logs_by_mode)
            b.notes_ += [note] if note else []
            b.lattice_ = _learn.make_lattice(sel, self.n_centers, self.max_neurons,
                                             self.width, self.region_margin)
            b.input_dynamics_ = _learn.resolve_input_dynamics(b, logs_by_mode)
            (b.local_models_, b.learning_, b.adaptive_drift_,
             notes) = _learn.learn_modes(b, logs_by_mode)
            b.notes_ += notes
            b.weights_ = {mode: merge(b.local_models_[mode], rule=self.merge_rule)[0]
                          for mode in b.modes_}
        else:
            from fditk.bank import oe
            from fditk.bank.rbf import LocalModel

            b.lattice_ = None
            # the features carry the input history: no separate dead time and lag unless
            # given
            b.input_dynamics_ = (InputDynamics.none(len(b.u_names_))
                                 if self.input_dynamics == "auto"
                                 else _learn.resolve_input_dynamics(b, logs_by_mode))
            (b.oe_spec_, b.oe_scores_, b.oe_equations_, b.weights_,
             b.error_scale_) = oe.fit_oe(b, logs_by_mode)
            b.local_models_ = {m: [LocalModel(None, None, float("nan"), lg.path)
                                   for lg in logs] for m, logs in logs_by_mode.items()}
            b.learning_ = {m: "ridge" for m in b.modes_}
            b.adaptive_drift_ = {}
        b.drift_ = {m: [lm.drift for lm in v] for m, v in b.local_models_.items()}
        if self.T == "auto":
            from fditk.bank.tuning import tuned

            found = tuned(b, logs_by_mode)
        else:
            T, gain = float(self.T), float(self.observer_gain)
            thr = leave_one_out_thresholds(b, logs_by_mode, self.threshold_rule,
                                           self.threshold_margin, T=T, gain=gain)
            found = {"T_": T, "observer_gain_": gain, "threshold_rule_": self.threshold_rule,
                     "threshold_margin_": float(self.threshold_margin),
                     "thresholds_": thr[0], "correction_thresholds_": thr[1],
                     "loo_peaks_": thr[2], "component_thresholds_": thr[3],
                     "tuning_": None}
        for name, value in found.items():
            setattr(b, name, value)
        b.settle_ = b.settle_time()
        b.separability_ = separability(b, logs_by_mode)
        return {k: v for k, v in vars(b).items() if k.endswith("_")}

    def held_out_weights(self, mode, j):
        """The weights of ``mode`` learned without its training log ``j`` (for the
        leave-one-out thresholds and the separability estimate)."""
        if self.model_class_ == "oe":
            from fditk.bank.oe import held_out_weights

            return held_out_weights(self, mode, j)
        from fditk.bank.thresholds import _held_out_weights

        return _held_out_weights(self.local_models_[mode], j, self.merge_rule)

    def _check_fitted(self):
        if "weights_" not in vars(self):
            raise NotFittedError("ObserverBank: not fitted; call fit(logs_by_mode) (or "
                                 "ObserverBank.load(path)) first")

    # -- coordinates ----------------------------------------------------------------------
    def normalized_outputs(self, y) -> np.ndarray:
        """``z = (y - y_center_) / y_scale_``, ``(n, p)``, no units."""
        return (np.asarray(y, float) - self.y_center_) / self.y_scale_

    def normalized_inputs(self, u) -> np.ndarray:
        """``v = (u - u_center_) / u_scale_``, ``(n, m)``, no units."""
        return (np.asarray(u, float) - self.u_center_) / self.u_scale_

    def effective_inputs(self, log: IOLog) -> np.ndarray:
        """The inputs the observers see, ``(n, m)``: the commands through the input
        dynamics (dead time and lag per input)."""
        dyn = self.input_dynamics_
        if dyn.is_identity:
            return log.u
        return dyn.apply(log.t, log.u)

    def scaling(self) -> np.ndarray:
        """The ``scaling`` input of :func:`fditk.bank.observers.generic_step`: y centre,
        y scale, u centre, u scale, ``(2 p + 2 m,)``."""
        return np.concatenate([self.y_center_, self.y_scale_, self.u_center_,
                               self.u_scale_]).astype(float)

    # -- observers ------------------------------------------------------------------------
    def model_derivative(self, y, u, mode) -> np.ndarray:
        """The learned ``f^k(y) + g^k(y) u`` of ``mode`` in physical units, ``(n, p)``
        (units of ``y`` per second)."""
        self._check_fitted()
        Z = self.normalized_outputs(np.atleast_2d(y))
        V = self.normalized_inputs(np.atleast_2d(u))
        Phi = features_u(self.lattice_.features(Z), V)
        return (Phi @ self.weights_[mode]) * self.y_scale_

    def observer_signals(self, t, y, u, weights, raw=False, *, T=None, gain=None,
                         component_thresholds=None):
        """FI signals of observers with ``weights`` (list of K arrays, the bank's modes
        in order) on ``t`` (n,) [s], ``y`` (n, p), effective inputs ``u`` (n, m):
        ``(signals (n, K), valid (n,), errors (n, K, p))`` (see
        :func:`fditk.bank.observers.fi_signals`; for the output-error class
        :func:`fditk.bank.oe.oe_signals`).

        With ``fi_signal="component"`` (the paper's per-component signals) the signal of a
        mode is ``max_i s_i^k / rho_i^k``, each output's own FI signal
        ``1/T int |e_i^k|`` over its own threshold (so the mode's threshold is 1);
        ``raw=True`` gives the per-output signals ``(n, K, p)`` instead (for the
        thresholds).

        ``T`` [s], ``gain`` [1/s] and ``component_thresholds`` (K, p) default to the fitted
        :attr:`T_`, :attr:`gain_` and :attr:`component_thresholds_`; the thresholds and
        the self-tuning give them for the candidates they try."""
        T = self.T_ if T is None else float(T)
        if self.model_class_ == "oe":
            from fditk.bank.oe import oe_signals

            sig, valid, e = oe_signals(self, t, y, u, weights, T)
        else:
            sig, valid, e = _fi_signals(t, self.normalized_outputs(y),
                                        self.normalized_inputs(u), self.lattice_, weights,
                                        self.gain_ if gain is None else float(gain), T)
        if self.fi_signal != "component":
            return sig, valid, e
        from fditk.bank.observers import moving_average

        n, K, p = e.shape
        comp = moving_average(np.asarray(t, float), np.abs(e).reshape(n, -1), T)[0]
        comp = comp.reshape(n, K, p)
        comp[~valid] = np.nan
        if raw:
            return comp, valid, e
        thr = np.asarray(self.component_thresholds_ if component_thresholds is None
                         else component_thresholds, float)[:K]
        return np.max(comp / thr[None], axis=2), valid, e

    def hypothesis_signals(self, t, y, u, W, *, T=None, gain=None):
        """FI signals ``(n, H)`` and correction sizes ``(n, H)`` of the sensor hypotheses
        with nominal weights ``W`` (see :func:`fditk.bank.hypotheses.hypothesis_signals`);
        ``T``, ``gain`` as in :meth:`observer_signals`."""
        return hypothesis_signals(np.asarray(t, float), y, self.normalized_outputs(y),
                                  self.normalized_inputs(u), W, self.lattice_,
                                  self.hypotheses_, self.y_scale_,
                                  self.gain_ if gain is None else float(gain),
                                  self.T_ if T is None else float(T))

    def fi_signals(self, log: IOLog, modes=None):
        """``(signals (n, K), valid (n,))`` of the bank's observers on ``log``."""
        self._check_fitted()
        modes = self.modes_ if modes is None else list(modes)
        sig, valid, _ = self.observer_signals(log.t, log.y, self.effective_inputs(log),
                                              [self.weights_[m] for m in modes])
        return sig, valid

    def decide(self, below, ratio=None) -> np.ndarray:
        """Isolated index per row of ``below`` (n, K + H) by the rule of :meth:`isolate`
        (:func:`fditk.bank.decision.decide`); ``ratio`` (signal / threshold) breaks ties
        between hypotheses on the same channels."""
        return decide(below, self.modes_, self.hypotheses_, ratio)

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

        Raises
        ------
        BankError
            Columns other than the bank's, a bad log, or an output outside the learned
            region in more than ``extrapolation`` of the samples.
        """
        self._check_fitted()
        return isolate_log(self, log)

    # -- symbolic / online ----------------------------------------------------------------
    def casadi_step(self, modes=None):
        """The bank's observers (12) over one sample interval as a CasADi function.

        ``bank_step(zbar[p x K], y_prev[p], u_prev[m], dt, y[p]) -> (zbar_next[p x K],
        l1[K])``: the observers are carried from the previous sample (held ``y_prev``,
        ``u_prev``) over ``dt`` [s] and compared with the new sample ``y``,
        ``l1_k = sum_i |zbar_i^k - z_i|`` (normalised coordinates; ``dt = 0`` only
        compares).  :class:`~fditk.bank.online.OnlineBank` code-generates it.
        """
        self._check_fitted()
        return bank_step(self, modes)

    def online(self, backend="auto"):
        """A one-sample-at-a-time isolator (:class:`~fditk.bank.online.OnlineBank`;
        generated C where a compiler exists)."""
        from fditk.bank.online import OnlineBank

        self._check_fitted()
        return OnlineBank(self, backend=backend)

    # -- reporting and persistence --------------------------------------------------------
    def to_dict(self) -> dict:
        """What was learned (the JSON of ``fditk bank learn``; strict: NaN as None)."""
        from fditk.bank.describe import bank_to_dict

        self._check_fitted()
        return bank_to_dict(self)

    def summary(self) -> str:
        """What was learned, as ``fditk bank learn`` prints it."""
        from fditk.bank.describe import bank_summary

        self._check_fitted()
        return bank_summary(self)

    def describe(self, source="") -> str:
        """One sentence on the bank (``source``, modes, window, observer gain) for reports."""
        name = f"Observer bank {source}" if source else "Observer bank"
        cls = {"rbf": "RBF form dy/dt = f(y) + g(y) u",
               "oe": "output-error predictor from the input history"}.get(
            getattr(self, "model_class_", "rbf"), "")
        return (f"{name}; {cls}; modes {', '.join(self.modes_)}; FI window T = {self.T_:g} s; "
                f"observer gain a = {self.gain_:g} 1/s.")

    def save(self, path, force=False):
        """Write the bank to an ``.npz`` file (no pickles); returns the path.  An existing
        file is replaced only with ``force=True``."""
        from fditk.bank.persistence import save_bank

        self._check_fitted()
        return save_bank(self, path, force=force)

    @classmethod
    def load(cls, path) -> "ObserverBank":
        """The bank saved by :meth:`save` at ``path``."""
        from fditk.bank.persistence import load_bank

        return load_bank(cls, path)
