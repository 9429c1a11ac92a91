"""The skill-discovery hook on SB3's replay sampling: discriminator updates, relabelling, rewards.

Every batch the SAC update samples passes through :class:`SkillObjective`, which (1) updates the
discriminator on the batch's own latents, (2) relabels a share of the batch with fresh latents
from ``p_z`` (hindsight relabelling: the dynamics do not depend on z) and (3) recomputes the
intrinsic reward from the discriminator as it stands when the batch is sampled (stored rewards
would go stale as q_φ learns). The discriminator's forward on the batch's next states serves
both its update and the reward (relabelling changes z, not s'); its gradient is written out
(:mod:`skilllib.train.grads`), no autograd graph.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from skilllib.latents import sample_latents
from skilllib.train.discriminator import Discriminator
from skilllib.train.grads import linear_stack_backward, linear_stack_forward, linears
from skilllib.train.metrics import MetricSums
from skilllib.train.optim import FusedAdamStep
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

    Metrics (``train/discriminator_loss``, ``train/discriminator_accuracy`` on one-hot rows,
    ``train/intrinsic_reward``) are summed as tensors: ``totals`` over all of training,
    ``flush_metrics()`` the means since its last call (the SAC update logs them once per
    ``train()`` call).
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
    ):
        self.discriminator = discriminator
        self.optimizer = torch.optim.Adam(discriminator.parameters(), lr=disc_lr, fused=True)
        self._step = FusedAdamStep(self.optimizer)
        self._layers = linears(discriminator.net)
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
        self.totals = MetricSums()
        self.window = MetricSums()

    def _add(self, key: str, value: torch.Tensor) -> None:
        self.totals.add(key, value)
        self.window.add(key, value)

    def flush_metrics(self) -> dict[str, float]:
        """Means of the metrics since the last call (then forgotten; ``totals`` keeps them)."""
        means = self.window.means()
        self.window.clear()
        return means

    def split(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``concat(s, z)`` -> ``(s, z)``."""
        return obs[:, : self.obs_dim], obs[:, self.obs_dim :]

    def _forward(self, state: torch.Tensor):
        logits, inputs = linear_stack_forward(self._layers, self.discriminator.features(state),
                                              relu_last=False)
        return torch.log_softmax(logits, dim=-1), logits, inputs

    def update_discriminator(self, state: torch.Tensor, z: torch.Tensor, forward=None) -> None:
        """One Adam step of the soft-label cross-entropy ``-E[Σ z log q(ω|s')]`` on ``(s', z)``.

        ``forward`` may pass :meth:`_forward`'s output on ``state``, already computed.
        """
        log_q, logits, inputs = self._forward(state) if forward is None else forward
        primitive = z.max(dim=1).values > 0.999
        if self.primitive_only:
            if not bool(primitive.any()):
                return
            log_q, logits, z = log_q[primitive], logits[primitive], z[primitive]
            inputs = [h[primitive] for h in inputs]
            primitive = primitive[primitive]
        with torch.no_grad():
            rows = len(z)
            self._add("train/discriminator_loss", -(z * log_q).sum(dim=1).mean())
            if bool(primitive.any()):
                hits = log_q[primitive].argmax(dim=1) == z[primitive].argmax(dim=1)
                self._add("train/discriminator_accuracy", hits.float().mean())
            # d/dlogits of -Σ z log softmax(logits) is softmax·Σz - z (Σz = 1), per row / rows
            grad = (log_q.exp() * z.sum(dim=1, keepdim=True) - z) / rows
            linear_stack_backward(self._layers, inputs, logits, grad, relu_last=False)
            self._step.step()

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
        state, z = self.split(batch.next_observations)
        # one forward serves the first update and the reward: relabelling changes z, not s'
        forward = self._forward(state)
        self.update_discriminator(state, z, forward)
        for _ in range(self.disc_updates - 1):
            extra = self.buffer.sample_raw(len(batch.observations))
            self.update_discriminator(*self.split(extra.next_observations))
        batch = self.relabel(batch)
        with torch.no_grad():
            reward = self.reward_fn(forward[0], self.split(batch.next_observations)[1],
                                    self.alpha).reshape(-1, 1)
            self._add("train/intrinsic_reward", reward.mean())
        return batch._replace(rewards=reward)
