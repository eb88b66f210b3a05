"""Reports: PNG figures and one self-contained HTML page (images embedded)."""
from __future__ import annotations

import base64
import html
import io
import sys
from pathlib import Path

from fditk.io.files import atomic_write

__all__ = ["Report", "new_figure", "save_figure"]


def new_figure(**kwargs):
    """A matplotlib Figure outside pyplot: drawn without a GUI, whatever the backend.

    Keyword arguments go to ``matplotlib.figure.Figure`` (e.g. ``figsize``).
    """
    from matplotlib.figure import Figure

    return Figure(**kwargs)


#: Points per drawn line above which :func:`line_points` keeps each bucket's extremes.
LINE_POINTS = 4000


def line_points(t, y, points: int = LINE_POINTS):
    """``(t, y)`` of a time series thinned for drawing: past ``points`` samples, each of
    ``points / 2`` equal buckets keeps its minimum and maximum in time order, so a line
    drawn a thousand pixels wide looks the same (every peak kept) at a fraction of the
    cost of drawing every sample of an hour-long log."""
    import numpy as np

    t, y = np.asarray(t), np.asarray(y)
    n = len(t)
    if n <= points:
        return t, y
    buckets = points // 2
    size = -(-n // buckets)
    pad = buckets * size - n
    yp = np.concatenate([y, np.full(pad, y[-1])]).reshape(buckets, size)
    lo, hi = np.argmin(yp, axis=1), np.argmax(yp, axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    base = np.arange(buckets) * size
    idx = np.minimum(np.stack([base + first, base + second], axis=1).ravel(), n - 1)
    return t[idx], y[idx]


def save_figure(fig, path, *, dpi=110) -> Path:
    """Write a matplotlib figure as PNG, atomically; a pyplot figure is closed afterwards.

    Returns
    -------
    Path
    """
    return atomic_write(path, _png(fig, dpi))


def _png(fig, dpi=110) -> bytes:
    """A figure's PNG bytes; a pyplot figure is closed afterwards."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close(fig)
    return buf.getvalue()


class Report:
    """Collects figures and tables, then writes ``DIR/*.png`` and ``DIR/report.html``.

    Parameters
    ----------
    folder : path
        Created if needed; files fditk writes there are replaced, nothing else is touched.
    title : str
    """

    def __init__(self, folder, title):
        self.folder = Path(folder)
        self.title = title
        self._parts = []
        self.files = []

    def heading(self, text):
        self._parts.append(f"<h2>{html.escape(text)}</h2>")

    def text(self, text):
        self._parts.append(f"<p>{html.escape(text)}</p>")

    def preformatted(self, text):
        self._parts.append(f"<pre>{html.escape(text)}</pre>")

    def table(self, header, rows, caption=None):
        cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
        head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in row)
                       + "</tr>" for row in rows)
        self._parts.append(f"<table>{cap}<tr>{head}</tr>{body}</table>")

    def figure(self, fig, name, caption=None):
        """Save a matplotlib figure as ``name.png`` (atomically) and embed it.

        A pyplot figure is closed afterwards; prefer :func:`new_figure`, which needs no
        backend.
        """
        png = _png(fig)
        path = atomic_write(self.folder / f"{name}.png", png)
        self.files.append(str(path))
        data = base64.b64encode(png).decode()
        cap = f"<figcaption>{html.escape(caption)}</figcaption>" if caption else ""
        self._parts.append(f'<figure><img alt="{html.escape(name)}" '
                           f'src="data:image/png;base64,{data}"/>{cap}</figure>')
        return path

    def plot(self, draw, name, caption=None, *, panels=1, width=10.0, height=1.7):
        """Draw ``draw(ax)`` on a new figure of ``panels`` stacked axes sharing the time axis
        (``ax``: one Axes for one panel, else the list), then :meth:`figure` it; e.g.
        ``rep.plot(result.plot, "residuals", panels=nv)``."""
        fig = new_figure(figsize=(width, height * panels + 1))
        axes = list(fig.subplots(panels, 1, sharex=True, squeeze=False)[:, 0])
        draw(axes[0] if panels == 1 else axes)
        return self.figure(fig, name, caption)

    def write(self, name="report.html") -> Path:
        """Write the page, ``report.html`` unless ``name`` says otherwise (atomically), and
        return its path."""
        path = self.folder / name
        css = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}"
               "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
               "padding:3px 8px;text-align:right}th{background:#eee}img{max-width:100%}"
               "pre{background:#f6f6f6;padding:.6em;overflow-x:auto}")
        page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>"
                f"{html.escape(self.title)}</title><style>{css}</style></head><body>"
                f"<h1>{html.escape(self.title)}</h1>{''.join(self._parts)}</body></html>")
        atomic_write(path, page)
        self.files.append(str(path))
        return path


def _fmt(c):
    if isinstance(c, float):
        return f"{c:.4g}"
    return str(c)
