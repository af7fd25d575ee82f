"""Segment queries: the k indexed segments most like a query span, by subsequence DTW.

In: a frame measure (:class:`FrameMeasure`: the distance in [0, 1] between each of the Q
query frames and any indexed row, with cheap lower bounds of it), the clips' row ranges, k.
Out: the k best segments (:class:`Segment`, best first): clip, first and last frame, score,
alignment length; no two overlap by more than half of the shorter one (non-maximum
suppression). :func:`search_segments` answers from an opened index and a query TangleTable
with the topology measure (:class:`TopologyMeasure`), :func:`brute_force_segments` is the
reference it equals. The definition (path steps, slope band, normalisation, ties, pruning) is
docs/ALGORITHM.md, "Segment queries".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np
from numba import njit

from .distance import (check_similarity, graded_similarity, pose_similarity, similarity_bound,
                       similarity_from_distance)
from .errors import InputError, RefError
from .index import Index
from .search import KEY_SPACE, MASS_BLOCK, N_CLASSES, excluded_rows, searcher_for, similarity_bounds
from .tanglelist import TangleTable

MAX_OVERLAP = 0.5     # results overlap by at most this share of the shorter one
_CHUNK = 1024         # rows per chunk of the cell caches
_START_BATCH = 16     # starts evaluated exactly at a time
_BLOCK_BATCH = 32     # blocks whose starts get bounded at a time


@dataclass(frozen=True)
class Segment:
    """One result: ``clip`` name, frames ``start``..``end`` (inclusive, as in the clip's
    files), their times in seconds, rows ``start_row``..``end_row`` in the index,
    ``distance`` (the normalised DTW cost in [0, 1]), ``score`` = 1 - distance, and
    ``length``, the number of (query frame, segment frame) pairs on the warping path."""

    clip: str
    start: int
    end: int
    start_time: float
    end_time: float
    start_row: int
    end_row: int
    score: float
    distance: float
    length: int


# ---------------------------------------------------------------------------------------
# Frame measures
# ---------------------------------------------------------------------------------------

class FrameMeasure(Protocol):
    """The frame distance the segment search runs on, between query frame i and row r.

    ``n_query``: Q. ``block``: rows per block of :meth:`block_lower_bounds`.
    :meth:`distances` (exact, in [0, 1]) and :meth:`lower_bounds` (never above it) take
    pairs: query frame ``qi[p]`` against row ``rows[p]``. :meth:`block_lower_bounds` (Q, nb)
    bounds every row of each block of ``block`` rows from below. A measure without bounds
    returns zeros: the search stays exact, only slower.
    """

    n_query: int
    block: int

    def distances(self, qi: np.ndarray, rows: np.ndarray) -> np.ndarray: ...

    def lower_bounds(self, qi: np.ndarray, rows: np.ndarray) -> np.ndarray: ...

    def block_lower_bounds(self) -> np.ndarray: ...


@njit(cache=True, nogil=True)
def _pair_distance_kernel(q_off, q_pp, q_lab, q_gli, c_off, c_pp, c_lab, c_gli, qi, rows, prev, cur,
                          out_d, out_mc):
    """out_d[p] = D between query frame qi[p] and table row rows[p], out_mc[p] the row's M:
    the compiled form of :func:`tangleidx.distance.distances` (per path pair the edit
    distance of the two lists, a path pair in one frame only costs its mass; D snapped to 0
    within 1e-12 (M_q + M_c) as there). prev / cur: DP rows, longer than any list."""
    for p in range(qi.shape[0]):
        i, i1 = q_off[qi[p]], q_off[qi[p] + 1]
        j, j1 = c_off[rows[p]], c_off[rows[p] + 1]
        d = 0.0
        mq = 0.0
        mc = 0.0
        while i < i1 or j < j1:
            pa = q_pp[i] if i < i1 else 1 << 20
            pb = c_pp[j] if j < j1 else 1 << 20
            if pa < pb:
                while i < i1 and q_pp[i] == pa:
                    d += abs(q_gli[i])
                    mq += abs(q_gli[i])
                    i += 1
            elif pb < pa:
                while j < j1 and c_pp[j] == pb:
                    d += abs(c_gli[j])
                    mc += abs(c_gli[j])
                    j += 1
            else:
                i2 = i
                while i2 < i1 and q_pp[i2] == pa:
                    mq += abs(q_gli[i2])
                    i2 += 1
                j2 = j
                prev[0] = 0.0
                while j2 < j1 and c_pp[j2] == pb:
                    mc += abs(c_gli[j2])
                    prev[j2 - j + 1] = prev[j2 - j] + abs(c_gli[j2])
                    j2 += 1
                n = j2 - j
                for a in range(i, i2):
                    qa = abs(q_gli[a])
                    cur[0] = prev[0] + qa
                    for b in range(n):
                        cb = abs(c_gli[j + b])
                        sub = abs(q_gli[a] - c_gli[j + b]) if q_lab[a] == c_lab[j + b] else qa + cb
                        x = prev[b + 1] + qa
                        y = cur[b] + cb
                        z = prev[b] + sub
                        cur[b + 1] = min(min(x, y), z)
                    for b in range(n + 1):
                        prev[b] = cur[b]
                d += prev[n]
                i, j = i2, j2
        if d <= 1e-12 * (mq + mc):
            d = 0.0
        out_d[p] = d
        out_mc[p] = mc


@njit(cache=True, nogil=True)
def _pair_class_bound_kernel(qmass, qtotal, lut, c_off, c_key, c_gli, c_total, qi, rows, acc, touched,
                             offset, out):
    """out[p] = the class bound on the similarity of query frame qi[p] and row rows[p] (best
    over the variants): the search's per-class bound (:func:`tangleidx.search.similarity_bounds`,
    kind "class"), for many query frames at once. lut (KEY_SPACE + 1,): the slot of each class
    key among the classes any query frame has, S (no slot) for the others; qmass (V, Q, S):
    the variants' class masses. Pairs sorted by row, so each row's class masses (acc, by
    slot; touched: the slots) are summed once for all the query frames paired with it; the
    classes no query frame has add min(C, 0) = 0 and are skipped. From D >= Mq + Mc - 2 I,
    through :func:`tangleidx.distance.similarity_bound` with the measure's offset and no pose
    term: out (P, V), each variant's bound on the topology part of the similarity."""
    n_var = qmass.shape[0]
    cur = -1
    n_t = 0
    for p in range(qi.shape[0]):
        r = rows[p]
        if r != cur:
            for t in range(n_t):
                acc[touched[t]] = 0.0
            n_t = 0
            for e in range(c_off[r], c_off[r + 1]):
                k = lut[c_key[e]]
                if k == acc.shape[0]:
                    continue
                if acc[k] == 0.0:
                    touched[n_t] = k
                    n_t += 1
                acc[k] += abs(c_gli[e])
            cur = r
        i = qi[p]
        mc = c_total[r]
        for v in range(n_var):
            inter = 0.0
            for t in range(n_t):
                k = touched[t]
                a = acc[k]
                b = qmass[v, i, k]
                inter += a if a < b else b
            tot = qtotal[v, i] + mc
            out[p, v] = similarity_bound(tot - 2.0 * inter, tot, offset, 0.0)


def _class_keys(t: TangleTable) -> np.ndarray:
    """int64 (E,): the class key of every element, as the search's class bound uses them
    (path pair x 24 + kind x 6 + twist x 2 + (gli < 0)); KEY_SPACE for a damaged element."""
    key = (t.path_pair.astype(np.int64) * N_CLASSES + t.kind.astype(np.int64) * 6
           + t.twist.astype(np.int64) * 2 + (t.gli < 0))
    bad = (t.path_pair >= 100) | (t.kind >= 4) | (t.twist >= 3)
    return np.where(bad, KEY_SPACE, key)


def _labels(t: TangleTable) -> np.ndarray:
    return t.kind.astype(np.int64) * 3 + t.twist.astype(np.int64)


class TopologyMeasure:
    """d = 1 - s, s the frame similarity of :func:`tangleidx.distance.similarities` with
    ``similarity`` ("graded", the default, or "paper"; best over the allowed symmetries, the
    first on ties), computed by a compiled kernel on the table the search compares
    (:class:`tangleidx.search.Searcher`: the weighted elements for "graded"), equal within
    1e-12 (tests/test_segments.py); bounded below by 1 - the index's similarity bounds: the
    class bound per pair (the search's, for all the query frames of a row at once), the block
    bound per block of rows (:func:`tangleidx.search.similarity_bounds`)."""

    def __init__(self, index: Index, query: TangleTable, swap: bool = False, mirror: bool = False,
                 similarity: str = "graded"):
        if not isinstance(query, TangleTable) or query.n_frames < 1:
            raise InputError(f"the query must be a TangleTable of at least 1 frame, got "
                             f"{getattr(query, 'n_frames', type(query).__name__)}")
        self.index, self.swap, self.mirror = index, bool(swap), bool(mirror)
        self.similarity = check_similarity(similarity)
        self.searcher = searcher_for(index, self.similarity)
        self.frames = [query.take([i]) for i in range(query.n_frames)]
        self.variants = self.searcher.variants(query, self.swap, self.mirror)
        self.n_query = query.n_frames
        self.block = int(MASS_BLOCK)
        self._qmass = None

    def distances(self, qi, rows):
        qi = np.ascontiguousarray(qi, dtype=np.int64)
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        t = self.searcher.table
        longest = self._longest() + 1
        best = np.full(len(qi), -np.inf)
        for v in self.variants:
            d, mc = np.empty(len(qi)), np.empty(len(qi))
            _pair_distance_kernel(v.offsets, v.path_pair, _labels(v), v.gli, t.offsets, t.path_pair,
                                  self._cached("labels", _labels), t.gli, qi, rows, np.empty(longest),
                                  np.empty(longest), d, mc)
            mq = np.bincount(v.element_frame(), weights=np.abs(v.gli), minlength=v.n_frames)[qi]
            if self.similarity == "paper":
                s = similarity_from_distance(d, mq, mc)
            else:
                s = graded_similarity(d, mq, mc, self._pose_distances(v, qi, rows))
            best = np.where(s > best, s, best)
        return 1.0 - best

    def _cached(self, name: str, make):
        """A per-table array (of the searcher's table), made once and kept on the searcher."""
        derived = self.searcher.derived
        if name not in derived:
            derived[name] = make(self.searcher.table)
        return derived[name]

    def _longest(self) -> int:
        """The most elements of a frame of the compared table (at least 1)."""
        return int(self._cached("longest", lambda t: np.array(max(np.diff(t.offsets).max(initial=0), 1))))

    def lower_bounds(self, qi, rows):
        qi = np.asarray(qi, dtype=np.int64)
        rows = np.asarray(rows, dtype=np.int64)
        if self._qmass is None:
            keys = [_class_keys(var) for var in self.variants]
            used = np.unique(np.concatenate(keys))
            used = used[used < KEY_SPACE]                # a damaged element matches nothing
            self._lut = np.full(KEY_SPACE + 1, len(used), dtype=np.int64)
            self._lut[used] = np.arange(len(used))
            self._qmass = np.zeros((len(self.variants), self.n_query, len(used) + 1))
            self._qtotal = np.zeros((len(self.variants), self.n_query))
            for v, var in enumerate(self.variants):
                np.add.at(self._qmass[v], (var.element_frame(), self._lut[keys[v]]), np.abs(var.gli))
                np.add.at(self._qtotal[v], var.element_frame(), np.abs(var.gli))
            self._qmass = np.ascontiguousarray(self._qmass[:, :, :-1])
        keys = self._cached("class_keys", _class_keys)
        order = np.argsort(rows, kind="stable") if np.any(np.diff(rows) < 0) else np.arange(len(rows))
        qi, rows = qi[order], rows[order]
        t = self.searcher.table
        topo = np.empty((len(rows), len(self.variants)))
        offset, weight = self.searcher.constants
        _pair_class_bound_kernel(self._qmass, self._qtotal, self._lut, t.offsets, keys, t.gli, self.searcher.total,
                                 qi, rows, np.zeros(self._qmass.shape[2]), np.zeros(self._longest(), np.int64),
                                 offset, topo)
        ub = np.zeros(len(rows))
        for v, var in enumerate(self.variants):
            x = topo[:, v]
            if weight > 0.0:       # the graded measure's pose term, exact: 36 numbers a pair
                x = (1.0 - weight) * x + weight * pose_similarity(self._pose_distances(var, qi, rows))
            ub = np.maximum(ub, x)
        out = np.empty(len(rows))
        out[order] = 1.0 - ub
        return out

    def _pose_distances(self, variant: TangleTable, qi, rows) -> np.ndarray:
        t = self.searcher.table
        return np.abs(t.pose[rows].astype(np.int16) - variant.pose[qi].astype(np.int16)).sum(axis=1, dtype=np.int64)

    def block_lower_bounds(self):
        n = self.index.n_frames
        out = np.empty((self.n_query, -(-n // self.block)))
        for i, q in enumerate(self.frames):
            per_row = similarity_bounds(self.index, q, swap=self.swap, mirror=self.mirror, kind="block",
                                        similarity=self.similarity)
            out[i] = 1.0 - per_row[:: self.block]
        return np.maximum(out, 0.0)


class MatrixMeasure:
    """A measure given as a dense (Q, N) distance matrix (tests, small baselines), with
    optional (Q, N) lower bounds; the block bounds are their minima over blocks."""

    def __init__(self, dist: np.ndarray, lower: np.ndarray | None = None, block: int = MASS_BLOCK):
        self.dist = np.asarray(dist, dtype=np.float64)
        self.lower = self.dist if lower is None else np.asarray(lower, dtype=np.float64)
        self.n_query = self.dist.shape[0]
        self.block = int(block)

    def distances(self, qi, rows):
        return self.dist[np.asarray(qi, dtype=np.int64), np.asarray(rows, dtype=np.int64)]

    def lower_bounds(self, qi, rows):
        return self.lower[np.asarray(qi, dtype=np.int64), np.asarray(rows, dtype=np.int64)]

    def block_lower_bounds(self):
        n = self.dist.shape[1]
        nb = -(-n // self.block)
        pad = np.full((self.n_query, nb * self.block), np.inf)
        pad[:, :n] = self.lower
        return pad.reshape(self.n_query, nb, self.block).min(axis=2)


# ---------------------------------------------------------------------------------------
# The warping band and the DP
# ---------------------------------------------------------------------------------------

def shortest(q: int) -> int:
    """The shortest segment a Q-frame query can match (ceil(Q / 2))."""
    return (q + 1) // 2


def band_limits(q: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) int64 (Q,): the offsets t = j - a from the start a that query frame i can
    be aligned with on an admissible path, lo[i] <= t <= hi[i] (before the clip's end cuts
    them). Reachable from (0, 0): t <= 2i + 1 and i <= 2t + 1; able to reach an end
    (Q - 1, b) with b < 2Q: t <= 2Q - 1 - ceil((Q - 1 - i - 1) / 2) and
    t >= b_min - 2 (Q - 1 - i) - 1 with b_min = ceil(Q / 2) - 1."""
    i = np.arange(q)
    rest = q - 1 - i
    lo = np.maximum(np.maximum(0, -(-(i - 1) // 2)), shortest(q) - 1 - 2 * rest - 1)
    hi = np.minimum(np.minimum(2 * i + 1, 2 * q - 1), 2 * q - 1 - np.maximum(0, -(-(rest - 1) // 2)))
    return lo.astype(np.int64), hi.astype(np.int64)


@njit(cache=True, nogil=True)
def _dtw_start(dm, lo, hi, width, work, out):
    """Subsequence DTW of the Q query frames against the ``width`` columns from one start.

    dm (Q, >= width): the frame distances, read only inside the band lo[i] <= t <= hi[i].
    Steps (1, 1) weight 2, (0, 1) and (1, 0) weight 1, never two (0, 1) or two (1, 0) in a
    row; the first cell weighs 2. For every end t (segment length t + 1 >= ceil(Q / 2)) the
    cost is the least weighted sum over those paths, over Q + t + 1. out = (best normalised
    cost, its t (the smallest on ties), the path's cell count) or (inf, -1, 0) when no end
    fits. Ties between predecessors go diagonal, then (0, 1), then (1, 0). work: float (6, >=
    width) and int (6, >= width) scratch rows, as a tuple."""
    q = dm.shape[0]
    inf = np.inf
    # per column t: cost and cell count of the path arriving diagonally (g), by (0, 1) (h),
    # by (1, 0) (v); p*: the previous row, c*: this one
    fw, iw = work
    pg, ph, pv, cg, ch, cv = fw[0], fw[1], fw[2], fw[3], fw[4], fw[5]
    lg, lh, lv, mg, mh, mv = iw[0], iw[1], iw[2], iw[3], iw[4], iw[5]
    pg[:width] = inf
    ph[:width] = inf
    pv[:width] = inf
    for i in range(q):
        t0 = lo[i]
        t1 = min(hi[i], width - 1)
        cg[:] = inf
        ch[:] = inf
        cv[:] = inf
        for t in range(t0, t1 + 1):
            d = dm[i, t]
            if i == 0 and t == 0:
                cg[0] = 2.0 * d
                mg[0] = 1
                continue
            if i > 0 and t > 0:
                # diagonal from (i - 1, t - 1): any last step
                b = pg[t - 1]
                bl = lg[t - 1]
                if ph[t - 1] < b:
                    b = ph[t - 1]
                    bl = lh[t - 1]
                if pv[t - 1] < b:
                    b = pv[t - 1]
                    bl = lv[t - 1]
                if b < inf:
                    cg[t] = b + 2.0 * d
                    mg[t] = bl + 1
            if t > 0:
                # (0, 1) from (i, t - 1): its last step was not (0, 1)
                b = cg[t - 1]
                bl = mg[t - 1]
                if cv[t - 1] < b:
                    b = cv[t - 1]
                    bl = mv[t - 1]
                if b < inf:
                    ch[t] = b + d
                    mh[t] = bl + 1
            if i > 0:
                # (1, 0) from (i - 1, t): its last step was not (1, 0)
                b = pg[t]
                bl = lg[t]
                if ph[t] < b:
                    b = ph[t]
                    bl = lh[t]
                if b < inf:
                    cv[t] = b + d
                    mv[t] = bl + 1
        pg, cg = cg, pg
        ph, ch = ch, ph
        pv, cv = cv, pv
        lg, mg = mg, lg
        lh, mh = mh, lh
        lv, mv = mv, lv
    best = inf
    best_t = -1
    best_len = 0
    for t in range(max(lo[q - 1], (q + 1) // 2 - 1), min(hi[q - 1], width - 1) + 1):
        c = pg[t]
        ln = lg[t]
        if ph[t] < c:
            c = ph[t]
            ln = lh[t]
        if pv[t] < c:
            c = pv[t]
            ln = lv[t]
        if c < inf:
            x = c / (q + t + 1)
            if x < best:
                best = x
                best_t = t
                best_len = ln
    out[0] = best
    out[1] = best_t
    out[2] = best_len


@njit(cache=True, nogil=True)
def _dtw_starts(dm, col0, starts, widths, lo, hi, out):
    """_dtw_start for each start: its columns are dm[:, starts[s] - col0 :]."""
    q = dm.shape[0]
    tmp = np.empty(3)
    work = (np.empty((6, 2 * q)), np.zeros((6, 2 * q), np.int64))
    for s in range(starts.shape[0]):
        c = starts[s] - col0
        _dtw_start(dm[:, c:c + widths[s]], lo, hi, widths[s], work, tmp)
        out[s, 0] = tmp[0]
        out[s, 1] = tmp[1]
        out[s, 2] = tmp[2]


@njit(cache=True, nogil=True)
def _nms(order, starts, ends, k, max_overlap, picked):
    """Greedy non-maximum suppression: walk ``order`` (best first) and keep a candidate when
    it overlaps every kept one by at most max_overlap of the shorter (rows; clips never
    share rows). Returns how many were kept (<= k) into picked."""
    n = 0
    for p in range(order.shape[0]):
        c = order[p]
        a, b = starts[c], ends[c]
        ok = True
        for m in range(n):
            o = picked[m]
            inter = min(b, ends[o]) - max(a, starts[o]) + 1
            if inter > 0 and inter > max_overlap * min(b - a + 1, ends[o] - starts[o] + 1):
                ok = False
                break
        if ok:
            picked[n] = c
            n += 1
            if n == k:
                break
    return n


@njit(cache=True, nogil=True)
def _block_bounds_kernel(blb, block, lo, hi, first, last, cmin, out):
    """out[b] = a lower bound of the normalised cost of every start in block b.

    Row term: each query frame i is entered once, at an offset in [lo[i], hi[i]] from the
    start, weight 1, so it costs at least the least block bound over the blocks those columns
    can fall in. Column term: each segment frame is entered once, weight 1: at least M times
    the least bound over query frames and the blocks the segment can span (cmin). With the
    row term R and c that least column bound, (R + M c) / (Q + M) is monotone in M: its
    minimum over ceil(Q/2) <= M <= 2Q is at an end. Blocks with no start get inf."""
    q = blb.shape[0]
    nb = blb.shape[1]
    m_lo = (q + 1) // 2
    m_hi = 2 * q
    for b in range(nb):
        if first[b] > last[b]:
            out[b] = np.inf
            continue
        r = 0.0
        for i in range(q):
            c0 = (first[b] + lo[i]) // block
            c1 = min(nb - 1, (last[b] + hi[i]) // block)
            m = np.inf
            for c in range(c0, c1 + 1):
                if blb[i, c] < m:
                    m = blb[i, c]
            if m == np.inf:
                m = 0.0
            r += m
        c1 = min(nb - 1, (last[b] + 2 * q - 1) // block)
        cm = np.inf
        for c in range(first[b] // block, c1 + 1):
            if cmin[c] < cm:
                cm = cmin[c]
        if cm == np.inf:
            cm = 0.0
        out[b] = min((r + m_lo * cm) / (q + m_lo), (r + m_hi * cm) / (q + m_hi))


# ---------------------------------------------------------------------------------------
# The search, on rows
# ---------------------------------------------------------------------------------------

@dataclass
class SegmentRows:
    """The result on rows: start / end rows (inclusive), normalised cost, path cell count."""

    start: np.ndarray
    end: np.ndarray
    cost: np.ndarray
    length: np.ndarray
    n_exact_cells: int = 0      # exact frame distances the search computed
    n_bounded_cells: int = 0    # per-pair lower bounds it computed
    n_exact_starts: int = 0     # starts whose DTW ran on exact distances


def _candidate_starts(q: int, clips: Sequence[tuple[int, int]], excluded: tuple[int, int] | None):
    """(starts, clip end row + 1 of each) of every admissible start (rows), ascending."""
    starts, stops = [], []
    m_lo = shortest(q)
    for r0, r1 in clips:
        if excluded is not None and (r0, r1) == tuple(excluded):
            continue
        s = np.arange(r0, r1 - m_lo + 1, dtype=np.int64)
        starts.append(s)
        stops.append(np.full(len(s), r1, dtype=np.int64))
    if not starts:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(starts), np.concatenate(stops)


def _check_clips(clips, n: int) -> list[tuple[int, int]]:
    out = []
    prev = 0
    for r0, r1 in clips:
        r0, r1 = int(r0), int(r1)
        if not (prev <= r0 <= r1 <= n):
            raise InputError(f"clip rows {r0}..{r1} are not ordered, disjoint ranges within 0..{n}")
        out.append((r0, r1))
        prev = r1
    return out


class _Cells:
    """Values of (query frame, row) cells computed once, kept in chunks of rows (NaN: not
    yet computed), read and filled as dense (Q, rows) windows."""

    def __init__(self, q: int, fn):
        self.q, self.fn = q, fn
        self.chunks: dict[int, np.ndarray] = {}
        self.computed = 0

    def gather(self, r0: int, r1: int) -> np.ndarray:
        out = np.full((self.q, r1 - r0), np.nan)
        for c in range(r0 // _CHUNK, (r1 - 1) // _CHUNK + 1):
            arr = self.chunks.get(c)
            if arr is not None:
                a, b = max(r0, c * _CHUNK), min(r1, (c + 1) * _CHUNK)
                out[:, a - r0:b - r0] = arr[:, a - c * _CHUNK:b - c * _CHUNK]
        return out

    def keep(self, r0: int, dm: np.ndarray) -> None:
        r1 = r0 + dm.shape[1]
        for c in range(r0 // _CHUNK, (r1 - 1) // _CHUNK + 1):
            arr = self.chunks.get(c)
            if arr is None:
                arr = self.chunks[c] = np.full((self.q, _CHUNK), np.nan)
            a, b = max(r0, c * _CHUNK), min(r1, (c + 1) * _CHUNK)
            arr[:, a - c * _CHUNK:b - c * _CHUNK] = dm[:, a - r0:b - r0]


@njit(cache=True, nogil=True)
def _band_mask(lo, hi, starts, stops, r0, mask):
    """mask[i, r - r0] = True for every cell (i, r) in the band of one of ``starts``."""
    q = mask.shape[0]
    for s in range(starts.shape[0]):
        a = starts[s]
        for i in range(q):
            for r in range(a + lo[i], min(a + hi[i], stops[s] - 1) + 1):
                mask[i, r - r0] = True


@njit(cache=True, nogil=True)
def _envelope_starts(dm, col0, starts, widths, lo, hi, out):
    """out[s] = the envelope bound of start s on the cell values dm (NaN: not computed):
    (R + the least sum of column minima over an admissible length) / (Q + M), R the sum over
    query frames of their least cell in the band (each is entered once with weight 1), the
    column minimum over the computed cells of a column (each segment frame is entered once
    with weight 1; the rows it can be aligned with are among those). inf: no length fits."""
    q = dm.shape[0]
    ncol = dm.shape[1]
    cmin = np.empty(ncol)
    for j in range(ncol):
        m = np.inf
        for i in range(q):
            x = dm[i, j]
            if x == x and x < m:
                m = x
        cmin[j] = m if m < np.inf else 0.0
    m_lo = (q + 1) // 2
    for s in range(starts.shape[0]):
        c = starts[s] - col0
        w = widths[s]
        r = 0.0
        for i in range(q):
            m = np.inf
            for t in range(lo[i], min(hi[i], w - 1) + 1):
                if dm[i, c + t] < m:
                    m = dm[i, c + t]
            r += m if m < np.inf else 0.0
        best = np.inf
        acc = 0.0
        for t in range(w):
            acc += cmin[c + t]
            if t + 1 >= m_lo:
                x = (r + acc) / (q + t + 1)
                if x < best:
                    best = x
        out[s] = best


def _run_dtw(cells: _Cells, q, lo, hi, starts, stops, envelope: bool = False, complete: bool = False):
    """(len(starts), 3) DTW results (cost, end offset, cells) of sorted ``starts`` on the
    values of ``cells``, computing the missing band cells in one call of the measure; with
    ``envelope``, (len(starts),) envelope bounds instead (_envelope_starts). ``complete``:
    the band cells are known to be computed already.

    Starts closer than 2Q rows share one window of rows (and the cells of their bands)."""
    cut = np.flatnonzero((np.diff(starts) > 2 * q) | (np.diff(stops) != 0)) + 1
    groups = np.split(np.arange(len(starts)), cut)
    windows, need_q, need_r = [], [], []
    for g in groups:
        s, e = starts[g], stops[g]
        r0, r1 = int(s[0]), int(min(e[-1], s[-1] + 2 * q))
        dm = cells.gather(r0, r1)
        if complete:
            windows.append((g, r0, dm, None, None))
            continue
        mask = np.zeros((q, r1 - r0), dtype=bool)
        _band_mask(lo, hi, s, e, r0, mask)
        col, qi = np.nonzero((mask & np.isnan(dm)).T)     # by row: measures reuse a row's data
        windows.append((g, r0, dm, qi, col))
        need_q.append(qi)
        need_r.append(col + r0)
    if need_q:
        need_q, need_r = np.concatenate(need_q), np.concatenate(need_r)
        vals = cells.fn(need_q, need_r) if len(need_q) else np.zeros(0)
        cells.computed += len(vals)
    out = np.empty(len(starts)) if envelope else np.empty((len(starts), 3))
    at = 0
    for g, r0, dm, qi, col in windows:
        if qi is not None and len(qi):
            dm[qi, col] = vals[at:at + len(qi)]
            at += len(qi)
            cells.keep(r0, dm)
        widths = np.minimum(2 * q, stops[g] - starts[g])
        res = np.empty(len(g)) if envelope else np.empty((len(g), 3))
        if envelope:
            _envelope_starts(dm, r0, starts[g], widths, lo, hi, res)
        else:
            _dtw_starts(dm, r0, starts[g], widths, lo, hi, res)     # reads band cells only: no NaN
        out[g] = res
    return out


def _select(ev_cost, ev_start, ev_end, k, max_overlap):
    """Greedy NMS over the evaluated candidates (cost asc, start row asc)."""
    order = np.lexsort((ev_start, ev_cost))
    picked = np.empty(k, np.int64)
    n = _nms(order, ev_start, ev_end, k, max_overlap, picked)
    return picked[:n]


def brute_force_rows(measure: FrameMeasure, clips: Sequence[tuple[int, int]], k: int = 10,
                     excluded: tuple[int, int] | None = None, max_overlap: float = MAX_OVERLAP,
                     n_rows: int | None = None) -> SegmentRows:
    """The reference: every start's DTW on the exact distances of all its band cells, then
    NMS. ``clips`` are half-open row ranges (r0, r1); ``excluded`` one of them, left out."""
    q = int(measure.n_query)
    n = n_rows if n_rows is not None else max([r1 for _, r1 in clips] + [0])
    clips = _check_clips(clips, n)
    lo, hi = band_limits(q)
    starts, stops = _candidate_starts(q, clips, excluded)
    if not len(starts):
        return SegmentRows(*(np.zeros(0, t) for t in (np.int64, np.int64, float, np.int64)))
    cells = _Cells(q, measure.distances)
    res = _run_dtw(cells, q, lo, hi, starts, stops)
    ok = res[:, 1] >= 0
    starts, res = starts[ok], res[ok]
    ends = starts + res[:, 1].astype(np.int64)
    pick = _select(res[:, 0], starts, ends, int(k), max_overlap)
    return SegmentRows(starts[pick], ends[pick], res[pick, 0], res[pick, 2].astype(np.int64),
                       n_exact_cells=cells.computed, n_exact_starts=len(starts))


def top_rows(measure: FrameMeasure, clips: Sequence[tuple[int, int]], k: int = 10,
             excluded: tuple[int, int] | None = None, max_overlap: float = MAX_OVERLAP,
             n_rows: int | None = None) -> SegmentRows:
    """The same result as :func:`brute_force_rows`, computing few exact distances.

    Best first over three levels of lower bounds on a start's cost (docs/ALGORITHM.md):
    blocks of starts by the envelope of the measure's block bounds, single starts by the DTW
    on the per-pair lower bounds (never above the exact DTW: the DP is monotone in its cell
    costs), and exact starts. It stops when nothing
    left unevaluated can rank before the k-th result (cost, start row): such a candidate
    cannot change greedy NMS's first k picks.
    """
    import heapq

    q = int(measure.n_query)
    k = int(k)
    n = n_rows if n_rows is not None else max([r1 for _, r1 in clips] + [0])
    clips = _check_clips(clips, n)
    lo, hi = band_limits(q)
    starts, stops = _candidate_starts(q, clips, excluded)
    if not len(starts):
        return SegmentRows(*(np.zeros(0, t) for t in (np.int64, np.int64, float, np.int64)))
    block = int(measure.block)
    blb = np.ascontiguousarray(measure.block_lower_bounds(), dtype=np.float64)
    nb = blb.shape[1]
    blk_of = starts // block
    first = np.full(nb, np.iinfo(np.int64).max, np.int64)
    last = np.full(nb, -1, np.int64)
    np.minimum.at(first, blk_of, starts)
    np.maximum.at(last, blk_of, starts)
    bb = np.empty(nb)
    _block_bounds_kernel(blb, block, lo, hi, first, last, blb.min(axis=0), bb)
    start_pos = np.searchsorted(starts, np.arange(nb + 1) * block)

    # The queue: (bound, first start row, level, id). Level 1: a block by its envelope bound
    # on block bounds; 2: a start by its envelope bound on per-pair bounds; 3: a start by its
    # DTW on per-pair bounds; popping a level-3 start evaluates it exactly.
    live = np.flatnonzero(np.isfinite(bb))
    heap = list(zip(bb[live].tolist(), first[live].tolist(), [1] * len(live), live.tolist()))
    heapq.heapify(heap)
    lb_cells = _Cells(q, measure.lower_bounds)
    ex_cells = _Cells(q, measure.distances)
    ev_cost, ev_start, ev_end, ev_len = [], [], [], []
    cost = np.zeros(0)
    start_rows = np.zeros(0, np.int64)
    picked = np.zeros(0, np.int64)
    batch = {1: _BLOCK_BATCH, 2: _BLOCK_BATCH, 3: _START_BATCH}
    while heap:
        top = heap[0]
        if len(picked) == k:
            c_k, a_k = cost[picked[-1]], start_rows[picked[-1]]
            if top[0] > c_k or (top[0] == c_k and top[1] > a_k):
                break
        level = top[2]
        items = []
        while heap and heap[0][2] == level and len(items) < batch[level]:
            items.append(heapq.heappop(heap))
        ids = np.array(sorted(it[3] for it in items), dtype=np.int64)
        bound = dict((it[3], it[0]) for it in items)
        if level == 1:
            sel = np.concatenate([np.arange(start_pos[b], start_pos[b + 1]) for b in ids])
            env = _run_dtw(lb_cells, q, lo, hi, starts[sel], stops[sel], envelope=True)
            floor = np.repeat([bound[b] for b in ids.tolist()], start_pos[ids + 1] - start_pos[ids])
            for j in np.flatnonzero(env < np.inf).tolist():
                heapq.heappush(heap, (max(float(env[j]), float(floor[j])), int(starts[sel[j]]), 2, int(sel[j])))
        elif level == 2:
            res = _run_dtw(lb_cells, q, lo, hi, starts[ids], stops[ids], complete=True)   # cells from level 1
            for j in np.flatnonzero(res[:, 1] >= 0).tolist():
                heapq.heappush(heap, (max(float(res[j, 0]), bound[int(ids[j])]), int(starts[ids[j]]), 3,
                                      int(ids[j])))
        else:
            res = _run_dtw(ex_cells, q, lo, hi, starts[ids], stops[ids])
            ok = np.flatnonzero(res[:, 1] >= 0)
            ev_cost.append(res[ok, 0])
            ev_start.append(starts[ids[ok]])
            ev_end.append(starts[ids[ok]] + res[ok, 1].astype(np.int64))
            ev_len.append(res[ok, 2].astype(np.int64))
            cost, start_rows = np.concatenate(ev_cost), np.concatenate(ev_start)
            picked = _select(cost, start_rows, np.concatenate(ev_end), k, max_overlap)
    if not ev_cost:
        return SegmentRows(*(np.zeros(0, t) for t in (np.int64, np.int64, float, np.int64)),
                           n_bounded_cells=lb_cells.computed)
    ends, lengths = np.concatenate(ev_end), np.concatenate(ev_len)
    return SegmentRows(start_rows[picked], ends[picked], cost[picked], lengths[picked],
                       n_exact_cells=ex_cells.computed, n_bounded_cells=lb_cells.computed,
                       n_exact_starts=len(cost))


# ---------------------------------------------------------------------------------------
# On an index
# ---------------------------------------------------------------------------------------

def _clip_ranges(index: Index) -> list[tuple[int, int]]:
    return [(c.first_row, c.first_row + c.n_indexed) for c in index.clips]


def _excluded(index: Index, exclude_clip) -> tuple[int, int] | None:
    rows = excluded_rows(index, exclude_clip)
    return None if rows is None else (rows.start, rows.stop)


def _segments(index: Index, r: SegmentRows) -> list[Segment]:
    seconds = index.frame_seconds
    out = []
    for a, b, cost, ln in zip(r.start, r.end, r.cost, r.length):
        clip = index.clips[int(index.frame_clip[a])]
        out.append(Segment(clip=clip.name, start=int(index.frame_number[a]), end=int(index.frame_number[b]),
                           start_time=float(seconds[a]), end_time=float(seconds[b]), start_row=int(a),
                           end_row=int(b), score=float(1.0 - cost), distance=float(cost), length=int(ln)))
    return out


def _check_k(k) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise InputError(f"k must be a positive integer, got {k!r}")
    return int(k)


def search_segments(index: Index, query: TangleTable | None = None, k: int = 10, swap: bool = False,
                    mirror: bool = False, exclude_clip: str | int | None = None,
                    measure: FrameMeasure | None = None, max_overlap: float = MAX_OVERLAP,
                    similarity: str = "graded") -> list[Segment]:
    """The k segments of ``index`` most like the Q frames of ``query``, best first.

    ``measure`` replaces the topology measure of ``query`` (then ``query``, ``swap``,
    ``mirror`` and ``similarity`` are not used); ``similarity``: the frame measure's, as for
    :func:`tangleidx.search.search`. Exact: the segments and values of :func:`brute_force_segments`.
    """
    k = _check_k(k)
    measure = measure if measure is not None else TopologyMeasure(index, query, swap, mirror, similarity)
    r = top_rows(measure, _clip_ranges(index), k, _excluded(index, exclude_clip), max_overlap, index.n_frames)
    return _segments(index, r)


def brute_force_segments(index: Index, query: TangleTable | None = None, k: int = 10, swap: bool = False,
                         mirror: bool = False, exclude_clip: str | int | None = None,
                         measure: FrameMeasure | None = None, max_overlap: float = MAX_OVERLAP,
                         similarity: str = "graded") -> list[Segment]:
    """The reference for :func:`search_segments`: the DTW of every start on exact distances."""
    k = _check_k(k)
    measure = measure if measure is not None else TopologyMeasure(index, query, swap, mirror, similarity)
    r = brute_force_rows(measure, _clip_ranges(index), k, _excluded(index, exclude_clip), max_overlap,
                         index.n_frames)
    return _segments(index, r)


# ---------------------------------------------------------------------------------------
# Spans
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SpanQuery:
    """A resolved SPAN: ``table`` (TangleTable of its Q frames), ``label`` (the SPAN text),
    ``clip`` (the indexed clip's name, or None for a pair of files), frames ``start``..``end``
    (inclusive, as in the files) and their times in seconds."""

    table: TangleTable
    label: str
    clip: str | None
    start: int
    end: int
    start_time: float
    end_time: float


def resolve_span(index: Index, text: str, skeleton_map=None) -> SpanQuery:
    """The :class:`SpanQuery` of SPAN ``text`` (:func:`tangleidx.refs.parse_span`'s forms
    ``CLIP:START-END``, ``CLIP@T0-T1``, and ``A.bvh,B.bvh:START-END`` for files outside the
    index): for an indexed clip its indexed frames in the range, for files the range
    described with the index's threshold. RefError (one line) when it does not fit."""
    from .refs import pair_of_files, parse_span

    parsed = parse_span(text)
    names = {c.name for c in index.clips}
    pair = None if parsed.clip in names else pair_of_files(parsed.clip)
    if pair is not None:
        return _files_span(index, parsed, pair, skeleton_map)
    c = index.clip(parsed.clip)
    rows = np.arange(c.first_row, c.first_row + c.n_indexed)
    frames = index.frame_number[rows]
    if parsed.start is not None:
        lo, hi = parsed.start, parsed.end
        if hi > c.n_frames - 1:
            raise RefError(f"SPAN {text!r}: frame {hi} is out of range: clip {c.name!r} has frames "
                                  f"0..{c.n_frames - 1}")
        inside = rows[(frames >= lo) & (frames <= hi)]
    else:
        r0, r1 = index.row_at_seconds(c.name, parsed.t0), index.row_at_seconds(c.name, parsed.t1)
        inside = np.arange(r0, r1 + 1)
    if not len(inside):
        raise RefError(f"SPAN {text!r}: no indexed frame of clip {c.name!r} in the range "
                              f"(stride {index.params.stride})")
    seconds = index.frame_seconds
    return SpanQuery(index.table.take(inside), str(text).strip(), c.name, int(index.frame_number[inside[0]]),
                     int(index.frame_number[inside[-1]]), float(seconds[inside[0]]), float(seconds[inside[-1]]))


def _files_span(index: Index, parsed, pair, skeleton_map) -> SpanQuery:
    import math
    from pathlib import Path

    from .descriptor import describe
    from .sources import load_pair

    text = parsed.text
    paths = [Path(p).expanduser() for p in pair]
    for p in paths:
        if not p.is_file():
            raise RefError(f"SPAN {text!r}: file {str(p)!r} not found")
    clip = load_pair(paths[0], paths[1], skeleton_map)
    n, ft = clip.n_frames, clip.frame_time
    if parsed.start is not None:
        f0, f1 = parsed.start, parsed.end
    else:
        f0, f1 = (int(math.floor(t / ft + 0.5 - 1e-9)) for t in (parsed.t0, parsed.t1))
    if not 0 <= f0 <= f1 < n:
        raise RefError(f"SPAN {text!r}: frames {f0}..{f1} are out of range: the pair has frames 0..{n - 1}")
    table = describe(clip.pos_a[f0:f1 + 1], clip.pos_b[f0:f1 + 1], threshold=index.params.threshold)
    return SpanQuery(table, str(text).strip(), None, f0, f1, f0 * ft, f1 * ft)
