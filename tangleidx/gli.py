"""Gauss linking integrals of straight segments, and the per-frame segment GLI matrix.

In: 3-D end points of segments (any leading shape), or the canonical joint positions of two
characters over F frames. Out: the GLI of every segment pair, and the (F, 21, 21) matrix of
every segment of character A against every segment of character B.

The GLI of two straight segments is computed in closed form as the signed solid angle of the
quadrilateral their end points span, divided by 4*pi (Klenin & Langowski, Biopolymers 54,
2000), the discretisation of Eq. 1 of the paper:

    GLI(g1, g2) = 1/(4 pi) * integral integral (dg1 x dg2) . (g1 - g2) / |g1 - g2|^3

For segments p0->p1 and q0->q1 let r_ij be the vector from end i of the first to end j of the
second. The four unit normals of the faces of the tetrahedron (p0, p1, q0, q1) seen from the
origin give the solid angle as a sum of four arcsines; its sign is that of
(r_q x r_p) . r_00. Degenerate pairs (zero length, parallel, coplanar, touching) have a zero
normal somewhere, and their GLI is 0, which is also the correct limit.
"""

from __future__ import annotations

import numpy as np

from . import body
from .errors import InputError

_INV_4PI = 1.0 / (4.0 * np.pi)


def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def _unit(x, y, z):
    n = np.sqrt(x * x + y * y + z * z)
    # A zero normal means a degenerate face; its arcsine terms then vanish.
    inv = np.divide(1.0, n, out=np.zeros_like(n), where=n > 1e-300)
    return x * inv, y * inv, z * inv


def segment_gli(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """GLI of the directed segments p0->p1 and q0->q1.

    Parameters
    ----------
    p0, p1, q0, q1 : array_like, shape (..., 3)
        End points; leading shapes broadcast against each other.

    Returns
    -------
    ndarray, shape (...)
        The Gauss linking integral, in (-0.5, 0.5). Zero for degenerate pairs, never NaN.
    """
    p0, p1, q0, q1 = (np.asarray(a, dtype=np.float64) for a in (p0, p1, q0, q1))
    # r_ij: from end i of segment p to end j of segment q.
    r00 = [q0[..., k] - p0[..., k] for k in range(3)]
    r01 = [q1[..., k] - p0[..., k] for k in range(3)]
    r10 = [q0[..., k] - p1[..., k] for k in range(3)]
    r11 = [q1[..., k] - p1[..., k] for k in range(3)]
    n1 = _unit(*_cross(*r00, *r01))
    n2 = _unit(*_cross(*r01, *r11))
    n3 = _unit(*_cross(*r11, *r10))
    n4 = _unit(*_cross(*r10, *r00))

    def asin_dot(a, b):
        return np.arcsin(np.clip(a[0] * b[0] + a[1] * b[1] + a[2] * b[2], -1.0, 1.0))

    omega = asin_dot(n1, n2) + asin_dot(n2, n3) + asin_dot(n3, n4) + asin_dot(n4, n1)
    # Orientation: sign of (dq x dp) . r00 with dp = p1 - p0, dq = q1 - q0.
    dp = [p1[..., k] - p0[..., k] for k in range(3)]
    dq = [q1[..., k] - q0[..., k] for k in range(3)]
    c = _cross(*dq, *dp)
    triple = c[0] * r00[0] + c[1] * r00[1] + c[2] * r00[2]
    return np.sign(triple) * omega * _INV_4PI


def validate_positions(positions: np.ndarray, name: str = "positions") -> np.ndarray:
    """Check an (F, 22, 3) array of canonical joint positions; return it as float64."""
    arr = np.asarray(positions, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (body.N_JOINTS, 3):
        raise InputError(f"{name} must have shape (frames, {body.N_JOINTS}, 3), got {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise InputError(f"{name} holds NaN or infinite values (first in frame {bad})")
    return arr


def segment_matrix(positions_a: np.ndarray, positions_b: np.ndarray) -> np.ndarray:
    """GLI of every segment of A against every segment of B, per frame.

    Parameters
    ----------
    positions_a, positions_b : ndarray, shape (F, 22, 3)
        Canonical joint positions (body.JOINTS order) of the two characters, any length unit.

    Returns
    -------
    ndarray, shape (F, 21, 21)
        ``G[f, i, j]`` is the GLI of segment i of A (body.SEGMENTS, oriented parent -> child)
        and segment j of B in frame f.
    """
    a0 = positions_a[:, body.SEGMENT_START, None, :]
    a1 = positions_a[:, body.SEGMENT_END, None, :]
    b0 = positions_b[:, None, body.SEGMENT_START, :]
    b1 = positions_b[:, None, body.SEGMENT_END, :]
    return segment_gli(a0, a1, b0, b1)


def path_pair_matrices(segment_gli_matrix: np.ndarray) -> np.ndarray:
    """Read the 10 x 10 path-pair GLI matrices out of the segment matrix.

    Parameters
    ----------
    segment_gli_matrix : ndarray, shape (F, 21, 21)

    Returns
    -------
    ndarray, shape (F, 10, 10, L, L) with L = body.MAX_PATH_LENGTH
        ``M[f, a, b, i, j]`` is the GLI of the i-th segment along path a of A and the j-th
        along path b of B, each walked in its path's direction (sign flipped where the path
        runs child -> parent). Rows/columns past a path's length are 0.
    """
    g = segment_gli_matrix[:, body.PATH_SEGMENT[:, None, :, None], body.PATH_SEGMENT[None, :, None, :]]
    sign = body.PATH_SIGN[:, None, :, None] * body.PATH_SIGN[None, :, None, :]
    return g * sign
