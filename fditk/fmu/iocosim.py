"""Open-loop co-simulation of a plant FMU that holds no robot model (e.g. the soft trunk
fditk exports): exciting commands on its ``u_<i>`` inputs, its ``y_<name>`` outputs
recorded as an I/O log (``t, u_*, y_*``, the layout ``fditk bank learn`` reads)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.errors import FMUError, SimulationError
from fditk.fmu.stepping import open_plant
from fditk.result import Result, report_folder, stacked_axes

__all__ = ["IOCosimResult", "is_io_plant", "cosimulate_io"]


@dataclass
class IOCosimResult(Result):
    """An open-loop run of an I/O plant FMU.

    Attributes
    ----------
    t : (n,) array, s
    u : (n, nu) array
        The commands (held over each sample).
    y : (n, ny) array
        The outputs at the sample times.
    inputs, outputs : list of str
        Their FMU names (``u_*``, ``y_*``).
    fmu : str
    plant : str
        The plant file the FMU carries (e.g. ``soft_trunk.toml``).
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    inputs: list
    outputs: list
    fmu: str = ""
    plant: str = ""
    notes: list = field(default_factory=list)

    def columns(self) -> dict:
        cols = {"t": self.t}
        cols.update({n: self.u[:, i] for i, n in enumerate(self.inputs)})
        cols.update({n: self.y[:, i] for i, n in enumerate(self.outputs)})
        return cols

    def summary(self) -> str:
        lines = [f"co-simulated {self.fmu} ({self.plant}) open loop for "
                 f"{float(self.t[-1] - self.t[0]):g} s ({self.t.size} samples), exciting "
                 f"{', '.join(self.inputs)}"]
        for i, n in enumerate(self.outputs):
            lines.append(f"  {n:8s} range {self.y[:, i].min():+.4g} .. {self.y[:, i].max():+.4g}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The JSON of ``fditk cosim`` on an I/O plant (strict: no NaN)."""
        from fditk.io.files import jsonable

        return jsonable({"fmu": self.fmu, "plant": self.plant, "samples": int(self.t.size),
                         "duration_s": float(self.t[-1]), "inputs": list(self.inputs),
                         "outputs": list(self.outputs),
                         "output_range": {n: [float(self.y[:, i].min()),
                                              float(self.y[:, i].max())]
                                          for i, n in enumerate(self.outputs)}})

    def plot(self, ax=None) -> list:
        """The commands (top) and the outputs (bottom) over time; ``ax``: two Axes, or one
        for both (default: a new figure).  Returns the lines, commands first."""
        axes = stacked_axes(ax, 2, height=2.2)
        top, bottom = axes[0], axes[-1]
        lines = []
        for i, n in enumerate(self.inputs):
            lines += top.plot(self.t, self.u[:, i], lw=0.8, label=n)
        for i, n in enumerate(self.outputs):
            lines += bottom.plot(self.t, self.y[:, i], lw=0.8, label=n)
        for a in {id(a): a for a in axes}.values():
            a.legend(loc="upper right", fontsize="x-small", ncol=2)
            a.grid(True, alpha=0.3)
        top.set_title(f"{self.plant or self.fmu}: commands u and outputs y", fontsize="small")
        bottom.set_xlabel("t [s]")
        return lines

    def report(self, folder, *, force: bool = False) -> Path:
        """Write ``iocosim.png`` and ``report.html`` (the outputs' ranges and the figure)
        into ``folder`` (:meth:`fditk.result.Result.report`)."""
        from fditk.report import Report

        rep = Report(report_folder(folder, force), f"Open-loop co-simulation: {self.fmu}")
        rep.preformatted(self.summary())
        rep.table(["output", "min", "max"],
                  [[n, float(self.y[:, i].min()), float(self.y[:, i].max())]
                   for i, n in enumerate(self.outputs)])
        rep.plot(self.plot, "iocosim", "the exciting commands and the plant's outputs",
                 panels=2, height=2.2)
        return rep.write()


def is_io_plant(fmu_path) -> bool:
    """True for an FMU fditk exported from a plant package (a plant file inside, no robot
    model), with ``u_*`` inputs and ``y_*`` outputs."""
    plant = open_plant(fmu_path)
    try:
        return plant.fditk_model() is None and plant.fditk_plant_file() is not None and \
            any(n.startswith("u_") for n in plant.vr)
    finally:
        plant.close()


def cosimulate_io(fmu_path, *, duration=10.0, dt=1e-2, rng=0, substeps=10) -> IOCosimResult:
    """Drive every ``u_<i>`` input with 0.5 plus a random three-sine multisine (0.1-0.8 Hz,
    within [0.1, 0.9]) and record every ``y_*`` output at the sample times.

    Parameters
    ----------
    fmu_path : path
    duration, dt : float, s
    rng : int
        Seed of the multisine.
    substeps : int
        RK4 steps per sample of a model-exchange FMU.
    """
    duration, dt = float(duration), float(dt)
    if not (np.isfinite(duration) and duration > 0 and np.isfinite(dt) and 0 < dt <= duration):
        raise SimulationError(f"duration={duration:g} s, dt={dt:g} s: give 0 < dt <= duration",
                              parameter=("duration", "dt"))
    plant = open_plant(fmu_path)
    try:
        pf = plant.fditk_plant_file()
        inputs = sorted(n for n in plant.vr if n.startswith("u_"))
        outputs = [n for n in plant.vr if n.startswith("y_")]
        if not inputs or not outputs:
            raise FMUError(f"{fmu_path}: no u_* inputs or y_* outputs to co-simulate open loop")
        t = np.arange(0.0, duration + dt / 2, dt)
        gen = np.random.default_rng(rng)
        U = np.empty((t.size, len(inputs)))
        for i in range(len(inputs)):
            f = gen.uniform(0.1, 0.8, 3)
            a = gen.dirichlet(np.ones(3)) * 0.4
            ph = gen.uniform(0, 2 * np.pi, 3)
            U[:, i] = 0.5 + (a * np.sin(2 * np.pi * f * t[:, None] + ph)).sum(1)
        Y = np.empty((t.size, len(outputs)))
        for k in range(t.size):
            plant.set(inputs, U[k])
            Y[k] = plant.get(outputs)
            if not np.all(np.isfinite(Y[k])):
                raise SimulationError(f"the co-simulation diverged at t = {t[k]:.6g} s; lower "
                                      f"dt (now {dt:g} s)")
            if k + 1 < t.size:
                plant.step(t[k + 1] - t[k], substeps)
        return IOCosimResult(t, U, Y, inputs, outputs, fmu=str(fmu_path),
                             plant=pf[0] if pf else Path(str(fmu_path)).stem)
    finally:
        plant.close()
