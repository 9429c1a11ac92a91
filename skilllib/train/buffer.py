"""The replay buffer of skill training: SB3's, with a hook on every sampled batch.

The hook is the :class:`~skilllib.train.objective.SkillObjective`: it relabels the sampled rows
and recomputes their intrinsic reward before the SAC update sees them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from skilllib.errors import InvalidInputError

__all__ = ["SkillReplayBuffer"]


class SkillReplayBuffer(ReplayBuffer):
    """SB3's replay buffer whose sampled batches pass through ``batch_hook`` when one is set.

    The hook (a :class:`SkillObjective`) first relabels the sampled numpy rows in place
    (``relabel(obs, next_obs) -> collected z``), then gets the tensor batch and the collected
    latents (``hook(batch, collected)``). Sampling draws the same random numbers as SB3's.
    """

    batch_hook: Any = None  # a SkillObjective, or None: SB3's sampling unchanged

    def _indices(self, batch_size: int) -> np.ndarray:
        # BaseBuffer.sample's draw (this buffer never uses optimize_memory_usage)
        return np.random.randint(0, self.buffer_size if self.full else self.pos, size=batch_size)

    def sample_raw(self, batch_size: int, env=None) -> ReplayBufferSamples:
        """A batch exactly as stored, without the hook."""
        return super()._get_samples(self._indices(batch_size), env=env)

    def sample(self, batch_size: int, env=None) -> ReplayBufferSamples:
        if self.optimize_memory_usage:
            raise InvalidInputError("SkillReplayBuffer does not support optimize_memory_usage")
        return self._get_samples(self._indices(batch_size), env=env)

    def earlier_states(self, batch_inds: np.ndarray, env_indices: np.ndarray, steps: int,
                       env=None) -> tuple[np.ndarray, np.ndarray]:
        """The observations ``steps - 1`` transitions before the rows' own (s_{t-k+1} for
        ``steps`` k; k = 1 gives the rows' s), and whether each lies in the same episode as its
        row and is still in the buffer (not overwritten, not before the first row)."""
        back = int(steps) - 1
        oldest = self.pos if self.full else 0
        valid = (batch_inds - oldest) % self.buffer_size >= back
        # transitions t-1 .. t-k+1 must not end an episode
        window = (batch_inds[:, None] - np.arange(1, back + 1)) % self.buffer_size
        valid &= ~self.dones[window, env_indices[:, None]].any(axis=1)
        earlier = self.observations[(batch_inds - back) % self.buffer_size, env_indices, :]
        return self._normalize_obs(earlier, env), valid

    def _rows(self, array: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Rows ``rows`` of the (buffer_size * n_envs, ...) view of a buffer ``array``: the same
        values as indexing it by (batch index, env index), a fresh copy, and several times
        faster (one ``take`` of whole rows instead of fancy indexing over two axes)."""
        if not array.flags.c_contiguous:  # a reshape would copy the whole buffer
            return array[np.divmod(rows, self.n_envs)]
        return array.reshape(-1, *array.shape[2:]).take(rows, axis=0)

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> ReplayBufferSamples:
        if self.batch_hook is None:
            return super()._get_samples(batch_inds, env=env)
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        earlier = None
        if self.batch_hook.still_steps > 1:
            earlier = self.earlier_states(batch_inds, env_indices, self.batch_hook.still_steps,
                                          env)
        rows = batch_inds * self.n_envs + env_indices
        # copies (take): relabelling these rows leaves the buffer as it is
        obs = self._normalize_obs(self._rows(self.observations, rows), env)
        next_obs = self._normalize_obs(self._rows(self.next_observations, rows), env)
        collected = self.batch_hook.relabel(obs, next_obs)
        dones = self._rows(self.dones, rows) * (1 - self._rows(self.timeouts, rows))
        # every array here is a fresh copy: shared with torch, not copied again
        batch = ReplayBufferSamples(
            *(torch.from_numpy(a) for a in (
                obs, self._rows(self.actions, rows), next_obs, dones.reshape(-1, 1),
                self._rows(self.rewards, rows).reshape(-1, 1))), None)
        return self.batch_hook(batch, collected, earlier)
