"""Work spread over the cores in threads.

:func:`usable_cpus`: how many CPUs this process may run on (what ``build --jobs 0``, the
default, starts workers for). :func:`threads`: how many threads a number of independent tasks
gets (the index's chunk writer and reader use it too). :func:`over_ranges`: in, a kernel compiled with
``nogil=True`` whose last two arguments are a half-open range ``lo, hi`` of the items
(frames, elements, blocks of rows) it handles, writing only those items' parts of its
outputs, and the number of items; out, nothing returned: the kernel has filled its outputs,
range by range, on one thread per core. Threads rather than processes: the kernels release
the GIL, so the ranges run side by side on the same arrays.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable

import numpy as np


def usable_cpus() -> int:
    """CPUs this process may run on: its affinity mask where the OS keeps one (``taskset`` or
    a container's cpuset may allow fewer than the machine has), else ``os.cpu_count()``; at
    least one."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):     # macOS and Windows have no affinity call
        return max(1, os.cpu_count() or 1)


def threads(n_tasks: int) -> int:
    """How many threads to give ``n_tasks`` independent tasks: one per usable CPU, at most one
    per task, at least one."""
    return max(1, min(n_tasks, usable_cpus()))


def over_ranges(kernel: Callable[..., Any], n: int, *args: Any, min_items: int) -> None:
    """``kernel(*args, lo, hi)`` over 0..n - 1, cut into one range per core, each of at least
    ``min_items`` items (fewer items: one call on this thread)."""
    parts = threads(n // max(1, min_items))
    if parts <= 1:
        kernel(*args, 0, n)
        return
    bounds = np.linspace(0, n, parts + 1).astype(np.int64)
    with ThreadPoolExecutor(max_workers=parts, thread_name_prefix="tangleidx-kernel") as pool:
        for job in [pool.submit(kernel, *args, int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:])]:
            job.result()
