"""Tests for tangleidx.bvh_io: parsing, writing, round trips and the bad-input corpus.

The corpus in tests/data/bad_bvh/ is produced by ``make_bad_corpus`` below (run this file as
a script to regenerate it); ``test_corpus_is_current`` fails if the files drift from it.
"""

from __future__ import annotations

import functools
import io
import math
import re
import sys
from pathlib import Path

import bvh as bvh_pkg
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import tangleidx.bvh_io as bvh_io
from tangleidx.bvh_io import Motion, Skeleton, format_bvh, parse_bvh, read_bvh, write_bvh
from tangleidx.errors import BVHError, InputError, SkeletonError

HERE = Path(__file__).resolve().parent
CORPUS = HERE / "data" / "bad_bvh"
SHARED = Path(__file__).resolve().parents[1].parent / "shared"
CMU_A = SHARED / "data" / "cmu" / "18_02.bvh"
SAMPLES = HERE.parent / "sample_bvh"

# '%.6f' rounds to the nearest 1e-6: error <= 5e-7, plus a few ulps of the values (< 1e-3 here).
WRITE_TOL = 5e-7 + 1e-12

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 2.5 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
  JOINT Leg
  {
    OFFSET 1 -1 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 -4 0.5
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0083333
1 2 3 10 20 30 40 50 60 70 80 90
-1 -2 -3 -10 -20 -30 -40 -50 -60 -70 -80 -90.5
"""


# ---------------------------------------------------------------------------------------
# A small humanoid used by the corpus (cgspeed-like names, Y up, ~18 units hips height)

_HUMANOID = [  # (name, parent, offset); channels: root 6, End Sites none, others ZYX
    ("Hips", None, (0, 0, 0)),
    ("Spine", "Hips", (0, 2.2, 0)), ("Spine1", "Spine", (0, 2.2, 0)),
    ("Neck", "Spine1", (0, 1.6, 0)), ("Head", "Neck", (0, 1.6, 0)), ("Head_End", "Head", (0, 1.6, 0)),
    ("LeftArm", "Spine1", (3.5, 0.5, 0)), ("LeftForeArm", "LeftArm", (5.4, 0, 0)),
    ("LeftHand", "LeftForeArm", (3.3, 0, 0)), ("LeftHand_End", "LeftHand", (1.3, 0, 0)),
    ("RightArm", "Spine1", (-3.5, 0.5, 0)), ("RightForeArm", "RightArm", (-5.4, 0, 0)),
    ("RightHand", "RightForeArm", (-3.3, 0, 0)), ("RightHand_End", "RightHand", (-1.3, 0, 0)),
    ("LeftUpLeg", "Hips", (1.4, -1.8, 0.9)), ("LeftLeg", "LeftUpLeg", (2.5, -7.0, 0)),
    ("LeftFoot", "LeftLeg", (2.6, -7.1, 0)), ("LeftFoot_End", "LeftFoot", (0.2, -0.5, 3.0)),
    ("RightUpLeg", "Hips", (-1.4, -1.8, 0.9)), ("RightLeg", "RightUpLeg", (-2.5, -7.0, 0)),
    ("RightFoot", "RightLeg", (-2.6, -7.1, 0)), ("RightFoot_End", "RightFoot", (-0.2, -0.5, 3.0)),
]


def humanoid(drop: tuple[str, ...] = (), n_frames: int = 3) -> Motion:
    """A valid humanoid Motion in file (pre-)order; ``drop`` removes joints and their subtrees."""
    kids: dict[str | None, list] = {}
    for name, parent, off in _HUMANOID:
        kids.setdefault(parent, []).append((name, off))
    names, parents, offsets, channels, starts = [], [], [], [], []
    col = 0

    def visit(name, off, parent_index):
        nonlocal col
        if name in drop:
            return
        j = len(names)
        end = name.endswith("_End")
        ch = () if end else (("Xposition", "Yposition", "Zposition") if parent_index < 0 else ()) + (
            "Zrotation", "Yrotation", "Xrotation")
        names.append(name); parents.append(parent_index); offsets.append(off)
        channels.append(ch); starts.append(col)
        col += len(ch)
        for child, coff in kids.get(name, []):
            visit(child, coff, j)

    visit("Hips", (0, 0, 0), -1)
    sk = Skeleton(names=names, parents=np.array(parents), offsets=np.array(offsets, float),
                  channels=channels, channel_start=np.array(starts),
                  end_site=np.array([n.endswith("_End") for n in names]))
    t = np.arange(n_frames)[:, None]
    frames = 3.0 * np.sin(0.7 * t + 0.3 * np.arange(sk.n_channels)[None, :])
    frames[:, 1] += 18.0  # hips height
    return Motion(sk, np.round(frames, 4), 1 / 30)


def _lines(text: str) -> list[str]:
    return text.splitlines(keepends=True)


def _motion_line(text: str) -> int:
    """0-based index of the MOTION line."""
    return next(i for i, ln in enumerate(_lines(text)) if ln.strip() == "MOTION")


def _replace_value(text: str, row: int, col: int, value: str) -> str:
    lines = _lines(text)
    k = _motion_line(text) + 3 + row
    vals = lines[k].split()
    vals[col] = value
    lines[k] = " ".join(vals) + "\n"
    return "".join(lines)


def make_bad_corpus(directory: Path = CORPUS) -> dict[str, tuple[type, list[str]]]:
    """Write the bad-input corpus; return {file name: (error class, message fragments)}.

    Line numbers in the fragments are computed from the generated text, so they stay right
    if the humanoid changes.
    """
    good = format_bvh(humanoid())
    n_lines = len(_lines(good))
    m = _motion_line(good)            # 0-based; file line m+1 is MOTION
    row1 = m + 5                      # 1-based file line of frame row 1 (0-based row index 1)
    last = n_lines                    # 1-based file line of the last frame row
    C = humanoid().skeleton.n_channels
    cases: dict[str, tuple[str, type, list[str]]] = {}

    # truncated in the middle of the last row
    cut = good[: good.rstrip("\n").rfind(" ", 0, len(good.rstrip("\n")) - 40)]
    cases["truncated_motion.bvh"] = (cut, BVHError, ["truncated", f"line {last}", "frame 3 of 3",
                                                     f"of {C} values"])
    # truncated inside the hierarchy
    head = good[: good.index("JOINT LeftUpLeg") + 40]
    cases["truncated_hierarchy.bvh"] = (head, BVHError, ["truncated", "LeftUpLeg", "not closed"])
    # a row with one value too few, in the middle
    lines = _lines(good)
    lines[row1 - 1] = " ".join(lines[row1 - 1].split()[:-1]) + "\n"
    cases["wrong_value_count.bvh"] = ("".join(lines), BVHError,
                                      [f"line {row1}:", f"expected {C} values, found {C - 1}"])
    cases["non_numeric.bvh"] = (_replace_value(good, 1, 7, "abc"), BVHError,
                                [f"line {row1}:", "non-numeric value 'abc'"])
    cases["nan_value.bvh"] = (_replace_value(good, 2, 4, "nan"), BVHError,
                              [f"line {row1 + 1}:", "non-finite value 'nan'"])
    cases["overflow_value.bvh"] = (_replace_value(good, 0, 10, "1e999"), BVHError,
                                   [f"line {row1 - 1}:", "'1e999' is not finite"])
    cases["malformed_number.bvh"] = (_replace_value(good, 0, 3, "1.2.3"), BVHError,
                                     [f"line {row1 - 1}:", "malformed number '1.2.3'"])
    # header says fewer frames than there are rows
    cases["frames_mismatch.bvh"] = (good.replace("Frames: 3", "Frames: 2"), BVHError,
                                    ["'Frames: 2' but 3 frame rows follow"])
    cases["frames_short.bvh"] = (good.replace("Frames: 3", "Frames: 7"), BVHError,
                                 ["truncated", "'Frames: 7' but only 3 frame rows follow"])
    cases["no_motion.bvh"] = (good[: good.index("MOTION")], BVHError, ["no MOTION section"])
    lines = _lines(good)
    del lines[m + 2]
    cases["no_frame_time.bvh"] = ("".join(lines), BVHError,
                                  [f"line {m + 3}:", "expected 'Frame Time: seconds'"])
    zero = good.replace(next(ln for ln in _lines(good) if ln.startswith("Frame Time")),
                        "Frame Time: 0\n")
    cases["zero_frame_time.bvh"] = (zero, BVHError,
                                    [f"line {m + 3}:", "frame time must be a positive", "'0'"])
    cases["empty_hierarchy.bvh"] = ("HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 0.1\n", BVHError,
                                    ["empty hierarchy"])
    cases["no_head.bvh"] = (format_bvh(humanoid(drop=("Head",))), SkeletonError,
                            ["head", "head_end", "not found"])
    directory.mkdir(parents=True, exist_ok=True)
    for name, (text, _, _) in cases.items():
        (directory / name).write_bytes(text.encode("utf-8"))
    return {name: (cls, frags) for name, (_, cls, frags) in cases.items()}


# ---------------------------------------------------------------------------------------
# Parsing

def test_parse_small_structure():
    mo = parse_bvh(SMALL, "small.bvh")
    sk = mo.skeleton
    assert sk.names == ["Hips", "Chest", "Chest_End", "Leg", "Leg_End"]
    assert sk.parents.tolist() == [-1, 0, 1, 0, 3]
    assert sk.end_site.tolist() == [False, False, True, False, True]
    assert sk.channels[0] == ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    assert sk.channels[1] == ("Yrotation", "Xrotation", "Zrotation")
    assert sk.channels[2] == ()
    assert sk.channel_start.tolist() == [0, 6, 9, 9, 12]
    assert sk.n_channels == 12
    np.testing.assert_array_equal(sk.offsets[4], [0, -4, 0.5])
    assert mo.frames.shape == (2, 12)
    assert mo.frames[1, 11] == -90.5
    assert mo.frame_time == 0.0083333
    assert mo.n_frames == 2


def test_crlf_tabs_and_lowercase_channels_parse_the_same():
    variant = SMALL.replace("  ", "\t").replace("Zrotation Yrotation", "zrotation YROTATION")
    a = parse_bvh(SMALL)
    b = parse_bvh(variant.replace("\n", "\r\n").encode())
    assert b.skeleton.names == a.skeleton.names
    assert b.skeleton.channels == a.skeleton.channels
    np.testing.assert_array_equal(b.frames, a.frames)


def test_brace_on_the_name_line_and_blank_lines():
    text = SMALL.replace("ROOT Hips\n{", "ROOT Hips {").replace("\n1 2 3", "\n\n1 2 3") + "\n\n"
    mo = parse_bvh(text)
    assert mo.skeleton.names[0] == "Hips"
    assert mo.frames.shape == (2, 12)


def test_channels_declared_after_children_keep_file_column_order():
    # the child's CHANNELS comes first in the file, so it owns columns 0-2
    text = """HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  JOINT B
  {
    OFFSET 1 0 0
    CHANNELS 3 Zrotation Yrotation Xrotation
  }
  CHANNELS 3 Xposition Yposition Zposition
}
MOTION
Frames: 1
Frame Time: 0.5
1 2 3 4 5 6
"""
    mo = parse_bvh(text)
    assert mo.skeleton.channel_start.tolist() == [3, 0]
    back = parse_bvh(format_bvh(mo))   # written in joint order: A's columns first
    assert back.skeleton.channel_start.tolist() == [0, 3]
    np.testing.assert_array_equal(back.frames, [[4, 5, 6, 1, 2, 3]])


def test_end_site_name_collisions_are_made_unique():
    text = SMALL.replace("JOINT Leg", "JOINT Chest_End")
    names = parse_bvh(text).skeleton.names
    assert names == ["Hips", "Chest", "Chest_End2", "Chest_End", "Chest_End_End"]


def test_real_cmu_capture():
    if not CMU_A.exists():
        pytest.skip(f"shared CMU capture not found at {CMU_A}")
    mo = read_bvh(CMU_A)
    sk = mo.skeleton
    assert mo.frames.shape == (76, 96)
    assert sk.n_joints == 38 and int(sk.end_site.sum()) == 7   # 31 joints + 7 End Sites
    assert abs(mo.frame_time - 0.0333333) < 1e-12            # parsed exactly as written
    assert sk.names[:3] == ["Hips", "LHipJoint", "LeftUpLeg"]
    assert "LeftHandIndex1_End" in sk.names and "Head_End" in sk.names
    np.testing.assert_allclose(mo.frames[0, :3], [9.0056, 17.9609, 14.3639], rtol=0, atol=0)
    assert mo.path == CMU_A


# ---------------------------------------------------------------------------------------
# Writing

def test_write_round_trip_and_determinism(tmp_path):
    mo = humanoid(n_frames=5)
    mo.frames[2, 7] = 1.23456789
    mo.frames[3, 8] = -1e-9        # rounds to zero: must be written as 0.000000, not -0.000000
    p = write_bvh(tmp_path / "a.bvh", mo)
    back = read_bvh(p)
    assert back.skeleton.names == mo.skeleton.names
    assert back.skeleton.channels == mo.skeleton.channels
    np.testing.assert_array_equal(back.skeleton.parents, mo.skeleton.parents)
    np.testing.assert_allclose(back.skeleton.offsets, mo.skeleton.offsets, rtol=0, atol=WRITE_TOL)
    np.testing.assert_allclose(back.frames, mo.frames, rtol=0, atol=WRITE_TOL)
    assert back.frames[2, 7] == 1.234568
    assert abs(back.frame_time - 1 / 30) < 1e-9   # '%.9g' keeps 9 significant digits
    text = p.read_text()
    assert "-0.000000" not in text
    # same input, same bytes; and writing what was read reproduces the file exactly
    assert format_bvh(mo) == text
    assert format_bvh(back) == text
    assert write_bvh(tmp_path / "b.bvh", (mo.skeleton, mo.frames, mo.frame_time)).read_bytes() == p.read_bytes()


def test_written_file_loads_in_the_bvh_package():
    mo = parse_bvh(SMALL)
    ref = bvh_pkg.Bvh(format_bvh(mo))
    assert ref.get_joints_names() == ["Hips", "Chest", "Leg"]
    assert ref.nframes == 2
    assert abs(ref.frame_time - 0.0083333) < 1e-12
    assert ref.joint_channels("Chest") == ["Yrotation", "Xrotation", "Zrotation"]
    assert ref.joint_offset("Leg") == (1.0, -1.0, 0.0)
    got = np.array(ref.frames, dtype=float)
    np.testing.assert_allclose(got, mo.frames, rtol=0, atol=WRITE_TOL)


def test_real_capture_round_trips_through_both_readers(tmp_path):
    if not CMU_A.exists():
        pytest.skip(f"shared CMU capture not found at {CMU_A}")
    mo = read_bvh(CMU_A)
    p = write_bvh(tmp_path / "copy.bvh", mo)
    back = read_bvh(p)
    np.testing.assert_allclose(back.frames, mo.frames, rtol=0, atol=WRITE_TOL)
    ref = bvh_pkg.Bvh(p.read_text())
    assert ref.nframes == 76 and len(ref.get_joints_names()) == 31
    np.testing.assert_allclose(np.array(ref.frames, float), mo.frames, rtol=0, atol=WRITE_TOL)


def test_write_rejects_non_finite_frames():
    mo = humanoid()
    mo.frames[0, 0] = np.nan
    with pytest.raises(InputError, match="finite"):
        format_bvh(mo)
    with pytest.raises(InputError, match=r"shape \(F, 54\)"):
        Motion(mo.skeleton, np.zeros((2, 53)), 0.1)
    sk = mo.skeleton
    with pytest.raises(InputError, match="unique"):
        Skeleton(["a", "a"], [-1, 0], np.zeros((2, 3)), [(), ()], [0, 0])
    with pytest.raises(InputError, match="precede"):
        Skeleton(["a", "b", "c"], [-1, 2, 0], np.zeros((3, 3)), [(), (), ()], [0, 0, 0])
    with pytest.raises(InputError, match="unknown channel 'Qrotation'"):
        Skeleton(["a"], [-1], np.zeros((1, 3)), [("Qrotation",)], [0])
    with pytest.raises(InputError, match="cover 0..C-1"):
        Skeleton(["a", "b"], [-1, 0], np.zeros((2, 3)), [("Xrotation",), ("Yrotation",)], [0, 0])
    assert sk.n_channels == 54


_AXES = ["X", "Y", "Z"]


@st.composite
def random_motions(draw):
    """A random skeleton in file (pre-)order with random channel orders, and its frames."""
    n = draw(st.integers(1, 7))
    parents, names, channels, starts, end = [-1], [], [], [], []
    col = 0
    for j in range(n):
        if j > 0:
            # in pre-order a new joint hangs below the previous joint or one of its ancestors
            chain = [j - 1]
            while parents[chain[-1]] >= 0:
                chain.append(parents[chain[-1]])
            chain = [c for c in chain if not end[c]]
            parents.append(draw(st.sampled_from(chain)))
        leaf_end = j > 0 and draw(st.booleans())
        if leaf_end:
            ch = ()
        else:
            rot = tuple(a + "rotation" for a in draw(st.permutations(_AXES)))
            pos = tuple(a + "position" for a in draw(st.lists(st.sampled_from(_AXES), unique=True,
                                                               max_size=3)))
            ch = draw(st.permutations(rot + pos)) if j == 0 or draw(st.booleans()) else rot
        name = f"j{j}"
        if leaf_end:   # End Sites are named after their parent, deduplicated as the parser does
            name = base = f"j{parents[j]}_End"
            k = 2
            while name in names:
                name, k = f"{base}{k}", k + 1
        names.append(name)
        channels.append(tuple(ch)); starts.append(col); end.append(leaf_end)
        col += len(ch)
    fl = st.floats(-1000, 1000, allow_nan=False, allow_infinity=False)
    offsets = np.array(draw(st.lists(st.tuples(fl, fl, fl), min_size=n, max_size=n)))
    F = draw(st.integers(1, 4))
    vals = draw(st.lists(fl, min_size=F * col, max_size=F * col))
    sk = Skeleton(names=names, parents=np.array(parents), offsets=offsets, channels=channels,
                  channel_start=np.array(starts), end_site=np.array(end))
    if col == 0:
        return None
    return Motion(sk, np.array(vals).reshape(F, col), draw(st.floats(1e-4, 1.0)))


@settings(max_examples=60, deadline=None)
@given(random_motions())
def test_round_trip_property(mo):
    if mo is None:                      # a skeleton without any channel has no frame row
        return
    text = format_bvh(mo)
    back = parse_bvh(text)
    assert back.skeleton.names == mo.skeleton.names
    assert back.skeleton.channels == mo.skeleton.channels
    np.testing.assert_array_equal(back.skeleton.parents, mo.skeleton.parents)
    np.testing.assert_array_equal(back.skeleton.end_site, mo.skeleton.end_site)
    # values up to 1000 in magnitude: '%.6f' error 5e-7 plus float spacing near 1000 (~1e-13)
    np.testing.assert_allclose(back.frames, mo.frames, rtol=0, atol=WRITE_TOL)
    np.testing.assert_allclose(back.skeleton.offsets, mo.skeleton.offsets, rtol=0, atol=WRITE_TOL)
    assert math.isclose(back.frame_time, mo.frame_time, rel_tol=1e-8)  # 9 significant digits
    assert format_bvh(back) == text                                     # idempotent


# ---------------------------------------------------------------------------------------
# Errors on inline inputs

def _err(text, name="x.bvh") -> str:
    with pytest.raises(BVHError) as info:
        parse_bvh(text, name)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"{name}: ")
    return msg


@pytest.mark.parametrize("mutate, fragments", [
    (lambda s: "", ["empty file"]),
    (lambda s: s.replace("HIERARCHY", "HIERARCHIE"), ["expected HIERARCHY", "line 1"]),
    (lambda s: s.replace("OFFSET 1 -1 0", "OFFSET 1 -1 zz"), ["line 17", "OFFSET needs 3 numbers", "'zz'"]),
    (lambda s: s.replace("OFFSET 1 -1 0", "OFFSET 1 -1 nan"), ["line 17", "not finite"]),
    (lambda s: s.replace("OFFSET 1 -1 0\n", ""), ["joint 'Leg'", "no OFFSET"]),
    (lambda s: s.replace("CHANNELS 3 Yrotation Xrotation Zrotation", "CHANNELS 3 Yrotation Xrotation"),
     ["line 9", "CHANNELS 3 lists only 2"]),
    (lambda s: s.replace("Yrotation Xrotation Zrotation", "Yrotation Xrotation Wrotation"),
     ["line 9", "unknown channel 'Wrotation'"]),
    (lambda s: s.replace("Yrotation Xrotation Zrotation", "Yrotation Yrotation Zrotation"),
     ["line 9", "Yrotation listed twice"]),
    (lambda s: s.replace("CHANNELS 3 Yrotation", "CHANNELS x Yrotation"), ["line 9", "channel count"]),
    (lambda s: s.replace("Frames: 2", "Frames: two"), ["line 26", "whole number", "'two'"]),
    (lambda s: s.replace("Frame Time: 0.0083333", "Frame Time: -0.1"), ["line 27", "positive", "'-0.1'"]),
    (lambda s: s.replace("Frame Time: 0.0083333", "Frame Time: abc"), ["line 27", "needs a number"]),
    (lambda s: s.replace("Frame Time: 0.0083333", "Frame Time: inf"), ["line 27", "positive"]),
    (lambda s: s.replace("Frames: 2\n", ""), ["line 26", "expected 'Frames: N'"]),
    (lambda s: s[: s.index("Frames")], ["truncated", "after MOTION"]),
    (lambda s: s[: s.index("Frame Time")], ["truncated", "after 'Frames:'"]),
    (lambda s: s[: s.index("1 2 3")], ["truncated", "'Frames: 2' but no frame rows"]),
    (lambda s: s.replace("Frames: 2", "Frames: 0")[: s.index("1 2 3")], ["no frames"]),
    (lambda s: s.replace("}\nMOTION", "}\nROOT B\n{\nOFFSET 0 0 0\n}\nMOTION"), ["more than one ROOT"]),
    (lambda s: s.replace("}\nMOTION", "}\n}\nMOTION"), ["line 25", "unexpected '}' after the hierarchy"]),
    (lambda s: s.replace("      OFFSET 0 1 0", "      OFFSET 0 1 0\n      CHANNELS 1 Xrotation"),
     ["End Site cannot have channels"]),
    (lambda s: s.replace("-10 -20", "-10 -20 7"), ["line 29", "expected 12 values, found 13"]),
    (lambda s: s.replace("1 2 3 10", "1 2 3 0x10"), ["line 28", "non-numeric value '0x10'"]),
    (lambda s: s.replace("-90.5", "-inf"), ["line 29", "non-finite value '-inf'"]),
    (lambda s: s.replace("Frames: 2", "Frames: 3"), ["truncated", "only 2 frame rows"]),
    (lambda s: s.replace("JOINT Leg", "JOINT Chest"), ["joint name 'Chest' is used twice"]),
])
def test_inline_errors(mutate, fragments):
    msg = _err(mutate(SMALL))
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_missing_file(tmp_path):
    with pytest.raises(BVHError, match="no such file"):
        read_bvh(tmp_path / "nope.bvh")
    with pytest.raises(BVHError, match="is a directory"):
        read_bvh(tmp_path)


# Checks the bvh package does not make (it accepts these silently or crashes on them), so the
# validation pass in bvh_io reports them, each on its line.
@pytest.mark.parametrize("mutate, fragments", [
    (lambda s: s.replace("ROOT Hips", "JOINT Hips"), ["empty hierarchy", "ROOT on line 2", "'JOINT'"]),
    (lambda s: s.replace("JOINT Leg", "ROOT Leg"), ["line 15", "ROOT inside a joint"]),
    (lambda s: s.replace("}\nMOTION", "MOTION"),
     ["truncated", "joint 'Hips' opened on line 2 is not closed"]),
    (lambda s: s.replace("JOINT Leg\n  {\n", "JOINT Leg\n"),
     ["line 16", "expected '{' after the joint name", "'OFFSET'"]),
    (lambda s: s.replace("JOINT Leg", "JOINT"), ["line 15", "joint without a name"]),
    (lambda s: s.replace("End Site\n    {\n      OFFSET 0 1", "End Sight\n    {\n      OFFSET 0 1"),
     ["line 10", "expected 'End Site {'"]),
    (lambda s: s.replace("OFFSET 0 2.5 0", "OFFSET 0 2.5 0\n    OFFSET 0 0 0"),
     ["line 9", "second OFFSET in joint 'Chest'"]),
    (lambda s: s.replace("CHANNELS 3 Zrotation Yrotation Xrotation",
                         "CHANNELS 3 Zrotation Yrotation Xrotation\n    CHANNELS 1 Xrotation"),
     ["line 19", "second CHANNELS in joint 'Leg'"]),
    (lambda s: s.replace("CHANNELS 3 Yrotation", "CHANNELS 7 Yrotation"), ["line 9", "at most 6 channels"]),
    (lambda s: s.replace("      OFFSET 0 1 0", "      OFFSET 0 1 0\n      JOINT X"),
     ["line 13", "JOINT inside an End Site"]),
    (lambda s: s.replace("      OFFSET 0 1 0", "      OFFSET 0 1 0\n      End Site {"),
     ["line 13", "End Site inside an End Site"]),
    (lambda s: s.replace("OFFSET 0 2.5 0", "OFFSET 0 2.5 0\n    SCALE 2"),
     ["line 9", "unexpected 'SCALE' in joint 'Chest'"]),
    (lambda s: s.replace("      OFFSET 0 -4 0.5", "      OFFSET 0 -4 0.5\n      Frame Time: 1"),
     ["line 22", "unexpected 'Frame' in End Site of 'Leg'"]),
    (lambda s: s.replace("      OFFSET 0 1 0\n", ""), ["line 12", "End Site of 'Chest' (line 10) has no OFFSET"]),
    (lambda s: s.replace("OFFSET 0 2.5 0", "OFFSET 0 2.5"), ["line 9", "OFFSET needs 3 numbers", "'CHANNELS'"]),
])
def test_hierarchy_validation_errors(mutate, fragments):
    msg = _err(mutate(SMALL))
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_hierarchy_layout_does_not_matter():
    """Braces on name lines, several statements on a line or one statement over several lines
    give the same skeleton: the validation pass hands the package one statement per line."""
    a = parse_bvh(SMALL).skeleton
    squeezed = SMALL[: SMALL.index("MOTION")].replace("\n{", " {").replace("}\n", "} ")
    squeezed = squeezed.replace("\n", " ") + "\n" + SMALL[SMALL.index("MOTION"):]
    spread = SMALL.replace("OFFSET 1 -1 0", "OFFSET 1\n -1\n0").replace(
        "CHANNELS 3 Yrotation Xrotation Zrotation", "CHANNELS\n3 Yrotation\nXrotation Zrotation")
    for text in (squeezed, spread):
        b = parse_bvh(text).skeleton
        assert b.names == a.names and b.channels == a.channels
        np.testing.assert_array_equal(b.parents, a.parents)
        np.testing.assert_array_equal(b.offsets, a.offsets)
        np.testing.assert_array_equal(b.channel_start, a.channel_start)
        np.testing.assert_array_equal(b.end_site, a.end_site)


def test_the_package_reads_only_the_hierarchy(monkeypatch):
    import tangleidx.bvh_io as mod

    seen = []
    real = mod._bvh_pkg.Bvh

    def spy(text):
        seen.append(text)
        return real(text)

    monkeypatch.setattr(mod._bvh_pkg, "Bvh", spy)
    monkeypatch.setattr(mod, "_SKELETONS", {})      # parsed afresh, not from the cache
    mo = parse_bvh(SMALL)
    assert len(seen) == 1 and "MOTION" not in seen[0] and "-90.5" not in seen[0]
    assert mo.skeleton.names == ["Hips", "Chest", "Chest_End", "Leg", "Leg_End"]


def test_files_sharing_a_hierarchy_parse_it_once_into_independent_skeletons(monkeypatch):
    import tangleidx.bvh_io as mod

    calls = []
    real = mod._parse_hierarchy
    monkeypatch.setattr(mod, "_SKELETONS", {})
    monkeypatch.setattr(mod, "_parse_hierarchy", lambda *a, **k: calls.append(1) or real(*a, **k))
    first = parse_bvh(SMALL)
    second = parse_bvh(SMALL.replace("-90.5", "12.25"))       # same HIERARCHY, other MOTION
    assert len(calls) == 1
    a, b = first.skeleton, second.skeleton
    assert a is not b and a.names == b.names and a.channels == b.channels
    for name in ("parents", "offsets", "channel_start", "end_site"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    a.names[0] = "changed"
    a.offsets[0, 0] = 99.0
    assert b.names[0] == "Hips" and b.offsets[0, 0] != 99.0 and b.index("Hips") == 0
    assert parse_bvh(SMALL).skeleton.names[0] == "Hips"       # the cached one is untouched
    assert len(calls) == 1
    # A hierarchy that differs by one byte is parsed (and validated) on its own.
    with pytest.raises(BVHError, match="OFFSET"):
        parse_bvh(SMALL.replace("OFFSET 0 0 0", "OFFSET 0 0", 1))


@settings(max_examples=40, deadline=None)
@given(random_motions())
def test_skeleton_agrees_with_the_package_accessors(mo):
    """What parse_bvh returns matches the bvh package's own per-joint look-ups on the same text."""
    if mo is None:
        return
    text = format_bvh(mo)
    sk = parse_bvh(text).skeleton
    ref = bvh_pkg.Bvh(text)
    real = [j for j in range(sk.n_joints) if not sk.end_site[j]]
    assert ref.get_joints_names() == [sk.names[j] for j in real]
    for j in real:
        name = sk.names[j]
        assert tuple(ref.joint_channels(name)) == sk.channels[j]
        # '%.6f' text read back by float() in both readers: the same double
        assert ref.joint_offset(name) == tuple(sk.offsets[j])
        p = ref.joint_parent_index(name)
        assert (p if p < 0 else real[p]) == sk.parents[j]
        assert ref.get_joint_channels_index(name) == sk.channel_start[j]


# ---------------------------------------------------------------------------------------
# The compiled fast path of the frame rows against the numpy path it stands in for
#
# bvh_io reads the frame rows with a compiled pass (_motion_fast) and falls back to the numpy
# passes (np.loadtxt) whenever it gives up. These tests run both on the same bytes: the spy
# records the fast path's status, and fast=False makes it give up so the numpy path runs.

_FORCED_OFF = -1


def _read(data, fast: bool = True):
    """(frames, or the BVHError message; the fast path's status) of ``parse_bvh(data)``."""
    seen = []
    real = bvh_io._motion_fast

    def spy(*args):
        status, values = real(*args) if fast else (_FORCED_OFF, None)
        seen.append(status)
        return status, values

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(bvh_io, "_motion_fast", spy)
        try:
            out = parse_bvh(data, "x.bvh").frames
        except BVHError as exc:
            out = str(exc)
    return out, (seen[0] if seen else None)


def _assert_bitwise(a, b):
    # bit for bit: the int64 views differ for -0.0 against 0.0 and for any last-ulp difference
    assert isinstance(a, np.ndarray) and isinstance(b, np.ndarray), (a, b)
    assert a.dtype == b.dtype == np.float64 and a.shape == b.shape
    assert np.array_equal(a.view(np.int64), b.view(np.int64))


def _assert_same_outcome(data):
    """The fast path's parse equals the numpy path's (the same frames or the same message)."""
    fast, status = _read(data)
    slow, _ = _read(data, fast=False)
    if isinstance(slow, str):
        assert fast == slow
    else:
        _assert_bitwise(fast, slow)
    return fast, status


@pytest.mark.parametrize("name", sorted(p.name for p in SAMPLES.glob("*.bvh")))
def test_fast_path_reads_the_samples_exactly(name):
    data = (SAMPLES / name).read_bytes()
    frames, status = _assert_same_outcome(data)
    assert status == bvh_io._FAST_OK          # the common case does take the fast path
    assert isinstance(frames, np.ndarray) and frames.shape[1] in (96, 126)


def test_fast_path_reads_the_cmu_captures_exactly():
    files = sorted((SHARED / "data" / "cmu").glob("*.bvh"))
    if not files:
        pytest.skip(f"no shared CMU captures in {SHARED / 'data' / 'cmu'} (read-only, optional)")
    for path in files:
        frames, status = _assert_same_outcome(path.read_bytes())
        assert status == bvh_io._FAST_OK, path
        assert isinstance(frames, np.ndarray) and frames.size, path


_PLAIN = re.compile(r"[+-]?(\d*)(?:\.(\d*))?(?:[eE]([+-]?\d+))?")


def _clinger(token: str) -> bool:
    """Whether a plain decimal token is inside Clinger's fast path (M < 2^53, |E| <= 22)."""
    m = _PLAIN.fullmatch(token)
    assert m and (m.group(1) or m.group(2)), token
    frac = m.group(2) or ""
    mant = int(m.group(1) + frac)
    exp = int(m.group(3) or 0) - len(frac)
    return mant < 2 ** 53 and -22 <= exp <= 22


def _check_tokens(tokens: list[str]) -> int:
    """Each token alone, fast path against np.loadtxt; returns how many took the fast path."""
    block = ("\n".join(tokens) + "\n").encode()
    ref = np.loadtxt(io.BytesIO(block), dtype=np.float64, ndmin=2, comments=None)[:, 0]
    n_fast = 0
    for tok, want in zip(tokens, ref):
        status, got = bvh_io._motion_fast(tok.encode() + b"\n", 1, 1)
        # the fast path takes a plain token exactly when its digits fit Clinger's bounds
        assert (status == bvh_io._FAST_OK) == _clinger(tok), (tok, status)
        if status == bvh_io._FAST_OK:
            assert got.shape == (1, 1)
            assert got.view(np.int64)[0, 0] == np.float64(want).view(np.int64), (tok, got, want)
            n_fast += 1
    return n_fast


def _random_values(rng, n):
    """Values over many magnitudes: uniform in +-1000, log-uniform 1e-12..1e12, small ints."""
    scale = 10.0 ** rng.uniform(-12, 12, n)
    return np.concatenate([rng.uniform(-1000, 1000, n), rng.choice([-1, 1], n) * scale,
                           rng.integers(-10 ** 6, 10 ** 6, n).astype(float)])


# (format, least share of tokens that must take the fast path, so the test does test it)
_FORMATS = [("%.6f", 0.9), ("%.17g", 0.0), ("%g", 0.99), ("%e", 0.99), ("%d", 0.99),
            ("%.3E", 0.99), ("%+.4f", 0.9)]


@pytest.mark.parametrize("fmt, fast_share", _FORMATS, ids=[f for f, _ in _FORMATS])
def test_fast_path_values_equal_loadtxt(fmt, fast_share):
    rng = np.random.default_rng(sum(fmt.encode()))    # a fixed seed per format
    values = _random_values(rng, 700)
    tokens = [fmt % (int(v) if fmt == "%d" else v) for v in values]
    n_fast = _check_tokens(tokens)
    # '%.6f' of values above ~9e9 has 16+ digits (M >= 2^53): those go the numpy way
    assert n_fast >= fast_share * len(tokens), (n_fast, len(tokens))
    # the same tokens as frame rows of 7 values: the whole parse equals np.loadtxt bit for bit
    text = SMALL_7 % (len(tokens) // 7) + "".join(
        " ".join(tokens[i:i + 7]) + "\n" for i in range(0, len(tokens) - 6, 7))
    frames, _ = _assert_same_outcome(text)
    body = text[text.index("Frame Time"):].split("\n", 1)[1].encode()
    ref = np.loadtxt(io.BytesIO(body), dtype=np.float64, ndmin=2, comments=None)
    _assert_bitwise(frames, ref)


SMALL_7 = """HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT B
  {
    OFFSET 0 1 0
    CHANNELS 1 Xrotation
  }
}
MOTION
Frames: %d
Frame Time: 0.1
"""


def test_fast_path_hard_roundings_equal_loadtxt():
    """Mantissas up to 2^53 - 1 with every exponent in [-22, 22]: the one rounding is right."""
    rng = np.random.default_rng(7)
    mant = np.concatenate([rng.integers(1, 2 ** 53, 1500),
                           2 ** 53 - 1 - rng.integers(0, 1000, 300),    # the widest mantissas
                           rng.integers(1, 10 ** 6, 300)])
    exps = rng.integers(-22, 23, mant.size)
    tokens = [f"{m}e{e}" for m, e in zip(mant.tolist(), exps.tolist())]
    assert _check_tokens(tokens) == len(tokens)


@pytest.mark.parametrize("token, fast", [
    ("-0.0", True), ("-0", True), ("+0.000000", True), ("+1.5", True), (".5", True),
    ("5.", True), ("1e-5", True), ("1E+03", True), ("1.e2", True), ("+.5e-1", True),
    ("-000123.4500", True), ("0e0", True), ("-0e-0", True), ("1e22", True), ("1e-22", True),
    ("9007199254740991", True), ("-9007199254740991e-22", True),
    ("9007199254740992", False), ("1e23", False), ("123e-24", False), ("0e999", False),
    ("0.1000000000000000055511151231257827", False), ("1.7976931348623157e308", False),
    ("4.9e-324", False), ("100000000000000000000000", False),
])
def test_fast_path_special_tokens(token, fast):
    assert _check_tokens([token]) == int(fast)
    if token.startswith("-0") and fast:
        status, got = bvh_io._motion_fast(token.encode(), 1, 1)
        assert status == bvh_io._FAST_OK and np.signbit(got[0, 0])   # -0.0 stays signed


def _small_body(transform) -> str:
    head, body = SMALL.split("Frame Time: 0.0083333\n")
    return head + "Frame Time: 0.0083333\n" + transform(body)


@pytest.mark.parametrize("transform", [
    lambda b: b.replace("\n", "\r\n"),                                   # Windows line ends
    lambda b: b.replace(" ", "\t"),                                      # tabs
    lambda b: b.replace("\n", " \t \n"),                                 # trailing blanks
    lambda b: b.rstrip("\n"),                                            # no final line end
    lambda b: b.replace("\n", "\r\n").rstrip("\r\n"),                    # CRLF, no final one
    lambda b: "\n \t\n" + b.replace("\n", "\n\n  \r\n", 1) + "\n\t\n",   # blank lines
    lambda b: "  " + b.replace("\n", "\n\t ").replace(" ", "   "),       # leading, wide gaps
], ids=["crlf", "tabs", "trailing", "no-final-newline", "crlf-no-final", "blank-lines", "gaps"])
def test_fast_path_layouts_read_as_today(transform):
    frames, status = _assert_same_outcome(_small_body(transform).encode())
    assert status == bvh_io._FAST_OK
    _assert_bitwise(frames, parse_bvh(SMALL).frames)


@pytest.mark.parametrize("mutate", [
    lambda s: s.replace("-90.5", "1e23"),                        # valid, 10^23 is not exact
    lambda s: s.replace("-90.5", "-90.500000000000000000001"),   # valid, too many digits
    lambda s: s.replace("-90.5", "0e999"),                       # valid zero, exponent too big
    lambda s: s + "\r",                                          # a lone \r at the end is read
    lambda s: s.replace("-90.5", "1e999"),
    lambda s: s.replace("-90.5", "nan"),
    lambda s: s.replace("-90.5", "-inf"),
    lambda s: s.replace("-90.5", "Infinity"),
    lambda s: s.replace("-90.5", "1.2.3"),
    lambda s: s.replace("-90.5", "1e"),
    lambda s: s.replace("-90.5", "1e+"),
    lambda s: s.replace("-90.5", "--1"),
    lambda s: s.replace("-90.5", "1-2"),
    lambda s: s.replace("-90.5", "+"),
    lambda s: s.replace("-90.5", "."),
    lambda s: s.replace("-90.5", "e5"),
    lambda s: s.replace("-90.5", "0x10"),
    lambda s: s.replace("-90.5", "1_000"),
    lambda s: s.replace("-90.5", "1,5"),
    lambda s: s.replace("-90.5", "\u0661"),                      # a non-ASCII digit
    lambda s: s.replace("-90.5", "-90.5\x00"),
    lambda s: s.replace("-90.5", "-90.5\x0c"),
    lambda s: s.replace("-80 -90.5", "-80\r-90.5"),             # a lone \r inside a row
    lambda s: s.replace(" -90.5", ""),                           # a value too few
    lambda s: s.replace("-90.5", "-90.5 7"),                     # a value too many
    lambda s: s.replace("1 2 3 10", "1 2 3\n10"),                # a row split over two lines
    lambda s: s.rstrip("\n")[:-6],                               # truncated last row
    lambda s: s[: s.index("1 2 3")],                             # no rows
    lambda s: s.replace("Frames: 2", "Frames: 0")[: s.index("1 2 3")],
    lambda s: s.replace("Frames: 2", "Frames: 0"),
    lambda s: s.replace("Frames: 2", "Frames: 1"),
    lambda s: s.replace("Frames: 2", "Frames: 3"),
    lambda s: s.replace("Frames: 2", "Frames: 99999999999999999999"),
    lambda s: s + "1 2 3 10 20 30 40 50 60 70 80 90\n",          # a row more than Frames:
])
def test_fast_path_gives_up_and_the_numpy_path_decides(mutate):
    """Errors and unusual numbers: the fast path gives up, the outcome is the numpy path's."""
    _, status = _assert_same_outcome(mutate(SMALL).encode())
    assert status not in (bvh_io._FAST_OK, None)


# ---------------------------------------------------------------------------------------
# The bad-input corpus

@functools.lru_cache(maxsize=1)
def make_bad_corpus_spec() -> dict[str, tuple[type, list[str]]]:
    """The corpus as the generator would write it, in memory: {name: (class, fragments)}."""
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        spec = make_bad_corpus(Path(d))
        texts = {p.name: p.read_bytes() for p in Path(d).iterdir()}
    return {name: (cls, frags, texts[name]) for name, (cls, frags) in spec.items()}


def test_corpus_is_current():
    spec = make_bad_corpus_spec()
    if not CORPUS.exists():
        pytest.fail(f"{CORPUS} missing: run `python {Path(__file__).name}` to generate it")
    on_disk = sorted(p.name for p in CORPUS.glob("*.bvh"))
    assert on_disk == sorted(spec)
    for name, (_, _, text) in spec.items():
        assert (CORPUS / name).read_bytes() == text, f"{name} is stale; regenerate the corpus"


@pytest.mark.parametrize("name", sorted(make_bad_corpus_spec()))
def test_corpus_file_raises_one_line_error(name):
    from tangleidx.skeleton import load_character

    cls, fragments, _ = make_bad_corpus_spec()[name]
    path = CORPUS / name
    with pytest.raises(cls) as info:
        load_character(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: ")
    assert type(info.value) is cls
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_corpus_base_file_is_valid():
    """The uncorrupted humanoid the corpus starts from loads and maps (so each error is the corruption's)."""
    from tangleidx.skeleton import canonical_positions, detect_mapping

    mo = parse_bvh(format_bvh(humanoid()), "good.bvh")
    pos = canonical_positions(mo, detect_mapping(mo.skeleton))
    assert pos.shape == (3, 22, 3) and np.isfinite(pos).all()


if __name__ == "__main__":
    for fname in make_bad_corpus(CORPUS if len(sys.argv) < 2 else Path(sys.argv[1])):
        print(fname)
