"""One progress bar for long work (reports, sweeps): on stderr, silent when it is not a terminal."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """``label [####....] k/n  elapsed, ETA  what`` on one line.

    Parameters
    ----------
    total : int
        Number of steps.
    label : str
        Shown before the bar.
    stream : file, optional
        Default ``sys.stderr``.
    enabled : bool, optional
        ``None`` (default): shown when ``stream`` is a terminal; ``True``: always; ``False``: never.
    """

    def __init__(self, total: int, label: str, stream: TextIO | None = None, enabled: bool | None = None) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.enabled = bool(self.stream.isatty()) if enabled is None else enabled
        self.total, self.label, self.count, self.start = max(int(total), 1), label, 0, time.monotonic()

    def step(self, what: str = "") -> None:
        """Advance by one step and show ``what``."""
        self.count = min(self.count + 1, self.total)
        if self.enabled:
            elapsed = time.monotonic() - self.start
            eta = elapsed / self.count * (self.total - self.count)
            filled = int(24 * self.count / self.total)
            self.stream.write(
                f"\r{self.label} [{'#' * filled}{'.' * (24 - filled)}] {self.count}/{self.total} "
                f"{elapsed:6.1f} s, ETA {eta:6.1f} s {what[:40]:<40}"
            )
            self.stream.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
