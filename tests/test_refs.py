"""Tests of tangleidx.refs: REF syntax, and resolving REFs against a small hand-made index."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, strategies as st

from tangleidx.errors import ReferenceError_
from tangleidx.index import ClipRecord, IndexParams, open_index, write_index
from tangleidx.refs import FORMS, parse_ref, resolve_ref
from tangleidx.tanglelist import TangleTable


def _table(n_frames: int, seed: int) -> TangleTable:
    """Frame f has f % 3 elements on path pair (7 * f) % 100, GLI seed + f/10 (identifiable)."""
    frame, pp, gli = [], [], []
    for f in range(n_frames):
        for e in range(f % 3):
            frame.append(f)
            pp.append((7 * f) % 100)
            gli.append(seed + f / 10 + e / 100)
    z = np.zeros(len(gli))
    return TangleTable.from_elements(n_frames, np.array(frame, dtype=np.int64), pp, z, z, gli)


def _clip(name: str, n_frames: int, stride: int, frame_time: float) -> ClipRecord:
    n_indexed = -(-n_frames // stride)
    return ClipRecord(name=name, file_a=f"/x/{name}_A.bvh", file_b=f"/x/{name}_B.bvh",
                      sha256_a="0" * 64, sha256_b="1" * 64, frame_time=frame_time,
                      n_frames_a=n_frames, n_frames_b=n_frames, n_frames=n_frames, n_indexed=n_indexed)


@pytest.fixture(scope="module")
def index(tmp_path_factory):
    """Stride 4: clip 'hug' has 10 frames (indexed 0, 4, 8), 'sub/a:b@c' 7 frames (0, 4)."""
    path = tmp_path_factory.mktemp("refs") / "idx.h5"
    clips = [_clip("hug", 10, 4, 0.1), _clip("sub/a:b@c", 7, 4, 0.5)]
    tables = [_table(3, 1), _table(2, 5)]
    write_index(path, clips, TangleTable.concatenate(tables), IndexParams(0.5, 4, "test"))
    with open_index(path) as idx:
        yield idx.load()


@pytest.mark.parametrize("text, target, frame, seconds", [
    ("hug:12", "hug", 12, None),
    (" hug : 3 ", "hug", 3, None),
    ("hug@0.4", "hug", None, 0.4),
    ("hug@1e-1", "hug", None, 0.1),
    ("a:b:7", "a:b", 7, None),               # split at the last ':'
    ("a@b:7", "a@b", 7, None),
    ("a:b@2.5", "a:b", None, 2.5),           # '@' comes later
    ("dir/x_1:0", "dir/x_1", 0, None),
    ("A.bvh,B.bvh:5", ("A.bvh", "B.bvh"), 5, None),
    ("my dir/a,1.BVH, b.bvh@0.5", ("my dir/a,1.BVH", "b.bvh"), None, 0.5),
    ("x,y:3", "x,y", 3, None),               # not .bvh files: a clip name with a comma
])
def test_parse_forms(text, target, frame, seconds):
    p = parse_ref(text)
    assert (p.target, p.frame, p.seconds) == (target, frame, seconds)


def test_known_clip_wins_over_pair_form():
    assert parse_ref("a.bvh,b.bvh:1", clip_names=["a.bvh,b.bvh"]).target == "a.bvh,b.bvh"


@pytest.mark.parametrize("text, fragment", [
    ("hug", "expected CLIP:FRAME"),
    ("", "expected CLIP:FRAME"),
    (":3", "no clip name"),
    ("hug:", "no frame number"),
    ("hug@", "no time"),
    ("hug:abc", "frame 'abc' is not a whole number"),
    ("hug:1.5", "frame '1.5' is not a whole number"),
    ("hug@soon", "time 'soon' is not a number"),
    ("hug@nan", "time 'nan' is not a number"),
    ("hug@inf", "time 'inf' is not a number"),
])
def test_parse_errors(text, fragment):
    with pytest.raises(ReferenceError_) as info:
        parse_ref(text)
    msg = str(info.value)
    assert fragment in msg and f"REF {text.strip()!r}" in msg and "\n" not in msg


@given(name=st.text(alphabet="ab:@/_-. x", min_size=1, max_size=12).filter(lambda s: s.strip() == s and s),
       frame=st.integers(0, 10**6))
def test_any_clip_name_round_trips(name, frame):
    """Whatever ':' / '@' / '/' a clip name holds, NAME:FRAME parses back to (NAME, FRAME)."""
    p = parse_ref(f"{name}:{frame}", clip_names=[name])
    assert (p.target, p.frame) == (name, frame)


def test_resolve_frame(index):
    q = resolve_ref(index, "hug:8")
    assert (q.clip, q.frame, q.row, q.label) == ("hug", 8, 2, "hug:8")
    assert q.time == pytest.approx(0.8, abs=1e-12)  # 8 frames * 0.1 s, float rounding only
    assert q.table.n_frames == 1
    # Row 2 is frame index 2 of the first table: 2 elements of GLI 1.2, 1.21 (float32 on disk).
    np.testing.assert_allclose(q.table.gli, [1.2, 1.21], atol=1e-6)  # float32 storage
    q = resolve_ref(index, "sub/a:b@c:4")
    assert (q.clip, q.frame, q.row) == ("sub/a:b@c", 4, 4)
    assert q.time == pytest.approx(2.0, abs=1e-12)  # 4 * 0.5 s


@pytest.mark.parametrize("text, row", [
    ("hug@0", 0), ("hug@0.19", 0), ("hug@0.2", 0),   # tie between frames 0 and 4: the earlier
    ("hug@0.21", 1), ("hug@0.95", 2), ("hug@-0.04", 0), ("sub/a:b@c@3.1", 4),
])
def test_resolve_seconds(index, text, row):
    assert resolve_ref(index, text).row == row


@pytest.mark.parametrize("text, fragment", [
    ("hugg:0", "no clip 'hugg'"),
    ("hugg:0", "did you mean hug?"),
    ("nothing_like_it:0", "clips: hug, sub/a:b@c"),
    ("hug:10", "frame 10 is out of range: clip 'hug' has frames 0..9"),
    ("hug:-1", "frame -1 is out of range"),
    ("hug:5", "frame 5 of clip 'hug' is not indexed (stride 4); nearest indexed frames: 4, 8"),
    ("hug:9", "nearest indexed frames: 8"),
    ("hug@1.0", "1 s is out of range: clip 'hug' has frames at 0..0.9 s"),
    ("hug@-0.06", "out of range"),
    ("gone_A.bvh,gone_B.bvh:0", "file 'gone_A.bvh' not found"),
])
def test_resolve_errors(index, text, fragment):
    with pytest.raises(ReferenceError_) as info:
        resolve_ref(index, text)
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)


def test_forms_text_lists_all_forms():
    for form in ("CLIP:FRAME", "CLIP@SECONDS", "A.bvh,B.bvh:FRAME"):
        assert form in FORMS


def test_a_pair_that_builds_resolves_as_a_file_ref(samples_dir, tmp_path):
    """The build and an A.bvh,B.bvh REF take two frame times as one clock by the same rule.

    B's frame time written to 6 digits (0.033333 s against A's 0.0333333333 s, 1e-5 apart,
    relatively) is one clock for the build; the REF refused the same pair (it used 1e-6).
    """
    from tangleidx.build import ClipSource, build_index
    from tangleidx.bvh_io import Motion, read_bvh, write_bvh

    file_a = samples_dir / "headlock_A.bvh"
    mb = read_bvh(samples_dir / "headlock_B.bvh")
    file_b = tmp_path / "headlock_B.bvh"
    write_bvh(file_b, Motion(skeleton=mb.skeleton, frames=mb.frames, frame_time=0.033333))
    path = tmp_path / "one.h5"
    report = build_index([ClipSource("headlock", file_a, file_b)], path, progress=False)
    assert (report.indexed, report.skipped) == (1, 0)
    with open_index(path) as idx:
        q = resolve_ref(idx, f"{file_a},{file_b}:40")
        stored = idx.table.take([idx.row_of("headlock", 40)])
        assert q.table.n_elements > 0            # a tangled frame, so the comparison says something
        assert q.frame == 40 and q.row is None
        # The same files and threshold give the same TangleList; the index keeps gli as float32.
        assert np.array_equal(q.table.path_pair, stored.path_pair)
        assert np.array_equal(q.table.kind, stored.kind) and np.array_equal(q.table.twist, stored.twist)
        assert np.allclose(q.table.gli, stored.gli, rtol=1e-6, atol=1e-7)
