"""Training metrics summed as tensors and turned into floats only when they are read.

A ``.item()`` per gradient step forces a conversion (and, on an accelerator, a synchronisation)
per value; summing tensors and converting once per ``train()`` call costs a few additions.
"""

from __future__ import annotations

import torch

__all__ = ["LogAtDump", "MetricSums", "flush_hook_metrics", "folderless_logger"]


def folderless_logger(verbose: int = 0):
    """An SB3 logger that writes nowhere but stdout (when ``verbose``): without TensorBoard,
    SB3 configures its own logger on every ``learn()`` with an empty ``/tmp/SB3-<date>``
    folder, one left behind per training."""
    import sys

    from stable_baselines3.common.logger import HumanOutputFormat, Logger

    return Logger(None, [HumanOutputFormat(sys.stdout)] if verbose else [])


class MetricSums:
    """Per-key sums and counts of scalar tensors; :meth:`means` converts them all at once.

    ``add`` only keeps the value (a list append); the values are summed, in float64, when the
    sums are read.
    """

    CONSOLIDATE = 1024

    def __init__(self) -> None:
        self._sums: dict[str, torch.Tensor] = {}  # float64
        self._pending: dict[str, list[torch.Tensor]] = {}
        self.counts: dict[str, int] = {}

    def add(self, key: str, value: torch.Tensor) -> None:
        """Add one scalar (a tensor of one element, or a float); no computation here."""
        pending = self._pending.setdefault(key, [])
        pending.append(value)
        self.counts[key] = self.counts.get(key, 0) + 1
        if len(pending) >= self.CONSOLIDATE:
            self.sums  # noqa: B018 - sums what is pending, so long runs hold few tensors

    @property
    def sums(self) -> dict[str, torch.Tensor]:
        """float64 sums per key (a checkpoint stores them as Python floats without rounding)."""
        for key, values in self._pending.items():
            total = torch.stack([torch.as_tensor(v).detach().reshape(()) for v in values]).to(
                torch.float64).sum()
            self._sums[key] = self._sums[key] + total if key in self._sums else total
        self._pending.clear()
        return self._sums

    def means(self) -> dict[str, float]:
        """The mean of every key, as floats."""
        sums = self.sums
        if not sums:
            return {}
        keys = list(sums)
        values = torch.stack([sums[k] for k in keys]).tolist()
        return {k: v / self.counts[k] for k, v in zip(keys, values)}

    def clear(self) -> None:
        self._sums.clear()
        self._pending.clear()
        self.counts.clear()

    def state(self) -> dict[str, dict]:
        """JSON-ready sums and counts (for a checkpoint)."""
        sums = {k: float(v) for k, v in self.sums.items()}
        return {"sums": sums, "counts": dict(self.counts)}

    def load(self, state: dict[str, dict]) -> None:
        """Restore :meth:`state`."""
        self._pending.clear()
        self._sums = {k: torch.tensor(v, dtype=torch.float64) for k, v in state["sums"].items()}
        self.counts = {k: int(v) for k, v in state["counts"].items()}


def flush_hook_metrics(model, replay_buffer) -> None:
    """Log the metrics a replay buffer's batch hook summed since the last call, if it has any."""
    hook = getattr(replay_buffer, "batch_hook", None)
    if hook is not None and hasattr(hook, "flush_metrics"):
        for key, value in hook.flush_metrics().items():
            model.logger.record(key, value)


class LogAtDump:
    """Mixin for an SB3 algorithm whose ``train()`` adds to ``self.train_metrics``.

    SB3 records losses in every ``train()`` call (once per collection round here) and writes
    the last values when it dumps its logs; this records, right before each dump, the means
    over every gradient step since the previous dump (and the replay hook's metrics), which is
    both cheaper and more informative.
    """

    @property
    def train_metrics(self) -> MetricSums:
        if not hasattr(self, "_train_metric_sums"):
            self._train_metric_sums = MetricSums()
        return self._train_metric_sums

    def dump_logs(self) -> None:
        for key, value in self.train_metrics.means().items():
            self.logger.record(key, value)
        self.train_metrics.clear()
        flush_hook_metrics(self, self.replay_buffer)
        super().dump_logs()
