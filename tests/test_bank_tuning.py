"""Self-tuning of the bank (``T="auto"``): FI window, threshold rule and margin, observer
gain, chosen by leave-logs-out isolation runs on the training logs."""
import json

import numpy as np
import pytest

from fditk.bank import ObserverBank
from fditk.bank.thresholds import leave_one_out_thresholds
from fditk.bank.tuning import MARGIN_GRID, RULE_GRID, T_GRID, choose, isolation_runs, \
    score_runs
from fditk_models import soft_trunk as st
from fditk_models.table_one import training_logs

MODES = ["nominal", "f1", "f2"]


def _spliced_run(f2_during_spike):
    """A nominal log (0-10 s) then an ``f1`` log (10-20 s) at 100 Hz.  FI signals in
    units of each mode's leave-one-out peak (the thresholds at margin 1): on the
    nominal log ``nominal`` at 0.5 with one excursion to 1.3 (5.0-5.5 s, a disturbance
    the training logs did not hold), ``f2`` at ``f2_during_spike`` during it and 3 else;
    after the join ``f1`` at 0.5, the others at 3."""
    t = np.arange(0.0, 20.0, 0.01)
    sig = np.full((len(t), 3), 3.0)
    first = t < 10.0
    sig[first, 0] = 0.5
    spike = (t >= 5.0) & (t < 5.5)
    sig[spike, 0] = 1.3
    sig[spike, 2] = f2_during_spike
    sig[~first, 1] = 0.5
    return {"t": t, "sig": sig, "valid": t >= 1.0, "join": 10.0, "first": "nominal",
            "second": "f1"}


def test_margin_chosen_avoids_the_wrong_early_decision_of_the_default():
    """With margin 1.2 (the default) the nominal excursion to 1.3 lifts nominal above
    its threshold while ``f2`` (1.05) is below its own: ``f2`` is isolated on fault-free
    data.  Margin 1.1 does the same; 1.5 keeps nominal below through the excursion (no
    unique candidate, no decision) and isolates ``f1`` after the join.  The tuning picks
    1.5; when ``f2`` stays far (3) every margin is clean and the FI times tie, so the
    default 1.2 is kept."""
    base = np.ones(3)
    runs = [_spliced_run(1.05)]
    rows = []
    for m in MARGIN_GRID:
        r = score_runs(runs, m * base, MODES)
        rows.append({"T": 0.25, "threshold_rule": "peak", "threshold_margin": m,
                     "observer_gain": None, "runs": r["runs"], "correct": r["correct"],
                     "early": r["early"],
                     "mean_fi_time": float(np.mean(r["times"])) if r["times"] else None})
    by_m = {r["threshold_margin"]: r for r in rows}
    assert by_m[1.2]["early"] == 1 and by_m[1.2]["correct"] == 0
    assert by_m[1.1]["early"] == 1
    assert by_m[1.5]["early"] == 0 and by_m[1.5]["correct"] == 1
    assert by_m[1.5]["mean_fi_time"] == pytest.approx(0.0, abs=0.011)   # f1 from the join
    defaults = {"threshold_rule": "peak", "threshold_margin": 1.2, "observer_gain": None}
    assert rows[choose(rows, defaults, 0.01)]["threshold_margin"] == 1.5
    clean = []
    for m in MARGIN_GRID:
        r = score_runs([_spliced_run(3.0)], m * base, MODES)
        assert (r["correct"], r["early"]) == (1, 0)
        clean.append({"T": 0.25, "threshold_rule": "peak", "threshold_margin": m,
                      "observer_gain": None, "runs": 1, "correct": 1, "early": 0,
                      "mean_fi_time": float(np.mean(r["times"]))})
    assert clean[choose(clean, defaults, 0.01)]["threshold_margin"] == 1.2


def _best_by_criterion(rows, defaults, tol):
    """The criterion restated: most correct, fewest early, shortest mean FI time (ties
    within ``tol``), most defaults, shortest window."""
    top = max((r["correct"], -r["early"]) for r in rows)
    cand = [r for r in rows if (r["correct"], -r["early"]) == top]
    mt = [np.inf if r["mean_fi_time"] is None else r["mean_fi_time"] for r in cand]
    cand = [r for r, m in zip(cand, mt) if m <= min(mt) + tol or m == min(mt)]
    return max(cand, key=lambda r: (sum(r[k] == v for k, v in defaults.items()), -r["T"]))


@pytest.fixture(scope="module")
def arm_logs():
    return training_logs(4, duration=20.0, plant="arm3d",
                         modes=["nominal", "seg2_blocked", "pump_gain"])


@pytest.mark.slow
def test_output_error_bank_tunes_rule_margin_and_window(arm_logs):
    """Every candidate (T x rule x margin; the output-error class has no observer gain)
    is in ``tuning_``; the winner is the criterion's; the thresholds set from the
    margin-1 thresholds equal a full leave-one-out recomputation at the chosen rule and
    margin, and isolation runs with them score the chosen row."""
    b = ObserverBank(model_class="oe").fit(arm_logs)
    tun = b.tuning_
    rows = tun["candidates"]
    assert len(rows) == len(T_GRID) * len(RULE_GRID) * len(MARGIN_GRID)
    assert {r["observer_gain"] for r in rows} == {None}
    win = _best_by_criterion(rows, {"threshold_rule": "peak", "threshold_margin": 1.2}, 0.01)
    ch = tun["chosen"]
    assert (ch["T"], ch["threshold_rule"], ch["threshold_margin"]) == \
        (win["T"], win["threshold_rule"], win["threshold_margin"]) == \
        (b.T_, b.threshold_rule_, b.threshold_margin_)
    assert b.threshold_margin == 1.2 and b.threshold_rule == "peak"   # parameters untouched
    full = leave_one_out_thresholds(b, arm_logs, b.threshold_rule_, b.threshold_margin_)[0]
    np.testing.assert_allclose(b.thresholds_, full, rtol=1e-12)
    r = isolation_runs(b, arm_logs)
    assert (r["correct"], r["early"]) == (win["correct"], win["early"])
    assert tun["seconds"] > 0 and "criterion" in tun
    d = b.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["threshold_margin"] == b.threshold_margin_ and d["tuning"]["candidates"] == rows
    text = b.summary()
    assert "self-tuning (" in text and text.count(" <") == 1      # the table marks the winner
    assert f"thresholds: rule {b.threshold_rule_}, margin {b.threshold_margin_:g}" in text
    # rules that give the same thresholds (no outlying log) tie: the default is kept
    for k in tun["defaults_kept"]:
        assert k["parameter"] in ("threshold_rule", "threshold_margin")
        assert ("tie" in k["why"]) == bool(k["tied_with"])


def _iolog(cols, path):
    from fditk.bank import IOLog

    return IOLog(cols["t"], np.column_stack([cols["y_" + n] for n in st.OUTPUTS]),
                 np.column_stack([cols["u_" + n] for n in st.INPUTS]), list(st.OUTPUTS),
                 list(st.INPUTS), path)


@pytest.fixture(scope="module")
def trunk_logs():
    return {m: [_iolog(st.trunk_log(m, duration=8.0, seed=[2, k, j]), f"{m}_{j}.csv")
                for j in range(3)] for k, m in enumerate(["nominal", "pump_voltage"])}


@pytest.mark.slow
def test_rbf_bank_tunes_the_observer_gain_and_uses_it_everywhere(trunk_logs, tmp_path):
    """The RBF form also tries 0.5x and 2x the observer gain at the chosen window (the
    models are not learned again); the chosen gain drives the batch observers (the
    observer module called with it directly), the online bank and a saved file."""
    from fditk.bank.observers import fi_signals

    b = ObserverBank(n_centers=3, input_dynamics="none", learning="batch",
                     model_class="rbf").fit(trunk_logs)
    rows = b.tuning_["candidates"]
    gains = sorted({r["observer_gain"] for r in rows})
    assert gains == [2.5, 5.0, 10.0]
    n1 = len(T_GRID) * len(RULE_GRID) * len(MARGIN_GRID)
    assert len(rows) == n1 + 2 * len(RULE_GRID) * len(MARGIN_GRID)
    assert {r["T"] for r in rows[n1:]} == {b.tuning_["T"]["chosen"]}
    win = _best_by_criterion(rows, {"threshold_rule": "peak", "threshold_margin": 1.2,
                                    "observer_gain": 5.0}, 0.01)
    assert b.gain_ == win["observer_gain"] and b.observer_gain == 5.0
    assert b.settle_ == pytest.approx(b.T_ + 3.0 / b.gain_)
    lg = trunk_logs["pump_voltage"][0]
    res = b.isolate(lg)
    ref = fi_signals(lg.t, b.normalized_outputs(lg.y), b.normalized_inputs(lg.u), b.lattice_,
                     [b.weights_[m] for m in b.modes_], b.gain_, b.T_)[0]
    np.testing.assert_allclose(res.signals, ref, rtol=1e-12, equal_nan=True)
    on = b.online(backend="vm")
    sig = np.array([on.step(lg.t[k], lg.y[k], lg.u[k])[0] for k in range(len(lg.t))])
    np.testing.assert_allclose(sig, res.signals, rtol=1e-9, atol=1e-12, equal_nan=True)
    c = ObserverBank.load(b.save(tmp_path / "b.npz"))
    assert (c.gain_, c.threshold_rule_, c.threshold_margin_) == \
        (b.gain_, b.threshold_rule_, b.threshold_margin_)
    np.testing.assert_allclose(c.isolate(lg).signals, res.signals, equal_nan=True)


def test_fixed_window_tunes_nothing(trunk_logs):
    """``T`` given: no self-tuning, the parameters as given."""
    b = ObserverBank(n_centers=3, input_dynamics="none", learning="batch", model_class="rbf",
                     T=0.5, threshold_margin=1.3).fit(trunk_logs)
    assert b.tuning_ is None
    assert (b.gain_, b.threshold_rule_, b.threshold_margin_) == (5.0, "peak", 1.3)
    full = leave_one_out_thresholds(b, trunk_logs, "peak", 1.3)[0]
    np.testing.assert_allclose(b.thresholds_, full)
