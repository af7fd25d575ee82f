"""Per-frame descriptors: joint positions of two characters -> their TangleTable.

In: canonical joint positions of characters A and B, each (F, 22, 3) in any length unit
(``body.JOINTS`` order). Out: a :class:`~tangleidx.tanglelist.TangleTable` with the TangleLists
of the 100 path pairs of every frame.

The work per batch of frames is numpy over frames and segment pairs:

1. the (F, 21, 21) segment GLI matrix (:func:`tangleidx.gli.segment_matrix`), computed once;
2. a bound per path pair: a block of the path-pair matrix sums to at most the larger of its
   positive and its negative entries, so a path pair whose positive and negative totals both
   stay within the threshold has no subtangle and is skipped (most are, in most frames);
3. the survivors' m x n matrices are gathered with their path directions' signs and handed,
   all at once, to one compiled loop that finds minimal subtangles and untangles them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import body
from .gli import segment_matrix, validate_positions
from .subtangles import DEFAULT_THRESHOLD, minimal_subtangles_kernel
from .tanglelist import (KIND_NAMES, MAX_ELEMENTS, MAX_SUBTANGLES, TWIST_NAMES, TangleTable,
                         untangle_kernel)


def _path_incidence() -> tuple[np.ndarray, np.ndarray]:
    """(10, 21) matrices: 1 where a path walks a segment forwards / backwards."""
    forward = np.zeros((body.N_PATHS, body.N_SEGMENTS))
    backward = np.zeros((body.N_PATHS, body.N_SEGMENTS))
    for p in range(body.N_PATHS):
        for seg, sign in zip(body.PATH_SEGMENT[p, : body.PATH_LENGTH[p]], body.PATH_SIGN[p]):
            (forward if sign > 0 else backward)[p, seg] = 1.0
    return forward, backward


_FORWARD, _BACKWARD = _path_incidence()


def path_pair_bound(segment_gli_matrix: np.ndarray) -> np.ndarray:
    """Upper bound on |sum| of any block of each path-pair matrix, shape (F, 10, 10)."""
    pos = np.maximum(segment_gli_matrix, 0.0)
    neg = np.maximum(-segment_gli_matrix, 0.0)

    def walk(g, fa, fb):  # sum over path a (rows fa) x path b (rows fb) of g
        return np.einsum("as,fst,bt->fab", fa, g, fb, optimize=True)

    same = walk(pos, _FORWARD, _FORWARD) + walk(pos, _BACKWARD, _BACKWARD)
    cross = walk(neg, _FORWARD, _BACKWARD) + walk(neg, _BACKWARD, _FORWARD)
    positive_total = same + cross
    negative_total = (walk(neg, _FORWARD, _FORWARD) + walk(neg, _BACKWARD, _BACKWARD)
                      + walk(pos, _FORWARD, _BACKWARD) + walk(pos, _BACKWARD, _FORWARD))
    return np.maximum(positive_total, negative_total)


# Not cached on disk: numba's cache of a caller does not notice edits to callees in other
# modules, and this is the one caller that spans two (subtangles, tanglelist).
@njit(cache=False, nogil=True)
def _untangle_batch(matrices, rows, cols, cum_a, cum_b, joints_a, joints_b, threshold,
                    counts, kinds, twists, glis):
    subs = np.zeros((MAX_SUBTANGLES, 5))
    for k in range(matrices.shape[0]):
        m, n = rows[k], cols[k]
        c = minimal_subtangles_kernel(matrices[k], m, n, threshold, subs)
        if c < 0:
            counts[k] = -1
            continue
        counts[k] = untangle_kernel(subs, c, m, n, cum_a[k, : m + 1], cum_b[k, : n + 1],
                                    joints_a[k, : m + 1], joints_b[k, : n + 1],
                                    kinds[k], twists[k], glis[k])


def _describe_chunk(pos_a: np.ndarray, pos_b: np.ndarray, threshold: float):
    g = segment_matrix(pos_a, pos_b)
    frame, path_a, path_b = np.nonzero(path_pair_bound(g) > threshold)
    seg_a = body.PATH_SEGMENT[path_a]                          # (K, L)
    seg_b = body.PATH_SEGMENT[path_b]
    sign = body.PATH_SIGN[path_a][:, :, None] * body.PATH_SIGN[path_b][:, None, :]
    matrices = np.ascontiguousarray(g[frame[:, None, None], seg_a[:, :, None], seg_b[:, None, :]] * sign)
    joints_a = np.ascontiguousarray(pos_a[frame[:, None], body.PATH_JOINT[path_a]])  # (K, L+1, 3)
    joints_b = np.ascontiguousarray(pos_b[frame[:, None], body.PATH_JOINT[path_b]])

    def cumulative_length(joints, path):
        step = np.linalg.norm(np.diff(joints, axis=1), axis=2) * (body.PATH_SIGN[path] != 0)
        return np.concatenate([np.zeros((len(path), 1)), np.cumsum(step, axis=1)], axis=1)

    k = len(frame)
    counts = np.zeros(k, dtype=np.int64)
    kinds = np.zeros((k, MAX_ELEMENTS), dtype=np.int64)
    twists = np.zeros((k, MAX_ELEMENTS), dtype=np.int64)
    glis = np.zeros((k, MAX_ELEMENTS))
    _untangle_batch(matrices, body.PATH_LENGTH[path_a], body.PATH_LENGTH[path_b],
                    cumulative_length(joints_a, path_a), cumulative_length(joints_b, path_b),
                    joints_a, joints_b, float(threshold), counts, kinds, twists, glis)
    if (counts < 0).any():
        raise RuntimeError("tangle too complex for the fixed element buffers (MAX_ELEMENTS)")
    keep = np.arange(MAX_ELEMENTS)[None, :] < counts[:, None]
    return (np.repeat(frame, counts), np.repeat(path_a * body.N_PATHS + path_b, counts),
            kinds[keep], twists[keep], glis[keep])


def describe(positions_a: np.ndarray, positions_b: np.ndarray, threshold: float = DEFAULT_THRESHOLD,
             batch_frames: int = 2048) -> TangleTable:
    """TangleLists of every frame of a pair of characters.

    Parameters
    ----------
    positions_a, positions_b : array_like, shape (F, 22, 3)
        Canonical joint positions (``body.JOINTS`` order) of characters A and B, same unit.
        The result does not depend on the unit, on a rigid motion of both characters together,
        or on a uniform scale.
    threshold : float
        |GLI| above which a block of a GLI matrix is a subtangle (0.5, as in the paper).
    batch_frames : int
        Frames per numpy batch (bounds memory at about 60 kB a frame).

    Returns
    -------
    TangleTable
        F frames; frames with no tangle have no elements and zero mass.
    """
    pos_a = validate_positions(positions_a, "positions_a")
    pos_b = validate_positions(positions_b, "positions_b")
    if pos_a.shape != pos_b.shape:
        raise ValueError(f"positions_a {pos_a.shape} and positions_b {pos_b.shape} differ in shape")
    parts = []
    for start in range(0, len(pos_a), batch_frames):
        f, *rest = _describe_chunk(pos_a[start:start + batch_frames], pos_b[start:start + batch_frames], threshold)
        parts.append((f + start, *rest))
    if not parts:
        return TangleTable.empty(0)
    cols = [np.concatenate(c) for c in zip(*parts)]
    return TangleTable.from_elements(len(pos_a), *cols)


def format_frame(table: TangleTable, frame: int = 0) -> str:
    """Readable rendering of one frame's non-empty TangleLists.

    One line per path pair: ``A:<path> x B:<path>  [AB +0.73 H, BA -0.61 V]``.
    """
    sl = slice(int(table.offsets[frame]), int(table.offsets[frame + 1]))
    if sl.start == sl.stop:
        return "(no tangles)"
    lines = []
    pp, kind, twist, gli = (table.path_pair[sl], table.kind[sl], table.twist[sl], table.gli[sl])
    for p in np.unique(pp):
        sel = pp == p
        a, b = body.PATH_NAMES[p // body.N_PATHS], body.PATH_NAMES[p % body.N_PATHS]
        items = ", ".join(f"{KIND_NAMES[k]} {g:+.3f} {TWIST_NAMES[t]}"
                          for k, g, t in zip(kind[sel], gli[sel], twist[sel]))
        lines.append(f"A:{a:<13} x B:{b:<13} [{items}]")
    return "\n".join(lines)
