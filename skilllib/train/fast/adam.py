"""Adam steps without ``torch.optim``'s per-call Python overhead, on one flat buffer.

On the small networks of this project a ``torch.optim.Adam(fused=True).step()`` spends ~150 µs
in Python (grouping tensors by device, reading state) around a ~15 µs fused kernel, and it runs
three or four times per gradient step; the kernel itself costs a few microseconds more per
tensor it updates. :class:`FusedAdamStep` keeps the optimiser (its state, ``state_dict`` and
learning-rate schedule stay torch's and SB3's) and calls the same kernel,
``torch._fused_adam_``, once, on one flat buffer that holds every parameter (each parameter's
data is a view of it, as are its moments): the same update, bit for bit.
"""

from __future__ import annotations

import torch

__all__ = ["FusedAdamStep", "flatten_into_one"]


def flatten_into_one(tensors: list[torch.Tensor]) -> torch.Tensor:
    """One contiguous buffer holding ``tensors``' values, each tensor's data made a view of it.

    The tensors keep their identity, shape and values (a ``Parameter`` stays the module's
    parameter), so whatever updates them in place, or reads them, sees the buffer, and one
    kernel on the buffer updates them all. A view taken of a tensor before this call still
    reads the old storage: flatten first, then bind views.
    """
    with torch.no_grad():
        flat = torch.cat([t.detach().reshape(-1) for t in tensors])
        offset = 0
        for t in tensors:
            size = t.numel()
            t.data = flat[offset:offset + size].view_as(t)
            offset += size
    return flat


class FusedAdamStep:
    """``step()`` and ``zero_grad()`` of one ``torch.optim.Adam(fused=True)`` optimiser, fast.

    The parameters are moved into one flat buffer when this is built (:func:`flatten_into_one`;
    build it before binding views of them). The first step (and any step after the optimiser's
    state was replaced, e.g. by ``load_state_dict`` on resume) runs ``optimizer.step()`` itself,
    which creates the state, and the moments are then flattened the same way; later steps call
    the fused kernel once on the flat buffers. Every parameter must have a gradient when
    ``step()`` runs: passed in, or in its ``.grad``.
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
        self.flat = flatten_into_one(self.params)
        self._flat_grad = torch.zeros_like(self.flat)
        #: views of one flat gradient buffer shaped as the parameters: a backward pass that
        #: writes its gradients into them saves :meth:`step` gathering them
        self.grads: list[torch.Tensor] = []
        offset = 0
        for p in self.params:
            self.grads.append(self._flat_grad[offset:offset + p.numel()].view_as(p))
            offset += p.numel()
        self._state: list[torch.Tensor] | None = None

    def zero_grad(self) -> None:
        """Set every gradient to None (``zero_grad(set_to_none=True)``)."""
        for p in self.params:
            p.grad = None

    def _bound(self) -> bool:
        if self._state is None:
            return False
        first = self.optimizer.state.get(self.params[0])
        return first is not None and first.get("exp_avg") is self._first_exp_avg

    def step(self, grads: list[torch.Tensor] | None = None) -> None:
        """One Adam update of every parameter from ``grads`` (in the parameters' order; when
        they are :attr:`grads` themselves, already in the flat buffer) or, when None, from each
        parameter's ``.grad``."""
        if grads is not None and len(grads) != len(self.params):
            raise ValueError(f"{len(grads)} gradients for {len(self.params)} parameters")
        if not self._bound():
            if grads is not None:
                for p, g in zip(self.params, grads):
                    p.grad = g
            self.optimizer.step()
            states = [self.optimizer.state[p] for p in self.params]
            # every parameter's step count becomes a view into one tensor, so one add_ counts
            # them all; torch's own step() (after a load_state_dict) still adds to each view
            self._counter = torch.stack([s["step"] for s in states])
            for i, state in enumerate(states):
                state["step"] = self._counter[i]
            moments = [[s["exp_avg"] for s in states], [s["exp_avg_sq"] for s in states]]
            self._state = [flatten_into_one(m) for m in moments]
            self._first_exp_avg = states[0]["exp_avg"]
            self._step = [self._counter[0]]
            return
        if self.params[0].data_ptr() != self.flat.data_ptr():
            # an update of the flat buffer would no longer reach the parameters: refuse (the
            # first stands for all: .to() or an assigning load replaces every one)
            raise RuntimeError("FusedAdamStep: the parameters' data were replaced after it was "
                               "built (e.g. .to() another device or dtype, or load_state_dict "
                               "with assign=True); build the step (and the model's bindings) "
                               "again")
        group = self.group
        beta1, beta2 = group["betas"]
        self._counter.add_(1)
        if grads is None:
            grads = [p.grad for p in self.params]
        if grads is self.grads:
            flat_grad = self._flat_grad
        else:
            flat_grad = torch.cat([g.reshape(-1) for g in grads])
        torch._fused_adam_([self.flat], [flat_grad], [self._state[0]], [self._state[1]],
                           [], self._step, amsgrad=False, lr=group["lr"], beta1=beta1,
                           beta2=beta2, weight_decay=group["weight_decay"], eps=group["eps"],
                           maximize=False, grad_scale=None, found_inf=None)
