"""The one-line progress bar of the long commands (``run``'s trials, ``sweep``'s tasks).

It writes to stderr, so the tables a command prints to stdout stay clean when piped.
"""

from __future__ import annotations

import collections
import sys
import time
from typing import TextIO

__all__ = ["Progress", "hms"]

#: Statuses the bar counts aloud when they occur (a run's trials and a sweep's tasks).
FAILED = ("error", "timeout")


def hms(seconds: float) -> str:
    """``seconds`` [s] as a short clock: ``42.0s`` under a minute, then ``3m05s``, ``2h07m``."""
    if seconds < 60:
        return f"{seconds:.1f}s"
    s = round(seconds)
    return f"{s // 3600}h{s // 60 % 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Progress:
    """``label done/total [####----] elapsed, ETA left (n error)`` on one line of stderr.

    The ETA uses the rate since the first result, so worker start-up (a process pool,
    a Dask cluster) does not inflate it; failed results are counted on the line.
    """

    def __init__(self, total: int, label: str, stream: TextIO | None = None, width: int = 24):
        self.total, self.label, self.width = total, label, width
        self.stream = stream
        self.done = 0
        self.counts: collections.Counter[str] = collections.Counter()
        self.t0 = time.perf_counter()
        self.t_first: float | None = None

    def step(self, status: str = "ok", note: str = "") -> None:
        """Count one finished item of ``status`` and redraw the line (``note`` at its end)."""
        now = time.perf_counter()
        self.done += 1
        self.counts[status] += 1
        if self.t_first is None:
            self.t_first = now
        elapsed = now - self.t0
        per_item = (now - self.t_first) / (self.done - 1) if self.done > 1 else elapsed
        eta = per_item * max(self.total - self.done, 0)
        fill = int(self.width * min(self.done, self.total) / max(self.total, 1))
        bar = "#" * fill + "-" * (self.width - fill)
        bad = ", ".join(f"{self.counts[s]} {s}" for s in FAILED if self.counts[s])
        end = "\n" if self.done >= self.total else ""
        print(f"\r{self.label} {self.done}/{self.total} [{bar}] {hms(elapsed)}, ETA {hms(eta)}"
              f"{f' ({bad})' if bad else ''}{f' {note}' if note else ''}   ",
              end=end, file=self.stream or sys.stderr, flush=True)
