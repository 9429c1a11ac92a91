"""Base env-steps/s through SkillMetaEnv while PPO collects, against raw random stepping.

    python bench/meta_throughput.py [--env pendulum] [--n-envs 8] [--steps 2048]

PPO (n_envs vectorised SkillMetaEnv, latent and weights modes) collects ``steps`` meta steps;
only the collection phases are timed (not the gradient updates), and base steps are counted
from each step's ``info["base_steps"]``. Raw: a gymnasium SyncVectorEnv of n_envs base envs
stepped with random actions. A tiny skill set is trained and published first. Prints one JSON
line. Target: >= 0.5x raw.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from export import export_trainer
from meta import TransitionTask
from meta.train import MetaConfig, make_meta_vec_env
from skilllib import SkillLibrary
from skilllib.envs import make_env
from skilllib.train.config import SkillConfig
from skilllib.train.trainer import SkillTrainer


class CollectionTimer(BaseCallback):
    """Sums base steps and the wall time spent collecting rollouts."""

    def __init__(self):
        super().__init__()
        self.base_steps, self.seconds, self._start = 0, 0.0, 0.0

    def _on_rollout_start(self) -> None:
        self._start = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.seconds += time.perf_counter() - self._start

    def _on_step(self) -> bool:
        self.base_steps += sum(info["base_steps"] for info in self.locals["infos"])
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
    parser.add_argument("--steps", type=int, default=1024, help="meta steps collected")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        trainer = SkillTrainer(SkillConfig(env=args.env, total_steps=300, learning_starts=100,
                                           batch_size=32, n_envs=2, tensorboard=False))
        trainer.train()
        export_trainer(trainer, f"{tmp}/export", evaluate=False)
        lib = SkillLibrary(f"{tmp}/lib")
        skills = lib.load("s", lib.publish(f"{tmp}/export", "s"))
        results = {}
        for mode in ("latent", "weights"):
            config = MetaConfig(mode=mode, n_envs=args.n_envs, n_steps=128)
            env = make_meta_vec_env(skills, TransitionTask(), config)
            model = PPO("MlpPolicy", env, n_steps=config.n_steps, batch_size=128, n_epochs=1,
                        seed=0, device="cpu")
            timer = CollectionTimer()
            model.learn(args.steps, callback=timer)
            results[mode] = round(timer.base_steps / timer.seconds, 1)
        raw = raw_rate(args.env, args.n_envs, 40_000)
    print(json.dumps({
        "bench": "meta_throughput", "env": args.env, "n_envs": args.n_envs,
        "meta_steps": args.steps, "raw_steps_per_s": round(raw, 1),
        "meta_base_steps_per_s": results,
        "ratio": {mode: round(rate / raw, 3) for mode, rate in results.items()},
    }))


if __name__ == "__main__":
    main()
