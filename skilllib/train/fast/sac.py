"""A faster SAC update in stable-baselines3's structure: the same mathematics, fewer operations.

:class:`FastSAC` subclasses ``stable_baselines3.SAC`` and overrides ``train()`` only, so
``learn()``, callbacks, the logger, TensorBoard, the replay buffer and the progress bar stay
SB3's. On the small networks of this project every torch call costs more in dispatch than in
arithmetic, and an autograd backward node more again, so the update is written to make few
calls:

- the twin critics are one :class:`~skilllib.train.fast.critic.StackedCritic` (each layer's
  weights stacked, one batched matmul per layer for both Q-networks), the online pair and
  the target pair alike;
- the actor runs once on ``[obs; next_obs]``; its squashed Gaussian is sampled and scored in a
  few fused operations, without ``torch.distributions`` objects, drawing the same normal noise
  in the same order as SB3;
- the gradients of actor, critics and entropy coefficient are written out
  (:mod:`skilllib.train.fast.passes`): no autograd graph is built, and the actor loss reads the
  critics without computing critic gradients that SB3 would throw away, and only their
  gradient with respect to the action;
- every tensor the update reads is bound once (:class:`skilllib.train.fast.passes.BoundLinear`,
  transposed views included): a module attribute read or a ``.t()`` costs a dispatch each time;
- fused Adam steps without ``torch.optim``'s per-call overhead
  (:class:`skilllib.train.fast.adam.FusedAdamStep`: one kernel on one flat buffer per optimiser),
  one ``lerp_`` on the flat target pair for the target update, and the losses computed later
  from each step's tensors, many steps at once (:meth:`skilllib.train.metrics.MetricSums.defer`),
  and recorded as means when SB3 dumps its logs (:class:`skilllib.train.metrics.LogAtDump`);
- collection: the warmup's uniform actions in one draw from the action space's generator
  (gymnasium's ``Box.sample`` costs ~0.1 ms a call, SB3 calls it once per env); the policy's
  ``predict`` takes the vector env's float32 batch without copies and samples with the same
  fused sampler under ``torch.inference_mode``; the mode switches SB3 makes around every
  collection step only set flags (no batch norm or dropout here).

The update is SB3's SAC, step for step: tests/test_sac.py starts both from the same weights,
batch and seeds and compares every parameter after gradient steps.

A replay buffer whose batches pass through a skill objective (``batch_hook`` with
``flush_metrics``) has its metrics logged at each dump too.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
from stable_baselines3.sac.policies import SACPolicy

from skilllib.train.fast.actor import (
    ActorPass,
    actor_layers,
    mean_log_std,
    sample_fast,
    sample_squashed,
)
from skilllib.train.fast.critic import StackedCritic
from skilllib.train.fast.glue import (
    begin_train,
    bind_critic_pair,
    check_flat,
    fused_steps,
    is_flat_batch,
    set_training_mode_fast,
    uniform_box,
    warmup_actions,
)
from skilllib.train.fast.passes import BoundLinear, stacked_backward, stacked_forward
from skilllib.train.metrics import LogAtDump
from skilllib.train.sac import DeterministicRows

__all__ = ["FastSAC", "FastSACPolicy"]


class FastSACPolicy(SACPolicy):
    """SB3's ``SACPolicy`` with a :class:`StackedCritic` and a fused action sampler."""

    def set_training_mode(self, mode: bool) -> None:
        set_training_mode_fast(self, mode, super().set_training_mode)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None
                    ) -> StackedCritic:
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return StackedCritic(**kwargs).to(self.device)

    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        with torch.inference_mode():
            if deterministic:
                return torch.tanh(mean_log_std(self.actor, observation)[0])
            return sample_squashed(self.actor, observation)[0]

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """SB3's ``predict``; a float32 batch (B, obs_dim), what collection passes, goes
        through without conversions."""
        if not is_flat_batch(observation, self.observation_space):
            return super().predict(observation, state, episode_start, deterministic)
        obs = torch.from_numpy(observation)
        if deterministic or not isinstance(self.actor.features_extractor, FlattenExtractor):
            actions = self._predict(obs, deterministic).numpy()
        else:
            actions = self.sample_squashed_batch(observation)
        return self.unscale_action(actions), state

    def bound_actor(self) -> tuple[list[BoundLinear], tuple[BoundLinear, BoundLinear]]:
        """The actor's layers, bound once (:func:`actor_layers`), for collection and update."""
        if getattr(self, "_bound_actor", None) is None:
            self._bound_actor = actor_layers(self.actor)
        return self._bound_actor

    def sample_squashed_batch(self, observation: np.ndarray) -> np.ndarray:
        """Sampled actions in [-1, 1] (before scaling to the action space's bounds) for a float32
        batch of observations, with the fused sampler and a Flatten features extractor."""
        with torch.no_grad():
            return sample_fast(*self.bound_actor(), torch.from_numpy(observation)).numpy()


class FastSAC(DeterministicRows, LogAtDump, SAC):
    """``stable_baselines3.SAC`` with the update of this module (see its docstring).

    Everything but ``train()`` is SB3's. The optimisers are fused Adam; the critic and its
    target are :class:`StackedCritic`. Not supported: gSDE and n-step ``discounts`` other than a
    scalar gamma per row (both raise).
    """

    policy_aliases = {"MlpPolicy": FastSACPolicy}  # noqa: RUF012
    policy: FastSACPolicy
    #: a term added to the actor's loss (its gradient by hand), e.g.
    #: :class:`skilllib.train.smoothness.LatentSmoothness`; None: SB3's SAC loss alone
    actor_penalty = None

    def __init__(self, policy: str | type[FastSACPolicy] = "MlpPolicy", env=None,
                 **kwargs: Any):
        if kwargs.get("use_sde"):
            raise ValueError("FastSAC does not support gSDE (use_sde=True)")
        policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
        policy_kwargs.setdefault("optimizer_kwargs", {"fused": True})
        super().__init__(policy, env, policy_kwargs=policy_kwargs, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        check_flat(self)
        self._steps = fused_steps(self)
        self._bind()

    def _bind(self) -> None:
        """Bind the tensors the update reads once: attribute reads of modules and parameter lists
        and the transposed views cost more per call than the arithmetic they lead to. Runs after
        :func:`fused_steps`, which moves the parameters into flat buffers."""
        bind_critic_pair(self)
        self._actor_layers = self.policy.bound_actor()
        obs_dim = int(self.observation_space.shape[0])
        # the actor loss needs dQ/d(action) only: the action columns of the first layer
        self._critic_action_t = [self._critic_t[0][:, :, obs_dim:], *self._critic_t[1:]]

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1
                       ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's, with one conversion where SB3 makes three: the policy's squashed sample is the
        buffer's action as it is (SB3 scales it to the action space's bounds, back to [-1, 1]
        for the buffer, and to the bounds again for the env); the warmup's uniform actions in
        one draw (:func:`warmup_actions`); the same random draws. Then the deterministic rows
        (:class:`DeterministicRows`)."""
        if action_noise is None and self.num_timesteps < learning_starts and uniform_box(
                self.action_space):
            buffer_action = self.policy.scale_action(warmup_actions(self.action_space, n_envs))
            action = self.policy.unscale_action(buffer_action)  # SB3's round trip, as SB3 does
        elif (self.num_timesteps < learning_starts or action_noise is not None
                or not is_flat_batch(self._last_obs, self.observation_space)):
            action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)
        else:
            buffer_action = self.policy.sample_squashed_batch(self._last_obs)
            action = self.policy.unscale_action(buffer_action)
        return self._deterministic_rows(action, buffer_action, learning_starts)

    def _critic_pass(self, layers, obs: torch.Tensor, actions: torch.Tensor):
        return stacked_forward(*layers, torch.cat([obs, actions], dim=1), self.critic.n_critics)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        begin_train(self)
        with torch.no_grad():  # one context for every step (the passes need no autograd)
            self._train_steps(gradient_steps, batch_size)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    def _train_steps(self, gradient_steps: int, batch_size: int) -> None:
        metrics = self.train_metrics
        steps, critic, target = self._steps, self._critic_layers, self._target_layers
        learn_ent = self.ent_coef_optimizer is not None
        for gradient_step in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            discounts = data.discounts if data.discounts is not None else self.gamma
            n = len(data.observations)
            # one actor pass for the sampled and the next states (the same actor parameters)
            actor = ActorPass(self._actor_layers, torch.cat([data.observations,
                                                              data.next_observations]))
            log_prob = actor.log_prob[:n].reshape(-1, 1)

            if learn_ent:
                ent_coef = torch.exp(self.log_ent_coef.detach())
                # d/d(log α) of SB3's -(log α · (log π + target)).mean()
                ent_grad = torch.sub(-self.target_entropy, log_prob.mean()).reshape(1)
                steps["ent_coef"].step([ent_grad])
            else:
                ent_coef = ent_grad = self.ent_coef_tensor

            next_q, _ = self._critic_pass(target, data.next_observations, actor.action[n:])
            next_q = torch.addcmul(next_q.min(dim=0).values, ent_coef,
                                   actor.log_prob[n:].reshape(-1, 1), value=-1.0)
            if isinstance(discounts, float):
                target_q = torch.addcmul(data.rewards, 1 - data.dones, next_q, value=discounts)
            else:
                target_q = data.rewards + (1 - data.dones) * discounts * next_q

            # SB3: 0.5 * sum over critics of mse(current_q, target_q); the gradient of
            # the mean over the batch is error / n
            current_q, inputs = self._critic_pass(critic, data.observations, data.actions)
            error = torch.sub(current_q, target_q).div_(n)
            steps["critic"].step(stacked_backward(*critic, inputs, error,
                                                  weights_t=self._critic_t,
                                                  out=steps["critic"].grads)[0])

            # the actor loss reads the critics as updated, without their gradients
            q_pi, inputs = self._critic_pass(critic, data.observations, actor.action[:n])
            min_q, which = q_pi.min(dim=0)
            grad_q = torch.zeros_like(q_pi).scatter_(0, which.unsqueeze(0), -1.0 / n)
            _, grad_action = stacked_backward(*critic, inputs, grad_q, weight_grads=False,
                                              input_grad=True,
                                              weights_t=self._critic_action_t)
            grads = actor.backward(n, grad_action, ent_coef / n, out=steps["actor"].grads)
            if self.actor_penalty is not None:
                self.actor_penalty.add_grads(self._actor_layers,
                                             self.actor_penalty.pairs(data.observations), grads)
            steps["actor"].step(grads)
            metrics.defer(_sac_metrics if learn_ent else _sac_metrics_fixed_ent,
                          ent_coef, ent_grad, error, log_prob, min_q)

            if gradient_step % self.target_update_interval == 0:
                self._target_flat.lerp_(self._online_flat, self.tau)


def _sac_metrics_fixed_ent(ent_coef, ent_grad, error, log_prob, min_q
                           ) -> dict[str, torch.Tensor]:
    """SB3's SAC losses per step from :meth:`FastSAC.train`'s tensors stacked over K steps:
    ``error`` (K, n_critics, B, 1) is (Q - target) / B, ``log_prob`` and ``min_q`` (K, B, 1)."""
    rows = error.shape[2]
    return {"train/ent_coef": ent_coef.reshape(-1),
            "train/critic_loss": 0.5 * (error * rows).square().mean(dim=(2, 3)).sum(dim=1),
            "train/actor_loss": (ent_coef.reshape(-1, 1, 1) * log_prob - min_q).mean(dim=(1, 2))}


def _sac_metrics(ent_coef, ent_grad, error, log_prob, min_q) -> dict[str, torch.Tensor]:
    """:func:`_sac_metrics_fixed_ent` and the entropy coefficient's loss, SB3's
    ``-(log α · (log π + target)).mean()`` = log α · ``ent_grad``."""
    return {"train/ent_coef_loss": torch.log(ent_coef).reshape(-1) * ent_grad.reshape(-1),
            **_sac_metrics_fixed_ent(ent_coef, ent_grad, error, log_prob, min_q)}
