"""The skill-discovery hook on SB3's replay sampling: discriminator updates, relabelling, rewards.

SB3's SAC ``train()`` stays untouched; every batch it samples passes through
:class:`SkillObjective`, which (1) updates the discriminator on the batch's own latents,
(2) relabels a share of the batch with fresh latents from ``p_z`` (hindsight relabelling: the
dynamics do not depend on z) and (3) recomputes the intrinsic reward from the discriminator as it
stands when the batch is sampled (stored rewards would go stale as q_φ learns).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from skilllib.latents import sample_latents
from skilllib.train.discriminator import Discriminator, soft_cross_entropy
from skilllib.train.rewards import REWARDS

__all__ = ["SkillObjective", "SkillReplayBuffer"]

BatchHook = Callable[[ReplayBufferSamples], ReplayBufferSamples]


class SkillReplayBuffer(ReplayBuffer):
    """SB3's replay buffer whose sampled batches pass through ``batch_hook`` when one is set."""

    batch_hook: BatchHook | None = None

    def sample_raw(self, batch_size: int, env=None) -> ReplayBufferSamples:
        """A batch exactly as stored, without the hook."""
        return super().sample(batch_size, env=env)

    def sample(self, batch_size: int, env=None) -> ReplayBufferSamples:
        batch = super().sample(batch_size, env=env)
        return batch if self.batch_hook is None else self.batch_hook(batch)


class SkillObjective:
    """Discriminator, relabelling and reward for skill-conditioned observations ``concat(s, z)``.

    Metrics are averaged by the ``record`` callable (SB3's ``logger.record_mean``) under
    ``train/discriminator_*`` and ``train/intrinsic_reward``.
    """

    def __init__(
        self,
        discriminator: Discriminator,
        buffer: SkillReplayBuffer,
        n_skills: int,
        p_transition: float,
        mixes: tuple[float, ...],
        alpha: float = 1.0,
        reward: str = "kl",
        relabel_fraction: float = 0.5,
        disc_updates: int = 1,
        disc_lr: float = 5e-4,
        primitive_only: bool = False,
        seed: int = 0,
        record: Callable[[str, float], None] | None = None,
    ):
        self.discriminator = discriminator
        # fused Adam: the unfused step costs more than the discriminator's forward and backward
        self.optimizer = torch.optim.Adam(discriminator.parameters(), lr=disc_lr, fused=True)
        self.buffer = buffer
        self.n_skills = int(n_skills)
        self.obs_dim = discriminator.obs_dim
        self.p_transition = float(p_transition)
        self.mixes = tuple(mixes)
        self.alpha = float(alpha)
        self.reward_fn = REWARDS[reward]
        self.relabel_fraction = float(relabel_fraction)
        self.disc_updates = int(disc_updates)
        self.primitive_only = bool(primitive_only)
        self.rng = np.random.default_rng([int(seed), 0x0B1])
        self.record = record or (lambda key, value: None)

    def split(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``concat(s, z)`` -> ``(s, z)``."""
        return obs[:, : self.obs_dim], obs[:, self.obs_dim :]

    def update_discriminator(
        self, batch: ReplayBufferSamples, log_q: torch.Tensor | None = None
    ) -> dict[str, float]:
        """One gradient step of the soft-label cross-entropy on ``(s', z)`` as collected.

        ``log_q`` may pass the discriminator's output on the batch's ``s'``, already computed.
        """
        state, z = self.split(batch.next_observations)
        if log_q is None:
            log_q = self.discriminator(state)
        if self.primitive_only:
            keep = z.max(dim=1).values > 0.999
            if not bool(keep.any()):
                return {}
            log_q, z = log_q[keep], z[keep]
        loss = soft_cross_entropy(log_q, z)
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        metrics = {"train/discriminator_loss": float(loss.item())}
        with torch.no_grad():
            primitive = z.max(dim=1).values > 0.999
            if bool(primitive.any()):
                hits = log_q[primitive].argmax(1) == z[primitive].argmax(1)
                metrics["train/discriminator_accuracy"] = float(hits.float().mean().item())
        return metrics

    def relabel(self, batch: ReplayBufferSamples) -> ReplayBufferSamples:
        """Replace the latent of a ``relabel_fraction`` share of the rows by a draw from p_z."""
        rows = np.flatnonzero(self.rng.random(len(batch.observations)) < self.relabel_fraction)
        if rows.size == 0:
            return batch
        z = torch.as_tensor(
            sample_latents(self.rng, rows.size, self.n_skills, self.p_transition, self.mixes),
            device=batch.observations.device,
        )
        idx = torch.as_tensor(rows, device=batch.observations.device)
        obs, next_obs = batch.observations.clone(), batch.next_observations.clone()
        obs[idx, self.obs_dim :] = z
        next_obs[idx, self.obs_dim :] = z
        return batch._replace(observations=obs, next_observations=next_obs)

    def __call__(self, batch: ReplayBufferSamples) -> ReplayBufferSamples:
        state, _ = self.split(batch.next_observations)
        # one forward serves the first update and the reward: relabelling changes z, not s'
        log_q = self.discriminator(state)
        for update in range(self.disc_updates):
            metrics = (
                self.update_discriminator(batch, log_q)
                if update == 0
                else self.update_discriminator(self.buffer.sample_raw(len(batch.observations)))
            )
            for key, value in metrics.items():
                self.record(key, value)
        batch = self.relabel(batch)
        _, z = self.split(batch.next_observations)
        reward = self.reward_fn(log_q.detach(), z, self.alpha).reshape(-1, 1)
        self.record("train/intrinsic_reward", float(reward.mean().item()))
        return batch._replace(rewards=reward)
