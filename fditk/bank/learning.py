"""Learning the bank: training-log checks, normalisation, the RBF lattice, the input
dynamics, one local model per log (adaptive identifier, eq. 6-7, or batch least squares)
and the learned region.

The local models of a mode are merged by maximum neuron excitation (eq. 11,
:func:`fditk.bank.rbf.merge`).  ``learning="auto"`` uses the adaptive weights, and where
they do not settle (median drift over the averaging window above ``drift_tol``) the
batch estimate, with a note.
"""
from __future__ import annotations

import numpy as np

from fditk.bank.identifier import learn_batch, learn_local
from fditk.bank.inputdyn import InputDynamics, estimate_input_dynamics
from fditk.bank.rbf import RBFLattice
from fditk.bank.selection import select_inputs
from fditk.errors import BankError
from fditk.io.iolog import check_io_log, check_same_columns

__all__ = ["check_sampling", "check_training_logs", "normalisation", "output_resolution", "check_excitation",
           "choose_rbf_inputs", "make_lattice",
           "resolve_input_dynamics", "learn_modes", "check_in_region", "progress_bar"]


def check_sampling(log, T, what="the log") -> None:
    """Refuse a log whose median sample interval exceeds ``T / 2`` [s]: the FI window
    ``T`` must span at least 2 samples.  A median step of a second or more on a plant the
    bank observes usually means a clock in milliseconds, and the message says so."""
    med = float(np.median(np.diff(log.t)))
    if med > T / 2:
        hint = (" (a median step of a second or more: if t is in milliseconds, divide it "
                "by 1000)") if med >= 1.0 else ""
        raise BankError(f"{log.path or what}: sample interval {med:.4g} s; the FI window "
                        f"T={T} s must span at least 2 samples (raise T, or record faster)"
                        + hint, parameter="T")


def check_training_logs(logs_by_mode, T):
    """Every mode has at least 2 valid logs with the columns of the first, sampled
    finely enough for the FI window ``T`` [s]; returns the first log."""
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
            check_io_log(lg, f"mode {mode!r} log {j}")
            check_sampling(lg, T, f"mode {mode!r} log {j}")
            ref = lg if ref is None else ref
            check_same_columns(lg, ref, f"mode {mode!r} log {j}")
    return ref


def normalisation(logs_by_mode, y_names):
    """``(y_center, y_scale, u_center, u_scale)``: centre and half-range of every output
    and input over all training logs (an input that never moves gets scale 1)."""
    allY = np.vstack([lg.y for logs in logs_by_mode.values() for lg in logs])
    allU = np.vstack([lg.u for logs in logs_by_mode.values() for lg in logs])
    lo, hi = allY.min(0), allY.max(0)
    flat = np.flatnonzero(hi - lo <= 1e-12 * np.maximum(1.0, np.abs(hi)))
    if flat.size:
        raise BankError(f"output column 'y_{y_names[flat[0]]}' is constant in every "
                        "training log; it carries no dynamics: drop it")
    ulo, uhi = allU.min(0), allU.max(0)
    # centred inputs: the same model class (f absorbs g u_center) with [1; v] far less
    # collinear, so the identifier's weights settle
    return (0.5 * (lo + hi), 0.5 * (hi - lo), 0.5 * (ulo + uhi),
            np.where(uhi > ulo, 0.5 * (uhi - ulo), 1.0))


#: Relative precision below which a recorded value is not resolved: 1e-9 of the largest
#: magnitude of the column (a 30-bit sensor; finer than any real one, and coarser than
#: the rounding of logs written with 10 significant digits).
RELATIVE_RESOLUTION = 1e-9


def output_resolution(logs) -> np.ndarray:
    """The measurement resolution of every output over ``logs`` (IOLogs), ``(p,)``.

    ``res_i = max(q_i, 1e-9 max |y_i|)``: ``q_i`` is the smallest nonzero change between
    consecutive samples (a quantised sensor's step; tiny for unquantised data), and
    :data:`RELATIVE_RESOLUTION` of the column's magnitude bounds it below (the precision
    at which the values are recorded).  Differences smaller than ``res_i`` are not
    measurements.
    """
    Y = [np.asarray(lg.y, float) for lg in logs]
    mag = np.max([np.max(np.abs(y), axis=0) for y in Y], axis=0)
    q = np.full(mag.shape, np.inf)
    for y in Y:
        d = np.abs(np.diff(y, axis=0))
        d[d == 0] = np.inf
        q = np.minimum(q, d.min(axis=0))
    q[~np.isfinite(q)] = 0.0
    return np.maximum(q, RELATIVE_RESOLUTION * np.maximum(mag, np.finfo(float).tiny))


def check_excitation(logs_by_mode, y_names, u_names):
    """Refuse training data that cannot teach the bank anything; name what is unexcited.

    * A mode none of whose training logs has an output that varies by more than one
      resolution step (:func:`output_resolution`) is refused: its observer would track a
      constant exactly, its leave-one-out FI signal would be rounding error (a threshold
      of ~1e-15) and any measured motion would "isolate" against it.
    * An input that does not move in any training log is refused: the bank cannot learn
      how it acts (``g``), so its models would be wrong as soon as it moves.
    * An input that does not move in the logs of one mode gives a note: that mode's
      model holds only at that input's value.

    Returns
    -------
    res : (p,) array
        The outputs' resolution over all training logs.
    notes : list of str

    Raises
    ------
    BankError
    """
    every = [lg for logs in logs_by_mode.values() for lg in logs]
    res = output_resolution(every)
    for mode, logs in logs_by_mode.items():
        ranges = np.array([np.ptp(np.asarray(lg.y, float), axis=0) for lg in logs])
        if not np.any(ranges > res):
            worst = np.max(ranges, axis=0)
            raise BankError(
                f"ObserverBank.fit: mode {mode!r}: no output varies in any of its "
                f"{len(logs)} training logs (largest ranges " +
                ", ".join(f"y_{n} {r:.3g}" for n, r in zip(y_names, worst)) +
                " <= their resolution " + ", ".join(f"{r:.3g}" for r in res) +
                "); a bank learns a mode from its dynamics, and constant outputs give it "
                "none (its threshold would be rounding error): record training runs in "
                "which the outputs move, or drop the mode's folder")
    allU = np.vstack([np.asarray(lg.u, float) for lg in every])
    ulo, uhi = allU.min(0), allU.max(0)
    flat = np.flatnonzero(uhi - ulo <= RELATIVE_RESOLUTION * np.maximum(1.0, np.abs(uhi)))
    if flat.size:
        j = flat[0]
        raise BankError(f"ObserverBank.fit: input column 'u_{u_names[j]}' does not move "
                        f"in any training log (always {uhi[j]:.6g}); the bank cannot learn "
                        "how it acts on the outputs: record training runs that excite it, "
                        "or drop the column")
    notes = []
    for mode, logs in logs_by_mode.items():
        U = np.vstack([np.asarray(lg.u, float) for lg in logs])
        for j in np.flatnonzero(np.ptp(U, axis=0) <= RELATIVE_RESOLUTION *
                                np.maximum(1.0, np.abs(U).max(axis=0))):
            notes.append(f"mode {mode!r}: input 'u_{u_names[j]}' does not move in its "
                         f"training logs (always {U[0, j]:.6g}); its model holds only there")
    return res, notes


def choose_rbf_inputs(bank, logs_by_mode):
    """``(indices of the outputs the lattice reads, note or None)`` by ``bank.rbf_inputs``."""
    p = len(bank.y_names_)
    spec = bank.rbf_inputs
    if spec is None or spec == "auto":
        max_dims = int(np.floor(np.log(max(bank.max_neurons, 1)) / np.log(3) + 1e-9))
        if p <= max_dims:
            return list(range(p)), None
        logs = logs_by_mode.get("nominal") or [lg for v in logs_by_mode.values() for lg in v]
        chosen, hist = select_inputs(logs[:6], bank.normalized_outputs,
                                     bank.normalized_inputs, max_dims=max_dims)
        if not chosen:
            chosen = [int(np.argmax(bank.y_scale_))]
        return chosen, (
            f"{p} outputs but a lattice of at least 3 centres on more than {max_dims} "
            f"exceeds max_neurons={bank.max_neurons}: the RBFs read "
            f"{['y_' + bank.y_names_[i] for i in chosen]} (chosen by held-out fit; "
            "misfit " + " -> ".join(f"{h:.3g}" for h in hist) + ")")
    names = [str(x)[2:] if str(x).startswith("y_") else str(x) for x in spec]
    bad = [x for x in names if x not in bank.y_names_]
    if bad or not names:
        raise BankError(f"ObserverBank: rbf_inputs={spec!r} names outputs {bad} the logs "
                        f"do not have (outputs {bank.y_names_})")
    return [bank.y_names_.index(x) for x in names], None


def make_lattice(sel, n_centers, max_neurons, width, region_margin) -> RBFLattice:
    """The lattice on the normalised region ``[-(1 + 2 margin), 1 + 2 margin]`` of the
    outputs ``sel``: ``n_centers`` per input, or the most within ``max_neurons``
    (between 2 and 9 per input)."""
    d = len(sel)
    if n_centers is None:
        n = int(np.clip(np.floor(max_neurons ** (1.0 / max(d, 1)) + 1e-9), 2, 9))
        if n ** d > max(max_neurons, 2 ** d) or (n == 2 and 2 ** d > 20000):
            raise BankError(f"{d} lattice inputs: even 2 centres each make {2 ** d} "
                            f"neurons (max_neurons={max_neurons}); choose fewer "
                            "rbf_inputs or raise max_neurons", parameter="max_neurons")
        n = [n] * d
    else:
        n = np.atleast_1d(np.asarray(n_centers, int))
        if n.size not in (1, d) or np.any(n < 2):
            raise BankError(f"ObserverBank: n_centers={n_centers!r} must be one "
                            f"count >= 2 or {d} of them (one per lattice input)",
                            parameter="n_centers")
        n = list(np.broadcast_to(n, (d,)))
    ext = 1.0 + 2 * region_margin
    return RBFLattice(-ext * np.ones(d), ext * np.ones(d), n, width, inputs=sel)


def resolve_input_dynamics(bank, logs_by_mode) -> InputDynamics:
    """``bank.input_dynamics`` as an :class:`InputDynamics` (estimated for ``"auto"``)."""
    m = len(bank.u_names_)
    spec = bank.input_dynamics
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
                        "or {'delay': [...], 'lag': [...]}", parameter="input_dynamics")
    state = {}

    def prog(k, tot):
        if "bar" not in state:
            state["bar"] = progress_bar(tot, "input dynamics", True, unit="fit")
        state["bar"](k)
    dyn = estimate_input_dynamics(
        logs_by_mode, bank.normalized_outputs, bank.normalized_inputs,
        inputs=list(bank.lattice_.inputs), progress=prog if bank.progress else None)
    if "bar" in state:
        state["bar"](None)
    return dyn


def _pair(v):
    v = np.atleast_1d(np.asarray(v, float))
    return (float(v[0]), float(v[-1]))


def learn_modes(bank, logs_by_mode):
    """One local model per training log, by ``bank.learning``.

    Returns
    -------
    local_models : dict ``{mode: [LocalModel, ...]}`` (``source`` = the log's path)
    learning : dict ``{mode: "adaptive" or "batch"}`` (what was used)
    adaptive_drift : dict ``{mode: median drift}`` (modes learned adaptively first)
    notes : list of str
    """
    gamma, sigma = _pair(bank.gamma), _pair(bank.sigma)
    a = bank.observer_gain
    total = sum(len(v) for v in logs_by_mode.values())
    bar = progress_bar(total, "learning", bank.progress)
    done = 0
    local_models, learning, adaptive_drift, notes = {}, {}, {}, []
    for mode, logs in logs_by_mode.items():
        data = [(lg.t, bank.normalized_outputs(lg.y),
                 bank.normalized_inputs(bank.effective_inputs(lg))) for lg in logs]

        def prog(k, tot, base=done):
            bar(base + k)
        how = "batch" if bank.learning == "batch" else "adaptive"
        if how == "adaptive":
            models = learn_local(bank.lattice_, data, a=a, gamma=gamma, sigma=sigma,
                                 window=bank.average_window, backend=bank.backend,
                                 progress=prog)
            drift = float(np.nanmedian([lm.drift for lm in models]))
            adaptive_drift[mode] = drift
            if bank.learning == "auto" and not drift <= bank.drift_tol:
                how = "batch"
        if how == "batch":
            models = learn_batch(bank.lattice_, data, a=a, ridge=bank.ridge,
                                 progress=prog if bank.learning == "batch" else None)
        for lm, lg in zip(models, logs):
            lm.source = lg.path
        local_models[mode] = models
        learning[mode] = how
        done += len(logs)
    bar(None)
    if bank.learning == "auto":
        from fditk.bank.describe import learning_line

        notes.append("learning: " + learning_line(learning, adaptive_drift, bank.learning,
                                                  bank.drift_tol))
    return local_models, learning, adaptive_drift, notes


def check_in_region(bank, log) -> None:
    """Raise :class:`BankError` when an output of ``log`` leaves the learned region
    (the lattice's) in more than ``bank.extrapolation`` of the samples."""
    Z = bank.normalized_outputs(log.y)
    lim = 1.0 + 2 * bank.region_margin
    frac = (np.abs(Z) > lim).mean(axis=0)
    bad = np.flatnonzero(frac > bank.extrapolation)
    if bad.size:
        i = bad[0]
        lo = bank.y_center_[i] - lim * bank.y_scale_[i]
        hi = bank.y_center_[i] + lim * bank.y_scale_[i]
        raise BankError(
            f"{log.path or 'the log'}: column 'y_{bank.y_names_[i]}' leaves the learned "
            f"region [{lo:.6g}, {hi:.6g}] in {100 * frac[i]:.1f} % of the samples (range "
            f"{log.y[:, i].min():.6g} .. {log.y[:, i].max():.6g}); the models are not "
            "valid there: learn with training logs that cover it, or raise "
            "extrapolation")


def progress_bar(total, desc, enabled, unit="log"):
    """``update(k)`` for a tqdm bar of ``total`` steps when ``enabled`` (``update(None)``
    closes it); a no-op otherwise (the library shows progress only when asked)."""
    if not enabled:
        return lambda k: None
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit=unit, leave=False)

    def update(k):
        if k is None:
            bar.close()
        else:
            bar.n = min(total, k)
            bar.refresh()
    return update
