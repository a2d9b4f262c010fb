"""One writer per output: a dataset being collected, a sweep's results directory.

A second run on the same output while one runs would simulate (or learn) everything again and
then trip over the first one's files. So each writer holds an exclusive lock on a small file named
for its output's resolved path, in the system's temporary directory (so taking it writes nothing
into the user's results: a run refused afterwards for another reason leaves no trace there),
taken before it writes anything; a second writer is refused in one
line naming the running one (its pid, command and start time, which the holder writes into the
lock file). The lock is the kernel's (`fcntl.flock`): it ends with the process that holds it, so a
killed run never leaves it stuck; the file left behind is only a name, the next writer takes it.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from components.errors import UserError


class OutputLockedError(UserError):
    """Another process is writing this output right now."""


def lock_path(output: str | Path) -> Path:
    """The lock file of `output`: one per resolved path, the same for every process on this machine."""
    resolved = Path(output).resolve()
    digest = hashlib.sha256(str(resolved).encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"activepusher-{resolved.name}-{digest}.lock"


@contextmanager
def output_lock(output: str | Path, what: str) -> Iterator[Path]:
    """Hold the one-writer lock of `output` (a file or a directory; `what` names it in messages)
    while the block runs; OutputLockedError at once if another process holds it."""
    path = lock_path(output)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "another process"
            raise OutputLockedError(f"{what} is being written by {holder}; wait for it to finish (or stop it) "
                                    "and run this again") from None
        command = " ".join(Path(a).name if i == 0 else a for i, a in enumerate(sys.argv)) or "python"
        stamp = time.strftime("%H:%M:%S UTC", time.gmtime())
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} ({command[:200]}, since {stamp})\n".encode(), 0)
        try:
            yield path
        finally:
            os.ftruncate(fd, 0)  # no stale owner line once released
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
