"""The straightforward reference descriptor: the baseline of the descriptor benchmark.

In: one frame's canonical joint positions of A and B, (22, 3) each. Out: for each of the 100
path pairs, its minimal subtangles ``[(i0, i1, j0, j1, gli), ...]`` (inclusive bounds).

What it does, frame by frame, in plain Python (the obvious implementation of §3.3):

1. the GLI of each of the 21 x 21 segment pairs, one :func:`tangleidx.gli.segment_gli` call
   per pair on (3,)-arrays (scalars as arrays), in Python loops;
2. per path pair, its m x n matrix read out with the path directions' signs (Python lists);
3. the sum of every block (i0..i1 x j0..j1), each summed afresh cell by cell;
4. the qualifying blocks (|sum| > threshold), each checked for minimality by brute force:
   it is minimal when none of its proper sub-blocks qualifies (every sub-block looked up,
   stopping at the first that qualifies).

It does not merge regions, untangle, or build a TangleTable: it does less than
``tangleidx.describe``, so the ratio against it understates our speed-up.
"""

from __future__ import annotations

import numpy as np

from tangleidx import body
from tangleidx.gli import segment_gli


def segment_matrix_loops(pos_a: np.ndarray, pos_b: np.ndarray) -> list[list[float]]:
    """21 x 21 list of segment GLIs, one segment_gli call per pair."""
    start, end = body.SEGMENT_START, body.SEGMENT_END
    return [[float(segment_gli(pos_a[start[i]], pos_a[end[i]], pos_b[start[j]], pos_b[end[j]]))
             for j in range(body.N_SEGMENTS)] for i in range(body.N_SEGMENTS)]


def minimal_subtangles_brute(matrix: list[list[float]], threshold: float) -> list[tuple]:
    """Minimal subtangles of one path-pair matrix: every block summed afresh, minimality
    checked against every proper sub-block."""
    m, n = len(matrix), len(matrix[0])
    sums = {}
    for i0 in range(m):
        for i1 in range(i0, m):
            for j0 in range(n):
                for j1 in range(j0, n):
                    s = 0.0
                    for i in range(i0, i1 + 1):
                        row = matrix[i]
                        for j in range(j0, j1 + 1):
                            s += row[j]
                    sums[i0, i1, j0, j1] = s
    qualifies = {k for k, s in sums.items() if abs(s) > threshold}
    out = []
    for (i0, i1, j0, j1) in sorted(qualifies):
        minimal = True
        for a0 in range(i0, i1 + 1):
            for a1 in range(a0, i1 + 1):
                for b0 in range(j0, j1 + 1):
                    for b1 in range(b0, j1 + 1):
                        if (a0, a1, b0, b1) != (i0, i1, j0, j1) and (a0, a1, b0, b1) in qualifies:
                            minimal = False
                            break
                    if not minimal:
                        break
                if not minimal:
                    break
            if not minimal:
                break
        if minimal:
            out.append((i0, i1, j0, j1, sums[i0, i1, j0, j1]))
    return out


def reference_frame(pos_a: np.ndarray, pos_b: np.ndarray, threshold: float = 0.5) -> dict[int, list[tuple]]:
    """{path pair: minimal subtangles} of one frame (path pairs with none left out)."""
    g = segment_matrix_loops(pos_a, pos_b)
    found = {}
    for a in range(body.N_PATHS):
        seg_a, sgn_a = body.PATH_SEGMENT[a, : body.PATH_LENGTH[a]], body.PATH_SIGN[a, : body.PATH_LENGTH[a]]
        for b in range(body.N_PATHS):
            seg_b, sgn_b = body.PATH_SEGMENT[b, : body.PATH_LENGTH[b]], body.PATH_SIGN[b, : body.PATH_LENGTH[b]]
            matrix = [[float(sgn_a[i] * sgn_b[j]) * g[seg_a[i]][seg_b[j]] for j in range(len(seg_b))]
                      for i in range(len(seg_a))]
            subs = minimal_subtangles_brute(matrix, threshold)
            if subs:
                found[a * body.N_PATHS + b] = subs
    return found


def library_subtangles(pos_a: np.ndarray, pos_b: np.ndarray, threshold: float = 0.5) -> dict[int, list[tuple]]:
    """The same as :func:`reference_frame` from tangleidx's numpy functions (for the check)."""
    from tangleidx.gli import path_pair_matrices, segment_matrix
    from tangleidx.subtangles import minimal_subtangles

    mats = path_pair_matrices(segment_matrix(pos_a[None], pos_b[None]))[0]
    found = {}
    for a in range(body.N_PATHS):
        for b in range(body.N_PATHS):
            m, n = body.PATH_LENGTH[a], body.PATH_LENGTH[b]
            subs = minimal_subtangles(mats[a, b, :m, :n], threshold)
            if len(subs):
                found[a * body.N_PATHS + b] = [tuple(r) for r in subs]
    return found


def numpy_describe(pos_a: np.ndarray, pos_b: np.ndarray, threshold: float = 0.5, batched: bool = True):
    """The descriptor as a user would write it from tangleidx's readable numpy functions.

    The GLI of every segment pair at once (:func:`tangleidx.gli.segment_gli` broadcast over
    (frames, 21, 21) when ``batched``, one call per frame otherwise); then, frame by frame, each
    of the 100 path pairs' matrices read out with numpy indexing, its minimal subtangles by
    :func:`tangleidx.subtangles.minimal_subtangles` (every block at once), and the path pairs
    that have some untangled by :func:`tangleidx.tanglelist.untangle`. No bound skips a path
    pair: this is also the unfiltered computation the benchmark checks ``describe`` against.
    Returns a TangleTable of the F frames.
    """
    from tangleidx.subtangles import minimal_subtangles
    from tangleidx.tanglelist import KIND_NAMES, TWIST_NAMES, TangleTable, untangle

    pos_a, pos_b = np.asarray(pos_a, dtype=np.float64), np.asarray(pos_b, dtype=np.float64)
    start, end = body.SEGMENT_START, body.SEGMENT_END

    def gli_of(a, b):
        return segment_gli(a[..., start, None, :], a[..., end, None, :], b[..., None, start, :], b[..., None, end, :])

    g_all = gli_of(pos_a, pos_b) if batched else None
    frame, pair, kind, twist, gli = [], [], [], [], []
    for f in range(len(pos_a)):
        g = g_all[f] if batched else gli_of(pos_a[f], pos_b[f])
        for a in range(body.N_PATHS):
            m = body.PATH_LENGTH[a]
            joints_a = pos_a[f, body.PATH_JOINT[a, : m + 1]]
            for b in range(body.N_PATHS):
                n = body.PATH_LENGTH[b]
                matrix = (g[np.ix_(body.PATH_SEGMENT[a, :m], body.PATH_SEGMENT[b, :n])]
                          * np.outer(body.PATH_SIGN[a, :m], body.PATH_SIGN[b, :n]))
                if not len(minimal_subtangles(matrix, threshold)):
                    continue
                joints_b = pos_b[f, body.PATH_JOINT[b, : n + 1]]
                for k, v, t in untangle(matrix, threshold, np.linalg.norm(np.diff(joints_a, axis=0), axis=1),
                                        np.linalg.norm(np.diff(joints_b, axis=0), axis=1), joints_a, joints_b):
                    frame.append(f); pair.append(a * body.N_PATHS + b)
                    kind.append(KIND_NAMES.index(k)); twist.append(TWIST_NAMES.index(t)); gli.append(v)
    return TangleTable.from_elements(len(pos_a), np.array(frame, dtype=np.int64), np.array(pair, dtype=np.uint8),
                                     np.array(kind, dtype=np.uint8), np.array(twist, dtype=np.uint8),
                                     np.array(gli, dtype=np.float64))


def tables_agree(got, want, atol: float = 1e-9) -> tuple[int, int]:
    """(frames whose elements agree, frames): same path pairs, types and twists in the same
    order, GLIs within ``atol`` (the numpy and compiled GLI formulas round differently)."""
    same = 0
    for f in range(got.n_frames):
        a = slice(int(got.offsets[f]), int(got.offsets[f + 1]))
        b = slice(int(want.offsets[f]), int(want.offsets[f + 1]))
        same += bool(a.stop - a.start == b.stop - b.start
                     and np.array_equal(got.path_pair[a], want.path_pair[b])
                     and np.array_equal(got.kind[a], want.kind[b]) and np.array_equal(got.twist[a], want.twist[b])
                     and np.allclose(got.gli[a], want.gli[b], rtol=0, atol=atol))
    return same, got.n_frames
