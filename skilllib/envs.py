"""The environments of the paper (§6, App. C, Table 3) and the skill-conditioning wrapper."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from skilllib.latents import check_latent, sample_latent, validate_mixes

__all__ = ["ENVS", "EnvInfo", "SkillObservationWrapper", "env_info", "get_sim_state", "make_env",
           "set_sim_state"]

DEFAULT_HORIZON = 250  # paper Table 2, max_episodes
ASSETS = Path(__file__).resolve().parent / "assets"


@dataclass(frozen=True)
class EnvInfo:
    """What the project knows about one environment key."""

    key: str
    """registry key, e.g. ``pendulum``"""
    gym_id: str
    """gymnasium id passed to ``gymnasium.make``"""
    feature_dims: tuple[int, ...]
    """observation dimensions used as skill features for plots and the judge (paper Table 3)"""
    feature_names: tuple[str, ...]
    """a readable name for each feature dimension"""
    disc_dims: tuple[int, ...] | None = None
    """observation dimensions the discriminator sees; None means the full observation"""
    horizon: int = DEFAULT_HORIZON
    """default episode length"""
    model_file: str | None = None
    """a MuJoCo model in ``skilllib/assets`` that replaces the env's own (``xml_file``)"""
    paper_feature_dims: tuple[int, ...] | None = None
    """the paper's judge features, where ``feature_dims`` departs from them (a stated
    deviation: ``bench/shipped_table.py --rejudge`` shows both purities)"""


ENVS: dict[str, EnvInfo] = {
    info.key: info
    for info in (
        # the pole angle is the paper's feature; primitives that survive hold the pole upright
        # at different places on the track, so the cart position stands beside it
        EnvInfo("cartpole", "CartPole-v1", (2, 0), ("pole angle", "cart position"),
                paper_feature_dims=(2,)),
        EnvInfo("mountaincar", "MountainCar-v0", (0,), ("position",)),
        EnvInfo("mountaincar-continuous", "MountainCarContinuous-v0", (0,), ("position",)),
        # sin(angle) is the paper's feature; the angular velocity beside it lets the judge tell
        # apart skills that spin the same way at different speeds or in opposite directions
        EnvInfo("pendulum", "Pendulum-v1", (1, 2), ("sin(angle)", "angular velocity")),
        # obs[8] is the root's x-velocity and obs[1] its pitch angle (the paper used frames)
        # gymnasium's model less its deprecated settotalmass, with the same masses
        EnvInfo("halfcheetah", "HalfCheetah-v5", (8, 1), ("x-velocity", "pitch"),
                model_file="half_cheetah.xml"),
    )
}


def env_info(key: str) -> EnvInfo:
    """The registry entry for ``key``; ``ValueError`` naming the key when it is unknown."""
    try:
        return ENVS[key]
    except KeyError:
        raise ValueError(f"unknown env {key!r}; known: {', '.join(ENVS)}") from None


def make_env(key: str, max_episode_steps: int | None = None, **kwargs: Any) -> gym.Env:
    """Make the gymnasium env registered under ``key`` with the project's horizon (250).

    ``kwargs`` go to ``gymnasium.make`` (``render_mode``, env parameters).
    """
    info = env_info(key)
    steps = info.horizon if max_episode_steps is None else int(max_episode_steps)
    if steps <= 0:
        raise ValueError(f"max_episode_steps must be > 0, got {max_episode_steps!r}")
    if info.model_file is not None and "xml_file" not in kwargs:
        kwargs["xml_file"] = str(ASSETS / info.model_file)
    return gym.make(info.gym_id, max_episode_steps=steps, **kwargs)


def _is_mujoco(env: gym.Env) -> bool:
    return hasattr(env.unwrapped, "data") and hasattr(env.unwrapped, "set_state")


def get_sim_state(env: gym.Env) -> np.ndarray:
    """The simulator state of ``env`` as one vector: MuJoCo's (qpos, qvel), or the
    classic-control env's ``state`` in its own dtype (MountainCarContinuous steps a float32
    state). With :func:`set_sim_state` it restores the env exactly."""
    inner = env.unwrapped
    if _is_mujoco(env):
        return np.concatenate([inner.data.qpos, inner.data.qvel]).astype(np.float64)
    if getattr(inner, "state", None) is None:
        raise TypeError(f"{inner!r} exposes no simulator state (not MuJoCo, no .state)")
    state = np.array(inner.state).reshape(-1)
    return state if np.issubdtype(state.dtype, np.floating) else state.astype(np.float64)


def set_sim_state(env: gym.Env, state: np.ndarray) -> np.ndarray:
    """Put a reset ``env`` in ``state`` (from :func:`get_sim_state`); returns its observation.

    The episode's step counter is not changed: call it right after ``reset``.
    """
    inner = env.unwrapped
    state = np.array(state).reshape(-1)
    if _is_mujoco(env):
        nq, nv = inner.model.nq, inner.model.nv
        if state.shape != (nq + nv,):
            raise ValueError(f"a {type(inner).__name__} state has {nq + nv} entries, got "
                             f"{state.shape}")
        inner.set_state(state[:nq], state[nq:])
        return inner._get_obs()
    current = get_sim_state(env)
    if state.shape != current.shape:
        raise ValueError(f"a {type(inner).__name__} state has {current.size} entries, got "
                         f"{state.shape}")
    inner.state = state
    if hasattr(inner, "steps_beyond_terminated"):  # CartPole: the pole is up again
        inner.steps_beyond_terminated = None
    if hasattr(inner, "_get_obs"):  # Pendulum observes (cos, sin, velocity) of its state
        return inner._get_obs()
    return np.array(state, dtype=env.observation_space.dtype)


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
