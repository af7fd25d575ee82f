"""Synthesis by walking a motion graph (tangleidx.synth, `tangleidx synth`): the walk, the
BVH output (round trip, the bvh package, the source hierarchy, same bytes per seed),
and the topology of the result re-indexed by `tangleidx build` along every blend window."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clitools import one_line_error, run
from tangleidx import synth as Y
from tangleidx.bvh_io import read_bvh
from tangleidx.distance import similarities
from tangleidx.graph import hierarchy_key
from tangleidx.index import open_index
from tangleidx.kinematics import forward_kinematics

SEEDS = (0, 1, 2)
SECONDS = 8.0


@pytest.fixture(scope="session")
def synth_runs(sample_index, sample_graph, tmp_path_factory):
    """For each seed in SEEDS: (output folder, walk record, index of the output)."""
    _, graph_path, _ = sample_graph
    out = {}
    for seed in SEEDS:
        folder = tmp_path_factory.mktemp(f"synth{seed}")
        result = run(["synth", sample_index, graph_path, "--seconds", SECONDS, "--seed", seed, "-o", folder])
        assert result.exit_code == 0, result.stderr
        built = run(["build", folder, "-o", folder.parent / f"{folder.name}.h5", "-q"])
        assert built.exit_code == 0, built.stderr
        walk = json.loads((folder / "synth.walk.json").read_text())
        out[seed] = (folder, walk, open_index(folder.parent / f"{folder.name}.h5").load())
    return out


@pytest.mark.parametrize("n", [1, 2, 5, 9])
def test_blend_weights(n):
    w = Y.blend_weights(n)
    assert (np.diff(w) > 0).all() and (w > 0).all() and (w < 1).all()
    assert np.allclose(w + w[::-1], 1.0, atol=1e-15)       # symmetric ramp, to an ulp


# ------------------------------------------------------------------------------ the walk

@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 400))
def test_walk_follows_edges(sample_graph, seed, n):
    g, _, _ = sample_graph
    walk, taken = Y.walk_graph(g, n, seed)
    assert len(taken) == len(walk) - 1
    for e, a, b in zip(taken, walk, walk[1:]):
        assert e["source"] == a and e["target"] == b
    frames = [g.nodes[v]["frames"] for v in walk]
    assert sum(frames) >= n > sum(frames[:-1])
    assert Y.walk_graph(g, n, seed) == (walk, taken)


# ------------------------------------------------------------------------------ files

def test_same_seed_same_bytes_other_seed_other_bytes(sample_index, sample_graph, synth_runs, tmp_path):
    _, graph_path, _ = sample_graph
    folder0 = synth_runs[0][0]
    again = tmp_path / "again"
    result = run(["synth", sample_index, graph_path, "--seconds", SECONDS, "--seed", 0, "-o", again])
    assert result.exit_code == 0
    for name in ("synth_A.bvh", "synth_B.bvh"):
        assert (again / name).read_bytes() == (folder0 / name).read_bytes()
    assert synth_runs[1][0].joinpath("synth_A.bvh").read_bytes() != folder0.joinpath("synth_A.bvh").read_bytes()
    assert synth_runs[1][1]["walk"] != synth_runs[0][1]["walk"]


def test_length_and_round_trip(sample_index, sample_graph, tmp_path):
    g, _, index = sample_graph
    s = Y.synthesize(index, g, 3.3, seed=5)
    ft = g.clips[0]["frame_time"]
    assert s.n_frames == round(3.3 / ft)
    pa, pb, _ = Y.write_synthesis(s, tmp_path, "rt")
    for path, pos in ((pa, s.positions_a), (pb, s.positions_b)):
        m = read_bvh(path)
        # the frame time is written with %.9g
        assert m.n_frames == s.n_frames and m.frame_time == pytest.approx(ft, rel=1e-8)
        # synth rounds its channels to the 6 decimals written: what is read back is the same motion
        assert np.abs(forward_kinematics(m.skeleton, m.frames) - pos).max() < 1e-6


def test_output_is_in_the_source_skeleton(sample_graph, synth_runs):
    bvh = pytest.importorskip("bvh", reason="the bvh package (a dependency) is not installed")
    g, _, _ = sample_graph
    folder, walk, _ = synth_runs[0]
    for role in "AB":
        source = read_bvh(g.clips[0][f"file_{role.lower()}"])
        out = read_bvh(folder / f"synth_{role}.bvh")
        assert hierarchy_key(out.skeleton) == hierarchy_key(source.skeleton)
        assert np.array_equal(out.skeleton.offsets, source.skeleton.offsets)
        with open(folder / f"synth_{role}.bvh") as fh:
            parsed = bvh.Bvh(fh.read())
        joints = [n for n, e in zip(source.skeleton.names, source.skeleton.end_site) if not e]
        assert parsed.nframes == walk["frames"]
        assert parsed.get_joints_names() == joints
        for j in (joints[0], joints[-1]):
            assert tuple(parsed.joint_channels(j)) == source.skeleton.channels[source.skeleton.index(j)]
        root = source.skeleton.names[0]
        first = parsed.frame_joint_channels(0, root, list(source.skeleton.channels[0]))
        assert np.allclose(first, out.frames[0, :6], atol=1e-6)     # both parse the same %.6f text


def test_walk_record(synth_runs, sample_graph):
    g, _, _ = sample_graph
    for seed, (_, walk, _) in synth_runs.items():
        assert walk["seed"] == seed and walk["frames"] == round(SECONDS / walk["frame_time"])
        runs, windows = walk["runs"], walk["windows"]
        assert len(windows) == len(runs) - 1 >= 1
        for r0, r1, w in zip(runs, runs[1:], windows):
            assert r1["out_start"] == r0["out_start"] + r0["end"] - r0["start"] + 1
            assert w["start"] == r1["out_start"] and w["end"] - w["start"] + 1 <= walk["blend_frames"]
            assert w["src_frame"] == r0["end"] + 1 and w["dst_frame"] == r1["start"]


# ------------------------------------------------------------------------------ topology and continuity

def test_blend_windows_keep_the_topology(synth_runs, sample_graph):
    """Re-indexed, every frame of every blend window is at least S-similar to both ends of it."""
    g, _, _ = sample_graph
    S = g.params.min_similarity
    low = []
    n_windows = 0
    for seed, (_, walk, out) in synth_runs.items():
        t = out.table
        for w in walk["windows"]:
            rows = np.arange(w["start"], w["end"] + 1)
            for end in (w["start"], w["end"]):
                s = similarities(t.take([end]), t, rows=rows)[0]
                if s.min() < S:
                    low.append((seed, w, float(s.min())))
            n_windows += 1
    assert n_windows >= 6
    assert low == []


def test_plain_frames_keep_their_source_topology(synth_runs, sample_graph):
    """Outside the windows a frame is its source frame moved rigidly: same TangleLists."""
    g, _, index = sample_graph
    for seed, (_, walk, out) in synth_runs.items():
        blended = set()
        for w in walk["windows"]:
            blended.update(range(w["start"], w["end"] + 1))
        for r in walk["runs"]:
            for k in range(r["end"] - r["start"] + 1):
                f = r["out_start"] + k
                if f in blended or f >= out.n_frames:
                    continue
                src = index.row_of(r["clip"], r["start"] + k)
                s = similarities(out.table.take([f]), index.table, rows=[src])[0][0]
                # channels rounded to 1e-6 degree and the turn move each GLI by ~1e-6
                assert s > 1 - 1e-4, (seed, f, r["clip"], r["start"] + k, s)


JUMP_FACTOR = 1.25   # blending two poses a few cm apart over 9 frames adds < 1 cm/frame of speed


def max_steps(P):
    """Largest per-frame displacement of any joint, and of the root, in (F, J, 3) positions."""
    step = np.linalg.norm(np.diff(P, axis=0), axis=2)
    return step.max(), step[:, 0].max()


def test_no_jumps(synth_runs, sample_graph):
    """The largest joint step between output frames stays near the largest in the clips played."""
    g, _, _ = sample_graph
    for seed, (folder, walk, _) in synth_runs.items():
        clips = {r["clip"] for r in walk["runs"]}
        for role in "AB":
            out = read_bvh(folder / f"synth_{role}.bvh")
            step = max_steps(forward_kinematics(out.skeleton, out.frames))[0]
            source = max(max_steps(forward_kinematics(m.skeleton, m.frames))[0]
                         for m in (read_bvh(g.clip(c)[f"file_{role.lower()}"]) for c in clips))
            assert step <= JUMP_FACTOR * source, (seed, role, step, source)


@pytest.fixture(scope="module")
def piggyback_graph(samples_dir, tmp_path_factory):
    """A graph of the piggyback clip alone: its transitions jump a metre or more back along the walk."""
    from tangleidx.graph import GraphParams, build_graph

    cap = tmp_path_factory.mktemp("piggyback")
    for r in "AB":
        (cap / f"piggyback_{r}.bvh").write_bytes((samples_dir / f"piggyback_{r}.bvh").read_bytes())
    assert run(["build", cap, "-o", cap / "p.h5", "-q"]).exit_code == 0
    index = open_index(cap / "p.h5").load()
    # The paper's measure: under the graded one (weights of the many near-threshold elements
    # of a piggyback, and the pose term) a lone piggyback clip's windows 15+ frames apart
    # reach 0.8 less often (75 % of frame pairs against 85 %) and no transition closes a cycle.
    return build_graph(index, GraphParams(similarity="paper")), index


def test_piggyback_windows_keep_the_topology(piggyback_graph, tmp_path):
    g, index = piggyback_graph
    Y.write_synthesis(Y.synthesize(index, g, 8.0, seed=4), tmp_path, "pig")
    assert run(["build", tmp_path, "-o", tmp_path / "pig.h5", "-q"]).exit_code == 0
    out = open_index(tmp_path / "pig.h5").load()
    walk = json.loads((tmp_path / "pig.walk.json").read_text())
    assert len(walk["windows"]) >= 3
    for w in walk["windows"]:
        rows = np.arange(w["start"], w["end"] + 1)
        for end in (w["start"], w["end"]):
            s = similarities(out.table.take([end]), out.table, rows=rows, similarity=g.params.similarity)[0]
            assert s.min() >= g.params.min_similarity


def test_placement_continues_the_previous_segment(piggyback_graph):
    """Each run is placed where the last one left the pair: without it the pair would jump back
    by the transition's shift; with it no joint moves faster than in the clip, give or take the blend."""
    g, index = piggyback_graph
    shifts = [np.hypot(e["tx"], e["tz"]) for e in g.edges if e["kind"] == "transition"]
    assert max(shifts) > 50.0                       # cm: placement matters in this graph
    m = read_bvh(g.clips[0]["file_a"])
    src_a = max_steps(forward_kinematics(m.skeleton, m.frames))
    m = read_bvh(g.clips[0]["file_b"])
    src_b = max_steps(forward_kinematics(m.skeleton, m.frames))
    for seed in (0, 1):
        s = Y.synthesize(index, g, 8.0, seed=seed)
        assert len(s.windows) >= 3
        for P, src in ((s.positions_a, src_a), (s.positions_b, src_b)):
            joint, root = max_steps(P)
            assert joint <= JUMP_FACTOR * src[0] and root <= JUMP_FACTOR * src[1], (seed, joint, root, src)
        # the pair walks on: the root ends far beyond where a single pass of the clip goes
        travel = np.linalg.norm(s.positions_b[-1, 0, [0, 2]] - s.positions_b[0, 0, [0, 2]])
        one_pass = np.linalg.norm(m.frames[-1, :3:2] - m.frames[0, :3:2])
        assert travel > one_pass


# ------------------------------------------------------------------------------ bad input

def test_blend_longer_than_the_graph(sample_index, sample_graph, tmp_path):
    _, graph_path, _ = sample_graph
    line = one_line_error(run(["synth", sample_index, graph_path, "--seconds", 2, "-o", tmp_path, "--blend", 0.5]))
    assert "longer than" in line


def test_graph_of_another_index(samples_dir, sample_graph, tmp_path):
    _, graph_path, _ = sample_graph
    cap = tmp_path / "cap"
    cap.mkdir()
    for r in "AB":
        (cap / f"apart_{r}.bvh").write_bytes((samples_dir / f"apart_{r}.bvh").read_bytes())
    assert run(["build", cap, "-o", tmp_path / "o.h5", "-q"]).exit_code == 0
    line = one_line_error(run(["synth", tmp_path / "o.h5", graph_path, "--seconds", 2, "-o", tmp_path / "x"]))
    assert "not in this index" in line


@pytest.mark.parametrize("args", [["--seconds", "0"], ["--seconds", "-1"], ["--seed", "-3"]])
def test_bad_options(sample_index, sample_graph, tmp_path, args):
    _, graph_path, _ = sample_graph
    full = ["synth", sample_index, graph_path, "-o", tmp_path / "x", *args]
    if "--seconds" not in args:
        full += ["--seconds", "1"]
    assert run(full).exit_code == 2
    assert not (tmp_path / "x").exists()


def test_index_with_a_stride(samples_dir, tmp_path):
    """An index of every 2nd frame: transitions fall on indexed (even) frames, synth plays all frames."""
    from tangleidx.graph import read_graph

    cap = tmp_path / "cap"
    cap.mkdir()
    for clip in ("headlock", "headlock_b"):
        for r in "AB":
            (cap / f"{clip}_{r}.bvh").write_bytes((samples_dir / f"{clip}_{r}.bvh").read_bytes())
    assert run(["build", cap, "-o", tmp_path / "s2.h5", "--stride", 2, "-q"]).exit_code == 0
    assert run(["graph", tmp_path / "s2.h5", "-o", tmp_path / "g2.json"]).exit_code == 0
    g = read_graph(tmp_path / "g2.json")
    tr = [e for e in g.edges if e["kind"] == "transition"]
    assert tr and all(e["src_frame"] % 2 == 0 and e["dst_frame"] % 2 == 0 for e in tr)
    index = open_index(tmp_path / "s2.h5").load()
    s = Y.synthesize(index, g, 4.0, seed=2)
    assert s.n_frames == 120
    pa, _, _ = Y.write_synthesis(s, tmp_path / "out", "st")
    m = read_bvh(pa)
    assert np.abs(forward_kinematics(m.skeleton, m.frames) - s.positions_a).max() < 1e-6   # the brief's round trip
