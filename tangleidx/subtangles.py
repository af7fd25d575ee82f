"""Minimal subtangles of a GLI matrix (paper §3.3.2).

In: one path pair's GLI matrix (m x n: segment i of strand a against segment j of strand b)
and the threshold (0.5). Out: every *minimal subtangle*, a contiguous sub-matrix
rows i0..i1 x columns j0..j1 whose sum exceeds the threshold in magnitude and that contains
no smaller such sub-matrix, with its GLI (the sum).

The sum of every block comes from one 2-D prefix sum (four look-ups a block). Minimality
uses one containment table: ``C(R)`` is true when block R contains a qualifying block, and
``C(R) = Q(R) or C`` of R's four one-step shrinks (drop the first/last row/column), because
every proper sub-block of R lies inside one of those shrinks. R is minimal when it qualifies
and none of its shrinks contains a qualifying block.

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

    Writes rows (i0, i1, j0, j1, gli) into ``out`` (capacity rows) in (i0, i1, j0, j1) order
    and returns how many; -1 if ``out`` is too small.
    """
    prefix = np.zeros((m + 1, n + 1))
    absprefix = np.zeros((m + 1, n + 1))
    for i in range(m):
        for j in range(n):
            v = matrix[i, j]
            prefix[i + 1, j + 1] = v + prefix[i, j + 1] + prefix[i + 1, j] - prefix[i, j]
            absprefix[i + 1, j + 1] = abs(v) + absprefix[i, j + 1] + absprefix[i + 1, j] - absprefix[i, j]
    # contains[i0, h, j0, w]: block rows i0..i0+h, cols j0..j0+w contains a qualifying block.
    contains = np.zeros((m, m, n, n), dtype=np.bool_)
    qualifies = np.zeros((m, m, n, n), dtype=np.bool_)
    for h in range(m):
        for w in range(n):
            for i0 in range(m - h):
                i1 = i0 + h + 1
                for j0 in range(n - w):
                    j1 = j0 + w + 1
                    q = False
                    # |sum| <= sum of |entries|: skip the exact sum when the bound fails.
                    if absprefix[i1, j1] - absprefix[i0, j1] - absprefix[i1, j0] + absprefix[i0, j0] > threshold:
                        s = prefix[i1, j1] - prefix[i0, j1] - prefix[i1, j0] + prefix[i0, j0]
                        q = abs(s) > threshold
                    qualifies[i0, h, j0, w] = q
                    c = q
                    if not c and h > 0:
                        c = contains[i0 + 1, h - 1, j0, w] or contains[i0, h - 1, j0, w]
                    if not c and w > 0:
                        c = contains[i0, h, j0 + 1, w - 1] or contains[i0, h, j0, w - 1]
                    contains[i0, h, j0, w] = c
    count = 0
    for i0 in range(m):
        for i1 in range(i0, m):
            h = i1 - i0
            for j0 in range(n):
                for j1 in range(j0, n):
                    w = j1 - j0
                    if not qualifies[i0, h, j0, w]:
                        continue
                    if h > 0 and (contains[i0 + 1, h - 1, j0, w] or contains[i0, h - 1, j0, w]):
                        continue
                    if w > 0 and (contains[i0, h, j0 + 1, w - 1] or contains[i0, h, j0, w - 1]):
                        continue
                    if count >= out.shape[0]:
                        return -1
                    out[count, 0] = i0
                    out[count, 1] = i1
                    out[count, 2] = j0
                    out[count, 3] = j1
                    out[count, 4] = prefix[i1 + 1, j1 + 1] - prefix[i0, j1 + 1] - prefix[i1 + 1, j0] + prefix[i0, j0]
                    count += 1
    return count
