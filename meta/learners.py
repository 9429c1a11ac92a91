"""The learners a downstream master can train with, and their settings as data.

A master's decision holds a skill for ``hold`` base steps, so a budget of base env steps buys
ten times fewer samples than SAC from scratch gets; the learner must make the most of each.
:data:`MASTER_LEARNERS` holds every learner's settings with the reason for each choice
(``docs/history/round-26.md`` has the search behind them, run by ``bench/master_learners.py``);
:func:`build_learner` makes one over a vectorised meta env, with observation normalisation
(SB3's ``VecNormalize``) where asked.

- ``ppo``: on-policy, every mode (``latent-flat``'s MultiDiscrete included);
- ``dqn``: off-policy, ``select`` and ``grid`` (a Discrete choice of skill);
- ``sac``: off-policy, ``weights`` and ``latent`` (Box logits).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meta.train import PPO_DEFAULTS
from skilllib.errors import InvalidInputError

__all__ = ["LEARNERS", "MASTER_LEARNERS", "build_learner", "check_learner", "policy_act"]

LEARNERS = ("ppo", "dqn", "sac")
#: which master modes each learner can drive (its action space)
MODES_OF = {"ppo": ("select", "weights", "latent", "grid", "latent-flat"),
            "dqn": ("select", "grid"),
            "sac": ("weights", "latent")}

#: what the off-policy learners (DQN, SAC) share
_OFF_POLICY: dict[str, tuple[Any, str]] = {
    "n_envs": (8, "as PPO"),
    "buffer_size": (100_000, "every decision of a 1M-base-step run"),
    "learning_starts": (1000, "1000 decisions of random choices before the first update"),
    "train_freq": (1, "an update per vector step ..."),
    "gradient_steps": (8, "... of one gradient step per decision sampled (8 envs)"),
    "gamma": (0.99, "as PPO"),
    "normalize": (False, "no observation normalisation"),
}

#: every learner's settings for a downstream master, each with why (a setting's value is the
#: first item, its reason the second)
MASTER_LEARNERS: dict[str, dict[str, tuple[Any, str]]] = {
    "ppo": {
        "n_envs": (8, "eight task episodes in lockstep"),
        **{k: (v, "Table 1's masters' setting (meta.train.PPO_DEFAULTS); more updates per "
                  "sample and VecNormalize did no better on the sparse HalfCheetah task "
                  "(docs/history/round-26.md)") for k, v in PPO_DEFAULTS.items()},
        "normalize": (False, "VecNormalize was measured no better (round 26)"),
    },
    "dqn": {  # SB3's DQN, the select and grid masters' learner (round 26: 0.58 against PPO's
        # 0.16 on the dense HalfCheetah task, a tie on the sparse one)
        **_OFF_POLICY,
        "learning_rate": (5e-4, "SB3's zoo rate for small discrete control"),
        "batch_size": (128, "as PPO's minibatch"),
        "target_update_interval": (1000, "the target net follows every ~1000 decisions"),
        "exploration_fraction": (0.2, "epsilon decays over the first fifth of the budget"),
        "exploration_final_eps": (0.05, "then 5 % random switching"),
        "explore_hold": (0, "plain epsilon-greedy: a random choice lasts one decision"),
    },
    "sac": {
        **_OFF_POLICY,
        "learning_rate": (3e-4, "SB3's default"),
        "batch_size": (256, "SB3's default"),
    },
}
_NOT_ALGORITHM = ("n_envs", "normalize", "explore_hold")
NET_ARCH = [64, 64]  # a master's networks (paper Table 2's meta width)


def settings_of(learner: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The learner's settings (values only) with ``overrides`` on top, each checked."""
    if learner not in MASTER_LEARNERS:
        raise InvalidInputError(f"unknown learner {learner!r}; known: {', '.join(LEARNERS)}")
    settings = {k: v for k, (v, _) in MASTER_LEARNERS[learner].items()}
    unknown = sorted(set(overrides or {}) - set(settings) - {"target_kl", "clip_range",
                                                             "gae_lambda", "max_grad_norm",
                                                             "tau", "ent_coef"})
    if unknown:
        raise InvalidInputError(f"{learner} has no setting {', '.join(map(repr, unknown))}; "
                                f"known: {', '.join(settings)}")
    return {**settings, **(overrides or {})}


def check_learner(learner: str, mode: str) -> None:
    """A learner that cannot drive ``mode``'s action space is an :class:`InvalidInputError`."""
    if learner not in MODES_OF:
        raise InvalidInputError(f"unknown learner {learner!r}; known: {', '.join(LEARNERS)}")
    if mode not in MODES_OF[learner]:
        raise InvalidInputError(f"learner {learner!r} cannot drive mode {mode!r}; it drives "
                                f"{', '.join(MODES_OF[learner])}")


def build_learner(learner: str, make_env, seed: int, settings: dict[str, Any],
                  vec_env_cls=None):
    """``(model, vec_env)``: the SB3 model of ``learner`` over ``n_envs`` copies of
    ``make_env()`` in ``vec_env_cls`` (SB3's ``DummyVecEnv`` by default), their streams seeded
    ``seed · 1000 + i`` (independent across seeds below 1000), wrapped in ``VecNormalize``
    (observations only, rewards as paid) when ``settings["normalize"]``."""
    from stable_baselines3 import DQN, PPO, SAC
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    env = (vec_env_cls or DummyVecEnv)([make_env] * int(settings["n_envs"]))
    env.seed(int(seed) * 1000)
    if settings["normalize"]:
        env = VecNormalize(env, norm_obs=True, norm_reward=False, clip_obs=10.0,
                           gamma=settings["gamma"])
    cls = {"ppo": PPO, "dqn": DQN, "sac": SAC}[learner]
    if learner == "dqn" and settings.get("explore_hold"):
        cls = _persistent_dqn()
    kwargs = {k: v for k, v in settings.items() if k not in _NOT_ALGORITHM}
    model = cls("MlpPolicy", env, policy_kwargs={"net_arch": list(NET_ARCH)}, seed=seed,
                device="cpu", verbose=0, **kwargs)
    if learner == "dqn" and settings.get("explore_hold"):
        model.explore_hold = int(settings["explore_hold"])
    model.set_logger(Logger(None, []))  # SB3's own would leave an empty /tmp folder behind
    return model, env


def _persistent_dqn():
    """SB3's DQN with temporally extended epsilon-greedy exploration (Dabney et al. 2021,
    "Temporally-extended ε-greedy exploration"): an exploring env repeats its random choice
    for a duration drawn from a zeta(2) distribution, at most ``explore_hold`` decisions, so that
    a random skill is held long enough for a segment's rule to see it; every other decision is
    greedy. The warm-up explores the same way."""
    from stable_baselines3 import DQN

    class PersistentDQN(DQN):
        explore_hold = 1

        def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
            if not hasattr(self, "_held"):
                self._held = np.zeros(n_envs, dtype=np.int64)
                self._left = np.zeros(n_envs, dtype=np.int64)
            eps = 1.0 if self.num_timesteps < learning_starts else self.exploration_rate
            action = np.zeros(n_envs, dtype=np.int64)
            greedy = np.zeros(n_envs, dtype=bool)
            for i in range(n_envs):
                if self._left[i] > 0:
                    self._left[i] -= 1
                    action[i] = self._held[i]
                elif np.random.rand() < eps:
                    self._held[i] = self.action_space.sample()
                    self._left[i] = min(int(np.random.zipf(2.0)), self.explore_hold) - 1
                    action[i] = self._held[i]
                else:
                    greedy[i] = True
            if greedy.any():  # the Q-net runs only where an env acts greedily
                chosen, _ = self.predict(self._last_obs, deterministic=True)
                action[greedy] = np.asarray(chosen).reshape(n_envs)[greedy]
            return action, action

    return PersistentDQN


def obs_normalizer(env):
    """``(mean, var, eps, clip)`` of a ``VecNormalize`` env's observation statistics (frozen
    copies), or None for an env without them."""
    rms = getattr(env, "obs_rms", None)
    if rms is None:
        return None
    return (np.array(rms.mean, np.float32), np.array(rms.var, np.float32), float(env.epsilon),
            float(env.clip_obs))


def policy_act(model, env):
    """The deterministic policy as ``act(obs_batch) -> actions`` on raw task observations
    (normalised with the env's statistics as they are now, without updating them)."""
    norm = obs_normalizer(env)

    def act(obs):
        obs = np.asarray(obs, np.float32)
        if norm is not None:
            mean, var, eps, clip = norm
            obs = np.clip((obs - mean) / np.sqrt(var + eps), -clip, clip)
        return model.predict(obs, deterministic=True)[0]

    return act
