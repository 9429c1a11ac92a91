"""Training metrics summed as tensors and turned into floats only when they are read.

A ``.item()`` per gradient step forces a conversion (and, on an accelerator, a synchronisation)
per value; summing tensors and converting once per ``train()`` call costs a few additions.
"""

from __future__ import annotations

from collections.abc import Callable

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

    ``add`` only keeps the value (a list append); ``defer`` keeps a step's raw tensors for a
    function that computes that step's metrics later, for many steps in one batched pass (on
    small batches every torch op costs microseconds, whatever its size). The values are summed,
    in float64, when the sums are read.
    """

    CONSOLIDATE = 1024

    def __init__(self) -> None:
        self._sums: dict[str, torch.Tensor] = {}  # float64
        self._pending: dict[str, list[torch.Tensor]] = {}
        self._deferred: dict[Callable[..., dict[str, torch.Tensor]],
                             list[tuple[torch.Tensor, ...]]] = {}
        self._n_deferred = 0
        self._counts: dict[str, int] = {}

    def add(self, key: str, value: torch.Tensor) -> None:
        """Add one scalar (a tensor of one element, or a float); no computation here."""
        pending = self._pending.setdefault(key, [])
        pending.append(value)
        if len(pending) >= self.CONSOLIDATE:
            self.sums  # noqa: B018 - sums what is pending, so long runs hold few tensors

    def defer(self, reduce: Callable[..., dict[str, torch.Tensor]], *tensors: torch.Tensor
              ) -> None:
        """Add the metrics ``reduce`` computes from one step's ``tensors``, later.

        ``reduce`` receives every argument stacked over the kept steps, (K, *shape), and returns
        ``{key: (K,) values}``, one value per step. The tensors must keep their shape from step
        to step and must not be changed in place afterwards (they are read when summed).
        """
        self._deferred.setdefault(reduce, []).append(tensors)
        self._n_deferred += 1
        if self._n_deferred >= self.CONSOLIDATE:
            self.sums  # noqa: B018

    @property
    def counts(self) -> dict[str, int]:
        """How many values each key has summed (pending and deferred ones included)."""
        self.sums  # noqa: B018 - counts what is pending
        return self._counts

    def _accumulate(self, key: str, total: torch.Tensor, count: int) -> None:
        self._sums[key] = self._sums[key] + total if key in self._sums else total
        self._counts[key] = self._counts.get(key, 0) + count

    @property
    def sums(self) -> dict[str, torch.Tensor]:
        """float64 sums per key (a checkpoint stores them as Python floats without rounding)."""
        with torch.no_grad():
            for key, values in self._pending.items():
                total = torch.stack([torch.as_tensor(v).detach().reshape(()) for v in values]
                                    ).to(torch.float64).sum()
                self._accumulate(key, total, len(values))
            self._pending.clear()
            for reduce, steps in self._deferred.items():
                stacked = [torch.stack(column) for column in zip(*steps)]
                for key, values in reduce(*stacked).items():
                    self._accumulate(key, values.detach().to(torch.float64).sum(), len(steps))
            self._deferred.clear()
            self._n_deferred = 0
        return self._sums

    def means(self) -> dict[str, float]:
        """The mean of every key, as floats."""
        sums = self.sums
        if not sums:
            return {}
        keys = list(sums)
        values = torch.stack([sums[k] for k in keys]).tolist()
        return {k: v / self._counts[k] for k, v in zip(keys, values)}

    def clear(self) -> None:
        self._sums.clear()
        self._pending.clear()
        self._deferred.clear()
        self._n_deferred = 0
        self._counts.clear()

    def state(self) -> dict[str, dict]:
        """JSON-ready sums and counts (for a checkpoint)."""
        sums = {k: float(v) for k, v in self.sums.items()}
        return {"sums": sums, "counts": dict(self._counts)}

    def load(self, state: dict[str, dict]) -> None:
        """Restore :meth:`state`."""
        self._pending.clear()
        self._deferred.clear()
        self._n_deferred = 0
        self._sums = {k: torch.tensor(v, dtype=torch.float64) for k, v in state["sums"].items()}
        self._counts = {k: int(v) for k, v in state["counts"].items()}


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
