"""Building an index from BVH pairs: content, updates (skip / re-index / keep / prune), bad
files, jobs=2 == jobs=1, and interruption (staging and resume)."""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import h5py
import numpy as np
import pytest

import tangleidx
from tangleidx import build as B
from tangleidx import fsutil, index as ix
from tangleidx.build import ClipSource, build_index, staging_dir
from tangleidx.bvh_io import Motion, write_bvh
from tangleidx.errors import BVHError, IndexError_, InputError, PairingError
from tangleidx.index import open_index
from tangleidx.verify import verify
from tangleidx.samples import make_scene
from tangleidx.search import brute_force, search
from tangleidx.skeleton import load_character

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
SCENES = {"headlock": 24, "hug": 18, "apart": 12}      # scene -> frames written (hug: Mixamo names)


@pytest.fixture(scope="module")
def motions() -> dict[str, tuple[Motion, Motion]]:
    out = {}
    for name, n in SCENES.items():
        a, b = make_scene(name)
        ma, mb = a.motion(), b.motion()
        out[name] = tuple(Motion(skeleton=m.skeleton, frames=m.frames[:n], frame_time=m.frame_time)
                          for m in (ma, mb))
    return out


@pytest.fixture()
def capture(tmp_path, motions) -> tuple[Path, list[ClipSource]]:
    folder = tmp_path / "capture"
    folder.mkdir()
    sources = []
    for name, (ma, mb) in motions.items():
        fa, fb = folder / f"{name}_A.bvh", folder / f"{name}_B.bvh"
        write_bvh(fa, ma)
        write_bvh(fb, mb)
        sources.append(ClipSource(name, fa, fb))
    return folder, sources


def quiet(messages: list[str]):
    return messages.append


def content(path: Path) -> dict[str, object]:
    """Every dataset and attribute of an index, for comparing builds."""
    out: dict[str, object] = {}
    with h5py.File(path, "r") as f:
        for key, value in f.attrs.items():
            out[f"@{key}"] = value
        for key, value in f["params"].attrs.items():
            out[f"params@{key}"] = value

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
        f.visititems(visit)
    return out


def same_content(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_build_content(tmp_path, capture):
    folder, sources = capture
    warnings: list[str] = []
    report = build_index(sources, tmp_path / "i.h5", progress=False, warn=quiet(warnings))
    assert warnings == []
    assert (report.indexed, report.reused, report.resumed, report.skipped, report.dropped) == (3, 0, 0, 0, 0)
    assert report.clips == 3 and report.frames == report.frames_indexed == 24 + 18 + 12
    t = report.timings
    assert report.written and set(t) == {"hash", "parse", "kinematics", "describe", "gli", "untangle", "write"}
    assert all(v >= 0 for v in t.values()) and t["gli"] > 0 and t["untangle"] > 0
    assert t["describe"] == pytest.approx(t["gli"] + t["untangle"], rel=1e-12)   # the two parts, summed
    assert not staging_dir(tmp_path / "i.h5").exists()
    assert verify(tmp_path / "i.h5") == []
    with open_index(tmp_path / "i.h5") as idx:
        assert [c.name for c in idx.clips] == ["apart", "headlock", "hug"]          # sorted by name
        assert idx.params.threshold == 0.5 and idx.params.stride == 1
        assert idx.params.tangleidx_version == tangleidx.__version__ and idx.params.skeleton_map == ""
        for c in idx.clips:
            src = next(s for s in sources if s.name == c.name)
            assert c.file_a == str(src.file_a) and c.file_b == str(src.file_b)
            assert c.sha256_a == hashlib.sha256(src.file_a.read_bytes()).hexdigest()
            assert c.sha256_b == hashlib.sha256(src.file_b.read_bytes()).hexdigest()
            assert c.n_frames == c.n_frames_a == c.n_frames_b == c.n_indexed == SCENES[c.name]
            assert c.frame_time == pytest.approx(1 / 30, rel=1e-6)     # BVH text keeps 10 digits
            ca, cb = load_character(src.file_a), load_character(src.file_b)
            assert c.mapping_a == ca.mapping and c.mapping_b == cb.mapping and c.length_unit == ca.unit_hint
            expect = tangleidx.describe(ca.positions, cb.positions, threshold=0.5)
            got = idx.table.take(np.arange(c.first_row, c.first_row + c.n_indexed))
            assert np.array_equal(got.offsets, expect.offsets) and np.array_equal(got.kind, expect.kind)
            assert np.array_equal(got.path_pair, expect.path_pair) and np.array_equal(got.twist, expect.twist)
            assert np.array_equal(got.gli, expect.gli.astype(np.float32).astype(np.float64))
            assert list(idx.frame_number[c.first_row:c.first_row + c.n_indexed]) == list(range(c.n_indexed))
        assert idx.clip("hug").mapping_a["pelvis"] == "mixamorig:Hips"
        assert idx.clip("headlock").mapping_a["pelvis"] == "Hips"
        tangled = np.diff(idx.table.offsets) > 0
        hl = idx.clip("headlock")
        assert tangled[hl.first_row:hl.first_row + hl.n_indexed].any()     # a headlock is tangled
        ap = idx.clip("apart")
        assert not tangled[ap.first_row:ap.first_row + ap.n_indexed].any()  # apart is not


def test_rerun_skips_unchanged(tmp_path, capture):
    _, sources = capture
    path = tmp_path / "i.h5"
    build_index(sources, path, progress=False)
    before, stamp = path.read_bytes(), path.stat().st_mtime_ns
    report = build_index(sources, path, progress=False)
    assert (report.indexed, report.reused, report.written, report.frames_indexed) == (0, 3, False, 0)
    assert report.timings["parse"] == 0 and report.timings["describe"] == 0
    assert path.read_bytes() == before and path.stat().st_mtime_ns == stamp


def test_changed_file_is_reindexed(tmp_path, capture, motions):
    _, sources = capture
    path = tmp_path / "i.h5"
    build_index(sources, path, progress=False)
    old = content(path)
    ma, mb = motions["hug"]
    write_bvh(sources[1].file_b, Motion(skeleton=mb.skeleton, frames=mb.frames[::-1].copy(),
                                        frame_time=mb.frame_time))        # B plays backwards
    report = build_index(sources, path, progress=False)
    assert (report.indexed, report.reused, report.frames_indexed, report.written) == (1, 2, 18, True)
    with open_index(path) as idx, h5py.File(path) as f:
        hug = idx.clip("hug")
        assert hug.sha256_b == hashlib.sha256(sources[1].file_b.read_bytes()).hexdigest()
        assert hug.sha256_b != old["clips/sha256_b"][2].decode()
        for name in ("apart", "headlock"):       # the others are byte for byte the same
            c = idx.clip(name)
            rows = slice(c.first_row, c.first_row + c.n_indexed)
            assert np.array_equal(f["frames/pose"][rows], old["frames/pose"][rows])
    assert verify(path) == []


def test_missing_sources_kept_unless_pruned(tmp_path, capture):
    _, sources = capture
    path = tmp_path / "i.h5"
    build_index(sources, path, progress=False)
    only = [s for s in sources if s.name != "apart"]
    report = build_index(only, path, progress=False)
    assert (report.reused, report.kept, report.dropped, report.written, report.clips) == (2, 1, 0, False, 3)
    report = build_index(only, path, progress=False, prune=True)
    assert (report.reused, report.kept, report.dropped, report.written, report.clips) == (2, 0, 1, True, 2)
    with open_index(path) as idx:
        assert [c.name for c in idx.clips] == ["headlock", "hug"] and idx.n_frames == 24 + 18
    assert verify(path) == []


def test_new_parameters_reindex_everything(tmp_path, capture):
    _, sources = capture
    path = tmp_path / "i.h5"
    build_index(sources, path, progress=False)
    report = build_index(sources, path, progress=False, stride=5)
    assert (report.indexed, report.reused) == (3, 0)
    with open_index(path) as idx:
        hl = idx.clip("headlock")                                       # 24 frames: 0, 5, ..., 20
        assert hl.n_frames == 24 and hl.n_indexed == 5
        assert list(idx.frame_number[hl.first_row:hl.first_row + 5]) == [0, 5, 10, 15, 20]
        assert idx.params.stride == 5
        # The strided rows are exactly the full build's frames 0, 5, ...
        ca, cb = load_character(sources[0].file_a), load_character(sources[0].file_b)
        full = tangleidx.describe(ca.positions, cb.positions)
        got = idx.table.take(np.arange(hl.first_row, hl.first_row + 5))
        assert got.equals(full.take([0, 5, 10, 15, 20]), atol=1e-6)       # float32 GLI, |g| < 10
    report = build_index(sources, path, progress=False, stride=5, threshold=0.4)
    assert (report.indexed, report.reused) == (3, 0)


def test_build_params_keep_an_existing_index(tmp_path, capture):
    """A rebuild keeps the index's stride and threshold unless they are given (so its clips stay
    reusable); a new index, or a file that is no index, gets 1 and the default threshold."""
    from tangleidx.build import build_params
    from tangleidx.subtangles import DEFAULT_THRESHOLD

    _, sources = capture
    path = tmp_path / "i.h5"
    assert build_params(path) == (1, DEFAULT_THRESHOLD)
    build_index(sources[:1], path, progress=False, stride=3, threshold=0.4)
    assert build_params(path) == (3, 0.4)
    assert build_params(path, stride=2) == (2, 0.4)
    assert build_params(path, threshold=0.7) == (3, 0.7)
    stride, threshold = build_params(path)
    assert build_index(sources[:1], path, progress=False, stride=stride, threshold=threshold).reused == 1
    junk = tmp_path / "junk.h5"
    junk.write_text("not an index")
    assert build_params(junk) == (1, DEFAULT_THRESHOLD)


def test_skeleton_map_is_a_parameter(tmp_path, capture):
    _, sources = capture
    cmu = [s for s in sources if s.name != "hug"]
    mapping = load_character(cmu[0].file_a).mapping
    path = tmp_path / "i.h5"
    report = build_index(cmu, path, progress=False, skeleton_map=mapping)
    assert report.indexed == 2
    with open_index(path) as idx:
        assert idx.params.skeleton_map.startswith('{"chest":') and idx.clip("apart").mapping_a == mapping
    assert build_index(cmu, path, progress=False, skeleton_map=dict(mapping)).reused == 2
    assert build_index(cmu, path, progress=False).indexed == 2          # detection: other parameters


def test_bad_files_are_skipped_or_fatal(tmp_path, capture):
    folder, sources = capture
    path = tmp_path / "i.h5"
    bad = sources[2].file_a                                              # apart_A.bvh
    text = bad.read_text()
    bad.write_text(text[: len(text) // 2])                               # truncated
    missing = ClipSource("ghost", folder / "ghost_A.bvh", folder / "ghost_B.bvh")
    warnings: list[str] = []
    report = build_index(sources + [missing], path, progress=False, warn=quiet(warnings))
    assert (report.indexed, report.skipped, report.clips) == (2, 2, 2)
    assert len(warnings) == 2 and all("\n" not in w for w in warnings)
    assert warnings[0] == f"{folder / 'ghost_A.bvh'}: cannot read the file: No such file or directory"
    assert warnings[1].startswith(f"{bad}: ")
    assert report.warnings == warnings
    before = path.read_bytes()
    with pytest.raises(BVHError) as e:
        build_index(sources, path, progress=False, strict=True, stride=2)
    assert str(e.value).startswith(f"{bad}: ")
    assert path.read_bytes() == before                                   # nothing written
    bad.write_text("not a bvh file\n")
    with pytest.raises(InputError, match="nothing to index: 1 clip\\(s\\) skipped"):
        build_index([sources[2]], tmp_path / "j.h5", progress=False, warn=quiet([]))
    assert not (tmp_path / "j.h5").exists()


def test_pairing_checks(tmp_path, capture, motions):
    folder, sources = capture
    ma, mb = motions["headlock"]
    write_bvh(folder / "fast_B.bvh", Motion(skeleton=mb.skeleton, frames=mb.frames, frame_time=1 / 120))
    write_bvh(folder / "short_B.bvh", Motion(skeleton=mb.skeleton, frames=mb.frames[:10], frame_time=mb.frame_time))
    pairs = [ClipSource("fast", sources[0].file_a, folder / "fast_B.bvh"),
             ClipSource("short", sources[0].file_a, folder / "short_B.bvh")]
    warnings: list[str] = []
    report = build_index(pairs, tmp_path / "i.h5", progress=False, warn=quiet(warnings))
    assert (report.indexed, report.skipped) == (1, 1)
    assert warnings == [
        f"{sources[0].file_a}: frame time 0.0333333 s, but 0.00833333 s in {folder / 'fast_B.bvh'}: "
        f"the two files of clip 'fast' do not share a clock",
        f"{sources[0].file_a}: 24 frames, but 10 in {folder / 'short_B.bvh'}: indexing the first 10 of clip 'short'"]
    with open_index(tmp_path / "i.h5") as idx:
        c = idx.clip("short")
        assert (c.n_frames_a, c.n_frames_b, c.n_frames, c.n_indexed) == (24, 10, 10, 10)
    with pytest.raises(PairingError, match="do not share a clock"):
        build_index(pairs, tmp_path / "k.h5", progress=False, strict=True)
    with pytest.raises(PairingError, match="duplicate clip names: x"):
        build_index([ClipSource("x", pairs[1].file_a, pairs[1].file_b)] * 2, tmp_path / "k.h5")


def test_arguments_checked(tmp_path, capture):
    _, sources = capture
    for kwargs, message in (({"stride": 0}, "stride must be a positive integer"),
                            ({"jobs": 0}, "jobs must be a positive integer"),
                            ({"threshold": -1.0}, "threshold must be a positive number")):
        with pytest.raises(InputError, match=message):
            build_index(sources, tmp_path / "i.h5", progress=False, **kwargs)


def test_refuses_to_overwrite_a_foreign_file(tmp_path, capture):
    _, sources = capture
    path = tmp_path / "notes.h5"
    path.write_text("my notes")
    with pytest.raises(IndexError_) as e:
        build_index(sources, path, progress=False)
    assert str(e.value) == f"{path}: not an HDF5 file; not overwriting it"
    assert path.read_text() == "my notes"


@pytest.mark.parametrize("chunk", [8, 10])
def test_jobs_2_equals_jobs_1(tmp_path, capture, monkeypatch, chunk):
    # 18-frame clips: 3 chunks of 8, spread over the workers; 2 chunks of 10, a small clip
    # that the worker loading it describes whole
    _, sources = capture
    monkeypatch.setattr(B, "CHUNK", chunk)
    r1 = build_index(sources, tmp_path / "one.h5", jobs=1, progress=False)
    r2 = build_index(sources, tmp_path / "two.h5", jobs=2, progress=False)
    assert r1.indexed == r2.indexed == 3 and r1.frames == r2.frames == 54
    assert same_content(content(tmp_path / "one.h5"), content(tmp_path / "two.h5"))


def test_join_clips_is_concatenation_and_empties_the_entries():
    """The index's table joined clip by clip equals TangleTable.concatenate of the clips (and
    the frame numbers their concatenation), with clips of no elements and of no frames, and
    each clip taken out of the entries as it is copied."""
    rng = np.random.default_rng(3)
    entries = {}
    for name, n in (("b", 7), ("a", 0), ("c", 12), ("d", 5)):
        counts = rng.poisson(2.0, n) * (name != "d")            # d: frames, but no elements
        frame = np.repeat(np.arange(n), counts)
        t = tangleidx.TangleTable.from_elements(n, frame, rng.integers(0, 100, len(frame)),
                                                rng.integers(0, 4, len(frame)), rng.integers(0, 3, len(frame)),
                                                rng.normal(size=len(frame)))
        entries[name] = B._Entry({}, t, np.arange(n) * 3 + len(name))
    names = ["c", "a", "b", "d"]
    tables = [entries[n][1] for n in names]
    numbers = np.concatenate([entries[n][2] for n in names])
    table, frame_number = B._join_clips(entries, names)
    assert entries == {}
    assert table.equals(tangleidx.TangleTable.concatenate(tables)) and table.n_frames == 24
    assert table.gli.dtype == np.float64 and table.path_pair.dtype == np.uint8
    assert np.array_equal(frame_number, numbers) and frame_number.dtype == np.int64


def test_workers_never_outnumber_the_chunks(tmp_path, capture, monkeypatch):
    """jobs=8 on three one-chunk clips starts three workers; one clip starts none."""
    _, sources = capture
    started = []
    real = B._start_pool
    monkeypatch.setattr(B, "_start_pool", lambda jobs: started.append(jobs) or real(jobs))
    build_index(sources, tmp_path / "three.h5", jobs=8, progress=False)
    build_index(sources[:1], tmp_path / "one.h5", jobs=8, progress=False)
    assert started == [3]


def test_cli_default_is_one_worker_per_usable_cpu(tmp_path, capture, monkeypatch):
    """`tangleidx build` without --jobs asks for parallel.usable_cpus() workers (two here, made
    so whatever the machine has); --jobs 1 starts no pool."""
    from clitools import run

    from tangleidx import parallel

    folder, _ = capture
    started = []
    real = B._start_pool
    monkeypatch.setattr(B, "_start_pool", lambda jobs: started.append(jobs) or real(jobs))
    monkeypatch.setattr(parallel, "usable_cpus", lambda: 2)
    assert run(["build", folder, "-o", tmp_path / "auto.h5", "-q"]).exit_code == 0
    assert run(["build", folder, "-o", tmp_path / "one.h5", "-q", "--jobs", "1"]).exit_code == 0
    assert started == [2]
    assert same_content(content(tmp_path / "auto.h5"), content(tmp_path / "one.h5"))


def test_usable_cpus_follows_the_affinity_mask(monkeypatch):
    """A process allowed three of the machine's CPUs (taskset, a container) counts three; where
    the OS has no affinity call, os.cpu_count() decides, and never less than one."""
    import os

    from tangleidx import parallel

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 3, 5}, raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    assert parallel.usable_cpus() == 3 and parallel.threads(10) == 3 and parallel.threads(2) == 2
    monkeypatch.delattr(os, "sched_getaffinity")
    assert parallel.usable_cpus() == 64
    monkeypatch.setattr(os, "cpu_count", lambda: None)
    assert parallel.usable_cpus() == 1 and parallel.threads(0) == 1


def test_interrupted_describe_resumes(tmp_path, capture, monkeypatch):
    """Ctrl-C during the second clip: the old index stays, the first clip is staged, and the
    rerun only does the rest and ends with the content of an uninterrupted build."""
    _, sources = capture
    path = tmp_path / "i.h5"
    build_index(sources[:1], path, progress=False, stride=2)            # an older index
    before = path.read_bytes()
    real = B._describe_chunk
    calls = []

    def interrupt_second_clip(pos_a, pos_b, threshold):
        calls.append(len(pos_a))
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(pos_a, pos_b, threshold)

    monkeypatch.setattr(B, "_describe_chunk", interrupt_second_clip)
    with pytest.raises(KeyboardInterrupt):
        build_index(sources, path, progress=False)
    monkeypatch.setattr(B, "_describe_chunk", real)
    assert path.read_bytes() == before and verify(path) == []            # untouched, readable
    staged = sorted(staging_dir(path).glob("*.npz"))
    assert len(staged) == 1
    report = build_index(sources, path, progress=False)
    assert (report.resumed, report.indexed, report.reused) == (1, 2, 0)
    assert not staging_dir(path).exists()
    clean = tmp_path / "clean.h5"
    build_index(sources, clean, progress=False)
    assert same_content(content(path), content(clean))


def test_interrupted_write_resumes_without_work(tmp_path, capture, monkeypatch):
    _, sources = capture
    path = tmp_path / "i.h5"

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ix, "_write_contents", killed)
    with pytest.raises(KeyboardInterrupt):
        build_index(sources, path, progress=False)
    monkeypatch.undo()
    assert not path.exists() and fsutil.stale_temp_files(path) == []
    assert len(list(staging_dir(path).glob("*.npz"))) == 3
    # A temporary left by a writer that was killed outright is cleaned up by the next build.
    leftover = path.with_name(f".{path.name}.4242-deadbeef.tmp")
    leftover.write_bytes(b"\x89HDF half")
    report = build_index(sources, path, progress=False)
    assert (report.resumed, report.indexed, report.frames_indexed) == (3, 0, 0)
    assert not leftover.exists() and verify(path) == []


def test_damaged_staging_file_is_recomputed(tmp_path, capture, monkeypatch):
    _, sources = capture
    path = tmp_path / "i.h5"
    monkeypatch.setattr(ix, "_write_contents", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt))
    with pytest.raises(KeyboardInterrupt):
        build_index(sources, path, progress=False)
    monkeypatch.undo()
    victim = sorted(staging_dir(path).glob("*.npz"))[0]
    victim.write_bytes(victim.read_bytes()[:100])
    report = build_index(sources, path, progress=False)
    assert (report.resumed, report.indexed) == (2, 1)
    assert verify(path) == []


def test_progress_bar_counts_frames(tmp_path, capture, monkeypatch):
    """The CLI's bar, driven by build_index's progress(done, total) callback."""
    from tangleidx_cli.common import progress_bar

    _, sources = capture
    seen = {}
    import tqdm as tqdm_module

    class Bar(tqdm_module.tqdm):
        def __init__(self, *args, **kwargs):
            seen["disable"] = kwargs["disable"]
            kwargs.update(disable=False, file=io.StringIO())       # as if on a terminal
            super().__init__(*args, **kwargs)

        def close(self):
            seen["total"], seen["n"], seen["unit"] = self.total, self.n, self.unit
            super().close()

    monkeypatch.setattr(tqdm_module, "tqdm", Bar)
    with progress_bar("indexing", unit="frame", unit_scale=True) as progress:
        build_index(sources, tmp_path / "i.h5", progress=progress, stride=4)
    # ceil(24/4) + ceil(18/4) + ceil(12/4) frames; disable=None: tqdm shows it on a terminal only.
    assert seen == {"disable": None, "total": 6 + 5 + 3, "n": 6 + 5 + 3, "unit": "frame"}
    with progress_bar("indexing", unit="frame", unit_scale=True, quiet=True) as progress:
        build_index(sources, tmp_path / "i.h5", progress=progress, stride=3)
    assert seen["disable"] is True and seen["total"] == seen["n"] == 8 + 6 + 4


# The real captures: the CMU handshake never tangles; the salsa couple (Daz/Poser joint names,
# mapped by detection: docs/SKELETONS.md) tangles in its under-arm turns, so both branches of
# the test below run.
REAL_CAPTURES = {"cmu": ("18_19_02", "18_02.bvh", "19_02.bvh", 76, False),
                 "cmu-salsa": ("60_61_02", "60_02.bvh", "61_02.bvh", 526, True)}


@pytest.mark.parametrize("capture", sorted(REAL_CAPTURES))
def test_cmu_pair_builds_and_queries(tmp_path, capture):
    name, file_a, file_b, n_frames, tangles = REAL_CAPTURES[capture]
    folder = SHARED / "data" / capture
    if not (folder / file_a).is_file():
        pytest.skip(f"the CMU capture is not at {folder}")
    path = tmp_path / "cmu.h5"
    report = build_index([ClipSource(name, folder / file_a, folder / file_b)], path, progress=False,
                         warn=quiet([]))
    assert (report.indexed, report.frames) == (1, n_frames)
    assert verify(path) == []
    with open_index(path) as idx:
        c = idx.clips[0]
        assert c.n_frames == n_frames and c.frame_time == pytest.approx(1 / 30, rel=1e-4)
        counts = np.diff(idx.table.offsets)
        assert bool(counts.any()) == tangles            # which branch below runs
        row = int(np.argmax(counts))                   # the most tangled frame (or frame 0)
        assert idx.row_of(name, row) == row
        hits = search(idx, idx.table.take([row]), k=5, swap=True, mirror=True)
        assert hits == brute_force(idx, idx.table.take([row]), k=5, swap=True, mirror=True)
        assert hits[0].similarity == 1.0 and len(hits) == 5
        if counts[row]:
            assert row in [h.row for h in hits if h.similarity == 1.0]
            # A tangled frame has one exact match (itself) and no untangled frame near it.
            assert hits[0].row == row and all(counts[h.row] > 0 for h in hits)
            if capture == "cmu-salsa":
                assert 190 <= row <= 220                # in the under-arm turn (frames ~201-214)
        else:
            # Nothing tangled: under the paper's measure every frame ties at s = 1 (index order);
            # the graded one orders them by the pair's relative pose, the frame itself first.
            paper = search(idx, idx.table.take([row]), k=5, swap=True, mirror=True, similarity="paper")
            assert [h.row for h in paper] == [0, 1, 2, 3, 4]
            assert hits[0].row == row and all(h.similarity < 1.0 for h in hits[1:])


@pytest.mark.parametrize("at_close", [1, 3])
def test_ctrl_c_inside_the_staging_write_is_held_until_the_clip_is_staged(tmp_path, monkeypatch, at_close):
    """A real SIGINT that arrives while numpy's zip writer closes an entry of a staged clip made
    numpy's clean-up raise ValueError, and the command died with a traceback and exit 1 instead
    of 130 (seen once in tests/test_interrupt.py). Now the interrupt waits for the few ms the
    write takes: the clip is staged whole, then KeyboardInterrupt comes out as itself, with no
    temporary file left and nothing printed by a half-closed ZipFile."""
    import gc
    import os
    import signal
    import zipfile

    table = tangleidx.TangleTable.from_elements(2, np.array([0, 1]), np.array([3, 7]), np.zeros(2, np.uint8),
                                                np.zeros(2, np.uint8), np.array([0.7, -0.6]))
    real_close = zipfile._ZipWriteFile.close
    calls = []

    def close_with_ctrl_c(self):
        calls.append(1)
        if len(calls) == at_close:
            os.kill(os.getpid(), signal.SIGINT)   # Python runs the handler at the next bytecode
        return real_close(self)

    monkeypatch.setattr(zipfile._ZipWriteFile, "close", close_with_ctrl_c)
    unraisable = []
    monkeypatch.setattr("sys.unraisablehook", unraisable.append)
    with pytest.raises(KeyboardInterrupt):
        B._write_stage(tmp_path / "stage", "k" * 64, table, {"n_frames": 2})
    gc.collect()                                      # a half-closed ZipFile would complain here
    assert len(calls) >= at_close and not unraisable
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler   # handler restored
    assert [p.name for p in (tmp_path / "stage").iterdir()] == ["k" * 64 + ".npz"]
    staged, meta = B._read_stage(tmp_path / "stage", "k" * 64)
    np.testing.assert_array_equal(staged.gli, table.gli)
    assert meta == {"n_frames": 2}
