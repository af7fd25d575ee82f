"""How fast this machine is right now: a fixed workload timed at the start and end of a run.

In: nothing (the tangled frames of the contact sample clips, fixed). Out: frames/s of
``tangleidx.describe`` on those frames in one process (CPU time, best of 5), and the same in
two processes at once (each process's CPU time), with the slowdown of the pair.

Why: the two vCPUs of the machine these figures come from are shared with whatever else the
host runs, and its speed drifts by more than many of the changes a run is meant to show
(docs/PERFORMANCE.md, "Read the calibration first"). The same workload timed at both ends of every
run says how fast the machine was while the run's tables were made, so two runs can be
compared, and the two-process figure shows how much two busy workers slow each other.
"""

from __future__ import annotations

import multiprocessing
import sys
import time

from common import Table, cpu_ticks, percent, steal_share

ROUNDS = 6          # passes over the pool per timing (the pool has 421 frames)


_FRAMES: tuple | None = None     # made once by the parent; forked children inherit it


def _frames():
    global _FRAMES
    if _FRAMES is None:
        from common import close_contact_pool

        pool = close_contact_pool()
        _FRAMES = (pool.pos_a, pool.pos_b)
    return _FRAMES


def _describe_rate(_=None) -> float:
    """frames/s (CPU time) of describe on the fixed frames, best of 5 timings."""
    import tangleidx

    pos_a, pos_b = _frames()
    tangleidx.describe(pos_a[:8], pos_b[:8])
    best = float("inf")
    for _ in range(5):
        t0 = time.process_time()
        for _ in range(ROUNDS):
            tangleidx.describe(pos_a, pos_b)
        best = min(best, time.process_time() - t0)
    return ROUNDS * len(pos_a) / best


def measure() -> dict[str, float]:
    """{"one": frames/s alone, "two": mean frames/s of two processes at once, "penalty": one/two - 1}."""
    import tangleidx

    pos_a, pos_b = _frames()
    tangleidx.describe(pos_a[:8], pos_b[:8])     # kernels loaded once, before the children fork
    context = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    with context.Pool(1) as pool:
        one = pool.map(_describe_rate, [0])[0]
    ticks = cpu_ticks()
    with context.Pool(2) as pool:
        two = pool.map(_describe_rate, [0, 1])
    steal = steal_share(ticks, cpu_ticks())
    mean_two = sum(two) / 2
    return {"one": one, "two": mean_two, "penalty": one / mean_two - 1.0, "steal_two": steal}


def table(start: dict[str, float], end: dict[str, float] | None) -> Table:
    t = Table("Machine speed during the run: describe on the 421 tangled sample frames (CPU time, "
              "best of 5), at the start and the end of the run",
              ["when", "one process frames/s", "two processes at once, frames/s each", "slowdown of two",
               "host steal while two ran"])
    for when, m in (("start", start), ("end", end)):
        if m is not None:
            t.add(when, m["one"], m["two"], f"{m['penalty']:+.0%}", percent(m.get("steal_two")))
    t.note = ("Compare runs by these figures before comparing their tables: the host's load moves them. "
              "Two processes at once is what `build --jobs 2` asks of the machine (its workers also parse "
              "and compute kinematics, which this does not). These rates are CPU time, which the hypervisor's "
              "steal does not reach; the wall-time figures of the tables (the build above all) lose the "
              "steal share shown here and in the build table.")
    return t
