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
    many; -1 if ``out`` has too few rows.

    Blocks are visited with i0 and j0 descending and i1, j1 ascending, so every proper
    sub-block of a block comes before it. A qualifying block is minimal exactly when it
    contains no minimal block found so far. For the current corner (i0, j0), ``stair[i1]`` is
    the smallest j1 of a found minimal block inside rows i0..i1 and columns from j0: every
    block (i0, i1, j0, j1 >= stair[i1]) contains one, so the scan over j1 stops there. Blocks
    whose positive and negative parts both stay within the threshold cannot qualify.
    """
    size_m, size_n = matrix.shape
    return minimal_subtangles_into(matrix, m, n, threshold, out, new_workspace(size_m, size_n))


@njit(cache=True, nogil=True, inline="always")
def _bound(posprefix, negprefix, i0, i1, j0, j1):
    """max(positive part, negative part) of rows i0..i1-1 x columns j0..j1-1."""
    pos = posprefix[i1, j1] - posprefix[i0, j1] - posprefix[i1, j0] + posprefix[i0, j0]
    neg = negprefix[i1, j1] - negprefix[i0, j1] - negprefix[i1, j0] + negprefix[i0, j0]
    return max(pos, neg)


@njit(cache=True, nogil=True)
def _any_block_exceeds(prefix, m, n, threshold, scratch):
    """Whether some block's |sum| exceeds the threshold: max and min block sums by Kadane's
    scan over columns for every pair of rows, O(m^2 n) instead of O(m^2 n^2)."""
    for i0 in range(m):
        for i1 in range(i0 + 1, m + 1):
            low = high = 0.0           # extreme prefix sums over columns so far
            for j in range(1, n + 1):
                c = prefix[i1, j] - prefix[i0, j]
                if c - low > threshold or high - c > threshold:
                    return True
                low = min(low, c)
                high = max(high, c)
    return False


@njit(cache=True, nogil=True)
def new_workspace(size_m, size_n):
    """Scratch arrays for :func:`minimal_subtangles_into` on matrices up to size_m x size_n."""
    return (np.zeros((size_m + 1, size_n + 1)), np.zeros((size_m + 1, size_n + 1)),
            np.zeros((size_m + 1, size_n + 1)),
            np.zeros((size_m + 1, size_n + 1, size_m), dtype=np.int64), np.zeros(size_m, dtype=np.int64))


@njit(cache=True, nogil=True)
def minimal_subtangles_into(matrix, m, n, threshold, out, workspace):
    """:func:`minimal_subtangles_kernel` with caller-owned scratch arrays (no allocation)."""
    prefix, posprefix, negprefix, best, stair = workspace
    for i in range(m + 1):
        prefix[i, 0] = posprefix[i, 0] = negprefix[i, 0] = 0.0
    for j in range(n + 1):
        prefix[0, j] = posprefix[0, j] = negprefix[0, j] = 0.0
    for i in range(m):
        for j in range(n):
            v = matrix[i, j]
            prefix[i + 1, j + 1] = v + prefix[i, j + 1] + prefix[i + 1, j] - prefix[i, j]
            posprefix[i + 1, j + 1] = max(v, 0.0) + posprefix[i, j + 1] + posprefix[i + 1, j] - posprefix[i, j]
            negprefix[i + 1, j + 1] = max(-v, 0.0) + negprefix[i, j + 1] + negprefix[i + 1, j] - negprefix[i, j]
    if not _any_block_exceeds(prefix, m, n, threshold, stair):
        return 0
    # best[i0, j0, i1]: smallest j1 of a minimal block with rows in i0..i1 and first column >= j0
    # (n: none). Only the borders need setting; every inner entry is written before it is read.
    for i1 in range(m):
        for j0 in range(n + 1):
            best[m, j0, i1] = n
        for i0 in range(m + 1):
            best[i0, n, i1] = n
    count = 0
    for i0 in range(m - 1, -1, -1):
        for j0 in range(n - 1, -1, -1):
            for i1 in range(m):
                stair[i1] = min(best[i0 + 1, j0, i1], best[i0, j0 + 1, i1])
            # |block sum| <= max(its positive part, its negative part), and both only grow with
            # the block: skip the corner, a row range, or a block whose bound stays within.
            if _bound(posprefix, negprefix, i0, m, j0, n) <= threshold:
                for i1 in range(m):
                    best[i0, j0, i1] = stair[i1]
                continue
            for i1 in range(i0, m):
                if _bound(posprefix, negprefix, i0, i1 + 1, j0, n) <= threshold:
                    continue
                for j1 in range(j0, stair[i1]):
                    if _bound(posprefix, negprefix, i0, i1 + 1, j0, j1 + 1) <= threshold:
                        continue
                    s = prefix[i1 + 1, j1 + 1] - prefix[i0, j1 + 1] - prefix[i1 + 1, j0] + prefix[i0, j0]
                    if abs(s) <= threshold:
                        continue
                    if count >= out.shape[0]:
                        return -1
                    out[count, 0] = i0
                    out[count, 1] = i1
                    out[count, 2] = j0
                    out[count, 3] = j1
                    out[count, 4] = s
                    count += 1
                    for later in range(i1, m):
                        stair[later] = min(stair[later], j1)
                    break
            for i1 in range(m):
                best[i0, j0, i1] = stair[i1]
    sort_blocks(out, count)   # into (i0, i1, j0, j1) order, the order the untangling scans
    return count


@njit(cache=True, nogil=True)
def sort_blocks(blocks, count):
    """Sort rows (i0, i1, j0, j1, gli) of ``blocks[:count]`` by (i0, i1, j0, j1), in place."""
    for a in range(1, count):
        b = a
        while b > 0 and (blocks[b - 1, 0], blocks[b - 1, 1], blocks[b - 1, 2], blocks[b - 1, 3]) > \
                (blocks[b, 0], blocks[b, 1], blocks[b, 2], blocks[b, 3]):
            for c in range(5):
                blocks[b - 1, c], blocks[b, c] = blocks[b, c], blocks[b - 1, c]
            b -= 1
