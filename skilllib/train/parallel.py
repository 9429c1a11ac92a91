"""Several seeds of one recipe at once: one process per seed, one torch thread each.

A run of this project's small networks keeps one core busy (more threads do not speed up its
many small matmuls), so ``jobs`` processes train ``jobs`` seeds in about the time of one. Each
seed writes its own run folder, exactly as a single ``SkillTrainer`` run does.
"""

from __future__ import annotations

import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from skilllib.processes import die_with_parent
from skilllib.train.config import SkillConfig

__all__ = ["train_one", "train_seeds"]


def _worker_init() -> None:
    """A training worker: one torch thread, and it ends when its parent does."""
    import torch

    die_with_parent()
    torch.set_num_threads(1)


def train_one(config_json: str, run_dir: str | None, progress_bar: bool = False) -> dict:
    """Train one config (as JSON) into ``run_dir``; the metrics, with ``run_dir`` and ``seed``.

    A top-level function of plain arguments, so a spawned process can run it.
    """
    from skilllib.train.trainer import SkillTrainer

    config = SkillConfig.from_dict(json.loads(config_json))
    trainer = SkillTrainer(config, run_dir=run_dir)
    metrics = trainer.train(progress_bar=progress_bar)
    return {"run_dir": run_dir, "seed": config.seed, **metrics}


def train_seeds(configs: list[SkillConfig], run_dirs: list[str | Path | None], jobs: int = 1,
                progress_bar: bool = False, on_done=None) -> list[dict[str, Any]]:
    """Train every config (one per seed) into its run folder, ``jobs`` at a time.

    ``jobs`` 1 trains them one after the other in this process, more spawn that many worker
    processes; either way with one torch thread per training (the networks are small: more
    threads only contend, and two trainings side by side then slow each other down several
    times). ``on_done(result)`` is called as each finishes. Results come back in the order of
    ``configs``.
    """
    if len(configs) != len(run_dirs):
        raise ValueError(f"{len(configs)} configs but {len(run_dirs)} run folders")
    if int(jobs) != jobs or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    tasks = [(c.to_json(), None if d is None else str(d)) for c, d in zip(configs, run_dirs)]
    results: list[dict[str, Any]] = [None] * len(tasks)  # type: ignore[list-item]
    if jobs == 1 or len(tasks) == 1:
        import torch

        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            for index, (config_json, run_dir) in enumerate(tasks):
                results[index] = train_one(config_json, run_dir, progress_bar)
                if on_done:
                    on_done(results[index])
        finally:
            torch.set_num_threads(threads)
        return results
    # spawn, not fork: torch's thread pools do not survive a fork
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=context,
                             initializer=_worker_init) as pool:
        futures = {pool.submit(train_one, config_json, run_dir): index
                   for index, (config_json, run_dir) in enumerate(tasks)}
        for future in as_completed(futures):
            results[futures[future]] = future.result()
            if on_done:
                on_done(results[futures[future]])
    return results
