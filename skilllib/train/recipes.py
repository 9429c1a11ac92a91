"""Per-env training recipes: the settings and budget each shipped library was trained with.

Read like rl-baselines3-zoo's hyperparameter files: one entry per env key and algorithm, each
a set of :class:`skilllib.train.SkillConfig` fields, with a comment that says why. ``skilllib
train --env E --algo A`` starts from the recipe of (E, A); every option given on the command
line (and every ``--set FIELD=VALUE``) overrides it; ``--recipe none`` starts from the plain
``SkillConfig`` defaults instead. ``skilllib ship`` trains exactly these.

A recipe that gives the discriminator a chosen part of the state (``disc_dims``) departs from
the paper, which gives it the whole state: its ``prior`` says so, and the shipping command
records it in every manifest (docs/results.md puts the full-state result beside it).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from skilllib.train.config import ALGORITHMS, SkillConfig

__all__ = ["RECIPES", "Recipe", "config_from_recipe", "recipe"]

# every shipped library: 8 envs collecting in lockstep, 2 gradient steps per vector step
_COMMON = {"n_envs": 8, "gradient_steps": 2}


@dataclass(frozen=True)
class Recipe:
    """The settings of one (env, algorithm) and why."""

    settings: dict[str, Any]
    """SkillConfig fields (total_steps is the budget)"""
    why: str
    """what the settings are for, in a sentence or two"""
    prior: str | None = None
    """the stated deviation from the paper (a discriminator prior), or None"""
    extra: dict[str, Any] = field(default_factory=dict)
    """settings for the algorithm only (e.g. LTS's relabelling), merged over ``settings``"""


def _round_one(why: str) -> dict[str, Recipe]:
    """The settings the round-1 libraries were trained with, for both algorithms."""
    return {algorithm: Recipe({**_COMMON, "total_steps": 50_000}, why)
            for algorithm in ALGORITHMS}


RECIPES: dict[str, dict[str, Recipe]] = {
    # both algorithms separate four primitives at 50k steps (held-out accuracy 0.94-1.00 over
    # five seeds, docs/results.md)
    "pendulum": _round_one("Both algorithms separate four primitives at 50k steps."),
    # the round-1 settings, which the shipped libraries were trained with; the probes for
    # better recipes (alive bonus, normalised or chosen discriminator input, longer budgets)
    # are in docs/results.md and will replace these when their libraries ship
    "cartpole": _round_one("The round-1 settings (the primitives fall within the warmup)."),
    "mountaincar": _round_one("The round-1 settings (two of four skills separate)."),
    "mountaincar-continuous": _round_one("The round-1 settings."),
    "halfcheetah": _round_one("The round-1 settings (the primitives stand still)."),
}


def recipe(env: str, algorithm: str) -> Recipe:
    """The recipe of ``(env, algorithm)``; ``ValueError`` naming them when there is none."""
    try:
        return RECIPES[env][algorithm]
    except KeyError:
        raise ValueError(f"no recipe for env {env!r} and algorithm {algorithm!r}; recipes: "
                         f"{', '.join(f'{e}/{a}' for e in RECIPES for a in RECIPES[e])}"
                         ) from None


def config_from_recipe(env: str, algorithm: str, **overrides: Any) -> SkillConfig:
    """A SkillConfig from the recipe of ``(env, algorithm)`` with ``overrides`` on top."""
    found = recipe(env, algorithm)
    known = {f.name for f in fields(SkillConfig)}
    settings = {**found.settings, **found.extra}
    unknown = sorted(set(settings) - known)
    if unknown:  # a recipe that names no field is a bug here, not a user's typo
        raise AssertionError(f"recipe {env}/{algorithm} names unknown fields {unknown}")
    return SkillConfig(**{**settings, "env": env, "algorithm": algorithm, **overrides})
