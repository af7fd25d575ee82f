"""Segment queries: the DTW against an independent reference, the pruned search equal to
brute force (random measures, a few thousand real-descriptor frames), and what it finds on
the samples (a time-stretched copy, the headlock hold)."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tangleidx import describe
from tangleidx import segments as seg
from tangleidx.errors import InputError
from tangleidx.index import ClipRecord, IndexParams, open_index, write_index
from tangleidx.segments import (MatrixMeasure, band_limits, brute_force_rows, brute_force_segments,
                                search_segments, top_rows)
from tangleidx.skeleton import load_character
from tangleidx.tanglelist import TangleTable


# ---------------------------------------------------------------------------------------
# An independent reference, written from the definition (docs/ALGORITHM.md)
# ---------------------------------------------------------------------------------------

def reference_dtw(d: np.ndarray, a: int, stop: int):
    """(cost, end, cells) of start a: every admissible path by recursion over (i, j, last
    step), weights 2 / 1 / 1, normalised by Q + M; the smallest end on ties."""
    q = d.shape[0]

    @functools.lru_cache(maxsize=None)
    def best(i, j, last):
        # least (weighted sum, cells) of a path from (0, a) to (i, j) whose last step is `last`
        if i == 0 and j == a:
            return (2.0 * d[0, a], 1) if last == "start" else (np.inf, 0)
        out = (np.inf, 0)
        if last == "diag" and i > 0 and j > a:
            for p in ("start", "diag", "h", "v"):
                c, n = best(i - 1, j - 1, p)
                out = min(out, (c + 2.0 * d[i, j], n + 1), key=lambda x: x[0])
        if last == "h" and j > a:
            for p in ("start", "diag", "v"):
                c, n = best(i, j - 1, p)
                out = min(out, (c + d[i, j], n + 1), key=lambda x: x[0])
        if last == "v" and i > 0:
            for p in ("start", "diag", "h"):
                c, n = best(i - 1, j, p)
                out = min(out, (c + d[i, j], n + 1), key=lambda x: x[0])
        return out

    result = (np.inf, -1, 0)
    for b in range(a, stop):
        m = b - a + 1
        for last in ("start", "diag", "h", "v"):
            c, n = best(q - 1, b, last)
            if c < np.inf and c / (q + m) < result[0]:
                result = (c / (q + m), b, n)
    return result


def reference_top(d: np.ndarray, clips, k: int, excluded=None):
    cands = []
    for r0, r1 in clips:
        if (r0, r1) == excluded:
            continue
        for a in range(r0, r1):
            cost, b, n = reference_dtw(d, a, r1)
            if b >= 0:
                cands.append((cost, a, b, n))
    picked = []
    for cost, a, b, n in sorted(cands):
        if all(min(b, pb) - max(a, pa) + 1 <= 0.5 * min(b - a + 1, pb - pa + 1) for _, pa, pb, _ in picked):
            picked.append((cost, a, b, n))
        if len(picked) == k:
            break
    return picked


def as_tuples(r):
    return [(float(c), int(a), int(b), int(n)) for c, a, b, n in zip(r.cost, r.start, r.end, r.length)]


def test_band_limits_hold_every_admissible_path():
    # the band is what the DP reads: every path's cell must lie in it. Reference: walk all
    # admissible step sequences of a small Q and collect the cells of complete paths.
    for q in (1, 2, 3, 5, 6):
        lo, hi = band_limits(q)
        seen = set()

        def walk(i, t, last, cells):
            if i == q - 1 and (q + 1) // 2 - 1 <= t <= 2 * q - 1:
                seen.update(cells)
            for step, (di, dt) in (("d", (1, 1)), ("h", (0, 1)), ("v", (1, 0))):
                if step == last and step != "d":
                    continue
                if i + di < q and t + dt < 2 * q:
                    walk(i + di, t + dt, step, cells + [(i + di, t + dt)])

        walk(0, 0, "s", [(0, 0)])
        assert all(lo[i] <= t <= hi[i] for i, t in seen)
        # and the band is not wider than the cells of complete paths (so the bounds stay tight)
        assert sum(hi - lo + 1) == len(seen)


@pytest.mark.parametrize("seed", range(6))
def test_dtw_and_nms_equal_the_reference(seed):
    rng = np.random.default_rng(seed)
    q, n = int(rng.integers(1, 6)), int(rng.integers(4, 26))
    # values on a grid of 0.1: many exact ties, to check the tie rules too
    d = rng.integers(0, 11, (q, n)) / 10.0
    clips = [(0, n // 3), (n // 3, n)]
    got = as_tuples(brute_force_rows(MatrixMeasure(d), clips, k=3, n_rows=n))
    want = reference_top(d, clips, 3)
    assert [x[1:] for x in got] == [x[1:] for x in want]
    np.testing.assert_allclose([x[0] for x in got], [x[0] for x in want], rtol=0, atol=1e-12)  # sums of 0.1s
    for _, a, b, _ in got:
        assert (q + 1) // 2 <= b - a + 1 <= 2 * q          # the slope band keeps 0.5x..2x


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 7), st.integers(1, 90), st.integers(1, 6), st.integers(1, 9), st.integers(0, 2**32 - 1),
       st.booleans(), st.booleans())
def test_pruned_search_equals_brute_force(q, n, k, block, seed, coarse, exclude):
    rng = np.random.default_rng(seed)
    d = rng.random((q, n))
    if coarse:
        d = np.round(d, 1)                      # ties between starts
    lower = d * rng.random((q, n)) ** 3         # valid but loose lower bounds
    cuts = np.sort(rng.choice(np.arange(1, n), size=min(n - 1, int(rng.integers(0, 4))), replace=False))
    edges = [0, *cuts.tolist(), n]
    clips = list(zip(edges[:-1], edges[1:]))
    excluded = clips[int(rng.integers(len(clips)))] if exclude else None
    m = MatrixMeasure(d, lower, block=block)
    # one block, one start at a time: every pruning decision is taken (the default batches
    # would evaluate most of so small an index at once)
    saved = seg._START_BATCH, seg._BLOCK_BATCH
    seg._START_BATCH, seg._BLOCK_BATCH = 1, 1
    try:
        fast = top_rows(m, clips, k, excluded, n_rows=n)
    finally:
        seg._START_BATCH, seg._BLOCK_BATCH = saved
    slow = brute_force_rows(m, clips, k, excluded, n_rows=n)
    assert as_tuples(fast) == as_tuples(slow)


def test_pruning_skips_most_exact_distances():
    # three planted matches in noise: the search must find them with a small part of the cells
    rng = np.random.default_rng(3)
    q, n = 20, 3000
    d = 0.5 + 0.5 * rng.random((q, n))
    for at in (300, 1200, 2500):
        d[np.arange(q), at + np.arange(q)] = 0.01 * at / 300
    m = MatrixMeasure(d, 0.9 * d, block=32)
    fast = top_rows(m, [(0, n)], 3, n_rows=n)
    slow = brute_force_rows(m, [(0, n)], 3, n_rows=n)
    assert as_tuples(fast) == as_tuples(slow)
    assert fast.start.tolist() == [300, 1200, 2500] and fast.end.tolist() == [319, 1219, 2519]
    assert fast.n_exact_cells < 0.1 * slow.n_exact_cells     # measured ~2 %; 10 % leaves room


# ---------------------------------------------------------------------------------------
# On real descriptors
# ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def samples(sample_index):
    return open_index(sample_index).load()


@pytest.fixture(scope="module")
def jittered_index(samples, tmp_path_factory):
    """~3000 frames: the samples' frames walked at random speeds in 8 clips, GLI jittered
    (as benchmarks/synthetic.py does, smaller), so many segments are alike but none equal."""
    rng = np.random.default_rng(11)
    t = samples.table
    rows, clips = [], []
    for c in range(8):
        src = samples.clips[int(rng.integers(samples.n_clips))]
        m = int(rng.integers(300, 450))
        pos = np.clip(np.round(rng.uniform(0, 20) + np.arange(m) * rng.uniform(0.5, 1.5)), 0, None).astype(int)
        pos = np.abs((pos % (2 * src.n_indexed - 2)) - (src.n_indexed - 1))  # ping-pong
        rows.append(src.first_row + src.n_indexed - 1 - pos)
        clips.append(ClipRecord(name=f"c{c}", file_a="a.bvh", file_b="b.bvh", sha256_a="0" * 64,
                                sha256_b="1" * 64, frame_time=1 / 30, n_frames_a=m, n_frames_b=m, n_frames=m,
                                n_indexed=m))
    big = t.take(np.concatenate(rows))
    gli = big.gli * np.exp(rng.normal(0, 0.05, len(big.gli)))
    table = TangleTable(big.offsets, big.path_pair, big.kind, big.twist, gli, weight=big.weight, pose=big.pose)
    path = write_index(tmp_path_factory.mktemp("seg") / "j.h5", clips, table, IndexParams(0.5, 1, "0.1.0"))
    return open_index(path).load()


@pytest.mark.parametrize("sym", [False, True])
@pytest.mark.parametrize("similarity", ["graded", "paper"])
def test_topology_measure_equals_the_frame_similarity(jittered_index, samples, sym, similarity):
    # the compiled pair distance and class bound against distance.similarities and the
    # search's own class bound, on random pairs (tangled and not) of real descriptors
    from tangleidx.distance import similarities
    from tangleidx.search import similarity_bounds
    from tangleidx.segments import TopologyMeasure

    idx = jittered_index
    c = samples.clip("headlock")
    query = samples.table.take(np.arange(c.first_row + 15, c.first_row + 45))
    m = TopologyMeasure(idx, query, swap=sym, mirror=sym, similarity=similarity)
    rng = np.random.default_rng(5)
    qi, rows = rng.integers(0, query.n_frames, 300), rng.integers(0, idx.n_frames, 300)
    d, lb = m.distances(qi, rows), m.lower_bounds(qi, rows)
    want = np.array([1.0 - similarities(query.take([i]), idx.table, rows=[r], swap=sym, mirror=sym,
                                        similarity=similarity)[0][0] for i, r in zip(qi, rows)])
    bound = np.array([1.0 - similarity_bounds(idx, query.take([i]), swap=sym, mirror=sym, rows=[r], kind="class",
                                              similarity=similarity)[0] for i, r in zip(qi, rows)])
    np.testing.assert_allclose(d, want, rtol=0, atol=1e-12)     # same sums in another order
    # the per-pair bound is the search's class bound, tightened by the exact pose term (graded)
    assert np.all(lb >= bound - 1e-12)
    if similarity == "paper":
        np.testing.assert_allclose(lb, bound, rtol=0, atol=1e-12)
    assert np.all(lb <= d + 1e-12) and 0 < np.mean(d) < 1
    blb = m.block_lower_bounds()
    assert np.all(blb[qi, rows // m.block] <= lb + 1e-12)


def test_search_equals_brute_force_on_thousands_of_frames(jittered_index, samples):
    idx = jittered_index
    assert idx.n_frames > 2500
    c = samples.clip("headlock")
    query = samples.table.take(np.arange(c.first_row + 30, c.first_row + 50))   # into the hold
    for exclude, similarity in ((None, "graded"), ("c0", "graded"), (None, "paper")):
        fast = search_segments(idx, query, k=5, exclude_clip=exclude, similarity=similarity)
        slow = brute_force_segments(idx, query, k=5, exclude_clip=exclude, similarity=similarity)
        assert len(fast) == 5
        assert fast == slow       # same arithmetic on the same distances: equal, not close


def _resampled(positions: np.ndarray, f0: int, f1: int, factor: float) -> np.ndarray:
    """Frames f0..f1 (inclusive) linearly resampled to ``factor`` times as many frames."""
    n = int(round((f1 - f0 + 1) * factor))
    t = np.linspace(f0, f1, n)
    i = np.minimum(np.floor(t).astype(int), f1 - 1)
    w = (t - i)[:, None, None]
    return (1 - w) * positions[i] + w * positions[i + 1]


def test_time_stretched_copy_finds_the_original(samples, samples_dir):
    a = load_character(samples_dir / "headlock_A.bvh").positions
    b = load_character(samples_dir / "headlock_B.bvh").positions
    f0, f1 = 20, 59           # the wrap: approach into the hold, 40 frames
    query = describe(_resampled(a, f0, f1, 1.5), _resampled(b, f0, f1, 1.5))
    assert query.n_frames == 60
    top = search_segments(samples, query, k=3)[0]
    assert top.clip == "headlock"
    # the original span, at its own length (2/3 of the query's): a few frames of slack at
    # the ends, where the frames that change little can be matched either way
    assert abs(top.start - f0) <= 3 and abs(top.end - f1) <= 3
    assert abs((top.end - top.start + 1) - 40) <= 4
    assert top.score > 0.9


def _hold(index, name: str) -> tuple[int, int]:
    """The hold of a headlock clip from its TangleLists: the final run of frames whose set of
    (path pair, kind) differs from the last frame's in at most a quarter of it."""
    t = index.table
    c = index.clip(name)

    def keys(r):
        e = slice(t.offsets[r], t.offsets[r + 1])
        return set(zip(t.path_pair[e].tolist(), t.kind[e].tolist()))

    last = keys(c.first_row + c.n_indexed - 1)
    f = c.n_indexed - 1
    while f > 0 and len(keys(c.first_row + f - 1) ^ last) <= len(last) // 4:
        f -= 1
    return f, c.n_indexed - 1


def test_headlock_hold_finds_the_other_hold(samples):
    h0, h1 = _hold(samples, "headlock")
    b0, b1 = _hold(samples, "headlock_b")
    assert h0 > 20 and b0 > 20      # there is an approach before each hold
    c = samples.clip("headlock")
    query = samples.table.take(np.arange(c.first_row + h0, c.first_row + h1 + 1))
    top = search_segments(samples, query, k=3, exclude_clip="headlock")[0]
    assert top.clip == "headlock_b"
    inter = min(top.end, b1) - max(top.start, b0) + 1
    union = max(top.end, b1) - min(top.start, b0) + 1
    assert inter / union >= 0.5
    # not the approach: (almost) all of the segment inside the hold
    assert top.start >= b0 - 2


def test_bad_input(samples):
    q = samples.table.take([0, 1, 2])
    with pytest.raises(InputError):
        search_segments(samples, q, k=0)
    with pytest.raises(InputError):
        search_segments(samples, "headlock:0-5")
    with pytest.raises(Exception, match="nope"):
        search_segments(samples, q, exclude_clip="nope")


# ---------------------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------------------

def test_cli_span_query(sample_index):
    import json

    from clitools import one_line_error, run

    r = run(["query", sample_index, "headlock:36-89", "-k", "2", "--exclude-clip", "--format", "json"])
    assert r.exit_code == 0, r.stderr
    lines = [json.loads(x) for x in r.stdout.splitlines()]
    assert [x["rank"] for x in lines] == [1, 2] and lines[0]["clip"] == "headlock_b"
    for x in lines:
        assert x["frame"] == x["start"] <= x["end"] and x["similarity"] == x["score"]
        assert x["end_time"] >= x["start_time"] and 0.0 <= x["score"] <= 1.0
    # seconds and stdin give the same answer for the same frames (1.2 s = frame 36 at 30 fps)
    t = run(["query", sample_index, "-", "-k", "2", "--exclude-clip", "--format", "tsv"],
            input="# spans\nheadlock@1.2-2.9667\n")
    assert t.exit_code == 0, t.stderr
    header, *rows = t.stdout.splitlines()
    assert header.split("\t")[:5] == ["query", "rank", "clip", "start", "end"]
    assert rows[0].split("\t")[2:5] == ["headlock_b", str(lines[0]["start"]), str(lines[0]["end"])]
    table = run(["query", sample_index, "headlock:36-89", "-k", "1"])
    assert "segment" in table.stdout and "headlock" in table.stdout
    one_line_error(run(["query", sample_index, "headlock:36-900"]), "frame 900 is out of range")
    one_line_error(run(["query", sample_index, "headlock:50-40"]), "comes after")


def test_span_of_files_equals_the_indexed_span(samples, samples_dir):
    from tangleidx.segments import resolve_span

    files = resolve_span(samples, f"{samples_dir / 'headlock_A.bvh'},{samples_dir / 'headlock_B.bvh'}:20-59")
    indexed = resolve_span(samples, "headlock:20-59")
    assert files.clip is None and indexed.clip == "headlock"
    assert (files.start, files.end, indexed.start, indexed.end) == (20, 59, 20, 59)
    # the same frames described from the same files: the same segments come back, scores equal
    # but for the index's float32 GLI (relative 6e-8 per element; 1e-6 leaves room)
    a, b = search_segments(samples, files.table, k=2), search_segments(samples, indexed.table, k=2)
    assert [(s.clip, s.start, s.end, s.length) for s in a] == [(s.clip, s.start, s.end, s.length) for s in b]
    np.testing.assert_allclose([s.score for s in a], [s.score for s in b], rtol=0, atol=1e-6)


def test_untangled_walk_finds_untangled_spans(samples):
    # 'apart' (A walks across the room, B 2.6 m away) is never tangled: its span must find
    # spans where nobody is tangled either, in other clips
    c = samples.clip("apart")
    query = samples.table.take(np.arange(c.first_row + 10, c.first_row + 50))
    assert query.n_elements == 0
    found = search_segments(samples, query, k=3, exclude_clip="apart")
    assert len(found) == 3
    counts = np.diff(samples.table.offsets)
    for s in found:
        assert s.clip != "apart" and counts[s.start_row:s.end_row + 1].sum() == 0, s
