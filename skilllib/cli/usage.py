"""What every command line of the project shares: the usage error, argument types, and the
mapping of errors to one line on stderr and an exit code (also for the scripts under bench/)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path

from skilllib.errors import (
    EnvSpecError,
    InvalidInputError,
    InvalidNameError,
    LibraryNotFoundError,
    MissingDependencyError,
    SkillLibraryError,
    VersionNotFoundError,
)

__all__ = ["EXIT_FAILURE", "EXIT_USAGE", "USER_LIBRARY_HELP", "UsageError", "existing_library",
           "positive_int", "report_errors", "user_library_root", "writable_library"]

EXIT_USAGE = 2
EXIT_FAILURE = 1

# bad input: exit 2; any other SkillLibraryError (a library failing its checks): exit 1
_USAGE_ERRORS = (InvalidNameError, VersionNotFoundError, InvalidInputError, LibraryNotFoundError,
                 MissingDependencyError, EnvSpecError)
USER_LIBRARY_HELP = ("library root to publish into (default: $SKILLLIB_LIBRARY, else "
                     "$XDG_DATA_HOME/skilllib/library, i.e. ~/.local/share/skilllib/library; "
                     "the shipped library is written only when named: --library "
                     "skilllib/pretrained)")


class UsageError(Exception):
    """Bad command-line input; printed as one line, exit code 2."""


def positive_int(text: str) -> int:
    """An argparse type: an integer > 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer > 0, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected an integer > 0, got {text!r}")
    return value


def existing_library(root: Path | None, read_only: bool = False, create: bool = False):
    """The library at ``root`` (the shipped one when None); unless ``create``, a root that does
    not exist is a :class:`LibraryNotFoundError` (exit 2), not an empty library."""
    from skilllib.store import SkillLibrary

    if root is None:
        from skilllib import pretrained

        return pretrained()
    lib = SkillLibrary(root, read_only=read_only)
    if not create:
        lib.require_root()
    return lib


def user_library_root() -> Path:
    """Where a writing command publishes without ``--library``: ``$SKILLLIB_LIBRARY``, else
    ``$XDG_DATA_HOME/skilllib/library`` (``~/.local/share/skilllib/library``): never the
    installed package's own folder."""
    if os.environ.get("SKILLLIB_LIBRARY"):
        return Path(os.environ["SKILLLIB_LIBRARY"]).expanduser()
    data = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(data).expanduser() / "skilllib" / "library"


def writable_library(root: Path | None):
    """The library a writing command publishes into: ``root``, else
    :func:`user_library_root` (its folder made by the first publish)."""
    from skilllib.store import SkillLibrary

    return SkillLibrary(user_library_root() if root is None else root)


def report_errors(run: Callable[[], int]) -> int:
    """``run()``'s exit code; bad input printed as one line and 2, a library that fails its
    checks as one line and 1. ``SKILLLIB_DEBUG=1`` lets a ValueError's traceback through."""
    try:
        return run()
    except (UsageError, *_USAGE_ERRORS) as err:
        print(f"skilllib: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except SkillLibraryError as err:
        print(f"skilllib: error: {err}", file=sys.stderr)
        return EXIT_FAILURE
    except ValueError as err:
        if os.environ.get("SKILLLIB_DEBUG"):  # the full traceback, for a bug rather than bad input
            raise
        print(f"skilllib: error: {err}", file=sys.stderr)
        return EXIT_USAGE
