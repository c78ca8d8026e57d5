"""Ctrl-C (SIGINT) and SIGTERM during a run: the run ends ``killed``.

While :func:`handling` is active, either signal records itself and raises :class:`Interrupted`
(a ``KeyboardInterrupt``). CasADi, IPOPT and CVODES may swallow that exception (IPOPT then
returns ``NonIpopt_Exception_Thrown``, CVODES an error the caller never sees), so the run also
calls :func:`check` after every stage: a signal received since the run began raises there.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal (``signum``: SIGINT or SIGTERM)."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)

    @property
    def reason(self) -> str:
        return "interrupted (Ctrl-C)" if self.signum == signal.SIGINT else \
            f"interrupted ({signal.Signals(self.signum).name})"


_received: list[int] = []


def _handler(signum, frame):
    _received.append(signum)
    raise Interrupted(signum)


def received() -> int | None:
    """The first signal received while :func:`handling` was active, if any."""
    return _received[0] if _received else None


def check() -> None:
    """Raise :class:`Interrupted` if a signal was received (and perhaps swallowed)."""
    if _received:
        raise Interrupted(_received[0])


def reason(exc: BaseException) -> str:
    return exc.reason if isinstance(exc, Interrupted) else "interrupted (Ctrl-C)"


@contextlib.contextmanager
def handling() -> Iterator[None]:
    """Install the handlers (main thread only; elsewhere a no-op) and forget earlier signals;
    the previous handlers come back afterwards. Nested use keeps the outer handlers."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is _handler:
        yield
        return
    old = {s: signal.getsignal(s) for s in SIGNALS}
    _received.clear()
    for s in SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
