"""A live progress line for long solves, and short run names from overrides.

:class:`LiveLine` is the callable a run passes to its backend under
:data:`climbopt.plugin.interfaces.ON_ITERATION`: on a terminal it rewrites one line on stderr
(iteration, objective, infeasibility, elapsed); elsewhere (a log file, a pipe) it writes a line
at most every ``every`` seconds, so logs stay short. ``climbopt run --quiet`` turns it off.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


class LiveLine:
    def __init__(self, label: str = "solve", stream: TextIO | None = None, every: float = 1.0):
        self.label, self.stream, self.every = label, stream or sys.stderr, every
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.last = -1e9
        self.shown = False
        self.info: dict[str, Any] | None = None

    def text(self, info: dict[str, Any]) -> str:
        return (f"{self.label}: iteration {info['iteration']:4d}  objective "
                f"{info['objective']:.6g}  infeasibility {info['infeasibility']:.1e}  "
                f"{info['elapsed']:.1f} s")

    def __call__(self, info: dict[str, Any]) -> None:
        self.info = info
        now = time.perf_counter()
        if self.tty:
            if now - self.last >= 0.1:
                self.stream.write("\r\x1b[K" + self.text(info))
                self.stream.flush()
                self.last, self.shown = now, True
        elif now - self.last >= self.every:
            self.stream.write(self.text(info) + "\n")
            self.stream.flush()
            self.last, self.shown = now, True

    def close(self) -> None:
        """End the line (the last iteration shown on a terminal)."""
        if self.tty and self.shown and self.info is not None:
            self.stream.write("\r\x1b[K" + self.text(self.info) + "\n")
            self.stream.flush()


def run_name(base: str, overrides=()) -> str:
    """``nominal: segments=20, jump_height=0.05``: the spec's name and what the command line
    changed (each key's last part), for MLflow's run list."""
    parts = []
    for o in overrides or ():
        key, _, value = str(o).partition("=")
        parts.append(f"{key.strip().rsplit('.', 1)[-1]}={value.strip()}")
    return f"{base}: {', '.join(parts)}" if parts else base
