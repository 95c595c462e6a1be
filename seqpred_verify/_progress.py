"""One progress display for long work (reports, sweeps), on stderr.

On a terminal it is a bar redrawn in place. Elsewhere (CI logs, redirected runs) it is silent by default; the
command line turns on plain log lines there (:func:`log_lines`), so that a log shows the work advancing: one
line per step at most every ``interval`` seconds, and always the last step.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from typing import TextIO

__all__ = ["Progress", "log_lines"]

_LINES = [False]


@contextlib.contextmanager
def log_lines(enabled: bool = True) -> Iterator[None]:
    """Within the block, progress that is not on a terminal is written as plain log lines (the CLI's setting)."""
    before = _LINES[0]
    _LINES[0] = enabled
    try:
        yield
    finally:
        _LINES[0] = before


class Progress:
    """``label [####....] k/n  elapsed, ETA  what`` on a terminal; ``label: k/n (elapsed, ETA) what`` lines elsewhere.

    Parameters
    ----------
    total : int
        Number of steps.
    label : str
        Shown before the bar.
    stream : file, optional
        Default ``sys.stderr``.
    enabled : bool, optional
        ``None`` (default): a bar on a terminal, log lines elsewhere inside :func:`log_lines`, else nothing;
        ``True``: a bar on a terminal, else log lines; ``False``: never.
    interval : float
        Least seconds between two log lines (the first and the last step are always written).
    """

    def __init__(
        self,
        total: int,
        label: str,
        stream: TextIO | None = None,
        enabled: bool | None = None,
        interval: float = 2.0,
    ) -> None:
        self.stream = sys.stderr if stream is None else stream
        tty = bool(getattr(self.stream, "isatty", lambda: False)())
        if enabled is False:
            self.mode = "off"
        elif tty:
            self.mode = "bar"
        else:
            self.mode = "lines" if (enabled or _LINES[0]) else "off"
        self.enabled = self.mode != "off"
        self.total, self.label, self.count, self.start = max(int(total), 1), label, 0, time.monotonic()
        self.interval, self._last_line, self._written = interval, -float("inf"), -1

    def step(self, what: str = "", advance: int = 1) -> None:
        """Advance by ``advance`` steps (default one) and show ``what``."""
        self.count = min(self.count + max(int(advance), 0), self.total)
        if self.mode == "off":
            return
        now = time.monotonic()
        elapsed = now - self.start
        eta = elapsed / self.count * (self.total - self.count) if self.count else 0.0
        if self.mode == "bar":
            filled = int(24 * self.count / self.total)
            self.stream.write(
                f"\r{self.label} [{'#' * filled}{'.' * (24 - filled)}] {self.count}/{self.total} "
                f"{elapsed:6.1f} s, ETA {eta:6.1f} s {what[:40]:<40}"
            )
        elif self.count == self.total or self._written < 0 or now - self._last_line >= self.interval:
            tail = f" {what}" if what else ""
            self.stream.write(f"{self.label}: {self.count}/{self.total} ({elapsed:.1f} s, ETA {eta:.0f} s){tail}\n")
            self._last_line, self._written = now, self.count
        self.stream.flush()

    def close(self) -> None:
        """End the display (a bar's line; a last log line if the last step was not written)."""
        if self.mode == "bar":
            self.stream.write("\n")
        elif self.mode == "lines" and self._written != self.count:
            elapsed = time.monotonic() - self.start
            self.stream.write(f"{self.label}: {self.count}/{self.total} ({elapsed:.1f} s)\n")
        if self.mode != "off":
            self.stream.flush()
