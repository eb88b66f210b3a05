"""FI thresholds from leave-one-out runs (documented rule).

For every mode and each of its training logs, the mode's model is merged again
*without* that log and its observer run on it (so the threshold sees unseen data, as in
use); after the first ``settle`` seconds of each log:

* ``"peak"``: ``rho = threshold_margin x`` the largest FI signal over those runs;
* ``"quantile"``: ``x`` its 99.9 % quantile over all leave-one-out samples;
* ``"robust"``: ``x`` the largest per-log peak after dropping logs whose peak is an
  outlier (above median + 5 x 1.4826 MAD of the per-log peaks).

Sensor hypotheses get theirs on the nominal logs, and a correction threshold: ``margin
x`` the largest correction fault-free data needed.

Every threshold is at least ``threshold_margin x`` the **resolution floor**
``sum_i res_i / y_scale_i``: the FI signal of an observer that is off by one resolution
step (:func:`fditk.bank.learning.output_resolution`) on every output.  An FI signal below
it is a difference the measurements cannot show, so a threshold below it (noise-free or
barely moving training data) would be rounding error, and any real log would leave it.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fditk._validation import robust_sd
from fditk.bank.rbf import merge
from fditk.errors import BankError

__all__ = ["RULES", "Thresholds", "threshold", "resolution_floor",
           "leave_one_out_thresholds"]

RULES = ("peak", "quantile", "robust")


class Thresholds(NamedTuple):
    """What :func:`leave_one_out_thresholds` returns (the bank's fitted attributes of the
    same names)."""

    #: (K + H,) learned modes, then hypotheses (all 1 with ``fi_signal="component"``)
    thresholds: np.ndarray
    #: (H,) the sensor hypotheses' correction thresholds
    correction_thresholds: np.ndarray
    #: ``{mode: [leave-one-out peak per log]}``
    loo_peaks: dict
    #: (K, p) per mode and output (``fi_signal="component"``), else None
    component_thresholds: np.ndarray | None = None


def threshold(signals, rule="peak", margin=1.2) -> float:
    """The threshold of FI signals ``signals`` (list of 1-D arrays, one per log) by
    ``rule`` (see the module), times ``margin``."""
    if rule == "robust":
        peaks = np.array([float(np.max(s_)) for s_ in signals])
        med = float(np.median(peaks))
        mad = float(robust_sd(peaks))
        keep = peaks <= med + 5.0 * max(mad, 0.05 * med)
        return margin * float(np.max(peaks[keep]))
    if rule == "quantile":
        allv = np.concatenate([s_ for s_ in signals])
        return margin * float(np.quantile(allv, 0.999))
    return margin * max(float(np.max(s_)) for s_ in signals)


def resolution_floor(bank) -> float:
    """``sum_i res_i / y_scale_i``: the FI signal (normalised, no units) of an error of one
    resolution step on every output (0 when the resolution is unknown)."""
    res = getattr(bank, "y_resolution_", None)
    if res is None:
        return 0.0
    return float(np.sum(np.asarray(res, float) / np.asarray(bank.y_scale_, float)))


def _held_out_weights(models, j, merge_rule):
    rest = models[:j] + models[j + 1:]
    if merge_rule == "first":
        return (rest[0] if j == 0 else models[0]).W
    return merge(rest, rule=merge_rule)[0]


def leave_one_out_thresholds(bank, logs_by_mode, rule=None, margin=None, *, T=None,
                             gain=None):
    """Thresholds of a bank whose models are learned (nothing on the bank is set).

    Parameters
    ----------
    bank : ObserverBank
        Uses its public fitted attributes and :meth:`ObserverBank.observer_signals`,
        :meth:`ObserverBank.hypothesis_signals`, :meth:`ObserverBank.effective_inputs`.
    logs_by_mode : dict
        ``{mode: [IOLog, ...]}`` the bank was fitted on.
    rule, margin : optional
        The threshold rule and margin (default the bank's: ``threshold_rule_`` /
        ``threshold_margin_`` as fitted, else its parameters).  A tuple of rules
        (``fi_signal="sum"``): ``{rule: Thresholds}`` from one set of leave-one-out runs.
    T, gain : float, optional
        FI window [s] and observer gain [1/s] (default the bank's fitted ones).

    Returns
    -------
    Thresholds
        ``(thresholds (K + H,), correction_thresholds (H,), loo_peaks {mode: [peak per
        log]}, component_thresholds (K, p) or None)``.
    """
    hyps = bank.hypotheses_
    rule, margin = _rule_margin(bank, rule, margin)
    settle = bank.settle_time(T, gain)
    thr = []
    loo_peaks = {}
    hyp_sigs = [[] for _ in hyps]
    hyp_beta = [[] for _ in hyps]
    if bank.fi_signal == "component":
        return component_thresholds(bank, logs_by_mode, rule, margin, T=T, gain=gain)
    for mode in bank.modes_:
        peaks, sigs = [], []
        for j, lg in enumerate(logs_by_mode[mode]):
            W = bank.held_out_weights(mode, j)
            ue = bank.effective_inputs(lg)
            sig = bank.observer_signals(lg.t, lg.y, ue, [W], T=T, gain=gain)[0][:, 0]
            keep = (lg.t - lg.t[0]) >= settle
            if not keep.any():
                raise BankError(f"{lg.path or f'mode {mode!r} log {j}'}: the log "
                                f"({lg.t[-1] - lg.t[0]:.2f} s) is shorter than "
                                f"settle={settle:.2f} s; use longer training logs")
            ok = keep & np.isfinite(sig)
            if not ok.any():
                raise BankError(f"{lg.path or f'mode {mode!r} log {j}'}: no full FI "
                                f"window (T={bank.T_ if T is None else T} s) after settle; "
                                "check the time stamps for gaps", parameter="T")
            peaks.append(float(np.max(sig[ok])))
            sigs.append(sig[ok])
            if mode == "nominal" and hyps:
                hs, hb = bank.hypothesis_signals(lg.t, lg.y, ue, W, T=T, gain=gain)
                for h in range(len(hyps)):
                    okh = keep & np.isfinite(hs[:, h])
                    hyp_sigs[h].append(hs[okh, h])
                    hyp_beta[h].append(hb[okh, h])
        loo_peaks[mode] = peaks
        thr.append(sigs)
    # a sensor fault must also be larger than any correction fault-free data needs
    corr = np.array([margin * max(float(np.max(b)) for b in hyp_beta[h])
                     for h in range(len(hyps))])
    floor = margin * resolution_floor(bank)

    def by_rule(r):
        out = [threshold(s_, r, margin) for s_ in thr]
        out += [threshold(hyp_sigs[h], r, margin) for h in range(len(hyps))]
        return Thresholds(np.maximum(np.array(out), floor), corr.copy(), loo_peaks)

    if isinstance(rule, (tuple, list)):
        return {r: by_rule(r) for r in rule}
    return by_rule(rule)


def _rule_margin(bank, rule, margin):
    """The rule and margin asked for, else the fitted ones, else the parameters."""
    rule = getattr(bank, "threshold_rule_", bank.threshold_rule) if rule is None else rule
    margin = (getattr(bank, "threshold_margin_", bank.threshold_margin) if margin is None
              else margin)
    return rule, float(margin)


def component_thresholds(bank, logs_by_mode, rule=None, margin=None, *, T=None, gain=None):
    """``fi_signal="component"``: one threshold per mode and output (the paper's),
    ``rho_i^k`` by the threshold rule on the leave-one-out per-output FI signals, at least
    the margin times the output's resolution step: :class:`Thresholds` with the mode
    thresholds all 1 (the signal is the largest per-output ratio), no correction
    thresholds, the per-log peaks of that ratio and ``component_thresholds`` ``(K, p)``."""
    if bank.hypotheses_:
        raise BankError("ObserverBank: sensor_faults need fi_signal='sum'", parameter="fi_signal")
    rule, margin = _rule_margin(bank, rule, margin)
    settle = bank.settle_time(T, gain)
    K, p = len(bank.modes_), len(bank.y_names_)
    comp = np.zeros((K, p))
    per = {}
    for k, mode in enumerate(bank.modes_):
        sigs = []
        for j, lg in enumerate(logs_by_mode[mode]):
            W = bank.held_out_weights(mode, j)
            c = bank.observer_signals(lg.t, lg.y, bank.effective_inputs(lg), [W],
                                      raw=True, T=T, gain=gain)[0][:, 0, :]
            ok = ((lg.t - lg.t[0]) >= settle) & np.all(np.isfinite(c), axis=1)
            if not ok.any():
                raise BankError(f"{lg.path or f'mode {mode!r} log {j}'}: no full FI "
                                "window after settle; use longer training logs")
            sigs.append(c[ok])
        per[mode] = sigs
        for i in range(p):
            comp[k, i] = threshold([s_[:, i] for s_ in sigs], rule, margin)
    res = getattr(bank, "y_resolution_", None)
    if res is not None and bank.model_class_ == "rbf":
        comp = np.maximum(comp, margin * np.asarray(res) / np.asarray(bank.y_scale_))
    peaks = {m: [float(np.max(s_ / comp[k])) for s_ in per[m]]
             for k, m in enumerate(bank.modes_)}
    return Thresholds(np.ones(K), np.zeros(0), peaks, comp)
