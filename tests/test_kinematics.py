"""Tests for tangleidx.kinematics: hand-computed chains, invariances and Euler round trips."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from numba import njit

from tangleidx import kinematics as K
from tangleidx.bvh_io import parse_bvh, read_bvh
from tangleidx.errors import InputError
from tangleidx.kinematics import (_TRIG_LIMIT, _sin_cos_degrees, axis_rotation, euler_from_matrices,
                                  forward_kinematics, frames_from_local, global_transforms,
                                  local_rotations, local_translations, matrices_from_euler)

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
CMU_A = SHARED / "data" / "cmu" / "18_02.bvh"
ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]

# Exact-arithmetic results computed in float64 trig: cos(90 deg) = 6e-17, so 1e-12 is ample.
EXACT = 1e-12

CHAIN = """HIERARCHY
ROOT Root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT A
  {
    OFFSET 1 0 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT B
    {
      OFFSET 0 2 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      End Site
      {
        OFFSET 0 0 3
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.1
1 2 3 90 0 0 0 0 90 0 0 0
0 0 0 0 0 0 0 0 0 0 0 0
"""


def _chain(order_a="Zrotation Yrotation Xrotation", extra=""):
    return parse_bvh(CHAIN.replace("CHANNELS 3 Zrotation Yrotation Xrotation\n    JOINT B",
                                   f"CHANNELS 3 {order_a}\n    JOINT B") + extra)


def test_axis_rotations_turn_the_axes_the_right_way():
    x, y, z = np.eye(3)
    np.testing.assert_allclose(axis_rotation("Z", 90) @ x, y, atol=EXACT)
    np.testing.assert_allclose(axis_rotation("X", 90) @ y, z, atol=EXACT)
    np.testing.assert_allclose(axis_rotation("Y", 90) @ z, x, atol=EXACT)
    np.testing.assert_allclose(axis_rotation("y", [0, 180]) @ x, [x, -x], atol=EXACT)


def test_hand_computed_chain():
    mo = _chain()
    P = forward_kinematics(mo.skeleton, mo.frames)
    assert P.shape == (2, 4, 3)
    # frame 0: root at (1,2,3) turned 90 deg about Z; A turned 90 deg about X.
    # A = root + Rz90 (1,0,0) = (1,3,3); B = A + Rz90 Rx90 (0,2,0) = A + (0,0,2);
    # end = B + Rz90 Rx90 (0,0,3) = B + Rz90 (0,-3,0) = B + (3,0,0)
    np.testing.assert_allclose(P[0], [[1, 2, 3], [1, 3, 3], [1, 3, 5], [4, 3, 5]], atol=EXACT)
    # frame 1: rest pose = offsets summed
    np.testing.assert_allclose(P[1], [[0, 0, 0], [1, 0, 0], [1, 2, 0], [1, 2, 3]], atol=EXACT)
    np.testing.assert_allclose(P[1], mo.skeleton.rest_positions(), atol=EXACT)


def test_rotation_channels_compose_in_file_order():
    # A's channels Z then X, both 90: R = Rz Rx, so B-A = Rz Rx (0,2,0) = Rz (0,0,2) = (0,0,2)
    zx = _chain("Zrotation Xrotation Yrotation")
    zx.frames[0] = [0, 0, 0, 0, 0, 0, 90, 90, 0, 0, 0, 0]
    # ... and X then Z: R = Rx Rz, so B-A = Rx Rz (0,2,0) = Rx (-2,0,0) = (-2,0,0)
    xz = _chain("Xrotation Zrotation Yrotation")
    xz.frames[0] = [0, 0, 0, 0, 0, 0, 90, 90, 0, 0, 0, 0]
    d_zx = np.diff(forward_kinematics(zx.skeleton, zx.frames)[0, 1:3], axis=0)[0]
    d_xz = np.diff(forward_kinematics(xz.skeleton, xz.frames)[0, 1:3], axis=0)[0]
    np.testing.assert_allclose(d_zx, [0, 0, 2], atol=EXACT)
    np.testing.assert_allclose(d_xz, [-2, 0, 0], atol=EXACT)


def test_position_channels_on_a_child_replace_its_offset():
    text = CHAIN.replace("OFFSET 0 2 0\n      CHANNELS 3 Zrotation",
                         "OFFSET 5 5 5\n      CHANNELS 4 Yposition Zrotation")
    mo = parse_bvh(text.replace("0 0 90 0 0 0\n", "0 0 90 7 0 0 0\n").replace(
        "0 0 0 0 0 0 0 0 0 0 0 0\n", "0 0 0 0 0 0 0 0 0 0 0 0 0\n"))
    assert mo.skeleton.channels[2] == ("Yposition", "Zrotation", "Yrotation", "Xrotation")
    T = local_translations(mo.skeleton, mo.frames)
    np.testing.assert_array_equal(T[0, 2], [5, 7, 5])   # Y replaced by the channel, X and Z kept
    np.testing.assert_array_equal(T[1, 2], [5, 0, 5])
    P = forward_kinematics(mo.skeleton, mo.frames)
    # frame 0: A at (1,3,3) with world rotation Rz90 Rx90; B = A + Rz90 Rx90 (5,7,5)
    # Rx90 (5,7,5) = (5,-5,7); Rz90 (5,-5,7) = (5,5,7)
    np.testing.assert_allclose(P[0, 2], [6, 8, 10], atol=EXACT)


def test_root_without_position_channels_sits_at_its_offset():
    text = CHAIN.replace("OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation",
                         "OFFSET 4 5 6\n  CHANNELS 3 Zrotation")
    text = text.replace("1 2 3 90 0 0 0 0 90 0 0 0", "90 0 0 0 0 0 0 0 0")
    text = text.replace("0 0 0 0 0 0 0 0 0 0 0 0\n", "0 0 0 0 0 0 0 0 0\n")
    mo = parse_bvh(text)
    P = forward_kinematics(mo.skeleton, mo.frames)
    np.testing.assert_allclose(P[:, 0], [[4, 5, 6], [4, 5, 6]], atol=EXACT)
    np.testing.assert_allclose(P[0, 1], [4, 6, 6], atol=EXACT)   # Rz90 (1,0,0) = (0,1,0)


def test_local_rotations_match_the_channels():
    mo = _chain()
    rng = np.random.default_rng(1)
    fr = rng.uniform(-180, 180, (5, mo.skeleton.n_channels))
    L = local_rotations(mo.skeleton, fr)
    assert L.shape == (5, 4, 3, 3)
    np.testing.assert_allclose(L[:, 0], matrices_from_euler(fr[:, 3:6], "ZYX"), atol=EXACT)
    np.testing.assert_allclose(L[:, 2], matrices_from_euler(fr[:, 9:12], "ZYX"), atol=EXACT)
    np.testing.assert_array_equal(L[:, 3], np.broadcast_to(np.eye(3), (5, 3, 3)))  # End Site
    P, G = global_transforms(mo.skeleton, fr)
    np.testing.assert_allclose(G[:, 2], L[:, 0] @ L[:, 1] @ L[:, 2], atol=EXACT)


def test_batch_equals_frame_by_frame_and_single_frame_input():
    mo = _chain()
    rng = np.random.default_rng(2)
    fr = rng.uniform(-180, 180, (6, mo.skeleton.n_channels))
    batch = forward_kinematics(mo.skeleton, fr)
    for f in range(6):
        one = forward_kinematics(mo.skeleton, fr[f])
        assert one.shape == (1, 4, 3)
        np.testing.assert_allclose(one[0], batch[f], rtol=0, atol=EXACT)


def test_bad_input():
    mo = _chain()
    with pytest.raises(InputError, match=r"shape \(F, 12\)"):
        forward_kinematics(mo.skeleton, np.zeros((3, 11)))
    bad = mo.frames.copy()
    bad[1, 4] = np.inf
    with pytest.raises(InputError, match="NaN or infinite"):
        forward_kinematics(mo.skeleton, bad)
    with pytest.raises(InputError, match="permutation of XYZ"):
        euler_from_matrices(np.eye(3), "XXZ")
    with pytest.raises(InputError, match="3, 3"):
        euler_from_matrices(np.eye(4), "XYZ")


# ---------------------------------------------------------------------------------------
# Properties

angle = st.floats(-179.999, 179.999)
middle = st.floats(-89.9, 89.9)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(ORDERS), angle, middle, angle)
def test_euler_round_trip(order, a0, a1, a2):
    R = matrices_from_euler([a0, a1, a2], order)
    back = euler_from_matrices(R, order)
    # pure float64 trig: entry errors ~1e-16 over cos(a1) >= 1.7e-3 give < 1e-10 degrees
    np.testing.assert_allclose(back, [a0, a1, a2], rtol=0, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(ORDERS), angle, st.sampled_from([-90.0, 90.0, -89.99999, 89.99999]), angle)
def test_matrix_round_trip_including_gimbal_lock(order, a0, a1, a2):
    R = matrices_from_euler([a0, a1, a2], order)
    back = euler_from_matrices(R, order)
    assert -90 <= back[1] <= 90
    # the angles may split differently at the lock, but the rotation is reproduced to rounding
    np.testing.assert_allclose(matrices_from_euler(back, order), R, rtol=0, atol=1e-12)


def test_euler_ranges_and_batch_shape():
    rng = np.random.default_rng(3)
    R = matrices_from_euler(rng.uniform(-720, 720, (4, 5, 3)), "YXZ")
    e = euler_from_matrices(R, "YXZ")
    assert e.shape == (4, 5, 3)
    assert np.all((e[..., [0, 2]] > -180) & (e[..., [0, 2]] <= 180))
    assert np.all(np.abs(e[..., 1]) <= 90)
    np.testing.assert_allclose(matrices_from_euler(e, "YXZ"), R, atol=1e-12)  # rounding only
    np.testing.assert_allclose(euler_from_matrices(axis_rotation("Z", 180), "ZYX"), [180, 0, 0],
                               atol=1e-12)  # -180 is reported as +180


def _humanoid_text():
    if CMU_A.exists():
        return CMU_A.read_bytes()
    return CHAIN.encode()


_MOTION = parse_bvh(_humanoid_text())
_SK = _MOTION.skeleton
vec = st.tuples(*[st.floats(-100, 100)] * 3)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, _MOTION.n_frames - 1), vec)
def test_root_translation_moves_every_joint_by_the_same_vector(f, delta):
    fr = _MOTION.frames[f:f + 1].copy()
    moved = fr.copy()
    moved[0, :3] += delta                 # the root's X/Y/Z position channels
    d = forward_kinematics(_SK, moved) - forward_kinematics(_SK, fr)
    # positions ~100 units: the subtraction loses ~1e-14 relative, so 1e-9 is generous
    np.testing.assert_allclose(d[0], np.broadcast_to(delta, d[0].shape), rtol=0, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, _MOTION.n_frames - 1), angle, middle, angle)
def test_turning_the_root_rotates_the_whole_body(f, a, b, c):
    fr = _MOTION.frames[f:f + 1].copy()
    fr[0, :3] = 0                         # root at the origin, so a root turn is a rotation about it
    order = "".join(ch[0] for ch in _SK.channels[0][3:6])
    Q = matrices_from_euler([a, b, c], "XYZ")
    R0 = matrices_from_euler(fr[0, 3:6], order)
    turned = fr.copy()
    turned[0, 3:6] = euler_from_matrices(Q @ R0, order)
    P = forward_kinematics(_SK, fr)[0]
    Pt = forward_kinematics(_SK, turned)[0]
    # Euler round trip ~1e-12 rad times lever arms of ~30 units
    np.testing.assert_allclose(Pt, P @ Q.T, rtol=0, atol=1e-8)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-360, 360), min_size=_SK.n_channels, max_size=_SK.n_channels))
def test_bone_lengths_are_preserved(values):
    fr = np.array(values)[None, :]
    P = forward_kinematics(_SK, fr)[0]
    has_pos = np.array([any(c.endswith("position") for c in ch) for ch in _SK.channels])
    j = np.flatnonzero(~has_pos & (_SK.parents >= 0))
    lengths = np.linalg.norm(P[j] - P[_SK.parents[j]], axis=1)
    # rotations are orthonormal to ~1e-15; offsets <= ~10 units
    np.testing.assert_allclose(lengths, np.linalg.norm(_SK.offsets[j], axis=1), rtol=0, atol=1e-10)


def test_frames_from_local_reproduces_the_pose():
    rng = np.random.default_rng(4)
    fr = rng.uniform(-180, 180, (8, _SK.n_channels))
    L = local_rotations(_SK, fr)
    T = local_translations(_SK, fr)
    back = frames_from_local(_SK, L, T)
    np.testing.assert_allclose(local_rotations(_SK, back), L, rtol=0, atol=1e-12)  # rounding only
    # positions up to ~200 units: 1e-12 rotation error times lever arms, generous bound
    np.testing.assert_allclose(forward_kinematics(_SK, back), forward_kinematics(_SK, fr),
                               rtol=0, atol=1e-9)


def test_real_capture_kinematics():
    if not CMU_A.exists():
        pytest.skip(f"shared CMU capture not found at {CMU_A}")
    mo = read_bvh(CMU_A)
    P = forward_kinematics(mo.skeleton, mo.frames)
    assert P.shape == (76, 38, 3) and np.isfinite(P).all()
    np.testing.assert_array_equal(P[:, 0], mo.frames[:, :3])  # Hips = its position channels
    head_end = P[0, mo.skeleton.index("Head_End")]
    # frame 0 is a near T-pose standing on Y-up: the head top is ~9 units above the hips
    assert 8.0 < head_end[1] - P[0, 0, 1] < 10.0


@pytest.mark.parametrize("name", ["hug_A", "walk_assist_B", "headlock_A"])
def test_compiled_fk_equals_the_numpy_transforms(name):
    """forward_kinematics (compiled, one frame at a time) and global_transforms (numpy over
    frames) are two codings of the same arithmetic: they differ only where the compiled sin/cos
    of degrees and numpy's of radians differ in the last bits, i.e. a few ulps of the largest
    coordinate."""
    mo = read_bvh(Path(__file__).resolve().parents[1] / "sample_bvh" / f"{name}.bvh")
    P = forward_kinematics(mo.skeleton, mo.frames)
    Q, _ = global_transforms(mo.skeleton, mo.frames)
    np.testing.assert_allclose(P, Q, rtol=0, atol=1e-13 * np.abs(Q).max())


@settings(max_examples=30, deadline=None)
@given(st.permutations(["Xrotation", "Yrotation", "Zrotation", "Xposition", "Zposition"]),
       st.lists(st.floats(-360, 360), min_size=14, max_size=14))
def test_fk_matches_a_plain_matrix_composition(order_b, values):
    """Positions equal p_j = p_parent + G_parent t_j, G_j = G_parent R_j built from
    matrices_from_euler (an independent path from the column updates FK uses)."""
    text = CHAIN.replace("OFFSET 0 2 0\n      CHANNELS 3 Zrotation Yrotation Xrotation",
                         "OFFSET 0 2 0\n      CHANNELS 5 " + " ".join(order_b))
    mo = parse_bvh(text[: text.index("MOTION")] + "MOTION\nFrames: 1\nFrame Time: 0.1\n"
                   + " ".join(["0"] * 14) + "\n")
    sk = mo.skeleton
    fr = np.array(values)[None, :]
    L = local_rotations(sk, fr)[0]
    T = local_translations(sk, fr)[0]
    G = [None] * sk.n_joints
    P = np.zeros((sk.n_joints, 3))
    for j in range(sk.n_joints):
        p = sk.parents[j]
        if p < 0:
            G[j], P[j] = L[j], T[j]
        else:
            G[j], P[j] = G[p] @ L[j], P[p] + G[p] @ T[j]
    # values up to 360 units: a few ulps of ~1e3 magnitudes
    np.testing.assert_allclose(forward_kinematics(sk, fr)[0], P, rtol=0, atol=1e-9)
    rot = [c[0] for c in order_b if c.endswith("rotation")]
    b = sk.channel_start[2]
    ang = [fr[0, b + order_b.index(a + "rotation")] for a in rot]
    np.testing.assert_allclose(L[2], matrices_from_euler(ang, "".join(rot)), rtol=0, atol=EXACT)


@njit(cache=False)
def _sin_cos_of(values):
    sines, cosines = np.empty_like(values), np.empty_like(values)
    _sin_cos_degrees(values, values.shape[0], sines, cosines)
    return sines, cosines


def test_compiled_sin_cos_of_degrees():
    """The kinematics' own sin/cos of degrees: within float64 rounding of numpy's (both are
    within ~1 ulp of the truth: |values| <= 1, so 4.5e-16 is two ulps of 1), and exactly 0 and
    +-1 at multiples of 90 degrees, which numpy's sin(radians(180)) = 1.2e-16 is not."""
    rng = np.random.default_rng(11)
    d = np.concatenate([rng.uniform(-720, 720, 200_000), rng.uniform(-1e6, 1e6, 50_000),
                        np.arange(-3600.0, 3601.0, 0.5),                      # every half degree
                        45.0 + 90.0 * np.arange(-40, 41), [0.0, -0.0, 1e-300, -1e-300]])
    s, c = _sin_cos_of(d)
    # near 1e6 degrees, d itself carries 1.2e-10 degrees (2e-12 rad) of rounding of its own,
    # which numpy's radians() adds to; so compare relative to the angle's size there
    tol = 4.5e-16 + 2.3e-16 * np.abs(d) * np.pi / 180
    np.testing.assert_array_less(np.abs(s - np.sin(np.radians(d))), tol)
    np.testing.assert_array_less(np.abs(c - np.cos(np.radians(d))), tol)
    np.testing.assert_array_less(np.abs(s * s + c * c - 1.0), 4.5e-16)
    quarter = 90.0 * np.arange(-400, 401)
    s, c = _sin_cos_of(quarter)
    turns = np.arange(-400, 401) % 4
    np.testing.assert_array_equal(s, np.select([turns == 1, turns == 3], [1.0, -1.0], 0.0))
    np.testing.assert_array_equal(c, np.select([turns == 0, turns == 2], [1.0, -1.0], 0.0))


def test_huge_rotation_angles_are_reduced_exactly_first():
    """Past _TRIG_LIMIT the angles are first reduced by fmod (exact): without that, d - 90 q is
    no longer exact once 90 q passes 2^53, and the sines of 1e20 degrees come out as garbage."""
    mo = _chain()
    rng = np.random.default_rng(12)
    turns = rng.uniform(-180, 180, (4, mo.skeleton.n_channels))
    turns[:, :3] = rng.uniform(-5, 5, (4, 3))
    rotation = np.r_[3:12]
    turns[:, rotation] *= 1e18                              # up to 1.8e20 degrees
    reduced = turns.copy()
    reduced[:, rotation] = np.fmod(turns[:, rotation], 360.0)   # the same angles, exactly
    assert np.abs(turns[:, rotation]).min() > _TRIG_LIMIT
    # positions ~5 units: a few ulps
    np.testing.assert_allclose(forward_kinematics(mo.skeleton, turns), forward_kinematics(mo.skeleton, reduced),
                               rtol=0, atol=1e-13)


# ------------------------------------------------------------------------------ quaternions (moved from test_synth)

angles = st.tuples(*[st.floats(-180, 180)] * 3)


@settings(max_examples=60, deadline=None)
@given(angles)
def test_quaternion_round_trip(a):
    R = matrices_from_euler(np.array(a), "ZYX")
    q = K.quaternions_from_matrices(R)
    # unit-size numbers: a few ulps of rounding
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(K.matrices_from_quaternions(q), R, atol=1e-12)


def arc(q0, q1):
    return 2 * np.arccos(np.clip(abs(np.dot(q0, q1)), 0, 1))


@settings(max_examples=60, deadline=None)
@given(angles, angles, st.floats(0, 1))
def test_slerp_moves_along_the_shorter_arc_at_constant_speed(a, b, w):
    q0 = K.quaternions_from_matrices(matrices_from_euler(np.array(a), "ZYX"))
    q1 = K.quaternions_from_matrices(matrices_from_euler(np.array(b), "ZYX"))
    q = K.slerp(q0, q1, w)
    total = arc(q0, q1)
    # angles from arccos near 0 or pi lose ~sqrt(eps) ~ 1e-8 rad: allow 1e-6
    assert arc(q0, q) == pytest.approx(w * total, abs=1e-6)
    assert arc(q, q1) == pytest.approx((1 - w) * total, abs=1e-6)
    # at w = 0 and 1 slerp returns its ends up to rounding
    assert np.allclose(K.matrices_from_quaternions(K.slerp(q0, q1, 0.0)), K.matrices_from_quaternions(q0), atol=1e-12)
    assert np.allclose(K.matrices_from_quaternions(K.slerp(q0, q1, 1.0)), K.matrices_from_quaternions(q1), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(angles, angles, st.floats(0, 1))
def test_slerp_rotations_is_slerp_of_the_quaternions(a, b, w):
    """What samples' blends use: the rotations' quaternions slerped and turned back; at w = 0
    and 1 the ends themselves (1e-12: unit-size numbers, a few ulps)."""
    R0, R1 = matrices_from_euler(np.array([a, b]), "ZYX")
    q = K.slerp(K.quaternions_from_matrices(R0), K.quaternions_from_matrices(R1), w)
    assert np.allclose(K.slerp_rotations(R0, R1, w), K.matrices_from_quaternions(q), atol=1e-12)
    assert np.allclose(K.slerp_rotations(R0[None], R1[None], np.zeros(1))[0], R0, atol=1e-12)
    assert np.allclose(K.slerp_rotations(R0[None], R1[None], np.ones(1))[0], R1, atol=1e-12)
