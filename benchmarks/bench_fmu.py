"""Speed of the three FMU kinds of the planar 2R robot, stepped from Python with fmpy.

One run of 2 s at a 1 ms communication step, torques set every step, states read back:
the FMI 3.0 model-exchange FMU integrated by fditk's RK4 in Python (4 substeps, as
``fditk cosim --substeps 4``), and the FMI 3.0 / FMI 2.0 co-simulation FMUs with RK4 in
C inside (``rk4_step`` = 0.25 ms: the same 4 substeps).  Prints seconds per simulated
second and the ratio to model exchange, measured in one run (the machine may be loaded).

``python benchmarks/bench_fmu.py``
"""
import tempfile
import time
from pathlib import Path

import numpy as np

import fditk
from fditk.fmu.export import export_robot_fmu
from fditk.fmu.stepping import open_plant


def run(path, n=2000, h=1e-3):
    plant = open_plant(path)
    try:
        t0 = time.perf_counter()
        for k in range(n):
            plant.set(["tau_joint1", "tau_joint2"], [np.sin(k * h), 0.5])
            plant.step(h, 4)
            plant.read(["joint1", "joint2"])
        return time.perf_counter() - t0
    finally:
        plant.close()


def main():
    robot = fditk.load_robot("planar_2r")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for kind, what in (("me3", "FMI 3.0 model exchange, RK4 in Python"),
                           ("cs3", "FMI 3.0 co-simulation, RK4 in C"),
                           ("cs2", "FMI 2.0 co-simulation, RK4 in C")):
            p = export_robot_fmu(robot, Path(tmp) / f"r_{kind}.fmu", kind=kind)
            rows.append((kind, what, run(p) / 2.0))
    base = rows[0][2]
    print(f"{'kind':5s}  {'what':40s}  {'s per simulated s':>18s}  {'vs me3':>7s}")
    for kind, what, s in rows:
        print(f"{kind:5s}  {what:40s}  {s:18.3f}  {base / s:6.1f}x")


if __name__ == "__main__":
    main()
