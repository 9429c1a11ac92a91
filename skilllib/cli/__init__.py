"""The skilllib command line: skills, libraries, meta-policies, Table 1 and downstream tasks.

Bad input prints one line naming the bad value to stderr and exits with code 2, before anything
is written; a library that fails its checks exits with 1; any other error is a bug, shown
with its traceback (exit 1).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from skilllib.cli.downstream import add_downstream_command, run_downstream
from skilllib.cli.evaluation import add_eval_commands, run_eval_command
from skilllib.cli.library import add_library_commands, run_library_command
from skilllib.cli.meta import add_meta_commands, run_meta_command
from skilllib.cli.ship import add_ship_command, ship
from skilllib.cli.train import add_train_command, run_train_command
from skilllib.cli.usage import HelpFormatter, UsageError, report_errors

__all__ = ["main"]

class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # the usage line, then one line and exit code 2
        self.print_usage(sys.stderr)
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="skilllib", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    add_train_command(sub)
    add_ship_command(sub)
    add_library_commands(sub)
    add_meta_commands(sub)
    add_eval_commands(sub)
    add_downstream_command(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``skilllib`` console script."""
    parser = build_parser()
    return report_errors(lambda: _run(parser.parse_args(argv)))


def _run(args: argparse.Namespace) -> int:
    if args.command == "train":
        return run_train_command(args)
    if args.command == "ship":
        return ship(args)
    if args.command == "meta":
        return run_meta_command(args)
    if args.command in ("evaluate", "table1", "report"):
        return run_eval_command(args)
    if args.command == "downstream":
        return run_downstream(args)
    return run_library_command(args)


if __name__ == "__main__":
    sys.exit(main())
