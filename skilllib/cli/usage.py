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

__all__ = ["EXIT_FAILURE", "EXIT_USAGE", "USER_LIBRARY_HELP", "HelpFormatter", "UsageError",
           "add_executor_options", "add_flag", "deprecated_option", "executor_from",
           "existing_library", "in_order", "parse_bool", "positive_int", "report_errors",
           "user_library_root", "writable_library"]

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


def _warn(text: str) -> None:
    print(f"skilllib: warning: {text}", file=sys.stderr, flush=True)


class _Deprecated(argparse.Action):
    """An old spelling of an option: it still works, for a release, and says what replaces it."""

    def __init__(self, option_strings, dest, instead: str, **kwargs):
        self.instead = instead
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        _warn(f"{option_string} is deprecated and will be removed in the next release; "
              f"use {self.instead}")
        setattr(namespace, self.dest, values)


def deprecated_option(parser: argparse.ArgumentParser, old: str, instead: str, dest: str,
                      **kwargs) -> None:
    """Accept ``old`` as a hidden spelling of ``instead`` (same ``dest``), with a warning."""
    parser.add_argument(old, dest=dest, action=_Deprecated, instead=instead,
                        help=argparse.SUPPRESS, **kwargs)


def parse_bool(text: str) -> bool:
    """true / false (also 1 / 0, yes / no, on / off), as the old ``--flag VALUE`` took."""
    value = text.strip().lower()
    if value in ("1", "true", "yes", "on"):
        return True
    if value in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


class _Flag(argparse.Action):
    """``--flag`` / ``--no-flag``; the old ``--flag true|false`` still parses, with a warning."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs="?", **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        if option_string.startswith("--no-"):
            if values is not None:
                parser.error(f"{option_string} takes no value, got {values!r}")
            setattr(namespace, self.dest, False)
            return
        if values is None:
            setattr(namespace, self.dest, True)
            return
        try:
            value = parse_bool(values)
        except argparse.ArgumentTypeError as err:
            parser.error(f"argument {option_string}: {err}")
        plain = option_string if value else f"--no-{option_string[2:]}"
        _warn(f"{option_string} {values} is deprecated and will be removed in the next "
              f"release; use {plain}")
        setattr(namespace, self.dest, value)


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter, with a flag shown as ``--NAME | --no-NAME``."""

    def _format_args(self, action, default_metavar):
        if isinstance(action, _Flag):  # usage: "--NAME" + " | --no-NAME"
            return f"| {action.option_strings[1]}"
        return super()._format_args(action, default_metavar)

    def _format_action_invocation(self, action):
        if isinstance(action, _Flag):
            return " | ".join(action.option_strings)
        return super()._format_action_invocation(action)


def add_flag(parser: argparse.ArgumentParser, name: str, default: bool | None, help: str,
             dest: str | None = None) -> None:
    """A boolean option as ``--NAME`` / ``--no-NAME`` (``default`` None: not given)."""
    parser.add_argument(f"--{name}", f"--no-{name}", dest=dest or name.replace("-", "_"),
                        action=_Flag, default=default,
                        help=f"{help} (default: {'given' if default is None else default})"
                        if default is not None else help)


def add_executor_options(parser: argparse.ArgumentParser, jobs: int | None, what: str) -> None:
    """``--executor``, ``--jobs`` and ``--ray-address``, the same on every command with a grid
    (``--workers``: the old spelling of ``--jobs``)."""
    from skilllib.parallel import EXECUTORS

    parser.add_argument("--executor", choices=EXECUTORS, default=None,
                        help="where the jobs run: serial, process (a process per job, the "
                             "default) or ray (skilllib[ray]; a cluster with --ray-address or "
                             "RAY_ADDRESS, else one started here)")
    parser.add_argument("--jobs", type=positive_int, default=jobs,
                        help=f"{what} at once (default: "
                             f"{jobs if jobs is not None else 'every core'})")
    deprecated_option(parser, "--workers", "--jobs", dest="jobs", type=positive_int)
    parser.add_argument("--ray-address", metavar="ADDRESS",
                        help="a running Ray cluster (ray.init(address=...); implies "
                             "--executor ray)")


def executor_from(args: argparse.Namespace):
    """The :class:`~skilllib.parallel.Executor` of :func:`add_executor_options`' arguments."""
    from skilllib.parallel import Executor

    kind = args.executor or ("ray" if args.ray_address else "process")
    if args.ray_address and kind != "ray":
        raise UsageError(f"--ray-address needs --executor ray, not --executor {kind}")
    return Executor(kind, args.jobs, args.ray_address)


def in_order(publish: Callable[[int, object], None]) -> Callable[[int, object], None]:
    """An ``on_done`` that hands finished jobs to ``publish`` in job order, each as soon as
    every job before it is done: versions are numbered as the jobs are listed (seed order),
    whichever finishes first."""
    waiting: dict[int, object] = {}
    state = {"next": 0}

    def on_done(index: int, result: object) -> None:
        waiting[index] = result
        while state["next"] in waiting:
            publish(state["next"], waiting.pop(state["next"]))
            state["next"] += 1

    return on_done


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
    checks as one line and 1, a closed output pipe quietly 1. Any other error is a bug: its
    traceback, and exit 1."""
    try:
        return run()
    except BrokenPipeError:
        # the reader closed the pipe (``skilllib ... | head``): stop quietly, as Unix tools do;
        # stdout is pointed at devnull so that Python's flush at exit raises nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_FAILURE
    except (UsageError, *_USAGE_ERRORS) as err:
        print(f"skilllib: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except SkillLibraryError as err:
        print(f"skilllib: error: {err}", file=sys.stderr)
        return EXIT_FAILURE
