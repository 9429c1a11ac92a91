"""The one seeding helper: python, numpy, torch, and gymnasium envs and their spaces."""

from __future__ import annotations

import random

import numpy as np

__all__ = ["seed_everything"]


def seed_everything(seed: int) -> np.random.Generator:
    """Seed python's ``random``, numpy's global state and torch (when installed).

    Returns a fresh ``numpy.random.Generator`` seeded with ``seed`` for the caller's own draws.
    """
    seed = int(seed)
    random.seed(seed)
    np.random.seed(seed % 2**32)
    try:
        import torch
    except ImportError:  # the runtime path runs without torch
        pass
    else:
        torch.manual_seed(seed)
    return np.random.default_rng(seed)
