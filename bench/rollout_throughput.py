"""Env-steps/s rolling out one skill through an ONNX SkillSet, against raw stepping and SB3.

    python bench/rollout_throughput.py [--steps 3000] [--envs pendulum,halfcheetah]

For each env and n_envs in (1, 16, 64), in a gymnasium SyncVectorEnv: (a) raw stepping with
random actions from the action space, (b) a skill run through ``SkillSet.act`` (batched ONNX),
(c) the same skill through SB3's ``model.predict`` on the trained SAC policy. A tiny run is
trained and published into a temporary library first (the speed does not depend on training).
Prints one JSON line. Targets: skill >= 0.7x raw at n_envs = 1, >= 0.85x at 64, and >= 10x
the SB3 predict loop at n_envs = 1.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time

import gymnasium as gym
import numpy as np

from export import export_trainer
from skilllib import SkillLibrary
from skilllib.cli.usage import report_errors
from skilllib.envs import make_env
from skilllib.train.config import SkillConfig
from skilllib.train.trainer import SkillTrainer


def _vector(env: str, n: int) -> gym.vector.SyncVectorEnv:
    return gym.vector.SyncVectorEnv(
        [lambda: make_env(env, max_episode_steps=250)] * n,
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )


def _rate(env: str, n: int, steps: int, act) -> float:
    envs = _vector(env, n)
    obs, _ = envs.reset(seed=0)
    envs.action_space.seed(0)
    rounds = max(1, steps // n)
    for _ in range(10):  # warm-up
        obs, *_ = envs.step(act(envs, obs))
    start = time.perf_counter()
    for _ in range(rounds):
        obs, *_ = envs.step(act(envs, obs))
    elapsed = time.perf_counter() - start
    envs.close()
    return rounds * n / elapsed


def _call_us(fn, calls: int = 3000) -> float:
    for _ in range(200):
        fn()
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", default="pendulum,halfcheetah")
    parser.add_argument("--steps", type=int, default=3000, help="env steps per measurement")
    parser.add_argument("--n-envs", default="1,16,64")
    args = parser.parse_args()

    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for env in args.envs.split(","):
            trainer = SkillTrainer(SkillConfig(env=env, total_steps=300, learning_starts=100,
                                               batch_size=32, n_envs=2, tensorboard=False))
            trainer.train()
            export_trainer(trainer, f"{tmp}/{env}", evaluate=False)
            lib = SkillLibrary(f"{tmp}/lib")
            skills = lib.load(env, lib.publish(f"{tmp}/{env}", env))
            z1 = skills.latent(1)
            model = trainer.model
            rows = {}
            for n in (int(x) for x in args.n_envs.split(",")):
                z = np.repeat(z1[None], n, axis=0)

                def sb3(envs, obs, z=z, model=model):
                    return model.predict(np.concatenate([obs, z], axis=1), deterministic=True)[0]

                raw = _rate(env, n, args.steps, lambda envs, obs: envs.action_space.sample())
                skill = _rate(env, n, args.steps,
                              lambda envs, obs, z=z, skills=skills: skills.act(obs, z))
                predict = _rate(env, n, args.steps, sb3)
                rows[str(n)] = {
                    "raw_steps_per_s": round(raw, 1),
                    "skillset_steps_per_s": round(skill, 1),
                    "sb3_predict_steps_per_s": round(predict, 1),
                    "skillset_vs_raw": round(skill / raw, 3),
                    "skillset_vs_sb3": round(skill / predict, 2),
                }
            # the policy call alone, one observation at a time, without the env step
            obs1 = skills.make_env().reset(seed=0)[0][None].astype(np.float32)
            rows["inference_us_per_call_batch1"] = {
                "skillset": round(_call_us(
                    lambda s=skills, o=obs1, z=z1: s.act(o, z[None])), 1),
                "sb3_predict": round(_call_us(lambda m=model, o=obs1, z=z1: m.predict(
                    np.concatenate([o, z[None]], axis=1), deterministic=True)), 1),
            }
            rows["inference_us_per_call_batch1"]["sb3_over_skillset"] = round(
                rows["inference_us_per_call_batch1"]["sb3_predict"]
                / rows["inference_us_per_call_batch1"]["skillset"], 2)
            results[env] = rows
    print(json.dumps({"bench": "rollout_throughput", "steps": args.steps, "results": results}))


if __name__ == "__main__":
    sys.exit(report_errors(main))
