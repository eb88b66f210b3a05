"""The observer bank as a small estimator (scikit-learn's contract): ``__init__`` stores
the parameters, fitted attributes (trailing underscore) exist only after ``fit``, the
helpers return values that ``fit`` assigns, a refit starts afresh, and bank files of
earlier versions keep loading.  Training data from the simulated soft trunk
(:mod:`fditk_models.soft_trunk`), not from the code under test."""
import json

import numpy as np
import pytest

from fditk.bank import BankError, ObserverBank
from fditk.errors import NotFittedError
from fditk_models import soft_trunk as st
from fditk_models.table_one import trunk_iolog


@pytest.fixture(scope="module")
def logs():
    return {m: [trunk_iolog(st.trunk_log(m, duration=8.0, seed=[5, k, j]), f"{m}_{j}.csv")
                for j in range(3)] for k, m in enumerate(["nominal", "pump_voltage"])}


FAST = {"n_centers": 3, "input_dynamics": "none", "learning": "batch", "model_class": "rbf"}


def test_fitted_attributes_do_not_exist_before_fit(logs):
    """``T_``, ``gain_``, ``settle_`` and every other fitted attribute raise a clear
    NotFittedError (a BankError and an AttributeError) before fit; so does isolate."""
    b = ObserverBank(**FAST, T=0.5, observer_gain=4.0)
    for name in ("T_", "gain_", "settle_", "observer_gain_", "thresholds_", "model_class_",
                 "tuning_", "hypothesis_names_"):
        with pytest.raises(NotFittedError, match=rf"ObserverBank\.\w+_ is a fitted "
                                                 r"attribute: it exists only after fit"):
            getattr(b, name)
        assert not hasattr(b, name)
    assert issubclass(NotFittedError, BankError) and issubclass(NotFittedError, AttributeError)
    with pytest.raises(NotFittedError, match=r"call fit\(logs_by_mode\)"):
        b.isolate(logs["nominal"][0])
    with pytest.raises(AttributeError, match="no attribute 'T'"):
        ObserverBank.__getattr__(b, "T")              # a parameter name is not fitted
    assert b.T == 0.5 and b.observer_gain == 4.0      # parameters stored as given
    b.fit(logs)
    assert (b.T_, b.gain_) == (0.5, 4.0)
    assert b.settle_ == pytest.approx(0.5 + 3.0 / 4.0)         # T + 3 / a, the RBF form


def test_a_fixed_window_searches_nothing_and_fit_assigns_what_tuning_returns(logs):
    """A number ``T`` with a model class: no tuning grid, no gain sweep, the parameters as
    given; ``T="auto"`` (the default, see the class Notes) searches, and what fit assigns
    is what :func:`fditk.bank.tuning.tuned` returns (it sets nothing on the bank)."""
    from fditk.bank import tuning

    assert (ObserverBank().T, ObserverBank().model_class) == ("auto", "auto")
    b = ObserverBank(**FAST, T=0.5).fit(logs)
    assert b.tuning_ is None and b.model_selection_ is None
    assert (b.T_, b.threshold_rule_, b.threshold_margin_, b.gain_) == (0.5, "peak", 1.2, 5.0)
    t = ObserverBank(**FAST, T="auto").fit(logs)
    assert len(t.tuning_["candidates"]) > 1
    before = dict(vars(t))
    state = tuning.tuned(t, logs)              # again, on the fitted bank
    assert all(vars(t)[k] is v for k, v in before.items()) and vars(t).keys() == before.keys()
    for name in ("T_", "threshold_rule_", "threshold_margin_", "observer_gain_"):
        assert getattr(t, name) == state[name], name
    np.testing.assert_array_equal(t.thresholds_, state["thresholds_"])
    assert state["tuning_"]["chosen"] == t.tuning_["chosen"]
    assert t.settle_ == pytest.approx(t.T_ + 3.0 / t.gain_)


def test_helpers_do_not_set_the_bank(logs):
    """Thresholds for another window or gain are returned, not set."""
    from fditk.bank.thresholds import leave_one_out_thresholds

    b = ObserverBank(**FAST, T=0.5).fit(logs)
    thr0 = b.thresholds_.copy()
    other = leave_one_out_thresholds(b, logs, "peak", 1.2, T=1.0, gain=10.0)
    assert (b.T_, b.gain_, b.settle_) == (0.5, 5.0, pytest.approx(0.5 + 3.0 / 5.0))
    np.testing.assert_array_equal(b.thresholds_, thr0)
    assert not np.allclose(other.thresholds, thr0)     # the other window gives others
    same = leave_one_out_thresholds(b, logs)
    np.testing.assert_allclose(same.thresholds, thr0, rtol=1e-12)
    assert same.component_thresholds is None


def test_a_refit_starts_afresh(logs):
    """Fitted attributes of an earlier fit (per-component thresholds) do not survive a
    fit with other parameters."""
    b = ObserverBank(**FAST, T=0.5, fi_signal="component").fit(logs)
    assert b.component_thresholds_.shape == (2, len(st.OUTPUTS))
    b.fi_signal = "sum"
    b.fit(logs)
    assert b.component_thresholds_ is None and b.thresholds_.shape == (2,)


@pytest.mark.parametrize("seps, best", [
    ({"oe": {"correct": 0.98, "min_margin": 3.0, "warnings": []},
      "rbf": {"correct": 0.50, "min_margin": 9.0, "warnings": []}}, "oe"),
    # equal to 1 %: the larger smallest margin
    ({"oe": {"correct": 0.981, "min_margin": 3.0, "warnings": []},
      "rbf": {"correct": 0.979, "min_margin": 9.0, "warnings": []}}, "rbf"),
    ({"oe": {"correct": 1.0, "min_margin": 9.0, "warnings": []},
      "rbf": {"correct": 1.0, "min_margin": 3.0, "warnings": []}}, "oe"),
    # a tie of both: the paper's RBF form
    ({"oe": {"correct": 1.0, "min_margin": 4.0, "warnings": []},
      "rbf": {"correct": 1.0, "min_margin": 4.0, "warnings": []}}, "rbf"),
    ({"oe": {"correct": 1.0, "min_margin": 4.0, "warnings": []}}, "oe"),
])
def test_model_class_choice_is_a_function_of_the_scores(seps, best):
    from fditk.bank.selection_cv import choose_class

    got, sel = choose_class(seps)
    assert got == sel["chosen"] == best
    assert set(sel["candidates"]) == set(seps)
    assert ("was not tried" in sel["why"]) == (len(seps) == 1)


def test_output_error_class_leaves_nothing_to_gain_only_when_every_run_is_right():
    from fditk.bank.selection_cv import nothing_to_gain

    clean = {"warnings": []}
    runs = {"T": {"grid": [{"T": 0.5, "runs": 4, "correct": 4, "early": 0},
                           {"T": 1.0, "runs": 4, "correct": 2, "early": 1}]}}
    assert nothing_to_gain("oe", clean, runs, 0.5)
    assert not nothing_to_gain("oe", clean, runs, 1.0)
    assert not nothing_to_gain("oe", {"warnings": ["hard to separate"]}, runs, 0.5)
    assert not nothing_to_gain("rbf", clean, runs, 0.5)
    assert nothing_to_gain("oe", clean, None, 0.5)      # a fixed window: no runs to fail


def test_a_file_from_before_the_window_was_fitted_loads(logs, tmp_path):
    """A bank file written before the fitted window, gain, rule and margin were saved
    (``T="auto"`` in its parameters, no ``fi_window``): the window it ran with then,
    0.5 s, and the parameters' gain, rule and margin; it isolates as the bank it was."""
    b = ObserverBank(**FAST, T=0.5).fit(logs)
    path = b.save(tmp_path / "b.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(bytes(arrays.pop("meta")).decode())
    meta["params"]["T"] = "auto"
    for key in ("fi_window", "observer_gain_used", "threshold_rule_used",
                "threshold_margin_used", "model_class", "tuning"):
        meta.pop(key)
    del meta["params"]["model_class"], meta["params"]["fi_signal"]
    np.savez(tmp_path / "old.npz", meta=np.frombuffer(json.dumps(meta).encode(), np.uint8),
             **arrays)
    old = ObserverBank.load(tmp_path / "old.npz")
    assert (old.T, old.model_class, old.fi_signal) == ("auto", "rbf", "sum")
    assert (old.T_, old.gain_, old.threshold_rule_, old.threshold_margin_) == \
        (0.5, 5.0, "peak", 1.2)
    assert old.settle_ == pytest.approx(0.5 + 3.0 / 5.0) and old.tuning_ is None
    lg = logs["pump_voltage"][0]
    np.testing.assert_array_equal(old.isolate(lg).signals, b.isolate(lg).signals)


@pytest.mark.parametrize("flags, T", [([], None), (["--fi-window", "auto"], "auto"),
                                      (["--fi-window", "0.25"], 0.25)])
def test_cli_fi_window_reaches_the_bank_as_given(flags, T):
    """``fditk bank learn --fi-window``: absent, the library's default; ``auto`` asks for
    the tuning by name; a number fixes the window."""
    from fditk.cli import build_parser
    from fditk.cli.bank import _learn_options

    args = build_parser().parse_args(["bank", "learn", "train", "--out", "b.npz", *flags])
    kw = _learn_options(args)
    assert kw.get("T") == T
    assert ObserverBank(**kw).T == (ObserverBank().T if T is None else T)
