"""The one validation module (:mod:`fditk._validation`) and the errors' ``parameters``
field the command line spells as flags."""
import numpy as np
import pytest

from fditk._validation import (
    after_startup,
    check_choice,
    check_in_range,
    check_number,
    in_range,
    range_text,
    robust_sd,
)
from fditk.errors import BankError, DetectionError, DiagnosisError, FditkError


def test_robust_sd_is_the_mad_scaled_to_a_gaussian_sd():
    # median 3, absolute deviations [2, 1, 0, 1, 97]: their median is 1
    assert robust_sd([1.0, 2.0, 3.0, 4.0, 100.0]) == pytest.approx(1.4826)
    # per column along axis 0, an outlier does not move it
    x = np.column_stack([[0.0, 1.0, 2.0, 3.0, 4.0], [0.0, 2.0, 4.0, 6.0, 1e9]])
    np.testing.assert_allclose(robust_sd(x), [1.4826, 2 * 1.4826])
    # on Gaussian noise it estimates the standard deviation (1 / Phi^-1(3/4) = 1.4826)
    noise = np.random.default_rng(0).normal(0.0, 0.3, 200_000)
    assert robust_sd(noise) == pytest.approx(0.3, rel=0.01)


def test_after_startup_leaves_out_the_first_seconds():
    t = 10.0 + np.arange(6) * 0.1
    np.testing.assert_array_equal(after_startup(t, 0.2), [0, 0, 1, 1, 1, 1])
    assert after_startup(t, None).all() and after_startup(np.zeros(0), 1.0).size == 0


@pytest.mark.parametrize("x, bounds, ok", [
    (0.5, dict(low=0, high=1), True), (0.0, dict(low=0, low_open=True), False),
    (1.0, dict(high=1, high_open=True), False), (1.0, dict(high=1), True),
    (np.nan, {}, False), (np.inf, dict(low=0), False), ([1.0, 2.0], dict(low=0), True),
    ([1.0, -2.0], dict(low=0), False), ("x", {}, False), ([], {}, False)])
def test_in_range(x, bounds, ok):
    assert in_range(x, **bounds) is ok


def test_range_text():
    assert range_text(0, 1, low_open=True, high_open=True) == "(0, 1)"
    assert range_text(0) == "[0, inf)" and range_text(high=1) == "(-inf, 1]"


def test_checks_raise_the_rooms_error_naming_the_parameter():
    with pytest.raises(DetectionError, match=r"^margin=-1: must be a finite number > 0 "
                       r"\(the factor\); e.g. margin=1.5$") as e:
        check_number("margin", -1, low=0, low_open=True, what="the factor", example=1.5,
                     error=DetectionError)
    assert e.value.parameters == ("margin",) and e.value.parameter == "margin"
    assert check_number("margin", "2", error=DetectionError) == 2.0
    with pytest.raises(DiagnosisError, match=r"alpha=1.5 is outside its range \(0, 1\)"):
        check_in_range("alpha", 1.5, low=0, high=1, low_open=True, high_open=True,
                       error=DiagnosisError)
    with pytest.raises(DiagnosisError, match=r"folds=3.5 is outside its range \(an integer"):
        check_in_range("folds", 3.5, low=3, integer=True, rng="(an integer >= 3)",
                       error=DiagnosisError)
    with pytest.raises(DiagnosisError, match="folds=True is not a number"):
        check_in_range("folds", True, low=3, error=DiagnosisError)
    with pytest.raises(BankError, match="rule='x' is not one of 'peak', 'robust'") as e:
        check_choice("rule", "x", ("peak", "robust"), error=BankError)
    assert e.value.parameter == "rule" and check_choice("rule", "peak", ["peak"],
                                                        error=BankError) == "peak"


def test_errors_spell_only_their_own_parameters_as_flags():
    e = DetectionError("gain=5 with dt=0.5 s; lower dt=0.5 or the gain=5", parameter="dt")
    assert e.spelled({"dt": "--dt", "gain": "--gain"}) == \
        "gain=5 with --dt 0.5 s; lower --dt 0.5 or the gain=5"
    forced = FditkError("out.csv exists; pass force=True", parameter="force")
    assert forced.spelled({"force": "--force"}) == "out.csv exists; pass --force"
    assert FditkError("plain").parameters == () and FditkError("plain").parameter is None
    # a name inside a longer word is not the parameter
    assert DetectionError("t_set=1, set=2", parameter="set").spelled({"set": "--set"}) == \
        "t_set=1, --set 2"


def test_the_cli_rewrites_by_the_field_not_by_the_wording(monkeypatch, capsys):
    """A library error spelled as flags by the parameters it names: ``ft_axes`` (the
    error's) becomes ``--ft-axes``; ``robot=`` in the same message, an option of the
    command too, is left as the library wrote it."""
    import fditk.cli.detect as detect_cmd
    from fditk.cli import main

    def refuse(args):
        raise DetectionError("ft_axes=(0,): one axis per joint of robot=planar_2r",
                             parameter="ft_axes")

    monkeypatch.setattr(detect_cmd, "cmd_isolability", refuse)
    assert main(["isolability", "--robot", "planar_2r"]) == 2
    assert capsys.readouterr().err == \
        "fditk isolability: error: --ft-axes (0,): one axis per joint of robot=planar_2r\n"
