"""Minimal subtangles against an oracle that shares nothing with tangleidx.subtangles.

The oracle sums every block cell by cell in plain Python (no prefix sums, no numpy) and calls
a block minimal when none of its proper sub-blocks qualifies, each looked up directly. The
paper's rule is that a subtangle's |GLI| *exceeds* the threshold: a block summing exactly to
it is not one. Matrices here are made of multiples of 1/8, so every block sum is exact in
floating point (a few dozen terms of at most 3 significant bits) and sums equal to the
threshold 0.5 are common: any ``>=`` in place of ``>`` changes the answer.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tangleidx.subtangles import minimal_subtangles, minimal_subtangles_kernel
from tangleidx.tanglelist import untangle


def oracle_block_sum(rows: list[list[float]], i0: int, i1: int, j0: int, j1: int) -> float:
    total = 0.0
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            total += rows[i][j]
    return total


def oracle_minimal_subtangles(matrix, threshold: float = 0.5) -> list[tuple[int, int, int, int, float]]:
    """Every minimal subtangle (i0, i1, j0, j1, sum), in (i0, i1, j0, j1) order, by brute force."""
    rows = [[float(v) for v in row] for row in np.asarray(matrix)]
    m, n = len(rows), len(rows[0])
    blocks = [(i0, i1, j0, j1) for i0 in range(m) for i1 in range(i0, m) for j0 in range(n) for j1 in range(j0, n)]
    qualifies = {blk for blk in blocks if abs(oracle_block_sum(rows, *blk)) > threshold}
    found = []
    for i0, i1, j0, j1 in blocks:
        if (i0, i1, j0, j1) not in qualifies:
            continue
        inner = [(a, b, c, d) for a in range(i0, i1 + 1) for b in range(a, i1 + 1)
                 for c in range(j0, j1 + 1) for d in range(c, j1 + 1)]
        if not any(blk in qualifies for blk in inner if blk != (i0, i1, j0, j1)):
            found.append((i0, i1, j0, j1, oracle_block_sum(rows, i0, i1, j0, j1)))
    return found


def kernel_subtangles(matrix, threshold: float = 0.5) -> list[tuple[int, int, int, int, float]]:
    matrix = np.ascontiguousarray(matrix, dtype=np.float64)
    out = np.zeros((1024, 5))
    count = minimal_subtangles_kernel(matrix, matrix.shape[0], matrix.shape[1], threshold, out)
    assert count >= 0
    return [(int(r[0]), int(r[1]), int(r[2]), int(r[3]), float(r[4])) for r in out[:count]]


def numpy_subtangles(matrix, threshold: float = 0.5) -> list[tuple[int, int, int, int, float]]:
    return [(int(r[0]), int(r[1]), int(r[2]), int(r[3]), float(r[4])) for r in minimal_subtangles(matrix, threshold)]


# Entries k/8 with |k| <= 4: block sums of up to 25 cells are multiples of 1/8 below 2^5, exact.
eighths = st.integers(-4, 4).map(lambda k: k / 8.0)


@st.composite
def exact_matrices(draw, max_side: int = 5):
    m, n = draw(st.integers(1, max_side)), draw(st.integers(1, max_side))
    return np.array(draw(st.lists(st.lists(eighths, min_size=n, max_size=n), min_size=m, max_size=m)))


@settings(max_examples=100, deadline=None)
@given(exact_matrices(), st.sampled_from([0.5, 0.25, 0.75]))
def test_minimal_subtangles_equal_the_brute_force_oracle_on_exact_sums(matrix, threshold):
    want = oracle_minimal_subtangles(matrix, threshold)
    # Every sum is exact (multiples of 1/8), so the three agree to the bit, GLI included.
    assert numpy_subtangles(matrix, threshold) == want
    assert kernel_subtangles(matrix, threshold) == want


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 7), st.integers(1, 7))
def test_minimal_subtangles_equal_the_brute_force_oracle_on_random_matrices(seed, m, n):
    matrix = np.random.default_rng(seed).normal(scale=0.3, size=(m, n))
    want = oracle_minimal_subtangles(matrix)
    for got in (numpy_subtangles(matrix), kernel_subtangles(matrix)):
        assert [r[:4] for r in got] == [r[:4] for r in want]
        # Sums formed in another order (prefix differences vs cell by cell): rounding only,
        # ~1e-16 per term on sums of at most 49 terms of size ~1.
        assert np.allclose([r[4] for r in got], [r[4] for r in want], rtol=0, atol=1e-12)


def test_the_exact_equality_examples_are_not_vacuous():
    """Blocks that sum exactly to the threshold occur in the generated matrices (so the
    property above pins ``>``): checked on a fixed draw of the same kind of matrix."""
    rng = np.random.default_rng(5)
    at_threshold = 0
    for _ in range(200):
        matrix = rng.integers(-4, 5, size=(rng.integers(1, 7), rng.integers(1, 7))) / 8.0
        rows = matrix.tolist()
        m, n = matrix.shape
        at_threshold += any(abs(oracle_block_sum(rows, a, b, c, d)) == 0.5
                            for a in range(m) for b in range(a, m) for c in range(n) for d in range(c, n))
    assert at_threshold > 100          # measured 170 of 200


@pytest.mark.parametrize("find", [numpy_subtangles, kernel_subtangles], ids=["numpy", "kernel"])
def test_a_block_summing_exactly_to_the_threshold_is_not_a_subtangle(find):
    # 0.25 + 0.25 = 0.5 exactly: not above the threshold. 0.25 + 0.25 + 0.125 = 0.625 is.
    assert find(np.array([[0.25, 0.25]])) == []
    assert find(np.array([[0.25], [0.25]])) == []
    assert find(np.array([[0.5]])) == []
    assert find(np.array([[-0.5, 0.0], [0.0, 0.0]])) == []
    assert find(np.array([[0.25, 0.25, 0.125]])) == [(0, 0, 0, 2, 0.625)]
    # The whole 2 x 2 sums to exactly 0.5, each row and column to 0.25: nothing.
    assert find(np.array([[0.125, 0.125], [0.125, 0.125]])) == []
    # The smallest double above 0.5 is above it.
    above = np.nextafter(0.5, 1.0)
    assert find(np.array([[above]])) == [(0, 0, 0, 0, above)]
    # A band: rows 0-1 and rows 1-2 sum to exactly 0.5 (not subtangles), so rows 0-2 (0.75) is minimal.
    assert find(np.array([[0.25], [0.25], [0.25]])) == [(0, 2, 0, 0, 0.75)]
    assert find(np.array([[0.25], [0.25], [0.375]])) == [(1, 2, 0, 0, 0.625)]
    # With another threshold the same rule: 0.75 exactly is not above 0.75.
    assert find(np.array([[0.5, 0.25]]), 0.75) == []
    assert find(np.array([[0.5, 0.25, 0.125]]), 0.75) == [(0, 0, 0, 2, 0.875)]


def test_untangling_a_block_at_the_threshold_gives_no_element():
    """Through the untangling too: a matrix whose blocks reach 0.5 exactly has an empty TangleList."""
    matrix = np.zeros((4, 5))
    matrix[1, 1] = matrix[1, 2] = 0.25
    assert untangle(matrix) == []
    matrix[2, 2] = 0.125                   # now rows 1-2 x columns 1-2 sum to 0.625
    assert untangle(matrix) == [("AB", 0.625, "H")]
