"""A tiny progress bar for long work: on stderr, and only when stderr is a terminal.

Data go to stdout and must stay clean, and logs redirected to a file must not
fill with carriage returns, so the bar draws itself only on an interactive
stream and erases itself when done. No dependency (tqdm is not required)::

    from optdesign._progress import Progress

    with Progress(total=len(chunks), desc="sampling") as bar:
        for chunk in chunks:
            work(chunk)
            bar.update()

Set the environment variable ``OPTDESIGN_NO_PROGRESS=1`` to silence it.
"""

from __future__ import annotations

import os
import sys
import time
from typing import IO, Iterable, Iterator, TypeVar

__all__ = ["Progress", "progress", "progress_enabled", "note"]

T = TypeVar("T")


def progress_enabled(stream: IO[str] | None = None) -> bool:
    """True when a bar should be drawn on ``stream`` (default ``sys.stderr``).

    Parameters
    ----------
    stream : text stream, optional

    Returns
    -------
    bool
        ``stream.isatty()``, unless ``OPTDESIGN_NO_PROGRESS`` is set.
    """
    if os.environ.get("OPTDESIGN_NO_PROGRESS"):
        return False
    s = sys.stderr if stream is None else stream
    try:
        return bool(s.isatty())
    except (AttributeError, ValueError):  # closed or not a real stream
        return False


class Progress:
    """A progress bar of ``total`` steps drawn on a terminal stream.

    Parameters
    ----------
    total : int
        Number of steps (0 or less: an open-ended counter).
    desc : str
        Label before the bar.
    stream : text stream, optional
        Default ``sys.stderr``.
    enabled : bool, optional
        Force drawing on or off; default :func:`progress_enabled`.
    min_interval : float
        Seconds between redraws (the last step is always drawn).
    width : int
        Characters of the bar itself.
    """

    def __init__(self, total: int, desc: str = "", stream: IO[str] | None = None,
                 enabled: bool | None = None, min_interval: float = 0.1, width: int = 30) -> None:
        self.total = int(total)
        self.desc = desc
        self.stream = sys.stderr if stream is None else stream
        self.enabled = progress_enabled(self.stream) if enabled is None else bool(enabled)
        self.min_interval = float(min_interval)
        self.width = int(width)
        self.n = 0
        self._t0 = time.monotonic()
        self._last = -float("inf")
        self._drawn = 0

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` steps and redraw if enough time has passed."""
        self.n += n
        now = time.monotonic()
        if self.enabled and (now - self._last >= self.min_interval or self.n >= self.total > 0):
            self._last = now
            self._draw(now)

    def render(self, now: float | None = None) -> str:
        """The text of the bar at this point (without carriage return)."""
        elapsed = (time.monotonic() if now is None else now) - self._t0
        label = f"{self.desc}: " if self.desc else ""
        if self.total > 0:
            frac = min(1.0, self.n / self.total)
            fill = int(round(frac * self.width))
            bar = "#" * fill + "." * (self.width - fill)
            return f"{label}[{bar}] {self.n}/{self.total} {elapsed:.1f}s"
        return f"{label}{self.n} {elapsed:.1f}s"

    def _draw(self, now: float) -> None:
        text = self.render(now)
        pad = max(0, self._drawn - len(text))
        try:
            self.stream.write("\r" + text + " " * pad)
            self.stream.flush()
        except (OSError, ValueError):
            self.enabled = False
            return
        self._drawn = len(text)

    def close(self) -> None:
        """Erase the bar (the terminal line is left empty)."""
        if self.enabled and self._drawn:
            try:
                self.stream.write("\r" + " " * self._drawn + "\r")
                self.stream.flush()
            except (OSError, ValueError):
                pass
        self._drawn = 0
        self.enabled = False

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress(iterable: Iterable[T], total: int | None = None, desc: str = "",
             stream: IO[str] | None = None, enabled: bool | None = None) -> Iterator[T]:
    """Iterate over ``iterable`` with a :class:`Progress` bar (``total`` from ``len`` if omitted).

    Parameters
    ----------
    iterable : iterable
    total : int, optional
    desc : str
    stream : text stream, optional
    enabled : bool, optional

    Yields
    ------
    The items of ``iterable``.
    """
    if total is None:
        try:
            total = len(iterable)  # type: ignore[arg-type]
        except TypeError:
            total = 0
    with Progress(total, desc, stream=stream, enabled=enabled) as bar:
        for item in iterable:
            yield item
            bar.update()


def note(text: str, stream: IO[str] | None = None) -> None:
    """One line ``optdesign: <text>`` on stderr, when a progress bar would be drawn there.

    For the stages of a long call (which step of a search runs, how much of a cell is
    feasible), so that a first solve in a cell that takes half a minute says what it does.
    Nothing is written to a file or a pipe, nor with ``OPTDESIGN_NO_PROGRESS`` set.
    """
    s = sys.stderr if stream is None else stream
    if progress_enabled(s):
        s.write(f"optdesign: {' '.join(text.split())}\n")
        s.flush()
