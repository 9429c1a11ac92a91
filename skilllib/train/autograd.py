"""What both SAC paths share around autograd."""

from __future__ import annotations

import functools
from collections.abc import Callable

import torch

__all__ = ["graph_free"]


def graph_free(fn: Callable) -> Callable:
    """``fn`` run without autograd: under ``torch.no_grad()`` when the caller has gradients
    enabled, as it is when the caller already disabled them (the training steps do, once);
    entering the context costs a few microseconds, a dozen times per gradient step otherwise."""

    @functools.wraps(fn)
    def run(*args, **kwargs):
        if torch.is_grad_enabled():
            with torch.no_grad():
                return fn(*args, **kwargs)
        return fn(*args, **kwargs)

    return run
