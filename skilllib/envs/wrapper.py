"""The skill-conditioning wrapper: the latent z enters the observation, ``concat(obs, z)``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from skilllib.latents import check_latent, sample_latent, validate_mixes

__all__ = ["SkillObservationWrapper"]


class SkillObservationWrapper(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Appends the skill latent ``z`` to every observation: ``concat(obs, z)``.

    At each ``reset`` a new latent is drawn from ``p_z`` (see
    :func:`skilllib.latents.sample_latent`), unless one was fixed with :meth:`set_latent`. The
    latent's random stream is seeded by ``reset(seed=...)`` so the same seed gives the same
    latents.
    """

    def __init__(
        self,
        env: gym.Env,
        n_skills: int,
        p_transition: float = 0.0,
        mixes: Sequence[float] = (0.25, 0.5, 0.75),
    ):
        if not isinstance(env.observation_space, gym.spaces.Box) or len(
            env.observation_space.shape
        ) != 1:
            raise TypeError(
                f"SkillObservationWrapper needs a flat Box observation space, "
                f"got {env.observation_space}"
            )
        gym.utils.RecordConstructorArgs.__init__(
            self, n_skills=n_skills, p_transition=p_transition, mixes=tuple(mixes)
        )
        gym.ObservationWrapper.__init__(self, env)
        self.n_skills = int(n_skills)
        self.p_transition = float(p_transition)
        self.mixes = validate_mixes(mixes)
        space = env.observation_space
        low = np.concatenate([space.low, np.zeros(self.n_skills)]).astype(np.float32)
        high = np.concatenate([space.high, np.ones(self.n_skills)]).astype(np.float32)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self._rng = np.random.default_rng()
        self._fixed: np.ndarray | None = None
        self.latent = sample_latent(self._rng, self.n_skills, self.p_transition, self.mixes)

    def set_latent(self, z: np.ndarray | None) -> None:
        """Fix the latent used from the next reset on; ``None`` returns to sampling."""
        if z is not None:
            z = np.asarray(z, dtype=np.float32)
            check_latent(z, self.n_skills)
        self._fixed = z

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            # a stream of its own, so the latents do not shift the env's own randomness
            self._rng = np.random.default_rng([int(seed), 0x5C1])
        if self._fixed is not None:
            self.latent = self._fixed.copy()
        else:
            self.latent = sample_latent(self._rng, self.n_skills, self.p_transition, self.mixes)
        return super().reset(seed=seed, options=options)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(observation, dtype=np.float32), self.latent])
