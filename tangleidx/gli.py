"""Gauss linking integrals of straight segments, and the per-frame segment GLI matrix.

In: 3-D end points of segments (any leading shape), or the canonical joint positions of two
characters over F frames. Out: the GLI of every segment pair (:func:`segment_gli`, numpy),
and the (F, 21, 21) matrix of every segment of character A against every segment of
character B (:func:`segment_matrix`, the same formula compiled). The closed form (Eq. 1 of
the paper, as two spherical triangles with one atan2 each) and how the kernel is laid out:
docs/ALGORITHM.md (section 2) and docs/MODULES.md ("gli").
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


# atan on [0, 0.66] as x + x z P(z) / Q(z), z = x^2: the rational approximation and its
# coefficients are from Stephen Moshier's public-domain Cephes library (atan.c, double precision),
# copied here as numbers only. Q's leading coefficient 1 is left out.
_ATAN_P = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
           -1.228866684490136173410e2, -6.485021904942025371773e1)
_ATAN_Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
           4.853903996359136964868e2, 1.945506571482613964425e2)
# pi/4 = _PIO4_HI + _PIO4_LO, as two doubles. m * _PIO4_HI is exact for m = 0..4, and m * _PIO4_LO
# is the low part of m pi/4 to within 1e-32.
_PIO4_HI = 7.853981633974483e-01
_PIO4_LO = 3.061616997868383e-17
_GLI_SCALE = -2.0 * _INV_4PI   # exact (times a power of two): x * _GLI_SCALE == -2.0 * x * _INV_4PI


@njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract"})
def _atan2(y, x):
    """Branch-free atan2(y, x) for finite y, x with |y|, |x| < 8e307, within 2 ulp of the exact value.

    With lo = min(|x|, |y|) and hi = max(|x|, |y|), t = lo / hi is in [0, 1]; u = t, or for t > 0.66
    u = (lo - hi) / (lo + hi) with atan t = pi/4 + atan u. Either way u takes one division (and
    lo - hi is exact, by Sterbenz' lemma). The angle is m pi/4 + s atan(u): m = 0..4 and s = +-1 are
    picked with selects, for |y| > |x| (pi/2 - angle) and for x < 0 (pi - angle). The sign of y
    is then copied on. Signed zeros follow C99 (atan2(+-0, -0) = +-pi). Only the FMA contraction flag
    is set, which does not change signed-zero or NaN handling. It is not inline='always', so it
    keeps that flag when LLVM inlines it into a caller that has no fastmath flags.
    """
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    hi = ay if swap else ax
    lo = ax if swap else ay
    big = lo > 0.66 * hi
    num = lo - hi if big else lo
    den = lo + hi if big else hi
    den = den if den != 0.0 else 1.0          # x = y = 0: u = 0
    u = num / den
    z = u * u
    p = (((_ATAN_P[0] * z + _ATAN_P[1]) * z + _ATAN_P[2]) * z + _ATAN_P[3]) * z + _ATAN_P[4]
    q = ((((z + _ATAN_Q[0]) * z + _ATAN_Q[1]) * z + _ATAN_Q[2]) * z + _ATAN_Q[3]) * z + _ATAN_Q[4]
    m = 1.0 if big else 0.0
    s = 1.0
    if swap:
        m = 2.0 - m
        s = -1.0
    if np.copysign(1.0, x) < 0.0:             # x < 0 or x = -0
        m = 4.0 - m
        s = -s
    t = s * u
    khi = m * _PIO4_HI
    hi_sum = khi + t
    lo_sum = (khi - hi_sum) + t               # exact rounding error of khi + t (|t| < 0.66 < khi, or khi = 0)
    return np.copysign(hi_sum + (lo_sum + (t * (z * p / q) + m * _PIO4_LO)), y)


@njit(cache=True, nogil=True, error_model="numpy")
def _atan2_kernel(y, x, out):
    """out[k] = _atan2(y[k], x[k]) over 1-D arrays (for tests and checks)."""
    for k in range(y.shape[0]):
        out[k] = _atan2(y[k], x[k])


@njit(cache=True, nogil=True, inline="always")
def _triangle_terms(ax, ay, az, bx, by, bz, cx, cy, cz, la, lb, lc):
    """(numerator, denominator) of Van Oosterom & Strackee's tan(omega / 2) for the triangle
    of vectors a, b, c of lengths la, lb, lc; (0, 1) if degenerate, chosen without a branch."""
    det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
    den = la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (ax * cx + ay * cy + az * cz) * lb \
        + (bx * cx + by * cy + bz * cz) * la
    return (det if det != 0.0 else 0.0), (den if det != 0.0 else 1.0)


@njit(cache=True, nogil=True, inline="always")
def _pair_terms(p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z):
    """(Y, X) with GLI = -atan2(Y, X) / (2 pi) for segments p0->p1 and q0->q1, without branches.

    det and den take the same operations, in the same order, as in ``_triangle_solid_angle``. A triangle
    whose [a b c] is 0 becomes (0, 1).
    """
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
    return y1 * x2 + x1 * y2, x1 * x2 - y1 * y2


@njit(cache=True, nogil=True, error_model="numpy")
def _segment_matrix_kernel(pos_a, pos_b, start, end, out):
    # Frame by frame. B's segment end points are copied into contiguous arrays over j, so the j
    # loops vectorise (the scalar atan2 blocked that before). There are two passes: the pair terms
    # into (Y, X) buffers, then the atan2. Shorter dependency chains per pass let the core overlap more
    # pairs. No fastmath here: det and den round exactly as in the numpy version, which keeps
    # degenerate pairs at an exact 0. error_model="numpy" takes away the zero-division branch.
    ns = start.shape[0]
    q = np.empty((6, ns))
    q0x, q0y, q0z, q1x, q1y, q1z = q[0], q[1], q[2], q[3], q[4], q[5]
    ybuf = np.empty((ns, ns))
    xbuf = np.empty((ns, ns))
    for f in range(pos_a.shape[0]):
        for j in range(ns):
            for k in range(3):
                q[k, j] = pos_b[f, start[j], k]
                q[3 + k, j] = pos_b[f, end[j], k]
        for i in range(ns):
            p0x, p0y, p0z = pos_a[f, start[i], 0], pos_a[f, start[i], 1], pos_a[f, start[i], 2]
            p1x, p1y, p1z = pos_a[f, end[i], 0], pos_a[f, end[i], 1], pos_a[f, end[i], 2]
            yi, xi = ybuf[i], xbuf[i]
            for j in range(ns):
                yi[j], xi[j] = _pair_terms(p0x, p0y, p0z, p1x, p1y, p1z,
                                           q0x[j], q0y[j], q0z[j], q1x[j], q1y[j], q1z[j])
        for i in range(ns):
            o, yi, xi = out[f, i], ybuf[i], xbuf[i]
            for j in range(ns):
                o[j] = _atan2(yi[j], xi[j]) * _GLI_SCALE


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
