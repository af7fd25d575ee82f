"""Several index files as one archive (tangleidx.archive and --index of query/show/info): the
merged top k equals one index holding all the clips; names when clips collide; the ways to name
the indexes; one member in memory at a time."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from clitools import one_line_error, run
from tangleidx.archive import Archive, index_paths
from tangleidx.build import build_index
from tangleidx.errors import IndexFileError, InputError, RefError
from tangleidx.index import open_index
from tangleidx.pairing import find_pairs
from tangleidx.search import search


def split_index(whole: Path, folder: Path, parts: list[list[str]], sources) -> list[Path]:
    """Indexes holding the clips of ``parts``, made by ``build`` from copies of ``whole``: the
    clips' files are unchanged, so each is re-used as is and the rest pruned."""
    folder.mkdir(parents=True, exist_ok=True)
    by_name = {s.name: s for s in sources}
    out = []
    for i, names in enumerate(parts):
        path = folder / f"part{i}.h5"
        shutil.copy(whole, path)
        report = build_index([by_name[n] for n in names], path, prune=True, progress=False, warn=lambda m: None)
        assert report.indexed == 0 and report.reused == len(names)
        out.append(path)
    return out


@pytest.fixture(scope="module")
def split(samples_dir, sample_index, tmp_path_factory):
    """(the samples' index, three indexes holding every third clip of it by name)."""
    sources = find_pairs(samples_dir)
    names = sorted(s.name for s in sources)
    # Interleaved: each member holds clips from all over the name order, so the merge must
    # interleave the members' rows to give the whole index's tie order.
    parts = [names[0::3], names[1::3], names[2::3]]
    return sample_index, split_index(sample_index, tmp_path_factory.mktemp("split"), parts, sources)


def as_tuples(hits):
    return [(h.clip, h.frame, h.similarity, h.distance) for h in hits]


@pytest.mark.parametrize("k", [1, 7, 40, 2000])
def test_merged_top_k_equals_one_index(split, k):
    whole_path, parts = split
    archive = Archive(parts)
    with open_index(whole_path) as whole:
        rows = np.linspace(0, whole.n_frames - 1, 9).astype(int)
        queries = [whole.table.take([r]) for r in rows]
        # untangled frames (ties at similarity 1, ordered by clip name then frame) are among them
        assert any(q.n_elements == 0 for q in queries) and any(q.n_elements > 0 for q in queries)
        for swap, mirror in ((False, False), (True, True)):
            merged = archive.search(queries, k=k, swap=swap, mirror=mirror)
            for q, got in zip(queries, merged):
                want = search(whole, q, k=k, swap=swap, mirror=mirror)
                # exact: the same frames in the same order with the same values (float ==)
                assert as_tuples(got) == as_tuples(want)
    assert len(archive._open) <= 1          # one member's arrays in memory at a time


def test_exclude_and_min_similarity_across_indexes(split):
    whole_path, parts = split
    archive = Archive(parts)
    q = archive.resolve("headlock:40")
    assert q.query.clip == "headlock" and archive.members[q.member].path == parts[q.member]
    got = archive.search([q], k=25, min_similarity=0.5, exclude_own_clip=True)[0]
    with open_index(whole_path) as whole:
        want = search(whole, q.query.table, k=25, min_similarity=0.5, exclude_clip="headlock")
    assert as_tuples(got) == as_tuples(want)
    assert all(h.clip != "headlock" for h in got)
    # each hit names its own file and its row there
    for h in got:
        with open_index(h.index) as member:
            assert member.clips[int(member.frame_clip[h.row])].name == h.clip
            assert int(member.frame_number[h.row]) == h.frame


def test_query_equals_resolve_and_search(split, samples_dir, monkeypatch):
    import tangleidx.archive as archive_module

    whole_path, parts = split
    pair = f"{samples_dir / 'headlock_A.bvh'},{samples_dir / 'headlock_B.bvh'}:40"   # the files of clip headlock
    refs = ["headlock:40", "nope:1", "apart:3", pair, "walk_assist:8", "headlock:41"]
    archive = Archive(parts)
    opened: list[Path] = []
    real_open = archive_module.open_index
    monkeypatch.setattr(archive_module, "open_index", lambda p: (opened.append(Path(p)), real_open(p))[1])
    answered = archive.query(refs, k=12, swap=True, exclude_own_clip=True)
    # each member read at most twice: its REFs resolved and searched, then the others' searches
    assert sorted(set(opened)) == sorted(parts) and max(opened.count(p) for p in parts) <= 2
    assert isinstance(answered[1][0], RefError) and answered[1][1] is None
    with open_index(whole_path) as whole:
        for ref, (q, hits) in zip(refs, answered):
            if ref == "nope:1":
                continue
            assert q.query.label == ref
            own = q.own[1] if q.own else None        # a pair of files: the clip with the same files
            assert own == (q.query.clip if ref != pair else "headlock")
            want = search(whole, q.query.table, k=12, swap=True, exclude_clip=own)
            assert as_tuples(hits) == as_tuples(want)
    assert len(archive._open) <= 1


def test_colliding_clip_names(split, tmp_path):
    _, parts = split
    other = tmp_path / "site2"
    other.mkdir()
    twin = shutil.copy(parts[0], other / "part0.h5")       # same stem, same clips
    archive = Archive([parts[0], parts[1], twin])
    labels = [m.label for m in archive.members]
    assert labels[0] != labels[2] and labels[0].endswith("/part0") and labels[2] == "site2/part0"
    clip = "headlock"           # tangled at frame 40: it is the only frame at similarity 1
    assert clip in [c.name for c in archive.members[0].clips]
    with pytest.raises(RefError, match="is in 2 indexes"):
        archive.resolve(f"{clip}:2")
    first = archive.resolve(f"{labels[0]}/{clip}:40")
    second = archive.resolve(f"site2/part0/{clip}:40")
    assert (first.member, second.member) == (0, 2)
    assert first.query.clip == f"{labels[0]}/{clip}"
    hits = archive.search([second], k=2)[0]
    # the frame itself, once from each copy: equal similarity 1, the first member first
    assert [(h.clip, h.frame, h.similarity) for h in hits] == [
        (f"{labels[0]}/{clip}", 40, 1.0), (f"site2/part0/{clip}", 40, 1.0)]
    # a clip in one member only keeps its name
    unique = archive.members[1].clips[0].name
    assert archive.resolve(f"{unique}:1").query.clip == unique


def test_ways_to_name_indexes(split, tmp_path):
    _, parts = split
    folder = tmp_path / "arch"
    folder.mkdir()
    for p in parts:
        shutil.copy(p, folder / p.name)
    (folder / "notes.txt").write_text("not an index")
    listing = tmp_path / "indexes.txt"      # relative paths are relative to the list's folder
    listing.write_text(f"# three parts\n\n{parts[0]}\n" + "".join(f"{os.path.relpath(p, tmp_path)}\n" for p in parts[1:]))
    assert index_paths([folder]) == sorted(folder / p.name for p in parts)
    assert [p.resolve() for p in index_paths([listing])] == parts
    with pytest.raises(IndexFileError, match="given twice"):
        index_paths([parts[0], parts[0]])
    (tmp_path / "empty").mkdir()
    with pytest.raises(IndexFileError, match=r"no index files \(\*\.h5\)"):
        index_paths([tmp_path / "empty"])
    bad = tmp_path / "bad.txt"
    bad.write_text("missing.h5\n")
    with pytest.raises(IndexFileError, match="line 1: no such index file or folder: missing.h5"):
        index_paths([bad])


def test_thresholds_must_agree(split, samples_dir, tmp_path):
    _, parts = split
    src = find_pairs(samples_dir)[:1]
    other = tmp_path / "t03.h5"
    build_index(src, other, threshold=0.3, progress=False)
    with pytest.raises(InputError, match="different thresholds"):
        Archive([parts[0], other])


def _rows(result):
    return [json.loads(line) for line in result.stdout.splitlines()]


def test_cli_query_several_indexes(split, tmp_path):
    whole, parts = split
    listing = tmp_path / "list.txt"
    listing.write_text("\n".join(str(p) for p in parts[1:]) + "\n")
    for args in (["--index", parts[0], "--index", parts[1], "--index", parts[2]],
                 ["--index", parts[0], "--index", listing]):
        for ref in ("headlock:40", "apart:5"):
            one = run(["query", whole, ref, "-k", "12", "--format", "json", "--swap"])
            many = run(["query", *args, ref, "-k", "12", "--format", "json", "--swap"])
            assert one.exit_code == many.exit_code == 0, many.stderr
            strip = lambda rows: [{k: v for k, v in r.items() if k not in ("row", "index")} for r in rows]
            assert strip(_rows(many)) == strip(_rows(one))
            assert all(Path(r["index"]) in parts for r in _rows(many))
    # a batch: every REF answered, a bad line reported, the rest still answered
    batch = run(["query", "--index", parts[0], "--index", parts[1], "--index", parts[2], "-", "-k", "3",
                 "--format", "json"], input="headlock:40\nnope:1\nhug:10\n")
    assert batch.exit_code == 2
    assert [r["query"] for r in _rows(batch)] == ["headlock:40"] * 3 + ["hug:10"] * 3
    assert "stdin line 2" in batch.stderr and "no clip 'nope'" in batch.stderr


def test_cli_show_and_info_several(split):
    whole, parts = split
    one = run(["show", whole, "piggyback:7", "--format", "json"])
    many = run(["show", "--index", parts[0], "--index", parts[1], "--index", parts[2], "piggyback:7",
                "--format", "json"])
    assert many.exit_code == 0, many.stderr
    a, b = json.loads(one.stdout), json.loads(many.stdout)
    a.pop("row"), b.pop("row")
    assert a == b
    info = run(["info", *parts, "--format", "json"])
    summary = json.loads(info.stdout)
    whole_info = json.loads(run(["info", whole, "--format", "json"]).stdout)
    assert summary["n_indexes"] == 3
    assert summary["indexed_frames"] == whole_info["indexed_frames"]
    assert summary["tangled_frames"] == whole_info["tangled_frames"]
    assert sorted(c["name"] for s in summary["indexes"] for c in s["clips"]) == [c["name"] for c in whole_info["clips"]]
    text = run(["info", "--index", parts[0], parts[1]])
    assert text.exit_code == 0 and "total           2 indexes" in text.stdout


def test_cli_usage_and_bad_member(split, tmp_path):
    _, parts = split
    usage = run(["query", "headlock:1"])
    assert usage.exit_code == 2 and "expected INDEX REF, or REF with --index INDEX" in usage.stderr
    result = run(["query", "--index", parts[0], "--index", tmp_path / "absent.h5", "headlock:1"])
    one_line_error(result, "absent.h5", "no such index file")
    result = run(["query", "--index", parts[0], "--index", parts[1], "headlock:1", "--render", tmp_path / "r"])
    one_line_error(result, "--render draws the results of one index")
