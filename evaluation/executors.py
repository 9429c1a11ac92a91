"""Executors for trial chunks: serial, a local process pool, or Ray (local or a cluster).

All three run the same task function on the same plain-data chunks and return results in chunk
order, so the same seeds give the same report whichever executor ran it. ``progress`` names a
tqdm bar (on stderr) that advances as chunks finish; None shows none.
"""

from __future__ import annotations

import importlib.util
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from tqdm.auto import tqdm

from skilllib.errors import MissingDependencyError
from skilllib.processes import die_with_parent

__all__ = ["EXECUTORS", "check_executor", "run_chunks"]

EXECUTORS = ("serial", "process", "ray")


def _serial(fn: Callable, chunks: Sequence[Any], workers: int | None, address: str | None,
            bar: tqdm) -> list[Any]:
    out = []
    for chunk in chunks:
        out.append(fn(chunk))
        bar.update()
    return out


def _process(fn: Callable, chunks: Sequence[Any], workers: int | None, address: str | None,
             bar: tqdm) -> list[Any]:
    workers = workers or os.cpu_count() or 1
    # spawn, not fork: onnxruntime and torch thread pools do not survive a fork
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(chunks)) or 1,
                             mp_context=context, initializer=die_with_parent) as pool:
        futures = {pool.submit(fn, chunk): index for index, chunk in enumerate(chunks)}
        out: list[Any] = [None] * len(chunks)
        for future in as_completed(futures):
            out[futures[future]] = future.result()
            bar.update()
        return out


def _ray(fn: Callable, chunks: Sequence[Any], workers: int | None, address: str | None,
         bar: tqdm) -> list[Any]:
    import ray
    started_here = not ray.is_initialized()
    if started_here:
        options = {"address": address} if address else {"num_cpus": workers or os.cpu_count()}
        ray.init(ignore_reinit_error=True, include_dashboard=False, log_to_driver=False,
                 **options)
    try:
        remote = ray.remote(num_cpus=1)(fn)
        refs = [remote.remote(chunk) for chunk in chunks]
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            bar.update(len(done))
        return ray.get(refs)
    finally:
        if started_here:
            ray.shutdown()


_RUNNERS = {"serial": _serial, "process": _process, "ray": _ray}


def check_executor(executor: str) -> None:
    """Refuse an unknown executor (ValueError) or one whose package is missing
    (:class:`~skilllib.errors.MissingDependencyError`), before any work starts."""
    if executor not in _RUNNERS:
        raise ValueError(f"unknown executor {executor!r}; known: {', '.join(EXECUTORS)}")
    if executor == "ray" and importlib.util.find_spec("ray") is None:
        raise MissingDependencyError("--executor ray needs Ray, which is not installed: "
                                     "pip install 'skilllib[ray]'")


def run_chunks(fn: Callable, chunks: Sequence[Any], executor: str = "process",
               workers: int | None = None, address: str | None = None,
               progress: str | None = None) -> list[Any]:
    """``[fn(chunk) for chunk in chunks]`` on the chosen executor, in chunk order."""
    check_executor(executor)
    if not chunks:
        return []
    with tqdm(total=len(chunks), desc=progress, unit="chunk", disable=progress is None,
              leave=False) as bar:
        return _RUNNERS[executor](fn, chunks, workers, address, bar)
