"""``SkillMetaEnv``: a gymnasium env whose actions choose skills of a loaded :class:`SkillSet`.

Each meta step holds one decision for ``hold`` base steps and returns the task reward summed
over them (an option in the sense of Sutton, Precup & Singh, with a fixed duration).

- ``latent`` mode (LTS): action ``MultiDiscrete([N, N, K+1])`` = (i, j, k) -> z_{i,j,k}; i = j
  means ω_i.
- ``weights`` mode (DIAYN or any library): action ``Box(N)`` of logits -> softmax weights w; the
  base action is ``Σ_n w_n π(s, ω_n)`` for Box actions, and for Discrete ones an action drawn
  from (or the argmax of) the w-mixture of the primitives' action probabilities.

The meta observation is the base observation followed by the task's goal vector.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from meta.tasks import Task, TransitionTask
from skilllib.latents import transition

__all__ = ["MODES", "SkillMetaEnv", "softmax"]

MODES = ("latent", "weights")
WEIGHT_LOGIT_BOUND = 15.0  # wide enough for log(1e-6), so controllers can pin a weight
MAX_WARMUP_RESETS = 10


def softmax(logits: np.ndarray) -> np.ndarray:
    """Softmax over the last axis, stable for large logits."""
    shifted = logits - np.max(logits, axis=-1, keepdims=True)
    e = np.exp(shifted)
    return e / e.sum(axis=-1, keepdims=True)


class SkillMetaEnv(gym.Env):
    """Meta-level control over a skill set for a task (transition or extrinsic)."""

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        skills,
        task: Task,
        mode: str = "latent",
        hold: int = 50,
        K: int = 10,
        horizon: int = 500,
        discrete_mixture: str = "sample",
        env_kwargs: dict[str, Any] | None = None,
    ):
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; known: {', '.join(MODES)}")
        for label, value in (("hold", hold), ("K", K), ("horizon", horizon)):
            if int(value) != value or value <= 0:
                raise ValueError(f"{label} must be an integer > 0, got {value!r}")
        if discrete_mixture not in ("sample", "argmax"):
            raise ValueError(f"discrete_mixture must be sample or argmax, got {discrete_mixture!r}")
        if isinstance(task, TransitionTask):
            task.check(skills.num_skills)
        self.skills, self.task, self.mode = skills, task, mode
        self.hold, self.K, self.horizon = int(hold), int(K), int(horizon)
        self.discrete_mixture = discrete_mixture
        self.n = skills.num_skills
        kwargs = {"max_episode_steps": task.warmup_steps + self.horizon, **(env_kwargs or {})}
        self.base = skills.make_env(**kwargs)
        base_space = self.base.observation_space
        goal_dim = task.goal_dim(self.n)
        self.observation_space = gym.spaces.Box(
            np.concatenate([base_space.low, np.zeros(goal_dim)]).astype(np.float32),
            np.concatenate([base_space.high, np.ones(goal_dim)]).astype(np.float32),
            dtype=np.float32,
        )
        if mode == "latent":
            self.action_space = gym.spaces.MultiDiscrete([self.n, self.n, self.K + 1])
        else:
            self.action_space = gym.spaces.Box(
                -WEIGHT_LOGIT_BOUND, WEIGHT_LOGIT_BOUND, (self.n,), dtype=np.float32
            )
        self._eye = np.eye(self.n, dtype=np.float32)
        self._obs: np.ndarray | None = None
        self._control_steps = 0

    # -- helpers ------------------------------------------------------------------------------

    def _meta_obs(self) -> np.ndarray:
        return np.concatenate([self._obs, self.task.goal(self.n)]).astype(np.float32)

    def decode(self, action: Any) -> tuple[str, np.ndarray]:
        """The latent z (latent mode) or the weights w (weights mode) an action stands for."""
        if self.mode == "latent":
            a = np.asarray(action).reshape(-1)
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
                raise ValueError(f"a latent-mode action is three integers (i, j, k), got {action!r}")
            i, j, k = (int(x) for x in a)
            if not (0 <= i < self.n and 0 <= j < self.n and 0 <= k <= self.K):
                raise ValueError(f"action (i, j, k)={(i, j, k)} is outside [0, {self.n}) x "
                                 f"[0, {self.n}) x [0, {self.K}]")
            return "latent", transition(i, j, k, self.K, self.n)
        logits = np.asarray(action, dtype=np.float64).reshape(-1)
        if logits.shape != (self.n,):
            raise ValueError(f"a weights-mode action has {self.n} entries, got shape {logits.shape}")
        if not np.all(np.isfinite(logits)):
            raise ValueError(f"weights-mode action contains NaN or inf: {logits.tolist()}")
        return "weights", softmax(logits).astype(np.float32)

    def base_action(self, obs: np.ndarray, kind: str, value: np.ndarray):
        """The base env action for one observation under a latent or mixture weights."""
        if kind == "latent":
            action = self.skills.act(obs, value)
            return int(action) if self.skills.discrete else action
        batch = np.repeat(obs[None], self.n, axis=0)
        if not self.skills.discrete:
            return (value @ self.skills.act(batch, self._eye)).astype(np.float32)
        probs = value @ self.skills.action_probs(batch, self._eye)
        if self.discrete_mixture == "argmax":
            return int(np.argmax(probs))
        return int(min(np.searchsorted(np.cumsum(probs), self.np_random.random()), len(probs) - 1))

    def _warmup(self, obs: np.ndarray, steps: int) -> tuple[np.ndarray, bool]:
        """Run the task's warmup latent: the last observation and whether the episode lives."""
        latent = self.task.warmup_latent(self.skills)
        for _ in range(steps):
            obs, _, terminated, truncated, _ = self.base.step(self.base_action(obs, "latent", latent))
            if terminated or truncated:
                return obs, False
        return obs, True

    # -- gymnasium API ------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        base_seed = int(self.np_random.integers(2**31 - 1))
        warmup = self.task.warmup_steps
        for attempt in range(MAX_WARMUP_RESETS + 1):
            obs, _ = self.base.reset(seed=base_seed + attempt)
            self.task.reset(self.np_random, self.skills)
            if attempt == MAX_WARMUP_RESETS:  # the start skill never survives its warmup
                warmup = 0
                break
            obs, survived = self._warmup(obs, warmup)
            if survived:
                break
        self._obs = np.asarray(obs, dtype=np.float32)
        self._control_steps = 0
        return self._meta_obs(), {"warmup_steps": warmup, "base_seed": base_seed + attempt,
                                  **self.task.diagnostics(self._obs, self.skills)}

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        kind, value = self.decode(action)
        steps = min(self.hold, self.horizon - self._control_steps)
        obs = self._obs
        next_obs, env_rewards = [], []
        terminated = truncated = False
        for _ in range(steps):
            obs, reward, terminated, truncated, _ = self.base.step(self.base_action(obs, kind, value))
            obs = np.asarray(obs, dtype=np.float32)
            next_obs.append(obs)
            env_rewards.append(float(reward))
            if terminated or truncated:
                break
        self._obs = obs
        self._control_steps += len(next_obs)
        reward = float(np.sum(self.task.rewards(np.stack(next_obs), np.asarray(env_rewards),
                                                self.skills)))
        truncated = bool(truncated or (self._control_steps >= self.horizon and not terminated))
        info = {"base_steps": len(next_obs), kind: value.tolist(),
                **self.task.diagnostics(obs, self.skills)}
        return self._meta_obs(), reward, bool(terminated), truncated, info

    def close(self):
        self.base.close()
