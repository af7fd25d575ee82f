"""The relationship catalogue: the indexed frames grouped into categories of alike topology.

In: an opened :class:`~tangleidx.index.Index`. Out: a :class:`Catalog` record: categories
(largest first) with a name from their dominant tangles, frames and share, clips, the spans
where a clip stays in the category for at least ``min_frames`` indexed frames, a medoid
frame REF, and each clip's run-length encoded sequence of categories. Method and why:
docs/ALGORITHM.md ("Relationship catalogue").
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from . import body
from .distance import graded_table, measure_constants, similarity_bound, variant_similarities
from .index import Index
from .tanglelist import KIND_NAMES, TWIST_NAMES, TangleTable

DEFAULT_MIN_SIMILARITY = 0.8
DEFAULT_MIN_FRAMES = 10
_N_CODES = body.N_PATH_PAIRS * len(KIND_NAMES) * len(TWIST_NAMES) * 2   # (path pair, kind, twist, sign)
_WORDS = (_N_CODES + 63) // 64
UNTANGLED = "untangled"


@dataclass(frozen=True)
class Span:
    """Frames ``start``..``end`` (file frames, inclusive) of ``clip``: ``frames`` indexed rows."""
    clip: str
    start: int
    end: int
    frames: int


@dataclass(frozen=True)
class Category:
    """One relationship category (``id`` 0 is the largest)."""
    id: int
    name: str
    frames: int
    share: float
    clips: dict[str, int]                  # clip -> its frames in the category, most first
    spans: list[Span]
    medoid: str                            # CLIP:FRAME, a REF that query and render accept
    tangles: list[dict] = field(default_factory=list)   # dominant (pair, kind, twist, mass share)


@dataclass(frozen=True)
class Catalog:
    """The catalogue: categories largest first and each clip's categories over time."""
    n_frames: int
    min_similarity: float
    min_frames: int
    signatures: int                        # distinct topology signatures before merging
    categories: list[Category]
    timelines: dict[str, list[tuple[int, int, int, int]]]   # clip -> [(category, start, end, frames)]

    def row_categories(self) -> np.ndarray:
        """int64 (N,): each index row's category (the timelines expanded, clips in row order)."""
        runs = [r for clip_runs in self.timelines.values() for r in clip_runs]
        return np.repeat(np.array([r[0] for r in runs], dtype=np.int64),
                         np.array([r[3] for r in runs], dtype=np.int64))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["timelines"] = {c: [dict(category=k, start=s, end=e, frames=n) for k, s, e, n in runs]
                          for c, runs in self.timelines.items()}
        return d


def _codes(t: TangleTable) -> np.ndarray:
    # the sign of the GLI is the direction of the wrap: a mirrored hold has the same pairs
    # and types with opposite signs, and the edit distance charges |g1 - g2| for it
    return ((t.path_pair.astype(np.int64) * len(KIND_NAMES) + t.kind) * len(TWIST_NAMES) + t.twist) * 2 \
        + (t.gli > 0)


def signature_groups(t: TangleTable) -> tuple[np.ndarray, np.ndarray]:
    """(group (N,) int64, bits (G, words) uint64): frames of one group have the same set of
    (path pair, kind, twist, GLI sign) among their elements in the graded table ``t``; group 0 has none
    (untangled) when such frames exist, bits row g is group g's set."""
    frame = t.element_frame().astype(np.int64)
    key = np.unique(frame * _N_CODES + _codes(t))            # each (frame, code) once
    f, code = np.divmod(key, _N_CODES)
    bits = np.zeros((t.n_frames, _WORDS), dtype=np.uint64)
    # distinct codes set distinct bits, so adding them is OR-ing them
    np.add.at(bits, (f, code // 64), np.left_shift(np.uint64(1), (code % 64).astype(np.uint64)))
    uniq, group = np.unique(bits, axis=0, return_inverse=True)
    return group.reshape(-1).astype(np.int64), uniq


def _medoids(group: np.ndarray, n_groups: int, mass: np.ndarray) -> np.ndarray:
    """Per group the row nearest (L1 over the 100 per-pair masses) to the group's mean masses,
    ties to the first row: a linear-time stand-in for the exact medoid (quadratic)."""
    order = np.argsort(group, kind="stable")
    bounds = np.searchsorted(group[order], np.arange(n_groups + 1))
    sums = np.zeros((n_groups, mass.shape[1]))
    np.add.at(sums, group, mass)
    mean = sums / np.diff(bounds)[:, None]
    dist = np.abs(mass - mean[group]).sum(axis=1)
    # first row of minimal distance within each group: sort by (group, dist, row)
    o = np.lexsort((np.arange(len(group)), dist, group))
    return o[bounds[:-1]]


def _name(tangles: list[dict]) -> str:
    if not tangles:
        return UNTANGLED
    parts = []
    for t in tangles:
        pa, pb = t["pair"].split("/")
        parts.append(f"A {pa} path round B {pb} path ({t['kind']}, {t['twist']}, {t['sign']})")
    return "; ".join(parts)


def _dominant(t: TangleTable, cat: np.ndarray, n_cat: int, top: int = 2) -> list[list[dict]]:
    """Per category the ``top`` (pair, kind, twist, sign) of most weighted mass over its
    frames (one bincount over (category, code) for all)."""
    ecat = cat[t.element_frame()]
    mass = np.bincount(ecat * _N_CODES + _codes(t), weights=np.abs(t.gli),
                       minlength=n_cat * _N_CODES).reshape(n_cat, _N_CODES)
    total = mass.sum(axis=1)
    best = np.argsort(-mass, axis=1, kind="stable")[:, :top]
    out = []
    for k in range(n_cat):
        found = []
        for c in best[k]:
            if mass[k, c] <= 0 or (found and mass[k, c] < 0.1 * total[k]):   # a minor tangle does not name it
                continue
            rest, positive = divmod(int(c), 2)
            pp, rest = divmod(rest, len(KIND_NAMES) * len(TWIST_NAMES))
            kd, tw = divmod(rest, len(TWIST_NAMES))
            found.append(dict(pair=body.PATH_PAIR_NAMES[pp], kind=KIND_NAMES[kd], twist=TWIST_NAMES[tw],
                              sign="+" if positive else "-", share=round(float(mass[k, c] / total[k]), 4)))
        out.append(found)
    return out


def _merge(graded: TangleTable, medoid_rows: np.ndarray, sizes: np.ndarray, untangled: int | None,
           min_similarity: float) -> np.ndarray:
    """Category of each group: largest group first, each joins the category whose
    representative (its first group's medoid) is most similar (the earliest founded of
    equals), if >= min_similarity, else founds one. Returns (G,) category numbers in founding
    order.

    The similarity is symmetric, so each new representative is compared with every group's
    medoid at once (one vectorised call per category, not one per group) and each group
    keeps its best representative so far.
    """
    n = len(sizes)
    order = np.lexsort((np.arange(n), -sizes))
    med = graded.take(medoid_rows)
    mass = med.mass
    total = mass.sum(axis=1, dtype=np.float64)
    offset, pose_weight = measure_constants("graded")
    category = np.full(n, -1, dtype=np.int64)
    best = np.full(n, -np.inf)
    best_cat = np.full(n, -1, dtype=np.int64)
    founded = 0
    for pos, g in enumerate(order):
        if g != untangled and best[g] >= min_similarity:
            category[g] = best_cat[g]
            continue
        category[g] = founded
        if g != untangled:                # no tangled group joins the untangled category
            rest = order[pos + 1:]
            # D >= sum over path pairs of |mass difference|: groups that cannot reach both
            # min_similarity and their best so far are not compared exactly
            lower = np.abs(mass[rest] - mass[g]).sum(axis=1, dtype=np.float64)
            bound = similarity_bound(lower, total[rest] + total[g], offset, pose_weight)
            rest = rest[bound >= np.maximum(best[rest], min_similarity)]
            if len(rest):
                s, _ = variant_similarities(med.take([g]), med, rest, "graded")
                better = s > best[rest]
                best[rest[better]], best_cat[rest[better]] = s[better], founded
        founded += 1
    return category


def _runs(clip: np.ndarray, cat: np.ndarray):
    """Start index and length of each run of equal (clip, category) in row order."""
    change = np.ones(len(cat), dtype=bool)
    change[1:] = (cat[1:] != cat[:-1]) | (clip[1:] != clip[:-1])
    starts = np.flatnonzero(change)
    return starts, np.diff(np.append(starts, len(cat)))


def build_catalog(index: Index, min_similarity: float = DEFAULT_MIN_SIMILARITY,
                  min_frames: int = DEFAULT_MIN_FRAMES, searcher=None) -> Catalog:
    """Group ``index``'s frames into relationship categories (docs/ALGORITHM.md,
    "Relationship catalogue"). ``searcher``: a graded :class:`~tangleidx.search.Searcher` of
    this index to reuse its weighted table. Deterministic."""
    if not 0.0 <= min_similarity <= 1.0:
        raise ValueError(f"min_similarity {min_similarity} is not in [0, 1]")
    graded = searcher.table if searcher is not None else graded_table(index.table)
    n = graded.n_frames
    group, bits = signature_groups(graded)
    n_groups = len(bits)
    sizes = np.bincount(group, minlength=n_groups)
    untangled = 0 if n_groups and not bits[0].any() else None
    medoid_rows = _medoids(group, n_groups, graded.mass)
    gcat = _merge(graded, medoid_rows, sizes, untangled, min_similarity)
    # renumber categories largest first, ties by founding order (deterministic)
    raw = gcat[group]
    counts = np.bincount(raw)
    rank = np.empty(len(counts), dtype=np.int64)
    rank[np.lexsort((np.arange(len(counts)), -counts))] = np.arange(len(counts))
    cat = rank[raw]
    rep_group = np.full(len(counts), -1)
    for g in np.lexsort((np.arange(n_groups), -sizes))[::-1]:   # ends at the largest group
        rep_group[rank[gcat[g]]] = g

    clip = index.frame_clip
    fnum = index.frame_number
    names = [c.name for c in index.clips]
    starts, lengths = _runs(clip, cat)
    timelines: dict[str, list] = {nm: [] for nm in names}
    spans: list[list[Span]] = [[] for _ in counts]
    for s, ln in zip(starts.tolist(), lengths.tolist()):
        c, k = names[clip[s]], int(cat[s])
        timelines[c].append((k, int(fnum[s]), int(fnum[s + ln - 1]), ln))
        if ln >= min_frames:
            spans[k].append(Span(c, int(fnum[s]), int(fnum[s + ln - 1]), ln))
    per_clip = np.zeros((len(counts), len(names)), dtype=np.int64)
    np.add.at(per_clip, (cat, clip), 1)
    categories = []
    dominant = _dominant(graded, cat, len(counts))
    for k in range(len(counts)):
        tangles = dominant[k]
        row = int(medoid_rows[rep_group[k]])
        clips = {names[j]: int(per_clip[k, j]) for j in np.lexsort((np.arange(len(names)), -per_clip[k]))
                 if per_clip[k, j]}
        size = int(per_clip[k].sum())
        categories.append(Category(id=k, name=_name(tangles), frames=size,
                                   share=round(size / n, 4), clips=clips,
                                   spans=sorted(spans[k], key=lambda sp: (-sp.frames, sp.clip, sp.start)),
                                   medoid=f"{names[clip[row]]}:{int(fnum[row])}", tangles=tangles))
    return Catalog(n_frames=n, min_similarity=min_similarity, min_frames=min_frames,
                   signatures=n_groups, categories=categories, timelines=timelines)
