"""Benchmark: segment queries (subsequence DTW, top-10 with NMS) against the brute force.

In: synthetic indexes of 10^5 and 10^6 frames (:func:`synthetic.write_synthetic_index`, the
query benchmark's), queries of 60 consecutive frames (2 s at 30 fps) taken from random mostly
tangled places, their own clip excluded. Out, per size:

* warm latency: :func:`tangleidx.segments.search_segments` in one process, the best of 2 runs
  after a first (cold) one, median over the queries; the cold first run too (it builds the
  search's mass summary, element classes and reads the kernels' cache);
* the work: exact frame distances and per-pair lower bounds computed, starts whose DTW ran
  on exact distances, against the brute force's Q x N exact distances and N starts;
* the baseline: :func:`tangleidx.segments.brute_force_segments` (every start's DTW on exact
  distances), timed and compared with the search at 10^5; at 10^6 (an hour-long scan on
  this machine's shared cores) its time is the 10^5 one times 10, marked as such: it is
  linear in N.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from common import Table, log, verdict
from synthetic import source_tables, write_synthetic_index

K = 10
Q = 60
TARGET_S = 1.0


def _queries(index, n_queries: int, seed: int) -> list[int]:
    """First rows of Q-frame spans inside one clip, >= 80 % of their frames tangled."""
    rng = np.random.default_rng(seed)
    counts = np.diff(index.table.offsets)
    out = []
    while len(out) < n_queries:
        r = int(rng.integers(0, index.n_frames - Q))
        if index.frame_clip[r] == index.frame_clip[r + Q - 1] and (counts[r:r + Q] > 0).mean() >= 0.8:
            out.append(r)
    return out


def run(quick: bool, results: dict) -> list[Table]:
    from tangleidx import segments as seg
    from tangleidx.index import open_index

    sizes = [100_000, 1_000_000]
    n_queries = 2 if quick else 3
    res_all = results.setdefault("segments", {})
    sources = source_tables()
    table = Table(f"Segment query, top-{K} segments of a {Q}-frame span (subsequence DTW, exact): "
                  "pruned search vs brute force, same run",
                  ["frames", "warm s (median)", "warm s (worst)", "cold s", "brute-force s", "speed-up",
                   "exact distances (share of brute force)", "lower bounds", "exact starts",
                   "same as brute force", f"target <{TARGET_S:g} s warm"])
    brute_per_frame = None
    with tempfile.TemporaryDirectory(prefix="tangleidx-bench-seg-") as tmp:
        for n in sizes:
            path = Path(tmp) / f"synthetic_{n}.h5"
            log(f"segments: writing a synthetic index of {n} frames")
            write_synthetic_index(path, n, seed=n, sources=sources)
            index = open_index(path).load()
            starts = _queries(index, n_queries, n + 7)
            warm, cold, work, same = [], [], [], True
            brute_t = []
            for r in starts:
                query = index.table.take(np.arange(r, r + Q))
                clip = int(index.frame_clip[r])
                ranges, excl = seg._clip_ranges(index), seg._excluded(index, clip)
                times = []
                for _ in range(3):
                    measure = seg.TopologyMeasure(index, query)
                    t0 = time.perf_counter()
                    rows = seg.top_rows(measure, ranges, K, excl, n_rows=n)
                    times.append(time.perf_counter() - t0)
                cold.append(times[0])
                warm.append(min(times[1:]))
                work.append((rows.n_exact_cells, rows.n_bounded_cells, rows.n_exact_starts))
                if n == sizes[0]:
                    log(f"segments: {n} frames, brute force")
                    t0 = time.perf_counter()
                    ref = seg.brute_force_rows(seg.TopologyMeasure(index, query), ranges, K, excl, n_rows=n)
                    brute_t.append(time.perf_counter() - t0)
                    brute_cells = ref.n_exact_cells
                    same &= (np.array_equal(ref.start, rows.start) and np.array_equal(ref.end, rows.end)
                             and np.array_equal(ref.cost, rows.cost) and np.array_equal(ref.length, rows.length))
                log(f"segments: {n} frames, query at row {r}: warm {warm[-1]:.3f} s, cold {cold[-1]:.2f} s, "
                    f"exact {work[-1][0]}, bounds {work[-1][1]}")
            if brute_t:
                brute = float(np.median(brute_t))
                brute_per_frame = brute / n
                brute_cells_per_frame = brute_cells / n
                brute_label = f"{brute:.1f}"
            else:
                brute = brute_per_frame * n
                brute_label = f"{brute:.0f} (10^5 x 10)"
            exact = float(np.median([w[0] for w in work]))
            med = float(np.median(warm))
            table.add(f"{n:,}", f"{med:.3f}", f"{max(warm):.3f}", f"{np.median(cold):.2f}", brute_label,
                      f"{brute / med:.0f}x", f"{exact:.0f} ({exact / (brute_cells_per_frame * n):.2%})",
                      f"{np.median([w[1] for w in work]):.0f}", f"{np.median([w[2] for w in work]):.0f}",
                      ("yes" if same else "NO") if brute_t else "(not run)", verdict(med, TARGET_S, False))
            res_all[str(n)] = {"warm_s": warm, "cold_s": cold, "brute_s": brute, "brute_measured": bool(brute_t),
                               "work": work, "same": same if brute_t else None, "query_rows": starts}
            index.close()
            del index
    return [table]
