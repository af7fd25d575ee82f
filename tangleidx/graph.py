"""Motion graph of two-character clips: transitions where both the topology and the poses match.

In: an opened :class:`~tangleidx.index.Index` (its clips table, per-frame masses and
TangleLists) and the clips' BVH files, reloaded from the paths in the clips table (their
sha256 must still match). Out: a :class:`MotionGraph` (nodes = clip + frame range, edges =
clip continuations and transitions), written as node-link JSON and GraphML by
:func:`write_graph`, read back by :func:`read_graph`. The choices: docs/MOTION_GRAPH.md; the
steps: docs/MODULES.md ("graph"). Frame numbers are 0-based file frames; lengths and
translations are in the files' units.
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from . import body
from .distance import check_similarity, graded_table, measure_constants, similarities, similarity_bound
from .errors import InputError
from .fsutil import replaced_atomically
from .index import ClipRecord, Index
from .placement import ALIGN_INDEX, ALIGN_JOINTS, best_turn, horizontal  # noqa: F401 (ALIGN_JOINTS)
from .tanglelist import total_from_elements

__all__ = ["GraphParams", "ClipData", "Transition", "MotionGraph", "GRAPH_FORMAT",
           "DEFAULT_MIN_SIMILARITY", "DEFAULT_MAX_POSE_DISTANCE", "DEFAULT_MIN_CLIP_GAP",
           "DEFAULT_WINDOW", "load_clip_data", "hierarchy_key", "window_frames",
           "pose_distance_grid", "local_minima", "mass_bound_grid", "pair_bound", "find_transitions",
           "strongly_connected_components", "build_graph", "node_link_data", "graphml_text",
           "write_graph", "read_graph", "graphml_path_for", "graph_paths"]

GRAPH_FORMAT = 1                     # "tangleidx_motion_graph" in the JSON's graph attributes
DEFAULT_MIN_SIMILARITY = 0.8
DEFAULT_MAX_POSE_DISTANCE = 0.06
DEFAULT_MIN_CLIP_GAP = 15            # frames (0.5 s at 30 fps)
DEFAULT_WINDOW = 0.3                 # seconds
UP_COSINE = 0.8                      # the rest pose's pelvis -> head must point this much along +Y
BLOCK_ELEMENTS = 1 << 21             # temporaries of the blocked grids stay near this size


@dataclass(frozen=True)
class GraphParams:
    """Thresholds of a motion graph.

    min_similarity : TangleList similarity every pair of frames of a transition's window (both
        clips' frames together) must reach.
    max_pose_distance : the largest pose distance of a transition, in body heights.
    min_clip_gap : frames a transition within one clip must jump (|i - j| >= it), >= 1.
    window : seconds blended at a transition (L = max(1, round(window / frame_time)) frames).
    similarity : the TangleList similarity, ``"graded"`` or ``"paper"`` (:func:`tangleidx.distance.similarities`).
    """

    min_similarity: float = DEFAULT_MIN_SIMILARITY
    max_pose_distance: float = DEFAULT_MAX_POSE_DISTANCE
    min_clip_gap: int = DEFAULT_MIN_CLIP_GAP
    window: float = DEFAULT_WINDOW
    similarity: str = "graded"

    def __post_init__(self) -> None:
        check_similarity(self.similarity)
        if not (np.isfinite(self.min_similarity) and 0.0 <= self.min_similarity <= 1.0):
            raise InputError(f"min_similarity must lie in [0, 1], got {self.min_similarity}")
        if not (np.isfinite(self.max_pose_distance) and self.max_pose_distance >= 0):
            raise InputError(f"max_pose_distance must be a number >= 0, got {self.max_pose_distance}")
        if int(self.min_clip_gap) != self.min_clip_gap or self.min_clip_gap < 1:
            raise InputError(f"min_clip_gap must be an integer >= 1, got {self.min_clip_gap}")
        if not (np.isfinite(self.window) and self.window > 0):
            raise InputError(f"window must be a positive number of seconds, got {self.window}")


@dataclass
class ClipData:
    """One clip's frames as the graph needs them.

    ``rows`` (n,) index rows; ``frames`` (n,) their file frames; ``joints`` (n, 44, 3)
    canonical joint positions, A's 22 (body.JOINTS order) then B's, file units; ``height``
    (2,) rest heights of A and B, file units; ``key`` the hierarchy group key.
    """

    clip_id: int
    record: ClipRecord
    rows: np.ndarray
    frames: np.ndarray
    joints: np.ndarray
    height: np.ndarray
    key: tuple


@dataclass(frozen=True)
class Transition:
    """(src clip, file frame i) -> (dst clip, file frame j): play src to i - 1, blend, play dst.

    ``rotation`` is the turn about +Y (radians) and ``tx``, ``tz`` the horizontal translation
    (file units) that map the dst clip's coordinates onto the src clip's (x' = cos a x +
    sin a z + tx, z' = -sin a x + cos a z + tz). ``pose_distance`` in body heights;
    ``similarity`` the TangleList similarity of the pair (i, j), ``window_similarity`` the
    least over all pairs of the window's frames (both clips').
    """

    src: int
    src_frame: int
    dst: int
    dst_frame: int
    pose_distance: float
    similarity: float
    window_similarity: float
    rotation: float
    tx: float
    tz: float


@dataclass
class MotionGraph:
    """A motion graph (the kept strongly connected component).

    ``nodes``: list of dicts {id, clip, start, end, frames}; ``edges``: list of dicts {source,
    target, kind ("continuation" | "transition"), and for transitions src_frame, dst_frame,
    pose_distance, similarity, window_similarity, rotation, tx, tz}; ``clips``: the source clips
    of the nodes {name, file_a, file_b, sha256_a, sha256_b, frame_time, n_frames};
    ``params``: :class:`GraphParams`; ``stats``: the statistics (see :func:`build_graph`);
    ``index``: the index path and its clip count.
    """

    nodes: list[dict[str, Any]]
    edges: list[dict[str, Any]]
    clips: list[dict[str, Any]]
    params: GraphParams
    stats: dict[str, Any]
    index: dict[str, Any] = field(default_factory=dict)

    def out_edges(self) -> list[list[dict[str, Any]]]:
        """Per node id, its out-edges sorted by (target, kind)."""
        out: list[list[dict[str, Any]]] = [[] for _ in self.nodes]
        for e in self.edges:
            out[e["source"]].append(e)
        for lst in out:
            lst.sort(key=lambda e: (e["target"], e["kind"]))
        return out

    def clip(self, name: str) -> dict[str, Any]:
        for c in self.clips:
            if c["name"] == name:
                return c
        raise InputError(f"the graph has no clip {name!r}")


# ----------------------------------------------------------------------------------------
# Clip data
# ----------------------------------------------------------------------------------------

def hierarchy_key(skeleton) -> tuple:
    """What must agree between clips for one skeleton to play them all: joint names, parents,
    channels and End Sites (not the bone lengths)."""
    return (tuple(skeleton.names), tuple(int(p) for p in skeleton.parents),
            tuple(tuple(c) for c in skeleton.channels), tuple(bool(e) for e in skeleton.end_site))


def _rest_height(character) -> float:
    """Head end above the lowest foot joint in the rest pose (file units); InputError unless
    the rest pose stands along +Y."""
    sk = character.motion.skeleton
    rest = sk.rest_positions()[[sk.index(character.mapping[j]) for j in body.JOINTS]]
    J = body.JOINT_INDEX
    up = rest[J["head_end"]] - rest[J["pelvis"]]
    norm = float(np.linalg.norm(up))
    if norm == 0 or up[1] < UP_COSINE * norm:
        raise InputError("the rest pose does not stand along +Y (the BVH up axis); the motion graph "
                         "aligns headings by turns about Y", character.path)
    feet = [J[j] for j in ("l_ankle", "l_foot_end", "r_ankle", "r_foot_end")]
    return float(rest[J["head_end"], 1] - rest[feet, 1].min())


def load_clip_data(index: Index, clip_id: int) -> ClipData:
    """Reload clip ``clip_id``'s two BVH files and take its indexed frames (see :class:`ClipData`).

    Raises InputError (one line) when a file is gone or changed since the index was built.
    """
    from .sources import read_clip

    rec = index.clips[clip_id]
    rows = np.arange(rec.first_row, rec.first_row + rec.n_indexed, dtype=np.int64)
    frames = index.frame_number[rows].astype(np.int64)
    chars, keys, heights = [], [], []
    for ch in read_clip(rec):
        chars.append(ch.positions[frames])
        keys.append(hierarchy_key(ch.motion.skeleton))
        heights.append(_rest_height(ch))
    key = (keys[0], keys[1], round(float(rec.frame_time), 9))
    return ClipData(clip_id, rec, rows, frames, np.concatenate(chars, axis=1), np.array(heights), key)


def window_frames(params: GraphParams, frame_time: float) -> int:
    """L, the frames blended at a transition."""
    return max(1, int(round(params.window / frame_time)))


def _window_rows(L: int, stride: int) -> int:
    """Indexed rows inside a window of L file frames that starts on an indexed frame."""
    return (L - 1) // stride + 1


def _valid_starts(data: ClipData, L: int) -> int:
    """Number of rows r (0..k-1) whose window of L frames fits in the clip."""
    ok = data.frames + L - 1 <= data.record.n_frames - 1
    return int(ok.sum())


# ----------------------------------------------------------------------------------------
# Grids over the window starts of two clips
# ----------------------------------------------------------------------------------------

def _windowed(x: np.ndarray, w: int, n: int) -> np.ndarray:
    """Sum over m = 0..w-1 of x[r + m] for r = 0..n-1 (x along axis 0)."""
    c = np.concatenate([np.zeros((1,) + x.shape[1:], dtype=x.dtype), np.cumsum(x, axis=0)])
    return c[w:w + n] - c[:n]


def _block(n_cols: int, per_pair: int) -> int:
    return max(1, BLOCK_ELEMENTS // max(1, n_cols * per_pair))


def mass_bound_grid(mass_p: np.ndarray, total_p: np.ndarray, mass_q: np.ndarray, total_q: np.ndarray,
                    n_i: int, n_j: int, w: int, offset: float = 0.0, pose_weight: float = 0.0) -> np.ndarray:
    """Upper bound on the least TangleList similarity over each window.

    mass_* (rows, 100) float32 per-path-pair masses, total_* (rows,) their sums. Returns
    (n_i, n_j): for window starts (i, j), min over m < w of the bound
    :func:`tangleidx.distance.similarity_bound` at rows (i + m, j + m) from LB = sum |m_p - m_q|
    (``offset`` and ``pose_weight`` those of the measure, :func:`~tangleidx.distance.measure_constants`).
    """
    out = np.empty((n_i, n_j))
    rows_q = n_j + w - 1
    mq = mass_q[:rows_q].astype(np.float32)
    tq = total_q[:rows_q]
    step = _block(rows_q, body.N_PATH_PAIRS)
    for i0 in range(0, n_i, step):
        i1 = min(n_i, i0 + step)
        mp = mass_p[i0:i1 + w - 1].astype(np.float32)
        lb = np.abs(mp[:, None, :] - mq[None, :, :]).sum(axis=2, dtype=np.float64)
        tot = total_p[i0:i1 + w - 1][:, None] + tq[None, :]
        s = similarity_bound(lb, tot, offset, pose_weight)
        best = s[0:i1 - i0, 0:n_j].copy()
        for m in range(1, w):
            np.minimum(best, s[m:m + i1 - i0, m:m + n_j], out=best)
        out[i0:i1] = best
    return out


_horizontal = horizontal                 # w = z + i x (tangleidx.placement)
_ALIGN = ALIGN_INDEX


def pose_distance_grid(joints_p: np.ndarray, joints_q: np.ndarray, n_i: int, n_j: int, w: int,
                       height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose distance of every pair of windows, and the alignment that gave it.

    joints_* (rows, 44, 3) both characters' canonical joints; windows start at rows 0..n_i-1
    of p and 0..n_j-1 of q and span w rows. Returns (D (n_i, n_j) in body heights, rot
    (n_i, n_j) complex e^(i a), shift (n_i, n_j) complex tz + i tx): q's window turned by a
    about +Y and shifted best fits p's root frames (pelvis and hips of A and B over the
    window, least squares), and D is then the mean 3-D joint distance over the window and
    the 44 joints, divided by ``height``.
    """
    X = _horizontal(joints_p[:, _ALIGN])            # (rows_p, 6)
    Y = _horizontal(joints_q[:, _ALIGN])
    n_pts = w * len(_ALIGN)
    xbar = _windowed(X, w, n_i).sum(axis=1) / n_pts                 # (n_i,)
    ybar = _windowed(Y, w, n_j).sum(axis=1) / n_pts
    cross = np.zeros((n_i, n_j), dtype=np.complex128)
    for m in range(w):
        cross += X[m:m + n_i] @ np.conj(Y[m:m + n_j]).T
    cross -= n_pts * xbar[:, None] * np.conj(ybar)[None, :]
    rot, shift = best_turn(cross, xbar[:, None], ybar[None, :])

    Pw, Py = _horizontal(joints_p), joints_p[..., 1]
    Qw, Qy = _horizontal(joints_q), joints_q[..., 1]
    nj = joints_p.shape[1]
    D = np.zeros((n_i, n_j))
    step = _block(n_j, nj * 4)
    for i0 in range(0, n_i, step):
        i1 = min(n_i, i0 + step)
        r = rot[i0:i1, :, None]
        t = shift[i0:i1, :, None]
        acc = np.zeros((i1 - i0, n_j))
        for m in range(w):
            dh = Pw[i0 + m:i1 + m, None, :] - (r * Qw[None, m:m + n_j, :] + t)
            dv = Py[i0 + m:i1 + m, None, :] - Qy[None, m:m + n_j, :]
            acc += np.sqrt(dh.real ** 2 + dh.imag ** 2 + dv ** 2).sum(axis=2)
        D[i0:i1] = acc
    D /= w * nj * height
    return D, rot, shift


def local_minima(D: np.ndarray) -> np.ndarray:
    """Boolean mask of the local minima of a 2-D grid (8 neighbours).

    A cell is a minimum when it is <= all its neighbours and < those before it in row-major
    order (so a plateau yields its first cell); cells outside the grid do not count; NaN never.
    """
    n, m = D.shape
    P = np.full((n + 2, m + 2), np.inf)
    P[1:-1, 1:-1] = np.where(np.isnan(D), np.inf, D)
    c = P[1:-1, 1:-1]
    ok = np.isfinite(c)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di == 0 and dj == 0:
                continue
            nb = P[1 + di:n + 1 + di, 1 + dj:m + 1 + dj]
            before = di < 0 or (di == 0 and dj < 0)
            ok &= (c < nb) if before else (c <= nb)
    return ok


# ----------------------------------------------------------------------------------------
# Transitions
# ----------------------------------------------------------------------------------------

def _similarity_by_source(table, src_rows: np.ndarray, dst_rows: np.ndarray, similarity: str = "paper") -> np.ndarray:
    """TangleList similarity of each row pair (no swap, no mirror), one vectorised comparison
    per distinct source row."""
    out = np.empty(len(src_rows))
    order = np.argsort(src_rows, kind="stable")
    uniq, starts = np.unique(src_rows[order], return_index=True)
    bounds = np.append(starts, len(order))
    for k, r in enumerate(uniq):
        sel = order[bounds[k]:bounds[k + 1]]
        out[sel] = similarities(table.take([int(r)]), table, rows=dst_rows[sel], similarity=similarity)[0]
    return out


def pair_bound(mass: np.ndarray, total: np.ndarray, a: np.ndarray, b: np.ndarray, offset: float = 0.0,
               pose_weight: float = 0.0) -> np.ndarray:
    """Upper bound on the TangleList similarity of rows a[k], b[k] from their mass vectors
    (:func:`tangleidx.distance.similarity_bound`)."""
    out = np.empty(len(a))
    step = _block(1, body.N_PATH_PAIRS)
    for k0 in range(0, len(a), step):
        ra, rb = a[k0:k0 + step], b[k0:k0 + step]
        lb = np.abs(mass[ra].astype(np.float32) - mass[rb].astype(np.float32)).sum(axis=1, dtype=np.float64)
        out[k0:k0 + step] = similarity_bound(lb, total[ra] + total[rb], offset, pose_weight)
    return out


def _stable_window_similarity(table, mass, total, rows: np.ndarray, S: float,
                              counters: dict[str, int], similarity: str = "paper") -> list[tuple[float, float]]:
    """For candidates with window rows (C, 2w) (source rows, then destination rows): (the
    similarity of the first pair, the least similarity over all pairs of the 2w frames), the
    latter -inf where the mass bound already rules a pair below S (no exact comparison then).
    Adds the distinct frame pairs bounded and compared exactly to counters ``window_pairs`` and
    ``exact_pairs``."""
    C, width = rows.shape
    w = width // 2
    ia, ib = np.triu_indices(width, 1)
    lo = np.minimum(rows[:, ia], rows[:, ib]).reshape(-1)
    hi = np.maximum(rows[:, ia], rows[:, ib]).reshape(-1)
    n = int(max(rows.max() + 1, 1))
    uniq, inv = np.unique(lo * n + hi, return_inverse=True)
    ua, ub = np.divmod(uniq, n)
    inv = inv.reshape(C, -1)
    ok = (pair_bound(mass, total, ua, ub, *measure_constants(similarity))[inv] >= S).all(axis=1)
    exact = np.full(len(uniq), -np.inf)
    need = np.unique(inv[ok])
    counters["window_pairs"] += len(uniq)
    counters["exact_pairs"] += len(need)
    if len(need):
        exact[need] = _similarity_by_source(table, ua[need], ub[need], similarity)
    first = int(np.flatnonzero((ia == 0) & (ib == w))[0])      # pair (source row i, destination row j)
    s = exact[inv]
    out = []
    for c in range(C):
        out.append((float(s[c, first]), float(s[c].min()) if ok[c] else -np.inf))
    return out


def find_transitions(index: Index, clips: Sequence[ClipData], params: GraphParams,
                     counters: dict[str, int] | None = None,
                     progress: Callable[[int, int], None] | None = None) -> list[Transition]:
    """Every transition between (and within) the clips of each hierarchy group.

    ``counters`` (if given) accumulates how many directed window pairs each stage kept:
    ``grid`` (all, less those too close within a clip), ``bound`` (of those, the same-offset
    mass bound >= S), ``minima`` (of those, local minima of D), ``pose`` (of those, D <= max
    and a frame before the source window: the candidates), ``exact`` (the transitions: bound
    and exact similarity >= S between all the window's frames); ``clip_pairs`` /
    ``clip_pairs_pruned`` (clip pairs compared / skipped because no window passed the bound);
    ``window_pairs`` / ``exact_pairs`` (distinct frame pairs inside the candidates' windows /
    of those, compared exactly after the mass bound).
    Transitions are sorted by (src, src_frame, dst, dst_frame).
    """
    counters = counters if counters is not None else {}
    for k in ("clip_pairs", "clip_pairs_pruned", "grid", "bound", "minima", "pose", "window_pairs",
              "exact_pairs", "exact"):
        counters.setdefault(k, 0)
    offset, pose_weight = measure_constants(params.similarity)
    if params.similarity == "paper":
        table, total = index.table, index.total_mass
    else:
        table = graded_table(index.table)
        total = total_from_elements(table.offsets, table.gli)
    mass = table.mass
    stride = int(index.params.stride)
    S, Dmax, gap = params.min_similarity, params.max_pose_distance, int(params.min_clip_gap)
    groups: dict[tuple, list[ClipData]] = defaultdict(list)
    for c in clips:
        groups[c.key].append(c)
    pairs = []
    for members in groups.values():
        members = sorted(members, key=lambda c: c.clip_id)
        for a in range(len(members)):
            for b in range(a, len(members)):
                pairs.append((members[a], members[b]))
    found: list[Transition] = []
    cand_rows: dict[int, list[np.ndarray]] = defaultdict(list)
    cand_meta: dict[int, list[tuple]] = defaultdict(list)
    for done, (p, q) in enumerate(pairs):
        if progress is not None:
            progress(done, len(pairs))
        L = window_frames(params, p.record.frame_time)
        w = _window_rows(L, stride)
        n_i, n_j = _valid_starts(p, L), _valid_starts(q, L)
        if n_i == 0 or n_j == 0:
            continue
        counters["clip_pairs"] += 1
        same = p.clip_id == q.clip_id
        fi, fj = p.frames[:n_i], q.frames[:n_j]
        allowed = np.ones((n_i, n_j), dtype=bool)
        if same:
            allowed = np.abs(fi[:, None] - fj[None, :]) >= gap
        counters["grid"] += int(allowed.sum()) * (1 if same else 2)
        ub = mass_bound_grid(mass[p.rows], total[p.rows], mass[q.rows], total[q.rows], n_i, n_j, w, offset,
                             pose_weight)
        passes = allowed & (ub >= S)
        counters["bound"] += int(passes.sum()) * (1 if same else 2)
        if not passes.any():
            counters["clip_pairs_pruned"] += 1
            continue
        height = float(np.mean(np.concatenate([p.height, q.height])))
        D, rot, shift = pose_distance_grid(p.joints, q.joints, n_i, n_j, w, height)
        minima = local_minima(D)
        counters["minima"] += int((minima & passes).sum()) * (1 if same else 2)
        keep = minima & passes & (D <= Dmax)
        ii, jj = np.nonzero(keep)
        # both directions: p:i -> q:j (needs i >= 1) and, across clips, q:j -> p:i (needs j >= 1)
        directions = [(p, q, ii, jj, rot[ii, jj], shift[ii, jj], fi[ii] >= 1)]
        if not same:
            inv = np.conj(rot[ii, jj])
            directions.append((q, p, jj, ii, inv, -inv * shift[ii, jj], fj[jj] >= 1))
        for src, dst, si, di, r, t, ok in directions:
            si, di, r, t, d = si[ok], di[ok], r[ok], t[ok], D[ii, jj][ok]
            counters["pose"] += len(si)
            for k in range(len(si)):
                cand_meta[w].append((src, int(si[k]), dst, int(di[k]), float(d[k]), complex(r[k]), complex(t[k])))
            m = np.arange(w)
            cand_rows[w].append(np.concatenate([src.rows[si][:, None] + m, dst.rows[di][:, None] + m], axis=1))
    if progress is not None:
        progress(len(pairs), len(pairs))
    for w, metas in cand_meta.items():
        sims = _stable_window_similarity(table, mass, total, np.concatenate(cand_rows[w]), S, counters,
                                         params.similarity)
        for (src, si, dst, di, d, r, t), (s_pair, s_min) in zip(metas, sims):
            if s_min >= S:
                found.append(Transition(src.clip_id, int(src.frames[si]), dst.clip_id, int(dst.frames[di]), d,
                                        s_pair, s_min, float(np.angle(r)), float(t.imag), float(t.real)))
    counters["exact"] += len(found)
    found.sort(key=lambda tr: (tr.src, tr.src_frame, tr.dst, tr.dst_frame))
    return found


# ----------------------------------------------------------------------------------------
# Nodes, edges, components
# ----------------------------------------------------------------------------------------

def strongly_connected_components(n: int, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Component label (0..) of each of n vertices of a directed graph (iterative Tarjan)."""
    sources = np.asarray(sources, dtype=np.int64)
    targets = np.asarray(targets, dtype=np.int64)
    order = np.argsort(sources, kind="stable")
    adj_start = np.searchsorted(sources[order], np.arange(n + 1))
    adj = targets[order]
    index = np.full(n, -1, dtype=np.int64)
    low = np.zeros(n, dtype=np.int64)
    on_stack = np.zeros(n, dtype=bool)
    label = np.full(n, -1, dtype=np.int64)
    stack: list[int] = []
    counter = 0
    n_comp = 0
    for root in range(n):
        if index[root] >= 0:
            continue
        work = [(root, adj_start[root])]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack[root] = True
        while work:
            v, k = work[-1]
            if k < adj_start[v + 1]:
                work[-1] = (v, k + 1)
                u = int(adj[k])
                if index[u] < 0:
                    index[u] = low[u] = counter
                    counter += 1
                    stack.append(u)
                    on_stack[u] = True
                    work.append((u, adj_start[u]))
                elif on_stack[u]:
                    low[v] = min(low[v], index[u])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[v])
            if low[v] == index[v]:
                while True:
                    u = stack.pop()
                    on_stack[u] = False
                    label[u] = n_comp
                    if u == v:
                        break
                n_comp += 1
    return label


def _nodes_and_edges(clips: Sequence[ClipData], transitions: Sequence[Transition]):
    """All nodes (clip id, start, end) and edges (source, target, transition or None)."""
    cuts: dict[int, set[int]] = {c.clip_id: {0} for c in clips}
    for t in transitions:
        cuts[t.src].add(t.src_frame)
        cuts[t.dst].add(t.dst_frame)
    nodes: list[tuple[int, int, int]] = []
    starting: dict[tuple[int, int], int] = {}
    ending: dict[tuple[int, int], int] = {}
    edges: list[tuple[int, int, Transition | None]] = []
    for c in sorted(clips, key=lambda c: c.clip_id):
        starts = sorted(cuts[c.clip_id])
        ends = starts[1:] + [c.record.n_frames]
        for k, (s, e) in enumerate(zip(starts, ends)):
            nid = len(nodes)
            nodes.append((c.clip_id, s, e - 1))
            starting[(c.clip_id, s)] = nid
            ending[(c.clip_id, e - 1)] = nid
            if k:
                edges.append((nid - 1, nid, None))
    for t in transitions:
        edges.append((ending[(t.src, t.src_frame - 1)], starting[(t.dst, t.dst_frame)], t))
    return nodes, edges


class NoGraphError(InputError):
    """:func:`build_graph` ran but no transition makes a cycle. ``stats``: what it found (the
    keys of ``MotionGraph.stats`` but ``component``); the message says which stage ruled the
    candidates out and names only the parameters whose change can still let one through."""

    def __init__(self, message: str, path, stats: dict[str, Any]):
        super().__init__(message, path)
        self.stats = stats


def _no_graph_message(params: GraphParams, k: dict[str, int], n_transitions: int, shorter_blend: bool) -> str:
    """Why no cycle, from the candidate counters of :func:`find_transitions`, and what can move."""
    S, D, gap = params.min_similarity, params.max_pose_distance, params.min_clip_gap
    if n_transitions:
        why = f"{n_transitions} transition{'s' if n_transitions != 1 else ''} found, none closing a cycle"
    elif k["grid"] == 0:
        why = "no clip pair has room for two blend windows"
    elif k["bound"] == 0 or (k["pose"] and k["exact"] == 0):
        why = "every candidate window pair is below --min-similarity"
    elif k["minima"] == 0:
        why = (f"of {k['grid']} window pairs, none is a local minimum of the pose distance "
               f"(--min-similarity and --max-pose-distance cannot help)")
    else:
        why = f"every one of the {k['minima']} local minima of the pose distance is above --max-pose-distance"
    moves = []
    similarity_ruled_out = k["bound"] < k["grid"] or k["exact"] < k["pose"]
    if S > 0 and similarity_ruled_out:
        moves.append(f"lower --min-similarity (now {S:g})")
    if k["pose"] < k["minima"]:
        moves.append(f"raise --max-pose-distance (now {D:g})")
    if k["minima"] == 0 or n_transitions:
        if gap > 1:      # every clip is also paired with itself
            moves.append(f"lower --min-clip-gap (now {gap})")
        if shorter_blend:
            moves.append(f"shorten --blend (now {params.window:g} s)")
    hint = ("; try: " + ", ".join(moves)) if moves else ""
    return f"no transition makes a cycle: {why}{hint}"


def _clip_entry(rec: ClipRecord) -> dict[str, Any]:
    return {"name": rec.name, "file_a": rec.file_a, "file_b": rec.file_b, "sha256_a": rec.sha256_a,
            "sha256_b": rec.sha256_b, "frame_time": rec.frame_time, "n_frames": rec.n_frames}


def build_graph(index: Index, params: GraphParams | None = None,
                progress: Callable[[int, int], None] | None = None) -> MotionGraph:
    """The motion graph of an index (see the module docstring).

    ``stats`` holds: ``clips``, ``frames`` (file frames of all clips), ``indexed_frames``,
    ``groups`` (clip names per hierarchy group), ``nodes``, ``edges``, ``transitions``,
    ``continuations`` (before the component is taken), ``candidates`` (window pairs kept by
    each stage: grid, bound, minima, pose, exact), ``transitions_by_clip_pair`` (list of
    {from, to, found, kept}), and ``component`` {nodes, edges, transitions, continuations,
    clips, frames, seconds, share_of_nodes, share_of_frames}.
    Raises NoGraphError (with the statistics) when the kept component has no edge (no walk
    is possible).
    """
    params = params or GraphParams()
    if index.n_clips == 0:
        raise InputError("the index has no clips", index.path)
    clips = [load_clip_data(index, k) for k in range(index.n_clips)]
    counters: dict[str, int] = {}
    transitions = find_transitions(index, clips, params, counters, progress)
    nodes, edges = _nodes_and_edges(clips, transitions)
    src = np.array([e[0] for e in edges], dtype=np.int64)
    dst = np.array([e[1] for e in edges], dtype=np.int64)
    label = strongly_connected_components(len(nodes), src, dst)
    n_comp = int(label.max()) + 1
    size = np.bincount(label, minlength=n_comp)
    length = np.array([e - s + 1 for _, s, e in nodes])
    frames_per = np.bincount(label, weights=length, minlength=n_comp)
    # largest by nodes, then frames, then the component of the lowest node id
    first = np.full(n_comp, len(nodes))
    np.minimum.at(first, label, np.arange(len(nodes)))
    best = min(range(n_comp), key=lambda c: (-size[c], -frames_per[c], first[c]))
    kept = np.flatnonzero(label == best)
    new_id = {int(old): k for k, old in enumerate(kept)}
    kept_edges = [(new_id[a], new_id[b], t) for a, b, t in edges if a in new_id and b in new_id]
    recs = index.clips
    out_nodes = []
    for k, old in enumerate(kept):
        cid, s, e = nodes[old]
        out_nodes.append({"id": k, "clip": recs[cid].name, "start": int(s), "end": int(e),
                          "frames": int(e - s + 1)})
    out_edges = []
    for a, b, t in kept_edges:
        if t is None:
            out_edges.append({"source": a, "target": b, "kind": "continuation"})
        else:
            out_edges.append({"source": a, "target": b, "kind": "transition", "src_frame": t.src_frame,
                              "dst_frame": t.dst_frame, "pose_distance": t.pose_distance,
                              "similarity": t.similarity, "window_similarity": t.window_similarity,
                              "rotation": t.rotation, "tx": t.tx, "tz": t.tz})
    kept_clips = sorted({nodes[old][0] for old in kept})
    by_pair: dict[tuple[int, int], list[int]] = defaultdict(lambda: [0, 0])
    for t in transitions:
        by_pair[(t.src, t.dst)][0] += 1
    for a, b, t in kept_edges:
        if t is not None:
            by_pair[(t.src, t.dst)][1] += 1
    groups = defaultdict(list)
    for c in clips:
        groups[c.key].append(recs[c.clip_id].name)
    stats: dict[str, Any] = {
        "clips": index.n_clips,
        "frames": int(sum(r.n_frames for r in recs)),
        "indexed_frames": index.n_frames,
        "groups": [names for names in groups.values()],
        "nodes": len(nodes),
        "edges": len(edges),
        "transitions": len(transitions),
        "continuations": len(edges) - len(transitions),
        "candidates": counters,
        "transitions_by_clip_pair": [
            {"from": recs[a].name, "to": recs[b].name, "found": v[0], "kept": v[1]}
            for (a, b), v in sorted(by_pair.items())],
    }
    if not kept_edges:
        shorter = any(window_frames(params, c.record.frame_time) > 1 for c in clips)   # the window can shrink
        raise NoGraphError(_no_graph_message(params, counters, len(transitions), shorter), index.path, stats)
    comp_frames = int(sum(n["frames"] for n in out_nodes))
    n_kept_tr = sum(1 for e in out_edges if e["kind"] == "transition")
    stats["component"] = {
        "nodes": len(out_nodes), "edges": len(out_edges), "transitions": n_kept_tr,
        "continuations": len(out_edges) - n_kept_tr,
        "clips": [recs[c].name for c in kept_clips], "frames": comp_frames,
        "seconds": round(comp_frames * recs[kept_clips[0]].frame_time, 9),
        "share_of_nodes": round(len(out_nodes) / len(nodes), 6),
        "share_of_frames": round(comp_frames / max(1, sum(r.n_frames for r in recs)), 6),
    }
    return MotionGraph(out_nodes, out_edges, [_clip_entry(recs[c]) for c in kept_clips], params, stats,
                       {"path": str(Path(index.path).resolve()), "clips": index.n_clips,
                        "stride": int(index.params.stride)})


# ----------------------------------------------------------------------------------------
# Files
# ----------------------------------------------------------------------------------------

def node_link_data(graph: MotionGraph) -> dict[str, Any]:
    """The graph as node-link data: ``networkx.node_link_graph(data)`` reads it (the edges are
    under both "edges", the key of networkx >= 3.6, and "links", the key before)."""
    attrs = {"tangleidx_motion_graph": GRAPH_FORMAT, "params": asdict(graph.params),
             "index": graph.index, "clips": graph.clips, "stats": graph.stats}
    return {"directed": True, "multigraph": False, "graph": attrs, "nodes": graph.nodes,
            "edges": graph.edges, "links": graph.edges}


def _graphml_type(value) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "long"
    if isinstance(value, float):
        return "double"
    return "string"


def _graphml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(float(value))
    return str(value)


def graphml_text(graph: MotionGraph) -> str:
    """GraphML (standard library xml): node and edge attributes as typed keys, the parameters
    and the component's size as graph data; node ids are ``n<id>``."""
    ns = "http://graphml.graphdrawing.org/xmlns"
    root = ET.Element("graphml", {"xmlns": ns})
    keys: dict[tuple[str, str], str] = {}

    def key_of(domain: str, name: str, value) -> str:
        if (domain, name) not in keys:
            kid = f"d{len(keys)}"
            keys[(domain, name)] = kid
            ET.SubElement(root, "key", {"id": kid, "for": domain, "attr.name": name,
                                        "attr.type": _graphml_type(value)})
        return keys[(domain, name)]

    graph_data = {**{f"param_{k}": v for k, v in asdict(graph.params).items()},
                  "component_nodes": graph.stats["component"]["nodes"],
                  "component_edges": graph.stats["component"]["edges"],
                  "component_frames": graph.stats["component"]["frames"]}
    for name, value in graph_data.items():
        key_of("graph", name, value)
    for n in graph.nodes:
        for name, value in n.items():
            if name != "id":
                key_of("node", name, value)
    for e in graph.edges:
        for name, value in e.items():
            if name not in ("source", "target"):
                key_of("edge", name, value)
    g = ET.SubElement(root, "graph", {"id": "motion_graph", "edgedefault": "directed"})
    for name, value in graph_data.items():
        ET.SubElement(g, "data", {"key": keys[("graph", name)]}).text = _graphml_value(value)
    for n in graph.nodes:
        el = ET.SubElement(g, "node", {"id": f"n{n['id']}"})
        for name, value in n.items():
            if name != "id":
                ET.SubElement(el, "data", {"key": keys[("node", name)]}).text = _graphml_value(value)
    for k, e in enumerate(graph.edges):
        el = ET.SubElement(g, "edge", {"id": f"e{k}", "source": f"n{e['source']}", "target": f"n{e['target']}"})
        for name, value in e.items():
            if name not in ("source", "target"):
                ET.SubElement(el, "data", {"key": keys[("edge", name)]}).text = _graphml_value(value)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def graphml_path_for(json_path: str | os.PathLike) -> Path:
    """Where the GraphML beside a JSON graph goes: the same name with suffix .graphml."""
    p = Path(json_path)
    return p.with_suffix(".graphml") if p.suffix else p.with_name(p.name + ".graphml")


def _write_atomic(path: Path, text: str) -> None:
    with replaced_atomically(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)


def graph_paths(json_path: str | os.PathLike,
                graphml_path: str | os.PathLike | None = None) -> tuple[Path, Path]:
    """(JSON path, GraphML path) of a graph to write, checked before any work: the JSON's
    folder exists and the GraphML (default: :func:`graphml_path_for`) is another file.
    Raises InputError (one line)."""
    json_path = Path(json_path)
    if not json_path.parent.is_dir():
        raise InputError(f"cannot write the graph: folder {json_path.parent} does not exist", json_path)
    graphml = Path(graphml_path) if graphml_path is not None else graphml_path_for(json_path)
    if graphml.resolve() == json_path.resolve():
        raise InputError("the GraphML would overwrite the JSON graph; give the graph a .json name", json_path)
    return json_path, graphml


def write_graph(graph: MotionGraph, json_path: str | os.PathLike,
                graphml_path: str | os.PathLike | None = None) -> tuple[Path, Path]:
    """Write the node-link JSON and the GraphML (see :func:`graph_paths`), each atomically;
    returns both paths."""
    json_path, graphml = graph_paths(json_path, graphml_path)
    _write_atomic(json_path, json.dumps(node_link_data(graph), indent=1, sort_keys=False) + "\n")
    _write_atomic(graphml, graphml_text(graph))
    return json_path, graphml


def _bad(path, what: str) -> InputError:
    return InputError(f"not a usable tangleidx motion graph: {what}", path)


def read_graph(path: str | os.PathLike) -> MotionGraph:
    """Read a JSON graph written by :func:`write_graph`; InputError (one line) if it is not one."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("no such graph file", path) from None
    except IsADirectoryError:
        raise InputError("is a directory, not a graph file", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the graph: {getattr(exc, 'strerror', None) or exc}", path) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise _bad(path, f"not JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(data, dict) or not isinstance(data.get("graph"), dict):
        raise _bad(path, "no 'graph' object")
    attrs = data["graph"]
    if attrs.get("tangleidx_motion_graph") != GRAPH_FORMAT:
        raise _bad(path, f"'tangleidx_motion_graph' is {attrs.get('tangleidx_motion_graph')!r}, "
                         f"expected {GRAPH_FORMAT}")
    nodes = data.get("nodes")
    edges = data.get("edges", data.get("links"))
    if not isinstance(nodes, list) or not isinstance(edges, list) or not nodes:
        raise _bad(path, "needs non-empty 'nodes' and an 'edges' list")
    try:
        params = GraphParams(**attrs["params"])
    except (KeyError, TypeError, InputError) as exc:
        raise _bad(path, f"bad 'params' ({exc})") from None
    try:
        clips = list(attrs["clips"])
        names = {c["name"] for c in clips}
        for c in clips:
            float(c["frame_time"]), int(c["n_frames"]), str(c["file_a"]), str(c["file_b"])
            str(c["sha256_a"]), str(c["sha256_b"])
        node_fault = next((k for k, n in enumerate(nodes)
                           if n["id"] != k or n["clip"] not in names or not 0 <= int(n["start"]) <= int(n["end"])
                           or int(n["frames"]) != int(n["end"]) - int(n["start"]) + 1), None)
        edge_fault = next((k for k, e in enumerate(edges)
                           if not (0 <= int(e["source"]) < len(nodes) and 0 <= int(e["target"]) < len(nodes))
                           or e["kind"] not in ("continuation", "transition")), None)
        for e in edges:
            if e["kind"] == "transition":
                float(e["rotation"]), float(e["tx"]), float(e["tz"]), int(e["src_frame"]), int(e["dst_frame"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise _bad(path, f"missing or malformed field ({type(exc).__name__}: {exc})") from None
    if node_fault is not None:
        raise _bad(path, f"node {node_fault} is malformed (id, clip, start <= end, frames)")
    if edge_fault is not None:
        raise _bad(path, f"edge {edge_fault} names a node that does not exist or has an unknown kind")
    for k, e in enumerate(edges):
        a, b = nodes[int(e["source"])], nodes[int(e["target"])]
        if e["kind"] == "continuation":
            ok = a["clip"] == b["clip"] and int(b["start"]) == int(a["end"]) + 1
        else:
            ok = int(e["src_frame"]) == int(a["end"]) + 1 and int(e["dst_frame"]) == int(b["start"])
        if not ok:
            raise _bad(path, f"edge {k} ({e['kind']}) does not join its nodes' frame ranges")
    graph = MotionGraph(nodes, edges, clips, params, dict(attrs.get("stats", {})), dict(attrs.get("index", {})))
    if any(not lst for lst in graph.out_edges()):
        raise _bad(path, "a node has no out-edge (a walk would dead-end)")
    return graph


def rest_height(character) -> float:
    """A character's rest height (head end above the lowest foot joint, file units), as the
    graph's pose distance scales by it; also the joint-position baseline's body height
    (:mod:`tangleidx.posedistance`). InputError unless the rest pose stands along +Y."""
    return _rest_height(character)
