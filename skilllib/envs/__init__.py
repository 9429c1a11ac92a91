"""Skill environments: the record that makes one (:class:`EnvSpec`, :mod:`.spec`), the paper's
five as named presets, simulator state access (:mod:`.state`) and the skill-conditioning
wrapper (:mod:`.wrapper`).

An env is a record, not a name (like gymnasium's own ``EnvSpec``): a library's manifest carries
the :class:`EnvSpec` it was trained on, and everything that makes an env for a library makes it
from that record. Any id gymnasium can make is a skill env, including gymnasium's
``module:Name-vN`` form, which imports the user's module first.
"""

from __future__ import annotations

from skilllib.envs.spec import (
    ASSETS,
    DEFAULT_HORIZON,
    ENVS,
    EnvInfo,
    EnvSpec,
    env_info,
    env_key,
    env_spec,
    make_env,
    probe_spaces,
)
from skilllib.envs.state import env_versions, get_sim_state, is_mujoco, set_sim_state
from skilllib.envs.wrapper import SkillObservationWrapper

__all__ = ["ASSETS", "DEFAULT_HORIZON", "ENVS", "EnvInfo", "EnvSpec", "SkillObservationWrapper",
           "env_info", "env_key", "env_spec", "env_versions", "get_sim_state", "is_mujoco",
           "make_env", "probe_spaces", "set_sim_state"]
