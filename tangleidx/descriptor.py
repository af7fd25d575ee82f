"""Per-frame descriptors: joint positions of two characters -> their TangleTable.

In: canonical joint positions of characters A and B, each (F, 22, 3) in any length unit
(``body.JOINTS`` order). Out: a :class:`~tangleidx.tanglelist.TangleTable` with the TangleLists
of the 100 path pairs of every frame. Per batch of frames: the segment GLI matrix
(:func:`tangleidx.gli.segment_matrix`), a bound per path pair that skips the path pairs with
no subtangle, then one compiled loop over the surviving path pairs that gathers each matrix,
finds its minimal subtangles and untangles them (docs/ALGORITHM.md; figures per stage:
docs/PERFORMANCE.md). ``tangleidx.gli.segment_gli`` and ``subtangles.minimal_subtangles`` are
the numpy statements of the same computations, and the tests hold the two together.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from numba import njit

from . import body
from .errors import DescriptorError, InputError
from .gli import segment_matrix, validate_positions
from .subtangles import DEFAULT_THRESHOLD, minimal_subtangles_into, new_workspace
from .tanglelist import (KIND_NAMES, MAX_ELEMENTS, MAX_SUBTANGLES, POSE_STEPS, TWIST_NAMES, Strands, TangleTable,
                         element_weights, merge_into_regions, new_untangle_workspace, untangle_into)

# The points of the relative pose: each character's pelvis and end effectors, in this order
# (tanglelist.POSE_MIRROR exchanges 2 <-> 3 and 4 <-> 5).
POSE_JOINTS = np.array([body.JOINT_INDEX[j] for j in
                        ("pelvis", "head_end", "l_hand_end", "r_hand_end", "l_foot_end", "r_foot_end")])
# A body height: head end to pelvis to ankle along the segments (the mean of the two legs').
_HEIGHT_SEGMENTS = [body.SEGMENT_NAMES.index(n) for n in ("head", "neck", "lower_neck", "thorax", "lumbar")]
_LEG_SEGMENTS = [[body.SEGMENT_NAMES.index(f"{s}_{n}") for n in ("pelvis", "thigh", "shin")] for s in "lr"]


def _body_height(pos: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(pos[:, body.SEGMENT_END] - pos[:, body.SEGMENT_START], axis=2)
    return seg[:, _HEIGHT_SEGMENTS].sum(axis=1) + 0.5 * (seg[:, _LEG_SEGMENTS[0]].sum(axis=1)
                                                         + seg[:, _LEG_SEGMENTS[1]].sum(axis=1))


def relative_pose(pos_a: np.ndarray, pos_b: np.ndarray) -> np.ndarray:
    """uint8 (F, 36): the distance from each of A's six pose points (pelvis, head, hands, feet)
    to each of B's, row-major (A's point, B's point), in body heights (the mean of the two
    characters' in that frame) times POSE_STEPS, rounded, capped at 255.

    Invariant to rigid motion and scale; exchanging the characters transposes the 6 x 6
    matrix and mirroring permutes both axes by POSE_MIRROR (docs/ALGORITHM.md §7).
    """
    a, b = pos_a[:, POSE_JOINTS], pos_b[:, POSE_JOINTS]
    d = np.linalg.norm(a[:, :, None, :] - b[:, None, :, :], axis=3)
    height = 0.5 * (_body_height(pos_a) + _body_height(pos_b))
    scaled = d / np.where(height > 0, height, 1.0)[:, None, None] * POSE_STEPS
    return np.minimum(np.round(scaled), 255).astype(np.uint8).reshape(len(d), -1)


class Candidates(NamedTuple):
    """The path pairs that may hold a subtangle, sorted by frame (``np.nonzero`` order).

    Attributes
    ----------
    frame, path_a, path_b : numpy.ndarray
        intp (K,): each candidate's frame in the batch, path of A and path of B.
    """

    frame: np.ndarray
    path_a: np.ndarray
    path_b: np.ndarray


class ElementBuffers(NamedTuple):
    """Flat output buffers of the batch kernel, one entry per TangleList element.

    Attributes
    ----------
    kind, twist : numpy.ndarray
        uint8 (capacity,): the element's type (AB, BA, AA, BB) and twist letter (H, V, N).
    gli : numpy.ndarray
        float64 (capacity,): the GLI the element releases.
    strength : numpy.ndarray
        float64 (capacity,): the GLI of the element's twist region (its weight's source).
    """

    kind: np.ndarray
    twist: np.ndarray
    gli: np.ndarray
    strength: np.ndarray


@njit(cache=True, nogil=True)
def _path_pair_bound_kernel(g, paths, out):
    """out[f, a, b] = max(positive total, negative total) of path pair (a, b)'s matrix in frame f."""
    path_segment, path_sign, path_length = paths.segment, paths.sign, paths.length
    n_paths = path_length.shape[0]
    n_seg = g.shape[2]
    pos_a = np.zeros((n_paths, n_seg))   # per path a and B segment j: sum of positive sA_i * G_ij
    neg_a = np.zeros((n_paths, n_seg))
    for f in range(g.shape[0]):
        pos_a[:] = 0.0
        neg_a[:] = 0.0
        for a in range(n_paths):
            for k in range(path_length[a]):
                i, si = path_segment[a, k], path_sign[a, k]
                for j in range(n_seg):          # max(): no branches, so it vectorises
                    v = si * g[f, i, j]
                    pos_a[a, j] += max(v, 0.0)
                    neg_a[a, j] += max(-v, 0.0)
        for a in range(n_paths):
            for b in range(n_paths):
                pos, neg = 0.0, 0.0
                for k in range(path_length[b]):
                    j = path_segment[b, k]
                    if path_sign[b, k] > 0:
                        pos += pos_a[a, j]; neg += neg_a[a, j]
                    else:
                        pos += neg_a[a, j]; neg += pos_a[a, j]
                out[f, a, b] = max(pos, neg)


def path_pair_bound(segment_gli_matrix: np.ndarray) -> np.ndarray:
    """Upper bound on |sum| of any block of each path-pair matrix.

    Parameters
    ----------
    segment_gli_matrix : numpy.ndarray
        (F, 21, 21): every segment of A against every segment of B
        (:func:`tangleidx.gli.segment_matrix`).

    Returns
    -------
    numpy.ndarray
        float64 (F, 10, 10): per frame and path pair (a, b), the larger of the positive and
        the negative total of its path-pair matrix.

    Notes
    -----
    A block sums to at most the larger of the sum of its positive entries and the sum of its
    negative entries, and these only grow with the block; so the whole path-pair matrix's
    positive and negative totals bound every block.
    """
    g = np.ascontiguousarray(segment_gli_matrix, dtype=np.float64)
    out = np.empty((len(g), body.N_PATHS, body.N_PATHS))
    _path_pair_bound_kernel(g, body.PATH_TABLES, out)
    return out


@njit(cache=True, nogil=True, inline="always")
def strand_lengths(pos, f, paths, out):
    """Cumulative segment lengths along every path of one character in frame f:
    ``out[p, v]`` is the length of path p up to its joint v (``paths``: body.PathTables)."""
    path_joint, path_length = paths.joint, paths.length
    for p in range(path_length.shape[0]):
        out[p, 0] = 0.0
        for v in range(path_length[p]):
            u, w = path_joint[p, v], path_joint[p, v + 1]
            d = 0.0
            for c in range(3):
                d += (pos[f, w, c] - pos[f, u, c]) ** 2
            out[p, v + 1] = out[p, v] + np.sqrt(d)


@njit(cache=True, nogil=True, inline="always")
def gather_matrix(g, f, pa, pb, paths, matrix):
    """Frame f's m x n matrix of path pair (pa, pb), with each path's direction signs."""
    path_segment, path_sign, path_length = paths.segment, paths.sign, paths.length
    m, n = path_length[pa], path_length[pb]
    for i in range(m):
        row = path_segment[pa, i]
        sign = path_sign[pa, i]
        for j in range(n):
            matrix[i, j] = sign * path_sign[pb, j] * g[f, row, path_segment[pb, j]]


@njit(cache=True, nogil=True)
def new_batch_workspace(n_paths, size):
    """Scratch for :func:`untangle_one`: (matrix, subtangles, search workspace, untangle
    workspace, strand lengths of A, strand lengths of B)."""
    return (np.zeros((size, size)), np.zeros((MAX_SUBTANGLES, 5)), new_workspace(size, size),
            new_untangle_workspace(MAX_SUBTANGLES, size),
            np.zeros((n_paths, size + 1)), np.zeros((n_paths, size + 1)))


@njit(cache=True, nogil=True, inline="always")
def untangle_one(pos_a, pos_b, f, pa, pb, paths, threshold, workspace, out, offset):
    """Minimal subtangles, twist regions and TangleList of path pair (pa, pb) of frame f
    whose matrix is already in ``workspace[0]`` (strand lengths of frame f in workspace[4:]).

    Writes the elements into ``out`` (:class:`ElementBuffers`) from ``offset`` and returns
    how many (-2 if there are more than MAX_SUBTANGLES minimal subtangles).
    """
    matrix, subs, search_ws, untangle_ws, cum_a, cum_b = workspace
    m, n = paths.length[pa], paths.length[pb]
    c = minimal_subtangles_into(matrix, m, n, threshold, subs, search_ws)
    if c <= 0:
        return -2 if c < 0 else c
    prefix = search_ws[0]
    c = merge_into_regions(subs, c, prefix)
    strands = Strands(cum_a, pa, m, cum_b, pb, n, pos_a, pos_b, f, paths.joint, paths.joint)
    return untangle_into(subs, c, prefix, matrix, strands, out.kind, out.twist, out.gli, out.strength, offset,
                         untangle_ws)


# Cached on disk like every kernel. numba's cache of a caller does not notice edits to callees
# in other modules: after editing subtangles.py or tanglelist.py, `make clean-cache` (the
# test target does it) — an installed release is safe, its files change together.
@njit(cache=True, nogil=True)
def _untangle_batch(g, pos_a, pos_b, candidates, paths, threshold, counts, out):
    """Gather each candidate path pair's matrix, find and untangle its subtangles.

    ``candidates`` (:class:`Candidates`) come sorted by frame (np.nonzero order); each
    frame's strand lengths are computed once. Elements go one after another into the flat
    buffers ``out`` (:class:`ElementBuffers`), ``counts[k]`` per candidate. Returns the
    number written, or -1 if the buffers might overflow (the caller retries with bigger
    ones) and -2 if one tangle has more subtangles than MAX_SUBTANGLES.
    """
    workspace = new_batch_workspace(paths.length.shape[0], paths.segment.shape[1])
    matrix, cum_a, cum_b = workspace[0], workspace[4], workspace[5]
    frame, path_a, path_b = candidates.frame, candidates.path_a, candidates.path_b
    used = 0
    current = -1
    for k in range(frame.shape[0]):
        if used + MAX_ELEMENTS > out.kind.shape[0]:
            return -1
        f, pa, pb = frame[k], path_a[k], path_b[k]
        if f != current:
            strand_lengths(pos_a, f, paths, cum_a)
            strand_lengths(pos_b, f, paths, cum_b)
            current = f
        gather_matrix(g, f, pa, pb, paths, matrix)
        e = untangle_one(pos_a, pos_b, f, pa, pb, paths, threshold, workspace, out, used)
        if e < 0:
            return e          # -1: the buffers are full (the caller grows them), -2: see above
        counts[k] = e
        used += e
    return used


def _describe_chunk(pos_a: np.ndarray, pos_b: np.ndarray, threshold: float, clock: dict[str, float]):
    # Contiguous arrays only, so the batch kernel has one signature: numba compiles (slowly)
    # and caches one version per memory layout, and np.nonzero's outputs are strided views.
    t0 = time.perf_counter()
    pos_a, pos_b = np.ascontiguousarray(pos_a), np.ascontiguousarray(pos_b)
    g = segment_matrix(pos_a, pos_b)
    candidates = Candidates(*(np.ascontiguousarray(x) for x in np.nonzero(path_pair_bound(g) > threshold)))
    frame, path_a, path_b = candidates
    t1 = time.perf_counter()
    clock["gli"] += t1 - t0
    counts = np.zeros(len(frame), dtype=np.int64)
    capacity = 2 * len(frame) + MAX_ELEMENTS
    while True:
        out = ElementBuffers(np.empty(capacity, dtype=np.uint8), np.empty(capacity, dtype=np.uint8),
                             np.empty(capacity), np.empty(capacity))
        used = _untangle_batch(g, pos_a, pos_b, candidates, body.PATH_TABLES, float(threshold), counts, out)
        if used != -1:
            break
        capacity *= 4
    if used == -2:
        raise DescriptorError(f"a tangle has more than {MAX_SUBTANGLES} minimal subtangles")
    clock["untangle"] += time.perf_counter() - t1
    return (np.repeat(frame, counts), np.repeat(path_a * body.N_PATHS + path_b, counts),
            out.kind[:used], out.twist[:used], out.gli[:used], out.strength[:used])


def describe(positions_a: np.ndarray, positions_b: np.ndarray, threshold: float = DEFAULT_THRESHOLD,
             batch_frames: int = 2048, *, timings: dict[str, float] | None = None) -> TangleTable:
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
    timings : dict, optional
        If given, the seconds spent are added to ``timings["gli"]`` (the segment GLI
        matrices and the path-pair bound) and ``timings["untangle"]`` (minimal subtangles,
        twist regions, untangling and the table around them); missing keys start at 0.

    Returns
    -------
    TangleTable
        F frames; frames with no tangle have no elements and zero mass.
    """
    pos_a = validate_positions(positions_a, "positions_a")
    pos_b = validate_positions(positions_b, "positions_b")
    if pos_a.shape != pos_b.shape:
        raise InputError(f"positions_a {pos_a.shape} and positions_b {pos_b.shape} differ in shape")
    clock = {"gli": 0.0, "untangle": 0.0}
    parts = []
    for start in range(0, len(pos_a), batch_frames):
        f, *rest = _describe_chunk(pos_a[start:start + batch_frames], pos_b[start:start + batch_frames], threshold,
                                   clock)
        parts.append((f + start, *rest))
    t0 = time.perf_counter()
    if parts:
        frame, path_pair, kind, twist, gli, strength = (np.concatenate(c) for c in zip(*parts))
        table = TangleTable.from_elements(len(pos_a), frame, path_pair, kind, twist, gli,
                                          weight=element_weights(np.abs(strength), threshold),
                                          pose=relative_pose(pos_a, pos_b))
    else:
        table = TangleTable.empty(0)
    clock["untangle"] += time.perf_counter() - t0
    if timings is not None:
        for key, seconds in clock.items():
            timings[key] = timings.get(key, 0.0) + seconds
    return table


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


def tangled_segments(position_a: np.ndarray, position_b: np.ndarray,
                     threshold: float = DEFAULT_THRESHOLD) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """Which segments make each twist region of one frame (for pictures and explanations).

    Parameters
    ----------
    position_a, position_b : array_like, shape (22, 3)
        One frame's canonical joint positions of A and B.

    Returns
    -------
    list of (path_pair, segments_a, segments_b, gli)
        One entry per twist region (merged overlapping minimal subtangles) of every tangled
        path pair: the indices (into ``body.SEGMENTS``) of A's and B's segments in the
        region's box, and the box's GLI.
    """
    pos_a = validate_positions(np.asarray(position_a, dtype=np.float64)[None], "position_a")
    pos_b = validate_positions(np.asarray(position_b, dtype=np.float64)[None], "position_b")
    g = segment_matrix(pos_a, pos_b)
    _, path_a, path_b = np.nonzero(path_pair_bound(g) > threshold)
    subs = np.zeros((MAX_SUBTANGLES, 5))
    found = []
    for pa, pb in zip(path_a, path_b):
        m, n = body.PATH_LENGTH[pa], body.PATH_LENGTH[pb]
        seg_a, seg_b = body.PATH_SEGMENT[pa, :m], body.PATH_SEGMENT[pb, :n]
        matrix = np.ascontiguousarray(g[0][np.ix_(seg_a, seg_b)] * np.outer(body.PATH_SIGN[pa, :m], body.PATH_SIGN[pb, :n]))
        workspace = new_workspace(m, n)
        count = merge_into_regions(subs, minimal_subtangles_into(matrix, m, n, float(threshold), subs, workspace),
                                   workspace[0])
        for i0, i1, j0, j1, gli in subs[:count]:
            found.append((int(pa * body.N_PATHS + pb), seg_a[int(i0):int(i1) + 1].copy(),
                          seg_b[int(j0):int(j1) + 1].copy(), float(gli)))
    return found
