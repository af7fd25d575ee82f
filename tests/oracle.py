"""A plain-Python similarity, written apart from tangleidx.distance, for the tests to compare with.

In: TangleTables (only their ragged arrays are read). Out: the similarity and distance of one
query frame against every frame of a table, best over the allowed symmetries, and the exact
top-k of that (similarity descending, ties by row). Nothing from tangleidx.distance or
tangleidx.search is used: the element cost, the edit distance, the symmetries (from the body's
mirror tables, checked against the geometry in test_distance.py) and the ranking are spelled
out again here in plain Python.
"""

from __future__ import annotations

from tangleidx import body

AB, BA, AA, BB = 0, 1, 2, 3
SWAP_KIND = {AB: AB, BA: BA, AA: BB, BB: AA}
FLIP_KIND = {AB: BA, BA: AB, AA: AA, BB: BB}

Frame = dict[int, list[tuple[int, int, float]]]      # path pair -> [(kind, twist, gli), ...] in order


def frames_of(table) -> list[Frame]:
    out = []
    for f in range(table.n_frames):
        frame: Frame = {}
        for e in range(int(table.offsets[f]), int(table.offsets[f + 1])):
            frame.setdefault(int(table.path_pair[e]), []).append(
                (int(table.kind[e]), int(table.twist[e]), float(table.gli[e])))
        out.append(frame)
    return out


def swap_frame(frame: Frame) -> Frame:
    """Characters exchanged: path pair (a, b) -> (b, a), AA <-> BB, same order."""
    return {(p % 10) * 10 + p // 10: [(SWAP_KIND[k], t, g) for k, t, g in elems] for p, elems in frame.items()}


def mirror_frame(frame: Frame) -> Frame:
    """Left <-> right: paths relabelled; a reflection negates the GLI unless exactly one of the
    two paths is walked backwards after relabelling (then AB <-> BA instead); same order."""
    out: Frame = {}
    for p, elems in frame.items():
        a, b = divmod(p, 10)
        flips = bool(body.MIRROR_REVERSED[a]) != bool(body.MIRROR_REVERSED[b])
        q = int(body.MIRROR_PATH[a]) * 10 + int(body.MIRROR_PATH[b])
        out[q] = [(FLIP_KIND[k], t, g) if flips else (k, t, -g) for k, t, g in elems]
    return out


def variants(frame: Frame, swap: bool, mirror: bool) -> list[Frame]:
    """In the order the similarity takes the first best: q, swap q, mirror q, mirror swap q."""
    out = [frame] + ([swap_frame(frame)] if swap else [])
    return out + ([mirror_frame(v) for v in out] if mirror else [])


def edit_distance(x: list[tuple[int, int, float]], y: list[tuple[int, int, float]]) -> float:
    """Substitution |g1 - g2| for equal (kind, twist), else |g1| + |g2|; insert/delete |g|."""
    prev = [0.0]
    for _, _, g in y:
        prev.append(prev[-1] + abs(g))
    for kx, tx, gx in x:
        cur = [prev[0] + abs(gx)]
        for j, (ky, ty, gy) in enumerate(y):
            sub = abs(gx - gy) if (kx, tx) == (ky, ty) else abs(gx) + abs(gy)
            cur.append(min(prev[j + 1] + abs(gx), cur[j] + abs(gy), prev[j] + sub))
        prev = cur
    return prev[-1]


def frame_distance(q: Frame, c: Frame) -> float:
    return sum(edit_distance(q.get(p, []), c.get(p, [])) for p in set(q) | set(c))


def mass(frame: Frame) -> float:
    return sum(abs(g) for elems in frame.values() for _, _, g in elems)


def similarity(q: Frame, c: Frame) -> tuple[float, float]:
    d = frame_distance(q, c)
    total = mass(q) + mass(c)
    return (1.0 - d / total if total > 0 else 1.0), d


def best_similarity(q: Frame, c: Frame, swap: bool, mirror: bool) -> tuple[float, float]:
    best = (-1.0, 0.0)
    for v in variants(q, swap, mirror):
        s, d = similarity(v, c)
        if s > best[0]:                 # the first variant wins a tie
            best = (s, d)
    return best


def top_k(query: Frame, frames: list[Frame], k: int, swap: bool = False, mirror: bool = False,
          min_similarity: float | None = None, skip=range(0)) -> list[tuple[int, float, float]]:
    """[(row, similarity, distance)] of the k best frames, similarity descending, ties by row."""
    scored = []
    for r, c in enumerate(frames):
        if r in skip:
            continue
        s, d = best_similarity(query, c, swap, mirror)
        if min_similarity is None or s >= min_similarity:
            scored.append((-s, r, d))
    scored.sort()
    return [(r, -ns, d) for ns, r, d in scored[:k]]
