"""Reproduce Table I of the soft-trunk paper on fditk's simulated trunk.

20 training logs per mode (30 s, 100 Hz), 40 test cases per fault mode (40 s, the
fault from a random ``t_c`` in [10, 25] s), FI rate and absolute FI time per mode.
Used by ``benchmarks/bench_bank.py``, ``examples/soft_trunk_fi.py`` and the tests.
"""
from __future__ import annotations

import numpy as np

from fditk.bank import IOLog, ObserverBank, fi_statistics

__all__ = ["PAPER_TABLE", "trunk_iolog", "training_logs", "run_table", "format_table",
           "fault_cases"]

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


def training_logs(n_per_mode=20, duration=30.0, seed=0, params=None) -> dict:
    """``{mode: [IOLog, ...]}``: ``n_per_mode`` simulated logs of ``duration`` s per mode
    (nominal and the four faults), seeded by ``(seed, mode index, log index)``."""
    from fditk_models import soft_trunk as st

    return {m: [trunk_iolog(st.trunk_log(m, duration=duration, seed=[seed, k, j],
                                         params=params)) for j in range(n_per_mode)]
            for k, m in enumerate(st.MODES)}


def fault_cases(n_cases=40, seed=10_000, params=None) -> dict:
    """``{mode: [(IOLog, t_c [s]), ...]}``: ``n_cases`` test cases for each of the four
    fault modes (a nominal stretch, then the fault from ``t_c``)."""
    from fditk_models import soft_trunk as st

    out = {}
    for k, mode in enumerate(st.FAULT_NUMBER):
        cases = []
        for s in range(n_cases):
            cols, tc = st.fault_case(mode, seed + 1000 * k + s, params=params)
            cases.append((trunk_iolog(cols), tc))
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
    from fditk_models import soft_trunk as st

    lines = [title] if title else []
    lines.append(f"{'faulty mode':<22} {'FI rate':>8} {'early':>6} {'mean':>8} {'max':>8} "
                 f"{'SD':>7}   paper: rate, mean, max, SD")
    for mode, s in table.items():
        p = PAPER_TABLE.get(mode, ("", np.nan, np.nan, np.nan))
        fmt = (lambda v: f"{v:8.2f}" if v is not None else f"{'-':>8}")
        lines.append(f"{st.FAULT_NUMBER.get(mode, '?')} {mode:<20} "
                     f"{s['isolated']:>3d} / {s['n']:<3d}{s['early']:>5d} {fmt(s['mean'])} "
                     f"{fmt(s['max'])} {fmt(s['sd'])[1:]}   {p[0]}, {p[1]}, {p[2]}, {p[3]} s")
    return "\n".join(lines)
