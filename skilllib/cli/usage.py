"""The command line's usage error: printed as one line, exit code 2."""

from __future__ import annotations

__all__ = ["UsageError"]


class UsageError(Exception):
    """Bad command-line input; printed as one line, exit code 2."""
