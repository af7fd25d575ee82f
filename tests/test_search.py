"""Exact top-k search: equal to the brute-force scan, ties, k > N, filters, bounds."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tangleidx import parallel, search as S
from tangleidx.distance import MASS_OFFSET, similarities
from tangleidx.errors import InputError, ReferenceError_
from tangleidx.index import ClipRecord, IndexParams, open_index, write_index
from tangleidx.search import Hit, brute_force, search, similarity_bounds
from tangleidx.tanglelist import TangleTable

# Path pairs 0 (head-l_hand/head-l_hand), 1, 10 (swap of 1), 23, 45 and 99: swap and mirror
# move elements between them.
PAIRS = (0, 1, 10, 23, 45, 99)
GLIS = (-1.5, -1.0, -0.6, 0.6, 1.0, 1.5)   # few values: many exact ties between frames


def table_of(frames: list[list[tuple[int, int, int, float]]], graded: bool = False) -> TangleTable:
    """A TangleTable of frames given as lists of (path pair, kind, twist, gli). ``graded``:
    with element weights (multiples of 0.2, from the element) and relative poses (from the
    frame's elements), so that equal frames stay equal and the graded measure's weights and
    pose term vary."""
    fr, pp, kind, twist, gli = [], [], [], [], []
    pose = np.zeros((len(frames), 36), np.uint8)
    for f, elems in enumerate(frames):
        for p, k, t, g in sorted(elems, key=lambda e: e[0]):   # stable: list order within a pair
            fr.append(f); pp.append(p); kind.append(k); twist.append(t); gli.append(g)
        v = sum(13 * p + 7 * k + 3 * t + int(4 * g) for p, k, t, g in elems) % 40
        pose[f] = (v + 3 * np.arange(36)) % 256
    weight = None
    if graded:
        weight = ((np.array(pp, dtype=np.int64) * 3 + np.array(kind, dtype=np.int64)) % 4 + 1) * 51 / 255
    return TangleTable.from_elements(len(frames), np.array(fr, dtype=np.int64), np.array(pp), np.array(kind),
                                     np.array(twist), np.array(gli), weight=weight,
                                     pose=pose if graded else None)


def make_index(folder: Path, frames: list[list[tuple[int, int, int, float]]], n_clips: int = 3,
               stride: int = 2, graded: bool = False):
    """An index of the given frames, in n_clips clips."""
    n = len(frames)
    table = table_of(frames, graded)
    sizes = [len(a) for a in np.array_split(np.arange(n), n_clips)]
    clips = [ClipRecord(name=f"clip{i}", file_a="a.bvh", file_b="b.bvh", sha256_a="0" * 64, sha256_b="1" * 64,
                        frame_time=0.25, n_frames_a=m * stride, n_frames_b=m * stride, n_frames=m * stride,
                        n_indexed=m) for i, m in enumerate(sizes)]
    path = write_index(folder / "s.h5", clips, table, IndexParams(0.5, stride, "0.1.0"))
    return open_index(path).load()


def reference(idx, query, k, swap=False, mirror=False, min_similarity=None, exclude_clip=None,
              similarity="graded"):
    """Written independently of tangleidx.search: every frame, then Python's sort."""
    s, d = similarities(query, idx.table, swap=swap, mirror=mirror, similarity=similarity)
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
       first_block=st.sampled_from([1, 64]), class_batch=st.sampled_from([1, 5, 1024]),
       mass_block=st.sampled_from([1, 3, 32]), measure=st.sampled_from(["graded", "paper"]))
def test_search_equals_brute_force(sc, k, swap, mirror, floor, exclude, first_level, block, first_block,
                                   class_batch, mass_block, measure):
    frames, q_elems = sc
    with tempfile.TemporaryDirectory() as tmp:
        idx = make_index(Path(tmp), frames, graded=True)
        query = table_of([q_elems], graded=True)
        if floor == "exact":   # a similarity that occurs: the inclusive bound matters
            s, _ = similarities(query, idx.table, swap=swap, mirror=mirror, similarity=measure)
            floor = float(np.sort(s)[len(s) // 2])
        knobs = ("FIRST_LEVEL", "BLOCK", "FIRST_BLOCK", "CLASS_BATCH", "MASS_BLOCK")
        old = [getattr(S, name) for name in knobs]
        # Small levels, batches and blocks exercise every branch of the best-first loop
        # (and, with swap / mirror, evaluations that skip variants).
        for name, value in zip(knobs, (first_level, block, first_block, class_batch, mass_block)):
            setattr(S, name, value)
        try:
            hits = search(idx, query, k=k, swap=swap, mirror=mirror, min_similarity=floor, exclude_clip=exclude,
                          similarity=measure)
        finally:
            for name, value in zip(knobs, old):
                setattr(S, name, value)
        want = reference(idx, query, k, swap, mirror, floor, exclude, similarity=measure)
        assert [(h.row, h.similarity, h.distance) for h in hits] == want
        assert hits == brute_force(idx, query, k=k, swap=swap, mirror=mirror, min_similarity=floor,
                                   exclude_clip=exclude, similarity=measure)
        idx.close()


@settings(max_examples=60, deadline=None)
@given(sc=scenario(), swap=st.booleans(), mirror=st.booleans(), mass_block=st.sampled_from([1, 4, 32]))
def test_bounds_never_below_similarity(sc, swap, mirror, mass_block):
    frames, q_elems = sc
    with tempfile.TemporaryDirectory() as tmp:
        idx = make_index(Path(tmp), frames, graded=True)
        query = idx.table.take([0])
        s, _ = similarities(query, idx.table, swap=swap, mirror=mirror)
        old, S.MASS_BLOCK = S.MASS_BLOCK, mass_block
        try:
            block = similarity_bounds(idx, query, swap, mirror, kind="block")
            mass = similarity_bounds(idx, query, swap, mirror, kind="mass")
        finally:
            S.MASS_BLOCK = old
        cls = similarity_bounds(idx, query, swap, mirror, kind="class")
        assert np.all(cls >= s) and np.all(mass >= s) and np.all(block >= s)
        # Each bound refines the one before. 1e-12: the bounds are float64 formulas evaluated
        # from different sums (per class in float64, quantised masses, block maxima at a
        # different Mc); the inequalities hold exactly in real arithmetic, so rounding of
        # order 1e-16 is all that may invert them.
        assert np.all(cls <= mass + 1e-12)
        assert np.all(mass <= block + 1e-12)
        assert np.all(block <= 1.0)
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


def test_search_never_makes_the_dense_masses(tmp_path):
    """Opening an index and searching it (plain and with every variant) leaves the table's
    (N, 100) float32 masses unmade: 400 bytes a row the search does without (the summary
    works from the elements)."""
    rng = np.random.default_rng(8)
    table = random_table(rng, 3000)
    clip = ClipRecord(name="c", file_a="a", file_b="b", sha256_a="0" * 64, sha256_b="1" * 64, frame_time=0.01,
                      n_frames_a=3000, n_frames_b=3000, n_frames=3000, n_indexed=3000)
    path = write_index(tmp_path / "lazy.h5", [clip], table, IndexParams(0.5, 1, "0.1.0"))
    with open_index(path) as idx:
        row = int(np.flatnonzero(np.diff(idx.table.offsets) > 0)[5])
        for swap, mirror in ((False, False), (True, True)):
            q = idx.table.take([row])
            assert search(idx, q, k=10, swap=swap, mirror=mirror)[0].row == row
        assert idx.table._mass is None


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
    hits = search(idx, q, k=100, similarity="paper")
    assert len(hits) == 4
    assert [h.row for h in hits] == [r for r, _, _ in reference(idx, q, 100, similarity="paper")]
    # Frame 0 against itself, then the untangled one and the rest at 0 (nothing in common).
    assert hits[0] == Hit(row=0, clip="clip0", frame=0, time=0.0, similarity=1.0, distance=0.0)
    assert [h.similarity for h in hits[1:]] == [0.0, 0.0, 0.0]
    assert [h.row for h in hits[1:]] == [1, 2, 3]
    assert search(idx, q, k=100, min_similarity=0.5, similarity="paper") == hits[:1]
    assert search(idx, q, k=3, min_similarity=1.01) == []
    graded = search(idx, q, k=100)
    assert [(h.row, h.similarity, h.distance) for h in graded] == reference(idx, q, 100)
    # Graded: the untangled frame (mass 0) scores 0.9 c / (0.6 + c) + 0.1 (equal poses);
    # rel 1e-6: the stored GLI is float32.
    c = MASS_OFFSET
    assert graded[1].row == 1 and graded[1].similarity == pytest.approx(0.9 * c / (0.6 + c) + 0.1, rel=1e-6)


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
    hits = search(idx, q, k=4, similarity="paper")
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
    pool = S._Pool(1)
    pool.add(np.array([7, 2, 4, 9]), np.array([0.5, 1.0, 0.97, 1.0]), np.arange(4.0)[:, None])
    rows, b, extra = pool.pop_best(2)
    assert sorted(rows) == [2, 9] and list(b) == [1.0, 1.0] and sorted(extra[:, 0]) == [1.0, 3.0]
    pool.prune(top)                              # s_k = 1.0 at row 9: 0.97 and 0.5 cannot beat it
    assert len(pool) == 0 and pool.best() == -np.inf


def wide_table(rng, n, mean=12.0, scale=1.0):
    """Frames over all 100 path pairs, in runs of similar frames (as in a clip)."""
    base = random_table(rng, max(1, n // 8), mean)
    rows = np.minimum(np.arange(n) // 8, base.n_frames - 1)
    t = base.take(rows)
    fr = t.element_frame()
    pp = (t.path_pair.astype(np.int64) * 4 + rng.integers(0, 4, len(fr))) % 100
    order = np.lexsort((pp, fr))
    g = t.gli * np.exp(rng.normal(0, 0.1, len(fr))) * scale
    return TangleTable.from_elements(n, fr[order], pp[order], t.kind[order], t.twist[order], g[order])


def index_of(tmp_path, table, name="w.h5"):
    n = table.n_frames
    clips = [ClipRecord(name="w", file_a="a", file_b="b", sha256_a="0" * 64, sha256_b="1" * 64, frame_time=0.01,
                        n_frames_a=n, n_frames_b=n, n_frames=n, n_indexed=n)]
    return open_index(write_index(tmp_path / name, clips, table, IndexParams(0.5, 1, "0.1.0"))).load()


@pytest.mark.parametrize("mass_block", [1, 5, 32])
def test_one_pass_mass_bound_equals_per_variant_maximum(tmp_path, mass_block):
    """The mass kernels read each path pair once for all variants; that must give exactly the
    largest of the variants' own bounds (integer sums, the same float64 formula per variant:
    no tolerance), at least the float32 path-pair bound and at most what rounding the masses
    up to the summary's unit can add."""
    idx = index_of(tmp_path, wide_table(np.random.default_rng(5), 700))
    summary = S.Searcher(idx, "paper").mass_summary(mass_block)
    blocks = np.arange(len(summary.mass_lo))
    paper = (0.0, 0.0)              # (offset, pose weight) of the paper's measure
    mass, total = idx.mass_columns.astype(np.float64), idx.total_mass
    for row in (3, 250, 699):
        variants = S.query_variants(idx.table.take([row]), True, True)
        _, joint = S._mass_bounds(S._MassQuery(variants, summary, paper), blocks)
        _, joint_blocks = S._mass_bounds(S._MassQuery(variants, summary, paper), blocks[::-1].copy())
        each = [S._mass_bounds(S._MassQuery([v], summary, paper), blocks)[1] for v in variants]
        assert np.array_equal(joint, np.max(each, axis=0))
        assert np.array_equal(np.sort(joint), np.sort(joint_blocks))     # block order does not matter
        block_bound = np.repeat(S._block_bounds(S._MassQuery(variants, summary, paper)), mass_block)[: idx.n_frames]
        # 1e-12: float64 rounding of formulas that compare exactly in real arithmetic.
        assert np.all(joint <= block_bound + 1e-12)
        for v, got in zip(variants, each):
            q = np.bincount(v.path_pair.astype(np.int64), weights=np.abs(v.gli), minlength=100)
            mq = q.sum()
            inter = np.minimum(q[:, None], mass).sum(axis=0)        # float64, from the float32 masses
            plain = S.similarity_bound(mq + total - 2 * inter, mq + total, 0.0, 0.0)
            assert np.all(got >= plain)
            # Each of the variant's path pairs rounds up by less than one unit (float64
            # rounding of the sums aside: 1e-12).
            loose = 2 * np.count_nonzero(q) * summary.unit / (mq + total)
            assert np.all(got <= plain + loose + 1e-12)


@pytest.mark.parametrize("scale", [1e-4, 1.0, 3e4])
def test_search_exact_whatever_the_mass_scale(tmp_path, scale):
    """The quantisation unit follows the largest column mass (down to 2^-shift with shift < 0
    for very large masses): the search stays exact."""
    idx = index_of(tmp_path, wide_table(np.random.default_rng(8), 900, scale=scale))
    assert (S.Searcher(idx, "paper").mass_summary(S.MASS_BLOCK).shift < 0) == (scale > 1e4)
    for row, sym in ((11, False), (400, True), (888, True)):
        q = idx.table.take([row])
        hits = search(idx, q, k=7, swap=sym, mirror=sym)
        assert [(h.row, h.similarity, h.distance) for h in hits] == reference(idx, q, 7, sym, sym)


def test_variants_are_evaluated_only_where_they_can_win(medium, monkeypatch):
    """With swap and mirror, a variant's exact distances are computed only for the rows whose
    class bound for that variant can still beat the k-th best; the hits stay those of the
    full comparison (variant order and the first variant on ties included)."""
    log = []
    real_similarities, real_evaluate = S.variant_similarities, S._evaluate

    def similarities_(variant, table, rows, similarity):
        log[-1].append(len(rows))
        return real_similarities(variant, table, rows, similarity)

    def evaluate_(searcher, variants, top, rows, per_variant):
        log.append([len(rows)])
        return real_evaluate(searcher, variants, top, rows, per_variant)

    monkeypatch.setattr(S, "variant_similarities", similarities_)
    monkeypatch.setattr(S, "_evaluate", evaluate_)
    monkeypatch.setattr(S, "FIRST_BLOCK", 4)
    monkeypatch.setattr(S, "BLOCK", 16)
    for nth in (5, 700, 2900):
        row = int(np.flatnonzero(np.diff(medium.table.offsets) > 0)[nth])
        q = medium.table.take([row])
        hits = search(medium, q, k=6, swap=True, mirror=True)
        assert [(h.row, h.similarity, h.distance) for h in hits] == reference(medium, q, 6, True, True)
    # Some batch left a variant out, entirely or for some of its rows.
    assert any(len(calls) < 5 or min(calls[1:]) < calls[0] for calls in log)


def test_element_class_keys_and_the_key_of_a_damaged_element():
    """Class key = path_pair * 24 + kind * 6 + twist * 2 + (gli < 0), worked out by hand;
    an element with an impossible path pair, kind or twist gets KEY_SPACE (2400), which no
    query class uses, so the class bound stays an upper bound on a damaged index."""
    from types import SimpleNamespace

    table = SimpleNamespace(path_pair=np.array([0, 0, 99, 5, 100, 5, 5], dtype=np.uint8),
                            kind=np.array([0, 0, 3, 1, 0, 4, 1], dtype=np.uint8),
                            twist=np.array([0, 0, 2, 1, 0, 0, 3], dtype=np.uint8),
                            gli=np.array([0.7, -0.7, -2.0, 0.0, 1.0, 1.0, 1.0]))
    keys = S._element_classes(table)
    assert keys.dtype == np.uint16
    assert keys.tolist() == [0, 1, 99 * 24 + 18 + 4 + 1, 5 * 24 + 6 + 2, 2400, 2400, 2400]


def summary_from_columns(cols: np.ndarray, total: np.ndarray, block: int) -> dict[str, np.ndarray]:
    """The mass summary worked out in numpy from the dense float32 (100, N) mass columns, as
    _MassSummary defines it (the search built it this way before it worked from the elements)."""
    levels = float(S.MASS_LEVELS)
    n = cols.shape[1]
    nb = -(-n // block)
    pad = np.zeros((cols.shape[0], nb * block), np.float32)
    pad[:, :n] = cols
    tiles3 = pad.reshape(cols.shape[0], nb, block)
    top = tiles3.view(np.uint32).max(axis=2).view(np.float32)     # non-finite sorts above finite
    largest = float(top.max())
    if not np.isfinite(largest):
        largest = float(top[np.isfinite(top)].max())
    shift = int(np.floor(np.log2(levels / largest)))
    while largest * 2.0 ** shift > levels:
        shift -= 1
    with np.errstate(invalid="ignore"):
        q = np.where(np.isfinite(tiles3), np.minimum(levels, np.ceil(tiles3.astype(np.float64) * 2.0 ** shift)),
                     levels)
    block_max = q.max(axis=2).astype(np.uint16)
    keep = block_max.T != 0                                       # (block, path pair), block after block
    blocks, pairs = np.nonzero(keep)
    totals = np.full(nb * block, np.nan)
    totals[:n] = total
    return {"shift": np.array(shift), "block_max": block_max, "tile_pp": pairs.astype(np.uint8),
            "tile_start": np.r_[0, np.cumsum(keep.sum(axis=1))], "tiles": q[pairs, blocks].astype(np.uint16),
            "mass_lo": np.nanmin(totals.reshape(nb, block), axis=1),
            "mass_hi": np.nanmax(totals.reshape(nb, block), axis=1)}


@pytest.mark.parametrize("damaged", [False, True])
def test_summary_from_elements_equals_the_one_from_dense_columns(damaged):
    """The summary the search computes from the elements, block by block, is the one the dense
    float32 mass columns give (every tile, block maximum and bound, exactly), also with
    masses that are NaN or infinite (a damaged file) and elements on a path pair past the
    last (ignored by the masses, as verify reports them); 4,999 rows leave a short block."""
    from types import SimpleNamespace

    from tangleidx.tanglelist import mass_from_elements

    rng = np.random.default_rng(31 + damaged)
    table = random_table(rng, 4_999)
    gli = table.gli.copy()
    pp = table.path_pair.copy()
    if damaged:
        gli[rng.choice(len(gli), 5, replace=False)] = [np.nan, np.inf, -np.inf, 3e38, -0.0]
        pp[rng.choice(len(pp), 3, replace=False)] = [100, 200, 255]
    table = TangleTable(table.offsets, pp, table.kind, table.twist, gli)
    cols, total = mass_from_elements(table.offsets, pp, gli)
    got = S._MassSummary(table, total, S.MASS_BLOCK)
    want = summary_from_columns(cols, total, S.MASS_BLOCK)
    assert got.shift == int(want["shift"]) and got.tiles.shape[0] > 100
    for name in ("block_max", "tile_pp", "tile_start", "tiles", "mass_lo", "mass_hi"):
        assert np.array_equal(getattr(got, name), want[name], equal_nan=damaged), name


def test_summary_and_class_keys_on_ranges_in_threads(monkeypatch):
    """Past 2 x 65536 rows (2 x 2^20 elements) the mass summary's and the class keys' kernels
    run on ranges of blocks (elements) in threads: three here, whatever the machine has, give
    the same arrays as one pass, to the bit. (A namespace stands in for the opened index:
    both read only its masses and table.)"""
    from types import SimpleNamespace

    from tangleidx.tanglelist import mass_from_elements

    rng = np.random.default_rng(23)
    table = random_table(rng, 250_000, mean=12.0)   # ~2.4 million elements
    cols, total = mass_from_elements(table.offsets, table.path_pair, table.gli)

    def summary_and_classes(cpus):
        monkeypatch.setattr(parallel, "usable_cpus", lambda: cpus)
        return S._MassSummary(table, total, S.MASS_BLOCK), S._element_classes(table)

    (one, one_keys), (three, three_keys) = summary_and_classes(1), summary_and_classes(3)
    assert table.n_elements > 2 * (1 << 20) and one.tiles.shape[0] > 0
    for name in ("tiles", "tile_pp", "tile_start", "block_max", "mass_lo", "mass_hi"):
        assert np.array_equal(getattr(one, name), getattr(three, name)), name
    assert np.array_equal(one_keys, three_keys)


def test_search_state_lives_in_the_searcher(medium):
    """Issue 17: the mass summary and class tables belong to a Searcher, not to attributes
    hung on the Index; one Searcher per measure, and an unknown measure is a one-line error."""
    row = int(np.flatnonzero(np.diff(medium.table.offsets) > 0)[10])
    q = medium.table.take([row])
    for measure in ("graded", "paper"):
        hits = search(medium, q, k=5, similarity=measure)
        assert S.Searcher(medium, measure).search(q, k=5) == hits
        assert hits == brute_force(medium, q, k=5, similarity=measure)
    assert not [name for name in vars(medium) if name.startswith("_search")]
    assert S.searcher_for(medium, "paper") is S.searcher_for(medium, "paper")
    assert S.searcher_for(medium, "paper") is not S.searcher_for(medium, "graded")
    with pytest.raises(InputError, match=r"^unknown similarity 'joints' \(graded or paper\)$"):
        search(medium, q, similarity="joints")


# --- large indexes against the plain-Python oracle (tests/oracle.py) -------------------------
# Hundreds to thousands of frames, k much smaller than N, so that the best-first search prunes
# most of the index and the k-th best is decided among near-ties. The oracle computes every
# similarity itself (its own edit distance and symmetries), nothing from tangleidx.distance.
# GLIs are multiples of 1/16, so masses and distances are exact sums (in float32 too) and
# only the final division rounds, the same in both: ties are exact and the comparison too.

import sys as _sys  # noqa: E402

_sys.path.insert(0, str(Path(__file__).resolve().parent))
import oracle  # noqa: E402

LARGE_PAIRS = (0, 1, 10, 11, 12, 21, 23, 32, 45, 54, 67, 76, 89, 98, 99)   # swap/mirror images included


def clip_like_table(rng, n: int) -> TangleTable:
    """n frames in runs (clips) over a vocabulary of a few dozen frames and their near
    variants (an element dropped, a GLI one step off): runs of one frame with the odd variant,
    so that a query has exact duplicates in many places (more than k: the tie rule by row
    decides) and many near-ties."""
    def element():
        return (int(rng.choice(LARGE_PAIRS)), int(rng.integers(0, 4)), int(rng.integers(0, 3)),
                float(rng.integers(8, 33) * rng.choice([-1, 1])) / 16.0)

    vocabulary = [[element() for _ in range(rng.integers(0, 6))] for _ in range(int(rng.integers(5, 40)))]
    for f in list(vocabulary):
        if f:
            vocabulary.append(f[:-1])
            p, k, t, g = f[0]
            vocabulary.append([(p, k, t, g + np.sign(g) / 16.0)] + f[1:])
    frames = []
    while len(frames) < n:
        base = int(rng.integers(len(vocabulary)))
        for _ in range(int(rng.integers(3, 40))):
            frames.append(vocabulary[base] if rng.random() < 0.8 else vocabulary[int(rng.integers(len(vocabulary)))])
    return table_of(frames[:n])


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(300, 2500), k=st.integers(1, 12), swap=st.booleans(),
       mirror=st.booleans(), exclude=st.booleans(), untangled_query=st.integers(0, 5),
       first_level=st.sampled_from([1, 3, 2048]), block=st.sampled_from([1, 16, 256]),
       first_block=st.sampled_from([1, 64]), class_batch=st.sampled_from([1, 5, 1024]),
       mass_block=st.sampled_from([1, 3, 32]))
def test_search_on_large_indexes_equals_the_plain_python_oracle(seed, n, k, swap, mirror, exclude, untangled_query,
                                                                first_level, block, first_block, class_batch,
                                                                mass_block):
    rng = np.random.default_rng(seed)
    table = clip_like_table(rng, n)
    knobs = ("FIRST_LEVEL", "BLOCK", "FIRST_BLOCK", "CLASS_BATCH", "MASS_BLOCK")
    old = [getattr(S, name) for name in knobs]
    with tempfile.TemporaryDirectory() as tmp:
        clips = [ClipRecord(name=f"c{i}", file_a="a", file_b="b", sha256_a="0" * 64, sha256_b="1" * 64,
                            frame_time=0.01, n_frames_a=m, n_frames_b=m, n_frames=m, n_indexed=m)
                 for i, m in enumerate([n // 2, n - n // 2])]
        idx = open_index(write_index(Path(tmp) / "l.h5", clips, table, IndexParams(0.5, 1, "0.1.0"))).load()
        try:
            frames = oracle.frames_of(idx.table)
            tangled = np.flatnonzero(np.diff(idx.table.offsets) > 0)
            # One query in six is untangled: every untangled frame ties with it at s = 1.
            row = int(rng.choice(tangled)) if len(tangled) and untangled_query else int(np.argmin(np.diff(idx.table.offsets)))
            skip = range(0, n // 2) if exclude else range(0)
            # Small levels, batches and blocks make the search prune row by row, where a bound
            # a little too tight or the tie rule turned round changes the hits.
            for name, value in zip(knobs, (first_level, block, first_block, class_batch, mass_block)):
                setattr(S, name, value)
            # The oracle computes the paper's measure.
            hits = search(idx, idx.table.take([row]), k=k, swap=swap, mirror=mirror,
                          exclude_clip="c0" if exclude else None, similarity="paper")
            want = oracle.top_k(frames[row], frames, k, swap, mirror, skip=skip)
            assert [h.row for h in hits] == [r for r, _, _ in want]
            # Exact sums of sixteenths on both sides, one division each: the same doubles
            # (1e-12 only in case a sum of more terms than measured ever rounds).
            assert np.allclose([h.similarity for h in hits], [s for _, s, _ in want], rtol=0, atol=1e-12)
            assert np.allclose([h.distance for h in hits], [d for _, _, d in want], rtol=0, atol=1e-12)
        finally:
            for name, value in zip(knobs, old):
                setattr(S, name, value)
            idx.close()


def test_the_large_indexes_are_pruned_and_full_of_ties(tmp_path):
    """The generator above gives what the property needs: most frames never evaluated
    exactly, and the k-th best tied with frames outside the top k."""
    rng = np.random.default_rng(4)
    n, k = 2000, 5
    table = clip_like_table(rng, n)
    idx = index_of(tmp_path, table)
    frames = oracle.frames_of(idx.table)
    evaluated = []
    real = S.variant_similarities

    def counting(variant, tbl, rows, similarity):
        evaluated.append(len(rows))
        return real(variant, tbl, rows, similarity)

    S.variant_similarities = counting
    try:
        ties = pruned = 0
        for row in np.flatnonzero(np.diff(idx.table.offsets) > 0)[::100]:
            evaluated.clear()
            hits = search(idx, idx.table.take([int(row)]), k=k, similarity="paper")   # the oracle's measure
            pruned += sum(evaluated) < n / 4
            everything = oracle.top_k(frames[int(row)], frames, n)
            s_k = hits[-1].similarity
            ties += sum(s == s_k for _, s, _ in everything) > sum(h.similarity == s_k for h in hits)
    finally:
        S.variant_similarities = real
        idx.close()
    # Of 18 queries: every one evaluated at most 65 of the 2,000 frames exactly (measured), and
    # in every one the k-th best tied with a frame left out of the top k (the tie rule decided).
    assert pruned == 18
    assert ties >= 15
