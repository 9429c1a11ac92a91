"""Exportable torch graphs around the trainer's own modules, and the ONNX writer.

The graphs wrap the very modules the trainer uses (SB3's ``Actor``, the discrete actor, the
``Discriminator``), so what is exported is what was trained. Action squashing (tanh) and the
rescaling to the env's bounds happen inside the graph.

Exporter: torch's TorchScript-based exporter (``dynamo=False``). The torch.export-based default
needs the onnxscript package, takes ~5x longer per model and converts down from opset 18; the
TorchScript one is deprecated but present in the torch range this project pins (<2.14), and the
parity tests guard the choice.
"""

from __future__ import annotations

import io
import warnings

import numpy as np
import onnx
import torch
from torch import nn

__all__ = [
    "OPSET",
    "BoxPolicyGraph",
    "DiscretePolicyGraph",
    "DiscriminatorGraph",
    "to_onnx",
]

OPSET = 17


class BoxPolicyGraph(nn.Module):
    """``(obs, z) -> action`` (deterministic, in the env's bounds), ``mean`` and ``log_std``.

    ``mean`` and ``log_std`` are the pre-squash Gaussian's, so a runtime can sample
    ``tanh(mean + exp(log_std)·ε)`` rescaled the same way.
    """

    def __init__(self, actor: nn.Module, low: np.ndarray, high: np.ndarray):
        super().__init__()
        self.actor = actor
        self.register_buffer("low", torch.as_tensor(np.asarray(low, np.float32)))
        self.register_buffer("high", torch.as_tensor(np.asarray(high, np.float32)))

    def forward(self, obs: torch.Tensor, z: torch.Tensor):
        mean, log_std, _ = self.actor.get_action_dist_params(torch.cat([obs, z], dim=-1))
        squashed = torch.tanh(mean)
        action = self.low + 0.5 * (squashed + 1.0) * (self.high - self.low)
        return action, mean, log_std


class DiscretePolicyGraph(nn.Module):
    """``(obs, z) -> probs (B, n_actions), action (B,) int64`` (the most probable action)."""

    def __init__(self, actor: nn.Module):
        super().__init__()
        self.actor = actor

    def forward(self, obs: torch.Tensor, z: torch.Tensor):
        logits = self.actor.logits(torch.cat([obs, z], dim=-1))
        probs = torch.softmax(logits, dim=-1)
        return probs, torch.argmax(logits, dim=-1)


class DiscriminatorGraph(nn.Module):
    """``obs -> log_probs (B, N)``."""

    def __init__(self, discriminator: nn.Module):
        super().__init__()
        self.discriminator = discriminator

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.discriminator(obs)


def to_onnx(
    graph: nn.Module,
    example_inputs: tuple[torch.Tensor, ...],
    input_names: list[str],
    output_names: list[str],
    metadata: dict[str, str] | None = None,
) -> bytes:
    """Export ``graph`` to ONNX bytes (opset 17, dynamic batch axis), checked in full.

    Trace with a batch of at least 2, so no size-1 axis gets folded into the graph.
    """
    if any(x.shape[0] < 2 for x in example_inputs):
        raise ValueError("trace with a batch of at least 2 so the batch axis stays dynamic")
    graph = graph.eval()
    buffer = io.BytesIO()
    axes = {name: {0: "batch"} for name in [*input_names, *output_names]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the legacy exporter's deprecation notice
        torch.onnx.export(
            graph,
            example_inputs,
            buffer,
            input_names=input_names,
            output_names=output_names,
            dynamic_axes=axes,
            opset_version=OPSET,
            dynamo=False,
        )
    model = onnx.load_model_from_string(buffer.getvalue())
    for key, value in (metadata or {}).items():
        model.metadata_props.add(key=key, value=str(value))
    onnx.checker.check_model(model, full_check=True)
    return model.SerializeToString()
