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

import math
import re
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


# HalfCheetah's fixed entropy coefficient and budget per algorithm (its recipe's comment says
# why)
_HC_ENT_COEF = {"lts": "0.05", "diayn": "0.1"}
_HC_STEPS = {"lts": 600_000, "diayn": 300_000}
# HalfCheetah's ``disc_still``: a step that moves the forward velocity by less than this share of
# its warmup std is still (both algorithms)
_HC_STILL = 0.1

RECIPES: dict[str, dict[str, Recipe]] = {
    # both algorithms separate four primitives at 50k steps (held-out accuracy 0.94-1.00 over
    # five seeds, docs/results.md); twice that budget for the judge's purity (DIAYN's round-1
    # library had 0.60) and smoother LTS transitions, still about two minutes on one core
    # with the whole state every library kept a primitive that holds the pendulum still at
    # an angle (a held state is as discriminable as any motion); a transition that moves no
    # discriminator input by 0.02 of its bounds in a step is still: it carries no skill
    # (uniform target) and a still primitive is paid -log 4 (docs/results.md, round 7: paid 0,
    # LTS seeds keep a held primitive; bounds normalisation alone removes none). LTS: two of
    # the eight envs act deterministically (what the figures run), which lowers the largest
    # jump on every seed (0.208 / 0.414 / 0.341 -> 0.196 / 0.339 / 0.301) and lifts seed 0's
    # held-out accuracy (0.911 -> 0.978); four of eight is worse (docs/results.md, round 9)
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
    # an episode ends when the pole falls, so every primitive gets an alive bonus and a
    # 1000-step time limit; with the whole state, skills that separate lean the pole and run the
    # cart off the track (docs/results.md), so the discriminator sees the cart position and the
    # pole angle only, normalised by the observation bounds; at 600k steps all four LTS
    # primitives hold the pole upright at different places on the track (accuracy 0.92)
    "cartpole": {algorithm: Recipe(
        {**_COMMON, "total_steps": 800_000, "horizon": 1000, "reward_shift": 1.0,
         "disc_dims": (0, 2), "disc_norm": "bounds"},
        "Alive bonus 1, 1000-step episodes, bounds-normalised discriminator on cart position "
        "and pole angle, 800k steps.",
        prior="the discriminator sees the cart position and the pole angle (obs[0], obs[2]), "
              "not the whole state: with the whole state the separating skills fall")
        for algorithm in ALGORITHMS},
    # the paper's discrete MountainCar-v0: a 1000-step time limit (gymnasium's is 200) and the
    # discriminator's input normalised by the observation bounds (position and velocity differ
    # in scale by 20x) raise the held-out accuracy from 0.34 to 0.78 at 200k steps; longer runs
    # collapse (0.52 at 400k), a fixed entropy coefficient does not help (docs/results.md)
    "mountaincar": {algorithm: Recipe(
        {**_COMMON, "total_steps": 200_000, "horizon": 1000, "disc_norm": "bounds"},
        "1000-step episodes, bounds-normalised discriminator input, 200k steps (the best of "
        "the attempts; it does not reach the bar, docs/results.md).")
        for algorithm in ALGORITHMS},
    # the continuous-action MountainCar, shipped beside the discrete one: its whole time limit
    # and bounds-normalised discriminator input separate four skills at 100k steps (0.96-0.99);
    # 200k is worse (0.85)
    "mountaincar-continuous": {algorithm: Recipe(
        {**_COMMON, "total_steps": 100_000, "horizon": 999, "disc_norm": "bounds"},
        "999-step episodes (the env's limit), bounds-normalised discriminator input, 100k "
        "steps.")
        for algorithm in ALGORITHMS},
    # with the whole state (the paper) the discriminator separates four static poses perfectly
    # (held-out accuracy 1.00, x-velocity std 0: nothing moves); on the nine velocities
    # obs[8:17] (a prior, like DIAYN's x-y prior for its ant), normalised by warmup statistics,
    # with a fixed entropy coefficient 0.1 (haarnoja/sac's DIAYN), two of four primitives move
    # at 300-600k steps (0.75); neither more gradient steps per sample (8 per vector step:
    # four static poses at 200k) nor a learned entropy did better (docs/results.md). Under
    # the fixed entropy a frozen pose's sampled actions keep its joints moving, so only the
    # deterministic policy (what evaluation runs) holds still: two of the eight envs collect
    # with it, and a transition that moves no velocity by 0.05 of its warmup std is still (no
    # skill, a still primitive paid -log 4): no DIAYN primitive holds a pose on any seed, nor
    # any of LTS seed 0 (seeds 1 and 2 keep one each), docs/results.md round 8. Yet on every
    # seed one DIAYN primitive wiggles in place (x-velocity std 0.02-0.07: its joints move, the
    # body does not); DIAYN's discriminator sees the root's velocities only (forward, vertical,
    # pitch: obs[8:11]), which a wiggle does not move: all four primitives move and spread over
    # 1 m/s on two seeds of three, purity 0.99-1.00, at a lower held-out accuracy (0.77 / 0.92 /
    # 0.94 against 0.94 / 0.99 / 0.97; seed 1 holds a pose), docs/results.md round 10; LTS's
    # seed 0 was worse with it (0.93, a held pose). LTS's fixed entropy is 0.05: no static
    # primitive on any seed (seed 1's fourth all but held, stds just over the rule's 0.001),
    # held-out accuracy 1.00 / 0.88 / 0.98 against 0.1's 1.00 / 0.74 / 0.75 and
    # calibration 0.08 / 0.08 / 0.12 against 0.10 / 0.18 / 0.19; DIAYN was less accurate with
    # it (0.74 / 0.90 on seeds 0 / 1, a held pose on seed 0) and keeps 0.1; four deterministic
    # envs instead of two were worse (0.50 / 0.78), docs/results.md round 11. Yet every LTS
    # seed kept a primitive that hardly travels (x-velocity std 0.002-0.06), and the root's
    # three velocities did not change that (seeds 0 / 1: 0.09 / 0.05); LTS's discriminator
    # sees the forward velocity alone (obs[8], the cheetah's "x-y prior"): all four primitives
    # move and spread over 2.5 m/s on two seeds of three (seed 2: one at std 0.09, spread
    # 0.997 m/s), held-out accuracy 0.85 / 0.98 / 0.98, at worse calibration (0.14 / 0.13 / 0.16
    # against 0.08 / 0.08 / 0.12), docs/results.md round 12. DIAYN's discriminator sees the
    # forward velocity alone too: held-out accuracy 0.97 / 0.99 / 0.87 against the root
    # velocities' 0.77 / 0.92 / 0.94, seed 1 meeting the whole bar, one primitive that hardly
    # travels on seeds 0 and 2 (x-velocity std 0.097, 0.043), docs/results.md round 13.
    # LTS's still threshold is 0.1 of the warmup std (round 8's 0.05): every LTS primitive of
    # every seed moves (x-velocity std 0.19-1.35, spread 1.4-3.3 m/s) and calibration is
    # better on every seed (0.12 / 0.09 / 0.11 against 0.14 / 0.13 / 0.16), at held-out
    # accuracy 1.00 / 0.90 / 0.93 against 0.85 / 0.98 / 0.98; on seed 0 neither a fixed
    # entropy of 0.1 (two held poses) nor 0.03 (0.89) did better, docs/results.md round 13.
    # DIAYN takes the same still threshold: held-out accuracy 1.00 / 1.00 / 1.00 against 0.97 /
    # 0.99 / 0.87, every primitive moves (x-velocity std 0.19 and up, spread 1.3-2.3 m/s): all
    # three seeds meet the whole DIAYN bar, docs/results.md round 14.
    # LTS trains 600k steps (DIAYN then 400k): at 600k LTS's held-out accuracy is 0.96 / 0.98 /
    # 0.96 against 400k's 1.00 / 0.90 / 0.93 (seeds 0 / 1 / 2), every seed at that bar, every
    # primitive moving (x-velocity std 0.38 and up, spread 2.7-4.7 m/s), calibration 0.10 /
    # 0.10 / 0.14 against 0.12 / 0.09 / 0.11, largest jumps 0.34 / 0.38 / 0.52 against 0.47 /
    # 0.28 / 0.27 (over the bar either way): four misses of the bar over the seeds against
    # seven, docs/results.md round 15.
    # on one core of round 6-15's machine beside another training, 400k steps took 15-22
    # minutes (by what else ran), 600k 16-17 minutes (round 15): over the ten-minute budget.
    # DIAYN trains 300k steps (round 18): every seed meets the whole DIAYN bar as at 400k
    # (held-out accuracy 1.00 / 0.98 / 1.00, purity 1.00, every primitive moving, x-velocity
    # std 0.17 and up, spread 1.8 / 2.1 / 1.3 m/s) in 516 / 516 / 502 s on round 17-18's
    # machine (seeds 0 and 1 two at a time, seed 2 alone): inside the ten-minute budget, where
    # 400k took 12 minutes there beside another training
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
    try:
        return SkillConfig(**{**settings, "env": env, "algorithm": algorithm, **overrides})
    except ValueError as error:  # name the recipe's own fields the error is about
        named = [k for k in settings
                 if k not in overrides and re.search(rf"\b{k}\b", str(error))]
        if not named:
            raise
        given = ", ".join(f"{k}={settings[k]!r}" for k in named)
        raise ValueError(f"{error} ({given} from recipe {env}/{algorithm}: override it with "
                         f"--set, or start from --recipe none)") from None
