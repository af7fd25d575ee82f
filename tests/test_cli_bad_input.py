"""The bad-input corpus: every kind of broken file, index or REF gives one stderr line and exit 2.

Each case runs the real CLI (click's runner) and checks: the exit status, exactly one line on
stderr (``tangleidx: error: ...``) that names the file or value and what is wrong, nothing on
stdout, and no traceback. The broken BVH files are made here from short good ones.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from tangleidx.bvh_io import Motion, Skeleton, read_bvh, write_bvh
from tangleidx.index import open_index

REPO = Path(__file__).resolve().parents[1]
N_FRAMES = 12          # short clips keep the builds fast


from clitools import one_line_error, run  # noqa: E402


def assert_one_error(result, *fragments, code=2):
    one_line_error(result, *fragments, code=code)


def _short(motion: Motion, n: int = N_FRAMES) -> Motion:
    return Motion(motion.skeleton, motion.frames[:n], motion.frame_time)


def drop_subtree(motion: Motion, joint: str) -> Motion:
    """The motion without ``joint`` and everything below it (channels removed too)."""
    sk = motion.skeleton
    j = sk.index(joint)
    gone = {j, *sk.descendants(j)}
    keep = [i for i in range(sk.n_joints) if i not in gone]
    new = {old: k for k, old in enumerate(keep)}
    parents = [-1 if sk.parents[i] < 0 else new[int(sk.parents[i])] for i in keep]
    cols, starts = [], []
    for i in keep:
        starts.append(len(cols))
        cols += range(sk.channel_start[i], sk.channel_start[i] + len(sk.channels[i]))
    skeleton = Skeleton([sk.names[i] for i in keep], parents, sk.offsets[keep],
                        [sk.channels[i] for i in keep], starts, sk.end_site[keep])
    return Motion(skeleton, motion.frames[:, cols], motion.frame_time)


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """Two short good pairs: headlock (CMU naming) and hug (Mixamo naming), 12 frames each."""
    src = REPO / "sample_bvh"
    out = tmp_path_factory.mktemp("good")
    if not (src / "headlock_A.bvh").is_file() or not (src / "hug_B.bvh").is_file():
        from tangleidx.samples import generate
        src = tmp_path_factory.mktemp("generated")
        generate(src, names=["headlock", "hug"])
    for name in ("headlock_A", "headlock_B", "hug_A", "hug_B"):
        write_bvh(out / f"{name}.bvh", _short(read_bvh(src / f"{name}.bvh")))
    return out


@pytest.fixture(scope="module")
def good_index(good, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("good_index") / "good.h5"
    result = run(["build", good, "-o", path, "--quiet"])
    assert result.exit_code == 0, result.stderr
    return path


def _motion_lines(text: str) -> tuple[list[str], int]:
    lines = text.splitlines(keepends=True)
    return lines, next(i for i, line in enumerate(lines) if line.startswith("MOTION"))


def _edit_value(text: str, row: int, col: int, value: str) -> str:
    lines, m = _motion_lines(text)
    cells = lines[m + 3 + row].split()
    cells[col] = value
    lines[m + 3 + row] = " ".join(cells) + "\n"
    return "".join(lines)


def _drop_value(text: str, row: int) -> str:
    lines, m = _motion_lines(text)
    lines[m + 3 + row] = " ".join(lines[m + 3 + row].split()[:-1]) + "\n"
    return "".join(lines)


def _truncate_motion(text: str) -> str:
    lines, _ = _motion_lines(text)
    return "".join(lines[:-2]) + lines[-2][: len(lines[-2]) // 2]


def _truncate_hierarchy(text: str) -> str:
    return text[: text.index("MOTION") // 2]


def _frame_time(motion_path: Path) -> str:
    m = read_bvh(motion_path)
    return Motion(m.skeleton, m.frames, m.frame_time / 2)


# (case id, how to make headlock_B.bvh from the good one, fragments of the one error line)
BVH_CASES = [
    ("truncated", lambda t: _truncate_motion(t), ["headlock_B.bvh", "truncated"]),
    ("truncated-hierarchy", lambda t: _truncate_hierarchy(t), ["headlock_B.bvh", "line"]),
    ("value-count", lambda t: _drop_value(t, 4), ["headlock_B.bvh", "expected", "values, found"]),
    ("non-numeric", lambda t: _edit_value(t, 5, 3, "abc"), ["headlock_B.bvh", "non-numeric", "'abc'"]),
    ("nan", lambda t: _edit_value(t, 6, 4, "nan"), ["headlock_B.bvh", "non-finite", "'nan'"]),
    ("inf", lambda t: _edit_value(t, 2, 7, "-inf"), ["headlock_B.bvh", "non-finite", "'-inf'"]),
    ("frame-count", lambda t: t.replace(f"Frames: {N_FRAMES}", f"Frames: {N_FRAMES + 5}"),
     ["headlock_B.bvh", f"Frames: {N_FRAMES + 5}"]),
    ("no-motion", lambda t: t[: t.index("MOTION")], ["headlock_B.bvh", "MOTION"]),
    ("empty-file", lambda t: "", ["headlock_B.bvh"]),
    ("binary", lambda t: "\x00\x01garbage\xff", ["headlock_B.bvh"]),
]


def _bad_folder(good: Path, tmp_path: Path, make_b) -> Path:
    folder = tmp_path / "capture"
    folder.mkdir()
    shutil.copy(good / "headlock_A.bvh", folder / "headlock_A.bvh")
    make_b(folder / "headlock_B.bvh")
    return folder


@pytest.mark.parametrize("case, corrupt, fragments", BVH_CASES, ids=[c[0] for c in BVH_CASES])
def test_bad_bvh_strict(good, tmp_path, case, corrupt, fragments):
    text = (good / "headlock_B.bvh").read_text()
    folder = _bad_folder(good, tmp_path, lambda p: p.write_text(corrupt(text)))
    result = run(["build", folder, "-o", tmp_path / "idx.h5", "--strict", "--quiet"])
    assert_one_error(result, *fragments)
    assert result.stdout == ""
    assert not (tmp_path / "idx.h5").exists()


def test_missing_end_effector(good, tmp_path):
    folder = _bad_folder(good, tmp_path, lambda p: write_bvh(
        p, drop_subtree(read_bvh(good / "headlock_B.bvh"), "LeftHand")))
    result = run(["build", folder, "-o", tmp_path / "idx.h5", "--strict", "--quiet"])
    assert_one_error(result, "headlock_B.bvh", "l_hand_end")


def test_mismatched_frame_times(good, tmp_path):
    folder = _bad_folder(good, tmp_path, lambda p: write_bvh(p, _frame_time(good / "headlock_B.bvh")))
    result = run(["build", folder, "-o", tmp_path / "idx.h5", "--strict", "--quiet"])
    assert_one_error(result, "headlock", "frame time")


def test_empty_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    result = run(["build", tmp_path / "empty", "-o", tmp_path / "idx.h5"])
    assert_one_error(result, str((tmp_path / "empty").resolve()), "no .bvh files")


def test_missing_folder(tmp_path):
    result = run(["build", tmp_path / "nowhere", "-o", tmp_path / "idx.h5"])
    assert_one_error(result, "nowhere", "does not exist")


def test_unpaired_files_only(tmp_path, good):
    folder = tmp_path / "loose"
    folder.mkdir()
    shutil.copy(good / "hug_A.bvh", folder / "take1.bvh")
    result = run(["build", folder, "-o", tmp_path / "idx.h5"])
    assert_one_error(result, "no pairs among 1 .bvh file (take1.bvh)")


def test_bad_manifest_line(tmp_path, good):
    folder = tmp_path / "m"
    folder.mkdir()
    (folder / "pairs.csv").write_text("name,file_a,file_b\nx,a.bvh,b.bvh\n")
    result = run(["build", folder, "-o", tmp_path / "idx.h5"])
    assert_one_error(result, "pairs.csv:2:", "file_a 'a.bvh' does not exist")


def test_bad_skeleton_map(tmp_path, good):
    bad_map = tmp_path / "map.json"
    bad_map.write_text("{not json")
    result = run(["build", good, "-o", tmp_path / "idx.h5", "--skeleton-map", bad_map, "--quiet"])
    assert_one_error(result, "map.json")


def test_bad_file_among_good_ones_is_skipped(good, tmp_path):
    folder = tmp_path / "mixed"
    shutil.copytree(good, folder)
    (folder / "broken_A.bvh").write_text(_edit_value((good / "hug_A.bvh").read_text(), 1, 2, "oops"))
    shutil.copy(good / "hug_B.bvh", folder / "broken_B.bvh")
    index = tmp_path / "idx.h5"
    result = run(["build", folder, "-o", index, "--quiet"])
    assert result.exit_code == 0
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("tangleidx: warning: ")
    assert "broken_A.bvh" in lines[0] and "'oops'" in lines[0]
    with open_index(index) as idx:
        assert sorted(c.name for c in idx.clips) == ["headlock", "hug"]
    before = index.read_bytes()
    strict = run(["build", folder, "-o", index, "--quiet", "--strict"])
    assert_one_error(strict, "broken_A.bvh", "'oops'")
    assert index.read_bytes() == before           # a failed build leaves the index as it was


def test_unpaired_file_among_good_ones(good, tmp_path):
    folder = tmp_path / "mixed"
    shutil.copytree(good, folder)
    shutil.copy(good / "hug_A.bvh", folder / "solo_A.bvh")
    result = run(["build", folder, "-o", tmp_path / "idx.h5", "--quiet"])
    assert result.exit_code == 0
    assert len(result.stderr.splitlines()) == 1 and "solo_A.bvh" in result.stderr
    assert "no partner" in result.stderr
    strict = run(["build", folder, "-o", tmp_path / "idx2.h5", "--quiet", "--strict"])
    assert_one_error(strict, "solo_A.bvh", "no partner")


# ------------------------------------------------------------------------------------------ index

def _not_hdf5(path: Path) -> None:
    path.write_text("name,frames\nhug,12\n")


def _foreign_hdf5(path: Path) -> None:
    with h5py.File(path, "w") as f:
        f.create_dataset("positions", data=np.zeros((4, 3)))
        f.attrs["creator"] = "someone else"


def _empty(path: Path) -> None:
    path.write_bytes(b"")


INDEX_CASES = [
    ("not-hdf5", _not_hdf5, "not an HDF5 file"),
    ("foreign-hdf5", _foreign_hdf5, "not a tangleidx index"),
    ("empty", _empty, "not an HDF5 file"),
]


@pytest.mark.parametrize("command", [["query", "@", "hug:0"], ["show", "@", "hug:0"], ["info", "@"]],
                         ids=["query", "show", "info"])
@pytest.mark.parametrize("case, make, fragment", INDEX_CASES, ids=[c[0] for c in INDEX_CASES])
def test_bad_index(tmp_path, command, case, make, fragment):
    path = tmp_path / "idx.h5"
    make(path)
    result = run([path if a == "@" else a for a in command])
    assert_one_error(result, str(path), fragment)
    assert result.stdout == ""


def test_missing_index(tmp_path):
    result = run(["query", tmp_path / "absent.h5", "hug:0"])
    assert_one_error(result, "absent.h5", "no such index file")


def test_truncated_index(good_index, tmp_path):
    path = tmp_path / "cut.h5"
    data = good_index.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    result = run(["query", path, "hug:0"])
    assert result.exit_code == 2
    assert len(result.stderr.splitlines()) == 1 and str(path) in result.stderr


@pytest.mark.parametrize("case, make, fragment", INDEX_CASES, ids=[c[0] for c in INDEX_CASES])
def test_verify_bad_index(tmp_path, case, make, fragment):
    path = tmp_path / "idx.h5"
    make(path)
    result = run(["verify", path])
    assert result.exit_code == 2
    assert "Traceback" not in result.stderr
    assert fragment in result.stdout + result.stderr
    assert result.stderr.count("\n") == 1


# -------------------------------------------------------------------------------------------- REF

REF_CASES = [
    ("malformed", "hug", ["REF 'hug'", "expected CLIP:FRAME, CLIP@SECONDS or A.bvh,B.bvh:FRAME"]),
    ("unknown-clip", "hugs:3", ["REF 'hugs:3'", "no clip 'hugs'", "did you mean hug", "clips: headlock, hug"]),
    ("frame-out-of-range", "hug:99", ["REF 'hug:99'", "frame 99 is out of range", f"0..{N_FRAMES - 1}"]),
    ("negative-frame", "hug:-2", ["REF 'hug:-2'", "out of range"]),
    ("non-numeric-frame", "hug:ten", ["REF 'hug:ten'", "frame 'ten' is not a whole number"]),
    ("seconds-out-of-range", "hug@30", ["REF 'hug@30'", "30 s is out of range"]),
    ("non-numeric-seconds", "hug@noon", ["REF 'hug@noon'", "not a number of seconds"]),
    ("missing-files", "nope_A.bvh,nope_B.bvh:0", ["file 'nope_A.bvh' not found"]),
]


@pytest.mark.parametrize("command", ["query", "show"])
@pytest.mark.parametrize("case, ref, fragments", REF_CASES, ids=[c[0] for c in REF_CASES])
def test_bad_ref(good_index, command, case, ref, fragments):
    result = run([command, good_index, ref])
    assert_one_error(result, *fragments)
    assert result.stdout == ""


def test_bad_ref_files(good_index, good, tmp_path):
    bad = tmp_path / "bad_A.bvh"
    bad.write_text(_edit_value((good / "hug_A.bvh").read_text(), 3, 1, "1.2.3"))
    result = run(["query", good_index, f"{bad},{good / 'hug_B.bvh'}:2"])
    assert_one_error(result, "bad_A.bvh", "'1.2.3'")
    result = run(["query", good_index, f"{good / 'hug_A.bvh'},{good / 'hug_B.bvh'}:{N_FRAMES}"])
    assert_one_error(result, f"frame {N_FRAMES} is out of range", f"0..{N_FRAMES - 1}")


def test_bad_ref_in_stdin_batch_names_the_line(good_index):
    result = run(["query", good_index, "-", "--format", "json", "--similarity", "paper"], input="hug:1\n\nhug:zz\n")
    assert result.exit_code == 2
    assert [json.loads(line)["query"] for line in result.stdout.splitlines()] == ["hug:1"] * 10
    # hug:1 (the first frames are before the embrace) is answered; the untangled-frame note comes
    # once, at the end of the batch
    error, note = result.stderr.splitlines()
    assert note.startswith("tangleidx: hug:1: the frame has no tangles")
    assert error.startswith("tangleidx: error: stdin line 3: REF 'hug:zz'")


def test_bad_option_values(good_index):
    for args in (["query", good_index, "hug:1", "-k", "-3"], ["query", good_index, "hug:1", "--min-similarity", "x"],
                 ["build", "x", "-o", "y", "--stride", "0"], ["build", "x"]):
        result = run(args)
        assert result.exit_code == 2 and "Traceback" not in result.stderr


def test_output_folder_missing_is_created(good, tmp_path):
    result = run(["build", good, "-o", tmp_path / "no" / "such" / "idx.h5", "--quiet"])
    assert result.exit_code == 0 and (tmp_path / "no" / "such" / "idx.h5").is_file()


def test_output_folder_is_a_file(good, tmp_path):
    (tmp_path / "plain").write_text("x")
    result = run(["build", good, "-o", tmp_path / "plain" / "idx.h5", "--quiet"])
    assert_one_error(result, "idx.h5", "is not a folder")


def test_output_is_not_an_index(good, tmp_path):
    """An existing file that is not an index is never overwritten."""
    target = tmp_path / "notes.h5"
    target.write_text("my notes, not an index\n")
    result = run(["build", good, "-o", target, "--quiet"])
    assert_one_error(result, str(target), "not an HDF5 file", "not overwriting it")
    assert target.read_text() == "my notes, not an index\n"
