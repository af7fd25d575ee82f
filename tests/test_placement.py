"""Tests of tangleidx.placement: the least-squares turn about the vertical and horizontal shift
shared by the motion graph and the pictures."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings, strategies as st

from tangleidx import body
from tangleidx.placement import ALIGN_INDEX, apply_placement, best_turn, fit_placement, horizontal


def turn_y(points, degrees, tx, tz):
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return points @ rot.T + np.array([tx, 0.0, tz])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(-180, 180), st.floats(-5, 5), st.floats(-5, 5))
def test_fit_recovers_a_rigid_turn_and_shift(seed, degrees, tx, tz):
    rng = np.random.default_rng(seed)
    q = rng.normal(0, 1, (3, 2 * body.N_JOINTS, 3))           # 3 frames of both characters
    p = turn_y(q, degrees, tx, tz)
    rot, shift = fit_placement(p, q)
    # the placement is exactly the turn (w = z + i x turns by +degrees) and the shift
    assert abs(rot - complex(math.cos(math.radians(degrees)), math.sin(math.radians(degrees)))) < 1e-9
    np.testing.assert_allclose(apply_placement(q, (rot, shift)), p, atol=1e-9)   # float rounding


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_fit_is_the_least_squares_optimum(seed):
    rng = np.random.default_rng(seed)
    p = rng.normal(0, 1, (2 * body.N_JOINTS, 3))
    q = rng.normal(0, 1, (2 * body.N_JOINTS, 3))
    placement = fit_placement(p, q)

    def cost(pl):
        moved = apply_placement(q, pl)[ALIGN_INDEX]
        return float(np.abs(horizontal(moved) - horizontal(p[ALIGN_INDEX])).__pow__(2).sum())

    best = cost(placement)
    rot, shift = placement
    for da in (-0.01, 0.01):
        assert cost((rot * complex(math.cos(da), math.sin(da)), shift)) >= best - 1e-12
    for ds in (0.01, -0.01, 0.01j, -0.01j):
        assert cost((rot, shift + ds)) >= best - 1e-12


def test_best_turn_without_direction_is_no_turn():
    rot, shift = best_turn(np.array(0j), np.array(1 + 2j), np.array(0.5 + 0j))
    assert rot == 1 and shift == 0.5 + 2j
    # heights are never changed
    q = np.arange(2 * body.N_JOINTS * 3, dtype=float).reshape(-1, 3)
    np.testing.assert_array_equal(apply_placement(q, (1j, 3 + 4j))[:, 1], q[:, 1])
