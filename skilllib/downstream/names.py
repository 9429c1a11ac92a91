"""The names of downstream tasks: a task id from what a user types, the short names of its
reports and masters, and the libraries it uses."""

from __future__ import annotations

import re

from skilllib.downstream.tasks import EDITION, TASKS, SwitchingTask, task_ids
from skilllib.errors import InvalidInputError

__all__ = ["LIBRARY_ENV", "SHORT", "library_env", "master_name", "resolve_task", "short_name",
           "success_twin", "task_name", "task_rules"]

#: task -> the env key of the skill libraries it uses
LIBRARY_ENV = {"HalfCheetahVelocitySchedule": "halfcheetah", "CartPolePositionSchedule":
               "cartpole", "PendulumModeSchedule": "pendulum",
               "MountainCarWaypoints": "mountaincar-continuous"}
#: the built-in tasks' short names (a user's task: its id's own name, lower case)
SHORT = {"HalfCheetahVelocitySchedule": "halfcheetah-velocity",
         "CartPolePositionSchedule": "cartpole-position",
         "PendulumModeSchedule": "pendulum-mode",
         "MountainCarWaypoints": "mountaincar-waypoints"}

def resolve_task(text: str) -> str:
    """A built-in task's id (from its id or bare name), or any gymnasium id of a
    :class:`~skilllib.downstream.SwitchingTask` (``my_pkg.tasks:MyTask-v0`` imports
    ``my_pkg.tasks`` first); anything else is an :class:`InvalidInputError` naming it."""
    if text in task_ids():
        return text
    for name in TASKS:  # a bare name (HalfCheetahVelocitySchedule, ...Sparse): this edition's
        for variant in ("", "Sparse"):
            if text == f"{name}{variant}":
                return f"skilllib/{name}{variant}-v{EDITION}"
    import gymnasium as gym

    try:
        task = gym.make(text)
    except Exception as err:  # an unknown id, a module that does not import: name it
        raise InvalidInputError(
            f"unknown task {text!r} ({type(err).__name__}: {err}); known: "
            f"{', '.join(task_ids())}, or the gymnasium id of a SwitchingTask (MODULE:Name-vN "
            f"imports MODULE)") from None
    inner = task.unwrapped
    task.close()
    if not isinstance(inner, SwitchingTask):
        raise InvalidInputError(f"task {text!r} is a {type(inner).__name__}, not a "
                                f"skilllib.downstream.SwitchingTask")
    return text


def success_twin(task_id: str) -> str:
    """The task whose success rules ``task_id`` shares, whose coverage and shortcuts serve it
    too: a built-in sparse task's dense twin, any other task itself (a user's ``...Sparse-v0``
    may have no dense twin)."""
    if task_id in task_ids():
        return re.sub(r"Sparse(-v\d+)$", r"\1", task_id)
    return task_id


def task_rules(task_id: str) -> dict | None:
    """A user task's rules (:meth:`SwitchingTask.rules`), which key its saved benchmark jobs;
    None for a built-in task, whose id fixes its rules."""
    if task_id in task_ids():
        return None
    import gymnasium as gym

    task = gym.make(task_id)
    try:
        return task.unwrapped.rules()
    finally:
        task.close()


def task_name(task_id: str) -> str:
    """``skilllib/CartPolePositionScheduleSparse-v0`` -> ``CartPolePositionSchedule``;
    ``my_pkg.tasks:MyTask-v0`` -> ``MyTask``."""
    bare = task_id.rpartition(":")[2].split("/")[-1]
    return re.sub(r"-v\d+$", "", bare).removesuffix("Sparse")


def short_name(task_id: str) -> str:
    """``skilllib/HalfCheetahVelocityScheduleSparse-v0`` -> ``halfcheetah-velocity-sparse``,
    its second edition ``...-v1`` -> ``halfcheetah-velocity-sparse-v1``; a user's task: its
    name in lower case, e.g. ``mytask``."""
    if task_id in task_ids():
        sparse = bool(re.search(r"Sparse-v\d+$", task_id))
        edition = task_id.rsplit("-v", 1)[1]
        return (SHORT[task_name(task_id)] + ("-sparse" if sparse else "")
                + ("" if edition == "0" else f"-v{edition}"))
    bare = re.sub(r"-v\d+$", "", task_id.rpartition(":")[2].split("/")[-1])
    return re.sub(r"[^a-z0-9._-]", "", bare.lower())


def library_env(task_id: str) -> str:
    """The env name of the skill libraries a task uses (``ENV/lts``, ``ENV/diayn``): the
    built-in table's, else the short name of the task's own env spec."""
    if task_id in task_ids():
        return LIBRARY_ENV[task_name(task_id)]
    import gymnasium as gym

    task = gym.make(task_id)
    try:
        return task.unwrapped.env_spec.key
    finally:
        task.close()


def master_name(task_id: str, method: str, env: str | None = None) -> str:
    """The library name of a downstream master, e.g. ``halfcheetah/lts-latent-velocity-sparse-
    master`` for ``lts-latent`` on the sparse HalfCheetah task; ``pointmass/lts-select-mytask-
    master`` for a user's task over ``pointmass`` libraries."""
    env = env or library_env(task_id)
    short = short_name(task_id)
    task = short.split("-", 1)[1] if task_id in task_ids() else short
    return f"{env}/{method}-{task}-master"
