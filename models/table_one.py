"""Reproduce Table I of the soft-trunk paper on fditk's simulated soft plants.

20 training logs per mode (30 s, 100 Hz), 40 test cases per fault mode (40 s, the
fault from a random ``t_c`` in [10, 25] s), FI rate and absolute FI time per mode, on
the planar trunk (``plant="trunk"``, :mod:`fditk_models.soft_trunk`) or the
three-segment arm in 3D (``plant="arm3d"``, :mod:`fditk_models.soft_arm3d`).
Used by ``benchmarks/bench_bank.py``, ``examples/soft_trunk_fi.py`` and the tests.
"""
from __future__ import annotations

import numpy as np

from fditk.bank import IOLog, ObserverBank, fi_statistics

__all__ = ["PAPER_TABLE", "PAPER_FAULT", "trunk_iolog", "plant_iolog", "training_logs",
           "run_table", "format_table", "fault_cases", "plant_module"]

#: The paper's fault of each of the arm's modes (same fault numbers, same Table I row).
PAPER_FAULT = {"seg2_blocked": "tube1_blocked", "seg3_blocked": "tube2_blocked",
               "pump_gain": "pump_voltage", "marker_displaced": "sensor_displaced"}


def plant_module(plant="trunk"):
    """The plant's module: ``"trunk"`` (soft_trunk) or ``"arm3d"`` (soft_arm3d)."""
    if plant == "arm3d":
        from fditk_models import soft_arm3d

        return soft_arm3d
    if plant == "trunk":
        from fditk_models import soft_trunk

        return soft_trunk
    raise ValueError(f"unknown plant {plant!r}; choose trunk or arm3d")


def _log(plant, mode, **kw):
    mod = plant_module(plant)
    return (mod.arm_log if plant == "arm3d" else mod.trunk_log)(mode, **kw)


def plant_iolog(cols, plant="trunk", path="") -> IOLog:
    """A plant's columns as an :class:`IOLog` (outputs and inputs in the plant's order)."""
    mod = plant_module(plant)
    return IOLog(cols["t"], np.column_stack([cols["y_" + n] for n in mod.OUTPUTS]),
                 np.column_stack([cols["u_" + n] for n in mod.INPUTS]), list(mod.OUTPUTS),
                 list(mod.INPUTS), path)

#: The paper's Table I: mode -> (FI rate, mean, max, SD) [s].
PAPER_TABLE = {"tube1_blocked": ("40 / 40", 3.44, 4.88, 0.52),
               "tube2_blocked": ("40 / 40", 3.34, 4.94, 0.70),
               "pump_voltage": ("36 / 40", 4.78, 6.16, 0.48),
               "sensor_displaced": ("39 / 40", 1.28, 1.59, 0.11)}


def trunk_iolog(cols, path="") -> IOLog:
    """The trunk's columns ``{"t", "y_<output>", "u_<input>", ...}`` as an :class:`IOLog`
    (outputs and inputs in the trunk's order; other columns dropped)."""
    from fditk_models import soft_trunk as st

    return IOLog(cols["t"], np.column_stack([cols["y_" + n] for n in st.OUTPUTS]),
                 np.column_stack([cols["u_" + n] for n in st.INPUTS]), list(st.OUTPUTS),
                 list(st.INPUTS), path)


def training_logs(n_per_mode=20, duration=30.0, seed=0, params=None, plant="trunk",
                  modes=None) -> dict:
    """``{mode: [IOLog, ...]}``: ``n_per_mode`` simulated logs of ``duration`` s per mode
    (nominal and the four faults, or ``modes``), seeded by ``(seed, mode index, log
    index)``."""
    mod = plant_module(plant)
    return {m: [plant_iolog(_log(plant, m, duration=duration, seed=[seed, k, j],
                                 params=params), plant) for j in range(n_per_mode)]
            for k, m in enumerate(mod.MODES) if modes is None or m in modes}


def fault_cases(n_cases=40, seed=10_000, params=None, plant="trunk") -> dict:
    """``{mode: [(IOLog, t_c [s]), ...]}``: ``n_cases`` test cases for each of the four
    fault modes (a nominal stretch, then the fault from ``t_c``)."""
    mod = plant_module(plant)
    out = {}
    for k, mode in enumerate(mod.FAULT_NUMBER):
        cases = []
        for s in range(n_cases):
            cols, tc = mod.fault_case(mode, seed + 1000 * k + s, params=params)
            cases.append((plant_iolog(cols, plant), tc))
        out[mode] = cases
    return out


def run_table(bank: ObserverBank, cases, accept=None) -> dict:
    """FI statistics per fault mode (see :func:`fditk.bank.fi_statistics`).

    ``accept`` maps a true mode to the names that count as correct (default: itself).
    """
    table = {}
    for mode, items in cases.items():
        res = [bank.isolate(lg) for lg, _ in items]
        ok = (accept or {}).get(mode, mode)
        table[mode] = fi_statistics(res, ok, [tc for _, tc in items])
    return table


def format_table(table, title="") -> str:
    """The table of :func:`run_table` next to the paper's numbers, as text."""
    from fditk_models import soft_arm3d as sa
    from fditk_models import soft_trunk as st

    numbers = {**st.FAULT_NUMBER, **sa.FAULT_NUMBER}
    lines = [title] if title else []
    lines.append(f"{'faulty mode':<22} {'FI rate':>8} {'early':>6} {'mean':>8} {'max':>8} "
                 f"{'SD':>7}   paper: rate, mean, max, SD")
    for mode, s in table.items():
        p = PAPER_TABLE.get(PAPER_FAULT.get(mode, mode), ("", np.nan, np.nan, np.nan))
        fmt = (lambda v: f"{v:8.2f}" if v is not None else f"{'-':>8}")
        lines.append(f"{numbers.get(mode, '?')} {mode:<20} "
                     f"{s['isolated']:>3d} / {s['n']:<3d}{s['early']:>5d} {fmt(s['mean'])} "
                     f"{fmt(s['max'])} {fmt(s['sd'])[1:]}   {p[0]}, {p[1]}, {p[2]}, {p[3]} s")
    return "\n".join(lines)
