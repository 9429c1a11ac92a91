"""Train a PPO meta-policy over a loaded skill set (SB3 PPO on a vectorised SkillMetaEnv).

The result is SB3's zip (for continuing training in SB3), an ONNX export parity-checked against
``predict(deterministic=True)``, and an ``export.json`` of kind ``meta`` that records the skill
library name, version and policy hash it was trained on, ready for ``SkillLibrary.publish``.

A transition task trains from a warm-start pool (``pool_size`` post-warmup states per start
skill, built once per run from seeds no Table 1 trial uses, saved as ``pool.npz``), so a meta
episode costs its control steps only. With ``eval_every``, the deterministic policy is
evaluated on held-out seeds with the real warmup; each evaluation's mean reward, final target
posterior and ending-window target posterior go to TensorBoard (``eval/``) and to
``eval/curve.json`` (the learning curve).
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HumanOutputFormat, Logger
from stable_baselines3.common.vec_env import VecMonitor

from meta.envs import MODES, OBSERVATION, SkillMetaEnv
from meta.pool import WarmStartPool
from meta.tasks import Task, TransitionTask, task_from_dict
from meta.vec_env import SkillMetaVecEnv
from skilllib.errors import InvalidInputError
from skilllib.seeding import seed_everything

__all__ = ["POOL_SEED", "PPO_DEFAULTS", "MetaConfig", "TransitionEvalCallback", "build_pool",
           "make_meta_vec_env", "train_meta"]

POOL_SEED = 50_000_000  # pool warmups run from POOL_SEED + 100_000 * seed + row
EVAL_SEED = 60_000_000  # evaluation episodes reset from EVAL_SEED + 100_000 * seed + episode


#: the masters' PPO settings, the defaults of :class:`MetaConfig` (Table 1's masters) and of the
#: downstream masters (``meta.downstream.train_master``) alike
PPO_DEFAULTS = {"n_steps": 64, "batch_size": 128, "n_epochs": 10, "learning_rate": 2e-3,
                "gamma": 0.99, "ent_coef": 0.01}


@dataclass(frozen=True)
class MetaConfig:
    """Settings of a meta-policy run besides the skill set and task."""

    mode: str = "latent"
    """latent ((i, j, k) -> z_{i,j,k}), path (k on the episode's start -> target path, the
    paper's LTS-master) or weights (softmax mixture of primitives, DIAYN-master)"""
    steps: int = 20_000
    """meta-env steps (decisions) to train for; each runs ``hold`` base steps (0, only with
    ``residual``: no training, the exported master is the smooth controller itself)"""
    seed: int = 0
    """seed of PPO, the meta envs and task sampling"""
    n_envs: int = 8
    """vectorised meta envs"""
    hold: int = 50
    """base steps per decision"""
    K: int = 10
    """steps along a transition path in latent mode"""
    horizon: int = 500
    """base steps of meta control per episode (after the task's warmup)"""
    n_steps: int = PPO_DEFAULTS["n_steps"]
    """PPO rollout length per env"""
    batch_size: int = PPO_DEFAULTS["batch_size"]
    """PPO minibatch size"""
    n_epochs: int = PPO_DEFAULTS["n_epochs"]
    """PPO epochs per rollout"""
    learning_rate: float = PPO_DEFAULTS["learning_rate"]
    """PPO learning rate (3e-4, SB3's, took 20k decisions to move a weights-mode master off the
    uniform mixture on Pendulum; 2e-3 reaches a final target posterior of 0.97 by 12k)"""
    gamma: float = PPO_DEFAULTS["gamma"]
    """discount per decision"""
    ent_coef: float = PPO_DEFAULTS["ent_coef"]
    """PPO entropy bonus"""
    hidden: tuple[int, ...] = (64, 64)
    """PPO policy and value hidden layers"""
    eval_every: int = 0
    """evaluate the deterministic policy every this many steps (0: never)"""
    eval_episodes: int = 5
    """episodes per evaluation"""
    pool_size: int = 64
    """warm-start pool states per start skill for a transition task (0: run every warmup)"""
    residual: bool = False
    """a transition task's master learns a correction to the smooth controller's choice, which
    it starts from (``meta.residual``); False: PPO's plain ``MlpPolicy`` from scratch"""
    prior_bias: float = 3.0
    """residual path/latent mode: the smooth choice's logit at initialisation"""
    keep_best: bool = False
    """with ``eval_every``: the exported policy is the evaluation's best (by the ending-window
    target posterior; the evaluation at step 0 included), not the last"""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidInputError(f"unknown mode {self.mode!r}; known: {', '.join(MODES)}")
        for name in ("n_envs", "hold", "K", "horizon", "n_steps", "batch_size", "n_epochs",
                     "eval_episodes"):
            if getattr(self, name) <= 0:
                raise InvalidInputError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.steps < 0 or (self.steps == 0 and not self.residual):
            raise InvalidInputError(f"steps must be > 0 (0 only with residual=True: the untrained "
                                    f"residual master is the smooth controller), got {self.steps!r}")
        if self.keep_best and not self.eval_every:
            raise InvalidInputError("keep_best selects among evaluations: it needs eval_every > 0")
        if not self.prior_bias > 0:
            raise InvalidInputError(f"prior_bias must be > 0, got {self.prior_bias!r}")
        if self.pool_size < 0 or self.eval_every < 0:
            raise InvalidInputError(f"pool_size and eval_every must be >= 0, got {self.pool_size!r} "
                                    f"and {self.eval_every!r}")


def make_meta_vec_env(skills, task: Task, config: MetaConfig, pool: WarmStartPool | None = None,
                      **vec_kwargs: Any) -> VecMonitor:
    """``n_envs`` meta envs in lockstep (one batched skills call per base step), monitored.

    They share one skill set (and ``pool``); each has its own copy of the task.
    """
    spec = task.to_dict()
    envs = [SkillMetaEnv(skills, task_from_dict(spec), config.mode, hold=config.hold, K=config.K,
                         horizon=config.horizon, pool=pool) for _ in range(config.n_envs)]
    return VecMonitor(SkillMetaVecEnv(envs, **vec_kwargs))


def build_pool(skills, task: Task, config: MetaConfig) -> WarmStartPool | None:
    """The run's warm-start pool, or None (no pool asked for, a task without a warmup, or an
    env whose simulator state cannot be read and restored: its episodes run their warmup)."""
    if not (config.pool_size and isinstance(task, TransitionTask) and task.warmup_steps):
        return None
    try:
        return WarmStartPool.build(skills, task.warmup_steps, config.pool_size,
                                   seed=POOL_SEED + 100_000 * config.seed,
                                   env_kwargs={"max_episode_steps": task.warmup_steps
                                               + config.horizon})
    except TypeError as err:  # get_sim_state: neither MuJoCo nor a classic-control .state
        import warnings

        warnings.warn(f"{skills.label}: no warm-start pool ({err}); every meta episode runs "
                      f"its warmup", RuntimeWarning, stacklevel=2)
        return None


class TransitionEvalCallback(BaseCallback):
    """Every ``every`` decisions: the deterministic policy on ``episodes`` held-out seeds.

    Episodes reset with the real warmup (no pool) from fixed seeds, all in one lockstep batch.
    Records the mean episode reward and, for a transition task, the mean final target
    posterior and the mean target posterior over the ending window's decisions.
    """

    def __init__(self, skills, task: Task, config: MetaConfig, every: int, episodes: int,
                 out_dir: Path | None = None):
        super().__init__()
        self.skills, self.spec, self.config = skills, task.to_dict(), config
        self.every, self.episodes = int(every), int(episodes)
        self.out_dir = out_dir
        self.curve: list[dict[str, float]] = []
        self._next = 0
        self.keep_best = bool(config.keep_best)
        self.best: dict[str, Any] | None = None  # the best evaluation and its policy weights

    def evaluate(self, act=None) -> dict[str, float]:
        """One evaluation of the model's deterministic policy, or of ``act(meta_obs_batch)``."""
        if act is None:
            def act(obs):
                return self.model.predict(obs, deterministic=True)[0]
        config = MetaConfig(**{**asdict(self.config), "n_envs": self.episodes})
        vec = make_meta_vec_env(self.skills, task_from_dict(self.spec), config,
                                auto_reset=False)
        vec.venv.seed_each([EVAL_SEED + 100_000 * config.seed + e for e in range(self.episodes)])
        obs = vec.reset()
        totals = np.zeros(self.episodes)
        final = np.zeros(self.episodes)
        ending: list[list[float]] = [[] for _ in range(self.episodes)]
        steps = np.zeros(self.episodes, dtype=np.int64)  # control steps lived so far
        done = np.zeros(self.episodes, dtype=bool)
        window_start = config.horizon - int(self.spec.get("window", 0))
        while not done.all():
            obs, rewards, dones, infos = vec.step(act(obs))
            for e, info in enumerate(infos):
                if done[e] or info.get("frozen"):
                    continue
                totals[e] += rewards[e]
                if "target_posterior" in info:
                    final[e] = info["target_posterior"]
                    if steps[e] >= window_start:  # a decision that began in the window
                        ending[e].append(info["target_posterior"])
                steps[e] += info["base_steps"]
            done |= dones
        vec.close()
        point = {"decisions": int(self.num_timesteps), "mean_reward": float(totals.mean())}
        if "target_posterior" in infos[0] or any(ending):
            point["mean_final_target_posterior"] = float(final.mean())
            point["mean_ending_target_posterior"] = float(np.mean(
                [np.mean(e) if e else 0.0 for e in ending]))
        return point

    def _record(self) -> None:
        point = self.evaluate()
        self.curve.append(point)
        score = point.get("mean_ending_target_posterior", point["mean_reward"])
        if self.keep_best and (self.best is None or score > self.best["score"]):
            import copy

            self.best = {"score": score, "decisions": point["decisions"],
                         "state": copy.deepcopy(self.model.policy.state_dict())}
        for key, value in point.items():
            if key != "decisions":
                self.logger.record(f"eval/{key}", value)
        if self.out_dir is not None:
            (self.out_dir / "eval").mkdir(parents=True, exist_ok=True)
            (self.out_dir / "eval" / "curve.json").write_text(json.dumps(self.curve, indent=1))

    def _on_training_start(self) -> None:
        self._record()
        self._next = self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._record()
            self._next += self.every
        return True


@dataclass
class MetaResult:
    """What ``train_meta`` produced."""

    model: PPO
    out_dir: Path | None
    curve: list[dict[str, float]] = field(default_factory=list)
    """the evaluations of ``eval_every`` (decisions, mean reward, target posteriors)"""
    export: dict[str, Any] = field(default_factory=dict)
    selected: dict[str, Any] | None = None
    """with ``keep_best``: the evaluation whose policy was kept (decisions, score)"""


def train_meta(
    skills,
    task: Task,
    config: MetaConfig | None = None,
    out_dir: str | Path | None = None,
    progress_bar: bool = False,
    verbose: int = 0,
    pool: WarmStartPool | None = None,
    **overrides: Any,
) -> MetaResult:
    """Train PPO to drive ``skills`` on ``task``; with ``out_dir``, save zip, ONNX, export.json.

    ``overrides`` are :class:`MetaConfig` fields (``mode=``, ``steps=``, ``seed=``, ...).
    ``pool``: the warm-start pool :func:`build_pool` makes for the same skills, task and config,
    where the caller trains several masters of one seed (built here otherwise).
    """
    config = MetaConfig(**{**(asdict(config) if config else {}), **overrides})
    seed_everything(config.seed)
    out = None if out_dir is None else Path(out_dir)
    if pool is None:
        pool = build_pool(skills, task, config)
    elif pool.skills != skills.label or pool.warmup != getattr(task, "warmup_steps", None):
        raise InvalidInputError(f"pool of {pool.skills} after {pool.warmup} warmup steps: not "
                                f"this run's ({skills.label}, the task's warmup)")
    env = make_meta_vec_env(skills, task, config, pool)
    policy, policy_kwargs = "MlpPolicy", {"net_arch": list(config.hidden)}
    if config.residual:
        from meta.residual import ResidualPolicy, residual_policy_kwargs

        if not isinstance(task, TransitionTask):
            raise InvalidInputError("a residual master corrects the smooth transition: it needs a "
                                    f"TransitionTask, got {type(task).__name__}")
        policy = ResidualPolicy
        policy_kwargs.update(residual_policy_kwargs(
            config.mode, skills.num_skills, config.K, config.hold, config.horizon, task.window,
            config.prior_bias))
    model = PPO(
        policy, env, learning_rate=config.learning_rate, n_steps=config.n_steps,
        batch_size=config.batch_size, n_epochs=config.n_epochs, gamma=config.gamma,
        ent_coef=config.ent_coef, policy_kwargs=policy_kwargs,
        tensorboard_log=None if out is None else str(out / "tb"), seed=config.seed,
        verbose=verbose, device="cpu",
    )
    if out is None:  # SB3's own logger would leave an empty /tmp/SB3-<date> folder behind
        model.set_logger(Logger(None, [HumanOutputFormat(sys.stdout)] if verbose else []))
    callback = None
    if config.eval_every:
        callback = TransitionEvalCallback(skills, task, config, config.eval_every,
                                          config.eval_episodes, out)
    if config.steps:
        model.learn(config.steps, callback=callback, progress_bar=progress_bar,
                    tb_log_name="ppo")
    else:  # the smooth controller exactly: no correction at all
        model.policy.action_net.zero_correction()
    selected = None
    if callback is not None and callback.best is not None:
        model.policy.load_state_dict(callback.best["state"])
        selected = {"decisions": callback.best["decisions"], "by": "mean_ending_target_posterior",
                    "score": callback.best["score"]}
    result = MetaResult(model, out, curve=[] if callback is None else callback.curve)
    result.selected = selected
    if out is not None:
        from export.meta import export_ppo

        out.mkdir(parents=True, exist_ok=True)
        model.save(out / "ppo.zip")
        if pool is not None:
            pool.save(out / "pool.npz")
        config_json = {**asdict(config), "hidden": list(config.hidden)}
        (out / "meta_config.json").write_text(json.dumps(config_json, indent=2))
        result.export = export_ppo(model, out, {
            "mode": config.mode,
            "task": task.to_dict(),
            "observation": list(OBSERVATION),
            "hold": config.hold,
            "K": config.K,
            "horizon": config.horizon,
            "skills": {
                "name": skills.name,
                "version": skills.version,
                "policy_sha256": skills.manifest["files"]["policy.onnx"]["sha256"],
            },
            "training": {"algorithm": "ppo", "steps": int(model.num_timesteps),
                         "seed": config.seed, "config": config_json,
                         "pool_sizes": None if pool is None else pool.sizes(),
                         "curve": result.curve, "selected": selected},
            "metrics": {},
        })
    return result
