"""SAC from scratch on a downstream task: the baseline a user would otherwise run.

The project's SAC (``sac_impl`` as the skill trainer resolves it: FastSAC for Box actions,
FastDiscreteSAC for CartPole), SB3's API, on the task env itself with networks of the skill
libraries' size (paper Table 2's width for the base env's spaces: 3 × 64 for HalfCheetah,
3 × 32 for classic control). The deterministic
policy is evaluated on held-out episodes at every checkpoint (base env steps).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from skilllib.downstream import CheckpointCurve, run_episodes
from skilllib.seeding import seed_everything
from skilllib.train.config import default_width
from skilllib.train.impl import resolve_sac_impl, sac_class

__all__ = ["SAC_SETTINGS", "train_sac"]

#: the baseline's settings (SB3's SAC defaults but for the network, the buffer and the warmup)
SAC_SETTINGS = {"learning_rate": 3e-4, "buffer_size": 1_000_000, "learning_starts": 5000,
                "batch_size": 256, "tau": 0.005, "gamma": 0.99, "train_freq": 1,
                "gradient_steps": 1, "ent_coef": "auto"}


def train_sac(task_id: str, budget_steps: int, checkpoints: Sequence[int], seed: int,
              eval_seeds: Sequence[int], sac_impl: str = "auto", **overrides: Any
              ) -> dict[str, Any]:
    """SAC on ``task_id`` for ``budget_steps`` env steps (its env reset from ``1000 · seed``;
    random actions for the first :data:`SAC_SETTINGS` ``learning_starts``, at most a fifth of
    the budget);
    the held-out success and return of its deterministic policy at every checkpoint, each
    episode's success beside the mean. Returns ``{"curve": [...], "model": SAC}``."""
    seed_everything(seed)
    probe = gym.make(task_id)
    # the skill libraries' width for the base env's spaces (paper Table 2 by size)
    base = spaces.Box(-np.inf, np.inf, (probe.unwrapped.base_dim,), np.float32)
    hidden = default_width(base, probe.action_space)
    discrete = isinstance(probe.action_space, spaces.Discrete)
    probe.close()
    env = DummyVecEnv([lambda: Monitor(gym.make(task_id))])
    env.seed(1000 * int(seed))  # each seed's own stream, as a master's (meta.learners)
    settings = {**SAC_SETTINGS, **overrides}
    if "learning_starts" not in overrides:  # a short budget still learns: at most a fifth random
        settings["learning_starts"] = min(SAC_SETTINGS["learning_starts"],
                                          max(1, int(budget_steps) // 5))
    extra = {"target_entropy_ratio": 0.5} if discrete else {}
    model = sac_class(resolve_sac_impl(sac_impl), discrete)(
        "MlpPolicy", env, policy_kwargs={"net_arch": [hidden] * 3}, seed=seed, device="cpu",
        verbose=0, **settings, **extra)
    model.set_logger(Logger(None, []))  # SB3's own would leave an empty /tmp folder behind

    def evaluate(m) -> dict[str, float]:
        def act(obs):
            return m.predict(np.asarray(obs, np.float32), deterministic=True)[0]
        result = run_episodes(lambda: gym.make(task_id), act, eval_seeds)
        return {"success": float(np.mean(result["success"])),
                "return": float(np.mean(result["return"])),
                "episode_success": [float(x) for x in result["success"]]}

    callback = CheckpointCurve(evaluate, checkpoints)
    model.learn(int(budget_steps), callback=callback)
    while callback.pending:
        callback.points.append({"steps": callback.pending.pop(0), **evaluate(model)})
    env.close()
    return {"curve": callback.points, "model": model, "trained_steps": int(model.num_timesteps)}
