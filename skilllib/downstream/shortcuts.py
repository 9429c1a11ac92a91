"""The shortcuts known to us, as scripted policies: what a task's rules must not let pass.

Each is a policy of the task's observation (a batch) to base actions that never reads the
schedule as a library's master would: a constant action, random actions, and for the tasks
where one exists an energy pump (MountainCar: push along the velocity; Pendulum: torque along
the angular velocity, a spin) or a balance at the centre (CartPole). On the second edition's
MountainCar, whose waypoints are hills and parks, three more read whether a hill or a park is
sought but never which hill: the pump and a park controller, and one side always (the left
hill, or the flag, each approached without the energy to reach the other) and park. A task
of one's own adds its known shortcuts in :meth:`SwitchingTask.shortcuts`, beside the generic
ones (random actions, each constant action) that every task gets. The second edition's rules
hold each below 0.3 of the segments (``tests/test_downstream_rules.py``); every benchmark report
measures them on its held-out episodes. The shortcuts that need a library — the best primitive
held alone, random switching among the primitives — are the benchmark's ``LIB-best-primitive``
and ``LIB-random`` baselines (:mod:`meta.baselines`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np

from skilllib.downstream.tasks import (
    CartPolePositionSchedule,
    MountainCarWaypoints,
    PendulumModeSchedule,
    SwitchingTask,
    run_episodes,
)
from skilllib.errors import InvalidInputError

__all__ = ["SHORTCUT_BAR", "scripted_shortcuts", "shortcut_success"]

SHORTCUT_BAR = 0.3  # a shortcut meets at most this share of the segments under fair rules

Policy = Callable[[np.ndarray], np.ndarray]


def _constant(space: gym.Space, value) -> Policy:
    action = np.asarray(value, dtype=space.dtype)
    return lambda obs: np.repeat(action[None], len(obs), axis=0)


def _random(space: gym.Space, seed: int) -> Policy:
    rng = np.random.default_rng(seed)
    if isinstance(space, gym.spaces.Discrete):
        return lambda obs: rng.integers(space.n, size=len(obs))
    return lambda obs: rng.uniform(space.low, space.high, (len(obs), *space.shape)
                                   ).astype(space.dtype)


# the continuous car's dynamics (gymnasium's MountainCarContinuous): v += POWER·a − GRAVITY·cos 3x,
# so v²/2 + GRAVITY/3 · sin 3x is its energy, raised only by the engine
_POWER, _GRAVITY = 0.0015, 0.0025
_FLAG, _LEFT_HILL = 0.45, -1.0


def _energy(x, v):
    return 0.5 * v * v + _GRAVITY / 3 * np.sin(3 * x)


def _pump(x, v):
    return np.where(v >= 0, 1.0, -1.0)


def _left_hill(x, v):
    # pump, braking on a swing to the right once the car could climb near the flag's height
    safe = _energy(x, v) < _GRAVITY / 3 * np.sin(3 * (_FLAG - 0.05))
    return np.where(v <= 0, -1.0, np.where(safe, 1.0, -1.0))


def _flag(x, v):
    safe = _energy(x, v) < _GRAVITY / 3 * np.sin(3 * (_LEFT_HILL + 0.03))
    return np.where(v >= 0, 1.0, np.where(safe, -1.0, 1.0))


def _hill_or_park(hill, valley: float) -> Policy:
    """``hill`` while a hill is sought (whichever), else a damped push to rest in the valley."""
    def act(obs):
        x, v = obs[:, 0], obs[:, 1]
        park = np.clip(-400.0 * v - 3.0 * (x - valley), -1.0, 1.0)
        return np.where(obs[:, 2] == 0, park, hill(x, v))[:, None].astype(np.float32)
    return act


def scripted_shortcuts(task: SwitchingTask, seed: int = 0) -> dict[str, Policy]:
    """Every scripted shortcut of ``task`` (an instance), by name."""
    space = task.action_space
    out: dict[str, Policy] = {"random-actions": _random(space, seed)}
    if isinstance(space, gym.spaces.Discrete):
        out.update({f"constant-{a}": _constant(space, a) for a in range(space.n)})
    else:
        out.update({"constant-low": _constant(space, space.low),
                    "constant-zero": _constant(space, np.zeros(space.shape)),
                    "constant-high": _constant(space, space.high)})
    high = None if isinstance(space, gym.spaces.Discrete) else space.high
    if isinstance(task, MountainCarWaypoints):  # obs: x, v
        out["energy-pump"] = lambda obs: np.where(obs[:, 1:2] >= 0, high, -high)
        if hasattr(task, "PARK"):  # hills and parks: obs[2] is the waypoint's side, 0 a park
            for name, hill in (("pump", _pump), ("left-hill", _left_hill), ("flag", _flag)):
                out[f"{name}-and-park"] = _hill_or_park(hill, task.VALLEY)
    elif isinstance(task, PendulumModeSchedule):  # obs: cos, sin, angular velocity
        out["energy-pump"] = lambda obs: np.where(obs[:, 2:3] >= 0, high, -high)
    elif isinstance(task, CartPolePositionSchedule):  # obs: x, v, angle, angular velocity
        out["balance-centre"] = lambda obs: (obs[:, 2] + 0.5 * obs[:, 3] + 0.05 * obs[:, 0]
                                             + 0.1 * obs[:, 1] > 0).astype(np.int64)
    own = task.shortcuts(seed)  # the task's own (a user's task writes its down there)
    where = f"{type(task).__name__}.shortcuts"
    if not isinstance(own, dict):
        raise InvalidInputError(f"{where} returned {type(own).__name__}: expected a dict of "
                                f"name -> policy")
    for name, policy in own.items():
        if not isinstance(name, str) or not callable(policy):
            raise InvalidInputError(f"{where}: {name!r} -> {policy!r} is not a name and a "
                                    f"policy (a function of a batch of observations)")
        if name in out:
            raise InvalidInputError(f"{where}: the name {name!r} is a generic shortcut's "
                                    f"already; known: {', '.join(out)}")
    return {**out, **own}


def shortcut_success(task_id: str, seeds: Sequence[int], env=None) -> dict[str, float]:
    """Each scripted shortcut's success on ``task_id`` (mean over the episodes of ``seeds``);
    ``env`` passes a library's env spec to the task, as a master's run does."""
    kwargs = {} if env is None else {"env": env}

    def make() -> gym.Env:
        return gym.make(task_id, **kwargs)

    probe = make()
    try:
        policies = scripted_shortcuts(probe.unwrapped)
    finally:
        probe.close()
    return {name: float(np.mean(run_episodes(make, policy, seeds)["success"]))
            for name, policy in policies.items()}
