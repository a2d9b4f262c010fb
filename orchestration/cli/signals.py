"""How a command stops when asked to: SIGTERM (`kill PID`, a job scheduler, `timeout`) unwinds it
the way Ctrl-C does, so every command stops one way: `with` blocks close (a local Ray and its
workers are shut down, the output's lock is released, the sweep's parent run is marked KILLED),
finished work stays on disk for the same command to resume, and `main` says so in one line.

A second signal while it unwinds stops the process at once (the signal's default action), for
when the unwinding itself hangs.

Starting a local Ray replaces SIGTERM's handler (with `sys.exit` and its core worker's stack
dump); `orchestration.execution.runtime` puts back the one it found, which is this one."""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Stopped(KeyboardInterrupt):
    """A stop asked for by a signal: a KeyboardInterrupt, so whatever cleans up after Ctrl-C
    cleans up after it too; `signum` says which signal."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_status(self) -> int:
        """The shell's convention for a process ended by a signal: 128 + its number (130, 143)."""
        return 128 + self.signum


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """SIGINT and SIGTERM raise `Stopped` in the main thread while the block runs; the handlers
    found are restored after it. Elsewhere than in the main thread (signals go to the main one)
    it changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_signal(signum: int, frame: FrameType | None) -> None:
        for s in SIGNALS:  # from now on a signal ends the process at once
            signal.signal(s, signal.SIG_DFL)
        raise Stopped(signum)

    previous = {s: signal.signal(s, on_signal) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            if handler is not None:  # None: a handler not set from Python, which cannot be put back from here
                signal.signal(s, handler)
