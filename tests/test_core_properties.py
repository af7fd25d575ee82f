"""Properties of the topology core on many random close-contact postures (hypothesis).

Postures come from tests/scenes.py: an arm round the neck, an arm in front of it, a hug, a
two-strand twist or two bodies apart, each with random parameters and every joint jittered by
5-50 mm, so a good share of them is tangled (checked in a plain deterministic test, so that
the property tests are not vacuous). Each hypothesis example describes a few such frames.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import scenes as S
import tangleidx
from tangleidx import body
from tangleidx.distance import distances, mirrored, similarities, swapped, tanglelist_distance
from tangleidx.gli import segment_gli

# The first describe() compiles numba kernels (~3 s): no per-example deadline.
PROPERTY = settings(max_examples=40, deadline=None)


@st.composite
def scene_frames(draw, n_frames: int = 3):
    """(A, B), each (n_frames, 22, 3): one random scene family for all frames (so they share
    tangled path pairs) or, one time in three, a family per frame."""
    mixed = draw(st.integers(0, 2)) == 0
    family = draw(st.sampled_from(S.SCENE_FAMILIES))
    pairs = []
    for _ in range(n_frames):
        fam = draw(st.sampled_from(S.SCENE_FAMILIES)) if mixed else family
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        pairs.append(S.random_scene(rng, fam))
    return S.frames(*pairs)


def rotation(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


quaternions = st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda q: np.linalg.norm(q) > 0.1)


def lists_by_pair(table, frame):
    out: dict[int, list] = {}
    sl = slice(table.offsets[frame], table.offsets[frame + 1])
    for p, k, g, t in zip(table.path_pair[sl], table.kind[sl], table.gli[sl], table.twist[sl]):
        out.setdefault(int(p), []).append((tangleidx.KIND_NAMES[k], float(g), tangleidx.TWIST_NAMES[t]))
    return out


# --- the generator is not vacuous -----------------------------------------------------------

def test_random_scenes_are_tangled_often_enough():
    rng = np.random.default_rng(2024)
    families = [S.SCENE_FAMILIES[i % len(S.SCENE_FAMILIES)] for i in range(300)]
    table = tangleidx.describe(*S.frames(*[S.random_scene(rng, f) for f in families]))
    counts = np.diff(table.offsets)
    # Measured 0.63 of frames tangled (the 'apart' and 'front' families rarely are).
    assert (counts > 0).mean() > 0.5
    assert table.n_elements > 1500
    per_family = {f: (counts[[i for i, g in enumerate(families) if g == f]] > 0).mean() for f in S.SCENE_FAMILIES}
    assert min(per_family[f] for f in ("neck", "hug", "twist")) > 0.6, per_family
    # Lists of two or more elements exercise the edit distance's ordering.
    key = table.element_frame() * 100 + table.path_pair
    pairs, n = np.unique(key, return_counts=True)
    # Twist regions merge overlapping subtangles, so long lists are rarer (measured 0.013).
    assert len(np.unique(pairs[n > 1] // 100)) / table.n_frames > 0.005
    # Every type occurs.
    assert set(np.unique(table.kind).tolist()) == {0, 1, 2, 3}


# --- invariances and equivariances ----------------------------------------------------------

@PROPERTY
@given(scene_frames(), quaternions, st.floats(0.01, 100.0),
       st.tuples(*[st.floats(-50.0, 50.0)] * 3))
def test_tanglelists_invariant_to_rigid_motion_and_uniform_scale(ab, q, scale, shift):
    a, b = ab
    r = rotation(q)
    moved = [scale * (p @ r.T) + np.asarray(shift) * scale for p in (a, b)]
    before, after = tangleidx.describe(a, b), tangleidx.describe(*moved)
    # GLI is invariant in exact arithmetic; the atan2 closed form rounds at ~1e-15 relative
    # per segment pair and a block sums up to 100 of them (5e-14 worst seen on the scenes);
    # 1e-9 leaves room for nearly crossing segments, where the GLI is steep.
    assert after.equals(before, atol=1e-9)
    assert np.allclose(after.mass, before.mass, rtol=0, atol=1e-6)  # float32 mass


@PROPERTY
@given(scene_frames())
def test_reflection_with_left_right_relabelled_gives_the_mirrored_table(ab):
    a, b = ab
    table = tangleidx.describe(a, b)
    reflected = tangleidx.describe(S.mirror_posture(a), S.mirror_posture(b))
    # The reflection (x -> -x) is exact in floating point; only the order of summation along
    # the relabelled (and for l_hand-r_hand, l_foot-r_foot reversed) paths differs.
    assert reflected.equals(mirrored(table), atol=1e-9)


@PROPERTY
@given(scene_frames())
def test_exchanging_the_characters_gives_the_transposed_table(ab):
    a, b = ab
    # Segment GLI is symmetric in exact arithmetic; the transposed evaluation rounds differently.
    assert tangleidx.describe(b, a).equals(swapped(tangleidx.describe(a, b)), atol=1e-9)


# --- similarity and distance ----------------------------------------------------------------

@PROPERTY
@given(scene_frames(), st.booleans(), st.booleans())
def test_similarity_symmetric_bounded_and_one_on_identical_frames(ab, swap, mirror):
    table = tangleidx.describe(*ab)
    n = table.n_frames
    s = np.stack([similarities(table.take([i]), table, swap=swap, mirror=mirror)[0] for i in range(n)])
    # D is a sum of |g| terms formed in different orders from the two sides: rounding only.
    assert np.allclose(s, s.T, rtol=0, atol=1e-12)
    assert (s >= 0.0).all() and (s <= 1.0 + 1e-12).all()
    assert np.allclose(np.diag(s), 1.0, rtol=0, atol=1e-12)


@PROPERTY
@given(scene_frames())
def test_distance_triangle_inequality(ab):
    table = tangleidx.describe(*ab)
    d = np.stack([distances(table.take([i]), table) for i in range(table.n_frames)])
    assert np.allclose(d, d.T, rtol=0, atol=1e-12)   # rounding of the same sums in other orders
    for x in range(3):
        for y in range(3):
            for z in range(3):
                assert d[x, z] <= d[x, y] + d[y, z] + 1e-12, (x, y, z)


@PROPERTY
@given(scene_frames())
def test_distances_equal_the_brute_force_sum_of_tanglelist_distances(ab):
    table = tangleidx.describe(*ab)
    for q in range(table.n_frames):
        got = distances(table.take([q]), table)
        lq = lists_by_pair(table, q)
        for c in range(table.n_frames):
            lc = lists_by_pair(table, c)
            want = sum(tanglelist_distance(lq.get(p, []), lc.get(p, [])) for p in range(body.N_PATH_PAIRS))
            # Same costs, summed in another order (and D formed as M_q + M_c - savings).
            assert got[c] == pytest.approx(want, abs=1e-9)


# --- collinear bones (regression) ----------------------------------------------------------
# The four-arcsine formula of commit f1a1f3d normalised cross products of parallel vectors
# (~1e-17 after rounding) into arbitrary unit normals, and gave collinear segments a GLI of
# up to +-0.25 once rotated off the axes; the atan2 (Van Oosterom-Strackee) form gives 0.

# 30 degrees about (1, 1, 1): collinear points stop being exactly collinear in floats.
TILTED = rotation((np.cos(np.radians(15.0)), *(np.sin(np.radians(15.0)) * np.ones(3) / np.sqrt(3))))


def test_collinear_disjoint_segments_have_zero_gli_after_a_rotation():
    line = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    assert segment_gli(*line) == 0.0            # axis-aligned: exactly collinear
    values = [segment_gli(*(line @ rotation(q).T)) for q in np.random.default_rng(0).normal(size=(50, 4))]
    assert np.abs(values).max() < 1e-12          # the true value is 0; rounding of a ~1e-16 determinant


def test_t_posed_characters_side_by_side_stay_untangled_after_a_rotation():
    # Arms of both characters on one line (x axis, z = 1.45): 19 spurious elements with the
    # arcsine formula after this rotation.
    a, b = S.t_pose(), S.placed(S.t_pose(), 0.0, (2.0, 0.0, 0.0))
    assert tangleidx.describe(a[None], b[None]).n_elements == 0
    assert tangleidx.describe((a @ TILTED.T)[None], (b @ TILTED.T)[None]).n_elements == 0


def test_describe_reports_mismatched_characters_with_the_projects_error():
    """Two characters over different frame counts: an InputError (a one-line TangleIdxError the
    CLI prints as such), not a bare ValueError."""
    from tangleidx.errors import InputError

    a = np.zeros((3, body.N_JOINTS, 3))
    b = np.zeros((4, body.N_JOINTS, 3))
    with pytest.raises(InputError, match=r"positions_a \(3, 22, 3\) and positions_b \(4, 22, 3\) differ"):
        tangleidx.describe(a, b)
