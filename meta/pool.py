"""Warm-start pools: post-warmup simulator states of each start skill, to reset meta episodes.

A transition meta episode starts after ``warmup`` base steps of the start primitive alone. A
pool runs those warmups once, for ``size`` seeds per start skill in one lockstep batch, and
keeps each survivor's simulator state (MuJoCo's qpos/qvel, the classic-control ``state``) and
observation; a :class:`meta.SkillMetaEnv` given the pool resets a meta episode by putting the
base env in one of them instead of re-running the warmup. Table 1 trials never use a pool:
their warmups from their own seeds are the measurement.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skilllib.envs import get_sim_state, set_sim_state
from skilllib.errors import InvalidInputError

__all__ = ["WarmStartPool"]


@dataclass
class WarmStartPool:
    """Per start skill ``i``: ``states[i]`` (P_i, state dim) and ``observations[i]`` (P_i, obs)."""

    states: list[np.ndarray]
    observations: list[np.ndarray]
    warmup: int
    skills: str
    """``name@version`` of the skill set whose primitives ran the warmups"""

    @classmethod
    def build(cls, skills, warmup: int, size: int = 64, seed: int = 0,
              env_kwargs: dict | None = None) -> WarmStartPool:
        """Run ``size`` warmups of ``warmup`` steps per primitive from seeds ``seed, seed+1, ..``
        (one batched policy call per base step) and keep the states of the survivors."""
        if int(size) != size or size <= 0:
            raise InvalidInputError(f"pool size must be an integer > 0, got {size!r}")
        if int(warmup) != warmup or warmup < 0:
            raise InvalidInputError(f"warmup must be an integer >= 0, got {warmup!r}")
        n = skills.num_skills
        kwargs = {"max_episode_steps": warmup + 1, **(env_kwargs or {})}
        envs = [skills.make_env(**kwargs) for _ in range(n * size)]
        starts = np.repeat(np.arange(n), size)
        obs = np.stack([np.asarray(env.reset(seed=seed + row)[0], np.float32)
                        for row, env in enumerate(envs)])
        latents = np.stack([skills.latent(int(i)) for i in starts])
        alive = np.ones(len(envs), dtype=bool)
        for _ in range(int(warmup)):
            rows = np.flatnonzero(alive)
            if rows.size == 0:
                break
            actions = skills.act(obs[rows], latents[rows])
            for row, action in zip(rows, actions):
                action = int(action) if skills.discrete else action
                o, _, terminated, truncated, _ = envs[row].step(action)
                obs[row] = o
                alive[row] = not (terminated or truncated)
        states, observations = [], []
        for i in range(n):
            rows = np.flatnonzero(alive & (starts == i))
            states.append(np.stack([get_sim_state(envs[r]) for r in rows]) if rows.size
                          else np.zeros((0, get_sim_state(envs[0]).size)))
            observations.append(obs[rows].copy())
        for env in envs:
            env.close()
        return cls(states, observations, int(warmup), skills.label)

    def __len__(self) -> int:
        return sum(len(s) for s in self.states)

    def sizes(self) -> list[int]:
        """Pooled states per start skill (a start that never survives its warmup has none)."""
        return [len(s) for s in self.states]

    def reset(self, env, start: int, rng: np.random.Generator) -> np.ndarray | None:
        """Put the reset base ``env`` in a pooled state of ``start``; its observation, or None
        when ``start`` has no pooled state (the caller runs the real warmup)."""
        if not len(self.states[start]):
            return None
        row = int(rng.integers(len(self.states[start])))
        set_sim_state(env, self.states[start][row])
        return self.observations[start][row].copy()

    def save(self, path: str | Path) -> None:
        """Write the pool to one ``.npz`` file."""
        arrays = {f"states_{i}": s for i, s in enumerate(self.states)}
        arrays |= {f"observations_{i}": o for i, o in enumerate(self.observations)}
        np.savez_compressed(path, warmup=self.warmup, skills=self.skills, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> WarmStartPool:
        with np.load(path) as data:
            n = sum(1 for key in data.files if key.startswith("states_"))
            return cls([data[f"states_{i}"] for i in range(n)],
                       [data[f"observations_{i}"] for i in range(n)],
                       int(data["warmup"]), str(data["skills"]))
