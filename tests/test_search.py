"""Exact top-k search: equal to the brute-force scan, ties, k > N, filters, bounds."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tangleidx import search as S
from tangleidx.distance import similarities
from tangleidx.errors import InputError, ReferenceError_
from tangleidx.index import ClipRecord, IndexParams, open_index, write_index
from tangleidx.search import Hit, brute_force, search, similarity_bounds
from tangleidx.tanglelist import TangleTable

# Path pairs 0 (head-l_hand/head-l_hand), 1, 10 (swap of 1), 23, 45 and 99: swap and mirror
# move elements between them.
PAIRS = (0, 1, 10, 23, 45, 99)
GLIS = (-1.5, -1.0, -0.6, 0.6, 1.0, 1.5)   # few values: many exact ties between frames


def table_of(frames: list[list[tuple[int, int, int, float]]]) -> TangleTable:
    """A TangleTable of frames given as lists of (path pair, kind, twist, gli)."""
    fr, pp, kind, twist, gli = [], [], [], [], []
    for f, elems in enumerate(frames):
        for p, k, t, g in sorted(elems, key=lambda e: e[0]):   # stable: list order within a pair
            fr.append(f); pp.append(p); kind.append(k); twist.append(t); gli.append(g)
    return TangleTable.from_elements(len(frames), np.array(fr, dtype=np.int64), np.array(pp), np.array(kind),
                                     np.array(twist), np.array(gli))


def make_index(folder: Path, frames: list[list[tuple[int, int, int, float]]], n_clips: int = 3,
               stride: int = 2):
    """An index of the given frames, in n_clips clips."""
    n = len(frames)
    table = table_of(frames)
    sizes = [len(a) for a in np.array_split(np.arange(n), n_clips)]
    clips = [ClipRecord(name=f"clip{i}", file_a="a.bvh", file_b="b.bvh", sha256_a="0" * 64, sha256_b="1" * 64,
                        frame_time=0.25, n_frames_a=m * stride, n_frames_b=m * stride, n_frames=m * stride,
                        n_indexed=m) for i, m in enumerate(sizes)]
    path = write_index(folder / "s.h5", clips, table, IndexParams(0.5, stride, "0.1.0"))
    return open_index(path).load()


def reference(idx, query, k, swap=False, mirror=False, min_similarity=None, exclude_clip=None):
    """Written independently of tangleidx.search: every frame, then Python's sort."""
    s, d = similarities(query, idx.table, swap=swap, mirror=mirror)
    rows = range(idx.n_frames)
    if exclude_clip is not None:
        c = idx.clip(exclude_clip)
        rows = [r for r in rows if not c.first_row <= r < c.first_row + c.n_indexed]
    if min_similarity is not None:
        rows = [r for r in rows if s[r] >= min_similarity]
    best = sorted(rows, key=lambda r: (-s[r], r))[:k]
    return [(r, float(s[r]), float(d[r])) for r in best]


element = st.tuples(st.sampled_from(PAIRS), st.integers(0, 3), st.integers(0, 2), st.sampled_from(GLIS))
frame = st.lists(element, max_size=4)


@st.composite
def scenario(draw):
    base = draw(st.lists(frame, min_size=1, max_size=12))
    # Repeat some frames so that exact ties (equal similarity, different rows) are common.
    frames = draw(st.lists(st.sampled_from(base), min_size=1, max_size=60))
    query = draw(st.one_of(st.sampled_from(frames), frame))
    return frames, query


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sc=scenario(), k=st.integers(1, 70), swap=st.booleans(), mirror=st.booleans(),
       floor=st.sampled_from([None, 0.0, 0.25, 0.5, 0.75, 1.0, "exact"]),
       exclude=st.sampled_from([None, "clip0", "clip2"]),
       first_level=st.sampled_from([1, 3, 2048]), block=st.sampled_from([1, 2, 256]),
       sample=st.sampled_from([1, 64]))
def test_search_equals_brute_force(sc, k, swap, mirror, floor, exclude, first_level, block, sample):
    frames, q_elems = sc
    with tempfile.TemporaryDirectory() as tmp:
        idx = make_index(Path(tmp), frames)
        query = table_of([q_elems])
        if floor == "exact":   # a similarity that occurs: the inclusive bound matters
            s, _ = similarities(query, idx.table, swap=swap, mirror=mirror)
            floor = float(np.sort(s)[len(s) // 2])
        old = S.FIRST_LEVEL, S.BLOCK, S.SAMPLE_STRIDE
        # Small levels, blocks and samples exercise every branch of the best-first loop.
        S.FIRST_LEVEL, S.BLOCK, S.SAMPLE_STRIDE = first_level, block, sample
        try:
            hits = search(idx, query, k=k, swap=swap, mirror=mirror, min_similarity=floor, exclude_clip=exclude)
        finally:
            S.FIRST_LEVEL, S.BLOCK, S.SAMPLE_STRIDE = old
        want = reference(idx, query, k, swap, mirror, floor, exclude)
        assert [(h.row, h.similarity, h.distance) for h in hits] == want
        assert hits == brute_force(idx, query, k=k, swap=swap, mirror=mirror, min_similarity=floor,
                                   exclude_clip=exclude)
        idx.close()


@settings(max_examples=60, deadline=None)
@given(sc=scenario(), swap=st.booleans(), mirror=st.booleans())
def test_bounds_never_below_similarity(sc, swap, mirror):
    frames, q_elems = sc
    with tempfile.TemporaryDirectory() as tmp:
        idx = make_index(Path(tmp), frames)
        query = idx.table.take([0])
        s, _ = similarities(query, idx.table, swap=swap, mirror=mirror)
        mass = similarity_bounds(idx, query, swap, mirror, kind="mass")
        cls = similarity_bounds(idx, query, swap, mirror, kind="class")
        assert np.all(cls >= s) and np.all(mass >= s)
        assert np.all(cls <= mass + 1e-12)          # the class bound refines the mass bound
        assert np.all(mass <= 1.0)
        idx.close()


def random_table(rng, n, mean=8.0):
    counts = rng.poisson(mean, n) * (rng.random(n) < 0.8)
    fr = np.repeat(np.arange(n), counts)
    pp = rng.integers(0, 25, len(fr))
    order = np.lexsort((pp, fr))
    g = rng.uniform(0.5, 2.0, len(fr)) * rng.choice([-1, 1], len(fr))
    return TangleTable.from_elements(n, fr[order], pp[order], rng.integers(0, 4, len(fr)),
                                     rng.integers(0, 3, len(fr)), g)


@pytest.fixture(scope="module")
def medium(tmp_path_factory):
    """5000 frames: more than one level of the best-first search."""
    rng = np.random.default_rng(21)
    table = random_table(rng, 5000)
    clips = [ClipRecord(name=n, file_a="a", file_b="b", sha256_a="0" * 64, sha256_b="1" * 64, frame_time=0.01,
                        n_frames_a=2500, n_frames_b=2500, n_frames=2500, n_indexed=2500) for n in ("p", "q")]
    path = write_index(tmp_path_factory.mktemp("m") / "m.h5", clips, table, IndexParams(0.5, 1, "0.1.0"))
    with open_index(path) as idx:
        yield idx.load()


@pytest.mark.parametrize("nth, swap, mirror", [(17, False, False), (2100, True, False), (-1, True, True),
                                               (123, False, True)])
def test_medium_index_exact(medium, nth, swap, mirror):
    row = int(np.flatnonzero(np.diff(medium.table.offsets) > 0)[nth])    # a tangled frame
    q = medium.table.take([row])
    hits = search(medium, q, k=25, swap=swap, mirror=mirror)
    assert [(h.row, h.similarity, h.distance) for h in hits] == reference(medium, q, 25, swap, mirror)
    assert hits[0].row == row and hits[0].similarity == 1.0 and hits[0].distance == 0.0


def test_untangled_query_takes_lowest_rows(medium):
    """Every untangled frame has s = 1 against an untangled query: the first k by row win."""
    q = TangleTable.empty(1)
    untangled = np.flatnonzero(np.diff(medium.table.offsets) == 0)
    assert len(untangled) > 500
    hits = search(medium, q, k=12)
    assert [h.row for h in hits] == list(untangled[:12])
    assert all(h.similarity == 1.0 and h.distance == 0.0 for h in hits)
    hits = search(medium, q, k=5, exclude_clip="p")
    assert [h.row for h in hits] == list(untangled[untangled >= 2500][:5])


def test_k_larger_than_index(tmp_path):
    idx = make_index(tmp_path, [[(1, 0, 0, 0.6)], [], [(1, 0, 0, -1.0)], [(23, 2, 1, 1.5), (45, 1, 0, 0.6)]],
                     n_clips=2)
    q = idx.table.take([0])
    hits = search(idx, q, k=100)
    assert len(hits) == 4
    assert [h.row for h in hits] == [r for r, _, _ in reference(idx, q, 100)]
    # Frame 0 against itself, then the untangled one and the rest at 0 (nothing in common).
    assert hits[0] == Hit(row=0, clip="clip0", frame=0, time=0.0, similarity=1.0, distance=0.0)
    assert [h.similarity for h in hits[1:]] == [0.0, 0.0, 0.0]
    assert [h.row for h in hits[1:]] == [1, 2, 3]
    assert search(idx, q, k=100, min_similarity=0.5) == hits[:1]
    assert search(idx, q, k=3, min_similarity=1.01) == []


def test_hit_frame_and_time_follow_the_stride(tmp_path):
    idx = make_index(tmp_path, [[(1, 0, 0, 0.6)]] * 6, n_clips=2, stride=2)   # clips of 3 rows
    hits = search(idx, idx.table.take([4]), k=6)
    assert [(h.row, h.clip, h.frame, h.time) for h in hits] == [
        (0, "clip0", 0, 0.0), (1, "clip0", 2, 0.5), (2, "clip0", 4, 1.0),
        (3, "clip1", 0, 0.0), (4, "clip1", 2, 0.5), (5, "clip1", 4, 1.0)]
    assert {h.similarity for h in hits} == {1.0}


def test_similarity_values(tmp_path):
    # Query: one AB/H element 1.0 on path pair 23 (values exact in float32). Candidates: the
    # same at 0.75 -> D = 0.25, s = 1 - 0.25 / 1.75 = 6/7; another twist -> D = 2, s = 0;
    # untangled -> D = 1, s = 0; the same -> s = 1.
    idx = make_index(tmp_path, [[(23, 0, 0, 0.75)], [(23, 0, 1, 1.0)], [], [(23, 0, 0, 1.0)]], n_clips=1)
    q = table_of([[(23, 0, 0, 1.0)]])
    hits = search(idx, q, k=4)
    assert [(h.row, h.similarity, h.distance) for h in hits] == [
        (3, 1.0, 0.0), (0, pytest.approx(6 / 7, rel=1e-15), 0.25), (1, 0.0, 2.0), (2, 0.0, 1.0)]


def test_bad_arguments(medium):
    q = medium.table.take([0])
    with pytest.raises(InputError, match="1 frame, got 2 frames"):
        search(medium, medium.table.take([0, 1]))
    with pytest.raises(InputError, match="k must be a positive integer, got 0"):
        search(medium, q, k=0)
    with pytest.raises(InputError, match="k must be a positive integer"):
        search(medium, q, k=2.5)
    with pytest.raises(ReferenceError_, match="no clip named 'zz'"):
        search(medium, q, exclude_clip="zz")
    with pytest.raises(InputError, match="exclude_clip 5 is not a clip id"):
        search(medium, q, exclude_clip=5)
    assert search(medium, q, k=3, exclude_clip=0) == search(medium, q, k=3, exclude_clip="p")
    with pytest.raises(InputError, match="NaN"):
        search(medium, q, min_similarity=float("nan"))


def test_tie_rule_of_the_kth_best():
    """A frame can still enter the top k with a bound above s_k, or equal to it and a lower row."""
    top = S._TopK(2, floor=0.1)
    top.add(np.array([9, 5, 2]), np.array([1.0, 1.0, 0.5]), np.zeros(3))
    assert list(top.r) == [5, 9] and list(top.s) == [1.0, 1.0]        # ties by row
    bounds = np.array([1.0, 1.0, 1.0, 0.99, 0.05])
    rows = np.array([3, 8, 10, 1, 0])
    assert list(top.could_beat(bounds, rows)) == [True, True, False, False, False]
    ub = np.array([1.0, S.GONE, 0.3, 1.0, 0.95, 1.0])
    assert list(S._take_level(ub, 0.2, True, 0.95, 4, -np.inf, 0)) == [0, 3, 5]
    assert list(S._take_level(ub, 0.2, False, 0.0, 0, 0.95, 1)) == [0, 3, 4, 5]   # > cut all, == cut: 1
    assert list(S._take_level(ub, 0.2, False, 0.0, 0, 1.0, 2)) == [0, 3]          # ties in row order
