"""The diagnosis's parameter uncertainties cover the truth when the residual is colored
and the model class is not the plant's.

The plant is Pinocchio's ``aba`` (``tests/plants/computed_torque.py``, not fditk's own
dynamics): the lecture's 2R arm with viscous + Coulomb friction on both joints, and a
colored torque noise whose level grows with the joint speed (gear and motor noise do), which
no candidate models.  The candidate class is viscous + Coulomb: every reported 95 % interval
``value +- 1.96 std`` is checked against the plant's own friction over repeated seeds.  The
white-residual least-squares SD (``sigma^2 (G^T G)^-1``, times the residual's
autocorrelation time) covers the viscous term in ~70 % of these seeds; the HAC sandwich of
:func:`fditk.diagnosis.statistics.parameter_std` is what the test asks for.

The variance estimators themselves are checked against closed forms (white and AR(1)
series).
"""
import numpy as np
import pytest

import fditk
from fditk.diagnosis import Diagnosis
from fditk.diagnosis.statistics import batch_means_variance, hac_variance, interval_factor
from plants.computed_torque import ct_log

#: Plant friction per joint: (fc N m, fv N m s/rad).
FRICTION = {"joint1": (0.4, 0.8), "joint2": (0.3, 0.5)}


def test_batch_means_variance_of_white_and_ar1_series():
    rng = np.random.default_rng(0)
    z = rng.standard_normal((4000, 2))
    z -= z.mean(axis=0)
    # bandwidth 1: the white estimate n/(n-1) sum z^2, exactly
    np.testing.assert_allclose(batch_means_variance(z, 1), 4000 / 3999 * np.sum(z ** 2, axis=0))
    # AR(1) with rho: var(sum x) -> n sigma_u^2 / (1 - rho)^2 (long-run variance)
    rho, n = 0.9, 200_000
    u = rng.standard_normal(n)
    x = np.empty(n)
    x[0] = u[0] / np.sqrt(1 - rho ** 2)
    for k in range(1, n):
        x[k] = rho * x[k - 1] + u[k]
    x = (x - x.mean())[:, None]
    truth = n / (1 - rho) ** 2
    white = np.sum(x ** 2)                              # what the white formula says
    assert white < 0.1 * truth
    tau = (1 + rho) / (1 - rho)                         # integrated autocorrelation time
    var, dof = hac_variance(x, tau)
    assert var[0] == pytest.approx(truth, rel=0.15)
    assert dof[0] > 100                                 # 200k samples, many batches
    # few batches: a wider interval than 1.96 SD, the normal one with many
    assert interval_factor(4.5) > 1.3 and interval_factor(1e6) == pytest.approx(1.0, abs=1e-4)


def test_a_burst_carries_few_degrees_of_freedom():
    """A score that is zero but for one burst: its variance is the burst's, and so are the
    degrees of freedom (Satterthwaite: at most the two batches it touches, times the
    normal kurtosis 3), not the number of batches (at least 10)."""
    rng = np.random.default_rng(1)
    z = np.zeros((10_000, 1))
    z[4321:4400, 0] = rng.standard_normal(79) + 3.0
    z -= z.mean(axis=0)
    var, dof = hac_variance(z, 1.0)
    assert dof[0] <= 1.5 * (6 - 1)
    assert var[0] >= np.sum(z[4321:4400]) ** 2 * 0.5
    white = rng.standard_normal((10_000, 1))
    assert hac_variance(white - white.mean(), 1.0)[1][0] >= 1.5 * (10 - 1)


def _colored_speed_noise(seed, n, rate, level=0.015, tc=0.02, v_ref=0.5):
    """``d_k = x_k min(|dq| / v_ref, 3)^2``: AR(1) torque noise (time constant ``tc`` s,
    stationary SD ``level`` N m) whose level grows with the joint speed."""
    rng = np.random.default_rng(1000 + seed)
    a = np.exp(-1.0 / (rate * tc))
    w = rng.standard_normal((n + 1, 2)) * level * np.sqrt(1 - a * a)
    x = np.zeros((n + 1, 2))
    for k in range(1, n + 1):
        x[k] = a * x[k - 1] + w[k]
    return lambda k, t, q, dq: x[k] * np.minimum(np.abs(dq) / v_ref, 3.0) ** 2


@pytest.mark.slow
def test_intervals_cover_the_truth_under_model_mismatch_and_colored_noise():
    robot = fditk.load_robot("planar_2r")
    duration, rate, seeds = 12.0, 250.0, 30
    z = []
    for seed in range(seeds):
        log = ct_log(robot, duration=duration, rate=rate, seed=seed, friction=FRICTION,
                     noise_dq=2e-4,
                     disturbance=_colored_speed_noise(seed, int(duration * rate), rate))
        out = Diagnosis(robot, candidates=["viscous_friction", "coulomb_friction"]).fit(
            [log]).to_dict()
        found = {(e["effect"], e["joints"][0]): e for e in out["effects"]}
        for j, (fc, fv) in FRICTION.items():
            for eff, p, truth in (("coulomb_friction", "fc", fc),
                                  ("viscous_friction", "fv", fv)):
                e = found[(eff, j)]                  # the friction is large: always found
                z.append((e["parameters"][p] - truth) / e["std"][p])
    z = np.abs(np.array(z))
    coverage = float(np.mean(z <= 1.96))
    assert coverage >= 0.9, f"95 % intervals cover the truth in {coverage:.0%} of {z.size}"
    # and not by being wide: the errors are of the size of the stated SD
    assert np.sqrt(np.mean(z ** 2)) > 0.6
