"""Segment GLI: accuracy against quadrature of Eq. 1, linking numbers, Eqs. 2-3, degeneracies."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import integrate

from tangleidx import body
from tangleidx.gli import _atan2_kernel, path_pair_matrices, segment_gli, segment_matrix


def quadrature_gli(p0, p1, q0, q1):
    """Eq. 1 integrated numerically (adaptive 2-D quadrature)."""
    dp, dq = p1 - p0, q1 - q0
    cross = np.cross(dp, dq)

    def integrand(t, s):
        d = (p0 + s * dp) - (q0 + t * dq)
        return np.dot(cross, d) / np.linalg.norm(d) ** 3

    value, _ = integrate.dblquad(integrand, 0, 1, 0, 1, epsabs=1e-14, epsrel=1e-13)
    return value / (4 * np.pi)


def polygon_linking(curve_a, curve_b):
    """Sum of segment GLIs of two closed polygons (vertex arrays, last joined to first)."""
    a0, a1 = curve_a, np.roll(curve_a, -1, axis=0)
    b0, b1 = curve_b, np.roll(curve_b, -1, axis=0)
    return segment_gli(a0[:, None], a1[:, None], b0[None], b1[None]).sum()


def test_matches_quadrature_on_random_pairs():
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(40):
        p0, p1, q0, q1 = rng.normal(size=(4, 3))
        # keep the pairs non-degenerate: separated by at least 0.2
        if np.linalg.norm(np.cross(p1 - p0, q1 - q0)) < 0.2:
            continue
        worst = max(worst, abs(segment_gli(p0, p1, q0, q1) - quadrature_gli(p0, p1, q0, q1)))
    # Quadrature is asked for 1e-13; the closed form is exact up to a few ulps of arcsin.
    assert worst < 1e-9


def circle(n, radius=1.0, center=(0, 0, 0), normal_axis=2, phase=0.0):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False) + phase
    pts = np.zeros((n, 3))
    axes = [i for i in range(3) if i != normal_axis]
    pts[:, axes[0]] = radius * np.cos(t)
    pts[:, axes[1]] = radius * np.sin(t)
    return pts + np.asarray(center, float)


def test_hopf_link_is_plus_minus_one():
    a = circle(64)
    b = circle(64, center=(1, 0, 0), normal_axis=1)
    lk = polygon_linking(a, b)
    # Closed polygons: the discretised GLI is exactly an integer, up to float rounding.
    assert abs(abs(lk) - 1) < 1e-9
    assert abs(polygon_linking(a, b[::-1]) + lk) < 1e-9  # reversing one strand flips the sign


def test_unlinked_circles_give_zero():
    a = circle(48)
    b = circle(48, center=(3, 0, 0), normal_axis=1)
    assert abs(polygon_linking(a, b)) < 1e-9


def torus_link(p, q_turns, n=400, big=2.0, small=0.6):
    """(2, 2q) torus link: two curves each winding once the long way and q times around."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    curves = []
    for shift in (0.0, np.pi):
        phi = q_turns * t + shift
        r = big + small * np.cos(phi)
        curves.append(np.stack([r * np.cos(t), r * np.sin(t), small * np.sin(phi)], axis=1))
    return curves


def test_torus_link_2_4_has_linking_number_2():
    a, b = torus_link(2, 2)
    assert abs(abs(polygon_linking(a, b)) - 2) < 1e-9


def whitehead_link(n=600):
    """Whitehead link: a ring, and a twisted figure-eight whose two lobes each pass through it.

    The figure-eight (x, y) = (1.2 cos t, sin 2t) crosses itself at the origin at heights
    z = +-1 (the twist); its lobes pierce the ring's disc at x = +-1.2 in opposite senses.
    """
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([2.0 * np.cos(t), 2.0 * np.sin(t), np.zeros(n)], axis=1)
    other = np.stack([1.2 * np.cos(t), np.sin(2 * t), np.sin(t)], axis=1)
    return ring, other


def test_whitehead_link_has_linking_number_zero():
    ring, other = whitehead_link()
    # Each lobe alone links the ring once: the curve is entangled with it, yet the total is 0.
    t = np.linspace(-np.pi / 2, np.pi / 2, 301)
    lobe = np.stack([1.2 * np.cos(t), np.sin(2 * t), np.sin(t)], axis=1)
    lobe = np.concatenate([lobe, [[-3.0, 0, 1], [-3.0, 0, -1]]])  # closed outside the ring
    assert abs(abs(polygon_linking(ring, lobe)) - 1) < 1e-9
    assert abs(polygon_linking(ring, other)) < 1e-9


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_commutative_and_reversal(seed):
    p0, p1, q0, q1 = np.random.default_rng(seed).normal(size=(4, 3))
    g = segment_gli(p0, p1, q0, q1)
    # Eq. 2 holds exactly in arithmetic; the float evaluation order differs.
    assert abs(segment_gli(q0, q1, p0, p1) - g) < 1e-12
    assert abs(segment_gli(p1, p0, q0, q1) + g) < 1e-12
    assert abs(segment_gli(p0, p1, q1, q0) + g) < 1e-12
    assert -0.5 < g < 0.5


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.05, 0.95))
def test_additive_over_concatenation(seed, split):
    p0, p1, q0, q1 = np.random.default_rng(seed).normal(size=(4, 3))
    mid = p0 + split * (p1 - p0)
    # Eq. 3 on a straight segment cut in two; float rounding only.
    assert abs(segment_gli(p0, mid, q0, q1) + segment_gli(mid, p1, q0, q1) - segment_gli(p0, p1, q0, q1)) < 1e-12


DEGENERATE_P = (np.array([0.0, 0, 0]), np.array([1.0, 0, 0]))
DEGENERATE_Q = {
    "zero_length": (np.array([0.3, 1, 1.0]), np.array([0.3, 1, 1.0])),
    "parallel": (np.array([0.0, 1, 0]), np.array([1.0, 1, 0])),
    "coplanar_crossing": (np.array([0.5, -1, 0]), np.array([0.5, 1, 0])),
    "touching": (np.array([1.0, 0, 0]), np.array([1.0, 1, 1])),
    "collinear": (np.array([2.0, 0, 0]), np.array([3.0, 0, 0])),
    "coincident": (np.array([0.0, 0, 0]), np.array([1.0, 0, 0])),
}


@pytest.mark.parametrize("case", list(DEGENERATE_Q))
def test_degenerate_pairs_are_zero_not_nan(case):
    g = segment_gli(*DEGENERATE_P, *DEGENERATE_Q[case])
    assert np.isfinite(g) and g == 0.0


@pytest.mark.parametrize("swap", [False, True])
@pytest.mark.parametrize("case", list(DEGENERATE_Q))
def test_degenerate_pairs_are_zero_in_segment_matrix(case, swap):
    rng = np.random.default_rng(13)
    pos_a = rng.normal(size=(1, body.N_JOINTS, 3)) + 20.0
    pos_b = rng.normal(size=(1, body.N_JOINTS, 3)) - 20.0
    seg_a, seg_b = (DEGENERATE_Q[case], DEGENERATE_P) if swap else (DEGENERATE_P, DEGENERATE_Q[case])
    s, e = body.SEGMENT_START[0], body.SEGMENT_END[0]
    pos_a[0, s], pos_a[0, e] = seg_a
    pos_b[0, s], pos_b[0, e] = seg_b
    g = segment_matrix(pos_a, pos_b)
    # The compiled kernel's det/den round exactly as segment_gli's, so the [a b c] = 0 test fires alike.
    assert np.isfinite(g).all() and g[0, 0, 0] == 0.0


def test_broadcasts_over_leading_shapes():
    rng = np.random.default_rng(3)
    p0, p1 = rng.normal(size=(2, 5, 1, 3))
    q0, q1 = rng.normal(size=(2, 1, 4, 3))
    g = segment_gli(p0, p1, q0, q1)
    assert g.shape == (5, 4)
    assert abs(g[2, 3] - segment_gli(p0[2, 0], p1[2, 0], q0[0, 3], q1[0, 3])) < 1e-15


def test_path_pair_matrix_signs_follow_path_directions():
    rng = np.random.default_rng(5)
    pos_a, pos_b = rng.normal(size=(2, 3, body.N_JOINTS, 3))
    g = segment_matrix(pos_a, pos_b)
    m = path_pair_matrices(g)
    assert g.shape == (3, 21, 21) and m.shape == (3, 10, 10, 10, 10)
    # Path 'head-l_hand' starts at head_end and walks the head segment backwards.
    pa = body.PATH_NAMES.index("head-l_hand")
    pb = body.PATH_NAMES.index("l_foot-r_foot")
    head, l_foot = body.SEGMENT_NAMES.index("head"), body.SEGMENT_NAMES.index("l_foot")
    assert m[1, pa, pb, 0, 0] == (-1) * (-1) * g[1, head, l_foot]
    # A path pair's matrix sums to the GLI of the two polylines, computed directly.
    ja = pos_a[1, body.PATH_JOINT[pa, : body.PATH_LENGTH[pa] + 1]]
    jb = pos_b[1, body.PATH_JOINT[pb, : body.PATH_LENGTH[pb] + 1]]
    direct = segment_gli(ja[:-1, None], ja[1:, None], jb[None, :-1], jb[None, 1:]).sum()
    assert abs(m[1, pa, pb].sum() - direct) < 1e-12


def test_compiled_segment_matrix_equals_numpy_formula():
    rng = np.random.default_rng(11)
    pos_a, pos_b = rng.normal(size=(2, 50, body.N_JOINTS, 3))
    direct = segment_gli(pos_a[:, body.SEGMENT_START, None], pos_a[:, body.SEGMENT_END, None],
                         pos_b[:, None, body.SEGMENT_START], pos_b[:, None, body.SEGMENT_END])
    # Same formula, same operation order but for numpy's vectorised sqrt/atan2: a few ulps.
    assert np.abs(segment_matrix(pos_a, pos_b) - direct).max() < 1e-14


def atan2_test_inputs():
    """Signs, signed zeros, tiny/huge ratios, near-axis and near-diagonal points, plus random ones."""
    rng = np.random.default_rng(2024)
    n = 200_000
    sign = lambda: rng.choice([-1.0, 1.0], n)
    mag = lambda: 10.0 ** rng.uniform(-300, 300, n)
    t = rng.uniform(-np.pi, np.pi, n)
    near_one = 1 + 1e-12 * rng.normal(size=n)
    special = np.array([[0.0, 0.0], [-0.0, 0.0], [0.0, -0.0], [-0.0, -0.0], [1.0, 0.0], [-1.0, 0.0],
                        [1.0, -0.0], [0.0, 1.0], [-0.0, 1.0], [0.0, -1.0], [-0.0, -1.0], [5e-324, 1.0],
                        [-5e-324, -1.0], [1.0, 5e-324], [1.0, 1.0], [-1.0, 1.0], [1.0, -1.0],
                        [-1.0, -1.0], [1e300, 1e-300], [1e-300, -1e300], [3.0, 4.0]])
    y = np.concatenate([special[:, 0], rng.normal(size=n), mag() * sign(), np.sin(t), 1e-9 * np.sin(t),
                        rng.normal(size=n)])
    x = np.concatenate([special[:, 1], rng.normal(size=n), mag() * sign(), np.cos(t), np.cos(t),
                        rng.normal(size=n) * near_one])
    return y, x, len(special)


def custom_atan2(y, x):
    out = np.empty_like(y)
    _atan2_kernel(y, x, out)
    return out


def test_custom_atan2_matches_numpy_arctan2():
    y, x, n_special = atan2_test_inputs()
    got, ref = custom_atan2(y, x), np.arctan2(y, x)
    assert np.isfinite(got).all()
    assert np.array_equal(np.signbit(got), np.signbit(ref))         # quadrants and signed zeros
    # Special values (zeros, axes, diagonals, pi) are exact; C99 gives atan2(+-0, -0) = +-pi.
    assert np.array_equal(got[:n_special], ref[:n_special])
    err = np.abs(got - ref)
    # Ours is within 1.6 ulp of the exact angle, libm's within 1 ulp: they differ by 2.5 ulp at most.
    assert (err <= 2.5 * np.spacing(np.abs(ref))).all()
    # In absolute terms: at most one ulp of pi (4.4e-16); float64 values in [2, 4) are 4.4e-16 apart.
    assert err.max() <= 4.45e-16


@pytest.mark.skipif(np.finfo(np.longdouble).nmant < 63,
                    reason="needs x87 80-bit long double as the reference")
def test_custom_atan2_error_against_extended_precision():
    y, x, _ = atan2_test_inputs()
    got = custom_atan2(y, x)
    exact = np.arctan2(y.astype(np.longdouble), x.astype(np.longdouble))   # 64-bit mantissa: ~exact here
    err = np.abs(got.astype(np.longdouble) - exact)
    # The error comes from one rounded division (u), Cephes' rational fit, and the final rounding.
    # On 1.2e7 points the worst was 2.9e-16 / 1.6 ulp; glibc's np.arctan2 reached 3.4e-16 / 0.8 ulp.
    assert float(err.max()) <= 4e-16
    assert (err <= 2 * np.spacing(np.abs(got)).astype(np.longdouble)).all()


@pytest.mark.parametrize("scale", [1e-3, 1.0, 300.0])
def test_vectorised_kernel_matches_numpy_on_random_segments(scale):
    rng = np.random.default_rng(int(scale * 1000) + 17)
    pos_a, pos_b = rng.normal(size=(2, 997, body.N_JOINTS, 3)) * scale
    pos_b[0] = pos_a[0]                                                # same skeleton: coincident, touching
    pos_a[1, body.SEGMENT_END[3]] = pos_a[1, body.SEGMENT_START[3]]    # zero-length segment of A
    pos_b[2, body.SEGMENT_END[5]] = pos_b[2, body.SEGMENT_START[5]]    # zero-length segment of B
    pos_b[3] = pos_a[3] + np.array([0.0, 0.0, 0.5 * scale])            # every A segment has a parallel twin
    direct = segment_gli(pos_a[:, body.SEGMENT_START, None], pos_a[:, body.SEGMENT_END, None],
                         pos_b[:, None, body.SEGMENT_START], pos_b[:, None, body.SEGMENT_END])
    g = segment_matrix(pos_a, pos_b)
    assert g.shape == (997, body.N_SEGMENTS, body.N_SEGMENTS) and g.flags.c_contiguous
    assert np.isfinite(g).all()
    assert (np.diagonal(g[0]) == 0.0).all()                           # coincident segments: exactly 0
    # det/den are rounded the same way in both. The differences are that the two triangle angles are
    # added inside one atan2, and that atan2 is ours (2 ulp, not 1): a few ulp of an angle <= pi, over 4 pi.
    assert np.abs(g - direct).max() < 1e-14
