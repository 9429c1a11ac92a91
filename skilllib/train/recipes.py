"""Per-env training recipes: the settings and budget each shipped library was trained with.

Read like rl-baselines3-zoo's hyperparameter files: one entry per env key and algorithm, each
a set of :class:`skilllib.train.SkillConfig` fields, with a comment that says why; an env may
add variants of an algorithm (``RECIPES["cartpole"]["lts-spread"]``: ``--variant spread``),
shipped under their own name (``cartpole/lts-spread``). ``skilllib train --env E --algo A``
starts from the recipe of (E, A); every option given on the command line (and every ``--set
FIELD=VALUE``) overrides it; ``--recipe none`` starts from the plain
``SkillConfig`` defaults instead. ``skilllib ship`` trains exactly these.

A recipe that gives the discriminator a chosen part of the state (``disc_dims``) departs from
the paper, which gives it the whole state: its ``prior`` says so, and the shipping command
records it in every manifest (docs/history/recipes.md tells the full-state results).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields
from typing import Any

from skilllib.errors import InvalidInputError
from skilllib.train.config import ALGORITHMS, SkillConfig

__all__ = ["ENV_OPTIONS", "RECIPES", "RECIPE_FILE", "Recipe", "algorithm_of", "config_from_recipe",
           "default_recipe", "find_recipe", "recipe", "variants"]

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

    def record(self, name: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
        """The JSON record a run and its manifest keep (``recipe``): what was trained, why."""
        settings = {k: list(v) if isinstance(v, tuple) else v
                    for k, v in {**self.settings, **self.extra}.items()}
        given = {k: list(v) if isinstance(v, tuple) else v for k, v in (overrides or {}).items()}
        return {"name": name, "why": self.why, "prior": self.prior, "settings": settings,
                "overrides": given}


# HalfCheetah's fixed entropy coefficient and budget per algorithm (why: its recipe's comment)
_HC_ENT_COEF = {"lts": "0.05", "diayn": "0.1"}
_HC_STEPS = {"lts": 600_000, "diayn": 300_000}
# HalfCheetah's ``disc_still``: a step that moves the forward velocity by less than this share of
# its warmup std is still (both algorithms)
_HC_STILL = 0.1
_HOPPER_STEPS = {"lts": 400_000, "diayn": 400_000}


def _cartpole(algorithm: str, noise: float = 0.0) -> Recipe:
    spread = (f"; Gaussian noise of std {noise:g} on the discriminator's normalised input in "
              "training, so the primitives spread over the track" if noise else "")
    return Recipe(
        {**_COMMON, "total_steps": 800_000, "horizon": 1000, "reward_shift": 1.0,
         "disc_dims": (0, 2), "disc_norm": "bounds", **({"disc_noise": noise} if noise else {})},
        "Alive bonus 1, 1000-step episodes, bounds-normalised discriminator on cart position "
        "and pole angle, 800k steps" + spread + ".",
        prior="the discriminator sees the cart position and the pole angle (obs[0], obs[2]), "
              "not the whole state: with the whole state the separating skills fall"
              + (f" (and in training through noise of std {noise:g}: places closer than "
                 "that are one to it)" if noise else ""))


RECIPES: dict[str, dict[str, Recipe]] = {
    # 100k steps separate four primitives on every seed (about two minutes on one core); a
    # still transition carries no skill and a still primitive costs log 4, or every seed keeps
    # a primitive holding the pendulum still; LTS: two envs act deterministically (smaller
    # largest jumps, better held-out accuracy). Experiments: docs/history/recipes.md
    "pendulum": {algorithm: Recipe(
        {**_COMMON, "total_steps": 100_000, "disc_norm": "bounds", "disc_still": 0.02,
         "disc_still_penalty": math.log(4)},
        "Full state, bounds-normalised; still transitions carry no skill and cost log 4; "
        "SB3's automatic entropy, 100k steps"
        + ("; two envs act deterministically." if algorithm == "lts" else "."),
        prior="a transition that moves no discriminator input by 0.02 of its bounds is still: "
              "the discriminator learns the uniform posterior there and a still primitive is "
              "paid -log 4 (the paper pays holding still like any state: every seed kept a "
              "primitive that holds still)",
        extra={"deterministic_envs": 2} if algorithm == "lts" else {})
        for algorithm in ALGORITHMS},
    # a fall ends the episode: an alive bonus and 1000-step episodes; with the whole state the
    # separating skills drop the pole, so the discriminator sees cart position and pole angle
    # (a stated prior). Experiments: docs/history/recipes.md
    "cartpole": {algorithm: _cartpole(algorithm) for algorithm in ALGORITHMS} | {
        # a variant for downstream tasks that need the cart at several places: input noise on
        # the discriminator spreads the primitives over the track (at a cost on Table 1).
        # Experiments: docs/history/round-24.md, round-26.md
        "lts-spread": _cartpole("lts", noise=0.05)},
    # the paper's discrete car: 1000-step episodes and bounds-normalised discriminator input
    # are the best of the attempts, still short of the bar (longer runs collapse).
    # Experiments: docs/history/recipes.md
    "mountaincar": {algorithm: Recipe(
        {**_COMMON, "total_steps": 200_000, "horizon": 1000, "disc_norm": "bounds"},
        "1000-step episodes, bounds-normalised discriminator input, 200k steps (the best of "
        "the attempts; it does not reach the bar, docs/results.md).")
        for algorithm in ALGORITHMS},
    # the continuous car, shipped beside the discrete one: the env's whole time limit and
    # bounds-normalised input separate four skills at 100k steps (200k is worse).
    # Experiments: docs/history/recipes.md
    "mountaincar-continuous": {algorithm: Recipe(
        {**_COMMON, "total_steps": 100_000, "horizon": 999, "disc_norm": "bounds"},
        "999-step episodes (the env's limit), bounds-normalised discriminator input, 100k "
        "steps.")
        for algorithm in ALGORITHMS},
    # with the whole state the four primitives are static poses: the discriminator sees the
    # forward velocity alone (a stated prior), a still transition carries no skill, two envs
    # act deterministically (a fixed entropy's samples hide a held pose); LTS needs 600k steps
    # and entropy 0.05 for held-out accuracy >= 0.95 on every seed, DIAYN 300k at 0.1.
    # Experiments: docs/history/recipes.md
    "halfcheetah": {algorithm: Recipe(
        {**_COMMON, "total_steps": _HC_STEPS[algorithm], "ent_coef": _HC_ENT_COEF[algorithm],
         "disc_dims": (8,), "disc_norm": "warmup", "deterministic_envs": 2,
         "disc_still": _HC_STILL, "disc_still_penalty": math.log(4)},
        f"Fixed entropy {_HC_ENT_COEF[algorithm]}, warmup-normalised discriminator on the "
        "forward velocity, two envs acting deterministically, still "
        f"transitions carry no skill and cost log 4, {_HC_STEPS[algorithm] // 1000}k steps "
        "(docs/results.md).",
        prior="the discriminator sees the root's forward velocity obs[8], not the whole state "
              "(with the whole state the four primitives are static poses); a transition that "
              f"moves no velocity by {_HC_STILL:g} of its warmup std is still: the "
              "discriminator learns the uniform posterior there and a still primitive is paid "
              "-log 4")
        for algorithm in ALGORITHMS},
    # an env no preset covers, through the generic path (any gymnasium id): the HalfCheetah
    # recipe's discriminator on the forward velocity obs[5], and an alive bonus of 1, since
    # with the env's own termination and an often negative skill reward a fall pays (without
    # termination the hopper falls and crawls). Experiments: docs/history/round-25.md
    "Hopper-v5": {algorithm: Recipe(
        {**_COMMON, "total_steps": _HOPPER_STEPS[algorithm], "features": (5, 1),
         "ent_coef": _HC_ENT_COEF[algorithm], "reward_shift": 1.0, "disc_dims": (5,),
         "disc_norm": "warmup", "deterministic_envs": 2, "disc_still": _HC_STILL,
         "disc_still_penalty": math.log(4)},
        f"HalfCheetah's recipe with an alive bonus of 1 (a fall ends the episode): fixed "
        f"entropy {_HC_ENT_COEF[algorithm]}, warmup-normalised discriminator on the forward "
        f"velocity obs[5], judged on it and the torso angle obs[1], "
        f"{_HOPPER_STEPS[algorithm] // 1000}k steps.",
        prior="the discriminator sees the forward velocity obs[5], not the whole state, and "
              "every step alive pays 1 (reward_shift): with the env's termination a fall "
              "would otherwise pay")
        for algorithm in ALGORITHMS},
}


def algorithm_of(key: str) -> str:
    """The algorithm a recipe key trains: ``lts`` for ``lts`` and for its variant
    ``lts-spread`` (a key is ALGORITHM or ALGORITHM-VARIANT)."""
    algorithm = str(key).split("-", 1)[0]
    if algorithm not in ALGORITHMS:
        raise InvalidInputError(f"recipe {key!r} names no algorithm; a recipe is ALGORITHM or "
                                f"ALGORITHM-VARIANT with ALGORITHM one of {', '.join(ALGORITHMS)}")
    return algorithm


def variants(env: str) -> list[str]:
    """The recipe variants of ``env`` (``["lts-spread"]`` for cartpole): keys beyond the
    algorithms."""
    return [key for key in RECIPES.get(env, {}) if key not in ALGORITHMS]


def recipe(env: str, algorithm: str) -> Recipe:
    """The recipe of ``(env, algorithm)`` (an algorithm or a variant of one, e.g.
    ``lts-spread``); ``ValueError`` naming them when there is none."""
    try:
        return RECIPES[env][algorithm]
    except KeyError:
        raise InvalidInputError(f"no recipe for env {env!r} and algorithm {algorithm!r}; recipes: "
                                f"{', '.join(f'{e}/{a}' for e in RECIPES for a in RECIPES[e])}"
                                ) from None


def default_recipe(env: str, algorithm: str, **env_options: Any) -> Recipe:
    """The recipe of an env that has none, derived from its spaces: the plain config with the
    shipped recipes' collection (8 envs, 2 gradient steps), paper Table 2's width for the
    spaces' size, SAC for a Box action space and the discrete SAC for a Discrete one.
    ``env_options`` (``env_kwargs``, ``features``, ``disc_dims``, ``horizon``) shape the env
    whose spaces are read."""
    if algorithm not in ALGORITHMS:
        raise InvalidInputError(f"unknown algorithm {algorithm!r}; known: {', '.join(ALGORITHMS)}")
    from skilllib.envs import probe_spaces
    from skilllib.train.config import default_width

    probe = SkillConfig(env=env, algorithm=algorithm, **env_options)
    obs_space, act_space, _ = probe_spaces(probe.env_spec)
    width = default_width(obs_space, act_space)
    sac = "discrete SAC" if act_space.__class__.__name__ == "Discrete" else "SAC"
    return Recipe(
        {**_COMMON, "total_steps": SkillConfig.total_steps, "hidden": width,
         "disc_hidden": width},
        f"No recipe for {env}: the default from its spaces (observation {obs_space.shape}, "
        f"action {act_space}): {sac}, {SkillConfig.total_steps // 1000}k steps, 8 envs, "
        f"2 gradient steps, width {width} (paper Table 2 by size).")


def find_recipe(env: str, algorithm: str, **env_options: Any) -> tuple[Recipe, bool]:
    """``(recipe, is_default)``: the recipe of ``(env, algorithm)``, else
    :func:`default_recipe` (a variant has no default: one not written down is refused)."""
    if env in RECIPES and algorithm in RECIPES[env]:
        return RECIPES[env][algorithm], False
    if algorithm not in ALGORITHMS:
        algorithm_of(algorithm)  # names no algorithm: refused
        known = ", ".join(f"{e}/{v}" for e in RECIPES for v in variants(e)) or "none"
        raise InvalidInputError(f"no recipe variant {algorithm!r} for env {env!r}; variants: "
                                f"{known}")
    return default_recipe(env, algorithm, **env_options), True


RECIPE_FILE = "recipe.json"  # a run folder's recipe record (Recipe.record)
#: the config fields that shape the env whose spaces a default recipe reads
ENV_OPTIONS = ("env_kwargs", "features", "disc_dims", "horizon")


def config_from_recipe(env: str, algorithm: str, **overrides: Any) -> SkillConfig:
    """A SkillConfig from the recipe of ``(env, algorithm)`` (:func:`find_recipe`: the default
    from the env's spaces where it has none; a variant such as ``lts-spread`` trains its
    algorithm) with ``overrides`` on top."""
    found, _ = find_recipe(env, algorithm,
                           **{k: v for k, v in overrides.items() if k in ENV_OPTIONS})
    known = {f.name for f in fields(SkillConfig)}
    settings = {**found.settings, **found.extra}
    unknown = sorted(set(settings) - known)
    if unknown:  # a recipe that names no field is a bug here, not a user's typo
        raise AssertionError(f"recipe {env}/{algorithm} names unknown fields {unknown}")
    try:
        return SkillConfig(**{**settings, "env": env, "algorithm": algorithm_of(algorithm),
                              **overrides})
    except ValueError as error:  # name the recipe's own fields the error is about
        named = [k for k in settings
                 if k not in overrides and re.search(rf"\b{k}\b", str(error))]
        if not named:
            raise
        given = ", ".join(f"{k}={settings[k]!r}" for k in named)
        raise InvalidInputError(f"{error} ({given} from recipe {env}/{algorithm}: override it with "
                                f"--set, or start from --recipe none)") from None
