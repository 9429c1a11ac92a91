"""Batched rollouts of skill latents in a gymnasium vector env (numpy only, no torch).

A policy here is any callable ``act(obs (B, obs_dim), z (B, N)) -> actions (B, ...)``: a
trainer's ``predict``, an ONNX ``SkillSet.act``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from skilllib.envs import EnvSpec, make_env

__all__ = ["Rollouts", "rollout_latents"]

Policy = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Rollouts:
    """States visited by each (latent, episode), time-major within an episode."""

    observations: np.ndarray
    """(L, E, T, obs_dim) float32: observation before each of the T steps"""
    alive: np.ndarray
    """(L, E, T) bool: False once the episode has terminated"""

    def states(self, latent: int, burn_in: int = 0) -> np.ndarray:
        """All live observations of one latent after ``burn_in`` steps, (n, obs_dim).

        Where every episode ended within ``burn_in`` steps (a falling CartPole), all of them.
        """
        alive = self.alive[latent].copy()
        if alive[:, burn_in:].any():
            alive[:, :burn_in] = False
        return self.observations[latent][alive]


def rollout_latents(
    act: Policy,
    env: EnvSpec | str,
    latents: np.ndarray,
    episodes: int = 1,
    seed: int = 0,
    horizon: int = 250,
    env_kwargs: dict | None = None,
) -> Rollouts:
    """Run every latent of ``latents`` (L, N) for ``episodes`` episodes of ``horizon`` steps.

    ``env`` is the spec that makes the env (a library's ``SkillSet.env_spec``, a config's
    ``env_spec``; a preset key is taken too). All L·E episodes step together in one vector env; episode ``e`` of latent ``l`` is reset
    with seed ``seed + l·episodes + e``.
    """
    latents = np.asarray(latents, dtype=np.float32)
    n_latents = len(latents)
    batch = n_latents * episodes
    envs = gym.vector.SyncVectorEnv(
        [lambda: make_env(env, max_episode_steps=horizon, **(env_kwargs or {}))] * batch,
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    try:
        obs, _ = envs.reset(seed=[seed + b for b in range(batch)])
        z = np.repeat(latents, episodes, axis=0)
        observations = np.zeros((batch, horizon, obs.shape[-1]), dtype=np.float32)
        alive = np.zeros((batch, horizon), dtype=bool)
        live = np.ones(batch, dtype=bool)
        for t in range(horizon):
            observations[:, t] = obs
            alive[:, t] = live
            obs, _, terminated, truncated, _ = envs.step(act(obs.astype(np.float32), z))
            live &= ~(terminated | truncated)
            if not live.any():
                break
    finally:
        envs.close()
    shape = (n_latents, episodes)
    return Rollouts(observations.reshape(*shape, horizon, -1), alive.reshape(*shape, horizon))
