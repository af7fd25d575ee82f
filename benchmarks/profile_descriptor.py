"""Where ``tangleidx.describe`` spends its time, stage by stage, at numba level.

In: joint positions (F, 22, 3) of A and B. Out: seconds of each stage, medians over interleaved rounds (a stage between two cut-offs: the median of the rounds' differences):

1. ``segment_matrix`` -- the (F, 21, 21) GLI matrix (compiled, one atan2 per segment pair);
2. ``path_pair_bound`` -- the per-path-pair bound that skips untangled path pairs;
3. gathering each surviving path pair's m x n matrix (and each frame's strand lengths);
4. ``minimal_subtangles_into`` -- the minimal-subtangle search (prefix sums, row-range
   bounds, one descending pass over first columns per row range with a capped scan);
5. ``merge_into_regions`` -- merging overlapping subtangles into twist regions;
6. ``untangle_into`` -- the untangling into TangleList elements;
7. assembly -- the numpy around the kernels (np.nonzero, masks, np.repeat,
   TangleTable.from_elements): the rest of describe's wall time.

Stages 3-6 are timed with the loop of ``tangleidx.descriptor._untangle_batch`` rebuilt from
the stages' own compiled functions (gather_matrix, strand_lengths, minimal_subtangles_into,
merge_into_regions, untangle_into, as ``descriptor.untangle_one`` chains them), stopping after
stage s; each stage's cost is the difference of successive cut-offs. The copy's element count
is checked against describe's, so it does the same work.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from tangleidx import body
from tangleidx.descriptor import Candidates, ElementBuffers, gather_matrix, new_batch_workspace, strand_lengths
from tangleidx.subtangles import minimal_subtangles_into
from tangleidx.tanglelist import MAX_ELEMENTS, Strands, merge_into_regions, untangle_into


@njit(cache=True, nogil=True)
def _staged_batch(g, pos_a, pos_b, candidates, paths, threshold, stage, n_subs, n_regions):
    """_untangle_batch's loop, stopping after ``stage`` (0 gather, 1 subtangles, 2 merge,
    3 untangle); returns the number of elements when stage == 3."""
    workspace = new_batch_workspace(paths.length.shape[0], paths.segment.shape[1])
    matrix, subs, search_ws, untangle_ws, cum_a, cum_b = workspace
    out = ElementBuffers(np.zeros(MAX_ELEMENTS, np.uint8), np.zeros(MAX_ELEMENTS, np.uint8), np.zeros(MAX_ELEMENTS),
                         np.zeros(MAX_ELEMENTS))
    frame, path_a, path_b = candidates.frame, candidates.path_a, candidates.path_b
    total = 0
    current = -1
    for k in range(frame.shape[0]):
        f, pa, pb = frame[k], path_a[k], path_b[k]
        if f != current:
            strand_lengths(pos_a, f, paths, cum_a)
            strand_lengths(pos_b, f, paths, cum_b)
            current = f
        gather_matrix(g, f, pa, pb, paths, matrix)
        if stage == 0:
            total += int(matrix[0, 0] > 10.0)     # keep the gather from being optimised away
            continue
        m, n = paths.length[pa], paths.length[pb]
        c = minimal_subtangles_into(matrix, m, n, threshold, subs, search_ws)
        if c < 0:
            return -2
        if stage == 1:
            n_subs[k] = c
            continue
        if c == 0:
            continue
        prefix = search_ws[0]
        c = merge_into_regions(subs, c, prefix)
        if stage == 2:
            n_regions[k] = c
            continue
        strands = Strands(cum_a, pa, m, cum_b, pb, n, pos_a, pos_b, f, paths.joint, paths.joint)
        total += untangle_into(subs, c, prefix, matrix, strands, out.kind, out.twist, out.gli, out.strength, 0,
                               untangle_ws)
    return total


STAGES = ("GLI matrix (segment_matrix)", "bound (path_pair_bound)", "gather path-pair matrices",
          "minimal subtangles", "merge into regions", "untangle", "assembly (numpy, TangleTable)")


def profile_describe(pos_a: np.ndarray, pos_b: np.ndarray, repeats: int = 3, threshold: float = 0.5):
    """(stage seconds dict, total describe seconds, facts dict) for one batch of frames."""
    import tangleidx
    from tangleidx.descriptor import path_pair_bound
    from tangleidx.gli import segment_matrix

    pos_a = np.ascontiguousarray(pos_a, dtype=np.float64)
    pos_b = np.ascontiguousarray(pos_b, dtype=np.float64)
    F = len(pos_a)

    g = segment_matrix(pos_a, pos_b)
    candidates = Candidates(*(np.ascontiguousarray(x) for x in np.nonzero(path_pair_bound(g) > threshold)))
    frame = candidates.frame
    n_subs = np.zeros(len(frame), np.int64)
    n_regions = np.zeros(len(frame), np.int64)
    args = (g, pos_a, pos_b, candidates, body.PATH_TABLES, float(threshold))
    _staged_batch(*args, 3, n_subs, n_regions)        # compile
    runs = {
        "describe": lambda: tangleidx.describe(pos_a, pos_b, threshold),
        "matrix": lambda: segment_matrix(pos_a, pos_b),
        "bound": lambda: path_pair_bound(g),
        **{f"cut{s}": (lambda s=s: _staged_batch(*args, s, n_subs, n_regions)) for s in range(4)},
    }
    # Interleaved rounds: load from other processes on the machine then disturbs every stage
    # alike instead of whichever ran at a bad moment. Every figure is a median over the rounds:
    # a whole run's (describe, the GLI matrix, the bound, the first cut-off) of its times, a
    # stage between two cut-offs of each round's difference (the minima of two cut-offs may
    # come from different rounds, and their noise can exceed a small stage), so the stages
    # and their total are measured alike.
    times = {key: [] for key in runs}
    for _ in range(repeats):
        for key, fn in runs.items():
            t0 = time.perf_counter()
            fn()
            times[key].append(time.perf_counter() - t0)
    table = runs["describe"]()
    t_total, t_g, t_b = (float(np.median(times[key])) for key in ("describe", "matrix", "bound"))
    cuts = np.array([times[f"cut{s}"] for s in range(4)])          # (4 cut-offs, rounds)
    elements = _staged_batch(*args, 3, n_subs, n_regions)
    if elements != table.n_elements:
        raise RuntimeError(f"staged copy made {elements} elements, describe {table.n_elements}: "
                           "the copy no longer matches tangleidx.descriptor._untangle_batch")
    steps = np.median(np.diff(cuts, axis=0), axis=1)
    measured = {
        STAGES[0]: t_g, STAGES[1]: t_b, STAGES[2]: float(np.median(cuts[0])), STAGES[3]: float(steps[0]),
        STAGES[4]: float(steps[1]), STAGES[5]: float(steps[2]),
    }
    measured[STAGES[6]] = t_total - sum(measured.values())
    # A stage that comes out at or below zero is smaller than the run-to-run noise: it is shown
    # as 0 and named in the facts, never as a negative time.
    stages = {name: max(0.0, t) for name, t in measured.items()}
    noise = [name for name, t in measured.items() if t <= 0.0]
    facts = {
        "frames": F,
        "candidates per frame": len(frame) / F,
        "candidates with a subtangle": float((n_subs > 0).mean()) if len(frame) else 0.0,
        "minimal subtangles per candidate": float(n_subs.mean()) if len(frame) else 0.0,
        "regions per candidate": float(n_regions.mean()) if len(frame) else 0.0,
        "elements per frame": table.n_elements / F,
        "below the noise": ", ".join(noise) if noise else "none",
    }
    return stages, t_total, facts
