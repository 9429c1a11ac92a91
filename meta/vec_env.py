"""``SkillMetaVecEnv``: n SkillMetaEnvs stepped in lockstep with one batched skills call.

A DummyVecEnv of SkillMetaEnvs calls the skill policy once per env per base step (batch 1).
Here every base step of a hold runs the policy once for all live envs (in weights mode for all
envs × all primitives), which is what makes meta-level collection and Table 1 trials fast. Each
env keeps its own random streams, so results match the one-env-at-a-time path up to the float
rounding of batched inference.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from meta.envs import SkillMetaEnv, mixture_actions

__all__ = ["SkillMetaVecEnv"]


class SkillMetaVecEnv(VecEnv):
    """An SB3 ``VecEnv`` over SkillMetaEnvs that share one skill set, mode and hold."""

    def __init__(self, envs: Sequence[SkillMetaEnv], auto_reset: bool = True):
        envs = list(envs)
        if not envs:
            raise ValueError("SkillMetaVecEnv needs at least one env")
        first = envs[0]
        for env in envs[1:]:
            if (env.skills is not first.skills or env.mode != first.mode
                    or env.hold != first.hold or env.discrete_mixture != first.discrete_mixture):
                raise ValueError("all envs must share one skill set, mode, hold and mixture")
        self.envs = envs
        self.skills = first.skills
        super().__init__(len(envs), first.observation_space, first.action_space)
        self._actions: np.ndarray | None = None
        # without auto-reset a finished env stays frozen: it takes no more base steps
        self.auto_reset = bool(auto_reset)
        self._frozen = np.zeros(len(envs), dtype=bool)

    # -- batched phases -----------------------------------------------------------------------

    def _reset_group(self, indices: list[int], seeds: list[int | None]) -> list[tuple]:
        """Reset the envs at ``indices`` together, their warmups in lockstep (an env that reset
        from its warm-start pool runs none)."""
        envs = [self.envs[i] for i in indices]
        obs = []
        for env, seed in zip(envs, seeds):
            env._begin_reset(seed)
            obs.append(env._reset_attempt(0))
        obs = np.stack(obs)
        pooled = np.array([env._pooled for env in envs])
        warming = [row for row, env in enumerate(envs) if not pooled[row]]
        latents = {row: envs[row].task.warmup_latent(self.skills) for row in warming}
        alive = ~pooled
        for _ in range(max((envs[row].task.warmup_steps for row in warming), default=0)):
            rows = np.flatnonzero(alive)
            if rows.size == 0:
                break
            actions = mixture_actions(self.skills, obs[rows], "latent",
                                      np.stack([latents[row] for row in rows]), [])
            for row, action in zip(rows, actions):
                o, _, terminated, truncated, _ = envs[row].base.step(action)
                obs[row] = o
                if terminated or truncated:
                    alive[row] = False
        return [
            env._finish_reset(obs[row], 0, 0) if pooled[row]
            else env._finish_reset(obs[row], env.task.warmup_steps, 0) if alive[row]
            else env._finish_reset_alone(1)
            for row, env in enumerate(envs)
        ]

    def reset(self) -> np.ndarray:
        results = self._reset_group(list(range(self.num_envs)), list(self._seeds))
        self.reset_infos = [info for _, info in results]
        self._frozen[:] = False
        self._reset_seeds()
        self._reset_options()
        return np.stack([obs for obs, _ in results])

    def seed_each(self, seeds: Sequence[int]) -> None:
        """Seeds for the next reset, one per env (``seed(s)`` gives s, s+1, ...)."""
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs")
        self._seeds = [int(s) for s in seeds]

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        begun = [env._begin_step(a) for env, a in zip(self.envs, self._actions)]
        kind = begun[0][0]
        values = np.stack([value for _, value, _ in begun])
        steps = np.array([0 if frozen else n for (_, _, n), frozen in zip(begun, self._frozen)])
        obs = np.stack([env._obs for env in self.envs])
        alive = np.ones(self.num_envs, dtype=bool)
        for t in range(int(steps.max())):
            rows = np.flatnonzero(alive & (t < steps))
            if rows.size == 0:
                break
            rngs = [self.envs[r].np_random for r in rows]
            actions = mixture_actions(self.skills, obs[rows], kind, values[rows], rngs,
                                      self.envs[0].discrete_mixture)
            for row, action in zip(rows, actions):
                if self.envs[row]._advance(action):
                    alive[row] = False
                obs[row] = self.envs[row]._obs
        out_obs, rewards, dones, infos = [], [], [], []
        for env, frozen in zip(self.envs, self._frozen):
            if frozen:
                out_obs.append(env._meta_obs())
                rewards.append(0.0)
                dones.append(True)
                infos.append({"base_steps": 0, "frozen": True})
                continue
            meta_obs, reward, terminated, truncated, info = env._finish_step()
            done = terminated or truncated
            if done:
                info["terminal_observation"] = meta_obs
                info["TimeLimit.truncated"] = truncated and not terminated
            out_obs.append(meta_obs)
            rewards.append(reward)
            dones.append(done)
            infos.append(info)
        finished = [i for i, done in enumerate(dones) if done and not self._frozen[i]]
        if not self.auto_reset:
            self._frozen[finished] = True
        elif finished:
            for i, (meta_obs, info) in zip(finished, self._reset_group(finished, [None] * len(finished))):
                out_obs[i] = meta_obs
                self.reset_infos[i] = info
        return np.stack(out_obs), np.asarray(rewards, np.float32), np.asarray(dones), infos

    # -- the rest of SB3's VecEnv interface ----------------------------------------------------

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _targets(self, indices) -> list[SkillMetaEnv]:
        return [self.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(env, attr_name) for env in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for env in self._targets(indices):
            setattr(env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        return [getattr(env, method_name)(*method_args, **method_kwargs)
                for env in self._targets(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._targets(indices)]
