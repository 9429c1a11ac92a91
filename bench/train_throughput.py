"""Env-steps/s of the LTS trainer against plain SB3 SAC with the same networks and settings.

    python bench/train_throughput.py [--steps 6000] [--n-envs 4] [--gradient-steps 1]

Both run on the same skill-conditioned vector env (obs + z), with the same networks, batch size,
n_envs, learning_starts and gradient steps; the LTS trainer adds the discriminator update,
relabelling and reward recomputation on every sampled batch. Prints one JSON line.
Target: ratio >= 0.9.
"""

from __future__ import annotations

import argparse
import json
import time

from stable_baselines3 import SAC

from skilllib.seeding import seed_everything
from skilllib.train.config import SkillConfig
from skilllib.train.trainer import SkillTrainer, make_skill_vec_env


def _rate(learn, steps: int, repeats: int) -> float:
    best = 0.0
    for _ in range(repeats):
        model = learn()
        start = time.perf_counter()
        model.learn(steps)
        best = max(best, steps / (time.perf_counter() - start))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", default="pendulum,halfcheetah")
    parser.add_argument("--steps", type=int, default=6000)
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--gradient-steps", type=int, default=1)
    parser.add_argument("--learning-starts", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=2, help="best of this many runs")
    args = parser.parse_args()

    results = {}
    for env in args.envs.split(","):
        config = SkillConfig(
            env=env, algorithm="lts", total_steps=args.steps, n_envs=args.n_envs,
            gradient_steps=args.gradient_steps, learning_starts=args.learning_starts,
            tensorboard=False,
        )

        def lts():
            return SkillTrainer(config).model

        def sac():
            seed_everything(config.seed)
            return SAC(
                "MlpPolicy", make_skill_vec_env(config), learning_rate=config.learning_rate,
                buffer_size=config.buffer_size, learning_starts=config.learning_starts,
                batch_size=config.batch_size, tau=config.tau, gamma=config.gamma,
                train_freq=config.train_freq, gradient_steps=config.gradient_steps,
                policy_kwargs={"net_arch": [config.net_hidden] * config.layers},
                seed=config.seed, device="cpu",
            )

        lts_rate = _rate(lts, args.steps, args.repeats)
        sac_rate = _rate(sac, args.steps, args.repeats)
        results[env] = {
            "lts_steps_per_s": round(lts_rate, 1),
            "sac_steps_per_s": round(sac_rate, 1),
            "ratio": round(lts_rate / sac_rate, 3),
        }
    print(json.dumps({"bench": "train_throughput", **vars(args), "results": results}))


if __name__ == "__main__":
    main()
