"""Env-steps/s of the skill trainer against plain SB3 SAC with the same networks and settings.

    python bench/train_throughput.py [--steps 6000] [--n-envs 4] [--gradient-steps 1]

Every side runs on the same skill-conditioned vector env (obs + z) with the same networks,
batch size, n_envs, learning_starts and gradient steps, one torch thread, best of
``--repeats`` rounds, all in this one process. Each round trains every side afresh, by turns
of ``--chunk`` env steps (500: about a second each), so that a slow spell of the shared machine,
which lasts seconds to minutes, falls on every side alike; ``--chunk 0`` gives each side its
whole run as one turn (the protocol before round 17, whose rounds spread 1.8–3.1 here
on one commit):

- Box envs: the LTS and the DIAYN trainer (``sac_impl="fast"``: FastSAC with the skill
  objective: discriminator update, relabelling and reward on every sampled batch) against
  plain ``stable_baselines3.SAC`` (no objective), and the LTS trainer on the reference path
  (``sac_impl="reference"``: SB3's own SAC, the same objective with autograd);
- Discrete envs: the trainer (FastDiscreteSAC + objective) against the reference trainer
  (``DiscreteSAC`` + the autograd objective), and the two SAC updates alone.

Prints one JSON line. Target (issue 9): trainer >= 2.0x plain SB3 SAC on Pendulum and
HalfCheetah.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace

import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import DummyVecEnv

from skilllib.cli.usage import report_errors
from skilllib.seeding import seed_everything
from skilllib.train.config import SkillConfig
from skilllib.train.discrete_sac import DiscreteSAC
from skilllib.train.fast.discrete_sac import FastDiscreteSAC
from skilllib.train.trainer import SkillTrainer, make_skill_vec_env


def _rates(builds: dict, steps: int, repeats: int, chunk: int) -> tuple[dict, list[dict]]:
    """Best env-steps/s of each build over ``repeats`` rounds, and every round's rates.

    Every round builds each model afresh and trains them all by turns, ``chunk`` env steps at a
    time (``learn(chunk, reset_num_timesteps=False)`` continues where the last call stopped),
    so that a slow spell of the shared machine, which lasts seconds to minutes here, falls on
    every side alike; ``chunk`` 0 runs each model's whole ``learn(steps)`` in one call, by
    turns (the protocol of rounds 2–16).
    """
    chunk = steps if chunk == 0 else min(int(chunk), steps)
    rounds = []
    for _ in range(repeats):
        models = {name: build() for name, build in builds.items()}
        seconds = dict.fromkeys(builds, 0.0)
        done = 0
        while done < steps:
            part = min(chunk, steps - done)
            for name, model in models.items():
                start = time.perf_counter()
                model.learn(part, reset_num_timesteps=done == 0)
                seconds[name] += time.perf_counter() - start
            done += part
        # the steps each really took (a vector env steps n_envs at a time)
        rounds.append({name: models[name].num_timesteps / seconds[name] for name in builds})
        del models
    best = {name: round(max(r[name] for r in rounds), 1) for name in builds}
    return best, rounds


def _plain(cls, config: SkillConfig):
    def build():
        seed_everything(config.seed)
        # plain SB3: its own DummyVecEnv (the trainer's SkillVecEnv skips its infos deepcopy)
        return cls("MlpPolicy", make_skill_vec_env(config, DummyVecEnv),
                   learning_rate=config.learning_rate,
                   buffer_size=config.buffer_size, learning_starts=config.learning_starts,
                   batch_size=config.batch_size, tau=config.tau, gamma=config.gamma,
                   train_freq=config.train_freq, gradient_steps=config.gradient_steps,
                   policy_kwargs={"net_arch": [config.net_hidden] * config.layers},
                   seed=config.seed, device="cpu")
    return build


def _trainer(config: SkillConfig):
    def build():
        return SkillTrainer(config).model
    return build


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", default="pendulum,halfcheetah,cartpole")
    parser.add_argument("--steps", type=int, default=6000)
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--gradient-steps", type=int, default=1)
    parser.add_argument("--learning-starts", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3, help="best of this many rounds")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--chunk", type=int, default=500,
                        help="env steps each model trains before the next takes its turn "
                             "(0: each model's whole run in one turn)")
    args = parser.parse_args()
    for name in ("steps", "repeats", "threads"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.chunk < 0:
        parser.error(f"--chunk must be >= 0 (0: whole runs), got {args.chunk}")
    torch.set_num_threads(args.threads)

    results = {}
    for env in args.envs.split(","):
        configs = {algo: SkillConfig(
            env=env, algorithm=algo, total_steps=args.steps, n_envs=args.n_envs,
            gradient_steps=args.gradient_steps, learning_starts=args.learning_starts,
            tensorboard=False) for algo in ("lts", "diayn")}
        lts = configs["lts"]
        discrete = isinstance(make_skill_vec_env(lts).action_space, spaces.Discrete)
        builds = {"lts_steps_per_s": _trainer(lts),
                  "diayn_steps_per_s": _trainer(configs["diayn"]),
                  "reference_lts_steps_per_s": _trainer(replace(lts, sac_impl="reference"))}
        if discrete:
            builds.update({"fast_discrete_sac_steps_per_s": _plain(FastDiscreteSAC, lts),
                           "discrete_sac_steps_per_s": _plain(DiscreteSAC, lts)})
        else:
            builds["sb3_sac_steps_per_s"] = _plain(SAC, lts)
        row, rounds = _rates(builds, args.steps, args.repeats, args.chunk)
        row["lts_ratio_vs_reference"] = round(row["lts_steps_per_s"]
                                              / row["reference_lts_steps_per_s"], 3)
        if discrete:
            row["sac_update_ratio"] = round(row["fast_discrete_sac_steps_per_s"]
                                            / row["discrete_sac_steps_per_s"], 3)
        else:
            row["lts_ratio"] = round(row["lts_steps_per_s"] / row["sb3_sac_steps_per_s"], 3)
            row["diayn_ratio"] = round(row["diayn_steps_per_s"] / row["sb3_sac_steps_per_s"], 3)
            # each round's own ratio, both sides of it measured over the same minutes
            row["lts_ratio_per_round"] = [round(r["lts_steps_per_s"] / r["sb3_sac_steps_per_s"],
                                                3) for r in rounds]
        results[env] = row
    print(json.dumps({"bench": "train_throughput", **vars(args), "results": results}))


if __name__ == "__main__":
    sys.exit(report_errors(main))
