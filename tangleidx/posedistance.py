"""Joint-position distance between two-character frames: the baseline the paper argues against.

In: an opened :class:`~tangleidx.index.Index` (its clips' BVH files are read back, sha256
checked, by :func:`tangleidx.graph.load_clip_data`: the index stores no joint positions) or
joint arrays. Out: a :class:`PoseTable` (both characters' 44 joints per row, in body heights)
and exact top-k :class:`~tangleidx.search.Hit` lists by pose distance: the motion graph's
(:func:`tangleidx.graph.pose_distance_grid`, one-frame window: least-squares turn about the
vertical and shift on the floor of the root joints, then the mean 3-D joint distance).
Ranking: distance ascending, ties by row; ``similarity`` = max(0, 1 - distance), for display.
The details and the decisions: docs/RETRIEVAL.md ("The joint-position baseline").
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from . import body
from .errors import InputError
from .graph import load_clip_data, pose_distance_grid, rest_height
from .index import Index
from .search import Hit

__all__ = ["PoseTable", "load_pose_table", "pose_variants", "pose_distances", "joint_search", "query_pose",
           "file_pair_pose"]

N_POSE_JOINTS = 2 * body.N_JOINTS
QUERY_BATCH = 256          # query frames per distance block (the grid of one block stays small)


@dataclass
class PoseTable:
    """Joint positions of every indexed row: ``joints`` (N, 44, 3), A's 22 then B's
    (``body.JOINTS`` order), divided by the clip's body height (mean rest height of its two
    characters); ``height`` (n_clips,) those heights in file units."""

    joints: np.ndarray
    height: np.ndarray


def load_pose_table(index: Index, progress: Callable[[int, int], None] | None = None) -> PoseTable:
    """Read every clip of ``index`` back from its BVH files (sha256 checked) into a PoseTable.

    ``progress(done, total)`` is called after each clip. Raises InputError (one line) when a
    clip's file is missing or changed since the index was built.
    """
    n = index.n_frames
    joints = np.empty((n, N_POSE_JOINTS, 3))
    heights = np.empty(len(index.clips))
    for clip_id in range(len(index.clips)):
        data = load_clip_data(index, clip_id)
        h = float(np.mean(data.height))
        heights[clip_id] = h
        joints[data.rows] = data.joints / h
        if progress is not None:
            progress(clip_id + 1, len(index.clips))
    return PoseTable(joints=joints, height=heights)


def file_pair_pose(path_a: str | Path, path_b: str | Path, frame: int, skeleton_map=None) -> np.ndarray:
    """(44, 3) joints of frame ``frame`` of a pair of BVH files, in body heights (as in a PoseTable)."""
    from .skeleton import load_character

    chars = [load_character(Path(p), skeleton_map) for p in (path_a, path_b)]
    h = float(np.mean([rest_height(c) for c in chars]))
    return np.concatenate([c.positions[frame] for c in chars], axis=0) / h


def _mirror(joints: np.ndarray) -> np.ndarray:
    """Left-right mirror image of (..., 44, 3) pair joints (x -> -x, left <-> right per character)."""
    J = body.N_JOINTS
    idx = np.concatenate([body.MIRROR_JOINT, J + body.MIRROR_JOINT])
    out = joints[..., idx, :].copy()
    out[..., 0] *= -1.0
    return out


def _swap(joints: np.ndarray) -> np.ndarray:
    J = body.N_JOINTS
    return np.concatenate([joints[..., J:, :], joints[..., :J, :]], axis=-2)


def pose_variants(joints: np.ndarray, swap: bool = False, mirror: bool = False) -> list[np.ndarray]:
    """The query as given, then with A and B exchanged (``swap``), then mirrored (``mirror``),
    then both: 1, 2 or 4 arrays like ``joints`` (..., 44, 3)."""
    out = [np.asarray(joints, dtype=np.float64)]
    if swap:
        out.append(_swap(out[0]))
    if mirror:
        out += [_mirror(v) for v in list(out)]
    return out


def _check_joints(joints, what: str) -> np.ndarray:
    a = np.asarray(joints, dtype=np.float64)
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[1:] != (N_POSE_JOINTS, 3):
        raise InputError(f"{what} must be (F, {N_POSE_JOINTS}, 3) joint positions, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise InputError(f"{what} holds values that are not finite numbers")
    return a


def pose_distances(queries, table: np.ndarray, swap: bool = False, mirror: bool = False) -> np.ndarray:
    """(Q, N) pose distances between query frames (Q, 44, 3) or (44, 3) and ``table`` (N, 44, 3),
    both in body heights: the least over the query's variants (see :func:`pose_variants`)."""
    q = _check_joints(queries, "query joints")
    t = _check_joints(table, "table joints")
    out = np.full((len(q), len(t)), np.inf)
    if len(t) == 0:
        return out
    for q0 in range(0, len(q), QUERY_BATCH):
        block = q[q0:q0 + QUERY_BATCH]
        for v in pose_variants(block, swap, mirror):
            d, _, _ = pose_distance_grid(v, t, len(v), len(t), 1, 1.0)
            np.minimum(out[q0:q0 + len(v)], d, out=out[q0:q0 + len(v)])
    return out


def ranked(distance: np.ndarray, k: int, allowed: np.ndarray | None = None) -> np.ndarray:
    """Rows of the k smallest distances (ties by row ascending), among ``allowed`` (bool mask)."""
    rows = np.arange(len(distance)) if allowed is None else np.flatnonzero(allowed)
    d = distance[rows]
    if len(rows) > k:
        # Rows with a distance at most the k-th smallest: a superset of the top k, ties included.
        kth = np.partition(d, k - 1)[k - 1]
        keep = d <= kth
        rows, d = rows[keep], d[keep]
    return rows[np.lexsort((rows, d))][:k]


def joint_search(index: Index, poses: PoseTable, query_joints, k: int = 10, swap: bool = False,
                 mirror: bool = False, exclude_clip: str | int | None = None) -> list[Hit]:
    """The k indexed frames nearest to the query frame by pose distance, nearest first (exact).

    ``query_joints`` (44, 3) in body heights (a PoseTable row, or :func:`file_pair_pose`).
    """
    if int(k) != k or k < 1:
        raise InputError(f"k must be an integer >= 1, got {k}")
    d = pose_distances(query_joints, poses.joints, swap, mirror)[0]
    allowed = None
    if exclude_clip is not None:
        c = index.clip(exclude_clip) if isinstance(exclude_clip, str) else index.clips[int(exclude_clip)]
        allowed = np.ones(len(d), dtype=bool)
        allowed[c.first_row:c.first_row + c.n_indexed] = False
    rows = ranked(d, int(k), allowed)
    return hits_from_distances(index, rows, d[rows])


def hits_from_distances(index: Index, rows: np.ndarray, dist: np.ndarray) -> list[Hit]:
    seconds = index.frame_seconds
    return [Hit(row=int(r), clip=index.clips[int(index.frame_clip[r])].name, frame=int(index.frame_number[r]),
                time=float(seconds[r]), similarity=float(max(0.0, 1.0 - dd)), distance=float(dd))
            for r, dd in zip(rows, dist)]


def query_pose(index: Index, poses: PoseTable, query, skeleton_map=None) -> np.ndarray:
    """(44, 3) joints in body heights of a resolved REF (:class:`tangleidx.refs.Query`): the
    PoseTable's row for an indexed frame, else the REF's pair of files read now."""
    if query.row is not None:
        return poses.joints[query.row]
    from .refs import parse_ref

    parsed = parse_ref(query.label, clip_names=[c.name for c in index.clips])
    path_a, path_b = (Path(p).expanduser() for p in parsed.target)
    return file_pair_pose(path_a, path_b, query.frame, skeleton_map)
