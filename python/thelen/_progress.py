"""A progress bar on stderr for long runs: percentage, elapsed time and time left.

Shown only on a terminal (``stream.isatty()``) and only once a run has
lasted ``delay`` seconds (short runs print nothing); silent with
``enabled=False`` (``--quiet``). A background thread redraws it every
``interval`` seconds so that the elapsed time moves while the core works
(the core reports no progress itself: a simulation reports per batch of
muscles, a file per block of rows). The time left is extrapolated from the
rate so far: ``elapsed * (total - done) / done``.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import IO, Any

__all__ = ["Progress"]


def _clock(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s" if seconds >= 10 else f"{seconds:.1f} s"
    m, s = divmod(int(round(seconds)), 60)
    if m < 60:
        return f"{m}:{s:02d}"
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}"


class Progress:
    """``with Progress("simulating 54 muscles", total) as bar: ... bar.update(done)``.

    ``unit`` names what ``done`` counts in the line (e.g. ``"muscle-s"``).
    """

    def __init__(self, label: str, total: float, *, unit: str = "", enabled: bool = True, stream: IO[str] | None = None,
                 delay: float = 1.0, interval: float = 0.25, width: int = 28) -> None:
        self.label = label
        self.total = float(total)
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        try:
            tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            tty = False
        self.enabled = enabled and tty
        self.delay = delay
        self.interval = interval
        self.width = width
        self.done = 0.0
        self.start = time.perf_counter()
        self.shown = False
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    # -- drawing ------------------------------------------------------------------------------
    def line(self, final: bool = False) -> str:
        """The text of the bar now."""
        elapsed = time.perf_counter() - self.start
        frac = min(1.0, self.done / self.total) if self.total > 0 else 0.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        if final:
            tail = f"done in {_clock(elapsed)}"
        elif 0 < self.done < self.total:
            tail = f"{_clock(elapsed)}, about {_clock(elapsed * (self.total - self.done) / self.done)} left"
        else:
            tail = f"{_clock(elapsed)}"
        return f"{self.label} [{bar}] {100 * frac:3.0f}%  {tail}"

    def _draw(self, final: bool = False) -> None:
        with self._lock:
            if not self.enabled:
                return
            if not final and time.perf_counter() - self.start < self.delay:
                return
            if final and not self.shown:
                return
            self.stream.write("\r" + self.line(final).ljust(78) + ("\n" if final else ""))
            self.stream.flush()
            self.shown = True

    def _tick(self) -> None:
        while not self._stop.wait(self.interval):
            self._draw()

    # -- use ----------------------------------------------------------------------------------------
    def update(self, done: float, total: float | None = None) -> None:
        """Set what is done (and, if it changed, the total)."""
        if total is not None:
            self.total = float(total)
        self.done = float(done)

    def __enter__(self) -> "Progress":
        self.start = time.perf_counter()
        if self.enabled:
            self._thread = threading.Thread(target=self._tick, name="thelen-progress", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if exc_type is None:
            self.done = self.total
            self._draw(final=True)
        elif self.shown and self.enabled:
            with self._lock:
                self.stream.write("\n")  # the error message goes on a line of its own
                self.stream.flush()

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.start
