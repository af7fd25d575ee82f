"""Tests of tangleidx.pairing: manifests, the suffix convention, explicit pairs, and their errors."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

from tangleidx.errors import PairingError
from tangleidx.pairing import common_stem, find_pairs


def touch(root: Path, *names: str) -> None:
    for name in names:
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("not parsed by pairing\n")


def as_tuples(clips, root: Path):
    return [(c.name, Path(c.file_a).relative_to(root.resolve()).as_posix(),
             Path(c.file_b).relative_to(root.resolve()).as_posix()) for c in clips]


def test_suffix_convention_all_families_and_subfolders(tmp_path):
    touch(tmp_path, "hug_A.bvh", "hug_B.bvh", "walk_a.bvh", "walk_b.bvh", "fight_1.bvh", "fight_2.bvh",
          "day2/lift_A.bvh", "day2/lift_B.bvh", "day2/deep/hold_1.BVH", "day2/deep/hold_2.BVH",
          "mixed_A.bvh", "mixed_b.bvh")
    clips = find_pairs(tmp_path, warn=pytest.fail)
    assert as_tuples(clips, tmp_path) == [
        ("day2/deep/hold", "day2/deep/hold_1.BVH", "day2/deep/hold_2.BVH"),
        ("day2/lift", "day2/lift_A.bvh", "day2/lift_B.bvh"),
        ("fight", "fight_1.bvh", "fight_2.bvh"),
        ("hug", "hug_A.bvh", "hug_B.bvh"),
        ("mixed", "mixed_A.bvh", "mixed_b.bvh"),
        ("walk", "walk_a.bvh", "walk_b.bvh"),
    ]
    assert all(Path(c.file_a).is_absolute() and Path(c.file_b).is_absolute() for c in clips)


def test_file_without_partner_is_warned_and_skipped(tmp_path):
    touch(tmp_path, "hug_A.bvh", "hug_B.bvh", "lonely_A.bvh", "solo.bvh", "letter_A.bvh", "letter_2.bvh")
    warnings: list[str] = []
    clips = find_pairs(tmp_path, warn=warnings.append)
    assert [c.name for c in clips] == ["hug"]
    # A letter role does not pair with a digit role.
    assert sorted(Path(w.split(":")[0]).name for w in warnings) == [
        "letter_2.bvh", "letter_A.bvh", "lonely_A.bvh", "solo.bvh"]
    assert all("\n" not in w and "no partner" in w for w in warnings)


def test_hidden_entries_are_ignored(tmp_path):
    touch(tmp_path, "hug_A.bvh", "hug_B.bvh", ".staging/hug_A.bvh", ".staging/hug_B.bvh", ".x_A.bvh")
    assert [c.name for c in find_pairs(tmp_path, warn=pytest.fail)] == ["hug"]


def test_manifest_claims_files_and_order(tmp_path):
    touch(tmp_path, "one.bvh", "two.bvh", "hug_A.bvh", "hug_B.bvh", "sub/x.bvh", "sub/y.bvh",
          "zz_A.bvh", "zz_B.bvh", "cmu/18_02.bvh", "cmu/19_02.bvh")
    (tmp_path / "pairs.csv").write_text(
        "name,file_a,file_b\n# a comment row\n\nduo,one.bvh,two.bvh\nembrace, hug_A.bvh , hug_B.bvh\n")
    (tmp_path / "sub" / "pairs.csv").write_text("file_b,notes,name,file_a\ny.bvh,anything,pair,x.bvh\n")
    clips = find_pairs(tmp_path, explicit_pairs=[("cmu/18_02.bvh", "cmu/19_02.bvh")], warn=pytest.fail)
    assert as_tuples(clips, tmp_path) == [
        ("duo", "one.bvh", "two.bvh"),
        ("embrace", "hug_A.bvh", "hug_B.bvh"),   # the manifest names it; no second 'hug' clip
        ("sub/pair", "sub/x.bvh", "sub/y.bvh"),
        ("zz", "zz_A.bvh", "zz_B.bvh"),
        ("18_02+19_02", "cmu/18_02.bvh", "cmu/19_02.bvh"),
    ]


@pytest.mark.parametrize("text, fragment, line", [
    ("name,file_a\nx,a.bvh\n", "missing file_b", 1),
    ("name,file_a,file_b\nx,a.bvh\n", "expected 3 cells", 2),
    ("name,file_a,file_b\nx,a.bvh,b.bvh\n,a.bvh,b.bvh\n", "empty name", 3),
    ("name,file_a,file_b\nx,a.bvh,gone.bvh\n", "file_b 'gone.bvh' does not exist", 2),
    ("name,file_a,file_b\nx,a.bvh,b.bvh\nx,c.bvh,d.bvh\n", "duplicate clip name 'x'", 3),
    ("name,file_a,file_b\nx,a.bvh,b.bvh\ny,b.bvh,c.bvh\n", "is in two pairs: 'x' and 'y'", 3),
    ("name,file_a,file_b\nx,a.bvh,a.bvh\n", "same file twice", 2),
])
def test_manifest_errors_name_the_line(tmp_path, text, fragment, line):
    touch(tmp_path, "a.bvh", "b.bvh", "c.bvh", "d.bvh")
    (tmp_path / "pairs.csv").write_text(text)
    with pytest.raises(PairingError) as info:
        find_pairs(tmp_path, warn=lambda m: None)
    message = str(info.value)
    assert fragment in message
    assert f"pairs.csv:{line}:" in message
    assert "\n" not in message


def test_empty_manifest(tmp_path):
    (tmp_path / "pairs.csv").write_text("\n\n")
    with pytest.raises(PairingError, match="empty manifest"):
        find_pairs(tmp_path)


def test_explicit_pair_lookup_capture_dir_then_cwd(tmp_path, monkeypatch):
    touch(tmp_path, "cap/18_02.bvh", "cap/19_02.bvh", "elsewhere/fight_left.bvh", "elsewhere/fight_right.bvh")
    monkeypatch.chdir(tmp_path / "elsewhere")
    clips = find_pairs(tmp_path / "cap", explicit_pairs=[("18_02.bvh", "19_02.bvh"),
                                                         ("fight_left.bvh", "fight_right.bvh")])
    assert [(c.name, Path(c.file_a).name) for c in clips] == [("18_02+19_02", "18_02.bvh"),
                                                             ("fight", "fight_left.bvh")]
    assert Path(clips[1].file_a).parent == (tmp_path / "elsewhere").resolve()
    with pytest.raises(PairingError, match="--pair file not found"):
        find_pairs(tmp_path / "cap", explicit_pairs=[("18_02.bvh", "nope.bvh")])


def test_explicit_pair_conflicts(tmp_path):
    touch(tmp_path, "hug_A.bvh", "hug_B.bvh", "other.bvh")
    # Explicit pairs claim their files before the suffix convention runs: hug_B is left alone.
    warnings: list[str] = []
    clips = find_pairs(tmp_path, explicit_pairs=[("hug_A.bvh", "other.bvh")], warn=warnings.append)
    assert [c.name for c in clips] == ["hug_A+other"]
    assert len(warnings) == 1 and "hug_B.bvh" in warnings[0]
    with pytest.raises(PairingError, match="two pairs"):
        find_pairs(tmp_path, explicit_pairs=[("hug_A.bvh", "other.bvh"), ("hug_A.bvh", "hug_B.bvh")])
    with pytest.raises(PairingError, match="exactly two files"):
        find_pairs(tmp_path, explicit_pairs=[("hug_A.bvh",)])


def test_duplicate_names_between_families(tmp_path):
    touch(tmp_path, "hug_A.bvh", "hug_B.bvh", "hug_1.bvh", "hug_2.bvh")
    with pytest.raises(PairingError, match="duplicate clip name 'hug'"):
        find_pairs(tmp_path)


@pytest.mark.skipif(os.path.normcase("A") == os.path.normcase("a"), reason="needs a case-sensitive file system")
def test_ambiguous_roles(tmp_path):
    touch(tmp_path, "hug_A.bvh", "hug_a.bvh", "hug_B.bvh")
    with pytest.raises(PairingError, match="ambiguous pair 'hug'"):
        find_pairs(tmp_path)


def test_folder_errors(tmp_path):
    with pytest.raises(PairingError, match="does not exist"):
        find_pairs(tmp_path / "missing")
    touch(tmp_path, "file.txt")
    with pytest.raises(PairingError, match="not a folder"):
        find_pairs(tmp_path / "file.txt")
    with pytest.raises(PairingError, match="no .bvh files") as info:
        find_pairs(tmp_path)
    assert str(info.value).startswith(str(tmp_path.resolve()))
    touch(tmp_path, "a.bvh", "b.bvh", "c.bvh", "d.bvh", "e_A.bvh")
    warnings: list[str] = []
    with pytest.raises(PairingError, match=r"no pairs among 5 \.bvh files \(a\.bvh, b\.bvh, c\.bvh and 2 more\)"):
        find_pairs(tmp_path, warn=warnings.append)
    assert warnings == []   # the error alone says it: one line


@pytest.mark.parametrize("a, b, name", [
    ("hug_A", "hug_B", "hug"),
    ("fight_left", "fight_right", "fight"),
    ("18_02", "19_02", "18_02+19_02"),
    ("walk01_a", "walk02_b", "walk01_a+walk02_b"),
    ("hug", "hug_2", "hug"),
    ("hugA", "hugB", "hugA+hugB"),
    ("take", "take", "take"),
    ("x-y.one", "x-y.two", "x-y"),
])
def test_common_stem_examples(a, b, name):
    assert common_stem(f"/d/{a}.bvh", f"/e/{b}.bvh") == name


word = st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789", min_size=1, max_size=8)


@given(base=st.lists(word, min_size=1, max_size=3).map("_".join), ra=word, rb=word)
def test_common_stem_property(base, ra, rb):
    """Two stems '<base>_<x>' and '<base>_<y>' with different first letters name the clip '<base>'."""
    name = common_stem(f"{base}_{ra}.bvh", f"{base}_{rb}.bvh")
    if ra[0] != rb[0]:
        assert name == base
    # Never empty, and always either a word-aligned prefix of both stems or the two stems joined.
    assert name
    a, b = f"{base}_{ra}", f"{base}_{rb}"
    assert name in (a, f"{a}+{b}") or (a.startswith(name) and b.startswith(name) and a[len(name)] == "_")
