"""Several seeds of one recipe at once: one job per seed, one torch thread each.

A run of this project's small networks keeps one core busy (more threads do not speed up its
many small matmuls), so ``jobs`` workers train ``jobs`` seeds in about the time of one. Each
seed writes its own run folder, exactly as a single ``SkillTrainer`` run does; the jobs run on
any :class:`~skilllib.parallel.Executor` (on Ray the run folder comes back to the driver).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from skilllib.errors import InvalidInputError
from skilllib.parallel import Executor, Job
from skilllib.train.config import SkillConfig

__all__ = ["one_torch_thread", "train_one", "train_seeds"]


class one_torch_thread:
    """A context in which torch uses one thread (restored after): a training beside others."""

    def __enter__(self) -> None:
        import torch

        self.threads = torch.get_num_threads()
        torch.set_num_threads(1)

    def __exit__(self, *exc) -> None:
        import torch

        torch.set_num_threads(self.threads)


def train_one(config_json: str, out: str | None = None, progress_bar: bool = False) -> dict:
    """Train one config (as JSON) into the run folder ``out``; the metrics, with ``run_dir`` and
    ``seed``. A top-level function of plain arguments, so any executor can run it."""
    from skilllib.train.trainer import SkillTrainer

    config = SkillConfig.from_dict(json.loads(config_json))
    with one_torch_thread():
        trainer = SkillTrainer(config, run_dir=out)
        metrics = trainer.train(progress_bar=progress_bar)
    return {"run_dir": out, "seed": config.seed, **metrics}


def train_seeds(configs: list[SkillConfig], run_dirs: list[str | Path], jobs: int = 1,
                progress_bar: bool = False,
                on_done: Callable[[dict[str, Any]], None] | None = None,
                executor: Executor | None = None) -> list[dict[str, Any]]:
    """Train every config (one per seed) into its run folder, ``jobs`` at a time.

    ``executor`` (default: a process pool of ``jobs`` workers; serial for one job) runs them,
    one torch thread per training (the networks are small: more threads only contend, and two
    trainings side by side then slow each other down several times). ``on_done(result)`` is
    called as each finishes, its run folder in place. Results come back in ``configs``' order,
    each with the driver's ``run_dir``.
    """
    if len(configs) != len(run_dirs):
        raise InvalidInputError(f"{len(configs)} configs but {len(run_dirs)} run folders")
    if int(jobs) != jobs or jobs < 1:
        raise InvalidInputError(f"jobs must be an integer >= 1, got {jobs!r}")
    executor = executor or Executor("serial" if jobs == 1 else "process", jobs)
    tasks = [Job(train_one, {"config_json": c.to_json(),
                             "progress_bar": progress_bar and executor.kind == "serial"},
                 writes=str(d)) for c, d in zip(configs, run_dirs)]

    def finished(index: int, result: dict) -> None:
        result["run_dir"] = str(run_dirs[index])  # the driver's folder, wherever it ran
        if on_done:
            on_done(result)

    return executor.run(tasks, on_done=finished)
