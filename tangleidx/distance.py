"""Distance and similarity between TangleLists, frames and symmetric variants of a frame.

In: TangleTables (one query frame, many candidate frames). Out: frame distances D (the sum
over the 100 path pairs of an edit distance of TangleLists) and similarities in [0, 1]: the
paper's s = 1 - D / (M1 + M2) (``similarity="paper"``) or the graded one (the default:
weighted elements, a regularised normalisation and the pair's relative pose), optionally the
best over the variants of the query with the characters exchanged (``swap``) and left and
right exchanged (``mirror``); and :func:`similarity_bound`, the one upper bound on either from
a lower bound on D. The costs, the symmetries, why D is a metric and the graded measure:
docs/ALGORITHM.md (sections 5-7) and docs/MODULES.md ("distance").
"""

from __future__ import annotations

import numpy as np
from numba import vectorize

from . import body
from .errors import InputError
from .tanglelist import AA, AB, BA, BB, N_POSE, POSE_MIRROR, POSE_POINTS, POSE_STEPS, TangleTable

_SWAP_PAIR = (np.arange(body.N_PATH_PAIRS) % body.N_PATHS) * body.N_PATHS + np.arange(body.N_PATH_PAIRS) // body.N_PATHS
_SWAP_KIND = np.array([AB, BA, BB, AA], dtype=np.uint8)
_PA, _PB = np.divmod(np.arange(body.N_PATH_PAIRS), body.N_PATHS)
_MIRROR_PAIR = body.MIRROR_PATH[_PA] * body.N_PATHS + body.MIRROR_PATH[_PB]
_MIRROR_FLIPS_DIRECTION = body.MIRROR_REVERSED[_PA] ^ body.MIRROR_REVERSED[_PB]
_FLIP_KIND = np.array([BA, AB, AA, BB], dtype=np.uint8)


_POSE_GRID = np.arange(N_POSE).reshape(POSE_POINTS, POSE_POINTS)
_SWAP_POSE = _POSE_GRID.T.reshape(-1)                                   # (A's i, B's j) -> (B's j, A's i)
_MIRROR_POSE = _POSE_GRID[np.ix_(POSE_MIRROR, POSE_MIRROR)].reshape(-1)


def _relabel(table: TangleTable, new_pair: np.ndarray, new_kind: np.ndarray, new_gli: np.ndarray,
             pose_order: np.ndarray) -> TangleTable:
    frame = table.element_frame()
    order = np.lexsort((np.arange(len(frame)), new_pair, frame))  # stable within a path pair
    return TangleTable.from_elements(table.n_frames, frame[order], new_pair[order], new_kind[order],
                                     table.twist[order], new_gli[order], weight=table.weight[order],
                                     pose=table.pose[:, pose_order])


def swapped(table: TangleTable) -> TangleTable:
    """The same frames with characters A and B exchanged."""
    return _relabel(table, _SWAP_PAIR[table.path_pair], _SWAP_KIND[table.kind], table.gli.copy(), _SWAP_POSE)


def mirrored(table: TangleTable) -> TangleTable:
    """The same frames reflected left <-> right."""
    pp = table.path_pair.astype(np.intp)
    kind = np.where(_MIRROR_FLIPS_DIRECTION[pp], _FLIP_KIND[table.kind], table.kind).astype(np.uint8)
    # A reflection negates every linking number; walking one path backwards negates it again.
    sign = np.where(_MIRROR_FLIPS_DIRECTION[pp], 1.0, -1.0)
    return _relabel(table, _MIRROR_PAIR[pp], kind, sign * table.gli, _MIRROR_POSE)


def query_variants(query: TangleTable, swap: bool = False, mirror: bool = False) -> list[TangleTable]:
    """The query under each allowed symmetry: [q], [q, swap q], [q, mirror q] or all four."""
    variants = [query]
    if swap:
        variants.append(swapped(query))
    if mirror:
        variants += [mirrored(v) for v in list(variants)]
    return variants


def _label(kind, twist):
    return kind.astype(np.int64) * 3 + twist.astype(np.int64)


def _edit_distances(q_label, q_gli, q_len, c_label, c_gli, c_len):
    """Edit distances of G list pairs at once.

    q_* and c_* are (G, Lq) and (G, Lc) padded arrays, *_len the true lengths. Returns (G,).
    """
    g, lq = q_gli.shape
    lc = c_gli.shape[1]
    qa, ca = np.abs(q_gli), np.abs(c_gli)
    prev = np.concatenate([np.zeros((g, 1)), np.cumsum(ca, axis=1)], axis=1)   # row i = 0
    rows = [prev]
    for i in range(lq):
        cur = np.empty((g, lc + 1))
        cur[:, 0] = prev[:, 0] + qa[:, i]
        same = q_label[:, i, None] == c_label
        sub = np.where(same, np.abs(q_gli[:, i, None] - c_gli), qa[:, i, None] + ca)
        for j in range(lc):
            cur[:, j + 1] = np.minimum(np.minimum(prev[:, j + 1] + qa[:, i], cur[:, j] + ca[:, j]),
                                       prev[:, j] + sub[:, j])
        rows.append(cur)
        prev = cur
    table = np.stack(rows, axis=1)  # (G, Lq+1, Lc+1)
    return table[np.arange(g), q_len, c_len]


def _padded(group, label, gli, n_groups):
    """Scatter elements (already sorted by group) into (n_groups, L) arrays."""
    counts = np.bincount(group, minlength=n_groups)
    width = max(int(counts.max(initial=0)), 1)
    rank = np.arange(len(group)) - np.repeat(np.cumsum(counts) - counts, counts)
    lab = np.full((n_groups, width), -1, dtype=np.int64)
    val = np.zeros((n_groups, width))
    lab[group, rank] = label
    val[group, rank] = gli
    return lab, val, counts


def _plain_distances(query: TangleTable, table: TangleTable, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(D, M_candidate) of the single query frame against ``table`` frames ``rows``."""
    q_pp = query.path_pair[: query.offsets[1]].astype(np.int64)
    q_gli = query.gli[: query.offsets[1]]
    q_label = _label(query.kind[: query.offsets[1]], query.twist[: query.offsets[1]])
    m_q = np.abs(q_gli).sum()

    starts, stops = table.offsets[rows], table.offsets[rows + 1]
    counts = stops - starts
    cand = np.repeat(np.arange(len(rows)), counts)
    elem = np.repeat(starts, counts) + (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts))
    c_gli_all = table.gli[elem]
    m_c = np.bincount(cand, weights=np.abs(c_gli_all), minlength=len(rows))
    distance = m_q + m_c
    if len(q_pp) == 0:
        return distance, m_c

    # Path pairs where both frames have elements: replace (|q| + |c|) by their edit distance.
    q_pairs = np.unique(q_pp)
    c_pp = table.path_pair[elem].astype(np.int64)
    shared = np.isin(c_pp, q_pairs)
    if not shared.any():
        return distance, m_c
    key = cand[shared] * body.N_PATH_PAIRS + c_pp[shared]          # sorted: cand, then pp
    groups, group = np.unique(key, return_inverse=True)
    group_cand, group_pp = np.divmod(groups, body.N_PATH_PAIRS)
    c_lab, c_val, c_len = _padded(group, _label(table.kind[elem[shared]], table.twist[elem[shared]]),
                                  c_gli_all[shared], len(groups))
    qi = np.searchsorted(q_pairs, q_pp)
    ql, qv, qn = _padded(qi, q_label, q_gli, len(q_pairs))
    slot = np.searchsorted(q_pairs, group_pp)
    ed = _edit_distances(ql[slot], qv[slot], qn[slot], c_lab, c_val, c_len)
    both = np.abs(qv[slot]).sum(axis=1) + np.abs(c_val).sum(axis=1)
    np.subtract.at(distance, group_cand, both - ed)
    # D was built as a difference of sums: snap rounding residue (identical lists) to 0.
    distance[distance <= 1e-12 * (m_q + m_c)] = 0.0
    return distance, m_c


def _rows(table: TangleTable, rows) -> np.ndarray:
    return np.arange(table.n_frames) if rows is None else np.asarray(rows, dtype=np.int64).reshape(-1)


def distances(query: TangleTable, table: TangleTable, rows=None) -> np.ndarray:
    """Frame distance D from the single frame of ``query`` to frames ``rows`` of ``table``.

    Returns
    -------
    ndarray (N,) float64
        Sum over the 100 path pairs of the TangleList edit distance.
    """
    return _plain_distances(query, table, _rows(table, rows))[0]


SIMILARITIES: tuple[str, ...] = ("graded", "paper")
# The graded similarity (docs/ALGORITHM.md §6-7): s = (1 - POSE_WEIGHT) s_topo + POSE_WEIGHT s_pose,
# s_topo = 1 - D_w / (M_q + M_c + MASS_OFFSET) on the weighted elements, s_pose = 1 / (1 + p / POSE_SCALE)
# with p the mean absolute difference of the 36 relative-pose distances, in body heights.
MASS_OFFSET = 0.5
POSE_WEIGHT = 0.1
POSE_SCALE = 0.05


# The slack of every bound on s from a lower bound on D (float32 masses summed in other
# orders than the exact distance's float64): the bound is raised by as much as D's lower
# bound could be too high, BOUND_SLACK_ABS + BOUND_SLACK_REL (M_q + M_c).
BOUND_SLACK_ABS = 1e-6
BOUND_SLACK_REL = 3e-5


@vectorize(["float64(float64, float64, float64, float64)"], cache=True)
def similarity_bound(lower_distance, total_mass, offset, pose_weight):
    """Upper bound on the similarity of two frames whose distance D is at least
    ``lower_distance`` and whose masses add up to ``total_mass`` = M_q + M_c: with
    ``offset`` 0 and ``pose_weight`` 0 the paper's ``1 - LB / (M_q + M_c)``, 1 where both
    masses are 0; with MASS_OFFSET and POSE_WEIGHT the graded one's (the pose term bounded
    by 1). A ufunc: numpy arrays in the motion graph, scalars in the search's kernels; the
    one place the slack is applied."""
    lb = lower_distance - BOUND_SLACK_ABS - BOUND_SLACK_REL * total_mass
    if lb < 0.0:
        lb = 0.0
    denom = total_mass + offset
    x = 1.0
    if denom > 0.0:
        x = 1.0 - lb / denom
        if x > 1.0:
            x = 1.0
    return (1.0 - pose_weight) * x + pose_weight


def measure_constants(similarity: str) -> tuple[float, float]:
    """(offset, pose weight) of :func:`similarity_bound` for ``similarity``."""
    return (0.0, 0.0) if check_similarity(similarity) == "paper" else (MASS_OFFSET, POSE_WEIGHT)


def check_similarity(similarity: str) -> str:
    """``similarity`` if it names a measure (SIMILARITIES), else InputError."""
    if similarity not in SIMILARITIES:
        raise InputError(f"unknown similarity {similarity!r} (graded or paper)")
    return similarity


def graded_table(table: TangleTable) -> TangleTable:
    """The table of the graded measure: each element's GLI times its weight, elements of
    weight 0 left out (they cost nothing to insert or delete), weights 1, poses kept."""
    keep = table.weight > 0
    frame = table.element_frame()[keep]
    return TangleTable.from_elements(table.n_frames, frame, table.path_pair[keep], table.kind[keep],
                                     table.twist[keep], table.gli[keep] * table.weight[keep], pose=table.pose)


def pose_distances(query_pose: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """int64 (N,): sum over the N_POSE entries of |query - pose| (in 1/POSE_STEPS body heights)."""
    return np.abs(poses.astype(np.int16) - np.asarray(query_pose, dtype=np.int16)).sum(axis=1, dtype=np.int64)


def pose_similarity(pose_distance) -> np.ndarray:
    """s_pose in (0, 1] from :func:`pose_distances`' integer sums; decreasing."""
    p = np.asarray(pose_distance, dtype=np.float64) / (N_POSE * POSE_STEPS)
    return 1.0 / (1.0 + p / POSE_SCALE)


def similarity_from_distance(distance: np.ndarray, mass_query: float, mass_candidates: np.ndarray,
                             offset: float = 0.0) -> np.ndarray:
    """s = 1 - D / (M_q + M_c + offset), and 1 where that denominator is 0 (``offset`` 0: the
    paper's normalisation; MASS_OFFSET: the graded one's)."""
    total = mass_query + mass_candidates + offset
    return np.where(total > 0, 1.0 - distance / np.where(total > 0, total, 1.0), 1.0)


def graded_similarity(distance: np.ndarray, mass_query: float, mass_candidates: np.ndarray,
                      pose_distance: np.ndarray) -> np.ndarray:
    """The graded similarity from the weighted distance D_w, the weighted masses and the pose
    distance (:func:`pose_distances`)."""
    topo = similarity_from_distance(distance, mass_query, mass_candidates, MASS_OFFSET)
    return (1.0 - POSE_WEIGHT) * topo + POSE_WEIGHT * pose_similarity(pose_distance)


def variant_similarities(variant: TangleTable, table: TangleTable, rows: np.ndarray,
                         similarity: str) -> tuple[np.ndarray, np.ndarray]:
    """(similarity, distance) of one query variant against ``table`` rows ``rows``, where for
    ``"graded"`` both are already :func:`graded_table`'s."""
    d, m_c = _plain_distances(variant, table, rows)
    m_q = float(np.abs(variant.gli).sum())
    if similarity == "paper":
        return similarity_from_distance(d, m_q, m_c), d
    return graded_similarity(d, m_q, m_c, pose_distances(variant.pose[0], table.pose[rows])), d


def similarities(query: TangleTable, table: TangleTable, rows=None, swap: bool = False,
                 mirror: bool = False, similarity: str = "graded") -> tuple[np.ndarray, np.ndarray]:
    """Similarity (best over the allowed symmetries) and the distance that gave it.

    ``similarity="paper"``: the paper's s = 1 - D / (M1 + M2) on the elements as found;
    ``"graded"`` (default): the graded measure of docs/ALGORITHM.md §6-7, D the distance of
    the weighted elements.

    Returns
    -------
    (similarity, distance) : two (N,) float64 arrays, similarity in [0, 1].
    """
    check_similarity(similarity)
    rows = _rows(table, rows)
    if similarity == "graded":
        query, table = graded_table(query), graded_table(table)
    best_s = np.full(len(rows), -np.inf)
    best_d = np.zeros(len(rows))
    for variant in query_variants(query, swap, mirror):
        s, d = variant_similarities(variant, table, rows, similarity)
        better = s > best_s
        best_s[better], best_d[better] = s[better], d[better]
    return best_s, best_d


def tanglelist_distance(a: list[tuple[str, float, str]], b: list[tuple[str, float, str]]) -> float:
    """Edit distance of two TangleLists given as ``[(type, gli, twist), ...]`` (for tests and docs)."""
    n, m = len(a), len(b)
    d = np.zeros((n + 1, m + 1))
    d[1:, 0] = np.cumsum([abs(g) for _, g, _ in a])
    d[0, 1:] = np.cumsum([abs(g) for _, g, _ in b])
    for i, (ka, ga, ta) in enumerate(a, 1):
        for j, (kb, gb, tb) in enumerate(b, 1):
            sub = abs(ga - gb) if (ka, ta) == (kb, tb) else abs(ga) + abs(gb)
            d[i, j] = min(d[i - 1, j] + abs(ga), d[i, j - 1] + abs(gb), d[i - 1, j - 1] + sub)
    return float(d[n, m])
