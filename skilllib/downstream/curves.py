"""Learning curves on a downstream task: a policy evaluated as training passes checkpoints.

:class:`CheckpointCurve` is the one callback of every downstream learner (masters over a
library and SAC from scratch alike): a plain callable, which SB3's ``learn(callback=...)``
wraps itself, so the runtime needs no SB3 import.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["CheckpointCurve"]


class CheckpointCurve:
    """Evaluates the model being trained each time it passes a checkpoint's base env steps.

    ``evaluate(model)`` returns the point's figures (``{"success": ..., "return": ...}``);
    ``steps_per_timestep`` converts the learner's own timesteps into base env steps (a master's
    decision holds its primitive for ``hold`` base steps). ``points`` is the curve so far.
    """

    def __init__(self, evaluate: Callable[[Any], dict[str, float]], checkpoints: Sequence[int],
                 steps_per_timestep: int = 1):
        self.evaluate = evaluate
        self.scale = int(steps_per_timestep)
        self.pending = sorted(int(c) for c in checkpoints)
        self.points: list[dict[str, Any]] = []

    def __call__(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> bool:
        model = locals_["self"]
        while self.pending and model.num_timesteps * self.scale >= self.pending[0]:
            self.points.append({"steps": self.pending.pop(0), **self.evaluate(model)})
        return True  # never stops training
