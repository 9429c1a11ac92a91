"""Downstream switching tasks (:mod:`skilllib.downstream.tasks`: the tasks, their rules and
registration) and their names (:mod:`skilllib.downstream.names`)."""

from skilllib.downstream.curves import CheckpointCurve
from skilllib.downstream.names import (
                                       LIBRARY_ENV,
                                       SHORT,
                                       library_env,
                                       master_name,
                                       resolve_task,
                                       short_name,
                                       success_twin,
                                       task_name,
                                       task_rules,
)
from skilllib.downstream.tasks import (
                                       EDITION,
                                       TASKS,
                                       CartPolePositionSchedule,
                                       HalfCheetahVelocitySchedule,
                                       MountainCarWaypoints,
                                       PendulumModeSchedule,
                                       SwitchingTask,
                                       register_tasks,
                                       run_episodes,
                                       task_ids,
)

__all__ = ["EDITION", "LIBRARY_ENV", "SHORT", "TASKS", "CartPolePositionSchedule",
           "CheckpointCurve",
           "HalfCheetahVelocitySchedule", "MountainCarWaypoints", "PendulumModeSchedule",
           "SwitchingTask", "library_env", "master_name", "register_tasks", "resolve_task",
           "run_episodes", "short_name", "success_twin", "task_ids", "task_name", "task_rules"]
