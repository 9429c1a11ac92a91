"""Export a trained skill run to ``policy.onnx``, ``discriminator.onnx`` and ``export.json``.

``export.json`` holds every manifest field that the run determines (algorithm, env and spaces,
N, K, training settings, package versions, metrics); the library store adds name, version,
creation time, file hashes and the ONNX metadata when it publishes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import torch
from gymnasium import spaces

from export.onnx_graphs import BoxPolicyGraph, DiscretePolicyGraph, DiscriminatorGraph, to_onnx
from skilllib.envs import env_versions
from skilllib.store.provenance import package_versions

__all__ = [
    "EXPORT_FILE",
    "check_parity",
    "export_run",
    "export_trainer",
    "package_versions",
    "space_to_json",
]

EXPORT_FILE = "export.json"
POLICY_FILE = "policy.onnx"
DISCRIMINATOR_FILE = "discriminator.onnx"
PARITY_ATOL = 1e-5
HELDOUT_EPISODES = 4  # fresh episodes per skill for the held-out accuracy (as the quality bench)
DEFAULT_K = 10  # evaluation granularity of transitions: the paper's 0.1 steps


def space_to_json(space: spaces.Space) -> dict[str, Any]:
    """A Box or Discrete space as JSON."""
    if isinstance(space, spaces.Box):
        return {
            "type": "Box",
            "shape": list(space.shape),
            "low": space.low.astype(float).tolist(),
            "high": space.high.astype(float).tolist(),
        }
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n)}
    raise TypeError(f"cannot describe space {space}")


def _graphs(trainer) -> tuple[torch.nn.Module, list[str], torch.nn.Module]:
    space = trainer.env.action_space
    if isinstance(space, spaces.Discrete):
        return DiscretePolicyGraph(trainer.model.actor), ["probs", "action"], DiscriminatorGraph(
            trainer.discriminator
        )
    graph = BoxPolicyGraph(trainer.model.actor, space.low, space.high)
    return graph, ["action", "mean", "log_std"], DiscriminatorGraph(trainer.discriminator)


def _example(trainer, batch: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Parity inputs: observations inside the env's bounds where it has finite ones (uniform),
    standard normal elsewhere; latents from a flat Dirichlet."""
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(batch, trainer.obs_dim))
    space = trainer.env.observation_space  # concat(s, z): the first obs_dim are the state's
    low = np.asarray(space.low, np.float64)[: trainer.obs_dim]
    high = np.asarray(space.high, np.float64)[: trainer.obs_dim]
    bounded = np.isfinite(low) & np.isfinite(high) & (high > low)
    obs[:, bounded] = rng.uniform(low[bounded], high[bounded], size=(batch, int(bounded.sum())))
    obs = obs.astype(np.float32)
    z = rng.dirichlet(np.ones(trainer.config.n_skills), size=batch).astype(np.float32)
    return torch.from_numpy(obs), torch.from_numpy(z)


def check_parity(
    graph: torch.nn.Module,
    model_bytes: bytes,
    make_inputs,
    input_names: list[str],
    batches=(1, 7, 1024),
    atol: float = PARITY_ATOL,
) -> float:
    """Largest |onnxruntime - torch| / max(1, |torch|) over the batch sizes; raises
    AssertionError above ``atol``. Relative beyond magnitude 1: float32 carries ~7 digits, so a
    log-probability of -40 (a far-out random input to a discriminator) is exact only to ~1e-5.
    """
    session = ort.InferenceSession(model_bytes, providers=["CPUExecutionProvider"])
    worst = 0.0
    for batch in batches:
        inputs = make_inputs(batch)
        with torch.no_grad():
            expected = graph(*inputs)
        expected = expected if isinstance(expected, tuple) else (expected,)
        feed = {name: x.numpy() for name, x in zip(input_names, inputs)}
        for got, want in zip(session.run(None, feed), expected):
            want = want.numpy().astype(np.float64)
            diff = float(np.max(np.abs(got.astype(np.float64) - want) / np.maximum(1.0,
                                                                              np.abs(want))))
            worst = max(worst, diff)
            if diff > atol:
                raise AssertionError(f"ONNX parity failed at batch {batch}: max diff {diff:.3g}")
    return worst


def export_trainer(trainer, out_dir: str | Path, evaluate: bool = True) -> dict[str, Any]:
    """Write the trainer's policy, discriminator and ``export.json`` into ``out_dir``."""
    from skilllib.quality import primitive_accuracy

    config = trainer.config
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    policy_graph, policy_outputs, disc_graph = _graphs(trainer)
    policy_bytes = to_onnx(policy_graph, _example(trainer, 4, 0), ["obs", "z"], policy_outputs)
    disc_bytes = to_onnx(disc_graph, _example(trainer, 4, 0)[:1], ["obs"], ["log_probs"])
    parity = {
        "policy": check_parity(policy_graph, policy_bytes, lambda b: _example(trainer, b, b),
                               ["obs", "z"]),
        "discriminator": check_parity(disc_graph, disc_bytes,
                                      lambda b: _example(trainer, b, b)[:1], ["obs"]),
    }
    (out / POLICY_FILE).write_bytes(policy_bytes)
    (out / DISCRIMINATOR_FILE).write_bytes(disc_bytes)

    spec = config.env_spec
    base_space = trainer.env.envs[0].unwrapped.observation_space
    metrics = {k: float(v) for k, v in trainer.metrics.items()}
    if evaluate:
        held_out = primitive_accuracy(
            trainer.predict, trainer.discriminate, spec, config.n_skills,
            episodes=HELDOUT_EPISODES, horizon=config.horizon,
        )
        metrics["heldout_discriminator_accuracy"] = held_out["accuracy"]
        metrics["heldout_per_skill_accuracy"] = held_out["per_skill_accuracy"]
    fields = {
        "kind": "skills",
        "algorithm": config.algorithm,
        "env": {
            "key": spec.key,
            "gym_id": spec.gym_id,
            "kwargs": {"max_episode_steps": spec.horizon},
            "observation_space": space_to_json(base_space),
            "action_space": space_to_json(trainer.env.action_space),
            "spec": spec.to_json(),
            "versions": env_versions(trainer.env.envs[0]),
        },
        "N": config.n_skills,
        "K": DEFAULT_K,
        "train_mixes": list(config.train_mixes),
        "alpha": config.alpha,
        "reward": config.reward,
        "p_transition": config.effective_p_transition,
        "relabel_fraction": config.relabel_fraction,
        "discriminator_input_dims": trainer.disc_dims,
        "discriminator_normalisation": {
            "kind": config.disc_norm,
            "shift": trainer.discriminator.shift.tolist(),
            "scale": trainer.discriminator.scale.tolist(),
        },
        "feature_dims": list(spec.feature_dims),
        "feature_names": list(spec.feature_names),
        "training": {
            "steps": trainer.num_timesteps,
            "seed": config.seed,
            "config": config.to_dict(),
        },
        "package_versions": package_versions(),
        "metrics": metrics,
        "parity_max_abs_diff": parity,
    }
    (out / EXPORT_FILE).write_text(json.dumps(fields, indent=2, sort_keys=True))
    return fields


def export_run(run_dir: str | Path, out_dir: str | Path, evaluate: bool = True) -> dict[str, Any]:
    """Export the latest checkpoint of the run folder ``run_dir`` into ``out_dir``, with the
    run's recipe record (``recipe.json``, written by ``skilllib train``) where it has one."""
    from skilllib.train.recipes import RECIPE_FILE
    from skilllib.train.trainer import SkillTrainer

    fields = export_trainer(SkillTrainer.resume(run_dir), out_dir, evaluate=evaluate)
    recipe_file = Path(run_dir) / RECIPE_FILE
    if recipe_file.is_file():
        fields["recipe"] = json.loads(recipe_file.read_text())
        (Path(out_dir) / EXPORT_FILE).write_text(json.dumps(fields, indent=2, sort_keys=True))
    return fields
