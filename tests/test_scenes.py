"""Hand-built scenes with known answers (issue 2, "what it must show").

Each scene is plain geometry from tests/scenes.py (metres, z up): two bodies apart, an arm
round the other's neck, two strands twisted 0-3 half-turns, a hug slid along the spine across
a joint (paper Fig. 6b), similarity against a jittered copy versus a near miss, and the
exchange of the characters.
"""

from __future__ import annotations

import numpy as np
import pytest

import scenes as S
import tangleidx
from tangleidx import body, gli
from tangleidx.distance import swapped

J = S.J
HEAD_PATHS = [p for p in body.PATH_NAMES if p.startswith("head-")]        # hold B's neck segment
R_HAND_PATHS = [p for p in body.PATH_NAMES if "r_hand" in p]             # hold A's right arm
SPINE_HEAD_FOOT = ["head-l_foot", "head-r_foot"]                          # B's head-to-foot paths


def describe(*pairs):
    return tangleidx.describe(*S.frames(*pairs))


def lists_by_pair(table: tangleidx.TangleTable, frame: int = 0) -> dict[str, list[tuple[str, float, str]]]:
    """Frame ``frame``'s TangleLists keyed by path pair name (only non-empty ones)."""
    out: dict[str, list] = {}
    for name, kind, g, twist in table.frame_elements(frame):
        out.setdefault(name, []).append((kind, g, twist))
    return out


def path_pair_totals(pair) -> np.ndarray:
    """GLI of every whole path pair, (10, 10): the sum of each path-pair GLI matrix."""
    a, b = S.frames(pair)
    return gli.path_pair_matrices(gli.segment_matrix(a, b)).sum(axis=(3, 4))[0]


# --- two bodies apart -----------------------------------------------------------------------

def test_two_bodies_apart_have_no_elements_and_similarity_one_against_untangled_frames():
    apart = describe(S.apart(2.0))
    assert apart.n_frames == 1 and apart.n_elements == 0
    assert np.array_equal(apart.mass, np.zeros((1, 100), dtype=np.float32))
    # Whole-path GLIs of bodies 2 m apart are far from the 0.5 a subtangle needs.
    assert np.abs(path_pair_totals(S.apart(2.0))).max() < 0.05

    others = describe(S.apart(0.5), S.placed_pair(S.apart(1.0), 37.0, (3.0, -1.0, 0.0)),
                      S.arm_in_front_of_neck(), S.twisted_strands(0), S.arm_around_neck())
    counts = np.diff(others.offsets)
    assert list(counts[:4]) == [0, 0, 0, 0] and counts[4] == 16
    s, d = tangleidx.similarities(apart, others, similarity="paper")
    # Untangled against untangled: s is defined as exactly 1 and D is an empty sum.
    assert list(s[:4]) == [1.0, 1.0, 1.0, 1.0] and list(d[:4]) == [0.0, 0.0, 0.0, 0.0]
    # Against the tangled frame every element is inserted: D = M, so s = 0 (float rounding only).
    assert d[4] == pytest.approx(np.abs(others.gli).sum(), abs=1e-12)
    assert s[4] == pytest.approx(0.0, abs=1e-12)


# --- arm around the neck --------------------------------------------------------------------

def test_arm_around_neck_tangles_exactly_the_path_pairs_holding_arm_and_neck():
    scene = S.arm_around_neck(320.0)
    a, b = scene
    # Geometry check: B's neck segment spans the wrap's height, the wrap turns 320 degrees.
    assert b[J["neck"], 2] <= S.NECK_HEIGHT < S.NECK_HEIGHT + S.WRAP_RISE <= b[J["head"], 2]
    rel = a[[J[n] for n in S.ARM["r"]], :2] - b[J["neck"], :2]
    turn = np.degrees(np.diff(np.unwrap(np.arctan2(rel[:, 1], rel[:, 0])))).sum()
    assert turn == pytest.approx(320.0, abs=1e-9)  # exact construction, rounding only

    lists = lists_by_pair(describe(scene))
    totals = path_pair_totals(scene)
    both = neither = mixed = 0
    for pa in body.PATH_NAMES:
        for pb in body.PATH_NAMES:
            name = f"{pa}/{pb}"
            has_arm, has_neck = pa in R_HAND_PATHS, pb in HEAD_PATHS
            elements = lists.get(name, [])
            if has_arm and has_neck:
                both += 1
                assert elements, name
                assert max(abs(g) for _, g, _ in elements) > 0.5, name
                # A 320-degree wrap links B's strand by about 320/360 of a turn; the short
                # head above the wrap and B's bent paths lose some of it (0.79-1.00 measured).
                assert abs(totals[body.PATH_NAMES.index(pa), body.PATH_NAMES.index(pb)]) > 0.75, name
            else:
                if has_arm or has_neck:
                    mixed += 1
                else:
                    neither += 1
                # Neither the arm round the neck nor anything else tangles these pairs.
                assert elements == [], (name, elements)
    assert (both, mixed, neither) == (16, 48, 36)
    # Reversing A's strand flips the sign: head-r_hand / l_hand-r_hand end at the hand,
    # r_hand-l_foot / r_hand-r_foot start there.
    for pb in HEAD_PATHS:
        ends_at_hand = [g for pa in ("head-r_hand", "l_hand-r_hand") for _, g, _ in lists[f"{pa}/{pb}"]]
        starts_at_hand = [g for pa in ("r_hand-l_foot", "r_hand-r_foot") for _, g, _ in lists[f"{pa}/{pb}"]]
        assert np.sign(ends_at_hand).tolist() == [-1.0] * len(ends_at_hand)
        assert np.sign(starts_at_hand).tolist() == [1.0] * len(starts_at_hand)


# --- two strands twisted k half-turns -------------------------------------------------------

HAND_PAIR = body.path_pair_index("l_hand-r_hand", "l_hand-r_hand")


def test_twisted_strands_gli_grows_half_a_unit_per_half_turn_and_tanglelist_grows():
    """Asserted: (1) whole-path GLI of A l_hand-r_hand x B l_hand-r_hand is 0 for parallel
    strands and grows by 0.5 +- 0.04 per half-turn for k = 1, 2, 3; (2) its TangleList has
    0, 0, 1, 2 elements for k = 0..3, all of type AB with the twist's sign, and the sum of |g|
    grows strictly from k = 1 to 2 to 3."""
    totals, lists = [], []
    for k in range(4):
        scene = S.twisted_strands(k)
        totals.append(path_pair_totals(scene)[4, 4])
        lists.append(lists_by_pair(describe(scene)).get(body.PATH_PAIR_NAMES[HAND_PAIR], []))
    # Two parallel straight strands in one plane: every segment pair is coplanar, GLI 0.
    assert abs(totals[0]) < 1e-12
    # An ideal half-turn of two long strands adds 0.5; the 2 m helix of radius 5 cm keeps
    # 95-98 % of it (open ends): measured steps 0.477, 0.482, 0.488.
    assert np.diff(totals) == pytest.approx([0.5, 0.5, 0.5], abs=0.04)
    assert [len(x) for x in lists] == [0, 0, 1, 1]
    # One half-turn of open strands stays below the 0.5 threshold (0.477 in all), so k = 1 has
    # no subtangle; for k = 2, 3 the overlapping minimal subtangles form one region.
    assert totals[1] < 0.5
    mass = [sum(abs(g) for _, g, _ in x) for x in lists]
    assert mass[1] < mass[2] < mass[3]
    # The region's box leaves out only the strands' loose ends: most of the whole GLI.
    assert mass[2] == pytest.approx(totals[2], abs=0.15) and mass[3] == pytest.approx(totals[3], abs=0.15)
    for x in lists:
        assert all(kind == "AB" and g > 0.5 for kind, g, _ in x)   # both strands run upwards
    assert lists[2][0][2] == "H"          # the first twist is always H


def test_twist_letters_are_stable_under_a_2mm_change():
    base, moved = S.twisted_strands(3), S.twisted_strands(3)
    moved = (moved[0].copy(), moved[1])
    moved[0][J["l_hand_end"], 2] += 0.002
    t = describe(base, moved)
    key = body.PATH_PAIR_NAMES[HAND_PAIR]
    first, second = lists_by_pair(t, 0)[key], lists_by_pair(t, 1)[key]
    # The GLIs agree to 1e-3 (a 2 mm move of a 25 cm end segment), so this part holds...
    assert [g for _, g, _ in first] == pytest.approx([g for _, g, _ in second], abs=1e-3)
    # ... but the letters do not.
    assert [w for _, _, w in first] == [w for _, _, w in second]


# --- a loop round the torso slid along the spine (Fig. 6b) ----------------------------------

def _hug_pair():
    return S.hug(S.THORAX_HEIGHT), S.hug(S.LUMBAR_HEIGHT)


def test_hug_slid_from_thorax_to_lumbar_keeps_tangle_counts_and_gli():
    """Invariant across the slide on the path pairs through B's spine from head to foot
    (B head-l_foot, head-r_foot, all 10 A paths): which path pairs are tangled, the number of
    elements on each, their twist letters and signs, |g| within 0.05, and the whole-path GLI
    within 0.05. Types are checked in the next test."""
    thorax, lumbar = _hug_pair()
    b = thorax[1]
    # Geometry check: the loop's plane cuts B's thorax segment, then B's lumbar segment.
    assert b[J["spine"], 2] < S.THORAX_HEIGHT < b[J["chest"], 2]
    assert b[J["pelvis"], 2] < S.LUMBAR_HEIGHT < b[J["spine"], 2]
    assert np.allclose(lumbar[0] - thorax[0], (0.0, 0.0, S.LUMBAR_HEIGHT - S.THORAX_HEIGHT))
    assert np.array_equal(lumbar[1], thorax[1])

    table = describe(thorax, lumbar)
    lt, ll = lists_by_pair(table, 0), lists_by_pair(table, 1)
    tt, tl = path_pair_totals(thorax), path_pair_totals(lumbar)
    tangled = []
    for pb in SPINE_HEAD_FOOT:
        for pa in body.PATH_NAMES:
            name = f"{pa}/{pb}"
            x, y = lt.get(name, []), ll.get(name, [])
            assert len(x) == len(y), (name, x, y)
            assert [w for _, _, w in x] == [w for _, _, w in y], name
            assert np.sign([g for _, g, _ in x]).tolist() == np.sign([g for _, g, _ in y]).tolist()
            # Moving the loop 18 cm along a 1.78 m strand changes its GLI by < 0.02 here;
            # 0.05 is the tolerance the issue sets.
            assert sorted(abs(g) for _, g, _ in x) == pytest.approx(sorted(abs(g) for _, g, _ in y), abs=0.05)
            ia, ib = body.PATH_NAMES.index(pa), body.PATH_NAMES.index(pb)
            assert tt[ia, ib] == pytest.approx(tl[ia, ib], abs=0.05), name
            if x:
                tangled.append(pa)
    # The tangled A paths are those that carry the loop's long (230-degree) left side:
    # l_hand-r_hand (the whole 330-degree loop) and head-l_hand, l_hand-l_foot, l_hand-r_foot.
    assert sorted(set(tangled)) == sorted(["head-l_hand", "l_hand-r_hand", "l_hand-l_foot", "l_hand-r_foot"])
    assert len(tangled) == 8
    # The whole loop links B's head-foot strand by about 330/360 of a turn.
    for pb in SPINE_HEAD_FOOT:
        assert abs(tt[4, body.PATH_NAMES.index(pb)]) == pytest.approx(330 / 360, abs=0.05)


def test_hug_slid_from_thorax_to_lumbar_keeps_types():
    table = describe(*_hug_pair())
    lt, ll = lists_by_pair(table, 0), lists_by_pair(table, 1)
    for pb in SPINE_HEAD_FOOT:
        for pa in body.PATH_NAMES:
            name = f"{pa}/{pb}"
            assert [k for k, _, _ in lt.get(name, [])] == [k for k, _, _ in ll.get(name, [])], name
    # Over the whole table the two hugs stay alike (measured 0.84); what differs is a few path
    # pairs off B's spine whose GLI crosses the threshold as the loop moves.
    s, _ = tangleidx.similarities(table.take([0]), table.take([1]))
    assert s[0] > 0.8


# --- similarity -----------------------------------------------------------------------------

def test_identical_frames_have_similarity_one():
    table = describe(S.arm_around_neck(), S.hug(), S.twisted_strands(3), S.apart())
    for f in range(table.n_frames):
        s, d = tangleidx.similarities(table.take([f]), table, rows=[f])
        # Every substitution costs |g - g| = 0; D is formed as M_q + M_c minus the matched
        # pairs' savings, so it is 0 only up to the rounding of those sums.
        assert d[0] == pytest.approx(0.0, abs=1e-12)
        assert s[0] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_wrap_is_nearer_to_its_jittered_copy_than_to_a_closer_arm_in_front(seed):
    """The case joint distance gets wrong: X (arm round B's neck) vs X' (X with all 44 joints
    moved 3-5 cm in random directions) vs Y (only A's elbow, wrist and hand moved so the arm
    passes in front of B's throat)."""
    x, y = S.arm_around_neck(), S.arm_in_front_of_neck()
    rng = np.random.default_rng(seed)
    x_jit = (S.perturbed(x[0], rng, 0.03, 0.05), S.perturbed(x[1], rng, 0.03, 0.05))
    # Joint distance says Y is the nearer one (about 1.0 m against 1.7-1.9 m).
    assert S.summed_joint_distance(x, y) < S.summed_joint_distance(x, x_jit) - 0.5
    query = describe(x)
    s, _ = tangleidx.similarities(query, describe(x_jit, y), similarity="paper")
    graded, _ = tangleidx.similarities(query, describe(x_jit, y))
    # Graded (issue 18): the arm in front stays at 0.3 or below, the jittered wrap above it.
    assert graded[1] <= 0.3 and graded[0] > graded[1]
    # Y has no tangle at all (the arm sweeps ~130 degrees of the neck), so s(X, Y) = 0; the
    # jitter keeps the 16 wraps and moves their GLIs by a few hundredths (0.86-0.99 measured).
    assert describe(y).n_elements == 0
    assert s[1] == pytest.approx(0.0, abs=1e-12)
    assert s[0] > 0.8


# --- exchanging the characters --------------------------------------------------------------

def test_exchanging_the_characters_transposes_the_table():
    rng = np.random.default_rng(7)
    # The twisted strands are exactly symmetric under the exchange (B is A turned half a
    # turn), which ties the untwisting choice; a 1 cm jitter breaks the tie.
    jittered = [tuple(S.perturbed(p, rng, 0.0, 0.01) for p in S.twisted_strands(k)) for k in (2, 3, 4)]
    a, b = S.frames(S.apart(), S.arm_around_neck(), S.arm_in_front_of_neck(), *_hug_pair(), *jittered)
    ab = tangleidx.describe(a, b)
    assert ab.n_elements > 100
    # GLI is symmetric in exact arithmetic; the transposed evaluation rounds differently.
    assert tangleidx.describe(b, a).equals(swapped(ab), atol=1e-12)


def test_describe_adds_its_two_stages_seconds_to_timings():
    """``timings`` gets the seconds of the GLI stage and of the untangling stage added (keys
    already there are added to, not replaced), and the table is the one describe gives
    without it."""
    a, b = S.frames(S.arm_around_neck(320.0), S.apart())
    timings = {"gli": 5.0}
    table = tangleidx.describe(a, b, timings=timings)
    assert set(timings) == {"gli", "untangle"} and timings["gli"] > 5.0 and timings["untangle"] > 0.0
    assert table.equals(tangleidx.describe(a, b)) and table.n_elements > 0
