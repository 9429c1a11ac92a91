"""The baselines every downstream table needs beside its masters: what a library gives with no
learning at all.

Each drives a library through the ``select`` meta env (a primitive per decision of ``hold``
base steps) and is chosen on training episodes only, then evaluated once on held-out ones:

- ``random``: a primitive drawn uniformly at every decision (random switching);
- ``best-primitive``: the one primitive whose episodes succeed most often, held alone (never
  switching);
- ``oracle``: for each segment's target, the primitive that succeeds most often on segments of
  that target (``meta.downstream.primitive_coverage``): the ceiling of selecting primitives by
  target — a master below it has not learned what its library offers.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from meta.downstream import DownstreamMetaEnv, make_task, primitive_coverage
from skilllib.downstream import run_episodes

__all__ = ["BASELINES", "library_baselines"]

BASELINES = ("random", "best-primitive", "oracle")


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


def library_baselines(skills, task_id: str, train_seeds: Sequence[int],
                      eval_seeds: Sequence[int], hold: int = 10, seed: int = 0
                      ) -> dict[str, dict[str, Any]]:
    """Each of :data:`BASELINES` on ``task_id`` over ``skills``: chosen on the episodes of
    ``train_seeds``, evaluated on those of ``eval_seeds``. Per baseline: ``success`` and
    ``return`` (means), ``episode_success`` (per held-out episode) and what was chosen."""
    n = skills.num_skills

    def make():
        return DownstreamMetaEnv(skills, task_id, "select", hold)

    coverage = primitive_coverage(skills, task_id, train_seeds, hold)
    alone = coverage["success"]
    best = int(np.argmax(alone))
    per_target = {}
    for k, target in enumerate(coverage["targets"]):
        shares = [row[k] if row[k] is not None else -1.0 for row in coverage["per_primitive"]]
        top = max(shares)
        # on a tie (none ever met the target included) the best primitive alone, else the
        # lowest index among the best
        per_target[target] = best if shares[best] == top else int(np.argmax(shares))
    read = _target_reader(skills, task_id)
    rng = np.random.default_rng([int(seed), 0xBA5E])
    policies = {
        "random": lambda obs: rng.integers(n, size=len(obs)),
        "best-primitive": lambda obs: np.full(len(obs), best),
        "oracle": lambda obs: np.array([per_target[t] for t in read(obs)]),
    }
    chosen = {"random": None, "best-primitive": {"primitive": best, "train_success": alone},
              "oracle": {"primitive_per_target": per_target}}
    out = {}
    for name, policy in policies.items():
        result = run_episodes(make, policy, eval_seeds)
        out[name] = {"success": float(np.mean(result["success"])),
                     "return": float(np.mean(result["return"])),
                     "episode_success": [float(s) for s in result["success"]],
                     "chosen": chosen[name]}
    return out
