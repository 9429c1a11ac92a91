"""Resumable checkpoints of a skill trainer: state dicts, the replay buffer as npz, JSON state.

Nothing is pickled: torch files load with ``weights_only=True``, arrays with
``allow_pickle=False``. Besides weights and optimiser moments a checkpoint keeps every random
stream and each env's simulator state, so a resumed run continues the same trajectory.
"""

from __future__ import annotations

import json
import random
import shutil
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

from skilllib.envs import SkillObservationWrapper
from skilllib.errors import InvalidInputError

__all__ = ["load_checkpoint", "save_checkpoint"]



class Checkpointable(Protocol):
    """What a checkpoint reads and restores (a :class:`skilllib.train.SkillTrainer`).

    A protocol rather than the trainer class, so that this module does not import the trainer
    that imports it.
    """

    model: OffPolicyAlgorithm
    env: DummyVecEnv
    sac_impl: str
    discriminator: torch.nn.Module
    objective: Any
    timing: dict[str, float]


_BUFFER_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
_CLASSIC_ATTRS = ("state", "last_u", "steps_beyond_terminated")


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return {"__array__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    return value


def _from_json(value: Any) -> Any:
    if isinstance(value, dict) and "__array__" in value:
        return np.asarray(value["__array__"], dtype=value["dtype"])
    if isinstance(value, dict):
        return {k: _from_json(v) for k, v in value.items()}
    return value


def _env_state(env: gym.Env) -> dict[str, Any]:
    """Everything that decides one env's next transitions, as JSON."""
    state: dict[str, Any] = {}
    layer = env
    while isinstance(layer, gym.Wrapper):
        if isinstance(layer, SkillObservationWrapper):
            state["latent"] = layer.latent
            state["fixed"] = layer._fixed
            state["latent_rng"] = layer._rng.bit_generator.state
        if isinstance(layer, gym.wrappers.TimeLimit):
            state["elapsed_steps"] = layer._elapsed_steps
        layer = layer.env
    base = env.unwrapped
    state["np_random"] = base.np_random.bit_generator.state
    if hasattr(base, "data") and hasattr(base, "model"):  # MuJoCo
        state["qpos"] = base.data.qpos.copy()
        state["qvel"] = base.data.qvel.copy()
        state["time"] = float(base.data.time)
        # the solver warm-starts from the last accelerations: without them a step differs in
        # the last bits
        state["qacc_warmstart"] = base.data.qacc_warmstart.copy()
        state["ctrl"] = base.data.ctrl.copy()
    for attr in _CLASSIC_ATTRS:
        if hasattr(base, attr):
            value = getattr(base, attr)
            state[attr] = np.asarray(value) if isinstance(value, (tuple, np.ndarray)) else value
    return _jsonable(state)


def _set_env_state(env: gym.Env, state: dict[str, Any]) -> None:
    state = _from_json(state)
    layer = env
    while isinstance(layer, gym.Wrapper):
        if isinstance(layer, SkillObservationWrapper):
            layer.latent = np.asarray(state["latent"], dtype=np.float32)
            fixed = state["fixed"]
            layer._fixed = None if fixed is None else np.asarray(fixed, dtype=np.float32)
            layer._rng.bit_generator.state = state["latent_rng"]
        if isinstance(layer, gym.wrappers.TimeLimit):
            layer._elapsed_steps = state["elapsed_steps"]
        layer = layer.env
    base = env.unwrapped
    base.np_random.bit_generator.state = state["np_random"]
    if "qpos" in state:
        base.set_state(state["qpos"], state["qvel"])
        base.data.time = state["time"]
        base.data.qacc_warmstart[:] = state["qacc_warmstart"]
        base.data.ctrl[:] = state["ctrl"]
    for attr in _CLASSIC_ATTRS:
        if attr in state:
            setattr(base, attr, state[attr])


def save_checkpoint(trainer: Checkpointable, folder: Path) -> None:
    """Write ``model.pt``, ``buffer.npz`` and ``state.json`` into ``folder``, atomically."""
    model = trainer.model
    folder = Path(folder)
    tmp = folder.with_name(folder.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    tensors = {
        "policy": model.policy.state_dict(),
        "actor_optimizer": model.actor.optimizer.state_dict(),
        "critic_optimizer": model.critic.optimizer.state_dict(),
        "ent_coef_optimizer": None
        if model.ent_coef_optimizer is None
        else model.ent_coef_optimizer.state_dict(),
        "log_ent_coef": None if model.log_ent_coef is None else model.log_ent_coef.detach(),
        "discriminator": trainer.discriminator.state_dict(),
        "discriminator_optimizer": trainer.objective.optimizer.state_dict(),
        "torch_rng": torch.get_rng_state(),
    }
    torch.save(tensors, tmp / "model.pt")
    buffer = model.replay_buffer
    filled = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {name: getattr(buffer, name)[:filled] for name in _BUFFER_FIELDS}
    arrays["last_obs"] = model._last_obs
    np.savez(tmp / "buffer.npz", **arrays)
    np_state = np.random.get_state()
    state = {
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(model._n_updates),
        "episode_num": int(model._episode_num),
        "buffer_pos": int(buffer.pos),
        "buffer_full": bool(buffer.full),
        "numpy_global": [np_state[0], np_state[1].tolist(), *np_state[2:]],
        "python_random": _jsonable(random.getstate()),
        "objective_rng": trainer.objective.rng.bit_generator.state,
        "action_space_rng": model.action_space.np_random.bit_generator.state,
        "envs": [_env_state(env) for env in trainer.env.envs],
        "metric_totals": trainer.objective.totals.state(),
        "timing": trainer.timing,
        "sac_impl": trainer.sac_impl,
    }
    (tmp / "state.json").write_text(json.dumps(state))
    old = folder.with_name(folder.name + ".old")
    if folder.exists():
        shutil.rmtree(old, ignore_errors=True)
        folder.rename(old)
    tmp.rename(folder)
    shutil.rmtree(old, ignore_errors=True)


def saved_sac_impl(folder: Path) -> str | None:
    """The SAC implementation that wrote the checkpoint in ``folder`` (None: no checkpoint)."""
    path = Path(folder) / "state.json"
    if not path.is_file():
        return None
    return json.loads(path.read_text()).get("sac_impl", "fast")  # before sac_impl: all fast


def load_checkpoint(trainer: Checkpointable, folder: Path) -> None:
    """Restore a trainer built from the same config to the state saved in ``folder``."""
    folder = Path(folder)
    for name in ("model.pt", "buffer.npz", "state.json"):
        if not (folder / name).is_file():
            raise FileNotFoundError(f"checkpoint {folder} has no {name}")
    model = trainer.model
    state = json.loads((folder / "state.json").read_text())
    saved_impl = state.get("sac_impl", "fast")  # checkpoints before sac_impl were all fast
    if saved_impl != trainer.sac_impl:
        raise InvalidInputError(f"checkpoint {folder} was written by the {saved_impl} SAC, this "
                                f"trainer runs the {trainer.sac_impl} one (their critics are "
                                f"stored differently); resume with sac_impl={saved_impl!r}")
    tensors = torch.load(folder / "model.pt", weights_only=True)
    model.policy.load_state_dict(tensors["policy"])
    model.actor.optimizer.load_state_dict(tensors["actor_optimizer"])
    model.critic.optimizer.load_state_dict(tensors["critic_optimizer"])
    if model.ent_coef_optimizer is not None:
        with torch.no_grad():
            model.log_ent_coef.copy_(tensors["log_ent_coef"])
        model.ent_coef_optimizer.load_state_dict(tensors["ent_coef_optimizer"])
    trainer.discriminator.load_state_dict(tensors["discriminator"])
    trainer.objective.optimizer.load_state_dict(tensors["discriminator_optimizer"])

    buffer = model.replay_buffer
    with np.load(folder / "buffer.npz", allow_pickle=False) as arrays:
        for name in _BUFFER_FIELDS:
            stored = arrays[name]
            getattr(buffer, name)[: len(stored)] = stored
        last_obs = arrays["last_obs"]
    buffer.pos, buffer.full = state["buffer_pos"], state["buffer_full"]

    model.num_timesteps = state["num_timesteps"]
    model._n_updates = state["n_updates"]
    model._episode_num = state["episode_num"]
    # the vec env must have been reset once before its envs' states can be overwritten
    model.env.reset()
    for env, env_state in zip(trainer.env.envs, state["envs"]):
        _set_env_state(env, env_state)
    model._last_obs = last_obs
    trainer.objective.totals.load(state["metric_totals"])
    trainer.timing.update(state["timing"])
    trainer.objective.rng.bit_generator.state = state["objective_rng"]
    model.action_space.np_random.bit_generator.state = state["action_space_rng"]
    kind, key, *rest = state["numpy_global"]
    np.random.set_state((kind, np.asarray(key, dtype=np.uint32), *rest))
    py = state["python_random"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    torch.set_rng_state(tensors["torch_rng"])
