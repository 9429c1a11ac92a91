"""Windows over trajectories and their features: mean and std of feature dims over a window."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skilllib.errors import InvalidInputError

__all__ = ["ending_segment", "segment_features", "windows"]


def segment_features(observations: np.ndarray, feature_dims: Sequence[int]) -> np.ndarray:
    """Features of segments (..., T, obs_dim): mean then std over T of each feature dim.

    Returns (..., 2·F): ``[mean_1 .. mean_F, std_1 .. std_F]``.
    """
    obs = np.asarray(observations, dtype=np.float64)
    if obs.ndim < 2:
        raise InvalidInputError(f"segments must have shape (..., T, obs_dim), got {obs.shape}")
    dims = list(feature_dims)
    if not dims or max(dims) >= obs.shape[-1] or min(dims) < -obs.shape[-1]:
        raise InvalidInputError(f"feature dims {dims} do not fit obs_dim={obs.shape[-1]}")
    values = obs[..., dims]
    return np.concatenate([values.mean(axis=-2), values.std(axis=-2)], axis=-1)


def ending_segment(trajectory: np.ndarray, window: int) -> np.ndarray:
    """The last ``window`` steps of a trajectory (..., T, obs_dim), or all T if it is shorter.

    An episode that ended early (a fallen CartPole) is judged on the steps it has.
    """
    if window <= 0:
        raise InvalidInputError(f"window must be > 0, got {window}")
    return trajectory[..., -window:, :]


def windows(trajectory: np.ndarray, window: int, stride: int | None = None,
            start: int = 0) -> np.ndarray:
    """Non-overlapping (or ``stride``-spaced) windows of a trajectory (T, d) -> (W, window, d)."""
    stride = window if stride is None else stride
    if window <= 0 or stride <= 0:
        raise InvalidInputError(f"window={window} and stride={stride} must be > 0")
    T = trajectory.shape[0]
    starts = range(start, T - window + 1, stride)
    return np.stack([trajectory[s : s + window] for s in starts]) if len(starts) else np.zeros(
        (0, window, trajectory.shape[1]))
