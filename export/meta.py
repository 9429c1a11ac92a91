"""Export an SB3 meta-policy (PPO, DQN or SAC) to ONNX: ``obs -> action``, the deterministic
action, as SB3's ``predict(deterministic=True)`` returns it.

PPO: MultiDiscrete actions (latent mode) are the argmax of each dimension's logits, int64
(B, 3); Box actions (weights mode) the Gaussian mean clipped to the space. DQN: the argmax of
the Q-values, int64 (B, 1). SAC: the squashed mean, tanh(μ), scaled to the space. A master
trained on normalised observations (``VecNormalize``) carries the frozen statistics in its
graph, so it takes the task's raw observation. A choice (an argmax) is checked against torch
by the score of what onnxruntime chose (:func:`check_choice_parity`): two Q-values or logits
that tie to float32's precision may fall either way between the runtimes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import torch
from gymnasium import spaces
from torch import nn

from export.onnx_graphs import to_onnx
from export.skills import (
    EXPORT_FILE,
    PARITY_ATOL,
    check_parity,
    package_versions,
    space_to_json,
)

__all__ = ["DQNPolicyGraph", "ObsNormalizer", "PPOPolicyGraph", "SACPolicyGraph",
           "check_choice_parity", "choice_gap", "export_master", "export_ppo"]

META_POLICY_FILE = "policy.onnx"


class PPOPolicyGraph(nn.Module):
    """The deterministic action of an SB3 ``ActorCriticPolicy``."""

    def __init__(self, policy: nn.Module, action_space: spaces.Space):
        super().__init__()
        self.policy = policy
        if isinstance(action_space, spaces.MultiDiscrete):
            self.split = [int(n) for n in action_space.nvec]
            self.low = self.high = None
        elif isinstance(action_space, spaces.Discrete):  # path mode: one k, as (B, 1)
            self.split = [int(action_space.n)]
            self.low = self.high = None
        elif isinstance(action_space, spaces.Box):
            self.split = None
            self.register_buffer("low", torch.as_tensor(action_space.low, dtype=torch.float32))
            self.register_buffer("high", torch.as_tensor(action_space.high, dtype=torch.float32))
        else:
            raise TypeError(f"cannot export a PPO policy for {action_space}")

    def scores(self, obs: torch.Tensor) -> torch.Tensor:
        """The action net's output: every component's logits side by side (Box: the mean)."""
        features = self.policy.extract_features(obs, self.policy.pi_features_extractor)
        return self.policy.action_net(self.policy.mlp_extractor.forward_actor(features))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        out = self.scores(obs)
        if self.split is not None:
            return torch.stack([x.argmax(dim=-1) for x in torch.split(out, self.split, -1)], -1)
        return torch.maximum(torch.minimum(out, self.high), self.low)


class DQNPolicyGraph(nn.Module):
    """The greedy action of an SB3 DQN's Q-network, as (B, 1) int64."""

    def __init__(self, q_net: nn.Module):
        super().__init__()
        self.q_net = q_net
        self.split = [int(q_net.action_space.n)]

    def scores(self, obs: torch.Tensor) -> torch.Tensor:
        """The Q-values."""
        return self.q_net(obs)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.scores(obs).argmax(dim=-1, keepdim=True)


class SACPolicyGraph(nn.Module):
    """The deterministic action of an SB3 SAC actor: tanh(μ) scaled to the Box."""

    def __init__(self, actor: nn.Module, action_space: spaces.Box):
        super().__init__()
        self.actor = actor
        self.register_buffer("low", torch.as_tensor(action_space.low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(action_space.high, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        mean, _, _ = self.actor.get_action_dist_params(obs)
        return self.low + 0.5 * (torch.tanh(mean) + 1.0) * (self.high - self.low)


class ObsNormalizer(nn.Module):
    """``clip((obs − mean) / sqrt(var + eps), ±clip)`` before a policy graph (VecNormalize's
    frozen statistics)."""

    def __init__(self, graph: nn.Module, mean, var, eps: float, clip: float):
        super().__init__()
        self.graph = graph
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor(1.0 / np.sqrt(np.asarray(var) + eps),
                                                      dtype=torch.float32))
        self.clip = float(clip)

    @property
    def split(self) -> list[int] | None:
        return getattr(self.graph, "split", None)

    def _normalised(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.clamp((obs - self.mean) * self.scale, -self.clip, self.clip)

    def scores(self, obs: torch.Tensor) -> torch.Tensor:
        return self.graph.scores(self._normalised(obs))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.graph(self._normalised(obs))


def choice_gap(choices: np.ndarray, scores: np.ndarray, split: list[int]) -> float:
    """How far below the best the choices fall: for each component (``split``: its sizes, the
    columns of ``scores`` side by side), the largest shortfall of the chosen action's score
    under the row's best, relative to ``max(1, |best|)``. 0 where every choice is the argmax;
    float32's rounding where two runtimes broke a near-tie differently."""
    choices = np.asarray(choices).reshape(len(scores), -1)
    worst, start = 0.0, 0
    for c, n in enumerate(split):
        part = np.asarray(scores, np.float64)[:, start:start + n]
        start += n
        picked = choices[:, c].astype(np.int64)
        if picked.min(initial=0) < 0 or picked.max(initial=0) >= n:
            raise AssertionError(f"choice {picked.max()} out of range for {n} actions")
        best = part.max(axis=-1)
        gap = (best - part[np.arange(len(part)), picked]) / np.maximum(1.0, np.abs(best))
        worst = max(worst, float(gap.max(initial=0.0)))
    return worst


def check_choice_parity(graph: nn.Module, model_bytes: bytes, make_inputs,
                        batches=(1, 7, 1024), atol: float = PARITY_ATOL) -> float:
    """ONNX parity of a graph whose output is a choice (the argmax of ``graph.scores``, per
    component of ``graph.split``): onnxruntime's choice on random observations must be one
    whose torch score is the best within ``atol`` (:func:`choice_gap`), not the same index —
    two scores that tie to float32's precision may fall either way between the runtimes.
    Raises AssertionError above ``atol``; returns the worst gap."""
    session = ort.InferenceSession(model_bytes, providers=["CPUExecutionProvider"])
    worst = 0.0
    for batch in batches:
        (obs,) = make_inputs(batch)
        with torch.no_grad():
            scores = graph.scores(obs).numpy()
        got = session.run(None, {"obs": obs.numpy()})[0]
        worst = max(worst, choice_gap(got, scores, graph.split))
        if worst > atol:
            raise AssertionError(f"ONNX parity failed at batch {batch}: a choice {worst:.3g} "
                                 f"below the best score")
    return worst


def _example(obs_dim: int, batch: int, seed: int) -> tuple[torch.Tensor]:
    rng = np.random.default_rng(seed)
    return (torch.from_numpy(rng.normal(size=(batch, obs_dim)).astype(np.float32)),)


def export_ppo(model, out_dir: str | Path, fields: dict[str, Any]) -> dict[str, Any]:
    """Write the PPO model's ``policy.onnx`` and an ``export.json`` of kind ``meta``."""
    return export_master(model, out_dir, fields)


def _policy_graph(model) -> nn.Module:
    from stable_baselines3 import DQN, SAC

    if isinstance(model, DQN):
        return DQNPolicyGraph(model.q_net)
    if isinstance(model, SAC):
        return SACPolicyGraph(model.actor, model.action_space)
    return PPOPolicyGraph(model.policy, model.action_space)


def export_master(model, out_dir: str | Path, fields: dict[str, Any],
                  normalizer: tuple | None = None) -> dict[str, Any]:
    """Write an SB3 master's (PPO, DQN or SAC) ``policy.onnx`` and an ``export.json`` of kind
    ``meta``; ``normalizer`` (``meta.learners.obs_normalizer``'s mean, var, eps, clip) goes
    into the graph."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    graph = _policy_graph(model)
    if normalizer is not None:
        graph = ObsNormalizer(graph, *normalizer)
    graph = graph.eval()
    obs_dim = int(model.observation_space.shape[0])
    data = to_onnx(graph, _example(obs_dim, 4, 0), ["obs"], ["action"])
    if getattr(graph, "split", None) is not None:  # a choice: argmax of scores
        parity = check_choice_parity(graph, data, lambda b: _example(obs_dim, b, b))
    else:
        parity = check_parity(graph, data, lambda b: _example(obs_dim, b, b), ["obs"])
    (out / META_POLICY_FILE).write_bytes(data)
    info = {
        **fields,
        "kind": "meta",
        "observation_space": space_to_json(model.observation_space),
        "action_space": _action_space_json(model.action_space),
        "package_versions": package_versions(),
        "parity_max_abs_diff": {"policy": parity},
    }
    (out / EXPORT_FILE).write_text(json.dumps(info, indent=2, sort_keys=True))
    return info


def _action_space_json(space: spaces.Space) -> dict[str, Any]:
    if isinstance(space, spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": [int(n) for n in space.nvec]}
    return space_to_json(space)
