"""Minimal subtangles and untangling: worked examples (docs/ALGORITHM.md) and properties."""

import numpy as np
from hypothesis import given, settings, strategies as st

from tangleidx.subtangles import block_sums, minimal_subtangles, minimal_subtangles_kernel
from tangleidx.tanglelist import untangle

SWAP_KIND = {"AB": "AB", "BA": "BA", "AA": "BB", "BB": "AA"}
REVERSE_KIND = {"AB": "BA", "BA": "AB", "AA": "AA", "BB": "BB"}


def brute_force_minimal(matrix, threshold=0.5):
    m, n = matrix.shape
    sums = block_sums(matrix)
    found = []
    for i0 in range(m):
        for i1 in range(i0, m):
            for j0 in range(n):
                for j1 in range(j0, n):
                    if abs(sums[i0, i1, j0, j1]) <= threshold:
                        continue
                    inner = [abs(sums[a, b, c, d]) > threshold
                             for a in range(i0, i1 + 1) for b in range(a, i1 + 1)
                             for c in range(j0, j1 + 1) for d in range(c, j1 + 1)
                             if (a, b, c, d) != (i0, i1, j0, j1)]
                    if not any(inner):
                        found.append((i0, i1, j0, j1))
    return found


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 7), st.integers(1, 7))
def test_minimal_subtangles_match_brute_force_and_kernel(seed, m, n):
    matrix = np.random.default_rng(seed).normal(scale=0.3, size=(m, n))
    ref = minimal_subtangles(matrix)
    assert [tuple(int(v) for v in r[:4]) for r in ref] == brute_force_minimal(matrix)
    out = np.zeros((512, 5))
    count = minimal_subtangles_kernel(matrix, m, n, 0.5, out)
    assert count == len(ref)
    # Same prefix sums in the same order: equal to the last bit or nearly.
    assert np.allclose(out[:count], ref, rtol=0, atol=1e-12)


def test_threshold_is_a_parameter():
    matrix = np.array([[0.3, 0.3]])
    assert len(minimal_subtangles(matrix, 0.5)) == 1      # 0.6 > 0.5
    assert len(minimal_subtangles(matrix, 0.7)) == 0      # 0.6 < 0.7
    assert len(minimal_subtangles(matrix, 0.25)) == 2     # each cell alone


# Worked examples: the same matrices and answers as docs/ALGORITHM.md.

def test_example_single_crossing_at_the_starts():
    matrix = np.zeros((4, 4))
    matrix[0, 0] = 0.7
    assert untangle(matrix) == [("AB", 0.7, "H")]


def test_example_wrap_by_the_whole_of_a():
    matrix = np.zeros((3, 5))
    matrix[:, 2] = 0.2            # a's three segments each link b's middle segment by 0.2
    (kind, gli, twist), = untangle(matrix)
    assert (kind, twist) == ("AA", "H") and abs(gli - 0.6) < 1e-12


def test_example_three_twists_alternate_letters():
    matrix = np.zeros((6, 6))
    matrix[0, 0], matrix[4, 5], matrix[1, 3] = 0.7, -0.6, 0.8
    got = untangle(matrix)
    # starts (free strand 0.1 + 0.1 segments), then ends (1.1 + 0.1; same type, a twist at
    # the other side of the tangle, so still H), then a-start with b-end: BA, a new letter.
    assert [(k, t) for k, _, t in got] == [("AB", "H"), ("AB", "H"), ("BA", "V")]
    # Each twist releases exactly its own cell (nothing else in the matrix).
    assert np.allclose([g for _, g, _ in got], [0.7, -0.6, 0.8], atol=1e-12)


def test_example_same_pair_twice_repeats_the_letter():
    matrix = np.zeros((6, 6))
    matrix[0, 0], matrix[2, 2] = 0.7, 0.9     # both untwisted from the starts, one after the other
    matrix[5, 5] = 0.0
    got = untangle(matrix)
    assert [(k, t) for k, _, t in got] == [("AB", "H"), ("AB", "H")]


def test_example_pinwheel_is_a_non_rational_remainder():
    matrix = np.zeros((6, 6))
    matrix[0, 2], matrix[2, 5], matrix[5, 3], matrix[3, 0] = 0.9, 0.7, 0.7, 0.7
    got = untangle(matrix)
    assert got[0][2] == "N" and abs(got[0][1] - 0.9) < 1e-12   # nothing can be twisted first
    assert [t for _, _, t in got[1:]] != [] and all(t in "HV" for _, _, t in got[1:])
    assert len(got) == 4


def random_strands(rng, m, n):
    la, lb = rng.uniform(0.5, 2.0, m), rng.uniform(0.5, 2.0, n)
    ja, jb = rng.normal(size=(m + 1, 3)), rng.normal(size=(n + 1, 3))
    return la, lb, ja, jb


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 10), st.integers(1, 10))
def test_untangle_transposes_and_reverses_exactly(seed, m, n):
    rng = np.random.default_rng(seed)
    matrix = rng.normal(scale=0.35, size=(m, n))
    la, lb, ja, jb = random_strands(rng, m, n)
    got = untangle(matrix, 0.5, la, lb, ja, jb)
    n_minimal = len(minimal_subtangles(matrix))
    assert len(got) <= n_minimal                 # regions merge minimal subtangles, never split them
    # Each twist releases part of the window, so no element can exceed the matrix's |mass|.
    assert all(abs(g) <= np.abs(matrix).sum() + 1e-12 for _, g, _ in got)
    # Exchanging the strands: the transposed matrix gives the same list with AA <-> BB.
    swapped = untangle(matrix.T.copy(), 0.5, lb, la, jb, ja)
    assert [(SWAP_KIND[k], t) for k, _, t in got] == [(k, t) for k, _, t in swapped]
    assert np.allclose([g for _, g, _ in got], [g for _, g, _ in swapped], atol=1e-12)
    # Walking strand a backwards: rows reversed, every GLI negated, AB <-> BA.
    rev = untangle(-matrix[::-1].copy(), 0.5, la[::-1], lb, ja[::-1].copy(), jb)
    assert [(REVERSE_KIND[k], t) for k, _, t in got] == [(k, t) for k, _, t in rev]
    assert np.allclose([-g for _, g, _ in got], [g for _, g, _ in rev], atol=1e-12)


def test_overlapping_subtangles_merge_into_one_twist_region():
    # A loop of a around b's middle segment: each 6-segment arc already links b by > 0.5, so
    # minimal subtangles overlap; together they are one wrap by the whole of a.
    matrix = np.zeros((8, 5))
    matrix[:, 2] = 0.12
    assert len(minimal_subtangles(matrix)) == 4            # rows 0-4, 1-5, 2-6, 3-7 (0.6 each)
    (kind, gli, twist), = untangle(matrix)
    assert (kind, twist) == ("AA", "H") and abs(gli - 0.96) < 1e-12   # the whole loop's GLI

