"""The torch training stack: config, rewards, discriminator, skill objective, SAC, checkpoints.

``import skilllib`` never loads this package (nor torch); import it to train:

    from skilllib.train import SkillConfig, SkillTrainer
"""

from skilllib.train.config import SkillConfig
from skilllib.train.discrete_sac import DiscreteSAC
from skilllib.train.discriminator import Discriminator
from skilllib.train.objective import SkillObjective, SkillReplayBuffer
from skilllib.train.trainer import SkillTrainer, make_skill_vec_env

__all__ = [
    "DiscreteSAC",
    "Discriminator",
    "SkillConfig",
    "SkillObjective",
    "SkillReplayBuffer",
    "SkillTrainer",
    "make_skill_vec_env",
]
