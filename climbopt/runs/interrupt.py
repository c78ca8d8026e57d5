"""Ctrl-C (SIGINT) and SIGTERM during a run: the run ends ``killed``.

While :func:`handling` is active, either signal records itself and raises :class:`Interrupted`
(a ``KeyboardInterrupt``). CasADi, IPOPT and CVODES may swallow that exception (IPOPT then
returns ``NonIpopt_Exception_Thrown``, CVODES an error the caller never sees), so the run also
calls :func:`check` after every stage: a signal received since the run began raises there.

Once an interrupt has been raised the run is ending (its summary says ``killed``, its MLflow run
is ended KILLED): a further signal is recorded, not raised, so that the ending is never cut off
half-way by a traceback, except inside :func:`abortable` blocks (waits on the tracking store,
which may hang): a second Ctrl-C cuts those short, and the tracking helper ends the MLflow run
KILLED when the process exits.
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
_state = {"ending": False, "abortable": 0, "deferred": 0}


def _handler(signum, frame):
    _received.append(signum)
    if _state["ending"] and not _state["abortable"]:
        _state["deferred"] += 1  # recorded; the ending goes on
        return
    _state["ending"] = True
    raise Interrupted(signum)


def received() -> int | None:
    """The first signal received while :func:`handling` was active, if any."""
    return _received[0] if _received else None


def check() -> None:
    """Raise :class:`Interrupted` if a signal was received (and perhaps swallowed)."""
    if _received:
        _state["ending"] = True
        raise Interrupted(_received[0])


@contextlib.contextmanager
def abortable() -> Iterator[None]:
    """A block that a signal interrupts even while the run is ending (a wait on the store); a
    signal received since the ending began, and not yet raised, interrupts it at once."""
    if _state["deferred"]:
        _state["deferred"] = 0
        raise Interrupted(_received[-1])
    _state["abortable"] += 1
    try:
        yield
    finally:
        _state["abortable"] -= 1


def forget_handled() -> None:
    """Clear CPython's mark of an unhandled KeyboardInterrupt, once the CLI has handled it.

    A KeyboardInterrupt that leaves code run by exec() (dataclasses and other libraries exec
    code while they are imported) sets the interpreter's ``_Py_UnhandledKeyboardInterrupt``
    even when it is caught later; at exit the interpreter then kills itself with SIGINT
    (status -2, 130 in a shell) instead of exiting with the status ``main`` returned. Where the
    flag cannot be reached (another interpreter), nothing is done."""
    try:
        import ctypes

        ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt").value = 0
    except (AttributeError, OSError, ValueError):
        pass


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
    _state.update(ending=False, abortable=0, deferred=0)
    for s in SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
