"""The project's one exception root.

Every error we raise on purpose derives from `ActivePusherError`, so a caller can tell our
errors from a library's bug by type. `UserError` is the branch for input the user can fix (a
config value, a file, a flag): the CLI prints it as one line and exits 2 before any work.
Everything else under the root is a fault of a run (a lost actor, a lost server) that the
orchestration handles or reports. Catch the narrowest class that fits: catching
`ActivePusherError` or `UserError` to mean "this one case" hides real faults.
"""

from __future__ import annotations


class ActivePusherError(Exception):
    """Root of every error this project raises on purpose."""


class UserError(ActivePusherError, ValueError):
    """Input the user can fix; the CLI prints the message as one line and exits with status 2.

    Also a `ValueError`, because every such case is a bad value and callers outside the
    project may already catch that.
    """
