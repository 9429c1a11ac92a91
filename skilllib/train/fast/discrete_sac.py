"""The fast update of the discrete SAC: :class:`FastDiscreteSAC`.

:class:`skilllib.train.discrete_sac.DiscreteSAC`'s mathematics, written as
:class:`skilllib.train.fast.sac.FastSAC`'s: stacked critics, hand-written gradients, fused Adam
steps on flat buffers, losses deferred. tests/test_sac.py checks a step against
``DiscreteSAC``'s and against a discrete SAC step written in the test with autograd.
"""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import from_numpy as torch_from_numpy

from skilllib.train.discrete_sac import DiscreteSAC, DiscreteSACPolicy
from skilllib.train.fast.critic import StackedCritic
from skilllib.train.fast.glue import (
    begin_train,
    bind_critic_pair,
    fused_steps,
    is_flat_batch,
    set_training_mode_fast,
)
from skilllib.train.fast.passes import (
    linear_stack_backward,
    linear_stack_forward,
    linears,
    stacked_backward,
    stacked_forward,
)

__all__ = ["FastDiscreteSAC", "FastDiscreteSACPolicy"]


class FastDiscreteSACPolicy(DiscreteSACPolicy):
    """:class:`DiscreteSACPolicy` with stacked twin critics."""

    def set_training_mode(self, mode: bool) -> None:
        set_training_mode_fast(self, mode, super().set_training_mode)

    def make_critic(self) -> StackedCritic:
        return self._make(StackedCritic, n_critics=self.n_critics)

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        with th.inference_mode():
            logits = self.actor.logits(observation)
            if deterministic:
                return logits.argmax(dim=-1)
            # inverse-CDF draw from the categorical: one uniform per row
            probs = th.softmax(logits, dim=-1)
            u = th.rand(len(probs), 1, dtype=probs.dtype)
            return (probs.cumsum(dim=-1) < u).sum(dim=-1).clamp(max=probs.shape[-1] - 1)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """``predict``; a float32 batch (B, obs_dim) goes through without conversions."""
        if not is_flat_batch(observation, self.observation_space):
            return super().predict(observation, state, episode_start, deterministic)
        return self._predict(torch_from_numpy(observation), deterministic).numpy(), state


class FastDiscreteSAC(DiscreteSAC):
    """:class:`DiscreteSAC` with the update written as :class:`skilllib.train.fast.sac.FastSAC`'s:
    stacked critics, hand-written gradients written into the fused Adam steps' flat buffers,
    one ``lerp_`` for the flat target pair, tensors bound once, losses deferred and logged when
    SB3 dumps its logs. The same mathematics and the same logged losses (tests/test_sac.py)."""

    policy_aliases = {"MlpPolicy": FastDiscreteSACPolicy}  # noqa: RUF012
    policy: FastDiscreteSACPolicy

    def __init__(self, policy="MlpPolicy", env=None, **kwargs: Any):
        policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
        policy_kwargs.setdefault("optimizer_kwargs", {"fused": True})
        super().__init__(policy, env, policy_kwargs=policy_kwargs, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        if not isinstance(self.actor.features_extractor, FlattenExtractor):
            raise TypeError("FastDiscreteSAC needs SB3's FlattenExtractor")
        self._steps = fused_steps(self)  # moves the parameters into flat buffers: bind after
        self._actor_layers = linears(self.actor.logits_net)
        bind_critic_pair(self)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        begin_train(self)
        metrics = self.train_metrics
        steps, n_critics = self._steps, self.critic.n_critics
        critic, target, layers = self._critic_layers, self._target_layers, self._actor_layers
        learn_ent = self.ent_coef_optimizer is not None
        with th.no_grad():
            for gradient_step in range(gradient_steps):
                data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
                discounts = data.discounts if data.discounts is not None else self.gamma
                n = len(data.observations)
                logits, inputs = linear_stack_forward(
                    layers, th.cat([data.observations, data.next_observations]),
                    relu_last=False)
                log_probs_all = th.log_softmax(logits, dim=-1)
                probs_all = log_probs_all.exp()
                probs, log_probs = probs_all[:n], log_probs_all[:n]
                entropy = -(probs * log_probs).sum(dim=1, keepdim=True)

                if learn_ent:
                    ent_coef = th.exp(self.log_ent_coef.detach())
                    # d/d(log α) of (log α · (H - target)).mean()
                    ent_grad = th.sub(entropy.mean(), self.target_entropy).reshape(1)
                    steps["ent_coef"].step([ent_grad])
                else:
                    ent_coef = ent_grad = self.ent_coef_tensor

                next_q = stacked_forward(*target, data.next_observations, n_critics)[0]
                next_q = next_q.min(dim=0).values
                next_probs, next_log_probs = probs_all[n:], log_probs_all[n:]
                next_v = (next_probs * (next_q - ent_coef * next_log_probs)).sum(dim=1,
                                                                                 keepdim=True)
                target_q = data.rewards + (1 - data.dones) * discounts * next_v

                actions = data.actions.long().reshape(1, -1, 1).expand(n_critics, -1, -1)
                q_all, critic_inputs = stacked_forward(*critic, data.observations, n_critics)
                error = q_all.gather(2, actions) - target_q
                grad_q = th.zeros_like(q_all).scatter_(2, actions, error / n)
                steps["critic"].step(stacked_backward(*critic, critic_inputs, grad_q,
                                                      weights_t=self._critic_t,
                                                      out=steps["critic"].grads)[0])

                min_q = stacked_forward(*critic, data.observations, n_critics)[0]
                min_q = min_q.min(dim=0).values
                f = ent_coef * log_probs - min_q
                expected_f = (probs * f).sum(dim=1, keepdim=True)  # the actor loss per row
                # d/dlogits of Σ_a p_a (α log p_a - m_a): p ⊙ (f - Σ p f)
                grad_logits = probs * (f - expected_f) / n
                steps["actor"].step(linear_stack_backward(layers, inputs, logits, grad_logits,
                                                          relu_last=False, rows=n,
                                                          out=steps["actor"].grads)[0])
                metrics.defer(_discrete_metrics if learn_ent else _discrete_metrics_fixed_ent,
                              ent_coef, ent_grad, error, expected_f)

                if gradient_step % self.target_update_interval == 0:
                    self._target_flat.lerp_(self._online_flat, self.tau)

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")


def _discrete_metrics_fixed_ent(ent_coef, ent_grad, error, expected_f
                                ) -> dict[str, th.Tensor]:
    """The discrete SAC's losses per step from :meth:`FastDiscreteSAC.train`'s tensors stacked
    over K steps: ``error`` (K, n_critics, B, 1) is Q - target, ``expected_f`` (K, B, 1) the
    actor loss of each row, Σ_a p_a (α log p_a - min Q_a)."""
    return {"train/ent_coef": ent_coef.reshape(-1),
            "train/critic_loss": 0.5 * error.square().mean(dim=(2, 3)).sum(dim=1),
            "train/actor_loss": expected_f.mean(dim=(1, 2))}


def _discrete_metrics(ent_coef, ent_grad, error, expected_f) -> dict[str, th.Tensor]:
    """:func:`_discrete_metrics_fixed_ent` and the entropy coefficient's loss,
    ``(log α · (H - target)).mean()`` = log α · ``ent_grad``."""
    return {"train/ent_coef_loss": th.log(ent_coef).reshape(-1) * ent_grad.reshape(-1),
            **_discrete_metrics_fixed_ent(ent_coef, ent_grad, error, expected_f)}
