"""The ``skilllib`` command line: train, export, library, run, meta, evaluate, table1, report.

Bad input prints one line naming the bad value to stderr and exits with code 2, before anything
is written; a library that fails its checks exits with 1. ``SKILLLIB_DEBUG=1`` shows the
traceback of a ValueError instead.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from skilllib.cli.evaluation import add_eval_commands, run_eval_command
from skilllib.cli.library import add_library_commands, run_library_command
from skilllib.cli.meta import add_meta_commands, run_meta_command
from skilllib.errors import (
    InvalidInputError,
    InvalidNameError,
    SkillLibraryError,
    VersionNotFoundError,
)
from skilllib.train.config import SkillConfig, field_docs

__all__ = ["main"]

EXIT_USAGE = 2
EXIT_FAILURE = 1


class UsageError(Exception):
    """Bad command-line input; printed as one line, exit code 2."""


def _parse_bool(text: str) -> bool:
    value = text.strip().lower()
    if value in ("1", "true", "yes", "on"):
        return True
    if value in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def _parse_floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _add_config_options(parser: argparse.ArgumentParser) -> None:
    """One option per SkillConfig field, its help the field's docstring."""
    docs = field_docs(SkillConfig)
    for f in dataclasses.fields(SkillConfig):
        name = f.metadata.get("cli", f.name).replace("_", "-")
        kind = {int: int, float: float, str: str, bool: _parse_bool}.get(type(f.default))
        if isinstance(f.default, tuple):
            kind = _parse_floats
        default = f.default.__class__.__name__ if kind is None else f.default
        parser.add_argument(
            f"--{name}",
            dest=f.name,
            type=kind,
            default=None,
            metavar=type(f.default).__name__.upper() if kind is not _parse_floats else "M1,M2,...",
            help=f"{docs.get(f.name, '')} (default: {default})",
        )


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit code 2, as for bad values
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="skilllib", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    train = sub.add_parser(
        "train",
        help="discover skills with LTS or DIAYN",
        description="Train N primitive skills (and for LTS the transitions between them).",
    )
    train.add_argument("--out", type=Path, help="run folder (config, checkpoint, TensorBoard)")
    train.add_argument("--resume", type=Path, help="continue the run in this folder")
    train.add_argument(
        "--overwrite", action="store_true", help="replace an existing --out folder"
    )
    train.add_argument("--progress", type=_parse_bool, default=True, help="progress bar")
    _add_config_options(train)
    add_library_commands(sub)
    add_meta_commands(sub)
    add_eval_commands(sub)
    return parser


def _train(args: argparse.Namespace) -> int:
    from skilllib.train.trainer import CONFIG_FILE, SkillTrainer  # torch is only needed from here

    given = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(SkillConfig)
        if getattr(args, f.name) is not None
    }
    if args.resume is not None:
        if not (args.resume / CONFIG_FILE).is_file():
            raise UsageError(f"--resume {args.resume}: no {CONFIG_FILE} there")
        overrides = {k: v for k, v in given.items() if k in ("total_steps", "checkpoint_every")}
        if set(given) - set(overrides):
            bad = ", ".join(sorted(set(given) - set(overrides)))
            raise UsageError(f"--resume takes only --steps and --checkpoint-every, not {bad}")
        if "total_steps" in overrides:
            SkillConfig(total_steps=overrides["total_steps"])  # validates the value
        trainer = SkillTrainer.resume(args.resume, **overrides)
    else:
        config = SkillConfig(**given)  # validates every value before anything is written
        out = args.out or Path("runs") / f"{config.env}-{config.algorithm}-seed{config.seed}"
        if out.exists() and any(out.iterdir()):
            if not args.overwrite:
                raise UsageError(
                    f"--out {out} exists and is not empty; use --resume {out} or --overwrite"
                )
            shutil.rmtree(out)
        trainer = SkillTrainer(config, run_dir=out)
    metrics = trainer.train(progress_bar=args.progress)
    print(json.dumps({"run_dir": str(trainer.run_dir), **metrics}, sort_keys=True))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``skilllib`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command == "train":
            return _train(args)
        if args.command == "meta":
            return run_meta_command(args)
        if args.command in ("evaluate", "table1", "report"):
            return run_eval_command(args)
        return run_library_command(args)
    except (UsageError, InvalidNameError, VersionNotFoundError, InvalidInputError) as err:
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


if __name__ == "__main__":
    sys.exit(main())
