"""Parallel work: one executor layer (serial, process pool, Ray) for every grid of jobs.

See :mod:`skilllib.parallel.executors` for the model (jobs, what they read and write, how
files travel on a cluster) and :mod:`skilllib.parallel.processes` for the worker processes.
"""

from skilllib.parallel.executors import (
                                         EXECUTORS,
                                         Executor,
                                         Job,
                                         check_executor,
                                         run_chunks,
                                         run_jobs,
)
from skilllib.parallel.processes import die_with_parent, worker_init
from skilllib.parallel.transfer import LibraryPart

__all__ = ["EXECUTORS", "Executor", "Job", "LibraryPart", "check_executor", "die_with_parent",
           "run_chunks", "run_jobs", "worker_init"]
