"""Skill-quality measures: primitive separation and the smoothness of transitions.

- held-out accuracy: the discriminator's accuracy on states of each primitive run alone with
  deterministic actions from fresh seeds;
- posterior share along a path: for the pair (i, j) and latents z_{i,j,k}, k = 0..K, the mean
  over visited states of ``s_k = q(ω_j|s) / (q(ω_i|s) + q(ω_j|s))``. A calibrated transition has
  ``s_k ≈ k/K``; a rigid one is flat, rises sharply once, and is flat again, so its largest jump
  ``max_k |s_{k+1} - s_k|`` is large even when it is monotone. Beside each share, the
  posterior mass on neither primitive of the pair, ``o_k = mean(1 - q(ω_i|s) - q(ω_j|s))``: a
  path that runs through a third primitive's states has ``o_k`` near 1 there, where the share
  is a ratio of two small posteriors and may jump (``crossing``: the largest jump is one of
  such a step, ``o`` > ``CROSSING_MASS`` on either side of it).

numpy only: ``act`` and ``discriminate`` are callables (a trainer's or an ONNX SkillSet's).
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import combinations

import numpy as np

from skilllib.latents import path
from skilllib.rollout import rollout_latents

__all__ = ["CROSSING_MASS", "non_crossing", "pair_figures", "primitive_accuracy",
           "share_metrics", "transition_quality"]

CROSSING_MASS = 0.5  # a path step where more posterior than this is on a third primitive

Discriminate = Callable[[np.ndarray], np.ndarray]


def primitive_accuracy(
    act,
    discriminate: Discriminate,
    env,
    n_skills: int,
    episodes: int = 4,
    seed: int = 10_000,
    horizon: int = 250,
    burn_in: int = 50,
) -> dict:
    """Held-out discriminator accuracy per primitive skill and their mean."""
    rollouts = rollout_latents(
        act, env, np.eye(n_skills, dtype=np.float32), episodes, seed, horizon
    )
    per_skill = []
    for i in range(n_skills):
        states = rollouts.states(i, burn_in)
        per_skill.append(float(np.mean(discriminate(states).argmax(axis=1) == i)))
    return {"accuracy": float(np.mean(per_skill)), "per_skill_accuracy": per_skill}


def share_metrics(shares) -> dict:
    """Calibration error ``mean_k |s_k - k/K|``, largest jump ``max_k |s_{k+1} - s_k|`` and
    the step k where it is (``largest_jump_step``), and whether the shares ``s_0..s_K`` along
    one path rise (allowing dips of 0.05)."""
    s = np.asarray(shares, dtype=np.float64)
    if s.ndim != 1 or len(s) < 2:
        raise ValueError(f"shares must be a sequence of K + 1 >= 2 values, got shape {s.shape}")
    target = np.arange(len(s)) / (len(s) - 1)
    steps = np.diff(s)
    return {
        "calibration_error": float(np.mean(np.abs(s - target))),
        "largest_jump": float(np.max(np.abs(steps))),
        "largest_jump_step": int(np.argmax(np.abs(steps))),
        "monotone": bool(np.all(steps >= -0.05)),
    }


def pair_figures(posteriors, i: int, j: int) -> dict:
    """The figures of one path ω_i -> ω_j from the posteriors q(·|s) (n_k, N) of the states
    visited at each step k = 0..K: shares s_k, :func:`share_metrics`, the mass on neither
    primitive o_k, and whether the largest jump (s_step -> s_step+1) is a crossing of a third
    primitive's states (module docstring)."""
    shares, other = [], []
    for q in posteriors:
        q = np.asarray(q)
        shares.append(float(np.mean(q[:, j] / np.maximum(q[:, i] + q[:, j], 1e-12))))
        other.append(float(np.mean(np.clip(1.0 - q[:, i] - q[:, j], 0.0, 1.0))))
    metrics = share_metrics(shares)
    step = metrics["largest_jump_step"]
    return {"shares": shares, **metrics, "other_mass": other,
            "crossing": bool(max(other[step], other[step + 1]) > CROSSING_MASS)}


def non_crossing(pairs: dict) -> dict:
    """The mean calibration error and largest jump over the pairs of ``pairs`` (a
    :func:`transition_quality` ``"pairs"`` dict) whose largest jump is no crossing of a third
    primitive's states, and how many there are: how smooth the transitions are where the path
    does not have to run through another primitive (both figures ``None`` when every pair's
    jump is a crossing). A diagnostic beside the figures of every pair, not a replacement."""
    kept = [v for v in pairs.values() if not v["crossing"]]
    if not kept:
        return {"pairs": 0, "calibration_error": None, "largest_jump": None}
    return {"pairs": len(kept), **_means(kept)}


def _means(pairs: list[dict]) -> dict:
    """The mean calibration error and mean largest jump of these pairs' figures."""
    return {key: float(np.mean([v[key] for v in pairs]))
            for key in ("calibration_error", "largest_jump")}


def transition_quality(
    act,
    discriminate: Discriminate,
    env,
    n_skills: int,
    K: int = 10,
    episodes: int = 2,
    seed: int = 20_000,
    horizon: int = 250,
    burn_in: int = 50,
) -> dict:
    """Posterior shares s_k along every pair's path, their calibration error and largest jump,
    and the mass o_k on neither primitive of the pair (module docstring).

    Pairs are unordered (i < j): the path j -> i is the same latents in reverse order.
    """
    pairs = list(combinations(range(n_skills), 2))
    latents = np.concatenate([path(i, j, K, n_skills) for i, j in pairs])
    rollouts = rollout_latents(act, env, latents, episodes, seed, horizon)
    out = {}
    for p, (i, j) in enumerate(pairs):
        posteriors = [np.exp(discriminate(rollouts.states(p * (K + 1) + k, burn_in)))
                      for k in range(K + 1)]
        out[f"{i}-{j}"] = pair_figures(posteriors, i, j)
    return {"pairs": out, **_means(list(out.values()))}
