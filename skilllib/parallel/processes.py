"""Worker processes that end with the process that started them.

``ProcessPoolExecutor`` workers outlive a parent that is killed (SIGTERM, SIGKILL): a stopped
``skilllib ship`` or ``table1`` would leave trainings running on every core. On Linux each
worker asks the kernel for SIGTERM when its parent dies (``prctl(PR_SET_PDEATHSIG)``); on other
systems nothing changes.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

__all__ = ["die_with_parent", "worker_init"]

PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """Have this process receive SIGTERM when its parent exits (Linux; a no-op elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() == 1:  # the parent died before the request took effect
        os.kill(os.getpid(), signal.SIGTERM)


def worker_init(parent_watch: bool = True) -> None:
    """A worker of a grid: one thread for torch and OpenMP (the networks are small: more threads
    only contend with the other workers), and, with ``parent_watch``, an end with its parent."""
    if parent_watch:
        die_with_parent()
    os.environ["OMP_NUM_THREADS"] = "1"  # read by torch when it is first imported
    torch = sys.modules.get("torch")
    if torch is not None:  # a reused worker (Ray) may have imported it already
        torch.set_num_threads(1)
