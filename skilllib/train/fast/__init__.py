"""The speed path of the trainer, in one room: the same SAC and discriminator updates with
hand-written gradients, fused Adam steps on flat buffers and bound tensors.

- :mod:`~skilllib.train.fast.passes`: forward and backward of Linear-ReLU stacks, plain and
  stacked (the twin critics);
- :mod:`~skilllib.train.fast.actor`: the squashed-Gaussian actor's sample, log-probability and
  gradients;
- :mod:`~skilllib.train.fast.critic`: :class:`StackedCritic`, both Box and Discrete critics;
- :mod:`~skilllib.train.fast.adam`: :class:`FusedAdamStep`, one fused kernel per optimiser;
- :mod:`~skilllib.train.fast.glue`: what the SB3 algorithms need around them;
- :mod:`~skilllib.train.fast.sac` and :mod:`~skilllib.train.fast.discrete_sac`: ``FastSAC`` and
  ``FastDiscreteSAC``, SB3's API.

The plain path is beside it: :class:`skilllib.train.sac.ReferenceSAC` (SB3's own SAC) and
:class:`skilllib.train.discrete_sac.DiscreteSAC`, with autograd and ``torch.optim``.
``SkillConfig.sac_impl`` picks one (:mod:`skilllib.train.impl`: ``auto`` falls back to the
reference where this torch lacks the private kernels the fast path calls).
"""

from __future__ import annotations

from skilllib.train.impl import SAC_IMPLS, kernels_ok, resolve_sac_impl

__all__ = ["SAC_IMPLS", "kernels_ok", "resolve_sac_impl"]
