"""The torch training stack: config and recipes, rewards, discriminator, skill objective, SAC
(the reference ``ReferenceSAC`` and ``DiscreteSAC``; their fast twins ``FastSAC`` and
``FastDiscreteSAC`` in :mod:`skilllib.train.fast`), checkpoints, the trainer and parallel seeds.

``import skilllib`` never loads this package. Its names are imported on first use, so
``skilllib.train.config`` (the command line's ``--help``) does not pull in torch:

    from skilllib.train import SkillConfig, SkillTrainer
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "DiscreteSAC",
    "Discriminator",
    "FastDiscreteSAC",
    "FastSAC",
    "ReferenceSAC",
    "SkillConfig",
    "SkillObjective",
    "SkillReplayBuffer",
    "SkillTrainer",
    "make_skill_vec_env",
    "train_seeds",
]

_WHERE = {
    "DiscreteSAC": "discrete_sac",
    "FastDiscreteSAC": "fast.discrete_sac",
    "Discriminator": "discriminator",
    "FastSAC": "fast.sac",
    "ReferenceSAC": "sac",
    "SkillConfig": "config",
    "SkillObjective": "objective",
    "SkillReplayBuffer": "buffer",
    "SkillTrainer": "trainer",
    "make_skill_vec_env": "trainer",
    "train_seeds": "parallel",
}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'skilllib.train' has no attribute {name!r}")
    return getattr(importlib.import_module(f"skilllib.train.{_WHERE[name]}"), name)
