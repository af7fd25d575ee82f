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
