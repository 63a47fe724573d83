"""Worker processes that end with the process that started them.

A worker blocked on a pipe or a queue does not notice that its parent died: a
``ProcessPoolExecutor`` worker waits on its call queue for ever, and a ``fork``-started
:class:`~vltsafe_bench.envs.vector.SlicedVectorEnv` worker never reads EOF, because it and its
siblings hold copies of the parent's pipe ends. After a ``kill -9`` of the parent such workers
would live on, holding memory and a CPU share each.

:func:`exit_with_parent`, called first thing in a worker (the worker loop or the pool's
initializer), starts a daemon thread that polls ``os.getppid()`` every :data:`PARENT_POLL_S`
seconds and ends the worker with ``os._exit(ORPHAN_EXIT_CODE)`` once it changes: when a parent
dies, the kernel hands its children to another process (init or a subreaper).

Polling rather than Linux's ``prctl(PR_SET_PDEATHSIG)``: the death signal fires when the *thread*
that started the child exits, not the process, so workers started from a short-lived thread would
be killed while their parent lives on; polling works per process and on every platform, for one
cheap system call per poll.
"""
from __future__ import annotations

import os
import threading
import time

__all__ = ["ORPHAN_EXIT_CODE", "PARENT_POLL_S", "exit_with_parent"]

PARENT_POLL_S = 0.2
"""Seconds between two checks of the parent (a worker outlives its parent by at most this)."""
ORPHAN_EXIT_CODE = 1
"""Exit status of a worker that ended because its parent died."""


def exit_with_parent(poll_s: float = PARENT_POLL_S) -> threading.Thread:
    """End this process (``os._exit``) soon after its parent process dies.

    Call it in the worker, as early as possible: the parent it watches is the one it has at the
    call (a parent that died between starting the worker and this call goes unnoticed). Returns
    the watching daemon thread.
    """
    parent = os.getppid()
    thread = threading.Thread(target=_watch, args=(parent, float(poll_s)), name="exit-with-parent",
                              daemon=True)
    thread.start()
    return thread


def _watch(parent: int, poll_s: float) -> None:
    while os.getppid() == parent:
        time.sleep(poll_s)
    os._exit(ORPHAN_EXIT_CODE)
