"""`tangleidx export` and `query SPAN --export/--render`: spans cut from a clip's BVH files.

The cut files must be the source's text (hierarchy and numbers verbatim, frames START..END),
and building them must give back the original index's rows of those frames exactly.
"""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from clitools import one_line_error, run
from tangleidx.bvh_io import parse_bvh
from tangleidx.export import cut_bvh, export_name
from tangleidx.index import open_index

TABLE_FIELDS = ("path_pair", "kind", "twist", "gli", "weight", "pose")


def _motion_lines(raw: bytes) -> list[bytes]:
    """The frame lines of a one-frame-per-line BVH file."""
    after = raw[re.search(rb"Frame Time:[^\n]*\n", raw).end():]
    return [ln for ln in after.splitlines() if ln.strip()]


def _header(raw: bytes) -> bytes:
    """Everything up to the motion lines, the Frames: count blanked out."""
    head = raw[:re.search(rb"Frame Time:[^\n]*\n", raw).end()]
    return re.sub(rb"Frames:[ \t]*\d+", b"Frames: N", head)


def _same_tables(a, b) -> None:
    # exact equality, no tolerance: the same bytes give the same positions, the same TangleLists
    np.testing.assert_array_equal(a.offsets - a.offsets[0], b.offsets - b.offsets[0])
    for name in TABLE_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.fixture()
def lift(samples_dir, tmp_path):
    """A one-clip index whose clip sits in a subfolder (clip name 'day2/lift'), on tmp copies."""
    src = tmp_path / "src" / "day2"
    src.mkdir(parents=True)
    for role in "AB":
        shutil.copy(samples_dir / f"headlock_{role}.bvh", src / f"lift_{role}.bvh")
    index = tmp_path / "lift.h5"
    r = run(["build", tmp_path / "src", "-o", index, "-q", "-j", "1"])
    assert r.exit_code == 0, r.stderr
    return index, src


def test_cut_keeps_the_header_and_the_chosen_lines(samples_dir):
    raw = (samples_dir / "hug_A.bvh").read_bytes()
    cut = cut_bvh(raw, 10, 29)
    assert _header(cut) == _header(raw)
    assert _motion_lines(cut) == _motion_lines(raw)[10:30]
    src, out = parse_bvh(raw), parse_bvh(cut)
    assert out.n_frames == 20 and out.frame_time == src.frame_time
    np.testing.assert_array_equal(out.frames, src.frames[10:30])   # exact: the same text
    assert export_name("day2/lift", 3, 9) == "day2_lift_3-9"


def test_export_then_build_gives_the_same_rows(lift, tmp_path):
    index_path, src = lift
    out = tmp_path / "cuts" / "new"                 # missing, parents too: created
    r = run(["export", index_path, "day2/lift:30-60", "-o", out])
    assert r.exit_code == 0, r.stderr
    a, b = out / "day2_lift_30-60_A.bvh", out / "day2_lift_30-60_B.bvh"
    assert sorted(p.name for p in out.iterdir()) == [a.name, b.name]
    for role, path in (("A", a), ("B", b)):
        source = (src / f"lift_{role}.bvh").read_bytes()
        cut = path.read_bytes()
        assert _header(cut) == _header(source)
        assert parse_bvh(cut).n_frames == 31
        assert parse_bvh(cut).frame_time == parse_bvh(source).frame_time
        assert _motion_lines(cut) == _motion_lines(source)[30:61]
    rebuilt = tmp_path / "cuts.h5"
    assert run(["build", out, "-o", rebuilt, "-q", "-j", "1"]).exit_code == 0
    old, new = open_index(index_path).load(), open_index(rebuilt).load()
    assert [c.name for c in new.clips] == ["day2_lift_30-60"]
    c = old.clip("day2/lift")
    _same_tables(new.table, old.table.take(np.arange(c.first_row + 30, c.first_row + 61)))

    # seconds: the indexed frames nearest 1.0 s and 1.5 s
    ft = c.frame_time
    r = run(["export", index_path, "day2/lift@1.0-1.5", "-o", out])
    assert r.exit_code == 0, r.stderr
    first, last = round(1.0 / ft), round(1.5 / ft)
    assert parse_bvh((out / f"day2_lift_{first}-{last}_A.bvh").read_bytes()).n_frames == last - first + 1


def test_bad_spans_existing_files_and_changed_sources(lift, tmp_path):
    index_path, src = lift
    out = tmp_path / "cuts"
    one_line_error(run(["export", index_path, "day2/lift:50-40", "-o", out]), "comes after")
    one_line_error(run(["export", index_path, "day2/lift:10-900", "-o", out]), "out of range")
    one_line_error(run(["export", index_path, "nope:1-5", "-o", out]), "nope")
    assert not out.exists()                        # nothing made for a bad SPAN
    assert run(["export", index_path, "day2/lift:0-9", "-o", out]).exit_code == 0
    one_line_error(run(["export", index_path, "day2/lift:0-9", "-o", out]), "exists already", "--force")
    assert run(["export", index_path, "day2/lift:0-9", "-o", out, "--force"]).exit_code == 0
    (tmp_path / "file").write_text("x")
    one_line_error(run(["export", index_path, "day2/lift:0-9", "-o", tmp_path / "file"]), "not a folder")
    path = src / "lift_B.bvh"
    path.write_bytes(path.read_bytes().replace(b"Frame Time:", b"Frame  Time:", 1))
    one_line_error(run(["export", index_path, "day2/lift:0-5", "-o", out]), "lift_B.bvh", "contents changed")
    path.unlink()
    one_line_error(run(["export", index_path, "day2/lift:0-5", "-o", out]), "lift_B.bvh", "missing")


def test_strided_index_exports_source_frames(samples_dir, tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for role in "AB":
        shutil.copy(samples_dir / f"hug_{role}.bvh", src / f"hug_{role}.bvh")
    index = tmp_path / "s.h5"
    assert run(["build", src, "-o", index, "-q", "-j", "1", "--stride", "3"]).exit_code == 0
    # frames 5..20 are source frames, not rows: 5 is not even an indexed frame at stride 3
    assert run(["export", index, "hug:5-20", "-o", tmp_path / "out"]).exit_code == 0
    cut = (tmp_path / "out" / "hug_5-20_A.bvh").read_bytes()
    assert _motion_lines(cut) == _motion_lines((src / "hug_A.bvh").read_bytes())[5:21]


def test_query_span_exports_and_draws_each_segment(sample_index, tmp_path):
    r = run(["query", sample_index, "headlock:36-89", "-k", "2", "--exclude-clip", "--format", "json",
             "--export", tmp_path / "cuts"])
    assert r.exit_code == 0, r.stderr
    import json
    segs = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(segs) == 2
    names = sorted(p.name for p in (tmp_path / "cuts").iterdir())
    want = sorted(f"{export_name(s['clip'], s['start'], s['end'])}_{role}.bvh" for s in segs for role in "AB")
    assert names == want
    for s in segs:
        cut = (tmp_path / "cuts" / f"{export_name(s['clip'], s['start'], s['end'])}_A.bvh").read_bytes()
        assert parse_bvh(cut).n_frames == s["end"] - s["start"] + 1
    # a second run refuses to overwrite, --force overwrites
    again = ["query", sample_index, "headlock:36-89", "-k", "2", "--exclude-clip", "--export", tmp_path / "cuts"]
    one_line_error(run(again), "exists already")
    assert run(again + ["--force"]).exit_code == 0


def test_query_span_render_draws_strips(sample_index, tmp_path):
    pytest.importorskip("matplotlib")
    from tangleidx.animation import segment_strip_frames

    assert segment_strip_frames(10, 20).tolist() == [10, 15, 20]
    assert segment_strip_frames(4, 5).tolist() == [4, 5]
    r = run(["query", sample_index, "headlock:36-89", "-k", "2", "--exclude-clip", "--render", tmp_path / "pics"])
    assert r.exit_code == 0, r.stderr
    strips = sorted((tmp_path / "pics").iterdir())
    assert [p.name for p in strips] == ["query-headlock_36-89-01.png", "query-headlock_36-89-02.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in strips)
    assert "not drawing" not in r.stderr
