"""The quality figures every shipped skill library carries in its manifest.

Measured on a loaded :class:`skilllib.SkillSet` (the ONNX runtime users run), from fresh seeds:

- held-out primitive accuracy (``skilllib.quality.primitive_accuracy``, 4 episodes per skill,
  as ``bench/skill_quality.py``);
- judge purity of the inductive Table 1 judge on references alone, with the env's judge
  features (the same references and settings as ``table1``);
- diversity: between- and within-skill variance of the judge features (paper Fig. 4);
- transitions: calibration error and largest jump of the posterior shares along every pair's
  path (``skilllib.quality.transition_quality``), for LTS and DIAYN alike: their means over the
  pairs, and each pair's own with its shares s_0..s_K (``transition_pairs``; manifests before it
  hold the means only), the posterior mass on neither primitive of the pair at each step and
  whether the largest jump crosses a third primitive's states (``other_mass``, ``crossing``;
  manifests before them lack both);
- movement: per primitive, the mean and std of each judge feature over the judged window
  (steps 200-700 of a Table 1 episode) of all its episodes pooled, the std within an episode
  (the mean over episodes), and how many of the 700 steps its episodes live (a falling
  CartPole ends early). A primitive is static when in most of its episodes (the median) no
  judge feature moves within the judged window (std < ``STATIC_STD``): holding still at
  another place in every episode is static too, though the pooled std is not small
  (``STATIC_RULE``; manifests before it pooled the episodes, ``static_rule`` absent).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from evaluation.diversity import diversity
from evaluation.judge import JUDGE_PROTOCOL, SpectralJudge, TooFewReferences
from evaluation.transition import TrialConfig, reference_segments
from skilllib.quality import primitive_accuracy, transition_quality

__all__ = ["STATIC_RULE", "STATIC_STD", "episode_horizon", "library_figures",
           "reference_purity", "static_primitives"]

STATIC_STD = 1e-3  # a feature whose std over the judged window is below this does not move
STATIC_RULE = "within-episode"  # recorded in manifests: how ``static_primitives`` was decided


def static_primitives(episode_feature_std) -> list[int]:
    """The primitives that stand still: in most of their episodes (the median over those that
    reach the judged window) every feature's std within the window is below ``STATIC_STD``.

    ``episode_feature_std[i]`` is (episodes, F), as ``reference_segments`` returns it; a
    primitive none of whose episodes reaches the window is not called static (it falls, which
    ``mean_live_steps`` shows)."""
    static = []
    for i, stds in enumerate(episode_feature_std):
        largest = _reached_window(stds).max(axis=1)
        if len(largest) and float(np.median(largest)) < STATIC_STD:
            static.append(i)
    return static


def _reached_window(stds) -> np.ndarray:
    """The rows (episodes) of a primitive's (episodes, F) within-window stds that reached the
    window (``reference_segments`` leaves NaN in the others), as float64."""
    stds = np.asarray(stds, np.float64)
    return stds[~np.isnan(stds).any(axis=1)]


def episode_horizon(skills) -> int:
    """The episode length a library was trained with (its env's time limit; 250, the paper's)."""
    return skills.env_spec.horizon


def reference_purity(refs: dict[str, Any], n_skills: int) -> float:
    """The judge's purity on references (``reference_segments``); 0 where there are too few."""
    try:
        return float(SpectralJudge(n_skills).fit(refs["features"], refs["labels"]).purity)
    except TooFewReferences:
        return 0.0


def library_figures(skills, config: TrialConfig | None = None,
                    heldout_episodes: int = 4) -> dict[str, Any]:
    """Every figure of the module docstring for ``skills``, JSON-ready."""
    config = config or TrialConfig(reference_episodes=20)
    env, n = skills.env_spec, skills.num_skills
    horizon = episode_horizon(skills)
    accuracy = primitive_accuracy(skills.act, skills.discriminate, env, n,
                                  episodes=heldout_episodes, horizon=horizon)
    shares = transition_quality(skills.act, skills.discriminate, env, n, horizon=horizon)
    refs = reference_segments(skills, config)
    purity = reference_purity(refs, n)
    div = diversity(refs["feature_values"])
    movement = []
    for values in refs["feature_values"]:
        values = np.asarray(values, np.float64)
        movement.append({"mean": np.round(values.mean(axis=0), 4).tolist(),
                         "std": np.round(values.std(axis=0), 4).tolist()})
    for m, live, stds in zip(movement, refs["live_steps"], refs["episode_feature_std"]):
        m["mean_live_steps"] = float(np.mean(live))
        reached = _reached_window(stds)
        m["episode_std"] = np.round(reached.mean(axis=0), 4).tolist() if len(reached) else None
    static = static_primitives(refs["episode_feature_std"])
    return {
        "heldout_primitive_accuracy": accuracy["accuracy"],
        "heldout_per_skill_accuracy": accuracy["per_skill_accuracy"],
        "heldout_episodes": heldout_episodes,
        "judge_purity": purity,
        "judge_protocol": JUDGE_PROTOCOL,
        "judge_references": len(refs["labels"]),
        "between_skill_variance": div["between_skill_variance"],
        "within_skill_variance": div["within_skill_variance"],
        "transition_calibration_error": shares["calibration_error"],
        "transition_largest_jump": shares["largest_jump"],
        "transition_pairs": {pair: {"shares": [round(x, 4) for x in v["shares"]],
                                    "calibration_error": v["calibration_error"],
                                    "largest_jump": v["largest_jump"],
                                    "other_mass": [round(x, 4) for x in v["other_mass"]],
                                    "crossing": v["crossing"]}
                             for pair, v in shares["pairs"].items()},
        "primitive_features": movement,
        "feature_dims": config.dims(skills),
        "static_primitives": static,
        "static_rule": STATIC_RULE,
        "episode_steps": config.warmup + config.horizon,
    }
