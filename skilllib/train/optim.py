"""Adam steps without ``torch.optim``'s per-call Python overhead.

On the small networks of this project a ``torch.optim.Adam(fused=True).step()`` spends ~150 µs
in Python (grouping tensors by device, reading state) around a ~15 µs fused kernel, and it runs
three or four times per gradient step. :class:`FusedAdamStep` keeps the optimiser (its state,
``state_dict`` and learning-rate schedule stay torch's and SB3's) and calls the same kernel,
``torch._fused_adam_``, on lists bound once: the same update, bit for bit.
"""

from __future__ import annotations

import torch

__all__ = ["FusedAdamStep"]


class FusedAdamStep:
    """``step()`` and ``zero_grad()`` of one ``torch.optim.Adam(fused=True)`` optimiser, fast.

    The first step (and any step after the optimiser's state was replaced, e.g. by
    ``load_state_dict`` on resume) runs ``optimizer.step()`` itself, which creates the state;
    later steps call the fused kernel on the bound state tensors directly. Every parameter must
    have a gradient when ``step()`` runs: passed in, or in its ``.grad``.
    """

    def __init__(self, optimizer: torch.optim.Adam):
        if not isinstance(optimizer, torch.optim.Adam) or len(optimizer.param_groups) != 1:
            raise TypeError(f"FusedAdamStep wraps an Adam with one param group, got {optimizer}")
        group = optimizer.param_groups[0]
        if not group.get("fused") or group["amsgrad"] or group["maximize"] or group.get(
                "decoupled_weight_decay", False):
            raise ValueError("FusedAdamStep needs Adam(fused=True) without amsgrad or maximize")
        self.optimizer = optimizer
        self.group = group
        self.params: list[torch.Tensor] = list(group["params"])
        self._state: list[list[torch.Tensor]] | None = None

    def zero_grad(self) -> None:
        """Set every gradient to None (``zero_grad(set_to_none=True)``)."""
        for p in self.params:
            p.grad = None

    def _bound(self) -> bool:
        if self._state is None:
            return False
        first = self.optimizer.state.get(self.params[0])
        return first is not None and first.get("exp_avg") is self._state[0][0]

    def step(self, grads: list[torch.Tensor] | None = None) -> None:
        """One Adam update of every parameter from ``grads`` (in the parameters' order) or,
        when None, from each parameter's ``.grad``."""
        if grads is not None and len(grads) != len(self.params):
            raise ValueError(f"{len(grads)} gradients for {len(self.params)} parameters")
        if not self._bound():
            if grads is not None:
                for p, g in zip(self.params, grads):
                    p.grad = g
            self.optimizer.step()
            states = [self.optimizer.state[p] for p in self.params]
            # every parameter's step count becomes a view into one tensor, so one add_ counts
            # them all (``_foreach_add_`` falls back to one add per 0-d CPU tensor, ~13 µs for
            # ten); torch's own step() (after a load_state_dict) still adds to each view once
            self._counter = torch.stack([s["step"] for s in states])
            for i, state in enumerate(states):
                state["step"] = self._counter[i]
            self._state = [[s["exp_avg"] for s in states], [s["exp_avg_sq"] for s in states],
                           [s["step"] for s in states]]
            return
        exp_avgs, exp_avg_sqs, steps = self._state
        group = self.group
        beta1, beta2 = group["betas"]
        self._counter.add_(1)
        if grads is None:
            grads = [p.grad for p in self.params]
        torch._fused_adam_(self.params, grads, exp_avgs, exp_avg_sqs,
                           [], steps, amsgrad=False, lr=group["lr"], beta1=beta1, beta2=beta2,
                           weight_decay=group["weight_decay"], eps=group["eps"],
                           maximize=False, grad_scale=None, found_inf=None)
