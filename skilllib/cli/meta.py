"""``skilllib meta train`` and ``skilllib meta run``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from export.ship import MASTER_RECIPES, MASTER_STEPS
from skilllib.cli.usage import (
    add_executor_options,
    add_flag,
    deprecated_option,
    executor_from,
    existing_library,
    in_order,
    positive_int,
)
from skilllib.errors import InvalidInputError
from skilllib.store import parse_reference, validate_name

__all__ = ["add_meta_commands", "run_meta_command", "ship_masters"]


def _task_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", choices=("transition", "extrinsic"), default="transition")
    p.add_argument("--start", type=int, help="transition start skill (default: drawn per episode)")
    p.add_argument("--target", type=int, help="transition target skill (default: drawn)")
    p.add_argument("--warmup", type=int, default=200, help="base steps of the start skill first")
    p.add_argument("--hold", type=int, default=50, help="base steps per decision")
    p.add_argument("--horizon", type=int, default=500, help="base steps of meta control")
    p.add_argument("--reward", choices=("episode", "ending"), default="episode",
                   help="transition reward: log q(target) over every control step (default) or "
                        "over the ending window only (the part Table 1 judges)")
    p.add_argument("--window", type=int, default=100, help="base steps of the ending window")
    p.add_argument("--arrive", action=argparse.BooleanOptionalAction, default=True,
                   help="run the target primitive itself for the decisions in the ending window "
                        "(default); --no-arrive lets the controller choose them too")
    p.add_argument("--seed", type=int, default=0)


def add_meta_commands(sub) -> None:
    """Register ``meta train`` and ``meta run`` on an argparse subparsers object."""
    meta = sub.add_parser("meta", help="train or run meta-policies over a skill library")
    actions = meta.add_subparsers(dest="action", required=True, parser_class=type(meta))
    train = actions.add_parser("train", help="train a PPO meta-policy and publish it")
    train.add_argument("--library", type=Path, required=True, help="library root folder")
    train.add_argument("--skills", required=True, help="NAME[@VERSION] of the skill set")
    train.add_argument("--mode", choices=("latent", "path", "weights"), default="latent")
    train.add_argument("--decisions", type=positive_int, default=20_000,
                       help="meta decisions to train for")
    deprecated_option(train, "--steps", "--decisions", dest="decisions", type=positive_int)
    train.add_argument("--n-envs", type=int, default=8)
    train.add_argument("--name", help="library name of the result (default: SKILLS_NAME-master)")
    train.add_argument("--out", type=Path, help="run folder (default: runs/meta/...)")
    train.add_argument("--eval-every", type=int, default=0,
                       help="evaluate the deterministic policy every this many decisions")
    train.add_argument("--pool", type=int, default=64, metavar="SIZE",
                       help="warm-start pool states per start skill (0: run every warmup)")
    add_flag(train, "progress", False, "a progress bar")
    _master_options(train)
    _task_options(train)

    ship = actions.add_parser(
        "ship", help="train, measure and publish a master for every version of a skill set",
        description="For each version of ENV/ALGO: train its master (path mode for LTS, weights "
                    "for DIAYN; --recipe: by default a plain and a residual master, the one "
                    "judged better on validation trials; --jobs at once, one torch thread "
                    "each), judge it under the "
                    "Table 1 protocol on held-out seeds with the smooth controller beside it, "
                    "and publish it with those figures as ENV/ALGO-master. One JSON line each.")
    ship.add_argument("--env", required=True)
    ship.add_argument("--algo", required=True, choices=("lts", "diayn"))
    ship.add_argument("--variant", metavar="NAME",
                      help="the masters of a recipe variant's library (--env cartpole --algo lts "
                           "--variant spread: cartpole/lts-spread, published as "
                           "cartpole/lts-spread-master)")
    ship.add_argument("--versions", default="all",
                      help="skill versions, comma separated, or all (default)")
    ship.add_argument("--library", type=Path,
                      help="library root holding the skills, the masters published beside "
                           "them (default: $SKILLLIB_LIBRARY, else $XDG_DATA_HOME/skilllib/"
                           "library, where ship publishes; the shipped library is written only "
                           "when named: --library skilllib/pretrained)")
    ship.add_argument("--decisions", type=positive_int, default=MASTER_STEPS,
                      help="meta decisions per master")
    deprecated_option(ship, "--steps", "--decisions", dest="decisions", type=positive_int)
    ship.add_argument("--trials", type=positive_int, default=20,
                      help="held-out trials per ordered pair")
    add_executor_options(ship, 2, "masters")
    ship.add_argument("--seed", type=int, default=0)
    ship.add_argument("--work", type=Path, help="folder for the run folders (default: temporary)")
    ship.add_argument("--recipe", choices=("select", *MASTER_RECIPES), default="select",
                      help="plain: PPO from scratch, its last policy; residual: a correction to "
                           "the smooth controller's choice, the best evaluation kept; smooth: "
                           "the smooth controller itself, untrained; select (default): all "
                           "three, the one judged best on validation trials")

    run = actions.add_parser("run", help="roll a controller out and print per-episode results")
    run.add_argument("--library", type=Path, required=True, help="library root folder")
    run.add_argument("--skills", required=True, help="NAME[@VERSION] of the skill set")
    run.add_argument("--controller", choices=("master", "random", "smooth"), default="master")
    run.add_argument("--meta", help="NAME[@VERSION] of the meta-policy (for --controller master)")
    run.add_argument("--mode", choices=("latent", "path", "weights"), default="latent",
                     help="for random and smooth controllers")
    run.add_argument("--episodes", type=int, default=3)
    _task_options(run)


def _master_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--residual", action="store_true",
                   help="learn a correction to the smooth controller's choice, starting from it "
                        "(a transition task only; meta.residual)")
    p.add_argument("--keep-best", action="store_true",
                   help="export the best evaluation's policy (by the ending-window target "
                        "posterior, step 0 included), not the last")


def _task(args: argparse.Namespace):
    from meta import ExtrinsicTask, TransitionTask

    if args.task == "extrinsic":
        return ExtrinsicTask()
    return TransitionTask(args.start, args.target, warmup=args.warmup, reward=args.reward,
                          window=args.window, arrive=args.arrive)


def _train(args: argparse.Namespace) -> int:
    from meta.train import train_meta

    lib = existing_library(args.library)
    name, version = parse_reference(args.skills)
    skills = lib.load(name, version)
    target = validate_name(args.name or f"{name}-master")
    out = args.out or Path("runs") / "meta" / f"{target.replace('/', '-')}-seed{args.seed}"
    result = train_meta(skills, _task(args), mode=args.mode, steps=args.decisions, seed=args.seed,
                        n_envs=args.n_envs, hold=args.hold, horizon=args.horizon, out_dir=out,
                        progress_bar=args.progress, eval_every=args.eval_every,
                        pool_size=args.pool, residual=args.residual, keep_best=args.keep_best)
    published = lib.publish(out, target)
    print(json.dumps({"name": target, "version": published, "skills": skills.label,
                      "run_dir": str(out), "steps": int(result.model.num_timesteps)}))
    return 0


def _run(args: argparse.Namespace) -> int:
    from meta import RandomController, SkillMetaEnv, SmoothController, load_master

    if args.episodes <= 0:
        raise InvalidInputError(f"--episodes must be > 0, got {args.episodes}")
    lib = existing_library(args.library)
    name, version = parse_reference(args.skills)
    skills = lib.load(name, version)
    mode = args.mode
    if args.controller == "master":
        if not args.meta:
            raise InvalidInputError("--controller master needs --meta NAME[@VERSION]")
        meta_name, meta_version = parse_reference(args.meta)
        controller = load_master(lib, meta_name, meta_version, skills)
        mode = controller.mode
    elif args.controller == "random":
        controller = RandomController(mode, skills.num_skills, seed=args.seed)
    else:
        controller = SmoothController(mode, skills.num_skills, hold=args.hold,
                                      horizon=args.horizon, window=min(100, args.horizon // 5))
    task = _task(args)
    env = SkillMetaEnv(skills, task, mode, hold=args.hold, horizon=args.horizon)
    for episode in range(args.episodes):
        obs, info = env.reset(seed=args.seed + episode)
        controller.reset(task)
        total, decisions, done = 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(controller.act(obs))
            total += reward
            decisions += 1
            done = terminated or truncated
        row = {"episode": episode, "controller": args.controller, "mode": mode,
               "return": round(total, 4), "decisions": decisions}
        if "posterior" in info:
            row.update(start=info["start"], target=info["target"],
                       final_posterior=np.round(info["posterior"], 4).tolist())
        print(json.dumps(row))
    return 0


def ship_masters(args: argparse.Namespace) -> int:
    """Run ``meta ship``; returns the exit code."""
    import sys
    import tempfile

    from export.ship import master_jobs, publish_master
    from skilllib.cli.usage import UsageError

    executor = executor_from(args)
    if args.decisions < 1 or args.trials < 1:
        raise UsageError(f"--decisions and --trials must be >= 1, got {args.decisions}, "
                         f"{args.trials}")
    if args.library is None:  # never the installed package's folder unless named
        from skilllib.cli.usage import user_library_root

        args.library = user_library_root()
    lib = existing_library(args.library)
    family = f"{args.algo}-{args.variant}" if args.variant else args.algo
    name = f"{args.env}/{family}"
    present = lib.versions(name)
    if not present:
        raise UsageError(f"no published versions of {name} in {args.library}")
    if args.versions == "all":
        versions = present
    else:
        try:
            versions = [int(v) for v in args.versions.split(",")]
        except ValueError:
            raise UsageError(f"--versions takes all or integers, got {args.versions!r}") from None
        missing = sorted(set(versions) - set(present))
        if missing:
            raise UsageError(f"{name} has no versions {missing}; published: {present}")
    with tempfile.TemporaryDirectory() as scratch:
        work = args.work or Path(scratch)
        outs = {v: work / f"{args.env}-{family}-v{v}" for v in versions}
        for out in outs.values():
            if out.exists() and any(out.iterdir()):
                raise UsageError(f"run folder {out} exists and is not empty")
        steps = ("untrained (the smooth controller)" if args.recipe == "smooth"
                 else f"{args.decisions} decisions")
        print(f"skilllib meta ship: {name}-master for versions {versions}, {steps} "
              f"each, {executor.jobs or 'every core'} at a time ({executor.kind})",
              file=sys.stderr, flush=True)
        jobs = master_jobs(lib, name, versions, args.algo, args.decisions, args.seed,
                           args.trials, args.recipe, outs)

        def publish(index: int, done: dict) -> None:
            row = publish_master(lib, name, Path(jobs[index].writes), done)
            print(json.dumps(row, sort_keys=True), flush=True)

        finished = in_order(publish)
        executor.run(jobs, on_done=finished)
    return 0


def run_meta_command(args: argparse.Namespace) -> int:
    """Run ``meta train``, ``meta run`` or ``meta ship``; returns the exit code."""
    if args.action == "ship":
        return ship_masters(args)
    return _train(args) if args.action == "train" else _run(args)
