"""The SAC algorithms the skill trainer runs on Box action spaces, and what both paths share.

:class:`ReferenceSAC` is stable-baselines3's own ``SAC`` (its update, autograd, ``torch.optim``)
with the two additions the skill trainer needs: :class:`DeterministicRows` and the skill
objective's metrics logged at each dump. Its fast twin, the same update written out by hand, is
:class:`skilllib.train.fast.sac.FastSAC`; ``SkillConfig.sac_impl`` chooses between them.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3 import SAC

from skilllib.train.metrics import LogAtDump

__all__ = ["DeterministicRows", "ReferenceSAC"]


class DeterministicRows:
    """Mixin for an SB3 off-policy algorithm: once learning starts, the first
    ``deterministic_envs`` of its vector envs act with the policy's deterministic action (the
    squashed Gaussian's mean, a discrete policy's most likely action) and the others sample.

    SAC learns off-policy from both. The replay buffer (so the discriminator and the still
    test) then also holds what a skill does when it is run, as evaluation runs it: a large
    entropy coefficient's samples can hide that a skill's mean action holds a pose still (its
    sampled actions keep the joints moving). No random numbers are drawn for it: every env's
    action is sampled as without it, then the first rows are replaced. The class's
    ``_sample_action`` passes its result through :meth:`_deterministic_rows`.
    """

    deterministic_envs: int = 0

    def _deterministic_rows(self, action: np.ndarray, buffer_action: np.ndarray,
                            learning_starts: int) -> tuple[np.ndarray, np.ndarray]:
        rows = min(int(self.deterministic_envs), len(action))
        if not rows or self.num_timesteps < learning_starts:
            return action, buffer_action
        chosen, _ = self.policy.predict(self._last_obs[:rows], deterministic=True)
        action, buffer_action = np.array(action), np.array(buffer_action)  # copies
        action[:rows] = chosen
        if isinstance(self.action_space, spaces.Box):
            buffer_action[:rows] = self.policy.scale_action(chosen)
        else:
            buffer_action[:rows] = chosen
        return action, buffer_action


class ReferenceSAC(DeterministicRows, LogAtDump, SAC):
    """``stable_baselines3.SAC`` unchanged but for :class:`DeterministicRows` and the replay
    hook's metrics logged at each dump (:class:`~skilllib.train.metrics.LogAtDump`)."""

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1
                       ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's, then the deterministic rows."""
        return self._deterministic_rows(*super()._sample_action(learning_starts, action_noise,
                                                                n_envs), learning_starts)
