"""``skilllib export``, ``skilllib library list|show|verify|alias|copy|migrate`` and ``skilllib
run``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from skilllib.cli.usage import (
    USER_LIBRARY_HELP,
    UsageError,
    existing_library,
    positive_int,
    writable_library,
)
from skilllib.errors import InvalidInputError, SkillLibraryError
from skilllib.store import SkillLibrary, parse_reference, validate_name

__all__ = ["add_library_commands", "run_library_command"]


def add_library_commands(sub) -> None:
    """Register the library subcommands on an argparse subparsers object."""
    lib_help = "library root folder (default: the shipped pretrained library)"

    export = sub.add_parser("export", help="export a trained run to ONNX and publish it")
    export.add_argument("run_dir", type=Path, help="training run folder")
    export.add_argument("--library", type=Path, required=True,
                        help="library root folder (made if it does not exist)")
    export.add_argument("--name", required=True, help="library name, e.g. pendulum/lts")
    export.add_argument("--alias", action="append", default=[], help="alias for the new version")

    library = sub.add_parser("library", help="list, show, verify, alias or copy library versions")
    actions = library.add_subparsers(dest="action", required=True, parser_class=type(library))
    for action, text in (("list", "names, versions and aliases"),
                         ("show", "the manifest of NAME[@VERSION]"),
                         ("verify", "check hashes, ONNX and shapes of NAME[@VERSION] (all if none)"),
                         ("alias", "point ALIAS of NAME at VERSION"),
                         ("copy", "publish a skills version of another library (--from) here"),
                         ("migrate", "rewrite older manifests in the current schema (schema 1 "
                                     "gains its env spec; no model file or figure changes)")):
        p = actions.add_parser(action, help=text)
        p.add_argument("--library", type=Path, required=action == "migrate",
                       help=USER_LIBRARY_HELP if action == "copy" else lib_help)
        if action in ("show", "verify", "copy"):
            p.add_argument("reference", nargs="?" if action == "verify" else None,
                           help="NAME or NAME@VERSION or NAME@ALIAS")
        if action == "alias":
            p.add_argument("name")
            p.add_argument("alias")
            p.add_argument("version")
        if action == "copy":
            p.add_argument("--from", dest="source", type=Path, required=True,
                           help="the library root to copy from")
            p.add_argument("--alias", action="append", default=[],
                           help="alias for the new version")
            p.add_argument("--as-recipe", action="store_true",
                           help="the version was trained as its recipe now stands (checked: "
                                "the training config must equal the recipe's for its seed); "
                                "record that recipe in the copy")

    run = sub.add_parser("run", help="roll out one skill and print per-episode feature statistics")
    run.add_argument("reference", help="NAME[@VERSION]")
    run.add_argument("--library", type=Path, help=lib_help)
    run.add_argument("--skill", type=int, default=0, help="primitive skill index")
    run.add_argument("--to", type=int, help="transition towards this skill (with --k)")
    run.add_argument("--k", type=int, default=5, help="step k of K along the transition")
    run.add_argument("--episodes", type=positive_int, default=3)
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--stochastic", action="store_true", help="sample actions")
    run.add_argument("--render", action="store_true", help="show the env on screen where it can")


def _list(lib: SkillLibrary) -> None:
    for name in lib.names():
        print(json.dumps({"name": name, "versions": lib.versions(name),
                          "aliases": lib.aliases(name)}))


def _verify(lib: SkillLibrary, reference: str | None) -> int:
    targets = []
    if reference is None:
        targets = [(name, v) for name in lib.names() for v in lib.versions(name)]
    else:
        targets = [parse_reference(reference)]
    failures = 0
    for name, version in targets:
        try:
            print(json.dumps(lib.verify(name, version)))
        except SkillLibraryError as err:
            failures += 1
            print(json.dumps({"name": name, "version": version, "ok": False, "error": str(err)}))
    return 1 if failures else 0


def _current_recipe(source: SkillLibrary, reference: str) -> dict:
    """The recipe record ``skilllib ship`` would write today for this version, after checking
    that its training config is the recipe's for its seed; a UsageError names the fields that
    differ."""
    from skilllib.train.config import SkillConfig
    from skilllib.train.recipes import config_from_recipe, recipe

    manifest = source.manifest(*parse_reference(reference))
    name = manifest["name"]
    env, _, algorithm = name.partition("/")
    trained = SkillConfig.from_dict(manifest["training"]["config"])
    try:
        found = recipe(env, algorithm)
    except ValueError as err:
        raise UsageError(f"--as-recipe: {name} has no recipe ({err})") from None
    wanted = config_from_recipe(env, algorithm, seed=trained.seed, tensorboard=trained.tensorboard)
    differ = {k: (getattr(trained, k), getattr(wanted, k)) for k in trained.to_dict()
              if getattr(trained, k) != getattr(wanted, k)}
    if differ:
        raise UsageError(f"--as-recipe: {name}@{manifest['version']} was not trained as the "
                         f"{env}/{algorithm} recipe stands: " + ", ".join(
                             f"{k} {a!r} (recipe {b!r})" for k, (a, b) in differ.items()))
    settings = {**found.settings, **found.extra}
    overrides = {k: v for k, v in manifest.get("recipe", {}).get("overrides", {}).items()
                 if k not in settings or settings[k] != v}
    return {"name": name, "why": found.why, "prior": found.prior, "settings": settings,
            "overrides": overrides}


def _run(lib: SkillLibrary, args: argparse.Namespace) -> int:
    name, version = parse_reference(args.reference)
    skills = lib.load(name, version, seed=args.seed)
    if args.episodes <= 0:
        raise InvalidInputError(f"--episodes must be > 0, got {args.episodes}")
    z = skills.latent(args.skill) if args.to is None else skills.latent(args.skill, args.to, args.k)
    import gymnasium as gym

    try:
        env = skills.make_env(**({"render_mode": "human"} if args.render else {}))
        if args.render:
            env.reset(seed=args.seed)
            env.render()
    except gym.error.DependencyNotInstalled as err:
        raise SkillLibraryError(f"--render: {err}") from None
    dims = skills.manifest["feature_dims"]
    names = skills.manifest.get("feature_names", [str(d) for d in dims])
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=args.seed + episode)
        features, total, steps, done = [], 0.0, 0, False
        while not done:
            features.append(obs[dims])
            action = skills.act(obs, z, deterministic=not args.stochastic)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            steps += 1
            done = terminated or truncated
        f = np.asarray(features)
        print(json.dumps({
            "library": skills.label, "latent": z.tolist(), "episode": episode, "steps": steps,
            "env_return": round(total, 4),
            "features": {n: {"mean": round(float(f[:, i].mean()), 4),
                             "std": round(float(f[:, i].std()), 4),
                             "min": round(float(f[:, i].min()), 4),
                             "max": round(float(f[:, i].max()), 4)}
                         for i, n in enumerate(names)},
        }))
    env.close()
    return 0


def run_library_command(args: argparse.Namespace) -> int:
    """Run ``export``, ``library ...`` or ``run``; returns the exit code."""
    if args.command == "export":
        import tempfile

        from export import export_run  # torch: only this command needs it

        if not (args.run_dir / "config.json").is_file():
            raise UsageError(f"{str(args.run_dir)!r} is no training run folder (no config.json"
                             f"{'' if args.run_dir.is_dir() else '; no such folder'})")
        lib = existing_library(args.library, create=True)  # publishing may start a library
        validate_name(args.name)  # before the export's work
        with tempfile.TemporaryDirectory() as exported:
            export_run(args.run_dir, exported)
            version = lib.publish(exported, args.name, aliases=args.alias)
        print(json.dumps({"name": args.name, "version": version, "library": str(args.library)}))
        return 0
    if args.command == "library" and args.action == "copy":
        lib = writable_library(args.library)  # as ship: a user data folder by default
        source = existing_library(args.source, read_only=True)
        name, _ = parse_reference(args.reference)
        recipe = _current_recipe(source, args.reference) if args.as_recipe else None
        version = lib.copy_from(source, args.reference, aliases=args.alias, recipe=recipe)
        print(json.dumps({"name": name, "version": version, "library": str(lib.root),
                          "copied_from": lib.manifest(name, version)["copied_from"]}))
        return 0
    lib = existing_library(args.library)
    if args.command == "library" and args.action == "migrate":
        done = lib.migrate()
        print(json.dumps({"library": str(lib.root), "migrated": done}))
        return 0
    if args.command == "run":
        return _run(lib, args)
    if args.action == "list":
        _list(lib)
        return 0
    if args.action == "show":
        name, version = parse_reference(args.reference)
        print(json.dumps(lib.manifest(name, version), indent=2, sort_keys=True))
        return 0
    if args.action == "verify":
        return _verify(lib, args.reference)
    lib.set_alias(args.name, args.alias, args.version)
    print(json.dumps({"name": args.name, "aliases": lib.aliases(args.name)}))
    return 0
