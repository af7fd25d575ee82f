"""End-to-end tests of the `tangleidx` command: build the samples once, then query, show, info, verify.

Most tests go through click's CliRunner (in-process); the ones marked "subprocess" run the
installed `tangleidx` executable for real.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tangleidx import body, format_frame
from tangleidx.index import open_index

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
CMU = SHARED / "data" / "cmu"
SAMPLE_CLIPS = {"apart", "handshake", "headlock", "headlock_b", "front_headlock", "headlock_swapped",
                "piggyback", "walk_assist", "hug"}


from clitools import run, tangleidx_executable  # noqa: E402


def json_hits(result):
    return [json.loads(line) for line in result.stdout.splitlines()]








@pytest.fixture(scope="session")
def most_tangled(sample_index) -> dict[str, int]:
    """For each clip, the frame number with the largest total |GLI| mass (a frame in the hold)."""
    with open_index(sample_index) as idx:
        total = idx.total_mass
        return {c.name: int(idx.frame_number[c.first_row + int(np.argmax(total[c.rows]))]) for c in idx.clips}


def query_json(index, ref, *extra, k=10):
    result = run(["query", index, ref, "--format", "json", "-k", k, *extra])
    assert result.exit_code == 0, result.stderr
    return json_hits(result)


# ------------------------------------------------------------------------------------------ build

def test_build_writes_all_clips(sample_index, samples_dir):
    result = run(["info", sample_index, "--format", "json"])
    assert result.exit_code == 0
    info = json.loads(result.stdout)
    assert {c["name"] for c in info["clips"]} == SAMPLE_CLIPS
    assert info["format_version"] == 2
    assert info["params"]["stride"] == 1
    assert info["params"]["threshold"] == 0.5
    assert info["indexed_frames"] == sum(c["frames"] for c in info["clips"])
    assert all(c["frames"] >= 60 for c in info["clips"])
    with open_index(sample_index) as idx:
        tangled = np.diff(idx.table.offsets) > 0
        assert info["tangled_frames"] == int(tangled.sum())
        assert info["tangled_share"] == pytest.approx(tangled.mean(), abs=1e-12)  # same ratio, float only
    by_name = {c["name"]: c for c in info["clips"]}
    assert by_name["apart"]["tangled_frames"] == 0          # two people apart never tangle
    assert by_name["piggyback"]["tangled_frames"] > 0


def test_rebuild_unchanged_keeps_index(sample_index, samples_dir, tmp_path):
    copy = tmp_path / "again.h5"
    shutil.copy(sample_index, copy)
    result = run(["build", samples_dir, "-o", copy, "--quiet"])
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""                       # --quiet: no summary
    with open_index(copy) as a, open_index(sample_index) as b:
        assert [c.name for c in a.clips] == [c.name for c in b.clips]
        assert a.table.equals(b.table)


def test_info_table(sample_index):
    result = run(["info", sample_index])
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert lines[0].split() == ["index", str(sample_index)]
    assert any(line.startswith("tangled frames") and "%" in line for line in lines)
    header = next(i for i, line in enumerate(lines) if line.startswith("clip "))
    assert {line.split()[0] for line in lines[header + 2:]} == SAMPLE_CLIPS


def test_verify_ok(sample_index):
    result = run(["verify", sample_index])
    assert result.exit_code == 0
    assert result.stdout.strip().endswith(": ok")


# ------------------------------------------------------------------------------------------ query

def test_headlock_query_finds_headlock_frames(sample_index, most_tangled):
    f = most_tangled["headlock"]
    hits = query_json(sample_index, f"headlock:{f}", k=10)
    assert [h["rank"] for h in hits] == list(range(1, 11))
    assert all(h["clip"] in {"headlock", "headlock_b"} for h in hits)
    assert (hits[0]["clip"], hits[0]["frame"], hits[0]["similarity"]) == ("headlock", f, 1.0)
    sims = [h["similarity"] for h in hits]
    assert sims == sorted(sims, reverse=True)


def test_headlock_query_finds_the_other_headlock_clip_first(sample_index, most_tangled):
    # Outside its own clip, the nearest frames are the other clip of the same hold.
    f = most_tangled["headlock"]
    hits = query_json(sample_index, f"headlock:{f}", "--exclude-clip", k=10)
    assert all(h["clip"] == "headlock_b" for h in hits)
    # Same hold, other motion (measured 0.87); the best other clip, walk_assist, is near 0.6.
    assert hits[0]["similarity"] > 0.8


def test_piggyback_query_finds_piggyback_frames(sample_index, most_tangled):
    f = most_tangled["piggyback"]
    hits = query_json(sample_index, f"piggyback:{f}", k=10)
    assert all(h["clip"] == "piggyback" for h in hits)
    assert hits[0]["frame"] == f and hits[0]["similarity"] == 1.0
    # Every other clip's best frame is less similar than the 10th piggyback frame.
    everything = query_json(sample_index, f"piggyback:{f}", "--exclude-clip", k=5)
    assert all(h["clip"] != "piggyback" for h in everything)
    assert everything[0]["similarity"] < hits[-1]["similarity"]


def _best_rank(hits, clip):
    return next((h["rank"], h["similarity"]) for h in hits if h["clip"] == clip)


def test_swap_finds_the_hold_with_roles_exchanged(sample_index, most_tangled):
    f = most_tangled["headlock"]
    with open_index(sample_index) as idx:
        n = idx.n_frames
    swapped = query_json(sample_index, f"headlock:{f}", "--swap", "--exclude-clip", k=n)
    plain = query_json(sample_index, f"headlock:{f}", "--exclude-clip", k=n)
    # With --swap the top is the same hold either way round: headlock_b as it is, and
    # headlock_swapped with the roles exchanged.
    assert all(h["clip"] in {"headlock_b", "headlock_swapped"} for h in swapped[:10])
    rank_swap, sim_swap = _best_rank(swapped, "headlock_swapped")
    rank_plain, sim_plain = _best_rank(plain, "headlock_swapped")
    assert rank_swap <= 10
    assert rank_plain > 10
    # Same hold with A and B exchanged (different bodies and timing, so not identical): close
    # under --swap, and without it no closer than unrelated clips.
    assert sim_swap > 0.8
    assert sim_swap - sim_plain > 0.5


def test_exclude_clip_and_min_similarity(sample_index, most_tangled):
    f = most_tangled["hug"]
    hits = query_json(sample_index, f"hug:{f}", "--min-similarity", "0.5", k=1000)
    assert hits and all(h["similarity"] >= 0.5 for h in hits)
    excluded = query_json(sample_index, f"hug:{f}", "--exclude-clip", k=20)
    assert len(excluded) == 20 and all(h["clip"] != "hug" for h in excluded)


def test_seconds_ref_is_nearest_frame(sample_index, most_tangled):
    f = most_tangled["hug"]
    with open_index(sample_index) as idx:
        dt = idx.clip("hug").frame_time
    by_frame = query_json(sample_index, f"hug:{f}", k=3)
    by_time = query_json(sample_index, f"hug@{(f + 0.3) * dt}", k=3)
    assert [(h["clip"], h["frame"]) for h in by_time] == [(h["clip"], h["frame"]) for h in by_frame]
    assert by_time[0]["query"] == f"hug@{(f + 0.3) * dt}"


def test_json_lines_have_the_fields(sample_index, most_tangled):
    f = most_tangled["walk_assist"]
    hits = query_json(sample_index, f"walk_assist:{f}", k=4)
    assert len(hits) == 4
    for h in hits:
        assert {"query", "rank", "clip", "frame", "time", "similarity", "distance"} <= set(h)
        assert h["query"] == f"walk_assist:{f}"
        assert isinstance(h["frame"], int) and isinstance(h["rank"], int)
        assert 0.0 <= h["similarity"] <= 1.0 and h["distance"] >= 0.0
        with open_index(sample_index) as idx:
            dt = idx.clip(h["clip"]).frame_time
        # frame * frame_time, rounded to a thousandth of a frame (5 decimals at 30 fps)
        assert h["time"] == pytest.approx(h["frame"] * dt, abs=0.5e-5)
    assert hits[0]["distance"] == 0.0


def test_tsv_output(sample_index, most_tangled):
    f = most_tangled["handshake"]
    result = run(["query", sample_index, f"handshake:{f}", "--format", "tsv", "-k", "5"])
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert lines[0] == "query\trank\tclip\tframe\ttime\tsimilarity\tdistance"
    assert len(lines) == 6
    for rank, line in enumerate(lines[1:], start=1):
        cells = line.split("\t")
        assert len(cells) == 7 and cells[0] == f"handshake:{f}" and int(cells[1]) == rank
        assert 0.0 <= float(cells[5]) <= 1.0


def test_table_output_is_aligned(sample_index, most_tangled):
    f = most_tangled["headlock"]
    result = run(["query", sample_index, f"headlock:{f}", "-k", "12"])
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert lines[0] == f"query headlock:{f}: 12 results"
    assert lines[1].split() == ["rank", "clip", "frame", "time_s", "similarity", "distance"]
    rows = lines[3:]
    assert len(rows) == 12
    # Right-aligned numeric columns end at the same offset on every line (header included).
    end = lines[1].index("similarity") + len("similarity")
    assert all(len(r) >= end and r[end - 6:end].replace(".", "").isdigit() for r in rows)
    assert len({len(r) for r in rows}) == 1


def test_stdin_batch(sample_index, most_tangled):
    refs = [f"headlock:{most_tangled['headlock']}", f"piggyback:{most_tangled['piggyback']}",
            f"hug:{most_tangled['hug']}"]
    text = f"{refs[0]}\n# a comment\n\n  {refs[1]}  \n{refs[2]}\n"
    result = run(["query", sample_index, "-", "--format", "json", "-k", "3"], input=text)
    assert result.exit_code == 0, result.stderr
    hits = json_hits(result)
    assert [h["query"] for h in hits] == [r for r in refs for _ in range(3)]
    assert [h["rank"] for h in hits] == [1, 2, 3] * 3
    assert [h["clip"] for h in hits[::3]] == ["headlock", "piggyback", "hug"]
    table = run(["query", sample_index, "-", "-k", "2"], input=text)
    assert table.stdout.count("query ") == 3


def test_stdin_batch_with_a_bad_line(sample_index, most_tangled):
    text = f"hug:{most_tangled['hug']}\nnope:3\npiggyback:{most_tangled['piggyback']}\n"
    result = run(["query", sample_index, "-", "--format", "tsv", "-k", "2"], input=text)
    assert result.exit_code == 2
    assert len(result.stdout.splitlines()) == 1 + 2 * 2      # the two good REFs are answered
    errors = result.stderr.splitlines()
    assert len(errors) == 1
    assert errors[0].startswith("tangleidx: error: stdin line 2: REF 'nope:3': no clip 'nope'")


def test_stdin_empty(sample_index):
    result = run(["query", sample_index, "-"], input="\n# nothing\n")
    assert result.exit_code == 2
    assert result.stderr.strip() == "tangleidx: error: no REF on stdin (expected one REF per line)"


def test_nothing_found_exits_1(sample_index, most_tangled):
    # Similarity 1 outside the query's own clip: no other clip holds these tangles exactly.
    f, h = most_tangled["headlock"], most_tangled["hug"]
    for fmt in ("json", "table", "tsv"):
        result = run(["query", sample_index, f"headlock:{f}", "--min-similarity", "1", "--exclude-clip", "--format", fmt])
        assert result.exit_code == 1
        assert result.stdout in ("", "query\trank\tclip\tframe\ttime\tsimilarity\tdistance\n")
        assert result.stderr.strip() == f"tangleidx: headlock:{f}: no result with similarity >= 1"
    batch = run(["query", sample_index, "-", "--min-similarity", "1", "--exclude-clip"], input=f"headlock:{f}\nhug:{h}\n")
    assert batch.exit_code == 1
    assert batch.stderr.splitlines() == [f"tangleidx: headlock:{f}: no result with similarity >= 1",
                                         f"tangleidx: hug:{h}: no result with similarity >= 1"]


def test_untangled_query_says_so(sample_index, most_tangled):
    # The hug clip's first frame is before the embrace: no path pair is tangled, so its
    # distance to every untangled frame is 0 and the top-k is simply the first untangled rows.
    result = run(["query", sample_index, "hug:0", "-k", "3", "--format", "json", "--similarity", "paper"])
    assert result.exit_code == 0
    hits = json_hits(result)
    assert [h["similarity"] for h in hits] == [1.0, 1.0, 1.0]
    assert result.stderr.strip() == ("tangleidx: hug:0: the frame has no tangles, so every untangled frame "
                                     "matches it at similarity 1 (in index order)")
    # Graded (the default): the untangled frames are ordered by the pair's relative pose, the
    # frame itself first, then its neighbours in time; no note.
    graded = run(["query", sample_index, "hug:0", "-k", "3", "--format", "json"])
    assert graded.exit_code == 0 and graded.stderr == ""
    hits = json_hits(graded)
    assert hits[0]["clip"] == "hug" and hits[0]["frame"] == 0 and hits[0]["similarity"] == 1.0
    assert [h["clip"] for h in hits] == ["hug"] * 3 and {h["frame"] for h in hits[1:]} <= {1, 2, 3}
    tangled = run(["query", sample_index, f"hug:{most_tangled['hug']}", "-k", "3"])
    assert tangled.exit_code == 0 and tangled.stderr == ""


def test_file_pair_ref_matches_its_indexed_frame(sample_index, samples_dir, most_tangled):
    f = most_tangled["piggyback"]
    ref = f"{samples_dir / 'piggyback_A.bvh'},{samples_dir / 'piggyback_B.bvh'}:{f}"
    hits = query_json(sample_index, ref, k=3)
    assert (hits[0]["clip"], hits[0]["frame"]) == ("piggyback", f)
    # Same frame, described afresh in float64 vs the index's float32 GLI values.
    assert hits[0]["similarity"] == pytest.approx(1.0, abs=1e-5)
    assert hits[0]["query"] == ref


# ------------------------------------------------------------------------------------------- show

def test_show_table_and_json(sample_index, most_tangled):
    f = most_tangled["headlock"]
    table = run(["show", sample_index, f"headlock:{f}"])
    assert table.exit_code == 0
    lines = table.stdout.splitlines()
    assert lines[0].startswith(f"headlock:{f}: clip headlock, frame {f} (")
    with open_index(sample_index) as idx:
        row = idx.row_of("headlock", f)
        expected = format_frame(idx.table.take([row]), 0)
        mass = idx.table.mass[row].astype(float)
    assert "\n".join(lines[1:]) == expected
    shown = json.loads(run(["show", sample_index, f"headlock:{f}", "--format", "json"]).stdout)
    assert shown["clip"] == "headlock" and shown["frame"] == f and shown["tangled"] is True
    assert shown["path_pairs"] and all(p["path_pair"] in body.PATH_PAIR_NAMES for p in shown["path_pairs"])
    for p in shown["path_pairs"]:
        assert p["mass"] == pytest.approx(sum(abs(e["gli"]) for e in p["elements"]), rel=1e-5)  # float32 mass
        assert all(e["type"] in ("AB", "BA", "AA", "BB") and e["twist"] in ("H", "V", "N") for e in p["elements"])
    assert shown["mass"] == pytest.approx(mass.sum(), rel=1e-6)  # float32 sum order


def test_show_untangled_frame(sample_index):
    result = run(["show", sample_index, "apart:0"])
    assert result.exit_code == 0
    assert result.stdout.splitlines()[1:] == ["(no tangles)"]
    shown = json.loads(run(["show", sample_index, "apart@0", "--format", "json"]).stdout)
    assert shown["tangled"] is False and shown["path_pairs"] == [] and shown["mass"] == 0.0


# ------------------------------------------------------------------------------------- generalities

def test_help_texts_teach_and_document_exit_codes():
    for cmd in ([], ["build"], ["query"], ["show"], ["info"], ["verify"]):
        result = run([*cmd, "--help"])
        assert result.exit_code == 0
        assert "Examples:" in result.stdout and "Exit status:" in result.stdout
        for code in ("0 ", "2 "):       # 1 only where it means something (test_rough_edges.py)
            assert f"  {code}" in result.stdout


def test_version():
    result = run(["--version"])
    assert result.exit_code == 0 and result.stdout.strip() == "tangleidx 0.1.0"


def test_usage_errors_exit_2(sample_index):
    assert run(["query", sample_index, "hug:1", "-k", "0"]).exit_code == 2
    assert run(["query", sample_index]).exit_code == 2
    assert run(["frobnicate"]).exit_code == 2
    assert run(["query", sample_index, "hug:1", "--format", "xml"]).exit_code == 2


def test_subprocess_query_and_pipeline(sample_index, most_tangled, tmp_path):
    """subprocess: the installed command, results on stdout, notes on stderr."""
    exe = tangleidx_executable()
    f = most_tangled["piggyback"]
    proc = subprocess.run([exe, "query", str(sample_index), f"piggyback:{f}", "--format", "json", "-k", "3"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    hits = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [h["clip"] for h in hits] == ["piggyback"] * 3 and proc.stderr == ""
    # A reader that stops early (head) must not make the command print a traceback.
    refs = tmp_path / "refs.txt"
    refs.write_text("".join(f"piggyback:{i}\n" for i in range(60)))
    shell = subprocess.run(f"'{exe}' query '{sample_index}' - --format json -k 200 < '{refs}' | head -n 1",
                           shell=True, capture_output=True, text=True, timeout=300)
    assert len(shell.stdout.splitlines()) == 1
    assert "Traceback" not in shell.stderr and "Error" not in shell.stderr


def test_subprocess_bad_ref(sample_index):
    """subprocess: a bad REF is one stderr line and exit 2."""
    proc = subprocess.run([tangleidx_executable(), "query", str(sample_index), "headlock:99999"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "frame 99999 is out of range" in proc.stderr


# The CMU handshake never tangles; the salsa couple (other joint names, detected) does, in its
# under-arm turns (frame 205): both branches of the test run.
REAL_PAIRS = {"cmu": ("18_02.bvh", "19_02.bvh", 76, 40, False), "cmu-salsa": ("60_02.bvh", "61_02.bvh", 526, 205, True)}


@pytest.mark.parametrize("capture", sorted(REAL_PAIRS))
def test_cmu_pair_builds_and_queries(tmp_path, capture):
    file_a, file_b, n_frames, frame, tangled = REAL_PAIRS[capture]
    folder = SHARED / "data" / capture
    if not (folder / file_a).is_file():
        pytest.skip(f"CMU pair not found at {folder}")
    clip = f"{file_a[:-4]}+{file_b[:-4]}"
    index = tmp_path / "cmu.h5"
    result = run(["build", folder, "-o", index, "--pair", file_a, file_b, "--quiet"])
    assert result.exit_code == 0, result.stderr
    assert result.stderr == ""
    info = json.loads(run(["info", index, "--format", "json"]).stdout)
    assert [(c["name"], c["frames"]) for c in info["clips"]] == [(clip, n_frames)]
    hits = query_json(index, f"{clip}:{frame}", k=5)
    assert len(hits) == 5 and all(h["clip"] == clip for h in hits)
    # The frame itself is at similarity 1. Under the paper's measure, when the frame is
    # untangled so is every other untangled frame, and ties come in row order; the graded
    # measure (default) orders them by the pair's relative pose: the frame, then frames near
    # it in time (within 3 frames: the handshake moves slowly at 30 fps).
    assert hits[0]["similarity"] == 1.0
    assert bool(info["clips"][0]["tangled_frames"]) == tangled      # which branch runs
    if not info["clips"][0]["tangled_frames"]:
        paper = query_json(index, f"{clip}:{frame}", "--similarity", "paper", k=5)
        assert [h["frame"] for h in paper] == [0, 1, 2, 3, 4]
        assert hits[0]["frame"] == frame and all(abs(h["frame"] - frame) <= 3 for h in hits)
    else:
        assert any(h["frame"] == frame for h in hits if h["similarity"] == 1.0)
        # The salsa's frame 205 (in the turn): only itself matches exactly; its neighbours
        # in the same turn come next (measured 208, 206, 209, 210 at s 0.80-0.85).
        assert [h["frame"] for h in hits if h["similarity"] == 1.0] == [frame]
        assert all(abs(h["frame"] - frame) <= 10 and h["similarity"] > 0.5 for h in hits[1:])
    assert run(["show", index, f"{clip}@1.0"]).exit_code == 0
    assert run(["verify", index]).exit_code == 0


def test_subprocess_command_skips_numbas_blas_probe_and_keeps_scipy_usable():
    """subprocess (a fresh interpreter, as the command runs): numba's array-math module is
    loaded without scipy.linalg, the kernels then give the same tables as in this process,
    and scipy.linalg is importable afterwards."""
    pytest.importorskip("scipy.linalg")
    import tangleidx

    code = (
        "import sys\n"
        "from tangleidx_cli.main import _load_numba_without_blas_probe\n"
        "_load_numba_without_blas_probe()\n"
        "assert 'scipy.linalg' not in sys.modules\n"
        "import numba.np.arraymath as am\n"
        "import numpy as np, tangleidx\n"
        "pos = np.random.default_rng(7).normal(size=(2, 16, 22, 3))\n"
        "t = tangleidx.describe(pos[0], pos[1])\n"
        "import scipy.linalg\n"
        "print(am._HAVE_BLAS, float(scipy.linalg.det(np.eye(2))))\n"
        "print(' '.join(repr(float(g)) for g in t.gli))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    first, glis = proc.stdout.splitlines()
    assert first == "False 1.0"
    pos = np.random.default_rng(7).normal(size=(2, 16, 22, 3))
    expected = tangleidx.describe(pos[0], pos[1]).gli
    assert len(expected) > 0
    # Same compiled kernels, same inputs: bit-identical, so no tolerance.
    assert [float(g) for g in glis.split()] == [float(g) for g in expected]


def test_executable_entry_point_freezes_gc_at_the_end_and_main_does_not(sample_index):
    """The installed `tangleidx` runs `run`, which leaves every object frozen when the command
    ends (so the interpreter's final collection skips them), exits with the command's status
    and still runs exit handlers; the in-process `main` that tests and CliRunner call leaves the
    collector alone (freezing there would keep each run's garbage alive for good)."""
    import gc
    import tomllib

    from click.testing import CliRunner

    from tangleidx_cli.main import main

    scripts = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["tangleidx"] == "tangleidx_cli.main:run"
    code = (
        "import atexit, gc, sys\n"
        "from tangleidx_cli.main import run\n"
        "atexit.register(lambda: print('frozen', gc.get_freeze_count(), flush=True))\n"
        f"run(['info', {str(sample_index)!r}])\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "headlock" in proc.stdout                      # the command itself ran
    frozen = int(proc.stdout.split("frozen")[-1])
    assert frozen > 10_000                                # numpy, h5py, click and numba's objects at least
    bad = subprocess.run([sys.executable, "-c", code.replace(str(sample_index), str(sample_index) + ".missing")],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "frozen" in bad.stdout  # failures freeze too, and keep their status
    before = gc.get_freeze_count()
    assert CliRunner().invoke(main, ["info", str(sample_index)]).exit_code == 0
    assert gc.get_freeze_count() == before
