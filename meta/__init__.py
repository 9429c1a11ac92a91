"""Meta-policies over a skill library: a meta env, tasks, controllers and PPO training.

``meta`` consumes a loaded :class:`skilllib.SkillSet` (the ONNX runtime) and never imports the
skill trainers.
"""

from meta.controllers import (
    Controller,
    MasterController,
    RandomController,
    SmoothController,
    weights_to_logits,
)
from meta.envs import SkillMetaEnv
from meta.library import load_master
from meta.tasks import ExtrinsicTask, Task, TransitionTask
from meta.vec_env import SkillMetaVecEnv

__all__ = [
    "Controller",
    "ExtrinsicTask",
    "MasterController",
    "RandomController",
    "SkillMetaEnv",
    "SkillMetaVecEnv",
    "SmoothController",
    "Task",
    "TransitionTask",
    "load_master",
    "weights_to_logits",
]
