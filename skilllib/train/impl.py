"""Which SAC update a trainer runs: ``SkillConfig.sac_impl`` resolved to ``fast`` or
``reference``, the check behind ``auto``, and what both paths share.

``fast`` is :mod:`skilllib.train.fast` (hand-written gradients, fused Adam steps on flat
buffers); ``reference`` is :class:`skilllib.train.sac.ReferenceSAC` (SB3's own SAC) and
:class:`skilllib.train.discrete_sac.DiscreteSAC`, with autograd and ``torch.optim``, and it
imports nothing of ``fast/``. ``"auto"`` runs :func:`kernels_ok` once and falls back to the
reference with one warning when the private torch kernels the fast path calls
(``torch._fused_adam_``, ``aten.threshold_backward``, ``aten.hardtanh_backward``) are missing
or disagree with autograd, so a new torch never breaks an install; the fast path looks those
kernels up on first use, never at import.
"""

from __future__ import annotations

import functools
import warnings

import torch

from skilllib.errors import InvalidInputError
from skilllib.train.config import SAC_IMPLS

__all__ = ["SAC_IMPLS", "kernels_ok", "resolve_sac_impl", "sac_class"]


def sac_class(impl: str, discrete: bool) -> type:
    """The SAC class of a resolved implementation (``fast`` or ``reference``) for a Box
    (``discrete`` False) or Discrete action space; the fast modules are imported only here, for
    the fast path."""
    if impl == "fast":
        if discrete:
            from skilllib.train.fast.discrete_sac import FastDiscreteSAC

            return FastDiscreteSAC
        from skilllib.train.fast.sac import FastSAC

        return FastSAC
    if discrete:
        from skilllib.train.discrete_sac import DiscreteSAC

        return DiscreteSAC
    from skilllib.train.sac import ReferenceSAC

    return ReferenceSAC


@functools.cache
def kernels_ok() -> tuple[bool, str]:
    """Whether the fast path's private torch kernels exist and agree with autograd and
    ``torch.optim.Adam`` on a tiny step (to 1e-5), and why not: ``(ok, reason)``. Run once."""
    try:
        from skilllib.train.fast.adam import FusedAdamStep
        from skilllib.train.fast.passes import bind, linear_stack_backward, linear_stack_forward

        g = torch.Generator().manual_seed(0)
        net = torch.nn.Sequential(torch.nn.Linear(3, 5), torch.nn.ReLU(), torch.nn.Linear(5, 2))
        twin = torch.nn.Sequential(torch.nn.Linear(3, 5), torch.nn.ReLU(), torch.nn.Linear(5, 2))
        twin.load_state_dict(net.state_dict())
        x, target = torch.randn(7, 3, generator=g), torch.randn(7, 2, generator=g)
        clamp = torch.ops.aten.hardtanh_backward.default(target, x[:, :2], -0.5, 0.5)
        if not torch.equal(clamp, target * ((x[:, :2] >= -0.5) & (x[:, :2] <= 0.5))):
            return False, "aten.hardtanh_backward disagrees with clamp's gradient"
        reference = torch.optim.Adam(twin.parameters(), lr=1e-2)
        step = FusedAdamStep(torch.optim.Adam(net.parameters(), lr=1e-2, fused=True))
        layers = [bind(net[0]), bind(net[2])]
        for _ in range(2):  # FusedAdamStep's first step is torch's own, the second its kernel
            reference.zero_grad()
            ((twin(x) - target).square().sum() / 2).backward()
            reference.step()
            with torch.no_grad():
                out, inputs = linear_stack_forward(layers, x, relu_last=False)
                grads, _ = linear_stack_backward(layers, inputs, out, out - target,
                                                 relu_last=False)
            step.step(grads)
        error = max(float((a - b).detach().abs().max()) for a, b in zip(net.parameters(),
                                                               twin.parameters()))
        if not error <= 1e-5:
            return False, f"the fast step differs from autograd and Adam by {error:.3g}"
    except (AttributeError, RuntimeError, TypeError, NotImplementedError) as exc:
        return False, f"{type(exc).__name__}: {exc}"
    return True, ""


def resolve_sac_impl(impl: str) -> str:
    """``"fast"`` or ``"reference"`` for a config's ``sac_impl``; ``"auto"`` is fast when
    :func:`kernels_ok`, else reference with one warning. ``"fast"`` on a torch without the
    kernels raises."""
    if impl not in SAC_IMPLS:
        raise InvalidInputError(f"unknown sac_impl {impl!r}; known: {', '.join(SAC_IMPLS)}")
    if impl == "reference":
        return impl
    ok, reason = kernels_ok()
    if ok:
        return "fast"
    if impl == "fast":
        raise RuntimeError(f"sac_impl 'fast' needs torch kernels this torch "
                           f"{torch.__version__} lacks or computes differently ({reason}); "
                           f"use sac_impl 'auto' or 'reference'")
    _warn_fallback(reason)
    return "reference"


@functools.cache
def _warn_fallback(reason: str) -> None:
    warnings.warn(f"skilllib: the fast SAC kernels are unavailable on torch {torch.__version__} "
                  f"({reason}); training with SB3's reference SAC (slower, the same update)",
                  RuntimeWarning, stacklevel=3)
