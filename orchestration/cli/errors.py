"""The CLI's own error: lives apart from main.py so that commands can raise it without importing
the module that imports them."""

from __future__ import annotations

from components.errors import UserError


class UsageError(UserError):
    """Bad command-line input detected before any work started."""
