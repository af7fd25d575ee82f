"""The HDF5 index: round trip, validation of bad files, atomic writes, verify(), lookups."""

from __future__ import annotations

import json
import re
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tangleidx import body, chunks, fsutil, index as ix, parallel
from tangleidx.errors import IndexError_, InputError, ReferenceError_
from tangleidx.index import ClipRecord, IndexParams, open_index, write_index
from tangleidx.tanglelist import TangleTable, mass_from_elements, total_from_elements
from tangleidx.verify import verify

PARAMS = IndexParams(threshold=0.5, stride=1, tangleidx_version="0.1.0")


def random_table(rng: np.random.Generator, n: int, mean_elements: float = 4.0,
                 tangled: float = 0.7, n_pairs: int = 100) -> TangleTable:
    """n frames; a share ``tangled`` of them with Poisson(mean) elements on random path pairs."""
    counts = rng.poisson(mean_elements, n) * (rng.random(n) < tangled)
    frame = np.repeat(np.arange(n), counts)
    pp = rng.integers(0, n_pairs, len(frame))
    order = np.lexsort((pp, frame))
    frame, pp = frame[order], pp[order]
    gli = rng.uniform(0.5, 3.0, len(frame)) * rng.choice([-1.0, 1.0], len(frame))
    return TangleTable.from_elements(n, frame, pp, rng.integers(0, 4, len(frame)),
                                     rng.integers(0, 3, len(frame)), gli)


def clip(name: str, n_indexed: int, stride: int = 1, frame_time: float = 1 / 30, **kw) -> ClipRecord:
    n_frames = kw.pop("n_frames", (n_indexed - 1) * stride + 1)
    fields = dict(name=name, file_a=f"/data/{name}_A.bvh", file_b=f"/data/{name}_B.bvh",
                  sha256_a="a" * 64, sha256_b="b" * 64, frame_time=frame_time, n_frames_a=n_frames,
                  n_frames_b=n_frames, n_frames=n_frames, n_indexed=n_indexed,
                  mapping_a={"pelvis": "Hips"}, mapping_b={"pelvis": "mixamorig:Hips"}, length_unit="cm")
    fields.update(kw)
    return ClipRecord(**fields)


@pytest.fixture()
def small(tmp_path) -> tuple[Path, list[ClipRecord], TangleTable]:
    rng = np.random.default_rng(3)
    table = random_table(rng, 50)
    clips = [clip("walk", 20), clip("hug", 30)]
    path = write_index(tmp_path / "i.h5", clips, table, PARAMS)
    return path, clips, table


def one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


# ---------------------------------------------------------------------------------------
# Round trip

def test_round_trip_exact(small):
    path, clips, table = small
    with open_index(path) as idx:
        t = idx.table
        assert idx.n_frames == 50 and idx.n_clips == 2
        assert np.array_equal(t.offsets, table.offsets)
        assert np.array_equal(t.path_pair, table.path_pair)
        assert np.array_equal(t.kind, table.kind)
        assert np.array_equal(t.twist, table.twist)
        assert t.gli.dtype == np.float64
        assert np.array_equal(t.gli, table.gli.astype(np.float32).astype(np.float64))  # stored as float32
        # The mass is recomputed from the float32 GLI: equal to float32 rounding of the sums.
        assert t.mass.dtype == np.float32 and t.mass.shape == (50, 100)
        np.testing.assert_allclose(t.mass, table.mass, rtol=3e-7, atol=0)  # 2 float32 roundings
        assert np.array_equal(idx.mass_columns, t.mass.T) and idx.mass_columns.flags.c_contiguous
        np.testing.assert_allclose(idx.total_mass, np.bincount(t.element_frame(), np.abs(t.gli), minlength=50),
                                   rtol=1e-12)   # same float64 sums, maybe in another order
        assert idx.params == PARAMS
        assert [c.name for c in idx.clips] == ["walk", "hug"]
        assert idx.clips[1] == ClipRecord(**{**clips[1].__dict__, "first_row": 20})
        assert idx.clips[1].mapping_b == {"pelvis": "mixamorig:Hips"}
        assert np.array_equal(idx.frame_clip, np.r_[np.zeros(20), np.ones(30)])
        assert np.array_equal(idx.frame_number, np.r_[np.arange(20), np.arange(30)])
        # Weights come back as stored (multiples of 1/255), poses as they are (uint8).
        assert np.array_equal(idx.table.weight, np.round(table.weight * 255) / 255)
        assert np.array_equal(idx.table.pose, table.pose)
    assert verify(path) == []


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), sizes=st.lists(st.integers(0, 40), min_size=1, max_size=4),
       stride=st.integers(1, 4))
def test_round_trip_random(tmp_path, seed, sizes, stride):
    rng = np.random.default_rng(seed)
    table = random_table(rng, sum(sizes), mean_elements=rng.uniform(0, 8))
    clips = [clip(f"c{i}/ü:{i}", n, stride=stride, n_frames=n * stride) for i, n in enumerate(sizes)]
    params = IndexParams(threshold=0.4, stride=stride, tangleidx_version="9.9", skeleton_map='{"head":"Kopf"}')
    path = write_index(tmp_path / f"r{seed}.h5", clips, table, params)
    with open_index(path) as idx:
        assert idx.params == params
        assert [c.name for c in idx.clips] == [c.name for c in clips]
        assert [c.first_row for c in idx.clips] == list(np.cumsum([0] + sizes[:-1]))
        assert idx.table.equals(table, atol=1e-6 * 3)   # float32 GLI: |g| < 3, 2^-24 relative
        assert np.array_equal(idx.frame_number, np.concatenate([np.arange(n) * stride for n in sizes]))
    assert verify(path) == []


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 60), sort=st.booleans())
def test_mass_from_elements_equals_a_plain_accumulation(seed, n, sort):
    """The compiled pass against np.add.at in element order (the order TangleTable uses), with
    empty frames, several elements on one path pair, elements out of path-pair order and
    path pairs >= 100 (counted in the total only). Both sum in float64 in the same order,
    so the results are equal, not close."""
    rng = np.random.default_rng(seed)
    counts = rng.poisson(3.0, n) * (rng.random(n) < 0.7)
    offsets = np.r_[0, np.cumsum(counts)].astype(np.int64)
    frame = np.repeat(np.arange(n), counts)
    pp = rng.integers(0, 12 if sort else 110, len(frame)).astype(np.uint8)
    if sort:
        order = np.lexsort((pp, frame))
        pp = pp[order]
    gli = rng.normal(0.0, 2.0, len(frame))
    cols, total = mass_from_elements(offsets, pp, gli)
    expect_cols = np.zeros((body.N_PATH_PAIRS, n))
    ok = pp < body.N_PATH_PAIRS
    np.add.at(expect_cols, (pp[ok].astype(np.intp), frame[ok]), np.abs(gli[ok]))
    expect_total = np.zeros(n)
    np.add.at(expect_total, frame, np.abs(gli))
    assert cols.dtype == np.float32 and cols.shape == (body.N_PATH_PAIRS, n)
    assert np.array_equal(cols, expect_cols.astype(np.float32))
    assert np.array_equal(total, expect_total)
    assert np.array_equal(total_from_elements(offsets, gli), total)     # the totals alone, same bits


def test_table_mass_is_made_on_first_use_only():
    """A table made without masses computes them on first use, as mass_from_elements does;
    take and concatenate carry masses already made and make none themselves."""
    rng = np.random.default_rng(5)
    counts = rng.poisson(3.0, 40)
    frame = np.repeat(np.arange(40), counts)
    pp = np.sort(rng.integers(0, 100, len(frame)))
    pp = pp[np.lexsort((pp, frame))]
    t = ix.TangleTable.from_elements(40, frame, pp, np.zeros(len(frame)), np.zeros(len(frame)),
                                     rng.normal(size=len(frame)))
    part = t.take([3, 1, 1])
    both = ix.TangleTable.concatenate([t, part])
    assert t._mass is None and part._mass is None and both._mass is None
    cols, _ = mass_from_elements(t.offsets, t.path_pair, t.gli)
    assert np.array_equal(t.mass, cols.T) and t.mass is t.mass               # made once, kept
    assert np.array_equal(part.mass, cols.T[[3, 1, 1]])
    assert np.array_equal(t.take([7]).mass, cols.T[[7]]) and t.take([7])._mass is not None
    assert np.array_equal(both.mass, np.concatenate([cols.T, cols.T[[3, 1, 1]]]))


def test_mass_from_elements_on_frame_ranges_in_threads(monkeypatch):
    """Past 2 x 65536 frames the pass runs on frame ranges in threads (three here, whatever
    the machine has): the same arrays as one pass, to the bit, and as np.add.at."""
    rng = np.random.default_rng(21)
    n = 200_003
    counts = rng.poisson(2.0, n) * (rng.random(n) < 0.6)
    offsets = np.r_[0, np.cumsum(counts)].astype(np.int64)
    frame = np.repeat(np.arange(n), counts)
    pp = rng.integers(0, 110, len(frame)).astype(np.uint8)
    gli = rng.normal(0.0, 2.0, len(frame))
    monkeypatch.setattr(parallel, "usable_cpus", lambda: 1)
    one_cols, one_total = mass_from_elements(offsets, pp, gli)
    monkeypatch.setattr(parallel, "usable_cpus", lambda: 3)
    cols, total = mass_from_elements(offsets, pp, gli)
    assert np.array_equal(cols, one_cols) and np.array_equal(total, one_total)
    ok = pp < body.N_PATH_PAIRS
    expect = np.zeros((body.N_PATH_PAIRS, n))
    np.add.at(expect, (pp[ok].astype(np.intp), frame[ok]), np.abs(gli[ok]))
    assert np.array_equal(cols, expect.astype(np.float32))


def test_plain_h5py_layout(small):
    path, clips, table = small
    with h5py.File(path, "r") as f:
        assert int(f.attrs["tangleidx_format"]) == ix.FORMAT_VERSION == 2
        assert json.loads(f.attrs["path_pair_names"]) == list(body.PATH_PAIR_NAMES)
        assert list(f["clips/name"].asstr()[()]) == ["walk", "hug"]
        assert f["clips/sha256_a"][0] == b"a" * 64
        assert "mass" not in f["frames"]                 # format 2 keeps no mass summary
        assert f["frames/pose"].dtype == np.uint8 and f["frames/pose"].shape == (50, 36)
        assert f["elements/weight"].dtype == np.uint8 and f["elements/weight"].shape == f["elements/gli"].shape
        assert f["elements/gli"].dtype == np.float32
        assert f["elements/gli"].compression == "gzip" and f["elements/gli"].shuffle
        assert f["params"].attrs["stride"] == 1 and f["params"].attrs["threshold"] == 0.5
        assert list(f["clips/first_row"][()]) == [0, 20]


def _same_as_h5py(a, b, first, last) -> None:
    """Datasets ``a`` (ours) and ``b`` (h5py's pipeline) hold the same values, report the same
    filters and chunks, and the chunks at ``first`` and ``last`` inflate to the same bytes
    (the compressed bytes themselves may depend on the zlib build)."""
    np.testing.assert_array_equal(a[()], b[()])
    assert (a.compression, a.compression_opts, a.shuffle, a.chunks, a.dtype) == (
        b.compression, b.compression_opts, b.shuffle, b.chunks, b.dtype)
    assert a.id.get_num_chunks() == b.id.get_num_chunks()
    for where in (first, last):
        ours, theirs = (zlib.decompress(x.id.read_direct_chunk(where)[1]) for x in (a, b))
        assert ours == theirs


@pytest.mark.parametrize("dtype, shape, chunk", [
    (np.float32, (1000,), 128), (np.float16, (300, 100), 64), (np.uint8, (50,), 128), (np.int64, (129,), 128)])
def test_parallel_chunk_writer_matches_the_hdf5_filter_pipeline(tmp_path, dtype, shape, chunk):
    """write_dataset filters the chunks itself (shuffle + deflate, edge chunks zero-padded) and
    writes them raw: h5py must read the same values back, report the same filters, and
    find chunks that inflate to the same bytes as its own pipeline's (the same shuffled layout)."""
    rng = np.random.default_rng(7)
    data = (rng.normal(size=shape) * 100).astype(dtype)
    with h5py.File(tmp_path / "ours.h5", "w") as f:
        chunks.write_dataset(f, "d", data, chunk)
    with h5py.File(tmp_path / "theirs.h5", "w") as f:
        f.create_dataset("d", data=data, chunks=(min(chunk, shape[0]),) + shape[1:], compression="gzip",
                         compression_opts=chunks.COMPRESSION_OPTS, shuffle=True)
    with h5py.File(tmp_path / "ours.h5", "r") as a, h5py.File(tmp_path / "theirs.h5", "r") as b:
        last = (shape[0] - 1) // chunk * chunk       # the zero-padded edge chunk
        _same_as_h5py(a["d"], b["d"], (0,) * len(shape), (last,) + (0,) * (len(shape) - 1))


@pytest.mark.parametrize("dtype, n, chunk, out_dtype", [
    (np.float32, 1000, 128, np.float64), (np.uint8, 50, 128, np.uint8), (np.int64, 129, 128, np.int64),
    (np.dtype(">i4"), 300, 64, np.int64), (np.float32, 256, 128, np.float32)])
@pytest.mark.parametrize("writer", ["ours", "h5py"])
def test_parallel_chunk_reader_matches_h5py(tmp_path, dtype, n, chunk, out_dtype, writer):
    """inflate_chunks undoes shuffle + deflate chunk by chunk on all cores: the same values as
    h5py's own pipeline, to the bit, from our writer's files and from h5py's (edge chunks
    zero-padded, a single short chunk, a foreign byte order, float32 read into float64)."""
    rng = np.random.default_rng(9)
    data = (rng.normal(size=n) * 1000).astype(dtype)
    with h5py.File(tmp_path / "d.h5", "w") as f:
        if writer == "ours":
            chunks.write_dataset(f, "d", data, chunk)
        else:
            f.create_dataset("d", data=data, chunks=(min(chunk, n),), compression="gzip", shuffle=True)
    with h5py.File(tmp_path / "d.h5", "r") as f:
        got = chunks.inflate_chunks(f["d"], out_dtype)
        assert got is not None and got.dtype == out_dtype
        np.testing.assert_array_equal(got, f["d"][()].astype(out_dtype))


def test_chunk_reader_leaves_other_layouts_to_h5py(tmp_path):
    """Other filters, no chunks, a chunk never written or one stored with a filter skipped:
    inflate_chunks declines (None) and _read_whole gets h5py's values."""
    data = np.arange(300, dtype=np.float32) * 0.5
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("contiguous", data=data)
        f.create_dataset("gzip_only", data=data, chunks=(64,), compression="gzip")
        f.create_dataset("checksummed", data=data, chunks=(64,), compression="gzip", shuffle=True, fletcher32=True)
        f.create_dataset("lzf", data=data, chunks=(64,), compression="lzf", shuffle=True)
        partial = f.create_dataset("partial", shape=(300,), dtype=np.float32, chunks=(64,), compression="gzip",
                                   shuffle=True, fillvalue=-1.0)
        partial[:64] = data[:64]                       # the other chunks are never written
        skipped = f.create_dataset("skipped", shape=(64,), dtype=np.float32, chunks=(64,), compression="gzip",
                                   shuffle=True)
        shuffled = np.ascontiguousarray(data[:64].view(np.uint8).reshape(64, 4).T).tobytes()
        skipped.id.write_direct_chunk((0,), shuffled, filter_mask=0b10)   # deflate (filter 1) skipped
    with h5py.File(path, "r") as f:
        for name in ("contiguous", "gzip_only", "checksummed", "lzf", "partial", "skipped"):
            assert chunks.inflate_chunks(f[name], np.float64) is None, name
            np.testing.assert_array_equal(ix._read_whole(f, name, path, np.float64), f[name][()].astype(np.float64))
        assert ix._read_whole(f, "partial", path, np.float64)[-1] == -1.0
        np.testing.assert_array_equal(ix._read_whole(f, "skipped", path, np.float32), data[:64])


def test_doc_example_runs(tmp_path, monkeypatch, capsys):
    """The plain-h5py snippet of docs/INDEX_FORMAT.md prints frame 30 of clip headlock."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "INDEX_FORMAT.md").read_text()
    code = re.search(r"```python\n(.*?)```", doc, re.S).group(1)
    rng = np.random.default_rng(5)
    table = random_table(rng, 40, mean_elements=6, tangled=1.0)
    stride = 2
    clips = [clip("apart", 10, stride=stride), clip("headlock", 30, stride=stride)]
    write_index(tmp_path / "samples.h5", clips, table, IndexParams(0.5, stride, "0.1.0"))
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "INDEX_FORMAT.md", "exec"), {})
    lines = capsys.readouterr().out.splitlines()
    row = 10 + 15                                   # frame 30 at stride 2 is the 16th row of headlock
    want = table.frame_elements(row)
    assert len(lines) == len(want) > 0
    for line, (pp, kind, g, twist) in zip(lines, want):
        assert line == f"{pp} {kind} {twist} {round(float(np.float32(g)), 3)}"


def test_footprint_under_256_bytes_per_frame(tmp_path):
    # 15 elements on a frame on average, close-contact-like: the GLI dominates the size.
    rng = np.random.default_rng(11)
    table = random_table(rng, 20000, mean_elements=15, tangled=0.9, n_pairs=40)
    path = write_index(tmp_path / "big.h5", [clip("x", 20000)], table, PARAMS)
    per_frame = path.stat().st_size / 20000
    assert per_frame <= 256, per_frame
    assert per_frame >= 15 * 0.9 * 4 * 0.5   # sanity: about 4 bytes of GLI per element survive


# ---------------------------------------------------------------------------------------
# Bad files: one line each

def test_missing_file(tmp_path):
    with pytest.raises(IndexError_) as e:
        open_index(tmp_path / "nope.h5")
    assert one_line(e) == f"{tmp_path / 'nope.h5'}: no such index file"


def test_directory(tmp_path):
    with pytest.raises(IndexError_) as e:
        open_index(tmp_path)
    assert one_line(e) == f"{tmp_path}: not a file"


def test_not_hdf5(tmp_path):
    p = tmp_path / "notes.h5"
    p.write_text("HIERARCHY\nROOT Hips\n")
    with pytest.raises(IndexError_) as e:
        open_index(p)
    assert one_line(e) == f"{p}: not an HDF5 file"
    empty = tmp_path / "empty.h5"
    empty.write_bytes(b"")
    with pytest.raises(IndexError_, match="not an HDF5 file$"):
        open_index(empty)


def test_truncated_hdf5(small):
    path = small[0]
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(IndexError_) as e:
        open_index(path)
    assert one_line(e).startswith(f"{path}: damaged HDF5 file (truncated or corrupt): ")


def test_foreign_hdf5(tmp_path):
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as f:
        f["data"] = np.arange(10)
        f.attrs["creator"] = "someone else"
    with pytest.raises(IndexError_) as e:
        open_index(p)
    assert one_line(e) == f"{p}: not a tangleidx index (foreign HDF5 file)"


def test_other_format_version(small):
    path = small[0]
    with h5py.File(path, "r+") as f:
        f.attrs["tangleidx_format"] = np.int64(7)
        f.attrs["tangleidx_version"] = "3.0"
    with pytest.raises(IndexError_) as e:
        open_index(path)
    assert one_line(e) == (f"{path}: index format version 7 (written by tangleidx 3.0); this tangleidx "
                           f"reads format version 2: rebuild the index")


def test_missing_datasets_are_named(small):
    path = small[0]
    with h5py.File(path, "r+") as f:
        del f["elements/gli"]
        del f["clips/sha256_b"]
    with pytest.raises(IndexError_) as e:
        open_index(path)
    assert one_line(e) == f"{path}: damaged index: missing datasets /clips/sha256_b, /elements/gli"


def test_inconsistent_shapes(small):
    path = small[0]
    with h5py.File(path, "r+") as f:
        del f["elements/kind"]
        f["elements/kind"] = np.zeros(3, np.uint8)
    with pytest.raises(IndexError_) as e:
        open_index(path)
    n_el = small[2].n_elements
    assert one_line(e) == f"{path}: damaged index: /elements/kind has shape (3,), expected ({n_el},)"


def test_corrupt_chunk_is_an_index_error(tmp_path):
    rng = np.random.default_rng(8)
    table = random_table(rng, 30000, mean_elements=6)
    path = write_index(tmp_path / "c.h5", [clip("x", 30000)], table, PARAMS)
    with h5py.File(path, "r") as f:
        offset = f["elements/gli"].id.get_chunk_info(0).byte_offset
    data = bytearray(path.read_bytes())
    data[offset:offset + 64] = b"\xff" * 64          # destroy the start of a deflate stream
    path.write_bytes(bytes(data))
    with open_index(path) as idx:                     # the structure is intact
        with pytest.raises(IndexError_) as e:
            idx.table
    assert one_line(e).startswith(f"{path}: damaged index: cannot read /elements/gli")
    assert verify(path)[0].startswith("damaged index: cannot read /elements/gli")


# ---------------------------------------------------------------------------------------
# Atomic write

def test_failed_write_leaves_old_file(small, monkeypatch):
    path, clips, table = small
    before = path.read_bytes()

    def half_written(f, *args, **kwargs):
        f.attrs["tangleidx_format"] = 1
        f.create_dataset("frames/clip", data=np.zeros(5))
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ix, "_write_contents", half_written)
    with pytest.raises(OSError, match="No space left"):
        write_index(path, clips, random_table(np.random.default_rng(0), 50), PARAMS)
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["i.h5"]     # no temporary left
    assert verify(path) == []


def test_interrupted_write_leaves_old_file(small, monkeypatch):
    path, clips, table = small
    before = path.read_bytes()
    real_replace = fsutil.os.replace

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(fsutil.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_index(path, clips, table, PARAMS)
    monkeypatch.setattr(fsutil.os, "replace", real_replace)
    assert path.read_bytes() == before
    assert fsutil.stale_temp_files(path) == []


def test_stale_temp_files_are_found(tmp_path):
    target = tmp_path / "x.h5"
    (tmp_path / ".x.h5.123-0a1b2c3d.tmp").write_bytes(b"")
    (tmp_path / ".y.h5.123-0a1b2c3d.tmp").write_bytes(b"")
    (tmp_path / "x.h5.tmp").write_bytes(b"")
    assert [p.name for p in fsutil.stale_temp_files(target)] == [".x.h5.123-0a1b2c3d.tmp"]


def test_write_rejects_bad_input(tmp_path):
    rng = np.random.default_rng(1)
    table = random_table(rng, 10)
    with pytest.raises(InputError, match="table has 10 frames but the clips index 9"):
        write_index(tmp_path / "a.h5", [clip("a", 9)], table, PARAMS)
    with pytest.raises(InputError, match="duplicate clip names: a"):
        write_index(tmp_path / "a.h5", [clip("a", 5), clip("a", 5)], table, PARAMS)
    bad = TangleTable(table.offsets, table.path_pair, table.kind, table.twist,
                      np.where(np.arange(table.n_elements) == 0, np.nan, table.gli), table.mass)
    with pytest.raises(InputError, match="non-finite"):
        write_index(tmp_path / "a.h5", [clip("a", 10)], bad, PARAMS)
    assert not (tmp_path / "a.h5").exists()


# ---------------------------------------------------------------------------------------
# verify() finds injected faults

def _inject(path: Path, edit) -> list[str]:
    with h5py.File(path, "r+") as f:
        edit(f)
    return verify(path)


def _set(f, name, index, value):
    data = f[name][()]
    data[index] = value
    f[name][...] = data


@pytest.mark.parametrize("edit, expected", [
    (lambda f: _set(f, "elements/path_pair", 3, 150), r"^/elements/path_pair\[3\] = 150 \(must be < 100\); 1 such"),
    (lambda f: _set(f, "elements/kind", 0, 4), r"^/elements/kind\[0\] = 4 \(must be < 4\)"),
    (lambda f: _set(f, "elements/twist", 5, 3), r"^/elements/twist\[5\] = 3 \(must be < 3\)"),
    (lambda f: _set(f, "elements/gli", 2, np.nan), r"^/elements/gli\[2\] is not finite"),
    (lambda f: _set(f, "elements/offsets", 10, 10**6), r"^/elements/offsets decrease at frame 10$"),
    (lambda f: _set(f, "elements/offsets", 0, 1), r"^/elements/offsets\[0\] = 1, expected 0$"),
    (lambda f: _set(f, "frames/frame", 25, 0), r"^clip 1 \('hug'\): frame numbers not increasing at row 25$"),
    (lambda f: _set(f, "frames/frame", 19, 99), r"^clip 0 \('walk'\): frame numbers 0\.\.99 outside 0\.\.19$"),
    (lambda f: _set(f, "frames/clip", 3, 1), r"^clip 0 \('walk'\): row 3 belongs to clip 1$"),
    (lambda f: _set(f, "clips/first_row", 1, 21), r"^clip 1 \('hug'\): first_row 21, expected 20"),
    (lambda f: _set(f, "clips/n_indexed", 1, 29), r"^clip 1 \('hug'\): n_indexed 29 but 30 frames at stride 1"),
    (lambda f: _set(f, "clips/sha256_a", 0, b"z" * 64), r"^clip 0 \('walk'\): sha256_a is not a sha256"),
    (lambda f: _set(f, "clips/frame_time", 0, -1.0), r"^clip 0 \('walk'\): frame_time -1\.0 is not a positive"),
    (lambda f: f.attrs.__setitem__("n_elements", 3), r"^root attribute n_elements = 3 but the datasets hold"),
    (lambda f: f["params"].attrs.__setitem__("stride", 0), r"^/params stride 0 is < 1$"),
])
def test_verify_finds_fault(small, edit, expected):
    faults = _inject(small[0], edit)
    assert any(re.search(expected, x) for x in faults), faults


def test_verify_unsorted_elements(tmp_path):
    offsets = np.array([0, 3])
    table = TangleTable(offsets, np.array([5, 2, 9], np.uint8), np.zeros(3, np.uint8), np.zeros(3, np.uint8),
                        np.array([0.7, -0.8, 0.9]), np.zeros((1, 100), np.float32))
    path = write_index(tmp_path / "u.h5", [clip("u", 1)], table, PARAMS)
    assert verify(path) == ["elements not sorted by path pair within frame 0"]
    with open_index(path) as idx:   # the mass is still summed right (slow path)
        assert idx.table.mass[0, 5] == np.float32(0.7) and idx.table.mass[0, 2] == np.float32(0.8)


# ---------------------------------------------------------------------------------------
# Lookups

@pytest.fixture()
def strided(tmp_path):
    rng = np.random.default_rng(4)
    # clip "a": 10 frames in the files, stride 3 -> frames 0, 3, 6, 9; "b": 8 frames -> 0, 3, 6
    clips = [clip("a", 4, stride=3, n_frames=10, frame_time=0.01), clip("b", 3, stride=3, n_frames=8, frame_time=0.5)]
    path = write_index(tmp_path / "s.h5", clips, random_table(rng, 7), IndexParams(0.5, 3, "0.1.0"))
    with open_index(path) as idx:
        yield idx


def test_row_of(strided):
    idx = strided
    assert [idx.row_of("a", f) for f in (0, 3, 6, 9)] == [0, 1, 2, 3]
    assert [idx.row_of("b", f) for f in (0, 3, 6)] == [4, 5, 6]
    with pytest.raises(ReferenceError_) as e:
        idx.row_of("a", 4)
    assert one_line(e).endswith("frame 4 of clip 'a' is not indexed (indexed: frames 0..9 in steps of 3)")
    with pytest.raises(ReferenceError_, match="frame 9 of clip 'b' is not indexed \\(indexed: frames 0..6"):
        idx.row_of("b", 9)
    with pytest.raises(ReferenceError_) as e:
        idx.row_of("c", 0)
    assert one_line(e).endswith("no clip named 'c' in the index (clips: a, b)")


def test_row_at_seconds_and_times(strided):
    idx = strided
    # clip a: frames 0, 3, 6, 9 at 0.01 s -> 0, .03, .06, .09 s
    assert idx.row_at_seconds("a", 0.0) == 0
    assert idx.row_at_seconds("a", 0.044) == 1
    assert idx.row_at_seconds("a", 0.046) == 2
    assert idx.row_at_seconds("a", 0.045) == 1           # tie: the earlier
    assert idx.row_at_seconds("a", 0.094) == 3           # within half a frame past the end
    assert idx.row_at_seconds("b", 2.9) == 6
    with pytest.raises(ReferenceError_, match="0.2 s is outside clip 'a' \\(frames at 0..0.09 s\\)"):
        idx.row_at_seconds("a", 0.2)
    with pytest.raises(ReferenceError_, match="outside"):
        idx.row_at_seconds("a", -0.01)
    assert idx.frame_time(2) == pytest.approx(0.06, abs=1e-15)
    assert idx.frame_time(5) == 1.5
    np.testing.assert_allclose(idx.frame_seconds, [0, .03, .06, .09, 0, 1.5, 3.0], atol=1e-15)
    assert idx.clip_of_row(5).name == "b"
    with pytest.raises(ReferenceError_, match="row 7 out of range 0..6"):
        idx.frame_time(7)


def test_closed_index_keeps_loaded_arrays(small):
    idx = open_index(small[0])
    idx.load()
    idx.close()
    assert idx.table.n_frames == 50
    idx2 = open_index(small[0])
    idx2.close()
    with pytest.raises(IndexError_, match="closed"):
        idx2.table


def test_huge_glis_are_kept_and_verify(tmp_path, recwarn):
    """GLIs far beyond any real descriptor (made-up tables of scale tests) are stored as they
    are (float32) and their masses are summed from the elements, without a warning."""
    table = TangleTable.from_elements(3, np.array([0, 1, 2]), np.array([5, 5, 7]), np.zeros(3, np.uint8),
                                      np.zeros(3, np.uint8), np.array([7e4, -6.5e4, 3.0]))
    path = write_index(tmp_path / "big.h5", [clip("big", 3)], table, IndexParams(0.5, 1, "0.1.0"))
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    with open_index(path) as idx:
        assert idx.mass_columns[5, 0] == np.float32(7e4)  # the masses in use come from the elements
        assert idx.mass_columns[5, 1] == np.float32(6.5e4) and idx.mass_columns[7, 2] == 3.0
    assert verify(path) == []
