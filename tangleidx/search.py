"""Exact top-k query by example over an index.

In: an opened :class:`~tangleidx.index.Index` and a query TangleTable of one frame. Out: the k
indexed frames most similar to it (:class:`Hit` list, best first), exactly those that comparing
the query with every frame through :func:`tangleidx.distance.similarities` would rank first
(similarity descending, ties by row ascending), with the same similarity and distance values.
The state every query reads is prepared once by a :class:`Searcher` per index and measure.
The bounds (mass, block, class, and the pose term's for the graded measure) and the
best-first search that make it exact without most edit distances: docs/MODULES.md
("search"); figures: docs/PERFORMANCE.md.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import body
from .distance import (check_similarity, graded_table, measure_constants, pose_distances, pose_similarity,
                       query_variants, similarity_bound, variant_similarities)
from .errors import InputError
from .index import Index
from .parallel import over_ranges
from .tanglelist import TangleTable, frame_masses, total_from_elements

OVER_MC = 1e-5       # relative excess of a float32 sum of column masses over the float64 M allowed for
MASS_BLOCK = 32      # rows per block of the block bound (and per tile of the quantised masses)
_BLOCKS_PER_THREAD = 1 << 11    # (the summary's kernels run on all cores past 2 x 65536 rows)
MASS_LEVELS = 65535  # quantised column masses are uint16 multiples of 2^-shift
FIRST_LEVEL = 2048   # rows (in blocks) mass-bounded in the first level (doubles per level)
CLASS_BATCH = 1024   # rows class-bounded at a time, best mass bound first
BLOCK = 256          # rows per exact evaluation
FIRST_BLOCK = 64     # rows of the first exact evaluation (at least 2k), before s_k is known
N_CLASSES = 24       # element classes of the class bound: kind (4) x twist (3) x sign (2)
KEY_SPACE = body.N_PATH_PAIRS * N_CLASSES
_CHUNK = 1024        # blocks per accumulation chunk of the block bound
_LEVELS_F = float(MASS_LEVELS)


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

@njit(cache=True, nogil=True)
def _block_top_kernel(offsets, path_pair, gli, total, block, block_top, mass_lo, mass_hi, b0, b1):
    """block_top[p, b] = the bits of the largest float32 mass of path pair p over the rows
    of block b; mass_lo / mass_hi[b] the smallest and largest M of the block; for blocks
    b0..b1 - 1. The masses come from the elements, row by row, as the index's float32 mass
    columns would hold them.

    A float32 mass >= 0 viewed as uint32: the bit patterns order as the values do, and every
    infinity or NaN (either sign) is above the largest finite one, so an integer max finds
    the largest mass, or a value that is not finite."""
    n_pp = block_top.shape[0]
    n = len(offsets) - 1
    acc = np.zeros(n_pp)
    as32 = np.zeros(1, dtype=np.float32)
    bits = as32.view(np.uint32)
    for b in range(b0, b1):
        r0 = b * block
        r1 = min(n, r0 + block)
        for p in range(n_pp):
            block_top[p, b] = 0
        for r in range(r0, r1):
            frame_masses(offsets, path_pair, gli, r, acc)
            for e in range(offsets[r], offsets[r + 1]):
                p = path_pair[e]
                if p < n_pp and acc[p] != 0.0:
                    as32[0] = acc[p]
                    block_top[p, b] = max(block_top[p, b], bits[0])
                    acc[p] = 0.0
        lo = total[r0]
        hi = total[r0]
        for r in range(r0 + 1, r1):
            lo = min(lo, total[r])
            hi = max(hi, total[r])
        mass_lo[b] = lo
        mass_hi[b] = hi


@njit(cache=True, nogil=True)
def _quantise_kernel(top_bits, scale, block_max):
    """block_max = min(MASS_LEVELS, ceil(scale * top)) of the block maxima (bit patterns, as
    _block_top_kernel gives them); MASS_LEVELS where the maximum is not finite. ceil is
    monotone: this is the largest of the block's rounded masses."""
    inf_bits = np.uint32(0x7F800000)
    top = top_bits.view(np.float32)
    for p in range(top_bits.shape[0]):
        for b in range(top_bits.shape[1]):
            level = _LEVELS_F
            if top_bits[p, b] < inf_bits:
                level = min(_LEVELS_F, np.ceil(np.float64(top[p, b]) * scale))
            block_max[p, b] = np.int32(level)


@njit(cache=True, nogil=True)
def _tiles_kernel(offsets, path_pair, gli, scale, block_max, tile_start, tiles, tile_pp, b0, b1):
    """The quantised masses of every (block, path pair) whose block maximum is not 0, block
    by block and by path pair within a block: tiles[k, i] = ceil(scale * m) of row i of the
    block, m its float32 mass (0 past the last row; MASS_LEVELS at most, also when not
    finite), tile_pp[k] the path pair. A path pair left out of a block has mass 0 on all
    its rows. For blocks b0..b1 - 1."""
    n_pp = block_max.shape[0]
    n = len(offsets) - 1
    block = tiles.shape[1]
    acc = np.zeros(n_pp)
    as32 = np.zeros(1, dtype=np.float32)
    slot = np.full(n_pp, -1, dtype=np.int64)
    for b in range(b0, b1):
        k = tile_start[b]
        for p in range(n_pp):          # path pairs ascending: each block's tiles in that order
            if block_max[p, b] != 0:
                tile_pp[k] = p
                slot[p] = k
                tiles[k, :] = 0
                k += 1
        r0 = b * block
        for r in range(r0, min(n, r0 + block)):
            frame_masses(offsets, path_pair, gli, r, acc)
            for e in range(offsets[r], offsets[r + 1]):
                p = path_pair[e]
                if p < n_pp and acc[p] != 0.0:
                    as32[0] = acc[p]
                    # min(L, NaN) is L: a mass that is not finite gets the largest level too.
                    tiles[slot[p], r - r0] = np.int32(min(_LEVELS_F, np.ceil(np.float64(as32[0]) * scale)))
                    acc[p] = 0.0
        for p in range(n_pp):
            slot[p] = -1


@njit(cache=True, nogil=True, inline="always")
def _add_variant_minima(inter, masses, count, e0, e1, uvar, uval):
    """inter[uvar[e], i] += min(masses[i], uval[e]) for e in e0..e1-1 and i < count: one
    stored column of quantised masses, read once for every variant that uses it."""
    for e in range(e0, e1):
        acc = inter[uvar[e]]
        q = uval[e]
        for i in range(count):
            c = np.int32(masses[i])
            acc[i] += c if c < q else q


@njit(cache=True, nogil=True)
def _mass_bound_rows(tiles, tile_pp, tile_start, total, n, blocks, upos, ustart, uvar, uval, qtotal, unit,
                     offset, pose_weight, floor, full, s_k, r_k, ex0, ex1):
    """(rows, bounds): the mass bound, max over the variants, of the rows of ``blocks`` that
    are outside [ex0, ex1), have a bound >= floor and, when ``full``, can beat (s_k, r_k).

    upos[p] is path pair p's place u in the union of the variants' path pairs (-1 if none
    has it); the variants using it, with their quantised masses, are
    uvar / uval[ustart[u]:ustart[u + 1]]. Each stored tile of a block (its path pairs that
    are not all 0) is read once for all the variants that use it; each variant's
    I = unit * sum min(q, tile) is exact integer arithmetic."""
    n_var = qtotal.shape[0]
    block = tiles.shape[1]
    rows = np.empty(blocks.shape[0] * block, dtype=np.int64)
    bounds = np.empty(blocks.shape[0] * block)
    inter = np.zeros((n_var, block), dtype=np.int32)
    k = 0
    for j in range(blocks.shape[0]):
        b = blocks[j]
        r0 = b * block
        w = min(n, r0 + block) - r0
        inter[:] = 0
        for t in range(tile_start[b], tile_start[b + 1]):
            u = upos[tile_pp[t]]
            if u < 0:
                continue
            _add_variant_minima(inter, tiles[t], block, ustart[u], ustart[u + 1], uvar, uval)
        for i in range(w):
            r = r0 + i
            if ex0 <= r < ex1:
                continue
            mc = total[r]
            best = 0.0
            for v in range(n_var):
                x = similarity_bound(qtotal[v] + mc - 2.0 * unit * inter[v, i], qtotal[v] + mc, offset, pose_weight)
                best = max(best, x)
            if best < floor or (full and not (best > s_k or (best == s_k and r < r_k))):
                continue
            rows[k] = r
            bounds[k] = best
            k += 1
    return rows[:k].copy(), bounds[:k].copy()


@njit(cache=True, nogil=True)
def _block_bound_kernel(block_max, mass_lo, mass_hi, ucols, ustart, uvar, uval, qtotal, ncols, unit, offset,
                        pose_weight, over, out):
    """out[b] = max over variants of the block bound of block b (see the module docstring).

    With Ib = unit * (the variant's sum of min(q, block_max)) and, for every row of the
    block, I <= min(Ib, Mc (1 + over) + ncols unit) (each of the variant's ncols quantised
    masses exceeds the float32 one by less than unit), the bound of a row of mass c is
    g(c) = similarity_bound(Mq + c - 2 min(Ib, c (1 + over) + ncols unit), Mq + c); over c in
    [mass_lo[b], mass_hi[b]], g is monotone on each side of the kink where both terms of the
    min agree (a ratio of two linear functions of c, clamped), so its largest value is at
    mass_lo, at the kink clamped to the interval, or at mass_hi."""
    nb = block_max.shape[1]
    n_var = qtotal.shape[0]
    inter = np.zeros((n_var, _CHUNK), dtype=np.int32)
    for b0 in range(0, nb, _CHUNK):
        w = min(nb, b0 + _CHUNK) - b0
        inter[:] = 0
        for u in range(ucols.shape[0]):
            _add_variant_minima(inter, block_max[ucols[u], b0:b0 + w], w, ustart[u], ustart[u + 1], uvar, uval)
        for i in range(w):
            lo = mass_lo[b0 + i]
            hi = mass_hi[b0 + i]
            best = 0.0
            for v in range(n_var):
                ib = unit * inter[v, i]
                extra = ncols[v] * unit
                mq = qtotal[v]
                kink = (ib - extra) / (1.0 + over)
                kink = lo if kink < lo else (hi if kink > hi else kink)
                for c in (lo, kink, hi):
                    x = similarity_bound(mq + c - 2.0 * min(ib, c * (1.0 + over) + extra), mq + c, offset,
                                         pose_weight)
                    best = max(best, x)
            out[b0 + i] = best


@njit(cache=True, nogil=True)
def _class_bound_kernel(rows, offsets, element_class, gli, total, lut, qmass, qtotal,
                        offset, pose_weight, out):
    """out[j, v] = the class bound of row rows[j] for variant v.

    element_class (E,) is ``24 * path_pair + 6 * kind + 2 * twist + (gli < 0)``; lut (V, 2401)
    maps it to the variant's slot, or to the spare last slot S - 1 when the query has no mass
    in that class; qmass (V, S) holds the variant's class masses (0 in the spare slot, so
    that min(C, 0) adds nothing there: no branch per element), qtotal (V,) its M.
    """
    n_var = qtotal.shape[0]
    width = qmass.shape[1]
    acc = np.zeros(width)
    for j in range(rows.shape[0]):
        r = rows[j]
        e0 = offsets[r]
        e1 = offsets[r + 1]
        mc = total[r]
        for v in range(n_var):
            for e in range(e0, e1):
                acc[lut[v, element_class[e]]] += abs(gli[e])
            inter = 0.0
            for t in range(width):
                a = acc[t]
                b = qmass[v, t]
                inter += a if a < b else b
                acc[t] = 0.0
            out[j, v] = similarity_bound(qtotal[v] + mc - 2.0 * inter, qtotal[v] + mc, offset, pose_weight)


# ---------------------------------------------------------------------------------------
# Bounds
# ---------------------------------------------------------------------------------------

class _MassSummary:
    """What the mass and block bounds read, computed once per opened index and block size B.

    Every row's path-pair masses (computed here from the elements, block by block, as the
    index's float32 mass columns would hold them, so those 400 bytes a row are never made)
    rounded up to multiples of ``unit = 2^-shift`` (the finest power of two
    whose multiples up to the largest mass fit MASS_LEVELS), as uint16 tiles of B rows:
    ``tiles`` (K, B) holds only the (block, path pair) tiles that are not all 0, block after
    block (``tile_start`` (nb + 1,)) and by path pair (``tile_pp`` (K,)) within a block, so a
    block's masses are contiguous and the ~80 % of tiles that are 0 take no memory (about
    40 MB at 10^6 synthetic frames). ``block_max`` uint16 (100, nb) is the largest rounded
    mass of each block and path pair, ``mass_lo`` / ``mass_hi`` float64 (nb,) the smallest
    and largest M of each block."""

    def __init__(self, t: TangleTable, total: np.ndarray, block: int):
        elements = (t.offsets, t.path_pair, t.gli)
        n = t.n_frames
        nb = -(-n // block)
        top_bits = np.empty((body.N_PATH_PAIRS, nb), dtype=np.uint32)
        self.mass_lo, self.mass_hi = np.empty(nb), np.empty(nb)
        over_ranges(_block_top_kernel, nb, *elements, total, block, top_bits, self.mass_lo, self.mass_hi,
                    min_items=_BLOCKS_PER_THREAD)
        top = top_bits.view(np.float32)
        largest = float(top.max(initial=0.0))
        if not np.isfinite(largest):     # a damaged file (verify reports it): scale by the finite masses
            largest = float(top[np.isfinite(top)].max(initial=0.0))
        shift = 0 if largest <= 0 else int(np.floor(np.log2(MASS_LEVELS / largest)))
        while largest * 2.0 ** shift > MASS_LEVELS:      # guard the rounding of log2
            shift -= 1
        self.block, self.n, self.shift, self.unit = block, n, shift, 2.0 ** -shift
        self.block_max = np.empty((body.N_PATH_PAIRS, nb), dtype=np.uint16)
        _quantise_kernel(top_bits, 2.0 ** shift, self.block_max)
        del top, top_bits
        self.tile_start = np.zeros(nb + 1, dtype=np.int64)
        np.cumsum(np.count_nonzero(self.block_max, axis=0), out=self.tile_start[1:])
        self.tiles = np.empty((int(self.tile_start[-1]), block), dtype=np.uint16)
        self.tile_pp = np.empty(int(self.tile_start[-1]), dtype=np.uint8)
        over_ranges(_tiles_kernel, nb, *elements, 2.0 ** shift, self.block_max, self.tile_start, self.tiles,
                    self.tile_pp, min_items=_BLOCKS_PER_THREAD)
        self.total = total


class _MassQuery:
    """The query variants' path-pair masses as the mass kernels take them: the union of the
    variants' non-zero path pairs, and per path pair the variants with their mass rounded up
    to the summary's unit (capped at MASS_LEVELS, beyond every stored mass)."""

    def __init__(self, variants: list[TangleTable], summary: _MassSummary, constants: tuple[float, float]):
        cols, var, vals, totals = [], [], [], []
        for i, v in enumerate(variants):
            e = int(v.offsets[1])
            pp = v.path_pair[:e].astype(np.int64)
            m = np.bincount(pp, weights=np.abs(v.gli[:e]), minlength=body.N_PATH_PAIRS)
            nz = np.flatnonzero(m > 0)
            cols.append(nz)
            var.append(np.full(len(nz), i, dtype=np.int64))
            vals.append(m[nz])
            totals.append(float(np.abs(v.gli[:e]).sum()))
        cols, var, vals = np.concatenate(cols), np.concatenate(var), np.concatenate(vals)
        order = np.lexsort((var, cols))                 # by path pair, then variant
        cols, var, vals = cols[order], var[order], vals[order]
        ucols, first = np.unique(cols, return_index=True)
        self.ucols = ucols.astype(np.int64)
        self.upos = np.full(body.N_PATH_PAIRS, -1, dtype=np.int64)
        self.upos[self.ucols] = np.arange(len(self.ucols))
        self.ustart = np.append(first, len(cols)).astype(np.int64)
        self.uvar = var.astype(np.int64)
        self.uval = np.minimum(np.ceil(vals * 2.0 ** summary.shift), MASS_LEVELS).astype(np.int32)
        self.qtotal = np.array(totals, dtype=np.float64)
        self.ncols = np.bincount(var, minlength=len(variants)).astype(np.float64)
        self.summary = summary
        self.constants = constants          # (offset, pose weight) of similarity_bound

    def args(self):
        return self.ucols, self.ustart, self.uvar, self.uval, self.qtotal


def _block_bounds(mq: _MassQuery) -> np.ndarray:
    sm = mq.summary
    out = np.empty(len(sm.mass_lo))
    _block_bound_kernel(sm.block_max, sm.mass_lo, sm.mass_hi, *mq.args(), mq.ncols, sm.unit, *mq.constants,
                        OVER_MC, out)
    return out


def _mass_bounds(mq: _MassQuery, blocks: np.ndarray, floor=-np.inf, state=(False, 0.0, 0),
                 excluded: slice | None = None):
    sm = mq.summary
    ex0, ex1 = (0, 0) if excluded is None else (excluded.start, excluded.stop)
    return _mass_bound_rows(sm.tiles, sm.tile_pp, sm.tile_start, sm.total, sm.n,
                            np.ascontiguousarray(blocks, dtype=np.int64), mq.upos, mq.ustart, mq.uvar, mq.uval,
                            mq.qtotal, sm.unit, *mq.constants, floor, *state, ex0, ex1)


def _element_classes(t: TangleTable) -> np.ndarray:
    """uint16 (E,) class key of every element of ``t``."""
    out = np.empty(len(t.gli), dtype=np.uint16)
    over_ranges(_element_class_kernel, len(out), t.path_pair, t.kind, t.twist, t.gli, out, min_items=1 << 20)
    return out


@njit(cache=True, nogil=True)
def _element_class_kernel(path_pair, kind, twist, gli, out, e0, e1):
    """out[e] = path_pair * N_CLASSES + kind * 6 + twist * 2 + (gli < 0) for e in e0..e1 - 1.
    A damaged element (verify reports it) must match no query class for the bound to stay
    valid: it gets the key KEY_SPACE, whose LUT entry is always the spare slot."""
    for e in range(e0, e1):
        if path_pair[e] < body.N_PATH_PAIRS and kind[e] < 4 and twist[e] < 3:
            out[e] = path_pair[e] * N_CLASSES + kind[e] * 6 + twist[e] * 2 + (1 if gli[e] < 0 else 0)
        else:
            out[e] = KEY_SPACE


def _class_tables(variants: list[TangleTable]):
    """(lut int32 (V, 2401), qmass float64 (V, S), qtotal (V,)) of the query variants; slot
    S - 1 is the spare one (mass 0) that every class without query mass maps to."""
    per = []
    for v in variants:
        e = int(v.offsets[1])
        g = v.gli[:e]
        key = (v.path_pair[:e].astype(np.int64) * N_CLASSES + v.kind[:e].astype(np.int64) * 6
               + v.twist[:e].astype(np.int64) * 2 + (g < 0))
        uniq, inv = np.unique(key, return_inverse=True)
        per.append((uniq, np.bincount(inv, weights=np.abs(g), minlength=len(uniq)), float(np.abs(g).sum())))
    width = max([0] + [len(u) for u, _, _ in per]) + 1
    lut = np.full((len(variants), KEY_SPACE + 1), width - 1, dtype=np.int32)
    qmass = np.zeros((len(variants), width))
    qtotal = np.zeros(len(variants))
    for i, (uniq, mass, tot) in enumerate(per):
        lut[i, uniq] = np.arange(len(uniq))
        qmass[i, : len(uniq)] = mass
        qtotal[i] = tot
    return lut, qmass, qtotal


def similarity_bounds(index: Index, query: TangleTable, swap: bool = False, mirror: bool = False,
                      rows=None, kind: str = "mass", similarity: str = "graded") -> np.ndarray:
    """Upper bounds on the similarity of frames ``rows`` (default all) to ``query``, float64.

    ``kind="block"``: the bound of each row's block (MASS_BLOCK rows); ``kind="mass"``: the
    path-pair mass bound (of the masses rounded up, as the search computes it);
    ``kind="class"``: the tighter per-class bound. None is ever below the exact similarity,
    and each is at least the next (but for float64 rounding of the formulas, ~1e-16).
    """
    _check_query(query, 1)
    searcher = searcher_for(index, similarity)
    variants = searcher.variants(query, swap, mirror)
    if kind in ("mass", "block"):
        mq = _MassQuery(variants, searcher.mass_summary(int(MASS_BLOCK)), searcher.constants)
        if kind == "mass":
            _, out = _mass_bounds(mq, np.arange(len(mq.summary.mass_lo)))
        else:
            out = np.repeat(_block_bounds(mq), mq.summary.block)[: index.n_frames]
        return out if rows is None else out[np.asarray(rows, dtype=np.int64)]
    if kind == "class":
        rows = np.arange(index.n_frames) if rows is None else np.asarray(rows, dtype=np.int64)
        return searcher.class_bounds(_class_tables(variants), rows).max(axis=1, initial=0.0)
    raise InputError(f"unknown bound kind {kind!r} (block, mass or class)")


# ---------------------------------------------------------------------------------------
# Search
# ---------------------------------------------------------------------------------------

def _check_query(query: TangleTable, k: int) -> None:
    if not isinstance(query, TangleTable) or query.n_frames != 1:
        raise InputError(f"the query must be a TangleTable of 1 frame, got "
                         f"{getattr(query, 'n_frames', type(query).__name__)} frames")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise InputError(f"k must be a positive integer, got {k!r}")


def excluded_rows(index: Index, exclude_clip) -> slice | None:
    """The rows of the clip ``exclude_clip`` (a name or a clip id) as a slice, or None for None;
    an unknown clip is an :class:`InputError`. Shared by the frame and the segment search."""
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
        """Which (bound, row) could still enter the top k (for a block: its first row)."""
        ok = bounds >= self.floor
        if self.full:
            s_k, r_k = self.s[-1], self.r[-1]
            ok &= (bounds > s_k) | ((bounds == s_k) & (rows < r_k))
        return ok

    def state(self) -> tuple[bool, float, int]:
        return (True, float(self.s[-1]), int(self.r[-1])) if self.full else (False, 0.0, 0)


class _Pool:
    """Rows waiting for the next stage with their bound (and per-row extra columns).

    The rows are kept in descending bound order, so that the best are at the front and what
    can no longer beat the k-th best is a tail (bounds below s_k, and those equal to it from
    row r_k on); rows added go to a pending list first, merged in when rows are taken or
    pruned (adds are many, takes few)."""

    def __init__(self, width: int = 0):
        self.rows = np.zeros(0, dtype=np.int64)
        self.bounds = np.zeros(0)
        self.extra = np.zeros((0, width))
        self._pending: list = []
        self._pending_rows = 0
        self._pending_best = -np.inf

    def __len__(self) -> int:
        return len(self.rows) + self._pending_rows

    def best(self) -> float:
        return max(float(self.bounds[0]) if len(self.rows) else -np.inf, self._pending_best)

    def add(self, rows, bounds, extra=None) -> None:
        if len(rows):
            extra = np.zeros((len(rows), self.extra.shape[1])) if extra is None else extra
            self._pending.append((rows, bounds, extra))
            self._pending_rows += len(rows)
            self._pending_best = max(self._pending_best, float(bounds.max()))

    def _take(self, keep) -> None:
        self.rows, self.bounds = self.rows[keep], self.bounds[keep]
        if self.extra.shape[1]:
            self.extra = self.extra[keep]
        else:
            self.extra = self.extra[: len(self.rows)]

    def _merge(self) -> None:
        if not self._pending:
            return
        rows, bounds, extra = (np.concatenate(x) for x in zip(*self._pending))
        self._pending, self._pending_rows, self._pending_best = [], 0, -np.inf
        order = np.argsort(-bounds)
        rows, bounds, extra = rows[order], bounds[order], extra[order]
        # Merge the two sorted runs: where each new row goes among the kept ones.
        at = np.searchsorted(-self.bounds, -bounds, side="right") + np.arange(len(rows))
        old = np.ones(len(self.rows) + len(rows), dtype=bool)
        old[at] = False
        for name, new in (("rows", rows), ("bounds", bounds), ("extra", extra)):
            kept = getattr(self, name)
            merged = np.empty((len(old),) + kept.shape[1:], dtype=kept.dtype)
            merged[old], merged[at] = kept, new
            setattr(self, name, merged)

    def prune(self, top: _TopK) -> None:
        self._merge()
        neg = -self.bounds                                       # ascending
        if not top.full:
            self._take(slice(0, int(np.searchsorted(neg, -top.floor, side="right"))))
            return
        s_k, r_k = top.state()[1:]
        above = int(np.searchsorted(neg, -s_k, side="left"))    # bounds > s_k
        equal = int(np.searchsorted(neg, -s_k, side="right"))   # ... and those == s_k
        if equal == above:
            self._take(slice(0, above))
        else:
            self._take(np.r_[np.arange(above), above + np.flatnonzero(self.rows[above:equal] < r_k)])

    def pop_best(self, n: int):
        """Remove and return (rows, bounds, extra) of the n highest bounds (all when fewer)."""
        self._merge()
        out = self.rows[:n], self.bounds[:n], self.extra[:n]
        self.rows, self.bounds, self.extra = self.rows[n:], self.bounds[n:], self.extra[n:]
        return out


def _evaluate(searcher: "Searcher", variants, top: _TopK, rows: np.ndarray, per_variant: np.ndarray) -> None:
    """Exact similarities of ``rows`` into ``top``: variant v only where its class bound
    ``per_variant[:, v]`` can beat the k-th best (see the module docstring, step 4). The best
    over the variants is taken in variant order, first one on ties, as
    :func:`tangleidx.distance.similarities` does."""
    best_s = np.full(len(rows), -np.inf)
    best_d = np.zeros(len(rows))
    for v, variant in enumerate(variants):
        pos = np.arange(len(rows)) if len(variants) == 1 else np.flatnonzero(top.could_beat(per_variant[:, v], rows))
        if not len(pos):
            continue
        s, d = searcher.exact(variant, rows[pos])
        better = s > best_s[pos]
        best_s[pos[better]], best_d[pos[better]] = s[better], d[better]
    done = best_s > -np.inf
    top.add(rows[done], best_s[done], best_d[done])


class Searcher:
    """Exact top-k search over one opened index with one similarity measure.

    Holds what every query reads, prepared once (on first use) and kept with the searcher:
    the table the measure compares (the index's elements for ``"paper"``, their weighted
    copy for ``"graded"``, :func:`tangleidx.distance.graded_table`), its frame masses, the
    quantised mass summary of the block and mass bounds, and the element classes of the
    class bound. :func:`search` keeps one per (index, measure); make your own to control
    when the memory is freed.
    """

    def __init__(self, index: Index, similarity: str = "graded"):
        self.index = index
        self.similarity = check_similarity(similarity)
        self.constants = measure_constants(similarity)
        self._table: TangleTable | None = None
        self._total: np.ndarray | None = None
        self._summary: _MassSummary | None = None
        self._classes: np.ndarray | None = None
        self._boxes = None
        # Arrays that other searches over the same compared table (the segment search) derive
        # from it once, by name; held here so they live and die with the searcher.
        self.derived: dict[str, np.ndarray] = {}

    @property
    def table(self) -> TangleTable:
        if self._table is None:
            if self.similarity == "paper":
                self._table, self._total = self.index.table, self.index.total_mass
            else:
                self._table = graded_table(self.index.table)
                self._total = total_from_elements(self._table.offsets, self._table.gli)
        return self._table

    @property
    def total(self) -> np.ndarray:
        _ = self.table
        return self._total

    def mass_summary(self, block: int) -> _MassSummary:
        if self._summary is None or self._summary.block != block:
            self._summary = _MassSummary(self.table, self.total, block)
        return self._summary

    def element_classes(self) -> np.ndarray:
        if self._classes is None:
            self._classes = _element_classes(self.table)
        return self._classes

    def pose_boxes(self, block: int) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) int16 (nb, N_POSE): each block's smallest and largest relative-pose entries."""
        if self._boxes is None or self._boxes[0] != block:
            pose = self.table.pose
            n = len(pose)
            nb = -(-n // block)
            padded = np.empty((nb * block, pose.shape[1]), dtype=np.int16)
            padded[:n] = pose
            padded[n:] = pose[-1] if n else 0           # the last block repeats its last row
            cells = padded.reshape(nb, block, -1)
            self._boxes = (block, cells.min(axis=1), cells.max(axis=1))
        return self._boxes[1], self._boxes[2]

    def pose_slack(self, variants: list[TangleTable], rows=None, blocks=None, block: int = 0) -> np.ndarray:
        """How much lower than the bound that takes s_pose <= 1 each row's (or block's) bound
        may be made: pose_weight (1 - s_pose's upper bound), per row from its exact pose
        distance, per block from the distance to the block's box of poses; (V, n), 0 for the
        paper's measure."""
        weight = self.constants[1]
        n = len(rows) if rows is not None else len(blocks)
        out = np.zeros((len(variants), n))
        if weight == 0.0 or n == 0:
            return out
        for v, variant in enumerate(variants):
            q = variant.pose[0].astype(np.int16)
            if rows is not None:
                dist = pose_distances(q, self.table.pose[rows])
            else:
                lo, hi = self.pose_boxes(block)
                lo, hi = lo[blocks], hi[blocks]
                dist = (np.maximum(lo - q, 0) + np.maximum(q - hi, 0)).sum(axis=1, dtype=np.int64)
            out[v] = weight * (1.0 - pose_similarity(dist))
        return out

    def variants(self, query: TangleTable, swap: bool, mirror: bool) -> list[TangleTable]:
        """The query's variants as this measure compares them."""
        if self.similarity == "graded":
            query = graded_table(query)
        return query_variants(query, swap, mirror)

    def exact(self, variant: TangleTable, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return variant_similarities(variant, self.table, rows, self.similarity)

    def class_bounds(self, tables, rows: np.ndarray) -> np.ndarray:
        """(len(rows), V) class bounds, one column per query variant."""
        lut, qmass, qtotal = tables
        out = np.empty((len(rows), len(qtotal)))
        t = self.table
        _class_bound_kernel(np.ascontiguousarray(rows, dtype=np.int64), t.offsets, self.element_classes(),
                            t.gli, self.total, lut, qmass, qtotal, *self.constants, out)
        return out

    def search(self, query: TangleTable, k: int = 10, swap: bool = False, mirror: bool = False,
               min_similarity: float | None = None, exclude_clip: str | int | None = None) -> list[Hit]:
        """See :func:`search`."""
        index = self.index
        _check_query(query, k)
        k = int(k)
        if index.n_frames == 0:
            return []
        floor = -np.inf if min_similarity is None else float(min_similarity)
        if np.isnan(floor):
            raise InputError("min_similarity is NaN")
        block = int(MASS_BLOCK)
        variants = self.variants(query, swap, mirror)
        tables = _class_tables(variants)
        mq = _MassQuery(variants, self.mass_summary(block), self.constants)
        excluded = excluded_rows(index, exclude_clip)
        top = _TopK(k, floor)

        # Blocks still in the race: those with a row outside the excluded clip.
        blk_bound = _block_bounds(mq)
        if self.constants[1] > 0:
            # The pose term's share of the bound (s_pose <= 1 in the kernels): tightened per
            # block where it can matter, by the nearest pose of the block's box (max over variants).
            high = np.flatnonzero(blk_bound > 1.0 - 2 * self.constants[1])
            blk_bound[high] -= self.pose_slack(variants, blocks=high, block=block).min(axis=0)
        blk_ids = np.arange(len(blk_bound))
        if excluded is not None and excluded.stop > excluded.start:
            inside = (blk_ids * block >= excluded.start) & (np.minimum((blk_ids + 1) * block, index.n_frames)
                                                             <= excluded.stop)
            blk_ids, blk_bound = blk_ids[~inside], blk_bound[~inside]
        mass_pool = _Pool()                    # mass-bounded, not yet class-bounded
        class_pool = _Pool(len(variants))      # class-bounded (max; per variant in extra), not yet evaluated
        m = max(FIRST_LEVEL, 8 * k)
        first_eval = max(FIRST_BLOCK, 2 * k)
        while True:
            keep = top.could_beat(blk_bound, blk_ids * block)
            blk_ids, blk_bound = blk_ids[keep], blk_bound[keep]
            want = max(1, m // block)
            if len(blk_ids) <= want:
                taken, blk_ids, blk_bound = blk_ids, blk_ids[:0], blk_bound[:0]
                rest_blk = -np.inf              # no block left
            else:
                pos = np.argpartition(-blk_bound, want - 1)
                taken = blk_ids[pos[:want]]
                blk_ids, blk_bound = blk_ids[pos[want:]], blk_bound[pos[want:]]
                rest_blk = float(blk_bound.max())
            if len(taken):
                rows, b = _mass_bounds(mq, np.sort(taken), floor, top.state(), excluded)
                b = b - self.pose_slack(variants, rows=rows).min(axis=0)
                mass_pool.add(rows, b)
            while True:
                rest_mass = max(rest_blk, mass_pool.best())
                if len(class_pool) and class_pool.best() >= rest_mass:
                    # Evaluate the best class-bounded rows: none outside the pool can be better.
                    n_eval = first_eval if not top.full else BLOCK
                    rows, _, per_variant = class_pool.pop_best(n_eval)
                    _evaluate(self, variants, top, rows, per_variant)
                    class_pool.prune(top)
                    mass_pool.prune(top)
                elif len(mass_pool) and mass_pool.best() >= rest_blk:
                    rows = np.sort(mass_pool.pop_best(CLASS_BATCH)[0])     # row order: elements read in order
                    per_variant = self.class_bounds(tables, rows) - self.pose_slack(variants, rows=rows).T
                    b = per_variant.max(axis=1)
                    keep = top.could_beat(b, rows)
                    class_pool.add(rows[keep], b[keep], per_variant[keep])
                else:
                    break
            if not len(taken) and not len(mass_pool) and not len(class_pool):
                break
            m *= 2
        return _hits(index, top.r, top.s, top.d)

    def brute_force(self, query: TangleTable, k: int = 10, swap: bool = False, mirror: bool = False,
                    min_similarity: float | None = None, exclude_clip: str | int | None = None,
                    block: int = 65536) -> list[Hit]:
        """See :func:`brute_force`."""
        index = self.index
        _check_query(query, k)
        n = index.n_frames
        variants = self.variants(query, swap, mirror)
        sims = np.full(n, -np.inf)
        dists = np.zeros(n)
        for r0 in range(0, n, block):
            r = np.arange(r0, min(n, r0 + block))
            for variant in variants:
                s, d = self.exact(variant, r)
                better = s > sims[r]
                sims[r[better]], dists[r[better]] = s[better], d[better]
        ok = np.ones(n, dtype=bool)
        excl = excluded_rows(index, exclude_clip)
        if excl is not None:
            ok[excl] = False
        if min_similarity is not None:
            ok &= sims >= float(min_similarity)
        rows = np.flatnonzero(ok)
        order = rows[np.lexsort((rows, -sims[rows]))][: int(k)]
        return _hits(index, order, sims[order], dists[order])


_SEARCHERS: "weakref.WeakKeyDictionary[Index, dict[str, Searcher]]" = weakref.WeakKeyDictionary()


def searcher_for(index: Index, similarity: str = "graded") -> Searcher:
    """The :class:`Searcher` :func:`search` uses for ``index`` and ``similarity`` (made on
    first use, kept while the index is)."""
    per = _SEARCHERS.setdefault(index, {})
    if check_similarity(similarity) not in per:
        per[similarity] = Searcher(index, similarity)
    return per[similarity]


def search(index: Index, query: TangleTable, k: int = 10, swap: bool = False, mirror: bool = False,
           min_similarity: float | None = None, exclude_clip: str | int | None = None,
           similarity: str = "graded") -> list[Hit]:
    """The k frames of ``index`` most similar to the single frame of ``query``, best first.

    Exact: the same frames, order and values as :func:`brute_force` (similarity descending,
    ties by row ascending). Fewer than k hits come back when the index (minus ``exclude_clip``)
    is smaller or ``min_similarity`` (inclusive) leaves fewer. ``similarity``: ``"graded"``
    (default) or ``"paper"`` (:func:`tangleidx.distance.similarities`).
    """
    return searcher_for(index, similarity).search(query, k, swap, mirror, min_similarity, exclude_clip)


def _hits(index: Index, rows, sims, dists) -> list[Hit]:
    seconds = index.frame_seconds
    return [Hit(row=int(r), clip=index.clips[int(index.frame_clip[r])].name, frame=int(index.frame_number[r]),
                time=float(seconds[r]), similarity=float(s), distance=float(d))
            for r, s, d in zip(rows, sims, dists)]


def brute_force(index: Index, query: TangleTable, k: int = 10, swap: bool = False, mirror: bool = False,
                min_similarity: float | None = None, exclude_clip: str | int | None = None,
                block: int = 65536, similarity: str = "graded") -> list[Hit]:
    """The reference scan: exact similarity of every frame, then the top k (the baseline)."""
    return Searcher(index, similarity).brute_force(query, k, swap, mirror, min_similarity, exclude_clip, block)


def query_from_row(index: Index, row: int) -> TangleTable:
    """The TangleTable (1 frame) of an indexed row, to use as a query."""
    return index.table.take([index._check_row(row)])
