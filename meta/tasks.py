"""Tasks for meta-policies: what the meta observation's goal is and how base steps are paid.

A task is a small class with one interface, so a user can add one:

- ``goal_dim`` and ``goal()``: the vector appended to the base observation;
- ``reset(rng, skills)``: start an episode (sample what is not fixed);
- ``warmup_latent(skills)``: the latent run before meta control starts (or None);
- ``rewards(next_obs, env_rewards, skills)``: per-step rewards for a hold's base steps, batched;
- ``diagnostics(obs, skills)``: numbers for ``info``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["ExtrinsicTask", "Task", "TransitionTask"]


class Task:
    """The interface every task implements."""

    name = "task"
    warmup_steps = 0

    def goal_dim(self, n_skills: int) -> int:
        return 0

    def reset(self, rng: np.random.Generator, skills) -> None:
        """Start an episode."""

    def goal(self, n_skills: int) -> np.ndarray:
        return np.zeros(0, dtype=np.float32)

    def warmup_latent(self, skills) -> np.ndarray | None:
        return None

    def rewards(self, next_obs: np.ndarray, env_rewards: np.ndarray, skills) -> np.ndarray:
        raise NotImplementedError

    def diagnostics(self, obs: np.ndarray, skills) -> dict[str, Any]:
        return {}

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name}


class TransitionTask(Task):
    """Move from primitive ``start`` to primitive ``target``: reward ``log q_φ(ω_target | s')``.

    ``start`` runs alone for ``warmup`` base steps first; then the meta-policy is in control.
    ``start`` and ``target`` that are None are drawn per episode (distinct).
    """

    name = "transition"

    def __init__(self, start: int | None = None, target: int | None = None, warmup: int = 200):
        if start is not None and target is not None and start == target:
            raise ValueError(f"start and target must differ, both are {start}")
        for label, value in (("start", start), ("target", target)):
            if value is not None and (int(value) != value or value < 0):
                raise ValueError(f"{label}={value!r} must be a skill index >= 0")
        if int(warmup) != warmup or warmup < 0:
            raise ValueError(f"warmup must be an integer >= 0, got {warmup!r}")
        self.fixed_start, self.fixed_target = start, target
        self.warmup_steps = int(warmup)
        self.start = 0 if start is None else int(start)
        self.target = 1 if target is None else int(target)

    def check(self, n_skills: int) -> None:
        """Raise unless the fixed start and target exist among ``n_skills`` skills."""
        for label, value in (("start", self.fixed_start), ("target", self.fixed_target)):
            if value is not None and value >= n_skills:
                raise ValueError(f"{label}={value} is out of range for {n_skills} skills")

    def goal_dim(self, n_skills: int) -> int:
        return n_skills

    def reset(self, rng: np.random.Generator, skills) -> None:
        n = skills.num_skills
        self.start = int(rng.integers(n)) if self.fixed_start is None else self.fixed_start
        if self.fixed_target is not None:
            self.target = self.fixed_target
            if self.fixed_start is None and self.start == self.target:
                self.start = (self.target + 1 + int(rng.integers(n - 1))) % n
        else:
            offset = int(rng.integers(n - 1))
            self.target = (self.start + 1 + offset) % n

    def goal(self, n_skills: int) -> np.ndarray:
        goal = np.zeros(n_skills, dtype=np.float32)
        goal[self.target] = 1.0
        return goal

    def warmup_latent(self, skills) -> np.ndarray:
        return skills.latent(self.start)

    def rewards(self, next_obs: np.ndarray, env_rewards: np.ndarray, skills) -> np.ndarray:
        return skills.discriminate(next_obs)[:, self.target].astype(np.float64)

    def diagnostics(self, obs: np.ndarray, skills) -> dict[str, Any]:
        posterior = np.exp(skills.discriminate(obs))
        return {"start": self.start, "target": self.target, "posterior": posterior.tolist(),
                "target_posterior": float(posterior[self.target])}

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "start": self.fixed_start, "target": self.fixed_target,
                "warmup": self.warmup_steps}


class ExtrinsicTask(Task):
    """The base env's own reward (Pendulum swing-up, HalfCheetah speed, MountainCar goal)."""

    name = "extrinsic"

    def rewards(self, next_obs: np.ndarray, env_rewards: np.ndarray, skills) -> np.ndarray:
        return np.asarray(env_rewards, dtype=np.float64)


TASKS = {"transition": TransitionTask, "extrinsic": ExtrinsicTask}


def task_from_dict(data: dict[str, Any]) -> Task:
    """Rebuild a task from ``Task.to_dict()``."""
    data = dict(data)
    name = data.pop("name")
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; known: {', '.join(TASKS)}")
    if name == "transition":
        return TransitionTask(data.get("start"), data.get("target"), data.get("warmup", 200))
    return TASKS[name]()
