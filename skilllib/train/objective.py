"""The skill-discovery hook on SB3's replay sampling: discriminator updates, relabelling, rewards.

Every batch the SAC update samples passes through :class:`SkillObjective`, which (1) relabels a
share of the batch with fresh latents from ``p_z`` (hindsight relabelling: the dynamics do not
depend on z), on the sampled numpy rows before they become tensors, (2) updates the
discriminator on the latents the batch was collected with (never relabelled ones) and (3)
recomputes the intrinsic reward from the discriminator as it stands when the batch is sampled
(stored rewards would go stale as q_φ learns), with the relabelled latents. The
discriminator's forward on the batch's next states serves both its update and the reward
(relabelling changes z, not s'); its gradient is written out (:mod:`skilllib.train.fast.passes`)
unless ``fast`` is False (autograd and ``torch.optim.Adam``, the reference path).
With ``input_noise`` that forward sees the normalised states plus Gaussian noise (training
only: the module itself, what export traces, never adds it), its std scaled by
``noise_scale()`` where one is given (the trainer's linear ramp over training). With
``mixup`` c the discriminator learns from convex combinations ``λ s'_a + (1 - λ) s'_b`` of the
batch's rows labelled ``λ z_a + (1 - λ) z_b``, ``λ ~ Beta(c, c)`` (mixup, Zhang et al. 2018; its metrics stay those
of the rows as sampled): the posterior between two skills' states is their mix, what a
transitional latent is paid for (a stated deviation from the paper). With ``still_below`` a
transition whose discriminator input changes by less than that in every dim (s -> s',
normalised) carries no skill: the discriminator's target there is the uniform posterior and the
reward is that of a uniform posterior, so holding still pays what an uninformative state pays,
less ``still_penalty`` (a stated deviation from the paper, against static skills); with
``still_steps`` k the change is measured over k transitions of the same episode (s_{t-k+1} ->
s'), for envs whose states change little in one step.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from skilllib.errors import InvalidInputError
from skilllib.latents import LatentTable, validate_mixes
from skilllib.train.autograd import graph_free
from skilllib.train.buffer import SkillReplayBuffer
from skilllib.train.config import check_discriminator_settings
from skilllib.train.discriminator import Discriminator, soft_cross_entropy
from skilllib.train.metrics import MetricSums
from skilllib.train.rewards import REWARDS

__all__ = ["SkillObjective"]


def _discriminator_metrics(log_q: torch.Tensor, logits: torch.Tensor, z: torch.Tensor
                           ) -> dict[str, torch.Tensor]:
    """Per step, from (K, B, N) stacks: the soft-label cross-entropy and the accuracy on the
    one-hot rows (a step without any counts as 0; with batch 256 and p_transition 0.5 that has
    probability 2^-256). A row counts as one-hot when an entry exceeds 0.999 (no other entry can
    then), so the latent's entry at the predicted primitive exceeds 0.999 exactly on the one-hot
    rows predicted right."""
    loss = (z * log_q).sum(dim=(1, 2)) / -z.shape[1]
    hits = (z.gather(2, logits.argmax(dim=2, keepdim=True)) > 0.999).sum(dim=(1, 2))
    primitives = (z.max(dim=2).values > 0.999).sum(dim=1)
    return {"train/discriminator_loss": loss,
            "train/discriminator_accuracy": hits / primitives.clamp(min=1)}


def _reward_metrics(reward: torch.Tensor) -> dict[str, torch.Tensor]:
    """The mean intrinsic reward per step, from a (K, B, 1) stack."""
    return {"train/intrinsic_reward": reward.mean(dim=(1, 2))}


def _still_metrics(still: torch.Tensor) -> dict[str, torch.Tensor]:
    """The share of each step's batch whose transition is still, from a (K, B) stack."""
    return {"train/still_share": still.float().mean(dim=1)}


class SkillObjective:
    """Discriminator, relabelling and reward for skill-conditioned observations ``concat(s, z)``.

    Metrics (``train/discriminator_loss``, ``train/discriminator_accuracy`` on the collected
    one-hot rows, ``train/intrinsic_reward``) are summed as tensors: ``totals`` over all of
    training, ``flush_metrics()`` the means since its last call (the SAC update records them
    when SB3 dumps its logs).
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
        fit_normalisation: bool = False,
        reward_shift: float = 0.0,
        input_noise: float = 0.0,
        noise_scale: Callable[[], float] | None = None,
        reward_scale: float = 1.0,
        mixup: float = 0.0,
        still_below: float = 0.0,
        still_penalty: float = 0.0,
        still_steps: int = 1,
        fast: bool = True,
    ):
        self.discriminator = discriminator
        # hand-written gradient and fused Adam step, or autograd and torch.optim (the reference)
        self.fast = bool(fast)
        # normalise the discriminator's input by the states collected before learning starts
        self.fit_normalisation = bool(fit_normalisation)
        self.reward_shift = float(reward_shift)
        self.reward_scale = float(reward_scale)
        check_discriminator_settings(input_noise, mixup, primitive_only, still_below,
                                     still_penalty, still_steps, disc_updates,
                                     {"noise": "input_noise", "still": "still_below",
                                      "updates": "disc_updates"})
        # Gaussian noise on the discriminator's normalised input, in training only
        self.input_noise = float(input_noise)
        # a factor in [0, 1] on that std, asked at each forward (None: 1)
        self.noise_scale = noise_scale
        # mixup's Beta concentration (0: off)
        self.mixup = float(mixup)
        # a transition that moves the discriminator's input less than this in every dim is still
        self.still_below = float(still_below)
        # still over this many transitions: s' against the state steps - 1 before s
        self.still_steps = int(still_steps)
        # a still transition's log-posterior: the uniform one's, lowered by still_penalty
        self.still_penalty = float(still_penalty)
        self.optimizer = torch.optim.Adam(discriminator.parameters(), lr=disc_lr,
                                          fused=self.fast)
        self._step = self._layers = None
        if self.fast:  # the fast modules only for the fast path
            from skilllib.train.fast.adam import FusedAdamStep
            from skilllib.train.fast.passes import linears

            self._step, self._layers = FusedAdamStep(self.optimizer), linears(discriminator.net)
        self.buffer = buffer
        self.n_skills = int(n_skills)
        self.obs_dim = discriminator.obs_dim
        self.p_transition = float(p_transition)
        self.mixes = validate_mixes(mixes)
        if self.n_skills < 2 or not 0.0 <= self.p_transition <= 1.0:
            raise InvalidInputError(f"n_skills={n_skills!r} must be >= 2 and p_transition="
                                    f"{p_transition!r} lie in [0, 1]")
        self._latents = LatentTable(self.n_skills, self.p_transition, self.mixes)
        self.alpha = float(alpha)
        self.reward_fn = REWARDS[reward]
        self._log_n = math.log(self.n_skills)
        self.relabel_fraction = float(relabel_fraction)
        self.disc_updates = int(disc_updates)
        self.primitive_only = bool(primitive_only)
        self.rng = np.random.default_rng([int(seed), 0x0B1])
        self.totals = MetricSums()
        self.window = MetricSums()

    def _add(self, key: str, value: torch.Tensor) -> None:
        self.totals.add(key, value)
        self.window.add(key, value)

    def _defer(self, reduce, *tensors: torch.Tensor) -> None:
        self.totals.defer(reduce, *tensors)
        self.window.defer(reduce, *tensors)

    def flush_metrics(self) -> dict[str, float]:
        """Means of the metrics since the last call (then forgotten; ``totals`` keeps them)."""
        means = self.window.means()
        self.window.clear()
        return means

    def split(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``concat(s, z)`` -> ``(s, z)``."""
        return obs[:, : self.obs_dim], obs[:, self.obs_dim :]

    def relabel(self, obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Redraw the latent of a ``relabel_fraction`` share of the rows from p_z, in place and
        the same in ``obs`` and ``next_obs``; returns the latents as collected (a copy)."""
        collected = next_obs[:, self.obs_dim :].copy()
        rows = np.flatnonzero(self.rng.random(len(obs)) < self.relabel_fraction)
        if rows.size:
            z = self._latents.draw(self.rng, rows.size)
            obs[rows, self.obs_dim :] = z
            next_obs[rows, self.obs_dim :] = z
        return collected

    def _fit_normalisation(self) -> None:
        """Mean and std of every state in the buffer (its first gradient step: the warmup's)."""
        filled = self.buffer.buffer_size if self.buffer.full else self.buffer.pos
        states = self.buffer.next_observations[:filled, :, : self.obs_dim].reshape(-1,
                                                                                   self.obs_dim)
        dims = self.discriminator.input_dims.numpy()
        values = states[:, dims].astype(np.float64)
        self.discriminator.set_normalisation(values.mean(axis=0),
                                             np.maximum(values.std(axis=0), 1e-3))

    def _forward(self, state: torch.Tensor, features: torch.Tensor | None = None):
        """Log-posterior, logits and layer inputs on ``state`` (its ``features`` if given)."""
        x = self.discriminator.features(state) if features is None else features
        if self.input_noise:
            # drawn from the objective's generator, which checkpoints keep (exact resume)
            noise = self.rng.standard_normal(tuple(x.shape), dtype=np.float32)
            scale = 1.0 if self.noise_scale is None else float(self.noise_scale())
            x = x + torch.from_numpy(noise).mul_(self.input_noise * scale)
        if self.fast:
            from skilllib.train.fast.passes import linear_stack_forward

            logits, inputs = linear_stack_forward(self._layers, x, relu_last=False)
        else:  # the module's own forward: autograd computes the update's gradient
            logits, inputs = self.discriminator.net(x), [x]
        return torch.log_softmax(logits, dim=-1), logits, inputs

    def still(self, prev_state: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """(B,) True where s -> s' moves the discriminator's (normalised) input by less than
        ``still_below`` in every dim; all False when ``still_below`` is 0."""
        if not self.still_below:
            return torch.zeros(len(state), dtype=torch.bool)
        return self._still(prev_state, self.discriminator.features(state))

    def _still(self, prev_state: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """:meth:`still` with the discriminator's ``features`` of s' already computed."""
        change = features - self.discriminator.features(prev_state)
        return change.abs_().amax(dim=1) < self.still_below

    def _batch_still(self, batch: ReplayBufferSamples, features: torch.Tensor,
                     earlier: tuple[np.ndarray, np.ndarray] | None) -> torch.Tensor | None:
        """The still rows of a sampled batch (None when the option is off): s -> s', or over
        ``still_steps`` transitions from ``earlier`` (a window that leaves the episode is not
        still)."""
        if not self.still_below:
            return None
        if earlier is None:
            if self.still_steps > 1:
                raise InvalidInputError(f"still_steps {self.still_steps} needs the earlier states of "
                                        f"the batch's rows (SkillReplayBuffer.earlier_states)")
            return self._still(self.split(batch.observations)[0], features)
        states, valid = earlier
        still = self._still(torch.from_numpy(states[:, : self.obs_dim]), features)
        return still & torch.from_numpy(valid)

    def _targets(self, z: torch.Tensor, still: torch.Tensor | None) -> torch.Tensor:
        """The discriminator's soft labels: ``z``, and the uniform posterior on still rows."""
        if still is None:
            return z
        return torch.where(still[:, None], 1.0 / self.n_skills, z)

    def mix(self, state: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mixup's rows: ``λ s_a + (1 - λ) s_b`` and ``λ z_a + (1 - λ) z_b`` for every row a and
        b = π(a), π a random permutation of the batch, ``λ ~ Beta(mixup, mixup)`` per row. The
        discriminator's input map is affine (chosen dims, shift, scale), so mixing raw states
        mixes what it sees."""
        rows = len(z)
        lam = torch.from_numpy(self.rng.beta(self.mixup, self.mixup, size=(rows, 1))
                               .astype(np.float32))
        other = torch.from_numpy(self.rng.permutation(rows))
        return torch.lerp(state[other], state, lam), torch.lerp(z[other], z, lam)

    @graph_free
    def update_discriminator(self, state: torch.Tensor, z: torch.Tensor, forward=None) -> None:
        """One Adam step of the soft-label cross-entropy ``-E[Σ z log q(ω|s')]`` on ``(s', z)``
        (with ``mixup``, on :meth:`mix`'s rows of them; the metrics are of ``(s', z)``).

        ``forward`` may pass :meth:`_forward`'s output on ``state``, already computed.
        """
        log_q, logits, inputs = self._forward(state) if forward is None else forward
        if self.primitive_only:
            primitive = z.max(dim=1).values > 0.999
            if not bool(primitive.any()):
                return
            log_q, logits, z = log_q[primitive], logits[primitive], z[primitive]
            inputs = [h[primitive] for h in inputs]
            # the kept rows change in number from batch to batch: metrics now, not deferred
            for key, value in _discriminator_metrics(log_q[None], logits[None],
                                                     z[None]).items():
                self._add(key, value[0])
        else:
            self._defer(_discriminator_metrics, log_q, logits, z)
        if self.mixup:
            state, z = self.mix(state, z)
            log_q, logits, inputs = self._forward(state)
        if not self.fast:
            with torch.enable_grad():
                loss = soft_cross_entropy(
                    torch.log_softmax(self.discriminator.net(inputs[0]), dim=-1), z)
                self.optimizer.zero_grad()
                loss.backward()
            self.optimizer.step()
            return
        from skilllib.train.fast.passes import linear_stack_backward

        rows = len(z)
        # d/dlogits of -Σ z log softmax(logits) is softmax·Σz - z, and Σz = 1 (latents
        # lie on the simplex), per row / rows
        grad = torch.sub(log_q.exp(), z).div_(rows)
        self._step.step(linear_stack_backward(self._layers, inputs, logits, grad,
                                              relu_last=False, out=self._step.grads)[0])

    @graph_free
    def __call__(self, batch: ReplayBufferSamples, collected: np.ndarray,
                 earlier: tuple[np.ndarray, np.ndarray] | None = None) -> ReplayBufferSamples:
        """The batch (already relabelled by :meth:`relabel`) with its intrinsic reward; the
        discriminator learns from the ``collected`` latents."""
        state, z = self.split(batch.next_observations)
        if self.fit_normalisation and not bool(self.discriminator.normalised):
            self._fit_normalisation()
        # one forward serves the still test, the first update and the reward: relabelling
        # changes z, not s'
        features = self.discriminator.features(state)
        still = self._batch_still(batch, features, earlier)
        forward = self._forward(state, features)
        self.update_discriminator(state, self._targets(torch.from_numpy(collected), still),
                                  forward)
        for _ in range(self.disc_updates - 1):
            extra = self.buffer.sample_raw(len(batch.observations))
            extra_state, extra_z = self.split(extra.next_observations)
            self.update_discriminator(extra_state, self._targets(extra_z, self._batch_still(
                extra, self.discriminator.features(extra_state), None)))
        log_q = forward[0]
        if still is not None:
            # a still transition tells nothing of the skill: a uniform posterior's reward, less
            # the penalty (a still primitive is paid -still_penalty)
            log_q = torch.where(still[:, None], -self._log_n - self.still_penalty, log_q)
            self._defer(_still_metrics, still)
        reward = self.reward_fn(log_q, z, self.alpha).reshape(-1, 1)
        if self.reward_scale != 1.0:
            reward.mul_(self.reward_scale)
        if self.reward_shift:
            reward.add_(self.reward_shift)
        self._defer(_reward_metrics, reward)
        return batch._replace(rewards=reward)

    def apply(self, batch: ReplayBufferSamples) -> ReplayBufferSamples:
        """The whole hook on a tensor batch (relabel, update, reward), for use outside a buffer."""
        obs, next_obs = batch.observations.numpy().copy(), batch.next_observations.numpy().copy()
        collected = self.relabel(obs, next_obs)
        batch = batch._replace(observations=torch.from_numpy(obs),
                               next_observations=torch.from_numpy(next_obs))
        return self(batch, collected)
