"""``skilllib ship``: train a recipe for several seeds, export, measure and publish each.

For each seed, one job (``--jobs`` at once on ``--executor``, one torch thread each): train the
env's recipe, export to ONNX (parity-checked), load the export as a :class:`skilllib.SkillSet`
and measure every figure of :func:`evaluation.library_quality.library_figures`
(:func:`export.ship.ship_seed`); then publish it, figures and recipe in the manifest, as the
next version of ``ENV/ALGO`` in the library (a user data folder by default, never the
installed package). One JSON line per published version, as each seed is done.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from skilllib.cli.train import _parse_seeds, _parse_sets
from skilllib.cli.usage import (
    USER_LIBRARY_HELP,
    UsageError,
    add_executor_options,
    executor_from,
    in_order,
    writable_library,
)

__all__ = ["add_ship_command", "ship"]


def add_ship_command(sub) -> None:
    """Register ``ship`` on an argparse subparsers object."""
    ship_parser = sub.add_parser(
        "ship", help="train, measure and publish a recipe's libraries, one version per seed",
        description=__doc__.splitlines()[0])
    ship_parser.add_argument("--env", required=True,
                             help="a preset key or any gymnasium id (its recipe is trained; an env "
                                  "without one gets the default from its spaces)")
    ship_parser.add_argument("--name", help="library name (default: ENV/ALGO, ENV the env's "
                                            "short name, e.g. hopper/lts for Hopper-v5; "
                                            "ENV/ALGO-VARIANT for a --variant)")
    ship_parser.add_argument("--algo", required=True, choices=("lts", "diayn"))
    ship_parser.add_argument("--variant", metavar="NAME",
                             help="train a variant of the recipe (e.g. --env cartpole --algo lts "
                                  "--variant spread: RECIPES['cartpole']['lts-spread'], "
                                  "shipped as cartpole/lts-spread)")
    ship_parser.add_argument("--seeds", type=_parse_seeds, default=(0, 1, 2), metavar="S1,...")
    add_executor_options(ship_parser, 2, "seeds (a training and its measurements each)")
    ship_parser.add_argument("--library", type=Path, help=USER_LIBRARY_HELP)
    ship_parser.add_argument("--work", type=Path,
                             help="folder for the run folders (default: a temporary one)")
    ship_parser.add_argument("--set", dest="sets", action="append", default=[],
                             metavar="FIELD=VALUE", help="override a recipe field (stated in "
                                                         "the manifest)")
    ship_parser.add_argument("--quiet", action="store_true",
                             help="no progress lines on stderr")


def _publish(lib, name: str, out: Path, done: dict) -> None:
    version = lib.publish(out / "export", name)
    row = {"name": name, "version": version, "seed": done["seed"],
           **{k: v for k, v in done["metrics"].items() if not isinstance(v, (list, dict))}}
    print(json.dumps(row, sort_keys=True), flush=True)


def ship(args: argparse.Namespace) -> int:
    """Run ``ship``; returns the exit code."""
    from export.ship import ship_seed
    from skilllib.parallel import Job
    from skilllib.store import validate_name
    from skilllib.train.recipes import ENV_OPTIONS, config_from_recipe, find_recipe

    executor = executor_from(args)
    overrides = _parse_sets(args.sets)
    for key in ("env", "algorithm", "seed"):
        if key in overrides:
            raise UsageError(f"--set {key}=... is not allowed here; use --env, --algo, --seeds")
    env_options = {k: v for k, v in overrides.items() if k in ENV_OPTIONS}
    key = f"{args.algo}-{args.variant}" if args.variant else args.algo
    found, default = find_recipe(args.env, key, **env_options)
    overrides = {"tensorboard": False, **overrides}
    configs = [config_from_recipe(args.env, key, seed=s, **overrides) for s in args.seeds]
    name = validate_name(args.name or f"{configs[0].env_spec.key}/{key}")
    lib = writable_library(args.library)  # publishing may start a library
    if default and not args.quiet:
        print(f"skilllib ship: {found.why} Its settings: {json.dumps(found.settings)}",
              file=sys.stderr, flush=True)
    record = found.record(name, overrides)
    with tempfile.TemporaryDirectory() as scratch:
        work = args.work or Path(scratch)
        outs = [work / f"seed{c.seed}" for c in configs]
        for out in outs:
            if out.exists() and any(out.iterdir()):
                raise UsageError(f"run folder {out} exists and is not empty")
        if not args.quiet:
            print(f"skilllib ship: training {name} seeds {list(args.seeds)}, "
                  f"{executor.jobs or 'every core'} at a time ({executor.kind}), "
                  f"{configs[0].total_steps} env steps each, then measuring each",
                  file=sys.stderr, flush=True)
        jobs = [Job(ship_seed, {"config_json": c.to_json(), "name": name, "recipe": record},
                    writes=out) for c, out in zip(configs, outs)]

        finished = in_order(lambda index, done: _publish(lib, name, outs[index], done))
        executor.run(jobs, on_done=finished)
    return 0
