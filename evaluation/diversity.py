"""The paper's diversity metrics (Figure 4) and transition curves (Figure 5)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skilllib.errors import InvalidInputError
from skilllib.latents import path
from skilllib.rollout import rollout_latents

__all__ = ["diversity", "transition_curve", "wilson_interval"]


def diversity(feature_values: Sequence[np.ndarray]) -> dict[str, float]:
    """Figure 4: variance of the per-skill feature means (between skills) and the mean of the
    per-skill feature variances (within skills), averaged over feature dims.

    ``feature_values[i]`` is (n_i, F): the feature values visited by primitive i.
    """
    if len(feature_values) < 2:
        raise InvalidInputError("diversity needs at least two skills")
    means = np.stack([np.asarray(v, np.float64).mean(axis=0) for v in feature_values])
    variances = np.stack([np.asarray(v, np.float64).var(axis=0) for v in feature_values])
    return {
        "between_skill_variance": float(means.var(axis=0).mean()),
        "within_skill_variance": float(variances.mean()),
        "per_skill_mean": means.tolist(),
        "per_skill_variance": variances.tolist(),
    }


def transition_curve(skills, i: int, j: int, K: int = 10, episodes: int = 2, seed: int = 0,
                     horizon: int = 250, burn_in: int = 50,
                     feature_dims=None) -> dict[str, object]:
    """Figure 5: the mean feature of each latent z_{i,j,k}, k = 0..K, run alone.

    Smoothness is the largest jump between neighbouring latents relative to the curve's range
    (per feature dim; 1 means one jump does all the change, 1/K an even staircase).
    """
    latents = path(i, j, K, skills.num_skills)
    rollouts = rollout_latents(skills.act, skills.env_spec, latents, episodes,
                               seed, horizon)
    dims = list(skills.manifest["feature_dims"] if feature_dims is None else feature_dims)
    curve = np.stack([rollouts.states(k, burn_in)[:, dims].mean(axis=0) for k in range(K + 1)])
    span = curve.max(axis=0) - curve.min(axis=0)
    jumps = np.abs(np.diff(curve, axis=0)).max(axis=0)
    largest = np.where(span > 1e-12, jumps / np.maximum(span, 1e-12), 0.0)
    return {"start": i, "target": j, "curve": curve.tolist(),
            "largest_relative_jump": largest.tolist()}


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95% by default)."""
    if n <= 0:
        raise InvalidInputError(f"n must be > 0, got {n}")
    if not 0 <= successes <= n:
        raise InvalidInputError(f"successes={successes} must lie in 0..n={n}")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))
