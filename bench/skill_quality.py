"""Skill quality of one trained run: held-out primitive accuracy and transition smoothness.

    python bench/skill_quality.py --env pendulum --algo lts --steps 50000
    python bench/skill_quality.py --run runs/pendulum-lts          # measure an existing run

Prints one JSON line. Targets (Pendulum, N = 4, 50k steps): accuracy >= 0.9 for both
algorithms; for LTS calibration error <= 0.1 and largest jump <= 0.2 averaged over pairs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import torch

from skilllib.cli.usage import report_errors
from skilllib.quality import primitive_accuracy, transition_quality
from skilllib.train.config import SkillConfig
from skilllib.train.trainer import SkillTrainer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pendulum")
    parser.add_argument("--algo", default="lts")
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--skills", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--gradient-steps", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (1, as the shipping command trains: two runs side "
                             "by side with torch's default of one per core each took over six "
                             "times as long here)")
    parser.add_argument("--run", help="measure this run folder instead of training")
    parser.add_argument("--out", help="run folder to train into")
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                        help="further SkillConfig fields, e.g. relabel_fraction=0.8")
    args = parser.parse_args()
    if args.threads < 1:
        parser.error(f"--threads must be >= 1, got {args.threads}")
    torch.set_num_threads(args.threads)

    start = time.perf_counter()
    if args.run:
        trainer = SkillTrainer.resume(args.run)
    else:
        extra = {}
        for item in args.set:
            key, value = item.split("=", 1)
            extra[key] = json.loads(value) if value[0] in "0123456789-[tf" else value
        config = SkillConfig(
            env=args.env, algorithm=args.algo, total_steps=args.steps, n_skills=args.skills,
            seed=args.seed, n_envs=args.n_envs, gradient_steps=args.gradient_steps,
            tensorboard=False, **extra,
        )
        trainer = SkillTrainer(config, run_dir=args.out)
        trainer.train()
    train_s = time.perf_counter() - start
    config = trainer.config
    act, disc = trainer.predict, trainer.discriminate
    acc = primitive_accuracy(act, disc, config.env_spec, config.n_skills, horizon=config.horizon)
    trans = transition_quality(act, disc, config.env_spec, config.n_skills, horizon=config.horizon)
    print(json.dumps({
        "bench": "skill_quality",
        "env": config.env,
        "algorithm": config.algorithm,
        "steps": trainer.num_timesteps,
        "seed": config.seed,
        "config": config.to_dict(),
        "train_seconds": round(train_s, 1),
        "heldout_accuracy": acc["accuracy"],
        "per_skill_accuracy": acc["per_skill_accuracy"],
        "calibration_error": trans["calibration_error"],
        "largest_jump": trans["largest_jump"],
        "pairs": trans["pairs"],
    }))


if __name__ == "__main__":
    sys.exit(report_errors(main))
