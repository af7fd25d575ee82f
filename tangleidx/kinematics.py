"""Forward kinematics of BVH skeletons, Euler angles <-> rotation matrices, and quaternions.

In: a :class:`~tangleidx.bvh_io.Skeleton` and its frame matrix ``(F, C)`` (degrees for
rotation channels, file units for position channels). Out: world joint positions
``(F, J, 3)`` in file units (End Sites included), local rotation matrices ``(F, J, 3, 3)``,
the inverse map from rotation matrices to the Euler angles of a channel order, and unit
quaternions (w, x, y, z) with their slerp, for blending rotations.

Conventions (the usual BVH ones):
- Rotations are active, right-handed, acting on column vectors: ``Rx(a) = [[1,0,0],
  [0,cos a,-sin a],[0,sin a,cos a]]`` and likewise for Y and Z.
- A joint's rotation channels are composed in file order: channels
  ``Zrotation Yrotation Xrotation`` give ``R = Rz(z) @ Ry(y) @ Rx(x)``.
- A joint's local translation is its OFFSET; position channels replace the matching
  component(s) of the OFFSET (for the root this is the usual "root position"; a non-root
  joint with position channels is translated by the channel values instead of its OFFSET;
  a component without a channel keeps its OFFSET value). The translation is expressed in
  the parent's frame and applied before the joint's rotation, wherever the position
  channels stand among the rotation channels.
- World transform: ``G_j = G_parent @ R_j`` and ``p_j = p_parent + G_parent @ t_j``.
Everything is float64. :func:`forward_kinematics` (the build's path) is one compiled loop
over frames and joints; :func:`global_transforms` is numpy, vectorised over frames with a
Python loop over joints, and the tests hold the two together (docs/PERFORMANCE.md compares them).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .bvh_io import Skeleton
from .errors import InputError

__all__ = ["forward_kinematics", "global_transforms", "local_rotations", "local_translations",
           "axis_rotation", "matrices_from_euler", "euler_from_matrices", "frames_from_local",
           "quaternions_from_matrices", "matrices_from_quaternions", "slerp", "slerp_rotations"]

_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _check_frames(skeleton: Skeleton, frames) -> np.ndarray:
    arr = np.asarray(frames, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != skeleton.n_channels:
        raise InputError(f"frames must have shape (F, {skeleton.n_channels}) for this skeleton, "
                         f"got {np.shape(frames)}")
    if not np.all(np.isfinite(arr)):
        raise InputError("frames contain NaN or infinite values")
    return arr


def _check_order(order: str) -> str:
    o = str(order).upper()
    if len(o) != 3 or sorted(o) != ["X", "Y", "Z"]:
        raise InputError(f"Euler order must be a permutation of XYZ, got {order!r}")
    return o


def axis_rotation(axis: str, degrees) -> np.ndarray:
    """Rotation matrices about one axis.

    Parameters
    ----------
    axis
        ``"X"``, ``"Y"`` or ``"Z"``.
    degrees
        array ``(...)`` of angles in degrees.

    Returns
    -------
    numpy.ndarray
        ``(..., 3, 3)`` float64 active right-handed rotation matrices.
    """
    a = np.radians(np.asarray(degrees, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    k = _AXIS[axis.upper()]
    i, j = (k + 1) % 3, (k + 2) % 3
    out = np.zeros(a.shape + (3, 3))
    out[..., k, k] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def matrices_from_euler(angles, order: str) -> np.ndarray:
    """Compose Euler angles into rotation matrices.

    Parameters
    ----------
    angles
        ``(..., 3)`` degrees, ``angles[..., k]`` about axis ``order[k]``.
    order
        a permutation of ``"XYZ"`` such as ``"ZYX"`` (the file's channel order).

    Returns
    -------
    numpy.ndarray
        ``(..., 3, 3)``: ``R_order[0](a0) @ R_order[1](a1) @ R_order[2](a2)``.
    """
    o = _check_order(order)
    ang = np.asarray(angles, dtype=np.float64)
    if ang.shape[-1:] != (3,):
        raise InputError(f"angles must have shape (..., 3), got {ang.shape}")
    out = axis_rotation(o[0], ang[..., 0])
    out = out @ axis_rotation(o[1], ang[..., 1])
    return out @ axis_rotation(o[2], ang[..., 2])


def euler_from_matrices(R, order: str) -> np.ndarray:
    """Euler angles of rotation matrices, the inverse of :func:`matrices_from_euler`.

    Parameters
    ----------
    R
        ``(..., 3, 3)`` rotation matrices.
    order
        a permutation of ``"XYZ"``; the result is in that (channel) order.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` degrees ``(a0, a1, a2)`` with ``R = R_o0(a0) @ R_o1(a1) @ R_o2(a2)``,
        ``a0, a2`` in (-180, 180] and ``a1`` in [-90, 90]. At gimbal lock (``|a1| = 90``)
        the split between ``a0`` and ``a2`` is arbitrary but the matrix is reproduced.

    Notes
    -----
    ``a0`` from the two entries of R that do not involve ``a2``, then ``a1, a2``
    from ``R_o0(-a0) @ R``, which is exactly ``R_o1(a1) @ R_o2(a2)`` (stable everywhere,
    including near gimbal lock).
    """
    o = _check_order(order)
    M = np.asarray(R, dtype=np.float64)
    if M.shape[-2:] != (3, 3):
        raise InputError(f"R must have shape (..., 3, 3), got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise InputError("R contains NaN or infinite values")
    i, j, k = (_AXIS[c] for c in o)
    e = 1.0 if (j - i) % 3 == 1 else -1.0  # +1 for the cyclic orders XYZ, YZX, ZXY
    a0 = np.arctan2(-e * M[..., j, k], M[..., k, k])
    N = axis_rotation(o[0], -np.degrees(a0)) @ M
    a1 = np.arctan2(e * N[..., i, k], N[..., k, k])
    a2 = np.arctan2(e * N[..., j, i], N[..., j, j])
    out = np.degrees(np.stack([a0, a1, a2], axis=-1))
    # atan2 returns [-pi, pi]; map -180 to 180 so the range is (-180, 180]
    out[..., 0] = np.where(out[..., 0] <= -180.0, out[..., 0] + 360.0, out[..., 0])
    out[..., 2] = np.where(out[..., 2] <= -180.0, out[..., 2] + 360.0, out[..., 2])
    return out


def _turn_right(M: np.ndarray, axis: str, degrees: np.ndarray) -> np.ndarray:
    """``M @ axis_rotation(axis, degrees)`` for ``M (F, 3, 3)``, touching only two columns."""
    a = np.radians(degrees)
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    k = _AXIS[axis]
    i, j = (k + 1) % 3, (k + 2) % 3
    out = M.copy()
    out[:, :, i] = c * M[:, :, i] + s * M[:, :, j]
    out[:, :, j] = c * M[:, :, j] - s * M[:, :, i]
    return out


def _joint_rotations(skeleton: Skeleton, fr: np.ndarray, base: np.ndarray, j: int) -> np.ndarray:
    """``base @ R_j`` with R_j the joint's rotation channels composed in file order."""
    start = skeleton.channel_start[j]
    out = base
    for c, name in enumerate(skeleton.channels[j]):
        if name.endswith("rotation"):
            out = _turn_right(out, name[0], fr[:, start + c])
    return out


def local_rotations(skeleton: Skeleton, frames) -> np.ndarray:
    """Local rotation matrices of every joint.

    Parameters
    ----------
    skeleton
        the joint tree.
    frames
        ``(F, C)`` channel values (degrees for rotations); ``(C,)`` means one frame.

    Returns
    -------
    numpy.ndarray
        ``(F, J, 3, 3)``: each joint's rotation channels composed in file order; identity
        for joints without rotation channels (End Sites).
    """
    fr = _check_frames(skeleton, frames)
    n = fr.shape[0]
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    out = np.empty((n, skeleton.n_joints, 3, 3))
    for j in range(skeleton.n_joints):
        out[:, j] = _joint_rotations(skeleton, fr, eye, j)
    return out


def local_translations(skeleton: Skeleton, frames) -> np.ndarray:
    """Local translation of every joint: ``(F, J, 3)`` file units.

    The OFFSET, with each component that has a position channel replaced by that channel.
    """
    fr = _check_frames(skeleton, frames)
    out = np.empty((fr.shape[0], skeleton.n_joints, 3))
    out[:] = skeleton.offsets
    for j, chans in enumerate(skeleton.channels):
        start = skeleton.channel_start[j]
        for c, name in enumerate(chans):
            if name.endswith("position"):
                out[:, j, _AXIS[name[0]]] = fr[:, start + c]
    return out


def global_transforms(skeleton: Skeleton, frames) -> tuple[np.ndarray, np.ndarray]:
    """World positions ``(F, J, 3)`` and world rotations ``(F, J, 3, 3)`` of every joint."""
    P, G = _world(skeleton, _check_frames(skeleton, frames), want_rotations=True)
    return P, G


def _world(skeleton: Skeleton, fr: np.ndarray, want_rotations: bool):
    """World positions (F, J, 3) and, if asked, rotations (F, J, 3, 3); per-joint arrays are
    kept contiguous while walking the tree (far faster than strided (F, J, ...) slices)."""
    n = fr.shape[0]
    start = skeleton.channel_start
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    Gs: list[np.ndarray | None] = []
    P = np.empty((skeleton.n_joints, n, 3))
    last_child = np.full(skeleton.n_joints, -1)
    np.maximum.at(last_child, skeleton.parents[1:], np.arange(1, skeleton.n_joints))
    for j, chans in enumerate(skeleton.channels):
        p = skeleton.parents[j]
        if j > 1 and not want_rotations:   # free rotations nobody below needs any more
            q = skeleton.parents[j - 1]
            if last_child[j - 1] < 0:
                Gs[j - 1] = None
            if q >= 0 and last_child[q] == j - 1:
                Gs[q] = None
        t = np.broadcast_to(skeleton.offsets[j], (n, 3))
        pos = [(c, _AXIS[name[0]]) for c, name in enumerate(chans) if name.endswith("position")]
        if pos:
            t = t.copy()
            for c, axis in pos:
                t[:, axis] = fr[:, start[j] + c]
        if p < 0:
            P[j] = t
            Gs.append(_joint_rotations(skeleton, fr, eye, j))
            continue
        Gp = Gs[p]
        if pos:
            P[j] = P[p] + np.einsum("fab,fb->fa", Gp, t)
        else:
            P[j] = P[p] + Gp @ skeleton.offsets[j]
        Gs.append(_joint_rotations(skeleton, fr, Gp, j))
    positions = np.ascontiguousarray(P.transpose(1, 0, 2))
    if not want_rotations:
        return positions, None
    return positions, np.stack(Gs, axis=1)


def _channel_tables(skeleton: Skeleton) -> tuple[np.ndarray, ...]:
    """Each joint's channels for the compiled loop, in file order, each (J, W), -1 = none:
    position channels (axis 0-2, frame column) and rotation channels (frame column, and the
    two axes other than the rotation's own, i.e. the columns of the world rotation it turns).
    W is the most channels of one kind on a joint (3 in a BVH file)."""
    width = max([1] + [sum(name.endswith(kind) for name in chans)
                       for chans in skeleton.channels for kind in ("position", "rotation")])
    shape = (skeleton.n_joints, width)
    pos_axis, pos_column = np.full(shape, -1, dtype=np.int64), np.zeros(shape, dtype=np.int64)
    rot_column, rot_i, rot_l = (np.full(shape, -1, dtype=np.int64), np.zeros(shape, dtype=np.int64),
                                np.zeros(shape, dtype=np.int64))
    for j, chans in enumerate(skeleton.channels):
        n_pos = n_rot = 0
        for c, name in enumerate(chans):
            axis, column = _AXIS[name[0]], skeleton.channel_start[j] + c
            if name.endswith("position"):
                pos_axis[j, n_pos], pos_column[j, n_pos] = axis, column
                n_pos += 1
            else:
                rot_column[j, n_rot], rot_i[j, n_rot], rot_l[j, n_rot] = column, (axis + 1) % 3, (axis + 2) % 3
                n_rot += 1
    return pos_axis, pos_column, rot_column, rot_i, rot_l


# sin and cos of angles in degrees, for the compiled kinematics. libm's sin and cos cannot be
# vectorised, and they were about half of forward kinematics' time; this loop has no
# branches and runs eight at a time (AVX-512). The reduction
# is exact: q = the nearest multiple of 90 degrees, r = d - 90 q, where 90 q is an exact double
# and the subtraction is exact (Sterbenz: 90 q and d are within a factor of 2 of each other)
# for any |d| up to ~2^53 degrees; so multiples of 90 degrees give exactly 0 and +-1. On
# |r| <= pi/4 the Taylor series through x^17 (sin) and x^18 (cos) leave truncation errors
# below 1e-19, far under float64 rounding; the results are within float64 rounding of numpy's
# (a test checks both). Angles beyond _TRIG_LIMIT (never met in a capture) are first reduced
# modulo 360 by np.fmod, which is exact.
_TRIG_LIMIT = 2.0 ** 31    # degrees

_SIN_TAYLOR = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(9))   # x, x^3, ..., x^17
_COS_TAYLOR = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(10))      # 1, x^2, ..., x^18


@njit(cache=True, nogil=True, inline="always")
def _sin_cos_degrees(values, n, sines, cosines):
    """sines[i], cosines[i] = sin, cos of values[i] degrees for i < n (|values| <= _TRIG_LIMIT).
    No branches, so the loop vectorises."""
    s1, s3, s5, s7, s9, s11, s13, s15, s17 = _SIN_TAYLOR
    c0, c2, c4, c6, c8, c10, c12, c14, c16, c18 = _COS_TAYLOR
    for i in range(n):
        d = values[i]
        q = np.floor(d * (1.0 / 90.0) + 0.5)
        x = (d - q * 90.0) * (np.pi / 180.0)
        z = x * x
        s = x * (s1 + z * (s3 + z * (s5 + z * (s7 + z * (s9 + z * (s11 + z * (s13 + z * (s15 + z * s17))))))))
        c = c0 + z * (c2 + z * (c4 + z * (c6 + z * (c8 + z * (c10 + z * (c12 + z * (c14 + z * (c16 + z * c18))))))))
        quadrant = q - 4.0 * np.floor(q * 0.25)          # 0, 1, 2 or 3 quarter turns
        odd = (quadrant == 1.0) | (quadrant == 3.0)
        sin_q = c if odd else s
        cos_q = s if odd else c
        sines[i] = -sin_q if quadrant >= 2.0 else sin_q
        cosines[i] = -cos_q if (quadrant == 1.0) | (quadrant == 2.0) else cos_q


@njit(cache=True, nogil=True)
def _positions_kernel(fr, parents, offsets, pos_axis, pos_column, rot_column, rot_i, rot_l, out):
    """World positions ``out`` (F, J, 3) of every joint: the same arithmetic as :func:`_world`
    (translation in the parent's frame, then each rotation channel turns two columns of the
    world rotation), one frame at a time; each frame's sines and cosines first, all at once.
    The channel tables come from :func:`_channel_tables`."""
    n_joints = parents.shape[0]
    n_channels = fr.shape[1]
    G = np.zeros((n_joints, 3, 3))
    sines = np.zeros(n_channels)
    cosines = np.zeros(n_channels)
    for f in range(fr.shape[0]):
        _sin_cos_degrees(fr[f], n_channels, sines, cosines)   # position channels too: cheaper than picking
        for j in range(n_joints):
            t0, t1, t2 = offsets[j, 0], offsets[j, 1], offsets[j, 2]
            for c in range(pos_axis.shape[1]):
                axis = pos_axis[j, c]
                if axis == 0:
                    t0 = fr[f, pos_column[j, c]]
                elif axis == 1:
                    t1 = fr[f, pos_column[j, c]]
                elif axis == 2:
                    t2 = fr[f, pos_column[j, c]]
            p = parents[j]
            if p < 0:
                out[f, j, 0], out[f, j, 1], out[f, j, 2] = t0, t1, t2
                for a in range(3):
                    for b in range(3):
                        G[j, a, b] = 1.0 if a == b else 0.0
            else:
                for a in range(3):
                    out[f, j, a] = out[f, p, a] + (G[p, a, 0] * t0 + G[p, a, 1] * t1 + G[p, a, 2] * t2)
                    for b in range(3):
                        G[j, a, b] = G[p, a, b]
            for c in range(rot_column.shape[1]):
                column = rot_column[j, c]
                if column < 0:
                    break
                cs, sn = cosines[column], sines[column]
                i, l = rot_i[j, c], rot_l[j, c]
                for a in range(3):
                    gi, gl = G[j, a, i], G[j, a, l]
                    G[j, a, i] = cs * gi + sn * gl
                    G[j, a, l] = cs * gl - sn * gi


def forward_kinematics(skeleton: Skeleton, frames) -> np.ndarray:
    """World positions of every joint (End Sites included).

    Parameters
    ----------
    skeleton
        the joint tree.
    frames
        ``(F, C)`` channel values; ``(C,)`` means one frame.

    Returns
    -------
    numpy.ndarray
        ``(F, J, 3)`` float64, file units, in ``skeleton.names`` order.

    Raises
    ------
    InputError
        ``frames`` has the wrong shape or non-finite values.
    """
    fr = _check_frames(skeleton, frames)
    tables = _channel_tables(skeleton)
    if fr.size and max(-fr.min(), fr.max()) > _TRIG_LIMIT:     # (min and max make no temporaries)
        rotation = tables[2][tables[2] >= 0]
        fr = fr.copy()
        fr[:, rotation] = np.fmod(fr[:, rotation], 360.0)
    out = np.empty((fr.shape[0], skeleton.n_joints, 3))
    _positions_kernel(np.ascontiguousarray(fr), skeleton.parents.astype(np.int64),
                      np.ascontiguousarray(skeleton.offsets, dtype=np.float64), *tables, out)
    return out


def frames_from_local(skeleton: Skeleton, rotations, translations=None) -> np.ndarray:
    """Channel values that reproduce given local rotations (and translations).

    Parameters
    ----------
    skeleton
        the joint tree.
    rotations
        ``(F, J, 3, 3)`` local rotation matrices; joints whose channels hold no
        rotation ignore theirs.
    translations
        ``(F, J, 3)`` local translations used for the position channels, or
        ``None`` for the OFFSETs.

    Returns
    -------
    numpy.ndarray
        ``(F, C)`` frames such that ``local_rotations(skeleton, frames)`` equals
        ``rotations`` for every joint with three rotation channels.

    Raises
    ------
    InputError
        shapes disagree, or a joint has one or two rotation channels (its
        rotation cannot in general be written in them).
    """
    R = np.asarray(rotations, dtype=np.float64)
    if R.ndim != 4 or R.shape[1:] != (skeleton.n_joints, 3, 3):
        raise InputError(f"rotations must have shape (F, {skeleton.n_joints}, 3, 3), got {R.shape}")
    n = R.shape[0]
    if translations is None:
        T = np.broadcast_to(skeleton.offsets, (n, skeleton.n_joints, 3))
    else:
        T = np.asarray(translations, dtype=np.float64)
        if T.shape != (n, skeleton.n_joints, 3):
            raise InputError(f"translations must have shape ({n}, {skeleton.n_joints}, 3), "
                             f"got {T.shape}")
    out = np.zeros((n, skeleton.n_channels))
    for j, chans in enumerate(skeleton.channels):
        start = skeleton.channel_start[j]
        rot = [(c, name[0]) for c, name in enumerate(chans) if name.endswith("rotation")]
        if rot and len(rot) != 3:
            raise InputError(f"joint {skeleton.names[j]!r} has {len(rot)} rotation channels; "
                             "frames_from_local needs 0 or 3")
        if rot:
            ang = euler_from_matrices(R[:, j], "".join(a for _, a in rot))
            for k, (c, _) in enumerate(rot):
                out[:, start + c] = ang[:, k]
        for c, name in enumerate(chans):
            if name.endswith("position"):
                out[:, start + c] = T[:, j, _AXIS[name[0]]]
    return out


# ----------------------------------------------------------------------------------------
# Quaternions (w, x, y, z)
# ----------------------------------------------------------------------------------------

def quaternions_from_matrices(R: np.ndarray) -> np.ndarray:
    """Unit quaternions of rotation matrices.

    Parameters
    ----------
    R : numpy.ndarray
        Rotation matrices (..., 3, 3).

    Returns
    -------
    numpy.ndarray
        float64 (..., 4), (w, x, y, z), unit length.

    Notes
    -----
    Shepperd's method: the largest of 1 + trace, 1 + 2 R_kk - trace picks a well-conditioned
    formula per matrix.
    """
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([1 + tr, 1 + 2 * m00 - tr, 1 + 2 * m11 - tr, 1 + 2 * m22 - tr], axis=-1)
    k = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], axis=-1)[..., 0], 1e-300))
    zy, yz = R[..., 2, 1], R[..., 1, 2]
    xz, zx = R[..., 0, 2], R[..., 2, 0]
    yx, xy = R[..., 1, 0], R[..., 0, 1]
    q = np.empty(R.shape[:-2] + (4,))
    options = [
        np.stack([s * s, zy - yz, xz - zx, yx - xy], axis=-1),
        np.stack([zy - yz, s * s, xy + yx, xz + zx], axis=-1),
        np.stack([xz - zx, xy + yx, s * s, yz + zy], axis=-1),
        np.stack([yx - xy, xz + zx, yz + zy, s * s], axis=-1),
    ]
    for c in range(4):
        sel = k == c
        q[sel] = options[c][sel] / (2 * s[sel][..., None])
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def matrices_from_quaternions(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of quaternions.

    Parameters
    ----------
    q : numpy.ndarray
        Quaternions (..., 4), (w, x, y, z); normalised first.

    Returns
    -------
    numpy.ndarray
        float64 (..., 3, 3).
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 2, 1] = 2 * (y * z + w * x)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions along the shorter arc.

    Parameters
    ----------
    q0, q1 : numpy.ndarray
        Unit quaternions (..., 4), (w, x, y, z).
    w : numpy.ndarray or float
        Weight (...) on ``q1``: 0 gives ``q0``, 1 gives ``q1`` (up to sign).

    Returns
    -------
    numpy.ndarray
        float64 (..., 4), unit length; normalised linear interpolation where the two
        (nearly) coincide.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.clip(np.abs(d), 0.0, 1.0)
    theta = np.arccos(d)
    s = np.sin(theta)
    small = s < 1e-9
    safe = np.where(small, 1.0, s)
    a = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / safe)
    b = np.where(small, w, np.sin(w * theta) / safe)
    q = a * q0 + b * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def slerp_rotations(R0: np.ndarray, R1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical blend of rotation matrices, through their quaternions.

    Parameters
    ----------
    R0, R1 : numpy.ndarray
        Rotation matrices (..., 3, 3).
    w : numpy.ndarray or float
        Weight (...) on ``R1``.

    Returns
    -------
    numpy.ndarray
        float64 (..., 3, 3): :func:`slerp` of the two rotations' quaternions.
    """
    return matrices_from_quaternions(slerp(quaternions_from_matrices(R0), quaternions_from_matrices(R1), w))
