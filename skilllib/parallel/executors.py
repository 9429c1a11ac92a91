"""One executor layer for every grid: serial, a local process pool, or Ray (local or a cluster).

Every parallel command (``train --seeds``, ``ship``, ``meta ship``, ``table1``, ``evaluate``,
``downstream``) describes its work as :class:`Job` s, plain data and a top-level function, and
runs them through :func:`run_jobs`. A job names the folders it reads (``reads``: a folder, or
some versions of a skill library as a :class:`~skilllib.parallel.transfer.LibraryPart`) and the
one it writes (``writes``). Serially and in a process pool those are the driver's own paths; on
Ray they travel as archives through Ray's object store (the inputs once per distinct folder,
the written folder back with the result), so a cluster needs no shared filesystem, only
skilllib (and a user's env module) installed on every node.

Results come back in job order whichever executor ran them, so the same seeds give the same
numbers; ``on_done`` sees each as it finishes. A job that fails stops none of the others: every
other job runs to its end (and ``on_done`` sees it), then the first failure is raised, with a
note of how many failed.
"""

from __future__ import annotations

import importlib.util
import multiprocessing
import os
import tempfile
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from skilllib.errors import InvalidInputError, MissingDependencyError
from skilllib.parallel.processes import worker_init
from skilllib.parallel.transfer import (
    LibraryPart,
    merge_into,
    pack_folder,
    pack_library_part,
    unpack,
)

__all__ = ["EXECUTORS", "Executor", "Job", "check_executor", "run_chunks", "run_jobs"]

EXECUTORS = ("serial", "process", "ray")


@dataclass(frozen=True)
class Job:
    """One unit of work: ``fn(**kwargs, **reads, out=writes)``, ``fn`` a top-level function.

    ``reads`` maps keyword names to a folder (``str`` / ``Path``) or a
    :class:`~skilllib.parallel.transfer.LibraryPart`; the function receives a local path for
    each. ``writes`` is the driver's folder for the job's files, handed to the function as
    ``out`` (on Ray: a fresh local folder whose files are moved into ``writes`` when the job is done).
    """

    fn: Callable[..., Any]
    kwargs: dict[str, Any] = field(default_factory=dict)
    reads: dict[str, str | Path | LibraryPart] = field(default_factory=dict)
    writes: str | Path | None = None


@dataclass(frozen=True)
class Executor:
    """Where jobs run: ``kind`` serial | process | ray, ``jobs`` at once (None: every core, or
    every CPU of the Ray cluster), ``address`` of a Ray cluster (None: ``RAY_ADDRESS``, then a
    cluster started on this machine with ``ray start``, else a new local one)."""

    kind: str = "process"
    jobs: int | None = None
    address: str | None = None

    def __post_init__(self) -> None:
        check_executor(self.kind)
        if self.jobs is not None and (int(self.jobs) != self.jobs or self.jobs < 1):
            raise InvalidInputError(f"jobs must be an integer >= 1, got {self.jobs!r}")
        if self.address is not None and self.kind != "ray":
            raise InvalidInputError(f"a Ray address ({self.address!r}) needs the ray executor, "
                                    f"not {self.kind!r}")

    def run(self, jobs: Sequence[Job], progress: str | None = None,
            on_done: Callable[[int, Any], None] | None = None) -> list[Any]:
        """Every job's result, in job order (see :func:`run_jobs`)."""
        return run_jobs(jobs, self, progress, on_done)


def check_executor(kind: str) -> None:
    """Refuse an unknown executor (ValueError) or one whose package is missing
    (:class:`~skilllib.errors.MissingDependencyError`), before any work starts."""
    if kind not in EXECUTORS:
        raise InvalidInputError(f"unknown executor {kind!r}; known: {', '.join(EXECUTORS)}")
    if kind == "ray" and importlib.util.find_spec("ray") is None:
        raise MissingDependencyError("--executor ray needs Ray, which is not installed: "
                                     "pip install 'skilllib[ray]'")


def _local_call(job: Job) -> Any:
    """A job where the driver's paths are the worker's (serially or in a process pool)."""
    reads = {key: value.root if isinstance(value, LibraryPart) else str(value)
             for key, value in job.reads.items()}
    out = {} if job.writes is None else {"out": str(job.writes)}
    return job.fn(**job.kwargs, **reads, **out)


def _serial(jobs: Sequence[Job], executor: Executor, finished, failed) -> None:
    for index, job in enumerate(jobs):
        try:
            result = _local_call(job)
        except Exception as err:  # the others still run; run_jobs raises it at the end
            failed(index, err)
            continue
        finished(index, result)


def _process(jobs: Sequence[Job], executor: Executor, finished, failed) -> None:
    workers = min(executor.jobs or os.cpu_count() or 1, len(jobs))
    # spawn, not fork: onnxruntime and torch thread pools do not survive a fork
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context,
                             initializer=worker_init) as pool:
        futures = {pool.submit(_local_call, job): index for index, job in enumerate(jobs)}
        for future in as_completed(futures):
            try:
                result = future.result()
            except Exception as err:
                failed(futures[future], err)
                continue
            finished(futures[future], result)


def _ray_call(fn: Callable, kwargs: dict, reads: dict, wants_out: bool) -> tuple[Any, bytes | None]:
    """A job on a Ray worker: its reads unpacked into a scratch folder, its ``out`` packed back."""
    import ray

    worker_init(parent_watch=False)
    with tempfile.TemporaryDirectory(prefix="skilllib-job-") as scratch:
        local = {key: str(unpack(ray.get(ref), Path(scratch) / "reads" / key))
                 for key, ref in reads.items()}
        out = Path(scratch) / "out"
        if wants_out:
            out.mkdir()
        result = fn(**kwargs, **local, **({"out": str(out)} if wants_out else {}))
        return result, pack_folder(out) if wants_out else None


def _connect(address: str | None) -> bool:
    """``ray.init`` unless Ray already runs in this process; whether this call started it.

    No ``num_cpus``: Ray refuses it when it connects to a cluster (``address``, ``RAY_ADDRESS``
    or one started here with ``ray start``), and a new local instance takes every core, of
    which ``Executor.jobs`` bounds the tasks in flight.
    """
    import ray

    if ray.is_initialized():
        return False
    ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    return True


def _ray(jobs: Sequence[Job], executor: Executor, finished, failed) -> None:
    import ray

    started = _connect(executor.address)
    try:
        remote = ray.remote(num_cpus=1)(_ray_call)
        packed: dict[Any, Any] = {}  # each distinct input once in the object store

        def ref(value) -> Any:
            key = value if isinstance(value, LibraryPart) else str(Path(value).resolve())
            if key not in packed:
                data = (pack_library_part(value) if isinstance(value, LibraryPart)
                        else pack_folder(value))
                packed[key] = ray.put(data)
            return packed[key]

        limit = executor.jobs or max(1, int(ray.cluster_resources().get("CPU", 1)))
        queue = list(enumerate(jobs))
        running: dict[Any, int] = {}
        while queue or running:
            while queue and len(running) < limit:
                index, job = queue.pop(0)
                reads = {key: ref(value) for key, value in job.reads.items()}
                running[remote.remote(job.fn, job.kwargs, reads, job.writes is not None)] = index
            done, _ = ray.wait(list(running), num_returns=1)
            index = running.pop(done[0])
            try:
                result, files = ray.get(done[0])
            except Exception as err:  # a RayTaskError: the job's own error inside
                failed(index, err)
                continue
            if files is not None:
                merge_into(files, jobs[index].writes)
            finished(index, result)
    finally:
        if started:
            ray.shutdown()


_RUNNERS = {"serial": _serial, "process": _process, "ray": _ray}


def run_jobs(jobs: Sequence[Job], executor: Executor | None = None, progress: str | None = None,
             on_done: Callable[[int, Any], None] | None = None) -> list[Any]:
    """Run every job on ``executor`` (default: a process per core); their results in job order.

    ``progress`` labels a tqdm bar on stderr (None: no bar); ``on_done(index, result)`` is
    called in the driver as each job finishes (its ``writes`` folder already in place). A job
    that raises stops none of the others: when every other job is done, the first failure (in
    job order) is raised, noted with how many failed and which.
    """
    executor = executor or Executor()
    results: list[Any] = [None] * len(jobs)
    if not jobs:
        return results
    failures: dict[int, Exception] = {}
    with tqdm(total=len(jobs), desc=progress, unit="job", disable=progress is None,
              leave=False) as bar:
        def finished(index: int, result: Any) -> None:
            results[index] = result
            bar.update()
            if on_done is not None:
                on_done(index, result)

        def failed(index: int, err: Exception) -> None:
            failures[index] = err
            bar.update()

        kind = "serial" if executor.kind == "process" and len(jobs) == 1 else executor.kind
        _RUNNERS[kind](jobs, executor, finished, failed)
    if failures:
        first = min(failures)
        err = failures[first]
        shown = ", ".join(str(i) for i in sorted(failures)[:20])
        err.add_note(f"{len(failures)} of {len(jobs)} jobs failed (job {shown}"
                     f"{', ...' if len(failures) > 20 else ''}); the others ran to their end")
        raise err
    return results


def run_chunks(fn: Callable, chunks: Iterable[Any], executor: str = "process",
               workers: int | None = None, address: str | None = None,
               progress: str | None = None) -> list[Any]:
    """``[fn(chunk) for chunk in chunks]`` on the chosen executor, in chunk order (jobs that
    read and write no folders)."""
    jobs = [Job(_chunk_call, {"fn": fn, "chunk": chunk}) for chunk in chunks]
    return run_jobs(jobs, Executor(executor, workers, address), progress)


def _chunk_call(fn: Callable, chunk: Any) -> Any:
    return fn(chunk)
