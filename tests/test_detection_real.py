"""Issue 15 on real hardware: the DFKI pendubot runs 01-05 (answer key ``pert_*``), each run
monitored with thresholds set on the other four (other trajectories, their perturbation
windows left out), the identified model of the data README.

The issue's goal (>= 80 % of the pulses, delay <= 100 ms, <= 1 false alarm/min) is NOT met
(see ``benchmarks/bench_detect_real.py``); what is checked is what the design choices buy on
data fditk did not make: the plain first-order residual at K = 50 catches none of the pulses,
the full design (spike filter, second-order observer, adaptive thresholds, CUSUM) catches
several, each on the right joint, without a false alarm.
"""
import sys
from pathlib import Path

import pytest

from conftest import shared_file

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


@pytest.mark.slow
def test_pendubot_design_choices_catch_pulses_without_false_alarms():
    data = shared_file("dfki_pendubot", "pendubot_perturbed_01.csv").parent
    import _pendubot as P
    import bench_detect_real as B

    P.DATA = data
    robot = P.identified_robot(data)
    plain = B.evaluate(robot, P.RUNS, B.DESIGNS["plain K=50"])
    full = B.evaluate(robot, P.RUNS, B.DESIGNS["+ CUSUM"])
    assert plain["pulses"] == full["pulses"] == 16
    assert plain["detected"] <= 1
    assert full["detected"] >= 5 and full["detected"] >= plain["detected"] + 4
    assert full["isolated"] == full["detected"]            # every one on the right joint
    assert full["false_alarms"] == 0
