"""Minimal subtangles of a GLI matrix (paper §3.3.2).

In: one path pair's GLI matrix (m x n: segment i of strand a against segment j of strand b)
and the threshold (0.5). Out: every *minimal subtangle*, a contiguous sub-matrix
rows i0..i1 x columns j0..j1 whose sum exceeds the threshold in magnitude and that contains
no smaller such sub-matrix, with its GLI (the sum).

The sum of every block comes from one 2-D prefix sum (four look-ups a block). In the numpy
version, minimality uses one containment table: ``C(R)`` is true when block R contains a
qualifying block, computed for all blocks by four cumulative ORs (one per bound); R is
minimal when it qualifies and none of its four one-step shrinks (drop the first/last
row/column) contains a qualifying block, since every proper sub-block lies in one of them.

``minimal_subtangles`` is the readable numpy version (all blocks at once, used in tests and
docs); ``minimal_subtangles_kernel`` is the compiled version the batch pipeline calls, with
the same answer (tests check they agree).
"""

from __future__ import annotations

import numpy as np
from numba import njit

DEFAULT_THRESHOLD = 0.5


def block_sums(matrix: np.ndarray) -> np.ndarray:
    """Sums of every block of ``matrix`` (m, n): ``S[i0, i1, j0, j1]`` (NaN where i0 > i1 or j0 > j1)."""
    m, n = matrix.shape
    prefix = np.zeros((m + 1, n + 1))
    prefix[1:, 1:] = np.asarray(matrix, dtype=np.float64).cumsum(0).cumsum(1)
    i0 = np.arange(m)[:, None, None, None]
    i1 = np.arange(m)[None, :, None, None] + 1
    j0 = np.arange(n)[None, None, :, None]
    j1 = np.arange(n)[None, None, None, :] + 1
    sums = prefix[i1, j1] - prefix[i0, j1] - prefix[i1, j0] + prefix[i0, j0]
    valid = (i0 < i1) & (j0 < j1)
    return np.where(valid, sums, np.nan)


def minimal_subtangles(matrix: np.ndarray, threshold: float = DEFAULT_THRESHOLD) -> np.ndarray:
    """All minimal subtangles of one GLI matrix.

    Parameters
    ----------
    matrix : ndarray, shape (m, n)
        GLI of segment i of strand a against segment j of strand b.
    threshold : float
        A block is a subtangle when ``|sum| > threshold`` (0.5 in the paper).

    Returns
    -------
    ndarray, shape (k, 5)
        Rows ``(i0, i1, j0, j1, gli)``, inclusive bounds, sorted by (i0, i1, j0, j1).
    """
    sums = block_sums(matrix)
    qualifies = np.abs(np.nan_to_num(sums)) > threshold
    # contains[i0, i1, j0, j1]: some qualifying block (a, b, c, d) has i0<=a<=b<=i1, j0<=c<=d<=j1.
    # Cumulative "any" along each bound does it: a >= i0 (reverse), b <= i1, c >= j0 (reverse), d <= j1.
    contains = qualifies.copy()
    contains = np.flip(np.logical_or.accumulate(np.flip(contains, 0), axis=0), 0)
    contains = np.logical_or.accumulate(contains, axis=1)
    contains = np.flip(np.logical_or.accumulate(np.flip(contains, 2), axis=2), 2)
    contains = np.logical_or.accumulate(contains, axis=3)
    m, n = matrix.shape
    # pad[a, b + 1, c, d + 1] = contains[a, b, c, d]; the extra planes (a = m, b = -1, ...) are
    # the empty blocks a one-row or one-column shrink produces, which contain nothing.
    pad = np.zeros((m + 1, m + 1, n + 1, n + 1), dtype=bool)
    pad[:m, 1:, :n, 1:] = contains
    i0, i1, j0, j1 = np.nonzero(qualifies)
    shrunk = (
        pad[i0 + 1, i1 + 1, j0, j1 + 1]    # drop the first row
        | pad[i0, i1, j0, j1 + 1]          # drop the last row
        | pad[i0, i1 + 1, j0 + 1, j1 + 1]  # drop the first column
        | pad[i0, i1 + 1, j0, j1]          # drop the last column
    )
    keep = ~shrunk
    out = np.stack([i0[keep], i1[keep], j0[keep], j1[keep], sums[i0, i1, j0, j1][keep]], axis=1)
    return out.reshape(-1, 5)


@njit(cache=True, nogil=True)
def minimal_subtangles_kernel(matrix, m, n, threshold, out):
    """Compiled twin of :func:`minimal_subtangles` on the top-left (m, n) block of ``matrix``.

    Writes rows (i0, i1, j0, j1, gli) into ``out`` in (i0, i1, j0, j1) order and returns how
    many; -1 if ``out`` has too few rows. See :func:`minimal_subtangles_into` for the method.
    """
    size_m, size_n = matrix.shape
    return minimal_subtangles_into(matrix, m, n, threshold, out, new_workspace(size_m, size_n))


@njit(cache=True, nogil=True)
def new_workspace(size_m, size_n):
    """Scratch arrays for :func:`minimal_subtangles_into` on matrices up to size_m x size_n:
    (2-D prefix sums, prefix over rows of each row's positive part, the same of the negative
    part, the best table, each row range's slot in it, and one row range's column prefix
    sums)."""
    n_slots = size_m * (size_m + 1) // 2 + 1
    return (np.zeros((size_m + 1, size_n + 1)), np.zeros(size_m + 1), np.zeros(size_m + 1),
            np.zeros((n_slots, size_n + 1), dtype=np.int64), np.zeros((size_m + 1, size_m + 1), dtype=np.int64),
            np.zeros(size_n + 1))


@njit(cache=True, nogil=True, inline="always")
def fill_prefix(matrix, m, n, prefix, posrows, negrows):
    """2-D prefix sums of the (m, n) matrix (``prefix[i, j]`` = sum of rows < i, columns < j),
    and prefix sums over rows of each row's positive and negative parts."""
    for j in range(n + 1):
        prefix[0, j] = 0.0
    posrows[0] = negrows[0] = 0.0
    for i in range(m):
        acc = pos = neg = 0.0
        prefix[i + 1, 0] = 0.0
        for j in range(n):
            v = matrix[i, j]
            acc += v
            prefix[i + 1, j + 1] = prefix[i, j + 1] + acc
            pos += max(v, 0.0)
            neg += max(-v, 0.0)
        posrows[i + 1] = posrows[i] + pos
        negrows[i + 1] = negrows[i] + neg


@njit(cache=True, nogil=True, inline="always")
def minimal_subtangles_into(matrix, m, n, threshold, out, workspace):
    """:func:`minimal_subtangles_kernel` with caller-owned scratch arrays (no allocation).

    Also leaves the matrix's 2-D prefix sums in ``workspace[0]`` for the later stages.

    Row ranges R = rows i0..i1 are visited shortest first, so both one-row shrinks of R
    (drop its first or its last row) come before it. ``best[slot[i0, i1], j0]`` is the
    smallest last column j1 of a qualifying block inside rows i0..i1 whose first column is
    >= j0 (n: none); slot 0 is "none at all", shared by every range the bound skips.

    For R and a first column j0 (descending), ``cap`` = the smallest of best of the two
    shrinks at j0 and best of R at j0 + 1: a block (R, j0..j1) with j1 >= cap contains a
    qualifying block, so only j1 < cap is scanned, and the first qualifying j1 there is a
    minimal subtangle (no qualifying proper sub-block exists: those with fewer rows or a
    later first column end at >= cap, those with an earlier last column do not qualify).

    Two exact tests skip work: a row range whose positive and negative parts both stay
    within the threshold holds no qualifying block (its slot is 0); and a first column j0
    from which no interval qualifies (the extremes of the column sums after j0, kept while j0
    descends) needs no scan. Each range's column sums are made in the same descending pass.
    The conditions are written with ``|`` rather than ``or`` so they compile to selects
    instead of unpredictable branches.
    """
    prefix, posrows, negrows, best, slot, row = workspace
    fill_prefix(matrix, m, n, prefix, posrows, negrows)
    for j0 in range(n + 1):
        best[0, j0] = n          # slot 0: "no qualifying block", shared by many row ranges
    used = 1
    count = 0
    for length in range(m):
        for i0 in range(m - length):
            i1 = i0 + length
            shrunk_first = slot[i0 + 1, i1] if length > 0 else 0
            shrunk_last = slot[i0, i1 - 1] if length > 0 else 0
            if max(posrows[i1 + 1] - posrows[i0], negrows[i1 + 1] - negrows[i0]) <= threshold:
                slot[i0, i1] = 0
                continue
            here = used                 # one pass over first columns j0, descending
            slot[i0, i1] = here
            used += 1
            cap = n
            best[here, n] = n
            c = prefix[i1 + 1, n] - prefix[i0, n]
            row[n] = c
            high_after = low_after = c       # extremes of row[j0 + 1:], kept while j0 descends:
            for j0 in range(n - 1, -1, -1):  # whether any interval starting at j0 qualifies
                cap = min(cap, best[shrunk_first, j0], best[shrunk_last, j0])
                base = prefix[i1 + 1, j0] - prefix[i0, j0]
                row[j0] = base
                starts_one = (high_after - base > threshold) | (base - low_after > threshold)
                high_after = base if base > high_after else high_after
                low_after = base if base < low_after else low_after
                if starts_one:
                    for j1 in range(j0, cap):
                        if abs(row[j1 + 1] - base) > threshold:
                            if count >= out.shape[0]:
                                return -1
                            out[count, 0] = i0
                            out[count, 1] = i1
                            out[count, 2] = j0
                            out[count, 3] = j1
                            out[count, 4] = row[j1 + 1] - base
                            count += 1
                            cap = j1
                            break
                best[here, j0] = cap
    sort_blocks(out, count)   # into (i0, i1, j0, j1) order, the order the untangling scans
    return count


@njit(cache=True, nogil=True)
def _block_key(blocks, r):
    return ((blocks[r, 0] * 64.0 + blocks[r, 1]) * 64.0 + blocks[r, 2]) * 64.0 + blocks[r, 3]


@njit(cache=True, nogil=True)
def sort_blocks(blocks, count):
    """Sort rows (i0, i1, j0, j1, gli) of ``blocks[:count]`` by (i0, i1, j0, j1), in place
    (insertion sort on one exact key: the bounds are small integers)."""
    for a in range(1, count):
        key = _block_key(blocks, a)
        b = a
        while b > 0 and _block_key(blocks, b - 1) > key:
            for c in range(5):
                blocks[b - 1, c], blocks[b, c] = blocks[b, c], blocks[b - 1, c]
            b -= 1
