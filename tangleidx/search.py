"""Exact top-k query by example over an index.

In: an opened :class:`~tangleidx.index.Index` and a query TangleTable of one frame. Out: the k
indexed frames most similar to it (:class:`Hit` list, best first), exactly those that comparing
the query with every frame through :func:`tangleidx.distance.similarities` would rank first
(similarity descending, ties by row ascending), with the same similarity and distance values.

How it avoids computing most edit distances (s = 1 - D / (Mq + Mc); every bound below is an
upper bound on s, so a frame whose bound cannot beat the current k-th best is never needed):

1. Mass bound, over all N frames. The edit distance of one path pair is at least the
   difference of the two lists' masses, so ``D >= sum_pp |mq - mc|``; with
   ``|x - y| = x + y - 2 min(x, y)`` that is ``Mq + Mc - 2 sum_pp min(mq, mc)``, and only the
   query's non-zero path pairs enter the sum: one compiled pass reads just those columns of the
   index's column-major float32 mass. With ``swap`` / ``mirror`` it is the largest over the
   query's variants (:func:`tangleidx.distance.query_variants`).
2. Class bound, on the frames the mass bound lets through. Inside a path pair, substituting an
   element costs ``||g1| - |g2||`` or more when both have the same (kind, twist, sign of GLI) and
   ``|g1| + |g2|`` otherwise, like a deletion plus an insertion; so splitting the mass by those
   24 classes gives the tighter ``D >= Mq + Mc - 2 sum_class min(Q, C)``. It reads the frame's
   elements, a fraction of the cost of an edit distance.
3. Exact similarities, in blocks, best class bound first.

The three run as a best-first search by levels: take the next ~m frames of highest mass bound,
class-bound them into a pool, evaluate the pool's best while its bound reaches the mass bound
of the frames not yet taken, double m, repeat until no frame is left that could beat the k-th
best (s_k, row r_k): that needs a bound > s_k, or == s_k and a row < r_k. Frames with
M = 0 against an untangled query have s = 1 exactly and bound 1, so ties go by row. A slack of
1e-6 + 3e-5 (Mq + Mc) on every bound covers the float32 rounding of stored masses and sums.

``min_similarity`` keeps hits with s >= min_similarity (and prunes frames whose bound is
below it); ``exclude_clip`` drops every frame of one clip (e.g. the query's own).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from . import body
from .distance import query_variants, similarities
from .errors import InputError
from .index import Index
from .tanglelist import TangleTable

SLACK_ABS = 1e-6
SLACK_REL = 3e-5
GONE = -2.0          # mass bound of a row out of the race (excluded, or already class-bounded)
FIRST_LEVEL = 2048   # frames class-bounded in the first level (doubles per level)
BLOCK = 256          # frames per exact evaluation
SAMPLE_STRIDE = 64   # every SAMPLE_STRIDE-th bound sets the cut of the next level
N_CLASSES = 24       # element classes of the class bound: kind (4) x twist (3) x sign (2)
KEY_SPACE = body.N_PATH_PAIRS * N_CLASSES


@dataclass(frozen=True)
class Hit:
    """One result: ``row`` in the index, ``clip`` name, ``frame`` number in the clip's files
    (0-based), ``time`` in seconds, ``similarity`` in [0, 1], ``distance`` D (GLI units)."""

    row: int
    clip: str
    frame: int
    time: float
    similarity: float
    distance: float


# ---------------------------------------------------------------------------------------
# Compiled kernels
# ---------------------------------------------------------------------------------------

@njit(cache=True, nogil=True, fastmath=True)
def _mass_bound_kernel(mass_cols, total, cols, qvals, starts, qtotal, slack_abs, slack_rel, out):
    """out[i] = max over variants v of the mass bound of row i.

    mass_cols (100, N) float32; total (N,) float64 = each row's M; variant v's non-zero path
    pairs are cols[starts[v]:starts[v+1]] with masses qvals[...] and total qtotal[v]. With
    I = sum_p min(mq_p, mc_p), 1 - (Mq + Mc - 2 I - slack) / (Mq + Mc) is
    (2 I + slack_abs) / (Mq + Mc) + slack_rel, capped at 1, and 1 when Mq + Mc = 0. I is
    summed in float32 (<= 100 terms: relative error < 1e-5, inside the slack).
    """
    n = mass_cols.shape[1]
    block = 2048
    inter = np.empty(block, dtype=np.float32)
    best = np.empty(block, dtype=np.float64)
    for r0 in range(0, n, block):
        r1 = min(n, r0 + block)
        w = r1 - r0
        best[:] = 0.0
        for v in range(len(qtotal)):
            inter[:] = 0.0
            for c in range(starts[v], starts[v + 1]):
                col = mass_cols[cols[c], r0:r1]
                q = np.float32(qvals[c])
                for i in range(w):
                    inter[i] += min(col[i], q)
            mq = qtotal[v]
            for i in range(w):
                denom = mq + total[r0 + i]
                safe = denom if denom > 0.0 else 1.0
                x = (2.0 * inter[i] + slack_abs) / safe + slack_rel
                x = x if denom > 0.0 else 1.0
                best[i] = max(best[i], min(x, 1.0))
        out[r0:r1] = best[:w]


@njit(cache=True, nogil=True)
def _class_bound_kernel(rows, offsets, element_class, gli, total, lut, qmass, qtotal,
                        slack_abs, slack_rel, out):
    """out[j] = max over variants of the class bound of row rows[j].

    element_class (E,) is ``24 * path_pair + 6 * kind + 2 * twist + (gli < 0)``; lut (V, 2400)
    maps it to the variant's slot (-1 when the query has no mass in that class); qmass (V, S)
    holds the variant's class masses, qtotal (V,) its M.
    """
    n_var = qtotal.shape[0]
    width = qmass.shape[1]
    acc = np.zeros(width)
    for j in range(rows.shape[0]):
        r = rows[j]
        e0 = offsets[r]
        e1 = offsets[r + 1]
        mc = total[r]
        best = 0.0
        for v in range(n_var):
            for t in range(width):
                acc[t] = 0.0
            for e in range(e0, e1):
                slot = lut[v, element_class[e]]
                if slot >= 0:
                    acc[slot] += abs(gli[e])
            inter = 0.0
            for t in range(width):
                a = acc[t]
                b = qmass[v, t]
                inter += a if a < b else b
            denom = qtotal[v] + mc
            x = 1.0
            if denom > 0.0:
                x = (2.0 * inter + slack_abs) / denom + slack_rel
                if x > 1.0:
                    x = 1.0
            if x > best:
                best = x
        out[j] = best


@njit(cache=True, nogil=True)
def _take_level(ub, floor, full, s_k, r_k, cut, tie_limit):
    """Rows (ascending) still in the race (not GONE, bound >= floor and, when ``full``, able to
    beat (s_k, r_k)) whose bound is > cut, plus those == cut in row order up to tie_limit."""
    n = ub.shape[0]
    out = np.empty(n, dtype=np.int64)
    k = 0
    ties = 0
    for i in range(n):
        u = ub[i]
        if u == GONE or u < floor:
            continue
        if full and not (u > s_k or (u == s_k and i < r_k)):
            continue
        if u > cut:
            out[k] = i
            k += 1
        elif u == cut and ties < tie_limit:
            out[k] = i
            k += 1
            ties += 1
    return out[:k].copy()


# ---------------------------------------------------------------------------------------
# Bounds
# ---------------------------------------------------------------------------------------

def _variant_masses(variants: list[TangleTable]):
    cols, vals, starts, totals = [], [], [0], []
    for v in variants:
        e = int(v.offsets[1])
        pp = v.path_pair[:e].astype(np.int64)
        m = np.bincount(pp, weights=np.abs(v.gli[:e]), minlength=body.N_PATH_PAIRS)
        nz = np.flatnonzero(m > 0)
        cols.append(nz)
        vals.append(m[nz])
        starts.append(starts[-1] + len(nz))
        totals.append(float(np.abs(v.gli[:e]).sum()))
    return (np.concatenate(cols).astype(np.int64), np.concatenate(vals).astype(np.float64),
            np.array(starts, dtype=np.int64), np.array(totals, dtype=np.float64))


def _mass_bounds(index: Index, variants: list[TangleTable]) -> np.ndarray:
    cols, vals, starts, totals = _variant_masses(variants)
    out = np.empty(index.n_frames, dtype=np.float64)
    _mass_bound_kernel(index.mass_columns, index.total_mass, cols, vals, starts, totals,
                       SLACK_ABS, SLACK_REL, out)
    return out


def _element_classes(index: Index) -> np.ndarray:
    """uint16 (E,) class key of every element of the index, computed once and kept."""
    cached = getattr(index, "_search_element_class", None)
    if cached is None:
        t = index.table
        ok = (t.path_pair < body.N_PATH_PAIRS) & (t.kind < 4) & (t.twist < 3)
        key = (t.path_pair.astype(np.int32) * N_CLASSES + t.kind.astype(np.int32) * 6
               + t.twist.astype(np.int32) * 2 + (t.gli < 0))
        # A damaged element (verify reports it) must match no query class for the bound to
        # stay valid: it gets the key KEY_SPACE, whose LUT entry is always -1.
        cached = np.where(ok, key, KEY_SPACE).astype(np.uint16)
        index._search_element_class = cached
    return cached


def _class_tables(variants: list[TangleTable]):
    """(lut int32 (V, 2401), qmass float64 (V, S), qtotal (V,)) of the query variants."""
    per = []
    for v in variants:
        e = int(v.offsets[1])
        g = v.gli[:e]
        key = (v.path_pair[:e].astype(np.int64) * N_CLASSES + v.kind[:e].astype(np.int64) * 6
               + v.twist[:e].astype(np.int64) * 2 + (g < 0))
        uniq, inv = np.unique(key, return_inverse=True)
        per.append((uniq, np.bincount(inv, weights=np.abs(g), minlength=len(uniq)), float(np.abs(g).sum())))
    width = max([1] + [len(u) for u, _, _ in per])
    lut = np.full((len(variants), KEY_SPACE + 1), -1, dtype=np.int32)
    qmass = np.zeros((len(variants), width))
    qtotal = np.zeros(len(variants))
    for i, (uniq, mass, tot) in enumerate(per):
        lut[i, uniq] = np.arange(len(uniq))
        qmass[i, : len(uniq)] = mass
        qtotal[i] = tot
    return lut, qmass, qtotal


def _class_bounds(index: Index, tables, rows: np.ndarray) -> np.ndarray:
    lut, qmass, qtotal = tables
    out = np.empty(len(rows))
    t = index.table
    _class_bound_kernel(np.ascontiguousarray(rows, dtype=np.int64), t.offsets, _element_classes(index),
                        t.gli, index.total_mass, lut, qmass, qtotal, SLACK_ABS, SLACK_REL, out)
    return out


def similarity_bounds(index: Index, query: TangleTable, swap: bool = False, mirror: bool = False,
                      rows=None, kind: str = "mass") -> np.ndarray:
    """Upper bounds on the similarity of frames ``rows`` (default all) to ``query``, float64.

    ``kind="mass"``: the path-pair mass bound; ``kind="class"``: the tighter per-class bound.
    Neither is ever below the exact similarity.
    """
    _check_query(query, 1)
    variants = query_variants(query, swap, mirror)
    if kind == "mass":
        out = _mass_bounds(index, variants)
        return out if rows is None else out[np.asarray(rows, dtype=np.int64)]
    if kind == "class":
        rows = np.arange(index.n_frames) if rows is None else np.asarray(rows, dtype=np.int64)
        return _class_bounds(index, _class_tables(variants), rows)
    raise InputError(f"unknown bound kind {kind!r} (mass or class)")


# ---------------------------------------------------------------------------------------
# Search
# ---------------------------------------------------------------------------------------

def _check_query(query: TangleTable, k: int) -> None:
    if not isinstance(query, TangleTable) or query.n_frames != 1:
        raise InputError(f"the query must be a TangleTable of 1 frame, got "
                         f"{getattr(query, 'n_frames', type(query).__name__)} frames")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise InputError(f"k must be a positive integer, got {k!r}")


def _excluded_rows(index: Index, exclude_clip) -> slice | None:
    if exclude_clip is None:
        return None
    if isinstance(exclude_clip, (int, np.integer)) and not isinstance(exclude_clip, bool):
        if not 0 <= int(exclude_clip) < index.n_clips:
            raise InputError(f"exclude_clip {exclude_clip} is not a clip id (0..{index.n_clips - 1})")
        c = index.clips[int(exclude_clip)]
    else:
        c = index.clip(str(exclude_clip))
    return slice(c.first_row, c.first_row + c.n_indexed)


class _TopK:
    """The k best (similarity desc, row asc) seen so far, all >= floor."""

    def __init__(self, k: int, floor: float):
        self.k, self.floor = k, floor
        self.s = np.zeros(0)
        self.d = np.zeros(0)
        self.r = np.zeros(0, dtype=np.int64)

    def add(self, rows: np.ndarray, s: np.ndarray, d: np.ndarray) -> None:
        keep = s >= self.floor
        self.s = np.concatenate([self.s, s[keep]])
        self.d = np.concatenate([self.d, d[keep]])
        self.r = np.concatenate([self.r, rows[keep]])
        order = np.lexsort((self.r, -self.s))[: self.k]
        self.s, self.d, self.r = self.s[order], self.d[order], self.r[order]

    @property
    def full(self) -> bool:
        return len(self.s) == self.k

    def could_beat(self, bounds: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Which (bound, row) could still enter the top k."""
        ok = bounds >= self.floor
        if self.full:
            s_k, r_k = self.s[-1], self.r[-1]
            ok &= (bounds > s_k) | ((bounds == s_k) & (rows < r_k))
        return ok

    def state(self) -> tuple[bool, float, int]:
        return (True, float(self.s[-1]), int(self.r[-1])) if self.full else (False, 0.0, 0)


def _level_cut(ub: np.ndarray, top: _TopK, m: int) -> tuple[float, int]:
    """(cut, tie_limit) so that _take_level takes about the m best rows still in the race;
    cut = -inf takes them all. A sample of every SAMPLE_STRIDE-th row sets the cut."""
    sample = ub[::SAMPLE_STRIDE]
    rows = np.arange(0, len(ub), SAMPLE_STRIDE)
    sample = sample[(sample != GONE) & top.could_beat(sample, rows)]
    want = max(1, m // SAMPLE_STRIDE)
    if len(sample) <= want:
        return -np.inf, 0
    return float(np.partition(sample, len(sample) - want)[len(sample) - want]), m


def search(index: Index, query: TangleTable, k: int = 10, swap: bool = False, mirror: bool = False,
           min_similarity: float | None = None, exclude_clip: str | int | None = None) -> list[Hit]:
    """The k frames of ``index`` most similar to the single frame of ``query``, best first.

    Exact: the same frames, order and values as :func:`brute_force` (similarity descending,
    ties by row ascending). Fewer than k hits come back when the index (minus ``exclude_clip``)
    is smaller or ``min_similarity`` (inclusive) leaves fewer.
    """
    _check_query(query, k)
    k = int(k)
    if index.n_frames == 0:
        return []
    floor = -np.inf if min_similarity is None else float(min_similarity)
    if np.isnan(floor):
        raise InputError("min_similarity is NaN")
    table = index.table
    variants = query_variants(query, swap, mirror)
    tables = _class_tables(variants)
    ub = _mass_bounds(index, variants)
    excluded = _excluded_rows(index, exclude_clip)
    if excluded is not None:
        ub[excluded] = GONE
    top = _TopK(k, floor)
    pool_rows = np.zeros(0, dtype=np.int64)     # class-bounded, not yet evaluated
    pool_bounds = np.zeros(0)
    m = max(FIRST_LEVEL, 8 * k)
    while True:
        cut, ties = _level_cut(ub, top, m)
        level = _take_level(ub, floor, *top.state(), cut, ties)
        rest = cut if len(level) else -np.inf   # no row left outside the pool has a higher bound
        if len(level):
            ub[level] = GONE
            b = _class_bounds(index, tables, level)
            keep = top.could_beat(b, level)
            pool_rows = np.concatenate([pool_rows, level[keep]])
            pool_bounds = np.concatenate([pool_bounds, b[keep]])
        # Evaluate the pool's best while they are at least as promising as anything not taken.
        while len(pool_rows) and pool_bounds.max() >= rest:
            if len(pool_rows) > BLOCK:
                pos = np.argpartition(-pool_bounds, BLOCK - 1)[:BLOCK]
            else:
                pos = np.arange(len(pool_rows))
            batch = pool_rows[pos]
            s, d = similarities(query, table, rows=batch, swap=swap, mirror=mirror)
            top.add(batch, s, d)
            left = np.ones(len(pool_rows), dtype=bool)
            left[pos] = False
            pool_rows, pool_bounds = pool_rows[left], pool_bounds[left]
            keep = top.could_beat(pool_bounds, pool_rows)
            pool_rows, pool_bounds = pool_rows[keep], pool_bounds[keep]
        if not len(level) and not len(pool_rows):
            break
        m *= 2
    return _hits(index, top.r, top.s, top.d)


def _hits(index: Index, rows, sims, dists) -> list[Hit]:
    seconds = index.frame_seconds
    return [Hit(row=int(r), clip=index.clips[int(index.frame_clip[r])].name, frame=int(index.frame_number[r]),
                time=float(seconds[r]), similarity=float(s), distance=float(d))
            for r, s, d in zip(rows, sims, dists)]


def brute_force(index: Index, query: TangleTable, k: int = 10, swap: bool = False, mirror: bool = False,
                min_similarity: float | None = None, exclude_clip: str | int | None = None,
                block: int = 65536) -> list[Hit]:
    """The reference scan: exact similarity of every frame, then the top k (the baseline)."""
    _check_query(query, k)
    n = index.n_frames
    table = index.table
    sims = np.empty(n)
    dists = np.empty(n)
    for r0 in range(0, n, block):
        r = np.arange(r0, min(n, r0 + block))
        sims[r], dists[r] = similarities(query, table, rows=r, swap=swap, mirror=mirror)
    ok = np.ones(n, dtype=bool)
    excl = _excluded_rows(index, exclude_clip)
    if excl is not None:
        ok[excl] = False
    if min_similarity is not None:
        ok &= sims >= float(min_similarity)
    rows = np.flatnonzero(ok)
    order = rows[np.lexsort((rows, -sims[rows]))][: int(k)]
    return _hits(index, order, sims[order], dists[order])


def query_from_row(index: Index, row: int) -> TangleTable:
    """The TangleTable (1 frame) of an indexed row, to use as a query."""
    return index.table.take([index._check_row(row)])
