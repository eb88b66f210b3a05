"""Where a diagnosis spends its time: wall and CPU seconds per phase."""
from __future__ import annotations

import time

__all__ = ["PHASES", "PhaseClock"]

#: The phases of a diagnosis, in the order they run.
PHASES = ("gain choice", "residual", "regressors", "filtering", "gram", "selection",
          "refinement", "full model", "joint estimate", "residual after", "report")


class PhaseClock:
    """Wall (``time.perf_counter``) and CPU (``time.process_time``: every thread of this
    process) seconds accumulated per phase; :meth:`lap` closes the running phase."""

    def __init__(self):
        self.seconds = {}
        self._wall, self._cpu = time.perf_counter(), time.process_time()

    def lap(self, phase: str) -> None:
        """Add the time since the last lap to ``phase``."""
        wall, cpu = time.perf_counter(), time.process_time()
        w, c = self.seconds.get(phase, (0.0, 0.0))
        self.seconds[phase] = (w + wall - self._wall, c + cpu - self._cpu)
        self._wall, self._cpu = wall, cpu

    def to_dict(self) -> dict:
        """``{phase: {"wall_s", "cpu_s"}}`` in the order of :data:`PHASES`."""
        order = [p for p in PHASES if p in self.seconds] + \
            [p for p in self.seconds if p not in PHASES]
        return {p: {"wall_s": self.seconds[p][0], "cpu_s": self.seconds[p][1]} for p in order}
