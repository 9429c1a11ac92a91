"""Hand-written backward passes for the small MLPs of SAC and the discriminator.

On this project's networks (3 hidden layers of 32 or 64 units, batch 256) a torch op costs a few
microseconds of dispatch and an autograd backward node several more, far more than the
arithmetic. The gradients of a Linear-ReLU stack are three matmuls and a mask per layer, so
writing them out, with the forward's activations kept, halves the work of a gradient step and
needs no autograd graph. The gradients are returned as lists in the parameters' order, for
:meth:`skilllib.train.fast.adam.FusedAdamStep.step` (no ``.grad`` assignments). Every function here
computes exactly the gradient autograd would (tests/test_sac.py and tests/test_objective.py
compare them against it and against SB3).

Weights follow ``nn.Linear`` (out, in) for :func:`linear_stack_forward`, and are stacked
(n, in, out) for the twin critics in :func:`stacked_forward`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import nn

from skilllib.train.autograd import graph_free

# a stacked layer with at most this many outputs runs as the transposed product (stacked_forward)
NARROW = 3

def _relu_backward(grad: torch.Tensor, output: torch.Tensor, threshold: float) -> torch.Tensor:
    """dL/dx of ReLU given dL/dy and y: the aten kernel autograd itself uses, several times
    faster here than multiplying by a boolean mask (a comparison and a type promotion).

    Looked up on the first call, never at import (a torch without it still imports this
    module, and ``kernels_ok`` falls back): the lookup rebinds this name to the kernel itself.
    """
    global _relu_backward
    _relu_backward = torch.ops.aten.threshold_backward.default
    return _relu_backward(grad, output, threshold)

__all__ = [
    "BoundLinear",
    "bind",
    "graph_free",
    "linear_stack_backward",
    "linear_stack_forward",
    "linears",
    "stacked_backward",
    "stacked_forward",
    "stacked_mlp",
    "stacked_parameters",
]




def stacked_parameters(sizes: Sequence[int], n: int) -> tuple[nn.ParameterList,
                                                               nn.ParameterList]:
    """Weights (n, in, out) and biases (n, 1, out) of ``n`` MLPs with layer ``sizes``, each
    initialised as ``nn.Linear`` initialises its own (Kaiming-uniform weights, uniform bias)."""
    weights, biases = nn.ParameterList(), nn.ParameterList()
    for fan_in, fan_out in itertools.pairwise(sizes):
        w = torch.empty(n, fan_out, fan_in)
        for c in range(n):
            nn.init.kaiming_uniform_(w[c], a=math.sqrt(5))
        bound = 1.0 / math.sqrt(fan_in)
        weights.append(nn.Parameter(w.transpose(1, 2).contiguous()))
        biases.append(nn.Parameter(torch.empty(n, 1, fan_out).uniform_(-bound, bound)))
    return weights, biases


class BoundLinear(NamedTuple):
    """One ``nn.Linear``'s parameters, bound once: reading a module attribute costs a
    ``Module.__getattr__`` call, and ``weight.t()`` a view op, on every use otherwise.

    The tensors are the layer's own parameters (and a transposed view of its weight), so the
    binding follows every in-place update (optimiser steps, ``load_state_dict``); a layer whose
    parameters are replaced by new tensors needs binding again.
    """

    weight: torch.Tensor
    """(out, in)"""
    weight_t: torch.Tensor
    """(in, out): a view of ``weight``"""
    bias: torch.Tensor


def linears(module: nn.Module) -> list[BoundLinear]:
    """The ``nn.Linear`` layers of a Linear-ReLU ``nn.Sequential`` (checked to be just that),
    bound (:class:`BoundLinear`) for the passes of this module."""
    layers = []
    for m in module:
        if isinstance(m, nn.Linear):
            layers.append(bind(m))
        elif not isinstance(m, nn.ReLU):
            raise TypeError(f"hand-written gradients cover Linear and ReLU layers, got {m}")
    return layers


def bind(layer: nn.Linear) -> BoundLinear:
    """``layer``'s parameters as a :class:`BoundLinear`."""
    with torch.no_grad():
        return BoundLinear(layer.weight, layer.weight.t(), layer.bias)


@graph_free
def linear_stack_forward(layers: Sequence[BoundLinear], x: torch.Tensor, relu_last: bool
                         ) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """``x`` through Linear layers with ReLU between them (and after the last if ``relu_last``).

    Returns the output and the input of every layer (what the backward pass needs).
    """
    inputs = []
    h = x
    last = len(layers) - 1
    for index, layer in enumerate(layers):
        inputs.append(h)
        h = torch.addmm(layer.bias, h, layer.weight_t)
        if index < last or relu_last:
            h = h.relu_()  # in place: the pre-activation is not needed, its memory stays hot
    return h, inputs


@graph_free
def linear_stack_backward(layers: Sequence[BoundLinear], inputs: list[torch.Tensor],
                          output: torch.Tensor, grad: torch.Tensor, relu_last: bool,
                          rows: int | None = None, input_grad: bool = False,
                          out: Sequence[torch.Tensor] | None = None
                          ) -> tuple[list[torch.Tensor], torch.Tensor | None]:
    """The gradients of every layer from ``grad`` = dL/d(output) of :func:`linear_stack_forward`.

    Returns ``([dW_0, db_0, dW_1, db_1, ...], dL/dx or None)``: the layers' parameters in their
    ``parameters()`` order. ``rows`` limits the pass to the first rows of the batch the forward
    saw (the rest had no gradient); dL/dx is computed when ``input_grad``. ``out`` may give a
    tensor per parameter to write its gradient into (e.g. views of an optimiser's flat gradient
    buffer, :attr:`skilllib.train.fast.adam.FusedAdamStep.grads`).
    """
    # with ``out`` the gradients land in it (the very list is returned)
    grads = out if out is not None else [None] * (2 * len(layers))
    n = grad.shape[0] if rows is None else rows
    if relu_last:
        grad = _relu_backward(grad, output[:n], 0.0)
    for index in range(len(layers) - 1, -1, -1):
        layer, h = layers[index], inputs[index][:n]
        grads[2 * index] = torch.mm(grad.t(), h, out=grads[2 * index] if out else None)
        grads[2 * index + 1] = torch.sum(grad, dim=0, out=grads[2 * index + 1] if out else None)
        if index == 0 and not input_grad:
            return grads, None
        grad = torch.mm(grad, layer.weight)
        if index > 0:
            grad = _relu_backward(grad, h, 0.0)  # h is the previous layer's ReLU output
    return grads, grad


def stacked_mlp(weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor],
                x: torch.Tensor, n: int) -> torch.Tensor:
    """:func:`stacked_forward`'s output through autograd (for callers outside the training
    step, e.g. SB3 code that calls a critic): (n, B, out)."""
    h = x.unsqueeze(0).expand(n, -1, -1)
    last = len(weights) - 1
    for index, (w, b) in enumerate(zip(weights, biases)):
        h = torch.baddbmm(b, h, w)
        if index < last:
            h = torch.relu(h)
    return h


@graph_free
def stacked_forward(weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor],
                    x: torch.Tensor, n: int) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """``n`` MLPs with stacked weights (n, in, out) on one shared input (B, in): (n, B, out).

    ReLU between layers, none after the last. Returns the output and each layer's input.
    """
    inputs = []
    h = x.unsqueeze(0).expand(n, -1, -1)
    last = len(weights) - 1
    for index, (w, b) in enumerate(zip(weights, biases)):
        inputs.append(h)
        if w.shape[2] <= NARROW:
            # (W^T h^T)^T: the batched product with a narrow output is several times slower
            # than its transpose here (MKL's small-N path); a view of the same values
            h = torch.baddbmm(b.transpose(1, 2), w.transpose(1, 2), h.transpose(1, 2))
            h = h.transpose(1, 2)
        else:
            h = torch.baddbmm(b, h, w)
        if index < last:
            h = h.relu_()
    return h, inputs


@graph_free
def stacked_backward(weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor],
                     inputs: list[torch.Tensor], grad: torch.Tensor, weight_grads: bool = True,
                     input_grad: bool = False,
                     weights_t: Sequence[torch.Tensor] | None = None,
                     out: Sequence[torch.Tensor] | None = None
                     ) -> tuple[list[torch.Tensor], torch.Tensor | None]:
    """Backward of :func:`stacked_forward` from ``grad`` (n, B, out).

    Returns ``([dW_0, dW_1, ..., db_0, db_1, ...] or [], dL/dx or None)``: the weight gradients
    when ``weight_grads`` (weights first, then biases, as a :class:`StackedCritic` registers
    them), and when ``input_grad`` dL/dx (B, in), summed over the n networks sharing the input.
    ``weights_t`` may pass the weights' transposes (n, out, in), bound once; the first may keep
    only some input columns (n, out, k), and dL/dx is then (B, k) for those columns. ``out``
    may give a tensor per parameter to write its gradient into.
    """
    layers = len(weights)
    if not weight_grads:
        grads = []
    else:  # with ``out`` the gradients land in it (the very list is returned)
        grads = out if out is not None else [None] * (2 * layers)
    if weights_t is None:
        weights_t = [w.transpose(1, 2) for w in weights]
    for index in range(layers - 1, -1, -1):
        h = inputs[index]
        if weight_grads:
            if grad.shape[2] <= NARROW:  # as the forward: (grad^T h)^T
                if out and grad.shape[2] == 1:  # (n, 1, in) is (n, in, 1)'s memory
                    torch.bmm(grad.transpose(1, 2), h, out=grads[index].view(len(h), 1, -1))
                else:  # bmm into a transposed view of ``out`` would copy at several times the cost
                    dw = torch.bmm(grad.transpose(1, 2), h).transpose(1, 2)
                    grads[index] = grads[index].copy_(dw) if out else dw
            else:
                grads[index] = torch.bmm(h.transpose(1, 2), grad,
                                         out=grads[index] if out else None)
            grads[layers + index] = torch.sum(grad, dim=1, keepdim=True,
                                              out=grads[layers + index] if out else None)
        if index == 0 and not input_grad:
            return grads, None
        if grad.shape[2] == 1:
            grad = torch.mul(grad, weights_t[index])  # an outer product: one multiply each
        else:
            grad = torch.bmm(grad, weights_t[index])
        if index > 0:
            grad = _relu_backward(grad, h, 0.0)
    return grads, grad.sum(dim=0)
