"""Decisions/s and base env-steps/s through SkillMetaEnv while PPO collects, with and without
the warm-start pool, against raw random stepping.

    python bench/meta_throughput.py [--env pendulum] [--n-envs 8] [--steps 4096]

PPO (n_envs vectorised SkillMetaEnv of a transition task: path mode on the shipped ENV/lts
library, weights mode on ENV/diayn) collects ``steps`` decisions, once running every episode's
200-step warmup and once resetting from a warm-start pool (64 states per start skill, built
before the clock starts; its build time is reported beside); only the collection phases are
timed (not the gradient updates). Base steps are counted from each step's
``info["base_steps"]`` (warmup steps not included). Raw: a gymnasium SyncVectorEnv of n_envs
base envs stepped with random actions. Prints one JSON line. Target: >= 0.5x raw.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from meta import TransitionTask
from meta.train import MetaConfig, build_pool, make_meta_vec_env
from skilllib import pretrained
from skilllib.cli.usage import report_errors
from skilllib.envs import make_env


class CollectionTimer(BaseCallback):
    """Sums base steps and the wall time spent collecting rollouts."""

    def __init__(self):
        super().__init__()
        self.base_steps, self.decisions, self.seconds, self._start = 0, 0, 0.0, 0.0

    def _on_rollout_start(self) -> None:
        self._start = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.seconds += time.perf_counter() - self._start

    def _on_step(self) -> bool:
        self.base_steps += sum(info["base_steps"] for info in self.locals["infos"])
        self.decisions += len(self.locals["infos"])
        return True


def raw_rate(env: str, n: int, steps: int) -> float:
    envs = gym.vector.SyncVectorEnv([lambda: make_env(env)] * n,
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    envs.reset(seed=0)
    rounds = steps // n
    start = time.perf_counter()
    for _ in range(rounds):
        envs.step(envs.action_space.sample())
    return rounds * n / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pendulum")
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=4096, help="decisions collected")
    args = parser.parse_args()

    lib = pretrained()
    results, pool_seconds = {}, {}
    for algorithm, mode in (("lts", "path"), ("diayn", "weights")):
        skills = lib.load(f"{args.env}/{algorithm}")
        for pool_size in (0, 64):
            config = MetaConfig(mode=mode, n_envs=args.n_envs, n_steps=128, pool_size=pool_size)
            task = TransitionTask()
            began = time.perf_counter()
            pool = build_pool(skills, task, config)
            if pool is not None:
                pool_seconds[mode] = round(time.perf_counter() - began, 2)
            env = make_meta_vec_env(skills, task, config, pool)
            model = PPO("MlpPolicy", env, n_steps=config.n_steps, batch_size=128, n_epochs=1,
                        seed=0, device="cpu")
            timer = CollectionTimer()
            model.learn(args.steps, callback=timer)
            key = f"{mode}_{'pool' if pool_size else 'warmup'}"
            results[key] = {"decisions_per_s": round(timer.decisions / timer.seconds, 1),
                            "base_steps_per_s": round(timer.base_steps / timer.seconds, 1)}
    raw = raw_rate(args.env, args.n_envs, 40_000)
    print(json.dumps({
        "bench": "meta_throughput", "env": args.env, "n_envs": args.n_envs,
        "decisions": args.steps, "raw_steps_per_s": round(raw, 1), "meta": results,
        "pool_build_seconds": pool_seconds,
        "pool_speedup": {mode: round(results[f"{mode}_pool"]["decisions_per_s"]
                                     / results[f"{mode}_warmup"]["decisions_per_s"], 2)
                         for mode in ("path", "weights")},
        "ratio_to_raw": {k: round(v["base_steps_per_s"] / raw, 3) for k, v in results.items()},
    }))


if __name__ == "__main__":
    sys.exit(report_errors(main))
