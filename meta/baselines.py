"""The baselines every downstream table needs beside its masters: what a library gives with no
learning at all.

Each drives a library through the ``select`` meta env (a primitive per decision of ``hold``
base steps) and is chosen on training episodes only, then evaluated once on held-out ones:

- ``random``: a primitive drawn uniformly at every decision (random switching);
- ``best-primitive``: the one primitive whose episodes succeed most often, held alone (never
  switching);
- ``oracle``: for each segment's target, the primitive that succeeds most often on segments of
  that target (``meta.downstream.primitive_coverage``): the ceiling of selecting primitives by
  target — a master below it has not learned what its library offers;
- ``latent-oracle`` (LTS libraries): the same over every latent of the library's grid
  z_{i,j,k} (the primitives and every transitional skill, each held alone for whole episodes
  through the ``latent-flat`` meta env): the ceiling of holding one skill of the library per
  target, which the ``latent`` masters can reach and a DIAYN library has no counterpart of.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from meta.downstream import DownstreamMetaEnv, latent_grid, make_task, primitive_coverage
from skilllib.downstream import run_episodes

__all__ = ["BASELINES", "LATENT_BASELINES", "library_baselines"]

BASELINES = ("random", "best-primitive", "oracle")
LATENT_BASELINES = ("latent-oracle",)  # LTS libraries only


def _target_reader(skills, task_id: str):
    """A function from a batch of task observations to each row's target (as its str), read
    from the target features the task puts after the base observation."""
    task = make_task(task_id, skills)
    try:
        start = task.base_dim
        table = [(np.asarray(task.features(t), np.float32), str(t)) for t in task.targets]
    finally:
        task.close()
    width = len(table[0][0])

    def read(obs: np.ndarray) -> list[str]:
        features = obs[:, start:start + width]
        return [min(table, key=lambda entry: float(np.abs(entry[0] - row).sum()))[1]
                for row in features]

    return read


def _held_alone(make, actions: list, seeds: Sequence[int], targets: list[str]) -> list[list]:
    """Each action held for whole episodes: its share of successful segments per target
    (None where no segment of that target ended)."""
    shares = []
    for action in actions:
        result = run_episodes(make, lambda obs, a=action: np.repeat(np.asarray(a)[None],
                                                                   len(obs), axis=0), seeds)
        won: dict[str, list[bool]] = {t: [] for t in targets}
        for episode in result["segments"]:
            for target, succeeded in episode:
                won[str(target)].append(bool(succeeded))
        shares.append([float(np.mean(won[t])) if won[t] else None for t in targets])
    return shares


def _per_target(shares: list[list], targets: list[str], fallback: int) -> dict[str, int]:
    """For each target the row that meets it most often (on a tie with ``fallback``, or when
    none ever met it, ``fallback``; else the lowest row among the best)."""
    out = {}
    for k, target in enumerate(targets):
        column = [row[k] if row[k] is not None else -1.0 for row in shares]
        out[target] = fallback if column[fallback] == max(column) else int(np.argmax(column))
    return out


def library_baselines(skills, task_id: str, train_seeds: Sequence[int],
                      eval_seeds: Sequence[int], hold: int = 10, seed: int = 0,
                      latent: bool = False, latent_episodes: int | None = None
                      ) -> dict[str, dict[str, Any]]:
    """Each of :data:`BASELINES` (and with ``latent``, :data:`LATENT_BASELINES`) on
    ``task_id`` over ``skills``: chosen on the episodes of ``train_seeds`` (the latent oracle
    on the first ``latent_episodes`` of them, None: all; its grid holds N + N(N−1)/2·(K−1)
    latents, 58 for four primitives and K = 10, each held for every episode), evaluated on
    those of ``eval_seeds``. Per baseline:
    ``success`` and ``return`` (means), ``episode_success`` (per held-out episode) and what was
    chosen."""
    n = skills.num_skills

    def make():
        return DownstreamMetaEnv(skills, task_id, "select", hold)

    coverage = primitive_coverage(skills, task_id, train_seeds, hold)
    alone = coverage["success"]
    best = int(np.argmax(alone))
    per_target = _per_target(coverage["per_primitive"], coverage["targets"], best)
    read = _target_reader(skills, task_id)
    rng = np.random.default_rng([int(seed), 0xBA5E])
    policies = {
        "random": lambda obs: rng.integers(n, size=len(obs)),
        "best-primitive": lambda obs: np.full(len(obs), best),
        "oracle": lambda obs: np.array([per_target[t] for t in read(obs)]),
    }
    chosen = {"random": None, "best-primitive": {"primitive": best, "train_success": alone},
              "oracle": {"primitive_per_target": per_target}}
    makes = dict.fromkeys(policies, make)
    if latent:
        def make_flat():
            return DownstreamMetaEnv(skills, task_id, "latent-flat", hold)

        grid = latent_grid(skills)
        shares = _held_alone(make_flat, grid, list(train_seeds)[:latent_episodes or None],
                             coverage["targets"])
        # a tie goes to the best primitive alone, as the select oracle's
        per_latent = {t: grid[r] for t, r in
                      _per_target(shares, coverage["targets"], best).items()}
        policies["latent-oracle"] = lambda obs: np.array([per_latent[t] for t in read(obs)])
        chosen["latent-oracle"] = {"latent_per_target": {t: list(z) for t, z in
                                                         per_latent.items()}}
        makes["latent-oracle"] = make_flat
    out = {}
    for name, policy in policies.items():
        result = run_episodes(makes[name], policy, eval_seeds)
        out[name] = {"success": float(np.mean(result["success"])),
                     "return": float(np.mean(result["return"])),
                     "episode_success": [float(s) for s in result["success"]],
                     "chosen": chosen[name]}
    return out
