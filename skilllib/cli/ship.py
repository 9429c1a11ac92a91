"""``skilllib ship``: train a recipe for several seeds, export, measure and publish each.

For each seed: train the env's recipe (``--jobs`` at once, one torch thread each), export to
ONNX (parity-checked), load the export as a :class:`skilllib.SkillSet`, measure every figure
of :func:`evaluation.library_quality.library_figures`, and publish it, figures and recipe in the
manifest, as the next version of ``ENV/ALGO`` in the library (a user data folder by
default, never the installed package). One JSON line per published version.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from skilllib.cli.train import _parse_seeds, _parse_sets
from skilllib.cli.usage import USER_LIBRARY_HELP, UsageError, writable_library
from skilllib.store import SkillLibrary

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
                                            "short name, e.g. hopper/lts for Hopper-v5)")
    ship_parser.add_argument("--algo", required=True, choices=("lts", "diayn"))
    ship_parser.add_argument("--seeds", type=_parse_seeds, default=(0, 1, 2), metavar="S1,...")
    ship_parser.add_argument("--jobs", type=int, default=2, help="trainings at once")
    ship_parser.add_argument("--library", type=Path, help=USER_LIBRARY_HELP)
    ship_parser.add_argument("--work", type=Path,
                             help="folder for the run folders (default: a temporary one)")
    ship_parser.add_argument("--set", dest="sets", action="append", default=[],
                             metavar="FIELD=VALUE", help="override a recipe field (stated in "
                                                         "the manifest)")
    ship_parser.add_argument("--quiet", action="store_true",
                             help="no progress lines on stderr")


def _publish_seed(lib: SkillLibrary, name: str, run_dir: Path, result: dict, recipe,
                  overrides: dict, work: Path) -> dict:
    from evaluation.library_quality import library_figures
    from export import export_trainer
    from skilllib.train.trainer import SkillTrainer

    trainer = SkillTrainer.resume(run_dir)
    exported = work / f"export-seed{trainer.config.seed}"
    export_trainer(trainer, exported)
    with tempfile.TemporaryDirectory() as scratch:
        staged = SkillLibrary(scratch)
        figures = library_figures(staged.load(name, staged.publish(exported, name)))
    fields = json.loads((exported / "export.json").read_text())
    fields["metrics"].update(figures)
    fields["metrics"]["env_steps"] = trainer.num_timesteps
    fields["metrics"]["wall_seconds"] = result["time/train_seconds"]
    fields["recipe"] = recipe.record(name, overrides)
    (exported / "export.json").write_text(json.dumps(fields, indent=2, sort_keys=True))
    version = lib.publish(exported, name)
    return {"name": name, "version": version, "seed": trainer.config.seed,
            **{k: v for k, v in fields["metrics"].items() if not isinstance(v, (list, dict))}}


def ship(args: argparse.Namespace) -> int:
    """Run ``ship``; returns the exit code."""
    from skilllib.store import validate_name
    from skilllib.train.parallel import train_seeds
    from skilllib.train.recipes import ENV_OPTIONS, config_from_recipe, find_recipe

    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    overrides = _parse_sets(args.sets)
    for key in ("env", "algorithm", "seed"):
        if key in overrides:
            raise UsageError(f"--set {key}=... is not allowed here; use --env, --algo, --seeds")
    env_options = {k: v for k, v in overrides.items() if k in ENV_OPTIONS}
    found, default = find_recipe(args.env, args.algo, **env_options)
    overrides = {"tensorboard": False, **overrides}
    configs = [config_from_recipe(args.env, args.algo, seed=s, **overrides) for s in args.seeds]
    name = validate_name(args.name or f"{configs[0].env_spec.key}/{args.algo}")
    lib = writable_library(args.library)  # publishing may start a library
    if default and not args.quiet:
        print(f"skilllib ship: {found.why} Its settings: {json.dumps(found.settings)}",
              file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory() as scratch:
        work = args.work or Path(scratch)
        runs = [work / f"seed{c.seed}" for c in configs]
        for run in runs:
            if run.exists() and any(run.iterdir()):
                raise UsageError(f"run folder {run} exists and is not empty")
        def trained(result: dict) -> None:
            if not args.quiet:
                print(f"skilllib ship: {name} seed {result['seed']} trained "
                      f"({result['time/total_timesteps']:.0f} env steps, "
                      f"{result['time/train_seconds']:.0f} s); measuring after the others",
                      file=sys.stderr, flush=True)

        if not args.quiet:
            print(f"skilllib ship: training {name} seeds {list(args.seeds)}, {args.jobs} at "
                  f"a time, {configs[0].total_steps} env steps each", file=sys.stderr, flush=True)
        results = train_seeds(configs, runs, jobs=args.jobs, on_done=trained)
        for run, result in zip(runs, results):
            row = _publish_seed(lib, name, run, result, found, overrides, work)
            print(json.dumps(row, sort_keys=True), flush=True)
    return 0
