"""The downstream benchmark's statistics, as RL papers now report them (rliable; Agarwal et al.
2021, "Deep RL at the edge of the statistical precipice").

A method's scores on a task are a (seeds, episodes) matrix of held-out episode successes at the
budget. Its point estimates are the mean and the interquartile mean (IQM) of all of them; its
95 % intervals are stratified bootstrap intervals: rows (seeds) resampled with replacement
within each column (episode), so that both the seeds' and the episodes' noise widen them. A
comparison of two methods is the probability of improvement P(X > Y) with its interval; a
claim ("A beats B") stands only where the two methods' intervals do not overlap, and anything
else is printed as a tie.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from skilllib.errors import MissingDependencyError

__all__ = ["BOOTSTRAP_REPS", "compare", "estimates", "verdict"]

BOOTSTRAP_REPS = 2000
CONFIDENCE = 0.95


def _rliable():
    try:
        from rliable import library, metrics
    except ImportError as err:
        raise MissingDependencyError(
            f"the downstream report's statistics need rliable ({err}): "
            f"pip install 'skilllib[stats]'") from None
    return library, metrics


def _matrix(scores) -> np.ndarray:
    matrix = np.asarray(scores, dtype=np.float64)
    if matrix.ndim != 2 or not matrix.size:
        raise ValueError(f"scores must be a non-empty (seeds, episodes) matrix, got shape "
                         f"{matrix.shape}")
    return matrix


def estimates(scores: dict[str, Any], seed: int = 0) -> dict[str, dict[str, Any]]:
    """Per method: ``mean`` and ``iqm`` with their 95 % stratified bootstrap intervals
    (``mean_ci``, ``iqm_ci``), and ``n`` (seeds, episodes)."""
    library, metrics = _rliable()
    matrices = {name: _matrix(s) for name, s in scores.items()}

    def both(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_mean(x), metrics.aggregate_iqm(x)])

    np.random.seed(seed)  # rliable draws from numpy's global generator
    points, intervals = library.get_interval_estimates(
        matrices, both, reps=BOOTSTRAP_REPS, confidence_interval_size=CONFIDENCE)
    return {name: {"mean": float(points[name][0]), "iqm": float(points[name][1]),
                   "mean_ci": [float(intervals[name][0][0]), float(intervals[name][1][0])],
                   "iqm_ci": [float(intervals[name][0][1]), float(intervals[name][1][1])],
                   "n": list(matrices[name].shape)}
            for name in matrices}


def compare(x, y, seed: int = 0) -> dict[str, Any]:
    """P(X > Y) of two methods' score matrices on one task (rliable's probability of
    improvement, ties counting half) with its 95 % stratified bootstrap interval. The two
    need the same number of episodes (the same held-out episodes)."""
    library, metrics = _rliable()
    a, b = _matrix(x), _matrix(y)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"compare needs the same episodes: {a.shape[1]} against {b.shape[1]}")
    np.random.seed(seed)
    points, intervals = library.get_interval_estimates(
        {"pair": (a, b)}, metrics.probability_of_improvement, reps=BOOTSTRAP_REPS,
        confidence_interval_size=CONFIDENCE)
    return {"p_improvement": float(points["pair"]),
            "ci": [float(intervals["pair"][0]), float(intervals["pair"][1])]}


def verdict(a: str, b: str, stats: dict[str, dict[str, Any]], key: str = "iqm_ci") -> str:
    """"A > B" or "B > A" where the two intervals do not overlap, else "A ≈ B (tie)"."""
    lo_a, hi_a = stats[a][key]
    lo_b, hi_b = stats[b][key]
    if lo_a > hi_b:
        return f"{a} > {b}"
    if lo_b > hi_a:
        return f"{b} > {a}"
    return f"{a} ≈ {b} (tie: the intervals overlap)"
