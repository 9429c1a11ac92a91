"""``skilllib meta train`` and ``skilllib meta run``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from skilllib.store import SkillLibrary, parse_reference, validate_name

__all__ = ["add_meta_commands", "run_meta_command"]


def _task_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", choices=("transition", "extrinsic"), default="transition")
    p.add_argument("--start", type=int, help="transition start skill (default: drawn per episode)")
    p.add_argument("--target", type=int, help="transition target skill (default: drawn)")
    p.add_argument("--warmup", type=int, default=200, help="base steps of the start skill first")
    p.add_argument("--hold", type=int, default=50, help="base steps per decision")
    p.add_argument("--horizon", type=int, default=500, help="base steps of meta control")
    p.add_argument("--seed", type=int, default=0)


def add_meta_commands(sub) -> None:
    """Register ``meta train`` and ``meta run`` on an argparse subparsers object."""
    meta = sub.add_parser("meta", help="train or run meta-policies over a skill library")
    actions = meta.add_subparsers(dest="action", required=True, parser_class=type(meta))
    train = actions.add_parser("train", help="train a PPO meta-policy and publish it")
    train.add_argument("--library", type=Path, required=True, help="library root folder")
    train.add_argument("--skills", required=True, help="NAME[@VERSION] of the skill set")
    train.add_argument("--mode", choices=("latent", "path", "weights"), default="latent")
    train.add_argument("--steps", type=int, default=20_000, help="meta decisions to train for")
    train.add_argument("--n-envs", type=int, default=8)
    train.add_argument("--name", help="library name of the result (default: SKILLS_NAME-master)")
    train.add_argument("--out", type=Path, help="run folder (default: runs/meta/...)")
    train.add_argument("--eval-every", type=int, default=0,
                       help="evaluate the deterministic policy every this many decisions")
    train.add_argument("--progress", action="store_true", help="progress bar")
    _task_options(train)

    run = actions.add_parser("run", help="roll a controller out and print per-episode results")
    run.add_argument("--library", type=Path, required=True, help="library root folder")
    run.add_argument("--skills", required=True, help="NAME[@VERSION] of the skill set")
    run.add_argument("--controller", choices=("master", "random", "smooth"), default="master")
    run.add_argument("--meta", help="NAME[@VERSION] of the meta-policy (for --controller master)")
    run.add_argument("--mode", choices=("latent", "path", "weights"), default="latent",
                     help="for random and smooth controllers")
    run.add_argument("--episodes", type=int, default=3)
    _task_options(run)


def _task(args: argparse.Namespace):
    from meta import ExtrinsicTask, TransitionTask

    if args.task == "extrinsic":
        return ExtrinsicTask()
    return TransitionTask(args.start, args.target, warmup=args.warmup)


def _train(args: argparse.Namespace) -> int:
    from meta.train import train_meta

    lib = SkillLibrary(args.library)
    name, version = parse_reference(args.skills)
    skills = lib.load(name, version)
    target = validate_name(args.name or f"{name}-master")
    out = args.out or Path("runs") / "meta" / f"{target.replace('/', '-')}-seed{args.seed}"
    result = train_meta(skills, _task(args), mode=args.mode, steps=args.steps, seed=args.seed,
                        n_envs=args.n_envs, hold=args.hold, horizon=args.horizon, out_dir=out,
                        progress_bar=args.progress, eval_every=args.eval_every)
    published = lib.publish(out, target)
    print(json.dumps({"name": target, "version": published, "skills": skills.label,
                      "run_dir": str(out), "steps": int(result.model.num_timesteps)}))
    return 0


def _run(args: argparse.Namespace) -> int:
    from meta import RandomController, SkillMetaEnv, SmoothController, load_master

    if args.episodes <= 0:
        raise ValueError(f"--episodes must be > 0, got {args.episodes}")
    lib = SkillLibrary(args.library)
    name, version = parse_reference(args.skills)
    skills = lib.load(name, version)
    mode = args.mode
    if args.controller == "master":
        if not args.meta:
            raise ValueError("--controller master needs --meta NAME[@VERSION]")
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


def run_meta_command(args: argparse.Namespace) -> int:
    """Run ``meta train`` or ``meta run``; returns the exit code."""
    return _train(args) if args.action == "train" else _run(args)
