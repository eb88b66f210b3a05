"""Logs with other column names, and logs without velocities.

fditk reads ``t, q_<joint>, dq_<joint>, tau_<joint>``.  A log that names them otherwise
(``time, position_shoulder, velocity_shoulder, effort_shoulder``, or ``q1..q6``) is read
through a :class:`ColumnMap`, applied to the header right after the file is read and
before anything looks at a column::

    cmap = parse_columns("time=t,position_*=q_*,velocity_*=dq_*,effort_*=tau_*")
    log = read_robot_log("log.csv", columns=cmap)

and a log without ``dq_<joint>`` columns gets its velocities from its positions with
:func:`velocity_from_position` (``read_robot_log(..., velocity_from_position=True)``).
The command line's ``--columns`` and ``--velocity-from-position`` call the same two.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.errors import LogFormatError

__all__ = ["ColumnMap", "ColumnMappingError", "parse_columns", "rename_columns",
           "velocity_from_position", "DEFAULT_VELOCITY_CUTOFF", "SG_HALF_POWER"]

#: Default cut-off [Hz] of :func:`velocity_from_position`.
DEFAULT_VELOCITY_CUTOFF = 10.0
#: ``x = 2 pi f h`` where the local-quadratic derivative's gain ``3 (sin x - x cos x) / x^3``
#: (relative to the ideal ``j 2 pi f``) is ``1/sqrt(2)``: the window half-width for a
#: cut-off ``f_c`` is ``h = SG_HALF_POWER / (2 pi f_c)``.
SG_HALF_POWER = 1.8148229770

_RECIPE = ("give SOURCE=TARGET pairs separated by commas, '*' standing for the same text on "
           "both sides, e.g. time=t,position_*=q_*,velocity_*=dq_*,effort_*=tau_* (or a "
           ".toml / .json file of such pairs)")


class ColumnMappingError(LogFormatError):
    """A column mapping that cannot be applied: bad syntax, a source column the log does
    not have, or two source columns onto one name.  The message names the mapping and the
    column and says how to fix it."""


@dataclass(frozen=True)
class ColumnMap:
    """Renaming of a log's columns, ``SOURCE=TARGET`` rules in order.

    A rule's ``*`` (glob-style: one or more characters) is captured and put in place of
    the target's ``*``: ``position_*=q_*`` renames
    ``position_elbow`` to ``q_elbow``.  A rule without ``*`` renames one column.  When a
    column matches several rules, the one without ``*`` wins, then the one with the
    longest literal text (``qd*=dq_*`` beats ``q*=q_*`` on ``qd1``); two rules equally
    specific are an error.  Columns no rule matches keep their names.

    Attributes
    ----------
    rules : tuple of (str, str)
        ``(source pattern, target pattern)``.
    origin : str
        Where the mapping came from (the text or the file), for messages.
    """

    rules: tuple
    origin: str = ""
    _compiled: tuple = field(default=(), repr=False, compare=False)

    def __post_init__(self):
        comp = []
        for src, dst in self.rules:
            rx = re.compile("^" + "(.+)".join(re.escape(p) for p in src.split("*")) + "$")
            comp.append((src, dst, rx, src.count("*"), len(src.replace("*", ""))))
        object.__setattr__(self, "_compiled", tuple(comp))

    def __bool__(self):
        return bool(self.rules)

    def to_dict(self) -> dict:
        return {"rules": [list(r) for r in self.rules], "origin": self.origin}

    def _where(self):
        return f"column mapping {self.origin!r}" if self.origin else "column mapping"

    def apply(self, header, path="") -> list:
        """The header renamed.

        Parameters
        ----------
        header : sequence of str
            The log's column names.
        path : str
            The log, for messages.

        Raises
        ------
        ColumnMappingError
            A rule that matches no column, a column two equally specific rules match, or
            two columns renamed onto one name (or onto a name the log already has).
        """
        header = list(header)
        where = f"{path}: " if path else ""
        used = set()
        out = []
        for h in header:
            hits = []
            for k, (src, dst, rx, stars, literal) in enumerate(self._compiled):
                m = rx.match(h)
                if m:
                    hits.append(((stars == 0, literal), k, m))
            if not hits:
                out.append(h)
                continue
            hits.sort(key=lambda x: x[0], reverse=True)
            if len(hits) > 1 and hits[0][0] == hits[1][0]:
                a, b = (self.rules[hits[i][1]] for i in (0, 1))
                raise ColumnMappingError(
                    f"{where}{self._where()}: column {h!r} matches both {a[0]}={a[1]} and "
                    f"{b[0]}={b[1]}; make one of the patterns more specific (or name the "
                    "column in a rule of its own)")
            _, k, m = hits[0]
            used.add(k)
            target = self.rules[k][1]
            for g in m.groups():
                target = target.replace("*", g, 1)
            out.append(target)
        unused = [self.rules[k] for k in range(len(self.rules)) if k not in used]
        if unused:
            s, d = unused[0]
            raise ColumnMappingError(
                f"{where}{self._where()}: no column matches {s!r} (rule {s}={d}); the log's "
                f"columns are {header[:12]}{' ...' if len(header) > 12 else ''}: correct the "
                "source name or drop the rule")
        seen = {}
        for h, new in zip(header, out):
            if new in seen:
                raise ColumnMappingError(
                    f"{where}{self._where()}: columns {seen[new]!r} and {h!r} would both be "
                    f"named {new!r}; map them to different names (or drop one of the rules)")
            seen[new] = h
        return out


def _check_rule(src, dst, origin):
    where = f"column mapping {origin!r}"
    if not src or not dst:
        raise ColumnMappingError(f"{where}: empty name in {src}={dst}; {_RECIPE}")
    if "**" in src:
        raise ColumnMappingError(f"{where}: {src!r} has '**'; one '*' stands for any text")
    ns, nd = src.count("*"), dst.count("*")
    if nd and nd != ns:
        raise ColumnMappingError(
            f"{where}: the target {dst!r} has {nd} '*' and the source {src!r} {ns}; a "
            "target's '*' takes the text its source's '*' matched, so give both the same "
            "number (or none in the target: one column)")
    if ns and not nd:
        raise ColumnMappingError(
            f"{where}: {src}={dst} maps every column {src!r} matches onto the one name "
            f"{dst!r}; put a '*' in the target too (e.g. {src}={dst}*)")


def _rules_from_pairs(pairs, origin):
    rules, seen = [], set()
    for src, dst in pairs:
        if not isinstance(src, str) or not isinstance(dst, str):
            raise ColumnMappingError(f"column mapping {origin!r}: {src!r} = {dst!r} is not a "
                                     "pair of column names (strings); " + _RECIPE)
        src, dst = src.strip(), dst.strip()
        _check_rule(src, dst, origin)
        if src in seen:
            raise ColumnMappingError(f"column mapping {origin!r}: {src!r} is mapped twice; "
                                     "give each source one target")
        seen.add(src)
        rules.append((src, dst))
    if not rules:
        raise ColumnMappingError(f"column mapping {origin!r} has no rule; " + _RECIPE)
    return ColumnMap(tuple(rules), origin)


def _read_map_file(path: Path):
    try:
        if path.stat().st_size > 1 << 20:
            raise ColumnMappingError(f"{path}: larger than 1 MiB, not a column mapping")
        text = path.read_text("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ColumnMappingError(f"{path}: cannot read the column mapping ({exc})") from None
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import tomllib

            data = tomllib.loads(text)
    except (ValueError, RecursionError) as exc:
        raise ColumnMappingError(f"{path}: not a valid {path.suffix[1:].upper()} column "
                                 f"mapping ({exc}); write SOURCE = TARGET pairs, e.g. "
                                 '"position_*" = "q_*"') from None
    if isinstance(data, dict) and set(data) == {"columns"} and isinstance(data["columns"], dict):
        data = data["columns"]
    if not isinstance(data, dict):
        raise ColumnMappingError(f"{path}: a column mapping is a table of SOURCE = TARGET "
                                 'pairs, e.g. "position_*" = "q_*"')
    return _rules_from_pairs(data.items(), str(path))


def parse_columns(spec) -> ColumnMap | None:
    """A :class:`ColumnMap` from its text, a mapping file, a dict or ``None``.

    Parameters
    ----------
    spec : str, path, dict, ColumnMap or None
        ``"time=t,position_*=q_*,velocity_*=dq_*,effort_*=tau_*"``; or the path of a
        ``.toml`` / ``.json`` file of ``SOURCE = TARGET`` pairs (at top level or in a
        ``[columns]`` table); or a ``{source: target}`` dict.

    Raises
    ------
    ColumnMappingError
        Bad syntax (a pair without ``=``, empty names, a ``*`` on one side only), a source
        given twice, an unreadable or invalid file.
    """
    if spec is None or isinstance(spec, ColumnMap):
        return spec
    if isinstance(spec, dict):
        return _rules_from_pairs(spec.items(), "dict")
    text = str(spec).strip()
    path = Path(text)
    if path.suffix.lower() in (".toml", ".json") and "=" not in text:
        if not path.is_file():
            raise ColumnMappingError(f"{path}: no such column-mapping file; give its path, or "
                                     "the mapping itself, e.g. time=t,position_*=q_*")
        return _read_map_file(path)
    pairs = []
    for item in text.split(","):
        if not item.strip():
            continue
        if item.count("=") != 1:
            raise ColumnMappingError(f"column mapping {text!r}: {item.strip()!r} is not "
                                     f"SOURCE=TARGET; {_RECIPE}")
        pairs.append(tuple(item.split("=")))
    return _rules_from_pairs(pairs, text)


def rename_columns(header, columns, path="") -> list:
    """``header`` renamed by ``columns`` (anything :func:`parse_columns` takes; ``None``:
    unchanged).  The one function the readers and the command line share."""
    cmap = parse_columns(columns)
    return list(header) if not cmap else cmap.apply(header, path)


def velocity_from_position(t, q, cutoff=DEFAULT_VELOCITY_CUTOFF):
    """Joint velocities from positions: a Savitzky–Golay differentiator on the log's own
    (possibly non-uniform) time stamps.

    At each sample ``t_i`` a quadratic ``a + b (t - t_i) + c (t - t_i)^2`` is fitted by
    least squares to the positions within ``|t - t_i| <= h`` (at least two samples on each
    side that exists), and ``dq_i = b``.  Irregular sampling is handled exactly, since the
    fit uses the real times; near the ends the window is one-sided.  On a uniform grid, away
    from the ends, the gain relative to the exact derivative at frequency ``f`` is
    ``3 (sin x - x cos x) / x^3`` with ``x = 2 pi f h``: zero phase (no delay), -3 dB at
    the cut-off ``f_c = 1.8148 / (2 pi h)``, so ``h = 0.2888 / f_c`` (28.9 ms for the
    default 10 Hz), and 1 - x^2/10 well below it (0.3 % at 1 Hz).  The error on a smooth
    motion is ``q''' h^2 / 10`` (the window's curvature), and white position noise of
    standard deviation ``s`` at step ``dt`` gives velocity noise
    ``s / sqrt(sum_k (k dt)^2)`` ~ ``s sqrt(3 / (2 h^3 / dt))``.

    Parameters
    ----------
    t : (n,) array, s
        Strictly increasing.
    q : (n, nv) array, rad or m
    cutoff : float, Hz
        The -3 dB frequency ``f_c`` (default :data:`DEFAULT_VELOCITY_CUTOFF`); choose it
        above the motion's bandwidth and below the position noise's.

    Returns
    -------
    dq : (n, nv) array, rad/s or m/s
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    one = q.ndim == 1
    q = q.reshape(len(t), -1)
    if not (np.isfinite(cutoff) and cutoff > 0):
        raise LogFormatError(f"cutoff={cutoff!r} must be a positive, finite frequency in Hz "
                             f"(default {DEFAULT_VELOCITY_CUTOFF:g})")
    n = len(t)
    if n < 3:
        raise LogFormatError(f"velocity from position needs at least 3 samples, got {n}")
    h = SG_HALF_POWER / (2 * np.pi * cutoff)
    lo = np.searchsorted(t, t - h, "left")
    hi = np.searchsorted(t, t + h, "right") - 1
    i = np.arange(n)
    m = int(max(2, np.max(i - lo), np.max(hi - i)))
    offs = np.arange(-m, m + 1)
    dq = np.empty_like(q)
    block = max(1, int(4e5 // ((2 * m + 1) * max(1, q.shape[1]))))    # ~3 MB per array
    for a in range(0, n, block):
        rows = i[a:a + block]
        k = rows[:, None] + offs[None, :]
        inside = (k >= 0) & (k < n)
        kc = np.clip(k, 0, n - 1)
        tau = (t[kc] - t[rows][:, None]) / h
        w = inside & ((np.abs(tau) <= 1.0 + 1e-12) | (np.abs(offs)[None, :] <= 2))
        w = w.astype(float)
        S = [np.sum(w * tau ** p, axis=1) for p in range(5)]
        A = np.stack([np.stack(S[0:3], -1), np.stack(S[1:4], -1), np.stack(S[2:5], -1)], -2)
        dqk = q[kc] - q[rows][:, None, :]                       # (b, w, nv)
        rhs = np.stack([np.einsum("bw,bwj->bj", w * tau ** p, dqk) for p in range(3)], 1)
        coef = np.linalg.solve(A, rhs)                          # (b, 3, nv)
        dq[a:a + block] = coef[:, 1, :] / h
    return dq[:, 0] if one else dq
