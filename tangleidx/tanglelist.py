"""Untangling a path pair's tangle into its TangleList (paper §3.4), and the TangleTable.

In: the minimal subtangles of one path pair (from :mod:`tangleidx.subtangles`) and its GLI
matrix, with the lengths and joint positions along both strands (:class:`Strands`). Out: the
TangleList, a sequence of elements (type, GLI, twist); and :class:`TangleTable`, the
TangleLists of many frames in ragged arrays. The procedure, and the decisions where the
paper's text stops: docs/ALGORITHM.md, section 4.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit

from . import body
from .parallel import over_ranges
from .subtangles import fill_prefix, minimal_subtangles_into, new_workspace, sort_blocks

KIND_NAMES: tuple[str, ...] = ("AB", "BA", "AA", "BB")
TWIST_NAMES: tuple[str, ...] = ("H", "V", "N")
AB, BA, AA, BB = 0, 1, 2, 3
H, V, N = 0, 1, 2

class Strands(NamedTuple):
    """The two strands of one path pair in one frame, as :func:`untangle_into` reads them.

    Strand a is path ``pa`` of ``m`` segments: its cumulative lengths ``cum_a[pa, :m + 1]``,
    its joint v at ``pos_a[f, joint_a[pa, v]]``; likewise strand b (``cum_b``, ``pb``, ``n``,
    ``pos_b``, ``joint_b``). numba compiles code that reads it by name.
    """

    cum_a: np.ndarray
    pa: int
    m: int
    cum_b: np.ndarray
    pb: int
    n: int
    pos_a: np.ndarray
    pos_b: np.ndarray
    f: int
    joint_a: np.ndarray
    joint_b: np.ndarray


# The six pairs of ends: 0 (a-start, b-start), 1 (a-end, b-end), 2 (a-start, b-end),
# 3 (a-end, b-start), 4 (a-start, a-end), 5 (b-start, b-end).
PAIR_KIND = np.array([AB, AB, BA, BA, AA, BB], dtype=np.int64)
MAX_SUBTANGLES = 1024
MAX_ELEMENTS = 64
# A region's GLI 'begins' where this share of its |GLI| mass along a strand is reached.
EXTENT_SHARE = 0.1
# The graded similarity (docs/ALGORITHM.md §6): an element's weight rises from 0 to 1 while
# its twist region's |GLI| goes from the threshold to the threshold + WEIGHT_RAMP, and is
# kept in steps of 1/WEIGHT_LEVELS (one byte in the index).
WEIGHT_RAMP = 0.5
WEIGHT_LEVELS = 255
# The relative pose (docs/ALGORITHM.md §7): POSE_POINTS x POSE_POINTS distances, one byte each.
POSE_POINTS = 6
N_POSE = POSE_POINTS * POSE_POINTS
POSE_STEPS = 64            # steps per body height (a byte reaches ~4 body heights)
# Mirroring exchanges the left and right points (the descriptor's order: pelvis, head,
# l_hand, r_hand, l_foot, r_foot).
POSE_MIRROR = np.array([0, 1, 3, 2, 5, 4])


def element_weights(strength: np.ndarray, threshold: float, ramp: float = WEIGHT_RAMP) -> np.ndarray:
    """Weights in [0, 1], multiples of 1/WEIGHT_LEVELS, of elements whose twist regions have
    |GLI| ``strength``: 0 at the threshold, 1 from threshold + ramp, smooth (C^1) between."""
    x = np.clip((np.asarray(strength, dtype=np.float64) - threshold) / ramp, 0.0, 1.0)
    return np.round(x * x * (3.0 - 2.0 * x) * WEIGHT_LEVELS) / WEIGHT_LEVELS


@njit(cache=True, nogil=True)
def _quantile_positions(weights, cum, p, lo, hi, share, out, s, col):
    """Where along strand p (``cum[p]``'s unit) rows lo..hi have accumulated ``share`` and
    ``1 - share`` of their weight (share <= 0.5), into ``out[s, col]`` and ``out[s, col + 1]``.

    Each segment's weight is spread evenly along it, so the answers move continuously with
    the weights. One scan finds both.
    """
    total = 0.0
    for i in range(lo, hi + 1):
        total += weights[i]
    if total <= 0.0:
        out[s, col], out[s, col + 1] = cum[p, lo], cum[p, hi + 1]
        return
    first, second = share * total, (1.0 - share) * total
    out[s, col] = out[s, col + 1] = cum[p, hi + 1]
    found = False
    acc = 0.0
    for i in range(lo, hi + 1):
        w = weights[i]
        if w > 0.0:
            if not found and acc + w >= first:
                out[s, col] = cum[p, i] + (first - acc) / w * (cum[p, i + 1] - cum[p, i])
                found = True
            if acc + w >= second:
                out[s, col + 1] = cum[p, i] + (second - acc) / w * (cum[p, i + 1] - cum[p, i])
                return
        acc += w


@njit(cache=True, nogil=True, inline="always")
def region_extents(subs, count, matrix, cum_a, pa, cum_b, pb, out, rows, cols):
    """Where each region's |GLI| begins and ends along strand a and strand b, into ``out``.

    ``out[s]``: position on a where 10 % of region s's row mass is reached, where 90 % is,
    and the same two on b (absolute lengths along the strands, ``cum_a[pa]`` and
    ``cum_b[pb]`` the cumulative segment lengths). ``rows`` and ``cols`` are scratch of at
    least the matrix's row and column counts.
    """
    for s in range(count):
        i0, i1, j0, j1 = int(subs[s, 0]), int(subs[s, 1]), int(subs[s, 2]), int(subs[s, 3])
        for j in range(j0, j1 + 1):
            cols[j] = 0.0
        for i in range(i0, i1 + 1):
            row = 0.0
            for j in range(j0, j1 + 1):
                v = abs(matrix[i, j])
                row += v
                cols[j] += v
            rows[i] = row
        _quantile_positions(rows, cum_a, pa, i0, i1, EXTENT_SHARE, out, s, 0)
        _quantile_positions(cols, cum_b, pb, j0, j1, EXTENT_SHARE, out, s, 2)


@njit(cache=True, nogil=True)
def _distance(pos_p, f, joint_p, p, v, pos_q, joint_q, q, w):
    """Distance in frame f between joint v of strand p and joint w of strand q."""
    x, y = joint_p[p, v], joint_q[q, w]
    return np.sqrt((pos_p[f, x, 0] - pos_q[f, y, 0]) ** 2 + (pos_p[f, x, 1] - pos_q[f, y, 1]) ** 2
                   + (pos_p[f, x, 2] - pos_q[f, y, 2]) ** 2)


@njit(cache=True, nogil=True)
def _free_fractions(extents, s, r0, r1, c0, c1, strands):
    """Free strand between each window end and where region s's GLI begins, as fractions of
    the strand's length: (a-start, a-end, b-start, b-end). ``strands``: :class:`Strands`."""
    cum_a, pa, m, cum_b, pb, n = strands.cum_a, strands.pa, strands.m, strands.cum_b, strands.pb, strands.n
    len_a = cum_a[pa, m] if cum_a[pa, m] > 0 else 1.0
    len_b = cum_b[pb, n] if cum_b[pb, n] > 0 else 1.0
    return ((extents[s, 0] - cum_a[pa, r0]) / len_a, (cum_a[pa, r1 + 1] - extents[s, 1]) / len_a,
            (extents[s, 2] - cum_b[pb, c0]) / len_b, (cum_b[pb, c1 + 1] - extents[s, 3]) / len_b)


@njit(cache=True, nogil=True)
def _pair_cost(pair, free):
    """Free strand of twisting ``pair`` of ends: the sum of its two ends' free fractions."""
    if pair == 0:
        return free[0] + free[2]
    if pair == 1:
        return free[1] + free[3]
    if pair == 2:
        return free[0] + free[3]
    if pair == 3:
        return free[1] + free[2]
    if pair == 4:
        return free[0] + free[1]
    return free[2] + free[3]


@njit(cache=True, nogil=True)
def _pair_distance(pair, r0, r1, c0, c1, strands):
    """Distance in space between the two ends of ``pair`` of the window (r0..r1, c0..c1)."""
    pa, pb, pos_a, pos_b, f = strands.pa, strands.pb, strands.pos_a, strands.pos_b, strands.f
    joint_a, joint_b = strands.joint_a, strands.joint_b
    if pair == 0:
        return _distance(pos_a, f, joint_a, pa, r0, pos_b, joint_b, pb, c0)
    if pair == 1:
        return _distance(pos_a, f, joint_a, pa, r1 + 1, pos_b, joint_b, pb, c1 + 1)
    if pair == 2:
        return _distance(pos_a, f, joint_a, pa, r0, pos_b, joint_b, pb, c1 + 1)
    if pair == 3:
        return _distance(pos_a, f, joint_a, pa, r1 + 1, pos_b, joint_b, pb, c0)
    if pair == 4:
        return _distance(pos_a, f, joint_a, pa, r0, pos_a, joint_a, pa, r1 + 1)
    return _distance(pos_b, f, joint_b, pb, c0, pos_b, joint_b, pb, c1 + 1)


@njit(cache=True, nogil=True)
def _pair_key(pair, extents, s, gli, r0, r1, c0, c1, strands):
    """Sort key of twisting ``pair`` of ends to remove region s from window (r0..r1, c0..c1):
    (free strand between the two ends and where the region's GLI begins, as fractions of
    each strand's length; -|GLI|; distance between the two ends in space)."""
    free = _free_fractions(extents, s, r0, r1, c0, c1, strands)
    return _pair_cost(pair, free), -abs(gli), _pair_distance(pair, r0, r1, c0, c1, strands)


@njit(cache=True, nogil=True)
def _less(x, y):
    """Lexicographic x < y for the 3-tuple keys (spelled out: numba's tuple < is not).

    The first two components count as equal within 1e-9: they are sums of lengths computed
    in different orders for mirror-image configurations, and rounding must not decide.
    """
    if abs(x[0] - y[0]) > 1e-9:
        return x[0] < y[0]
    if abs(x[1] - y[1]) > 1e-9:
        return x[1] < y[1]
    return x[2] < y[2]


@njit(cache=True, nogil=True, inline="always")
def merge_into_regions(subs, count, prefix):
    """Merge overlapping minimal subtangles into twist regions, in place; return their count.

    Blocks that share a cell are merged into their bounding box until no two boxes overlap
    (boxes only grow, so the result does not depend on the order); a region's GLI is the sum
    of the matrix over its box, from the matrix's 2-D prefix sums ``prefix``
    (:func:`tangleidx.subtangles.fill_prefix`). Rows end in (i0, i1, j0, j1) order.
    """
    kept = count
    changed = True
    while changed:
        changed = False
        a = 0
        while a < kept:
            b = a + 1
            while b < kept:
                if not (subs[b, 1] < subs[a, 0] or subs[b, 0] > subs[a, 1]
                        or subs[b, 3] < subs[a, 2] or subs[b, 2] > subs[a, 3]):
                    subs[a, 0] = min(subs[a, 0], subs[b, 0]); subs[a, 1] = max(subs[a, 1], subs[b, 1])
                    subs[a, 2] = min(subs[a, 2], subs[b, 2]); subs[a, 3] = max(subs[a, 3], subs[b, 3])
                    kept -= 1
                    for c in range(5):        # the last box takes b's place
                        subs[b, c] = subs[kept, c]
                    changed = True
                else:
                    b += 1
            a += 1
    if kept < count:
        for a in range(kept):
            subs[a, 4] = _window_sum(prefix, int(subs[a, 0]), int(subs[a, 1]), int(subs[a, 2]), int(subs[a, 3]))
        sort_blocks(subs, kept)   # merged boxes can leave the scan order
    return kept


@njit(cache=True, nogil=True)
def _window_sum(prefix, r0, r1, c0, c1):
    if r0 > r1 or c0 > c1:
        return 0.0
    return prefix[r1 + 1, c1 + 1] - prefix[r0, c1 + 1] - prefix[r1 + 1, c0] + prefix[r0, c0]


@njit(cache=True, nogil=True)
def new_untangle_workspace(max_regions, size):
    """Scratch for :func:`untangle_into`: (extents, alive, row mass, column mass)."""
    return (np.zeros((max_regions, 4)), np.zeros(max_regions, dtype=np.bool_), np.zeros(size), np.zeros(size))


@njit(cache=True, nogil=True)
def untangle_kernel(subs, count, matrix, m, n, cum_a, cum_b, joints_a, joints_b, kinds, twists, glis, strengths):
    """Untangle one tangle; see the module docstring.

    ``subs[:count]`` are the twist regions (i0, i1, j0, j1, gli) from
    :func:`merge_into_regions` of the m x n ``matrix``; ``cum_a`` (m+1,) and ``cum_b`` (n+1,)
    the cumulative segment lengths along the strands; ``joints_a`` (m+1, 3) and ``joints_b``
    (n+1, 3) the joints along them. Writes the elements into kinds, twists, glis, strengths and returns
    how many (-1 if they do not fit).
    """
    prefix = np.zeros((m + 1, n + 1))
    fill_prefix(matrix, m, n, prefix, np.zeros(m + 1), np.zeros(m + 1))
    strands = Strands(cum_a.reshape(1, m + 1), 0, m, cum_b.reshape(1, n + 1), 0, n,
                      joints_a.reshape(1, m + 1, 3), joints_b.reshape(1, n + 1, 3), 0,
                      np.arange(m + 1).reshape(1, m + 1), np.arange(n + 1).reshape(1, n + 1))
    return untangle_into(subs, count, prefix, matrix, strands, kinds, twists, glis, strengths, 0,
                         new_untangle_workspace(max(count, 1), max(m, n)))


@njit(cache=True, nogil=True, inline="always")
def untangle_into(subs, count, prefix, matrix, strands, kinds, twists, glis, strengths, offset, workspace):
    """:func:`untangle_kernel` without allocation or slicing.

    ``prefix`` holds the matrix's 2-D prefix sums; ``strands`` (:class:`Strands`) the two
    strands' lengths and joints.
    Elements go to kinds/twists/glis from ``offset``; returns how many (-1 if they do not
    fit). ``workspace`` comes from :func:`new_untangle_workspace`.
    """
    m, n = strands.m, strands.n
    extents, alive, rows, cols = workspace
    region_extents(subs, count, matrix, strands.cum_a, strands.pa, strands.cum_b, strands.pb, extents, rows, cols)
    for s in range(count):
        alive[s] = True
    n_alive = count
    r0, r1, c0, c1 = 0, m - 1, 0, n - 1
    n_out = 0
    last_pair = -1
    letter = H
    while n_alive > 0:
        lo_i, hi_i, lo_j, hi_j = m, -1, n, -1
        for s in range(count):
            if alive[s]:
                lo_i = min(lo_i, int(subs[s, 0])); hi_i = max(hi_i, int(subs[s, 1]))
                lo_j = min(lo_j, int(subs[s, 2])); hi_j = max(hi_j, int(subs[s, 3]))
        # The valid (region, pair) of least _pair_key; the distance, its last component, is
        # only computed when the first two tie (rarely), as is best_d for the leader.
        best_s, best_pair = -1, -1
        best_cost = best_g = best_d = np.inf
        for s in range(count):
            if not alive[s]:
                continue
            i0, i1, j0, j1 = int(subs[s, 0]), int(subs[s, 1]), int(subs[s, 2]), int(subs[s, 3])
            at_as, at_ae, at_bs, at_be = i0 == lo_i, i1 == hi_i, j0 == lo_j, j1 == hi_j
            free = (0.0, 0.0, 0.0, 0.0)        # computed at the region's first valid pair
            have_free = False
            g = -abs(subs[s, 4])
            for pair in range(6):
                if pair == 0: ok = at_as and at_bs
                elif pair == 1: ok = at_ae and at_be
                elif pair == 2: ok = at_as and at_be
                elif pair == 3: ok = at_ae and at_bs
                elif pair == 4: ok = at_as and at_ae
                else: ok = at_bs and at_be
                if not ok:
                    continue
                if not have_free:
                    free = _free_fractions(extents, s, r0, r1, c0, c1, strands)
                    have_free = True
                cost = _pair_cost(pair, free)
                if best_s < 0:
                    better = True
                    best_d = np.nan                        # not computed yet
                elif abs(cost - best_cost) > 1e-9:         # the tolerances of _less
                    better = cost < best_cost
                elif abs(g - best_g) > 1e-9:
                    better = g < best_g
                else:
                    if np.isnan(best_d):
                        best_d = _pair_distance(best_pair, r0, r1, c0, c1, strands)
                    d = _pair_distance(pair, r0, r1, c0, c1, strands)
                    better = d < best_d
                    if better:
                        best_d = d
                if better:
                    if best_s >= 0 and not (abs(cost - best_cost) <= 1e-9 and abs(g - best_g) <= 1e-9):
                        best_d = np.nan
                    best_s, best_pair, best_cost, best_g = s, pair, cost, g
        if offset + n_out >= kinds.shape[0]:
            return -1
        if best_s >= 0:
            s = best_s
            i0, i1, j0, j1 = int(subs[s, 0]), int(subs[s, 1]), int(subs[s, 2]), int(subs[s, 3])
            if last_pair >= 0 and PAIR_KIND[best_pair] != PAIR_KIND[last_pair]:
                letter = V if letter == H else H
            last_pair = best_pair
            before = _window_sum(prefix, r0, r1, c0, c1)
            if best_pair == 0 or best_pair == 2 or best_pair == 4:
                r0 = i1 + 1
            if best_pair == 1 or best_pair == 3 or best_pair == 4:
                r1 = i0 - 1
            if best_pair == 0 or best_pair == 3 or best_pair == 5:
                c0 = j1 + 1
            if best_pair == 1 or best_pair == 2 or best_pair == 5:
                c1 = j0 - 1
            kinds[offset + n_out] = PAIR_KIND[best_pair]
            twists[offset + n_out] = letter
            glis[offset + n_out] = before - _window_sum(prefix, r0, r1, c0, c1)   # the GLI the twist releases
            strengths[offset + n_out] = subs[s, 4]
            n_out += 1
            for t in range(count):
                if alive[t] and (t == s or subs[t, 0] < r0 or subs[t, 1] > r1 or subs[t, 2] < c0 or subs[t, 3] > c1):
                    alive[t] = False
                    n_alive -= 1
        else:
            # Non-rational remainder: record the strongest region as it stands, and drop it.
            s = -1
            for t in range(count):
                if alive[t] and (s < 0 or abs(subs[t, 4]) > abs(subs[s, 4])):
                    s = t
            best_pair, best = 0, (np.inf, np.inf, np.inf)
            for pair in range(6):
                key = _pair_key(pair, extents, s, subs[s, 4], r0, r1, c0, c1, strands)
                if _less(key, best):
                    best_pair, best = pair, key
            kinds[offset + n_out] = PAIR_KIND[best_pair]
            twists[offset + n_out] = N
            glis[offset + n_out] = subs[s, 4]
            strengths[offset + n_out] = subs[s, 4]
            n_out += 1
            alive[s] = False
            n_alive -= 1
    return n_out


def untangle(matrix: np.ndarray, threshold: float = 0.5, lengths_a=None, lengths_b=None,
             joints_a=None, joints_b=None) -> list[tuple[str, float, str]]:
    """The TangleList of one m x n GLI matrix, as ``[(type, gli, twist), ...]``.

    ``lengths_a`` (m,) / ``lengths_b`` (n,) are the segment lengths along the strands and
    ``joints_a`` (m+1, 3) / ``joints_b`` (n+1, 3) the joints along them; they only break ties
    between twists (unit lengths and a straight line of joints when omitted).
    """

    matrix = np.ascontiguousarray(matrix, dtype=np.float64)
    m, n = matrix.shape
    la = np.ones(m) if lengths_a is None else np.asarray(lengths_a, dtype=np.float64)
    lb = np.ones(n) if lengths_b is None else np.asarray(lengths_b, dtype=np.float64)
    ja = np.c_[np.arange(m + 1.0), np.zeros((m + 1, 2))] if joints_a is None else np.asarray(joints_a, float)
    jb = np.c_[np.arange(n + 1.0), np.ones((n + 1, 1)), np.zeros((n + 1, 1))] if joints_b is None else np.asarray(joints_b, float)
    subs = np.zeros((MAX_SUBTANGLES, 5))
    workspace = new_workspace(m, n)
    found = minimal_subtangles_into(matrix, m, n, threshold, subs, workspace)
    count = merge_into_regions(subs, found, workspace[0])
    kinds = np.zeros(MAX_ELEMENTS, np.uint8); twists = np.zeros(MAX_ELEMENTS, np.uint8); glis = np.zeros(MAX_ELEMENTS)
    strengths = np.zeros(MAX_ELEMENTS)
    k = untangle_kernel(subs, count, matrix, m, n, np.r_[0.0, np.cumsum(la)], np.r_[0.0, np.cumsum(lb)],
                        np.ascontiguousarray(ja), np.ascontiguousarray(jb), kinds, twists, glis, strengths)
    return [(KIND_NAMES[kinds[e]], float(glis[e]), TWIST_NAMES[twists[e]]) for e in range(k)]


def mass_from_elements(offsets: np.ndarray, path_pair: np.ndarray, gli: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mass_columns float32 (100, N), total float64 (N,)) from ragged elements.

    mass_columns[p, f] = sum of |gli| over frame f's elements on path pair p (summed in
    float64 in element order, then rounded to float32); total[f] = sum of |gli| over frame f.
    TangleTable's ``mass`` is ``mass_columns.T``, from here (TangleTable.from_elements) or
    from the index (``Index.table``). Elements with path_pair >= 100 are ignored (verify
    reports them); elements need not be sorted by path pair.
    """
    offsets = np.ascontiguousarray(offsets, dtype=np.int64)
    n = max(len(offsets) - 1, 0)
    cols = np.zeros((body.N_PATH_PAIRS, n), dtype=np.float32)
    total = np.zeros(n, dtype=np.float64)
    path_pair = np.ascontiguousarray(path_pair, dtype=np.uint8)
    gli = np.ascontiguousarray(gli, dtype=np.float64)
    # On all cores past 2 x 65536 frames: at 10^6 frames the writes scattered over the
    # (100, N) columns, and the first touch of their pages, cost ~0.25 s on one.
    over_ranges(_mass_kernel, n, offsets, path_pair, gli, cols, total, min_items=1 << 16)
    return cols, total


def total_from_elements(offsets: np.ndarray, gli: np.ndarray) -> np.ndarray:
    """float64 (N,): M[f] = sum of |gli| over frame f's elements, summed as
    :func:`mass_from_elements` sums its ``total`` (the same bits), without the (100, N)
    columns."""
    offsets = np.ascontiguousarray(offsets, dtype=np.int64)
    total = np.zeros(max(len(offsets) - 1, 0), dtype=np.float64)
    over_ranges(_total_kernel, len(total), offsets, np.ascontiguousarray(gli, dtype=np.float64), total,
                min_items=1 << 18)
    return total


@njit(cache=True, nogil=True)
def _total_kernel(offsets, gli, total, f0, f1):
    """:func:`total_from_elements`'s loop over frames f0..f1 - 1."""
    for f in range(f0, f1):
        frame_total = 0.0
        for e in range(offsets[f], offsets[f + 1]):
            frame_total += abs(gli[e])
        total[f] = frame_total


@njit(cache=True, nogil=True, inline="always")
def frame_masses(offsets, path_pair, gli, f, acc):
    """Frame f's path-pair masses added into ``acc`` (float64 (100,), zero on entry) and its
    total M returned: |gli| summed in element order, elements on a path pair past the last
    counted in M only. The one definition of how masses are summed: mass_from_elements and
    the search's mass summary both go through it, so their float32 masses agree to the bit.
    The caller reads and resets the entries of the path pairs the frame's elements name."""
    n_pairs = acc.shape[0]
    frame_total = 0.0
    for e in range(offsets[f], offsets[f + 1]):
        g = abs(gli[e])
        frame_total += g
        if path_pair[e] < n_pairs:
            acc[path_pair[e]] += g
    return frame_total


@njit(cache=True, nogil=True)
def _mass_kernel(offsets, path_pair, gli, cols, total, f0, f1):
    """:func:`mass_from_elements`'s loop over frames f0..f1 - 1: one pass over their
    elements, a frame at a time."""
    n_pairs = cols.shape[0]
    acc = np.zeros(n_pairs)
    for f in range(f0, f1):
        total[f] = frame_masses(offsets, path_pair, gli, f, acc)
        for e in range(offsets[f], offsets[f + 1]):      # write and reset only the pairs this frame touched
            p = path_pair[e]
            if p < n_pairs and acc[p] != 0.0:
                cols[p, f] = acc[p]
                acc[p] = 0.0


@dataclass(frozen=True, init=False)
class TangleTable:
    """The TangleLists of F frames (100 path pairs each), in ragged arrays.

    Attributes
    ----------
    offsets : int64 (F + 1,)
        Frame f's elements are ``offsets[f]:offsets[f + 1]``, sorted by path pair, then in
        TangleList order.
    path_pair : uint8 (E,)
        ``10 * path_a + path_b`` (names in ``body.PATH_PAIR_NAMES``).
    kind : uint8 (E,)
        0 AB, 1 BA, 2 AA, 3 BB (``KIND_NAMES``).
    twist : uint8 (E,)
        0 H, 1 V, 2 N = non-rational remainder (``TWIST_NAMES``).
    gli : float64 (E,)
        GLI of the untwisted subtangle (dimensionless).
    weight : float64 (E,)
        How much the element counts in the graded similarity, in [0, 1]: a multiple of
        1/255 rising smoothly with the strength of the element's twist region past the
        threshold (:func:`element_weights`; docs/ALGORITHM.md §6). 1 when not given.
    pose : uint8 (F, N_POSE)
        The pair's relative pose: distances between A's and B's pelvis and end effectors in
        body heights, in steps of 1/POSE_STEPS (:func:`tangleidx.descriptor.relative_pose`;
        docs/ALGORITHM.md §7). 0 when not given.
    mass : float32 (F, 100)
        Sum of |gli| over each path pair's elements (:func:`mass_from_elements`; the
        transpose of its (100, F) columns, so not C-contiguous). Computed from the elements
        on first use unless given: 400 bytes a frame, which most users of a table (the
        search, describe in the build) never need.
    """

    offsets: np.ndarray
    path_pair: np.ndarray
    kind: np.ndarray
    twist: np.ndarray
    gli: np.ndarray
    weight: np.ndarray
    pose: np.ndarray
    _mass: np.ndarray | None = field(default=None, repr=False)

    def __init__(self, offsets: np.ndarray, path_pair: np.ndarray, kind: np.ndarray, twist: np.ndarray,
                 gli: np.ndarray, mass: np.ndarray | None = None, weight: np.ndarray | None = None,
                 pose: np.ndarray | None = None):
        weight = np.ones(len(gli)) if weight is None else np.asarray(weight, dtype=np.float64)
        n = len(offsets) - 1
        pose = np.zeros((max(n, 0), N_POSE), np.uint8) if pose is None else np.asarray(pose, dtype=np.uint8)
        for name, value in (("offsets", offsets), ("path_pair", path_pair), ("kind", kind), ("twist", twist),
                            ("gli", gli), ("weight", weight), ("pose", pose), ("_mass", mass)):
            object.__setattr__(self, name, value)

    @property
    def mass(self) -> np.ndarray:
        if self._mass is None:
            columns, _ = mass_from_elements(self.offsets, self.path_pair, self.gli)
            object.__setattr__(self, "_mass", columns.T)
        return self._mass

    @property
    def n_frames(self) -> int:
        return len(self.offsets) - 1

    @property
    def n_elements(self) -> int:
        return len(self.gli)

    @staticmethod
    def from_elements(n_frames: int, frame: np.ndarray, path_pair, kind, twist, gli, weight=None,
                      pose=None) -> "TangleTable":
        """Build a table from flat element arrays already sorted by (frame, path pair, order)."""
        frame = np.asarray(frame, dtype=np.int64)
        offsets = np.zeros(n_frames + 1, dtype=np.int64)
        np.cumsum(np.bincount(frame, minlength=n_frames), out=offsets[1:])
        return TangleTable(offsets, np.asarray(path_pair, dtype=np.uint8), np.asarray(kind, dtype=np.uint8),
                           np.asarray(twist, dtype=np.uint8), np.asarray(gli, dtype=np.float64),
                           weight=weight, pose=pose)

    @staticmethod
    def empty(n_frames: int) -> "TangleTable":
        z = np.zeros(0)
        return TangleTable.from_elements(n_frames, z.astype(np.int64), z, z, z, z)

    def element_frame(self) -> np.ndarray:
        """Frame number of every element, shape (E,)."""
        return np.repeat(np.arange(self.n_frames), np.diff(self.offsets))

    def take(self, indices) -> "TangleTable":
        """The frames ``indices`` (in that order) as a new table."""
        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        counts = self.offsets[indices + 1] - self.offsets[indices]
        starts = self.offsets[indices]
        # Element index of each kept element: its frame's start plus its rank within the frame.
        rank = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        elem = np.repeat(starts, counts) + rank
        offsets = np.zeros(len(indices) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        return TangleTable(offsets, self.path_pair[elem], self.kind[elem], self.twist[elem],
                           self.gli[elem], None if self._mass is None else self._mass[indices],
                           weight=self.weight[elem], pose=self.pose[indices])

    @staticmethod
    def concatenate(tables) -> "TangleTable":
        tables = list(tables)
        if not tables:
            return TangleTable.empty(0)
        shift = np.cumsum([0] + [t.n_elements for t in tables[:-1]])
        offsets = np.concatenate([[0]] + [t.offsets[1:] + s for t, s in zip(tables, shift)])
        return TangleTable(
            offsets.astype(np.int64),
            np.concatenate([t.path_pair for t in tables]),
            np.concatenate([t.kind for t in tables]),
            np.concatenate([t.twist for t in tables]),
            np.concatenate([t.gli for t in tables]),
            np.concatenate([t._mass for t in tables]) if all(t._mass is not None for t in tables) else None,
            weight=np.concatenate([t.weight for t in tables]),
            pose=np.concatenate([t.pose for t in tables]),
        )

    def frame_elements(self, f: int) -> list[tuple[str, str, float, str]]:
        """Frame f's elements as ``(path pair name, type, gli, twist)``."""
        sl = slice(self.offsets[f], self.offsets[f + 1])
        return [(body.PATH_PAIR_NAMES[p], KIND_NAMES[k], float(g), TWIST_NAMES[t])
                for p, k, g, t in zip(self.path_pair[sl], self.kind[sl], self.gli[sl], self.twist[sl])]

    def equals(self, other: "TangleTable", atol: float = 0.0) -> bool:
        """Same frames, same elements (GLI within ``atol``)."""
        return (np.array_equal(self.offsets, other.offsets)
                and np.array_equal(self.path_pair, other.path_pair)
                and np.array_equal(self.kind, other.kind)
                and np.array_equal(self.twist, other.twist)
                and np.allclose(self.gli, other.gli, rtol=0, atol=atol)
                and np.array_equal(self.weight, other.weight)
                and np.array_equal(self.pose, other.pose))
