"""Gauss linking integrals of straight segments, and the per-frame segment GLI matrix.

In: 3-D end points of segments (any leading shape), or the canonical joint positions of two
characters over F frames. Out: the GLI of every segment pair, and the (F, 21, 21) matrix of
every segment of character A against every segment of character B.

The GLI of two straight segments is computed in closed form (Klenin & Langowski,
Biopolymers 54, 2000), the discretisation of Eq. 1 of the paper:

    GLI(g1, g2) = 1/(4 pi) * integral integral (dg1 x dg2) . (g1 - g2) / |g1 - g2|^3

For segments p0->p1 and q0->q1 the directions q(t) - p(s) sweep a spherical quadrilateral with
corners r_ij = q_j - p_i; the GLI is its signed solid angle over 4 pi (Klenin & Langowski's
solid-angle formulation). We evaluate the quadrilateral as two triangles (r00, r01, r11) and
(r00, r11, r10), each with Van Oosterom & Strackee's formula
tan(omega/2) = [a b c] / (|a||b||c| + (a.b)|c| + (a.c)|b| + (b.c)|a|): one atan2 per triangle,
well conditioned where Klenin & Langowski's four arcsines lose digits near +-1.
Degenerate pairs (zero length, parallel, coplanar, touching) have [a b c] = 0 and get 0,
which is also the correct limit for all but exactly crossing segments, where the GLI jumps
between +-1/2 and 0 is the mean of the two limits.

``segment_gli`` is the numpy version for any leading shape; ``segment_matrix`` (all segments
of A against all of B, frame by frame) runs the same formula compiled, as the hot loop of
indexing.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import body
from .errors import InputError

_INV_4PI = 1.0 / (4.0 * np.pi)


def _triangle_solid_angle(a, b, c):
    """Signed solid angle of the spherical triangle with corners along a, b, c (tuples of xyz arrays)."""
    la = np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    lb = np.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    lc = np.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    det = (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
           + a[2] * (b[0] * c[1] - b[1] * c[0]))
    den = (la * lb * lc + (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) * lc
           + (a[0] * c[0] + a[1] * c[1] + a[2] * c[2]) * lb + (b[0] * c[0] + b[1] * c[1] + b[2] * c[2]) * la)
    return np.where(det == 0.0, 0.0, 2.0 * np.arctan2(det, den))


def segment_gli(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """GLI of the directed segments p0->p1 and q0->q1.

    Parameters
    ----------
    p0, p1, q0, q1 : array_like, shape (..., 3)
        End points; leading shapes broadcast against each other.

    Returns
    -------
    ndarray, shape (...)
        The Gauss linking integral, in [-0.5, 0.5]. Zero for degenerate pairs, never NaN.
    """
    p0, p1, q0, q1 = (np.asarray(x, dtype=np.float64) for x in (p0, p1, q0, q1))
    r00 = tuple(q0[..., k] - p0[..., k] for k in range(3))
    r01 = tuple(q1[..., k] - p0[..., k] for k in range(3))
    r11 = tuple(q1[..., k] - p1[..., k] for k in range(3))
    r10 = tuple(q0[..., k] - p1[..., k] for k in range(3))
    omega = _triangle_solid_angle(r00, r01, r11) + _triangle_solid_angle(r00, r11, r10)
    return -omega * _INV_4PI


@njit(cache=True, nogil=True, inline="always")
def _triangle_terms(ax, ay, az, bx, by, bz, cx, cy, cz, la, lb, lc):
    """(numerator, denominator) of Van Oosterom & Strackee's tan(omega / 2); (0, 1) if degenerate."""
    det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
    if det == 0.0:
        return 0.0, 1.0
    den = la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (ax * cx + ay * cy + az * cz) * lb \
        + (bx * cx + by * cy + bz * cz) * la
    return det, den


@njit(cache=True, nogil=True)
def _segment_matrix_kernel(pos_a, pos_b, start, end, out):
    for f in range(pos_a.shape[0]):
        for i in range(start.shape[0]):
            p0x, p0y, p0z = pos_a[f, start[i], 0], pos_a[f, start[i], 1], pos_a[f, start[i], 2]
            p1x, p1y, p1z = pos_a[f, end[i], 0], pos_a[f, end[i], 1], pos_a[f, end[i], 2]
            for j in range(start.shape[0]):
                q0x, q0y, q0z = pos_b[f, start[j], 0], pos_b[f, start[j], 1], pos_b[f, start[j], 2]
                q1x, q1y, q1z = pos_b[f, end[j], 0], pos_b[f, end[j], 1], pos_b[f, end[j], 2]
                ax, ay, az = q0x - p0x, q0y - p0y, q0z - p0z        # r00
                bx, by, bz = q1x - p0x, q1y - p0y, q1z - p0z        # r01
                cx, cy, cz = q1x - p1x, q1y - p1y, q1z - p1z        # r11
                dx, dy, dz = q0x - p1x, q0y - p1y, q0z - p1z        # r10
                la = np.sqrt(ax * ax + ay * ay + az * az)
                lb = np.sqrt(bx * bx + by * by + bz * bz)
                lc = np.sqrt(cx * cx + cy * cy + cz * cz)
                ld = np.sqrt(dx * dx + dy * dy + dz * dz)
                y1, x1 = _triangle_terms(ax, ay, az, bx, by, bz, cx, cy, cz, la, lb, lc)
                y2, x2 = _triangle_terms(ax, ay, az, cx, cy, cz, dx, dy, dz, la, lc, ld)
                # omega / 2 = atan2(y1, x1) + atan2(y2, x2), added as angles in one atan2: exact
                # because |omega| <= 2 pi for two segments, so the sum stays within (-pi, pi].
                out[f, i, j] = -2.0 * np.arctan2(y1 * x2 + x1 * y2, x1 * x2 - y1 * y2) * _INV_4PI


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
    pos_a = np.ascontiguousarray(positions_a, dtype=np.float64)
    pos_b = np.ascontiguousarray(positions_b, dtype=np.float64)
    out = np.empty((len(pos_a), body.N_SEGMENTS, body.N_SEGMENTS))
    _segment_matrix_kernel(pos_a, pos_b, body.SEGMENT_START, body.SEGMENT_END, out)
    return out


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
