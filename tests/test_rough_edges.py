"""The rough edges a new user hits (issue 20): each one a message, an exit status or a count that
was wrong, held here by a test that failed before the fix.

Uses the session's index of sample_bvh/ (conftest.sample_index); nothing here is slow.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from clitools import one_line_error, run


def _hits(result) -> list[dict]:
    return [json.loads(line) for line in result.stdout.splitlines()]


# ---------------------------------------------------------------------------------- query options

def test_exclude_clip_with_a_file_pair_ref_excludes_the_clip_of_those_files(sample_index, samples_dir, tmp_path):
    # The files of clip 'headlock', given as a pair REF: its frame 40 is the indexed headlock:40,
    # so without --exclude-clip the best hit is headlock itself; with it, no headlock frame is left.
    ref = f"{samples_dir / 'headlock_A.bvh'},{samples_dir / 'headlock_B.bvh'}:40"
    plain = _hits(run(["query", sample_index, ref, "-k", "5", "--format", "json"]))
    assert plain[0]["clip"] == "headlock"
    excluded = run(["query", sample_index, ref, "-k", "5", "--format", "json", "--exclude-clip"])
    assert excluded.exit_code == 0
    hits = _hits(excluded)
    assert len(hits) == 5 and all(h["clip"] != "headlock" for h in hits)
    # The same bytes under other names (a copy elsewhere) are still that clip: content, not path.
    a, b = tmp_path / "x_A.bvh", tmp_path / "x_B.bvh"
    shutil.copyfile(samples_dir / "headlock_A.bvh", a)
    shutil.copyfile(samples_dir / "headlock_B.bvh", b)
    copied = _hits(run(["query", sample_index, f"{a},{b}:40", "-k", "5", "--format", "json", "--exclude-clip"]))
    assert [(h["clip"], h["frame"]) for h in copied] == [(h["clip"], h["frame"]) for h in hits]
    # Files that are no indexed clip's (one newline added at the end) exclude nothing.
    b.write_bytes(b.read_bytes() + b"\n")
    other = _hits(run(["query", sample_index, f"{a},{b}:40", "-k", "1", "--format", "json", "--exclude-clip"]))
    assert other[0]["clip"] == "headlock"


@pytest.mark.parametrize("value", ["2", "-0.1", "1.5"])
def test_min_similarity_outside_0_1_is_refused(sample_index, value):
    result = run(["query", sample_index, "hug:40", "--min-similarity", value])
    assert result.exit_code == 2
    assert "--min-similarity" in result.stderr and "0<=x<=1" in result.stderr


def test_stdin_batch_of_untangled_refs_prints_one_summary_note(sample_index):
    refs = [f"apart:{f}" for f in range(0, 21)]         # 'apart' has no tangle in any frame
    # The note is the paper measure's (its untangled frames all tie at 1); the graded measure
    # orders them by pose and says nothing.
    result = run(["query", sample_index, "-", "-k", "1", "--format", "tsv", "--similarity", "paper"],
                 input="\n".join(refs) + "\n")
    assert result.exit_code == 0
    notes = result.stderr.strip().splitlines()
    assert len(notes) == 1, notes
    assert notes[0].startswith("tangleidx: 21 REFs have no tangles (apart:0, apart:1, apart:2 and 18 more)")
    assert len(result.stdout.splitlines()) == 1 + 21     # the header, then one row per REF: all answered
    graded = run(["query", sample_index, "-", "-k", "1", "--format", "tsv"], input="\n".join(refs) + "\n")
    assert graded.exit_code == 0 and graded.stderr == "" and len(graded.stdout.splitlines()) == 1 + 21


# ---------------------------------------------------------------------------------------- hints

def test_a_lone_A_file_names_its_missing_partner(samples_dir, tmp_path):
    folder = tmp_path / "cmu"
    folder.mkdir()
    shutil.copyfile(samples_dir / "hug_A.bvh", folder / "shake_A.bvh")
    result = run(["build", folder, "-o", tmp_path / "x.h5"])
    one_line_error(result, "no pairs among 1 .bvh file:", "shake_A.bvh has no partner (shake_B.bvh is missing)")
    assert "<name>_A" not in result.stderr


def test_a_lone_file_beside_pairs_is_warned_with_its_missing_partner(samples_dir, tmp_path):
    folder = tmp_path / "cap"
    folder.mkdir()
    for name in ("hug_A.bvh", "hug_B.bvh"):
        shutil.copyfile(samples_dir / name, folder / name)
    shutil.copyfile(samples_dir / "apart_B.bvh", folder / "shake_b.bvh")
    result = run(["build", folder, "-o", tmp_path / "x.h5", "-q"])
    assert result.exit_code == 0
    assert result.stderr.strip() == (f"tangleidx: warning: {folder / 'shake_b.bvh'}: no partner file "
                                     "(shake_a.bvh is missing); skipped")


def test_a_single_file_ref_hints_at_the_pair_form(sample_index):
    result = run(["query", sample_index, "cmu/shake_A.bvh:3"])
    one_line_error(result, "REF 'cmu/shake_A.bvh:3'", "A.bvh,B.bvh:FRAME", "cmu/shake_A.bvh,cmu/shake_B.bvh:3")
    result = run(["show", sample_index, "take_B.BVH@1.5"])
    one_line_error(result, "A.bvh,B.bvh:FRAME", "take_A.BVH,take_B.BVH@1.5")


def test_timeline_offers_did_you_mean_like_query(sample_index, tmp_path):
    pytest.importorskip("matplotlib")
    timeline = one_line_error(run(["timeline", sample_index, "hugg", "-o", tmp_path / "t.png"]))
    query = one_line_error(run(["query", sample_index, "hugg:3"]))
    assert "did you mean hug?" in timeline and "did you mean hug?" in query
    # the same list of clips after the hint, from the same place
    assert timeline.split("did you mean")[1] == query.split("did you mean")[1]


# ---------------------------------------------------------------------------------- exit codes

# The codes each command can end with. 141 where it prints on stdout (render and timeline write
# a file and name it on stderr); 1 where "ran but found nothing" has a meaning.
EXITS = {"build": {0, 2, 130, 141}, "query": {0, 1, 2, 130, 141}, "show": {0, 2, 130, 141},
         "info": {0, 2, 130, 141}, "verify": {0, 2, 130, 141}, "render": {0, 2, 130},
         "timeline": {0, 2, 130}, "graph": {0, 1, 2, 130, 141}, "synth": {0, 2, 130, 141},
         "export": {0, 2, 130}}


def _exit_block(args) -> dict[int, str]:
    """code -> meaning (continuation lines joined) of the 'Exit status:' block of a --help."""
    text = run([*args, "--help"]).stdout
    assert "Exit status:" in text, args
    block: dict[int, str] = {}
    code = None
    for line in text.split("Exit status:", 1)[1].splitlines():
        words = line.split()
        if not words:
            continue
        if words[0].isdigit():
            code = int(words[0])
            block[code] = " ".join(words[1:])
        elif code is not None:
            block[code] += " " + " ".join(words)
    return block


def test_every_command_documents_its_own_exit_codes():
    from tangleidx_cli.main import main

    query_wording = _exit_block(["query"])[1]
    blocks = {}
    for name in main.commands:
        block = blocks[name] = _exit_block([name])
        assert {0, 2, 130} <= set(block), name
        if name in EXITS:
            assert set(block) == EXITS[name], name
        if name != "query":      # query's wording is query's
            assert query_wording not in block.values() and "REF had no result" not in block.get(1, ""), name
    assert "--min-similarity" in query_wording
    assert "143" in blocks["build"][130] and "INDEX is as it was" in blocks["build"][130]
    # Not one block for all: the commands that differ in what they do say it differently.
    assert len({tuple(sorted(b.items())) for b in blocks.values()}) >= len(blocks) - 1  # render = timeline


# --------------------------------------------------------------------------------------- build

def _two_clips(samples_dir, folder):
    folder.mkdir()
    for name in ("handshake_A.bvh", "handshake_B.bvh", "hug_A.bvh", "hug_B.bvh"):
        shutil.copyfile(samples_dir / name, folder / name)
    return folder


def test_build_says_what_it_keeps_and_when_it_indexes_again(samples_dir, tmp_path):
    folder = _two_clips(samples_dir, tmp_path / "cap")
    index = tmp_path / "x.h5"
    first = run(["build", folder, "-o", index])
    assert first.exit_code == 0 and first.stderr == ""          # a new index: nothing kept, nothing redone
    same = run(["build", folder, "-o", index])
    assert same.stderr == ""           # the defaults kept: nothing to say
    strided = run(["build", folder, "-o", index, "--stride", "3"])
    assert strided.stderr.splitlines() == [
        f"tangleidx: {index}: stride 1 -> 3: the 2 clips of the existing index are indexed again"]
    assert "2 indexed" in strided.stdout
    kept = run(["build", folder, "-o", index])
    assert kept.stderr.splitlines() == [f"tangleidx: {index}: keeping the existing index's stride 3 (not given)"]
    assert "2 reused" in kept.stdout
    both = run(["build", folder, "-o", index, "--threshold", "0.4"])
    assert both.stderr.splitlines() == [
        f"tangleidx: {index}: keeping the existing index's stride 3 (not given)",
        f"tangleidx: {index}: threshold 0.5 -> 0.4: the 2 clips of the existing index are indexed again"]
    quiet = run(["build", folder, "-o", index, "--stride", "1", "-q"])
    assert quiet.exit_code == 0 and quiet.stderr == "" and quiet.stdout == ""


def test_build_params_and_build_index_report_through_notice(samples_dir, tmp_path):
    from tangleidx.build import build_index, build_params
    from tangleidx.pairing import find_pairs

    sources = find_pairs(_two_clips(samples_dir, tmp_path / "cap"))
    index = tmp_path / "x.h5"
    build_index(sources, index, stride=2, threshold=0.5)
    said: list[str] = []
    assert build_params(index, threshold=0.5, notice=said.append) == (2, 0.5)
    assert said == [f"{index}: keeping the existing index's stride 2 (not given)"]
    said.clear()
    report = build_index(sources, index, stride=2, threshold=0.6, notice=said.append)
    assert said == [f"{index}: threshold 0.5 -> 0.6: the 2 clips of the existing index are indexed again"]
    assert report.indexed == 2 and report.warnings == []     # a notice is not a warning


# --------------------------------------------------------------------------------------- graph

CMU = Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu"


@pytest.fixture(scope="module")
def cmu_index(tmp_path_factory) -> Path:
    """The real CMU handshake (76 frames, never tangled) indexed in a temporary folder."""
    if not (CMU / "18_02.bvh").is_file():
        pytest.skip(f"the CMU capture is not at {CMU} (see /work/shared/README.md)")
    path = tmp_path_factory.mktemp("cmu") / "cmu.h5"
    result = run(["build", CMU, "-o", path, "--pair", "18_02.bvh", "19_02.bvh", "-q"])
    assert result.exit_code == 0, result.stderr
    return path


def test_graph_on_the_cmu_capture_prints_its_statistics_and_only_useful_hints(cmu_index, tmp_path):
    out = tmp_path / "g.json"
    result = run(["graph", cmu_index, "-o", out, "--min-similarity", "0"])
    assert result.exit_code == 1                 # ran, found nothing (not bad input)
    assert not out.exists()
    # 76 frames, one clip: every window pair passes the similarity (nothing is tangled), and the
    # pose distance of the one-way handshake has no local minimum away from the diagonal.
    assert result.stdout.splitlines()[1].startswith("library         1 clip, 76 frames (76 indexed), 1 skeleton group")
    assert "-> local minima 0 -> pose distance 0" in result.stdout
    counts = result.stdout.split("window pairs")[1].split()       # 2862 -> mass bound 2862 -> ...
    grid, bound = int(counts[0]), int(counts[4])
    assert grid == bound > 0
    line = result.stderr.strip()
    assert len(line.splitlines()) == 1 and line.startswith(f"tangleidx: {cmu_index}: no transition makes a cycle")
    hint = line.split("try:")[1]
    assert "--min-similarity" not in hint and "--max-pose-distance" not in hint   # at 0 / no minimum to admit
    assert "shorten --blend (now 0.3 s)" in hint and "lower --min-clip-gap (now 15)" in hint
    js = run(["graph", cmu_index, "-o", out, "--min-similarity", "0", "--format", "json"])
    assert js.exit_code == 1
    rec = json.loads(js.stdout)
    assert rec["graph"] is None and rec["candidates"]["grid"] == grid and "component" not in rec


def test_no_graph_hint_names_only_what_can_move():
    from tangleidx.graph import GraphParams, _no_graph_message

    base = dict(clip_pairs=1, clip_pairs_pruned=0, window_pairs=0, exact_pairs=0)
    # similarity ruled some out, pose distance ruled the rest: both can move
    msg = _no_graph_message(GraphParams(), dict(base, grid=100, bound=50, minima=4, pose=0, exact=0), 0, True)
    assert msg.endswith("try: lower --min-similarity (now 0.8), raise --max-pose-distance (now 0.06)")
    # at S = 0 similarity never rules anything out: no hint at it
    msg = _no_graph_message(GraphParams(min_similarity=0), dict(base, grid=100, bound=100, minima=4, pose=0, exact=0),
                            0, True)
    assert "min-similarity" not in msg and msg.endswith("try: raise --max-pose-distance (now 0.06)")
    # no local minimum, gap 1, a one-frame window: nothing left to move
    msg = _no_graph_message(GraphParams(min_clip_gap=1), dict(base, grid=100, bound=100, minima=0, pose=0, exact=0),
                            0, False)
    assert "try:" not in msg


# ------------------------------------------------------------------------------ numbers and words

def test_one_clip_is_one_clip(samples_dir, tmp_path):
    folder = tmp_path / "one"
    folder.mkdir()
    for name in ("hug_A.bvh", "hug_B.bvh"):
        shutil.copyfile(samples_dir / name, folder / name)
    result = run(["build", folder, "-o", tmp_path / "one.h5"])
    assert result.exit_code == 0
    assert result.stdout.startswith(f"{tmp_path / 'one.h5'}: 1 clip, 80 frames (1 indexed; 80 frames described in ")
    again = run(["build", folder, "-o", tmp_path / "one.h5"])
    assert "1 clip, 80 frames (0 indexed, 1 reused; 0 frames described" in again.stdout


def test_json_and_tsv_times_are_rounded_to_the_frame_times_precision(sample_index):
    # Frame Time 0.0333333333 in the files: frame 60 is at 1.999999998 s unrounded.
    hits = _hits(run(["query", sample_index, "headlock:60", "-k", "40", "--format", "json"]))
    assert hits[0]["frame"] == 60 and hits[0]["time"] == 2.0
    for h in hits:      # a thousandth of a frame at 30 fps: 5 decimals, and the frames stay apart
        assert h["time"] == round(h["frame"] * 0.0333333333, 5)
    assert len({h["time"] for h in hits if h["clip"] == "headlock"}) == len([h for h in hits if h["clip"] == "headlock"])
    tsv = run(["query", sample_index, "headlock:60", "-k", "1", "--format", "tsv"]).stdout.splitlines()
    assert tsv[1].split("\t")[4] == "2.0"
    shown = json.loads(run(["show", sample_index, "headlock:31", "--format", "json"]).stdout)
    assert shown["time"] == 1.03333


def test_info_duration_is_synths_definition(sample_index, sample_graph, tmp_path):
    # One definition: a clip of N frames lasts N * frame_time (synth --seconds 2 makes 60 frames).
    _, graph_path, _ = sample_graph
    made = run(["synth", sample_index, graph_path, "--seconds", "2", "-o", tmp_path / "out"])
    assert made.exit_code == 0 and "60 frames (2.00 s)" in made.stdout
    run(["build", tmp_path / "out", "-o", tmp_path / "out.h5", "-q"])
    info = json.loads(run(["info", tmp_path / "out.h5", "--format", "json"]).stdout)
    (clip,) = info["clips"]
    assert clip["frames"] == 60
    assert clip["duration"] == pytest.approx(2.0, abs=1e-6)      # 60 * the file's 0.0333333 s (rounded in the file)
    samples = json.loads(run(["info", sample_index, "--format", "json"]).stdout)
    for c in samples["clips"]:
        assert c["duration"] == pytest.approx(c["frames"] * c["frame_time"], rel=1e-12)


def test_moved_source_files_get_one_wording_everywhere(samples_dir, tmp_path):
    folder = tmp_path / "cap"
    folder.mkdir()
    for name in ("headlock_A.bvh", "headlock_B.bvh", "headlock_b_A.bvh", "headlock_b_B.bvh"):
        shutil.copyfile(samples_dir / name, folder / name)
    index, graph = tmp_path / "x.h5", tmp_path / "g.json"
    assert run(["build", folder, "-o", index, "-q"]).exit_code == 0
    assert run(["graph", index, "-o", graph]).exit_code == 0       # the two headlocks join (MOTION_GRAPH.md)
    folder.rename(tmp_path / "elsewhere")
    commands = [["graph", index, "-o", tmp_path / "g2.json"],
                ["synth", index, graph, "--seconds", "1", "-o", tmp_path / "out"]]
    try:
        import matplotlib  # noqa: F401
        commands.append(["render", index, "headlock:40", "-o", tmp_path / "r.png"])
    except ImportError:
        pass
    reasons = set()
    for args in commands:
        line = one_line_error(run(args), str(folder / "headlock"), "clip 'headlock'")
        reasons.add(line.split("clip 'headlock'", 1)[1])
    assert reasons == {" is missing: file not found (moved or deleted since the index was built?); "
                       "rebuild the index where the files are now"}


def test_the_missing_viz_hint_gives_the_checkout_form_too(sample_index, tmp_path, monkeypatch):
    import sys

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    assert "pip install -e '.[viz]'" in readme and "pip install 'tangleidx[viz]'" in readme
    monkeypatch.setitem(sys.modules, "matplotlib", None)     # `import matplotlib` now fails
    line = one_line_error(run(["render", sample_index, "hug:40", "-o", tmp_path / "x.png"]))
    assert "in a checkout pip install -e '.[viz]'" in line and "pip install 'tangleidx[viz]'" in line
