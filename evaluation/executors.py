"""Executors for trial chunks: serial, a local process pool, or Ray (local or a cluster).

All three run the same task function on the same plain-data chunks and return results in chunk
order, so the same seeds give the same report whichever executor ran it.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

__all__ = ["EXECUTORS", "run_chunks"]

EXECUTORS = ("serial", "process", "ray")


def _serial(fn: Callable, chunks: Sequence[Any], workers: int | None, address: str | None):
    return [fn(chunk) for chunk in chunks]


def _process(fn: Callable, chunks: Sequence[Any], workers: int | None, address: str | None):
    workers = workers or os.cpu_count() or 1
    # spawn, not fork: onnxruntime and torch thread pools do not survive a fork
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(chunks)) or 1,
                             mp_context=context) as pool:
        return list(pool.map(fn, chunks))


def _ray(fn: Callable, chunks: Sequence[Any], workers: int | None, address: str | None):
    try:
        import ray
    except ImportError:
        raise RuntimeError("the ray executor needs the optional extra: pip install 'skilllib[ray]'"
                           ) from None
    started_here = not ray.is_initialized()
    if started_here:
        options = {"address": address} if address else {"num_cpus": workers or os.cpu_count()}
        ray.init(ignore_reinit_error=True, include_dashboard=False, log_to_driver=False,
                 **options)
    try:
        remote = ray.remote(num_cpus=1)(fn)
        return ray.get([remote.remote(chunk) for chunk in chunks])
    finally:
        if started_here:
            ray.shutdown()


_RUNNERS = {"serial": _serial, "process": _process, "ray": _ray}


def run_chunks(fn: Callable, chunks: Sequence[Any], executor: str = "process",
               workers: int | None = None, address: str | None = None) -> list[Any]:
    """``[fn(chunk) for chunk in chunks]`` on the chosen executor, in chunk order."""
    if executor not in _RUNNERS:
        raise ValueError(f"unknown executor {executor!r}; known: {', '.join(EXECUTORS)}")
    if not chunks:
        return []
    return _RUNNERS[executor](fn, chunks, workers, address)
