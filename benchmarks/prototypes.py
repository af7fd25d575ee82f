"""Measured what-ifs for the descriptor's profile: changes the core could make, tried here.

In: joint positions (F, 22, 3) of A and B. Out: numbers that say how much a change would
save, each checked to give the same answer as the library:

* :func:`segment_matrix_one_atan2` -- the segment GLI matrix with ONE atan2 per segment pair
  instead of two: the quadrilateral's solid angle is 2 atan2(y1, x1) + 2 atan2(y2, x2) for its
  two triangles, and since |Omega| <= 2 pi (|GLI| <= 1/2 for two straight segments) the
  half-angle sum lies in [-pi, pi], so it is atan2(y1 x2 + y2 x1, x1 x2 - y1 y2) (angle
  addition). Same formula otherwise as ``tangleidx.gli._segment_matrix_kernel``.
* :func:`subtangle_redundancy` -- how often the same minimal subtangle (the same sub-chain of
  A's segments against the same sub-chain of B's) is found again in another path pair of the
  same frame: whether a block is a minimal subtangle depends only on the two sub-chains, not
  on the path pair they are read from, so a per-frame cache would do that work once.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from tangleidx import body

_INV_4PI = 1.0 / (4.0 * np.pi)


@njit(cache=True, nogil=True)
def _one_atan2_kernel(pos_a, pos_b, start, end, out):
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
                # triangle (r00, r01, r11): tan(w1/2) = y1 / x1; triangle (r00, r11, r10): y2 / x2
                y1 = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
                x1 = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (ax * cx + ay * cy + az * cz) * lb
                      + (bx * cx + by * cy + bz * cz) * la)
                y2 = ax * (cy * dz - cz * dy) - ay * (cx * dz - cz * dx) + az * (cx * dy - cy * dx)
                x2 = (la * lc * ld + (ax * cx + ay * cy + az * cz) * ld + (ax * dx + ay * dy + az * dz) * lc
                      + (cx * dx + cy * dy + cz * dz) * la)
                if y1 == 0.0:          # degenerate triangle: the library gives it 0
                    x1, y1 = 1.0, 0.0
                if y2 == 0.0:
                    x2, y2 = 1.0, 0.0
                out[f, i, j] = -2.0 * np.arctan2(y1 * x2 + y2 * x1, x1 * x2 - y1 * y2) * _INV_4PI


def segment_matrix_one_atan2(pos_a: np.ndarray, pos_b: np.ndarray) -> np.ndarray:
    """(F, 21, 21) segment GLI matrix, one atan2 per segment pair."""
    pos_a = np.ascontiguousarray(pos_a, dtype=np.float64)
    pos_b = np.ascontiguousarray(pos_b, dtype=np.float64)
    out = np.empty((len(pos_a), body.N_SEGMENTS, body.N_SEGMENTS))
    _one_atan2_kernel(pos_a, pos_b, body.SEGMENT_START, body.SEGMENT_END, out)
    return out


def one_atan2_gain(pos_a: np.ndarray, pos_b: np.ndarray, repeats: int = 3) -> dict:
    """Best-of-repeats seconds of the library's segment_matrix and of the one-atan2 version
    (interleaved), and their largest difference."""
    from tangleidx.gli import segment_matrix

    ref = segment_matrix(pos_a, pos_b)
    new = segment_matrix_one_atan2(pos_a, pos_b)
    best = {"library": float("inf"), "one atan2": float("inf")}
    for _ in range(repeats):
        for key, fn in (("library", segment_matrix), ("one atan2", segment_matrix_one_atan2)):
            t0 = time.perf_counter()
            fn(pos_a, pos_b)
            best[key] = min(best[key], time.perf_counter() - t0)
    return {**best, "max_abs_diff": float(np.abs(new - ref).max())}


def subtangle_redundancy(pos_a: np.ndarray, pos_b: np.ndarray) -> dict:
    """Minimal subtangles found over all path pairs per frame, and how many are distinct
    (sub-chain of A's segments, sub-chain of B's segments) pairs."""
    from reference import library_subtangles

    total = distinct = 0
    for f in range(len(pos_a)):
        seen = set()
        for pp, subs in library_subtangles(pos_a[f], pos_b[f]).items():
            a, b = divmod(pp, body.N_PATHS)
            for i0, i1, j0, j1, _ in subs:
                seen.add((frozenset(body.PATH_SEGMENT[a, int(i0):int(i1) + 1].tolist()),
                          frozenset(body.PATH_SEGMENT[b, int(j0):int(j1) + 1].tolist())))
                total += 1
        distinct += len(seen)
    return {"frames": len(pos_a), "per_frame": total / len(pos_a), "distinct_per_frame": distinct / len(pos_a),
            "redundancy": total / max(distinct, 1)}
