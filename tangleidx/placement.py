"""Placing one two-character pose onto another: the turn about the vertical and the horizontal
shift that best superimpose their root joints (least squares, Kovar et al. 2002).

In: canonical joint positions of both characters, (..., 44, 3) (22 of A then 22 of B, Y up:
file coordinates of ordinary BVH files), of the pose to fit to (p) and of the pose to move (q).
Out: the placement ``(rot, shift)`` as complex numbers in the horizontal plane written
``w = z + i x``: q's joints go to ``rot * w + shift`` (``rot = e^(i a)`` is a turn by ``a``
about +Y; heights are kept). The fit uses the pelvis and both hips of A and of B
(:data:`ALIGN_JOINTS`) of every frame given.

The motion graph (:func:`tangleidx.graph.pose_distance_grid`) aligns every pair of windows with
:func:`best_turn`; the contact sheet and the viewer (:mod:`tangleidx.render`,
:mod:`tangleidx.viewer`) put each result onto the query with :func:`fit_placement` and
:func:`apply_placement`. docs/MOTION_GRAPH.md gives the closed form.
"""

from __future__ import annotations

import numpy as np

from . import body

ALIGN_JOINTS = ("pelvis", "l_hip", "r_hip")
#: indices of the alignment joints in a (..., 44, 3) array of A's then B's joints
ALIGN_INDEX = np.array([body.JOINT_INDEX[j] for j in ALIGN_JOINTS] +
                       [body.N_JOINTS + body.JOINT_INDEX[j] for j in ALIGN_JOINTS], dtype=np.intp)


def horizontal(p: np.ndarray) -> np.ndarray:
    """w = z + i x of positions (..., 3): a turn by a about +Y is w -> e^(i a) w."""
    return p[..., 2] + 1j * p[..., 0]


def best_turn(cross: np.ndarray, xbar: np.ndarray, ybar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares placement from the sums of two point sets' horizontal coordinates.

    ``cross`` = sum over the points of (x_k - xbar) conj(y_k - ybar) (any shape), ``xbar`` and
    ``ybar`` the means of the target points x and of the moved points y (broadcasting with
    ``cross``). Returns ``(rot, shift)``: ``rot = cross / |cross|`` (1 when the points carry no
    direction) and ``shift = xbar - rot * ybar``, so ``rot * y + shift`` is nearest to x.
    """
    mag = np.abs(cross)
    rot = np.where(mag > 1e-12, cross / np.where(mag > 1e-12, mag, 1.0), 1.0 + 0j)
    return rot, xbar - rot * ybar


def fit_placement(joints_p: np.ndarray, joints_q: np.ndarray) -> tuple[complex, complex]:
    """Placement of pose q onto pose p: ``joints_*`` (F, 44, 3) or (44, 3), the same frames count.

    Fits q's alignment joints of all F frames onto p's (one placement for them all).
    """
    jp = np.asarray(joints_p, dtype=np.float64).reshape(-1, 2 * body.N_JOINTS, 3)
    jq = np.asarray(joints_q, dtype=np.float64).reshape(-1, 2 * body.N_JOINTS, 3)
    if jp.shape != jq.shape:
        raise ValueError(f"poses to align must have the same shape, got {jp.shape} and {jq.shape}")
    x = horizontal(jp[:, ALIGN_INDEX]).reshape(-1)
    y = horizontal(jq[:, ALIGN_INDEX]).reshape(-1)
    xbar, ybar = x.mean(), y.mean()
    rot, shift = best_turn(np.sum((x - xbar) * np.conj(y - ybar)), xbar, ybar)
    return complex(rot), complex(shift)


def apply_placement(points: np.ndarray, placement: tuple[complex, complex]) -> np.ndarray:
    """Positions (..., 3) (Y up) turned about +Y and shifted: ``w -> rot * w + shift``."""
    p = np.asarray(points, dtype=np.float64)
    rot, shift = placement
    w = rot * horizontal(p) + shift
    out = p.copy()
    out[..., 2] = w.real
    out[..., 0] = w.imag
    return out
