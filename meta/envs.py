"""``SkillMetaEnv``: a gymnasium env whose actions choose skills of a loaded :class:`SkillSet`.

Each meta step holds one decision for ``hold`` base steps and returns the task reward summed
over them (an option in the sense of Sutton, Precup & Singh, with a fixed duration).

- ``latent`` mode (LTS): action ``MultiDiscrete([N, N, K+1])`` = (i, j, k) -> z_{i,j,k}; i = j
  means ω_i.
- ``path`` mode (the paper's LTS-master): action ``Discrete(K+1)`` = k on the episode's
  (start, target) path -> z_{start,target,k}; needs a :class:`TransitionTask`.
- ``weights`` mode (DIAYN or any library): action ``Box(N)`` of logits -> softmax weights w; the
  base action is ``Σ_n w_n π(s, ω_n)`` for Box actions, and for Discrete ones the argmax of the
  w-mixture of the primitives' action probabilities (deterministic, as the skills act in latent
  mode and for the judge's references), or a draw from it with ``discrete_mixture="sample"``.

The meta observation (``OBSERVATION``) is the base observation, the task's goal vector (for a
transition: the one-hots of start and target) and the share of the horizon's control steps
elapsed. With ``record=True`` each step's ``info["base_observations"]`` holds the hold's base
observations. With a :class:`meta.pool.WarmStartPool` a transition episode starts from a
pooled post-warmup state of its start skill instead of running the warmup.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from meta.tasks import Task, TransitionTask
from skilllib.errors import InvalidInputError
from skilllib.latents import transition

__all__ = ["MODES", "OBSERVATION", "SkillMetaEnv", "mixture_actions", "softmax"]

MODES = ("latent", "path", "weights")
OBSERVATION = ("base", "goal", "elapsed")  # the meta observation's parts, in order
WEIGHT_LOGIT_BOUND = 15.0  # wide enough for log(1e-6), so controllers can pin a weight
MAX_WARMUP_RESETS = 10


def mixture_actions(skills, obs: np.ndarray, kind: str, values: np.ndarray, rngs,
                    discrete_mixture: str = "sample") -> list:
    """Base actions for a batch: one skills call for all rows (B·N rows in weights mode).

    ``values`` are latents (B, N) or weights (B, N); ``rngs`` one generator per row, used to
    draw from a discrete mixture.
    """
    n = skills.num_skills
    if kind == "latent":
        actions = skills.act(obs, values)
        return [int(a) for a in actions] if skills.discrete else list(actions)
    batch = np.repeat(obs, n, axis=0)
    eye = np.tile(np.eye(n, dtype=np.float32), (len(obs), 1))
    if not skills.discrete:
        acts = skills.act(batch, eye).reshape(len(obs), n, -1)
        return list(np.einsum("bn,bna->ba", values, acts).astype(np.float32))
    probs = np.einsum("bn,bna->ba", values, skills.action_probs(batch, eye).reshape(len(obs), n, -1))
    if discrete_mixture == "argmax":
        return [int(a) for a in probs.argmax(axis=1)]
    return [int(min(np.searchsorted(np.cumsum(p), rng.random()), len(p) - 1))
            for p, rng in zip(probs, rngs)]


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
        discrete_mixture: str = "argmax",
        env_kwargs: dict[str, Any] | None = None,
        record: bool = False,
        pool=None,
    ):
        if mode not in MODES:
            raise InvalidInputError(f"unknown mode {mode!r}; known: {', '.join(MODES)}")
        for label, value in (("hold", hold), ("K", K), ("horizon", horizon)):
            if int(value) != value or value <= 0:
                raise InvalidInputError(f"{label} must be an integer > 0, got {value!r}")
        if discrete_mixture not in ("sample", "argmax"):
            raise InvalidInputError(f"discrete_mixture must be sample or argmax, got {discrete_mixture!r}")
        if isinstance(task, TransitionTask):
            task.check(skills.num_skills, int(horizon))
        elif mode == "path":
            raise InvalidInputError("path mode walks a transition's path: it needs a TransitionTask, "
                                    f"got {type(task).__name__}")
        self.skills, self.task, self.mode = skills, task, mode
        self.hold, self.K, self.horizon = int(hold), int(K), int(horizon)
        self.discrete_mixture = discrete_mixture
        self.record = bool(record)
        self.n = skills.num_skills
        if pool is not None and (pool.skills != skills.label
                                 or pool.warmup != task.warmup_steps):
            raise InvalidInputError(f"the pool holds {pool.warmup}-step warmups of {pool.skills}; this "
                                    f"env runs {task.warmup_steps}-step warmups of {skills.label}")
        self.pool = pool
        self._pooled = False
        kwargs = {"max_episode_steps": task.warmup_steps + self.horizon, **(env_kwargs or {})}
        self.base = skills.make_env(**kwargs)
        base_space = self.base.observation_space
        goal_dim = task.goal_dim(self.n)
        self.observation_space = gym.spaces.Box(
            np.concatenate([base_space.low, np.zeros(goal_dim + 1)]).astype(np.float32),
            np.concatenate([base_space.high, np.ones(goal_dim + 1)]).astype(np.float32),
            dtype=np.float32,
        )
        if mode == "latent":
            self.action_space = gym.spaces.MultiDiscrete([self.n, self.n, self.K + 1])
        elif mode == "path":
            self.action_space = gym.spaces.Discrete(self.K + 1)
        else:
            self.action_space = gym.spaces.Box(
                -WEIGHT_LOGIT_BOUND, WEIGHT_LOGIT_BOUND, (self.n,), dtype=np.float32
            )
        self._obs: np.ndarray | None = None
        self._control_steps = 0

    # -- helpers ------------------------------------------------------------------------------

    def _meta_obs(self) -> np.ndarray:
        elapsed = min(self._control_steps / self.horizon, 1.0)
        return np.concatenate([self._obs, self.task.goal(self.n), [elapsed]]).astype(np.float32)

    def decode(self, action: Any) -> tuple[str, np.ndarray]:
        """The latent z (latent mode) or the weights w (weights mode) an action stands for."""
        if self.mode == "path":
            a = np.asarray(action).reshape(-1)
            if a.shape != (1,) or not np.isfinite(a[0]) or a[0] != round(float(a[0])) or not (
                    0 <= a[0] <= self.K):
                raise InvalidInputError(f"a path-mode action is one integer k in [0, {self.K}], "
                                        f"got {action!r}")
            return "latent", transition(self.task.start, self.task.target, int(a[0]), self.K,
                                        self.n)
        if self.mode == "latent":
            a = np.asarray(action).reshape(-1)
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
                raise InvalidInputError(f"a latent-mode action is three integers (i, j, k), got {action!r}")
            i, j, k = (int(x) for x in a)
            if not (0 <= i < self.n and 0 <= j < self.n and 0 <= k <= self.K):
                raise InvalidInputError(f"action (i, j, k)={(i, j, k)} is outside [0, {self.n}) x "
                                 f"[0, {self.n}) x [0, {self.K}]")
            return "latent", transition(i, j, k, self.K, self.n)
        logits = np.asarray(action, dtype=np.float64).reshape(-1)
        if logits.shape != (self.n,):
            raise InvalidInputError(f"a weights-mode action has {self.n} entries, got shape {logits.shape}")
        if not np.all(np.isfinite(logits)):
            raise InvalidInputError(f"weights-mode action contains NaN or inf: {logits.tolist()}")
        return "weights", softmax(logits).astype(np.float32)

    def base_action(self, obs: np.ndarray, kind: str, value: np.ndarray):
        """The base env action for one observation under a latent or mixture weights."""
        return mixture_actions(self.skills, obs[None], kind, value[None], [self.np_random],
                               self.discrete_mixture)[0]

    # -- the phases of reset and step, shared with the lockstep SkillMetaVecEnv ---------------

    def _begin_reset(self, seed: int | None) -> None:
        super().reset(seed=seed)
        self._base_seed = int(self.np_random.integers(2**31 - 1))

    def _reset_attempt(self, attempt: int) -> np.ndarray:
        """Reset the base env for one try at the warmup; returns its first observation.

        With a pool, the first try puts the env in a pooled post-warmup state of the start
        skill (``self._pooled``), so no warmup is run.
        """
        obs, _ = self.base.reset(seed=self._base_seed + attempt)
        self.task.reset(self.np_random, self.skills)
        self._pooled = False
        if self.pool is not None and attempt == 0:
            pooled = self.pool.reset(self.base, self.task.start, self.np_random)
            if pooled is not None:
                obs, self._pooled = pooled, True
        return np.asarray(obs, dtype=np.float32)

    def _finish_reset(self, obs: np.ndarray, warmup: int, attempt: int):
        self._obs = np.asarray(obs, dtype=np.float32)
        self._control_steps = 0
        return self._meta_obs(), {"warmup_steps": warmup, "base_seed": self._base_seed + attempt,
                                  "pooled": self._pooled,
                                  **self.task.diagnostics(self._obs, self.skills)}

    def _finish_reset_alone(self, first_attempt: int):
        """Retry the warmup one env at a time from ``first_attempt`` (the start skill fell)."""
        warmup = self.task.warmup_steps
        for attempt in range(first_attempt, MAX_WARMUP_RESETS + 1):
            obs = self._reset_attempt(attempt)
            if self._pooled:
                return self._finish_reset(obs, 0, attempt)
            if attempt == MAX_WARMUP_RESETS:  # the start skill never survives its warmup
                return self._finish_reset(obs, 0, attempt)
            latent = self.task.warmup_latent(self.skills)
            survived = True
            for _ in range(warmup):
                obs, _, terminated, truncated, _ = self.base.step(
                    self.base_action(obs, "latent", latent))
                if terminated or truncated:
                    survived = False
                    break
            if survived:
                return self._finish_reset(obs, warmup, attempt)
        raise AssertionError("unreachable")

    def _begin_step(self, action) -> tuple[str, np.ndarray, int]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        kind, value = self.decode(action)
        task = self.task
        if (isinstance(task, TransitionTask) and task.arrive
                and task.in_window(self._control_steps, self.horizon)):
            # the ending window runs the target primitive itself (TransitionTask's arrive)
            if kind == "latent":
                value = self.skills.latent(task.target).astype(np.float32)
            else:
                value = np.eye(self.n, dtype=np.float32)[task.target]
        self._kind, self._value = kind, value
        self._next_obs, self._env_rewards = [], []
        self._ended = (False, False)
        return kind, value, min(self.hold, self.horizon - self._control_steps)

    def _advance(self, base_action) -> bool:
        """One base step of the current hold; True when the base episode ended."""
        obs, reward, terminated, truncated, _ = self.base.step(base_action)
        self._obs = np.asarray(obs, dtype=np.float32)
        self._next_obs.append(self._obs)
        self._env_rewards.append(float(reward))
        self._ended = (bool(terminated), bool(truncated))
        return terminated or truncated

    def _finish_step(self, rewards: np.ndarray | None = None):
        """The meta transition of the hold; ``rewards`` may pass task rewards computed in a batch."""
        first = self._control_steps
        if rewards is None:
            rewards = self.task.rewards(np.stack(self._next_obs), np.asarray(self._env_rewards),
                                        self.skills, np.arange(first, first + len(self._next_obs)),
                                        self.horizon)
        self._control_steps += len(self._next_obs)
        terminated, truncated = self._ended
        reward = float(np.sum(rewards))
        if terminated:  # the control steps it will not live
            reward += self.task.unlived_reward(self._control_steps, self.horizon)
        truncated = bool(truncated or (self._control_steps >= self.horizon and not terminated))
        info = {"base_steps": len(self._next_obs), self._kind: self._value.tolist(),
                **self.task.diagnostics(self._obs, self.skills)}
        if self.record:
            info["base_observations"] = np.stack(self._next_obs)
        return self._meta_obs(), reward, terminated, truncated, info

    # -- gymnasium API ------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._begin_reset(seed)
        return self._finish_reset_alone(0)

    def step(self, action):
        kind, value, steps = self._begin_step(action)
        for _ in range(steps):
            if self._advance(self.base_action(self._obs, kind, value)):
                break
        return self._finish_step()

    def close(self):
        self.base.close()
