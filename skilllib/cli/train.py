"""``skilllib train``: one run, a resumed run, or several seeds at once (``--seeds``,
``--jobs``)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
from pathlib import Path

from skilllib.cli.usage import (
    UsageError,
    add_executor_options,
    add_flag,
    deprecated_option,
    executor_from,
)
from skilllib.train.config import CONFIG_FILE, SkillConfig, field_docs

__all__ = ["add_train_command", "run_train_command"]


def _parse_floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}"
                                         ) from None


def _parse_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        value = None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def _add_config_options(parser: argparse.ArgumentParser) -> None:
    """One option per SkillConfig field, its help the field's docstring."""
    docs = field_docs(SkillConfig)
    for f in dataclasses.fields(SkillConfig):
        name = f.metadata.get("cli", f.name).replace("_", "-")
        if isinstance(f.default, bool):
            add_flag(parser, name, None, f"{docs.get(f.name, '')} (default: "
                                         f"{str(f.default).lower()})", dest=f.name)
            continue
        kind = {int: int, float: float, str: str}.get(type(f.default))
        if isinstance(f.default, tuple):
            kind = _parse_floats
        if f.default_factory is dict:
            parser.add_argument(f"--{name}", dest=f.name, type=_parse_object, default=None,
                                metavar="JSON", help=f"{docs.get(f.name, '')} (default: {{}})")
            continue
        default = f.default.__class__.__name__ if kind is None else f.default
        parser.add_argument(
            f"--{name}",
            dest=f.name,
            type=kind,
            default=None,
            metavar=type(f.default).__name__.upper() if kind is not _parse_floats else "M1,M2,...",
            help=f"{docs.get(f.name, '')} (default: {default})",
        )


def _parse_seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}"
                                         ) from None
    if not seeds or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"expected distinct seeds, got {text!r}")
    return seeds


def add_train_command(sub) -> None:
    """Register ``train`` on an argparse subparsers object."""
    train = sub.add_parser(
        "train",
        help="discover skills with LTS or DIAYN",
        description="Train N primitive skills (and for LTS the transitions between them). "
                    "A run starts from the recipe of its --env and --algo (the settings and "
                    "budget of the shipped library, in skilllib/train/recipes.py, "
                    "skilllib.train.recipes.RECIPES); every option given overrides it.",
    )
    train.add_argument("--out", type=Path, help="run folder (config, checkpoint, TensorBoard); "
                                                "with --seeds, one seedS folder per seed in it")
    train.add_argument("--resume", type=Path, help="continue the run in this folder")
    train.add_argument(
        "--overwrite", action="store_true", help="replace an existing --out folder"
    )
    add_flag(train, "progress", True, "a progress bar")
    train.add_argument("--seeds", type=_parse_seeds, metavar="S1,S2,...",
                       help="train these seeds of the same config (instead of --seed)")
    add_executor_options(train, 1, "with --seeds: trainings (one torch thread each)")
    train.add_argument("--recipe", choices=("env", "none"), default="env",
                       help="env: start from the env's recipe (skilllib/train/recipes.py); "
                            "none: from the plain config defaults")
    train.add_argument("--variant", metavar="NAME",
                       help="start from a variant of the recipe (e.g. --env cartpole --algo lts "
                            "--variant spread: RECIPES['cartpole']['lts-spread'])")
    train.add_argument("--set", dest="sets", action="append", default=[],
                       metavar="FIELD=VALUE",
                       help="override any config field by its name, e.g. --set "
                            "disc_dims=[8,9] --set ent_coef=0.1 (JSON values)")
    _add_config_options(train)
    deprecated_option(train, "--skills", "--num-skills", dest="n_skills", type=int)


def _parse_sets(items: list[str]) -> dict:
    tuples = {f.name: int if "int" in str(f.type) else float
              for f in dataclasses.fields(SkillConfig) if isinstance(f.default, tuple)}
    names = {f.name for f in dataclasses.fields(SkillConfig)}
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or key not in names:
            raise UsageError(f"--set {item!r}: expected FIELD=VALUE with FIELD one of "
                             f"{', '.join(sorted(names))}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text  # a bare string, e.g. --set disc_norm=warmup
        if key in tuples and not isinstance(value, list):
            # a tuple field takes a JSON list or, like its own option, comma-separated numbers
            try:
                value = [tuples[key](part) for part in text.split(",") if part.strip()]
            except ValueError:
                kind = "integers" if tuples[key] is int else "numbers"
                raise UsageError(f"--set {item!r}: {key} takes comma-separated {kind} or a "
                                 f"JSON list, got {text!r}") from None
        out[key] = tuple(value) if isinstance(value, list) else value
    return out


def config_for(given: dict, use_recipe: bool, variant: str | None = None
               ) -> tuple[SkillConfig, dict | None]:
    """The run's config and its recipe record: the recipe of its env and algorithm (or of its
    ``variant`` of them; the default from the env's spaces where it has none; no recipe when
    not wanted), then what the command line gave."""
    if not use_recipe:
        if variant:
            raise UsageError(f"--variant {variant} starts from a recipe: not with --recipe none")
        return SkillConfig(**given), None
    from skilllib.train.recipes import ENV_OPTIONS, config_from_recipe, find_recipe

    env = given.get("env", SkillConfig.env)
    algorithm = given.get("algorithm", SkillConfig.algorithm)
    if variant:
        algorithm = f"{algorithm}-{variant}"
    rest = {k: v for k, v in given.items() if k not in ("env", "algorithm")}
    config = config_from_recipe(env, algorithm, **rest)
    found, _ = find_recipe(env, algorithm, **{k: v for k, v in rest.items() if k in ENV_OPTIONS})
    typed = config.to_dict()  # the overrides as the config holds them (3 for "3.0")
    return config, found.record(f"{config.env_spec.key}/{algorithm}",
                                {k: typed[k] for k in rest if k != "seed"})


def run_train_command(args: argparse.Namespace) -> int:
    """Run ``train``; prints one JSON line per run; returns the exit code."""
    given = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(SkillConfig)
        if getattr(args, f.name) is not None
    }
    given.update(_parse_sets(args.sets))
    executor = executor_from(args)
    if args.resume is not None:
        if args.seeds:
            raise UsageError("--resume continues one run; it takes no --seeds")
        if not (args.resume / CONFIG_FILE).is_file():
            raise UsageError(f"--resume {args.resume}: no {CONFIG_FILE} there")
        overrides = {k: v for k, v in given.items()
                     if k in ("total_steps", "checkpoint_every", "sac_impl")}
        if set(given) - set(overrides):
            bad = ", ".join(sorted(set(given) - set(overrides)))
            raise UsageError(f"--resume takes only --steps, --checkpoint-every and --sac-impl, "
                             f"not {bad}")
        if "total_steps" in overrides:
            SkillConfig(total_steps=overrides["total_steps"])  # validates the value
        from skilllib.train.trainer import SkillTrainer  # torch is only needed from here

        trainer = SkillTrainer.resume(args.resume, **overrides)
        metrics = trainer.train(progress_bar=args.progress)
        print(json.dumps({"run_dir": str(trainer.run_dir), **metrics}, sort_keys=True))
        return 0
    if args.seeds and "seed" in given:
        raise UsageError("give --seed or --seeds, not both")
    seeds = args.seeds or (given.get("seed", SkillConfig.seed),)
    # every value is validated, and every folder checked, before anything is written
    made = [config_for({**given, "seed": seed}, args.recipe == "env", args.variant)
            for seed in seeds]
    configs, record = [c for c, _ in made], made[0][1]
    base = configs[0]
    if record is not None and record["why"].startswith("No recipe"):
        print(f"skilllib train: {record['why']} Its settings: "
              f"{json.dumps(record['settings'], sort_keys=True)}", file=sys.stderr, flush=True)
    key = base.env_spec.key
    stem = f"{key}-{base.algorithm}" + (f"-{args.variant}" if args.variant else "")
    if args.seeds:
        root = args.out or Path("runs") / stem
        outs = [root / f"seed{c.seed}" for c in configs]
    else:
        outs = [args.out or Path("runs") / f"{stem}-seed{base.seed}"]
    for out in outs:
        if out.exists() and any(out.iterdir()) and not args.overwrite:
            raise UsageError(f"--out {out} exists and is not empty; use --resume {out} or "
                             f"--overwrite")
    for out in outs:
        if args.overwrite and out.exists():
            shutil.rmtree(out)
        if record is not None:  # the run's recipe: export puts it in the manifest
            from skilllib.train.recipes import RECIPE_FILE

            out.mkdir(parents=True, exist_ok=True)
            (out / RECIPE_FILE).write_text(json.dumps(record, indent=2, sort_keys=True))
    from skilllib.parallel import Executor
    from skilllib.train.parallel import train_seeds

    def report(result: dict) -> None:
        print(json.dumps(result, sort_keys=True), flush=True)

    # bars of several processes would interleave: a line per finished seed instead
    if args.executor is None and (args.jobs == 1 or len(configs) == 1):
        executor = Executor("serial")
    train_seeds(configs, outs, progress_bar=args.progress, on_done=report, executor=executor)
    sys.stdout.flush()
    return 0
