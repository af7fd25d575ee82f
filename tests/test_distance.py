"""Symmetric variants of a frame decided by the geometry, and similarities against a plain-Python oracle.

swapped() and mirrored() relabel a frame's TangleLists without looking at the bodies. Which
relabelling is right (path pairs, types, signs, and the order of a path pair's elements) is a
question about geometry: exchange the two characters' joint positions, or reflect them and
exchange left and right, and describe the result again. These tests do that on frames where
path pairs hold several elements (the piggy-back's crossed forearms and ankles, the front
headlock), where the order of a TangleList is visible; test_core_properties.py does it on
random scenes, which rarely have two elements on one path pair.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent))

import oracle  # noqa: E402
import scenes as S  # noqa: E402
import tangleidx  # noqa: E402
from tangleidx.distance import mirrored, query_variants, similarities, swapped  # noqa: E402
from test_descriptor import sample_clips  # noqa: E402


def multi_element_frames(table) -> np.ndarray:
    """Frames with a path pair of two or more elements."""
    key = table.element_frame() * 100 + table.path_pair
    pairs, counts = np.unique(key, return_counts=True)
    return np.unique(pairs[counts > 1] // 100)


def order_matters(table) -> int:
    """Path pairs (over all frames) whose list differs from itself reversed."""
    n = 0
    for frame in oracle.frames_of(table):
        n += sum(elems != elems[::-1] for elems in frame.values())
    return n


@pytest.fixture(scope="module")
def multi():
    """(A, B) positions of every sample frame with a path pair of several elements."""
    parts_a, parts_b = [], []
    for a, b in sample_clips().values():
        rows = multi_element_frames(tangleidx.describe(a, b))
        parts_a.append(a[rows]); parts_b.append(b[rows])
    return np.concatenate(parts_a), np.concatenate(parts_b)


def test_the_frames_have_lists_whose_order_shows(multi):
    table = tangleidx.describe(*multi)
    assert table.n_frames >= 80                     # measured 85 (84 piggy-back, 1 front headlock)
    assert len(multi_element_frames(table)) == table.n_frames
    assert order_matters(table) >= table.n_frames   # at least one such list a frame


def assert_equal_in_order(got, want, what):
    assert np.array_equal(got.offsets, want.offsets), what
    assert np.array_equal(got.path_pair, want.path_pair), what
    assert np.array_equal(got.kind, want.kind), what          # element by element, in order
    assert np.array_equal(got.twist, want.twist), what
    # Reflection and exchange are exact in floating point; the GLI is summed along the
    # relabelled (for l_hand-r_hand, l_foot-r_foot reversed) paths and the transposed
    # segment matrix, in other orders: rounding of ~1e-15 on sums of ~100 terms.
    assert np.allclose(got.gli, want.gli, rtol=0, atol=1e-9), what


def test_exchanging_the_characters_gives_swapped_in_order(multi):
    a, b = multi
    assert_equal_in_order(tangleidx.describe(b, a), swapped(tangleidx.describe(a, b)), "swap")


def test_reflecting_gives_mirrored_in_order(multi):
    a, b = multi
    assert_equal_in_order(tangleidx.describe(S.mirror_posture(a), S.mirror_posture(b)),
                          mirrored(tangleidx.describe(a, b)), "mirror")


def test_reflecting_and_exchanging_gives_both_in_either_order(multi):
    a, b = multi
    table = tangleidx.describe(a, b)
    want = tangleidx.describe(S.mirror_posture(b), S.mirror_posture(a))
    assert_equal_in_order(swapped(mirrored(table)), want, "swap of mirror")
    assert_equal_in_order(mirrored(swapped(table)), want, "mirror of swap")


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_same_on_jittered_frames(multi, seed):
    """The frames moved a little (every joint by up to 1 cm, in the samples' cm): the lists
    change, the relabelling must follow them."""
    rng = np.random.default_rng(seed)
    a, b = (p + rng.uniform(-1.0, 1.0, p.shape) for p in multi)
    table = tangleidx.describe(a, b)
    assert order_matters(table) > 0
    assert_equal_in_order(tangleidx.describe(b, a), swapped(table), "swap")
    assert_equal_in_order(tangleidx.describe(S.mirror_posture(a), S.mirror_posture(b)), mirrored(table), "mirror")


def test_a_frame_is_identical_to_its_reflected_and_exchanged_self_under_swap_and_mirror(multi):
    """With --swap --mirror, a frame and the same frame reflected with the roles exchanged are
    at distance 0 (which the symmetric variants are for); without them they differ."""
    a, b = multi
    table = tangleidx.describe(a, b)
    other = tangleidx.describe(S.mirror_posture(b), S.mirror_posture(a))
    for f in range(0, table.n_frames, 7):
        s, d = similarities(table.take([f]), other, rows=[f], swap=True, mirror=True)
        # The element GLIs agree to ~1e-12 (above): D is a sum of their differences.
        assert d[0] == pytest.approx(0.0, abs=1e-9) and s[0] == pytest.approx(1.0, abs=1e-9)
        s_plain, _ = similarities(table.take([f]), other, rows=[f])
        assert s_plain[0] < 0.9


@pytest.mark.parametrize("swap, mirror", [(False, False), (True, False), (False, True), (True, True)])
def test_similarities_equal_the_plain_python_oracle_on_the_samples(swap, mirror):
    clips = sample_clips()
    a = np.concatenate([p[0][::3] for p in clips.values()])
    b = np.concatenate([p[1][::3] for p in clips.values()])
    table = tangleidx.describe(a, b)
    frames = oracle.frames_of(table)
    queries = [int(r) for r in np.flatnonzero(np.diff(table.offsets) > 0)[::40]]
    assert len(queries) >= 4                     # tangled frames of several clips
    for q in queries:
        s, d = similarities(table.take([q]), table, swap=swap, mirror=mirror, similarity="paper")   # the oracle's
        want = [oracle.best_similarity(frames[q], c, swap, mirror) for c in frames]
        # The same costs summed in other orders (D formed as M_q + M_c - savings there):
        # rounding of ~1e-16 relative on sums of a few dozen terms of size ~1.
        assert np.allclose(s, [w[0] for w in want], rtol=0, atol=1e-12)
        assert np.allclose(d, [w[1] for w in want], rtol=0, atol=1e-12)


def test_query_variants_are_in_the_oracles_order(multi):
    table = tangleidx.describe(*multi).take([3])
    (frame,) = oracle.frames_of(table)
    for swap in (False, True):
        for mirror in (False, True):
            got = [oracle.frames_of(v)[0] for v in query_variants(table, swap, mirror)]
            want = oracle.variants(frame, swap, mirror)
            assert len(got) == len(want)
            for g, w in zip(got, want):
                assert g.keys() == w.keys()
                for p in g:
                    assert [e[:2] for e in g[p]] == [e[:2] for e in w[p]]
                    assert np.allclose([e[2] for e in g[p]], [e[2] for e in w[p]], rtol=0, atol=0)
