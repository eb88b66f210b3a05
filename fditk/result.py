"""The result protocol: the four questions every public result of fditk answers.

A result is what a computation returns, and it is complete when it is returned: nothing
sets its attributes afterwards.  Every public result class derives from :class:`Result`
and answers

* ``to_dict()``: a JSON-ready dict of plain Python values (``json.dumps(d,
  allow_nan=False)`` works; a number that is not defined is ``None``): what the command
  line writes with ``--json``;
* ``summary()``: the text the command line prints;
* ``plot(ax=None)``: draws on ``ax`` (one matplotlib Axes, or a sequence of Axes where the
  figure has one panel per joint or mode; default: a new figure) and returns the **list of
  matplotlib artists** it drew (lines, patches, images, texts; a bar or error-bar
  container is given as its artists), ``artists[0].axes`` being where they are;
* ``report(folder, *, force=False)``: writes the PNG figures and one self-contained HTML
  page (the figures embedded) into ``folder`` and returns the page's path.  A folder that
  exists and is not empty is written into only with ``force=True`` (the command line's
  ``--force``); otherwise :class:`~fditk.errors.OutputExistsError`, before anything is
  drawn.  A report draws what the result holds and computes nothing else.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path

__all__ = ["Result", "report_folder", "artist_list", "stacked_axes"]


class Result(ABC):
    """Base of the public result classes: the protocol of :mod:`fditk.result`."""

    @abstractmethod
    def to_dict(self) -> dict:
        """JSON-ready dict (strict JSON: no NaN, ``None`` where a number is undefined)."""

    @abstractmethod
    def summary(self) -> str:
        """The text the command line prints."""

    @abstractmethod
    def plot(self, ax=None) -> list:
        """Draw the result on ``ax`` (default a new figure); returns the artists drawn."""

    @abstractmethod
    def report(self, folder, *, force: bool = False) -> Path:
        """Write PNG figures and one self-contained HTML page into ``folder``.

        Parameters
        ----------
        folder : path
            Created if needed; one that holds files only with ``force``.
        force : bool
            Write into a folder that already holds files (replacing fditk's).

        Returns
        -------
        Path
            The HTML page.

        Raises
        ------
        OutputExistsError
            ``folder`` holds files and ``force`` is False, or is a file (nothing is
            written).
        """


def report_folder(folder, force: bool = False) -> Path:
    """The rule for a report's folder: created if missing, written into when empty, a
    non-empty one only with ``force``.

    Raises
    ------
    OutputExistsError
        ``folder`` is a file, or exists with files in it and ``force`` is False, or cannot
        be made.
    """
    from fditk.io.files import plan_outputs

    return plan_outputs({"folder": folder}, folders=["folder"], force=force)["folder"]


def artist_list(*items) -> list:
    """The matplotlib artists of ``items`` (artists, lists of them, or containers such as
    ``ax.bar``'s and ``ax.errorbar``'s), as one flat list."""
    from matplotlib.artist import Artist
    from matplotlib.container import Container

    out = []
    for x in items:
        if isinstance(x, Artist):
            out.append(x)
        elif isinstance(x, Container):
            out += artist_list(*x.get_children())
        elif isinstance(x, (list, tuple)):
            out += artist_list(*x)
        elif x is not None:
            raise TypeError(f"not a matplotlib artist: {x!r}")
    return out


def stacked_axes(ax, n, *, height=1.7) -> list:
    """The axes ``ax`` given (one, or a sequence) as a list, or ``n`` new axes stacked in a
    new pyplot figure (sharing the time axis) when ``ax`` is None."""
    import numpy as np

    if ax is None:
        import matplotlib.pyplot as plt

        _, grid = plt.subplots(n, 1, figsize=(10, height * n + 1), sharex=True,
                               squeeze=False)
        return list(grid[:, 0])
    return list(np.atleast_1d(np.asarray(ax, dtype=object)).ravel())
