"""Train a PPO meta-policy over a loaded skill set (SB3 PPO on a vectorised SkillMetaEnv).

The result is SB3's zip (for continuing training in SB3), an ONNX export parity-checked against
``predict(deterministic=True)``, and an ``export.json`` of kind ``meta`` that records the skill
library name, version and policy hash it was trained on, ready for ``SkillLibrary.publish``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.vec_env import VecMonitor

from meta.envs import MODES, SkillMetaEnv
from meta.tasks import Task, task_from_dict
from meta.vec_env import SkillMetaVecEnv
from skilllib.seeding import seed_everything

__all__ = ["MetaConfig", "make_meta_vec_env", "train_meta"]


@dataclass(frozen=True)
class MetaConfig:
    """Settings of a meta-policy run besides the skill set and task."""

    mode: str = "latent"
    """latent ((i, j, k) -> z_{i,j,k}, LTS) or weights (softmax mixture of primitives)"""
    steps: int = 20_000
    """meta-env steps (decisions) to train for; each runs ``hold`` base steps"""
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
    n_steps: int = 64
    """PPO rollout length per env"""
    batch_size: int = 128
    """PPO minibatch size"""
    n_epochs: int = 10
    """PPO epochs per rollout"""
    learning_rate: float = 3e-4
    """PPO learning rate"""
    gamma: float = 0.99
    """discount per decision"""
    ent_coef: float = 0.01
    """PPO entropy bonus"""
    hidden: tuple[int, ...] = (64, 64)
    """PPO policy and value hidden layers"""
    eval_every: int = 0
    """evaluate the deterministic policy every this many steps (0: never)"""
    eval_episodes: int = 5
    """episodes per evaluation"""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown mode {self.mode!r}; known: {', '.join(MODES)}")
        for name in ("steps", "n_envs", "hold", "K", "horizon", "n_steps", "batch_size",
                     "n_epochs", "eval_episodes"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")


def make_meta_vec_env(skills, task: Task, config: MetaConfig) -> VecMonitor:
    """``n_envs`` meta envs in lockstep (one batched skills call per base step), monitored.

    They share one skill set; each has its own copy of the task.
    """
    spec = task.to_dict()
    envs = [SkillMetaEnv(skills, task_from_dict(spec), config.mode, hold=config.hold, K=config.K,
                         horizon=config.horizon) for _ in range(config.n_envs)]
    return VecMonitor(SkillMetaVecEnv(envs))


@dataclass
class MetaResult:
    """What ``train_meta`` produced."""

    model: PPO
    out_dir: Path | None
    export: dict[str, Any] = field(default_factory=dict)


def train_meta(
    skills,
    task: Task,
    config: MetaConfig | None = None,
    out_dir: str | Path | None = None,
    progress_bar: bool = False,
    verbose: int = 0,
    **overrides: Any,
) -> MetaResult:
    """Train PPO to drive ``skills`` on ``task``; with ``out_dir``, save zip, ONNX, export.json.

    ``overrides`` are :class:`MetaConfig` fields (``mode=``, ``steps=``, ``seed=``, ...).
    """
    config = MetaConfig(**{**(asdict(config) if config else {}), **overrides})
    seed_everything(config.seed)
    env = make_meta_vec_env(skills, task, config)
    out = None if out_dir is None else Path(out_dir)
    model = PPO(
        "MlpPolicy", env, learning_rate=config.learning_rate, n_steps=config.n_steps,
        batch_size=config.batch_size, n_epochs=config.n_epochs, gamma=config.gamma,
        ent_coef=config.ent_coef, policy_kwargs={"net_arch": list(config.hidden)},
        tensorboard_log=None if out is None else str(out / "tb"), seed=config.seed,
        verbose=verbose, device="cpu",
    )
    callback = None
    if config.eval_every and out is not None:
        eval_config = MetaConfig(**{**asdict(config), "n_envs": 1})
        eval_env = make_meta_vec_env(skills, task_from_dict(task.to_dict()), eval_config)
        eval_env.seed(config.seed + 10_000)
        callback = EvalCallback(eval_env, n_eval_episodes=config.eval_episodes,
                                eval_freq=max(1, config.eval_every // config.n_envs),
                                log_path=str(out / "eval"), deterministic=True, verbose=0)
    model.learn(config.steps, callback=callback, progress_bar=progress_bar, tb_log_name="ppo")
    result = MetaResult(model, out)
    if out is not None:
        from export.meta import export_ppo

        out.mkdir(parents=True, exist_ok=True)
        model.save(out / "ppo.zip")
        config_json = {**asdict(config), "hidden": list(config.hidden)}
        (out / "meta_config.json").write_text(json.dumps(config_json, indent=2))
        result.export = export_ppo(model, out, {
            "mode": config.mode,
            "task": task.to_dict(),
            "hold": config.hold,
            "K": config.K,
            "horizon": config.horizon,
            "skills": {
                "name": skills.name,
                "version": skills.version,
                "policy_sha256": skills.manifest["files"]["policy.onnx"]["sha256"],
            },
            "training": {"algorithm": "ppo", "steps": int(model.num_timesteps),
                         "seed": config.seed, "config": config_json},
            "metrics": {},
        })
    return result
