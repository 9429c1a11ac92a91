"""A skill env's simulator state, read and restored exactly (MuJoCo's qpos and qvel, or a
classic-control env's ``state``), and the versions its dynamics depend on."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

__all__ = ["env_versions", "get_sim_state", "is_mujoco", "set_sim_state"]


def is_mujoco(env: gym.Env) -> bool:
    return hasattr(env.unwrapped, "data") and hasattr(env.unwrapped, "set_state")


def env_versions(env: gym.Env) -> dict[str, str | None]:
    """The versions an env's dynamics depend on: gymnasium's, and the simulator's for a MuJoCo
    env (``mujoco: None`` for any other)."""
    from skilllib.store.provenance import package_version

    return {"gymnasium": gym.__version__,
            "mujoco": package_version("mujoco") if is_mujoco(env) else None}


def get_sim_state(env: gym.Env) -> np.ndarray:
    """The simulator state of ``env`` as one vector: MuJoCo's (qpos, qvel), or the
    classic-control env's ``state`` in its own dtype (MountainCarContinuous steps a float32
    state). With :func:`set_sim_state` it restores the env exactly."""
    inner = env.unwrapped
    if is_mujoco(env):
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
    if is_mujoco(env):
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
