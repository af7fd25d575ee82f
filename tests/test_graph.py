"""Motion graphs (tangleidx.graph, `tangleidx graph`): the grids, the transitions found on the
samples, the kept component, the files, and bad input.

The samples (sample_bvh/) are indexed and their graph built once per session; test_synth.py
imports these fixtures.
"""

from __future__ import annotations

import json
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tangleidx import graph as G
from tangleidx.distance import graded_table, measure_constants, similarities
from tangleidx.tanglelist import total_from_elements
from tangleidx.errors import InputError
from tangleidx_cli.graph_commands import graph_defaults

REPO = Path(__file__).resolve().parents[1]
N_SAMPLE_CLIPS = 9


from clitools import one_line_error, run  # noqa: E402




# ------------------------------------------------------------------------------ fixtures







@pytest.fixture(scope="session")
def found(sample_graph):
    """Every transition found before the component is taken, with the clip data."""
    g, _, index = sample_graph
    clips = [G.load_clip_data(index, k) for k in range(index.n_clips)]
    return G.find_transitions(index, clips, g.params), clips


def names_of(index, transitions):
    return [(index.clips[t.src].name, index.clips[t.dst].name) for t in transitions]


# ------------------------------------------------------------------------------ grids

def test_cli_defaults_are_the_library_defaults():
    assert graph_defaults() == {"min_similarity": G.DEFAULT_MIN_SIMILARITY,
                              "max_pose_distance": G.DEFAULT_MAX_POSE_DISTANCE,
                              "min_clip_gap": G.DEFAULT_MIN_CLIP_GAP, "blend": G.DEFAULT_WINDOW}


def brute_minima(D):
    """The definition of local_minima, written cell by cell."""
    n, m = D.shape
    out = np.zeros_like(D, dtype=bool)
    for i in range(n):
        for j in range(m):
            ok = True
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    a, b = i + di, j + dj
                    if (di, dj) == (0, 0) or not (0 <= a < n and 0 <= b < m):
                        continue
                    before = (a, b) < (i, j)
                    ok &= D[i, j] < D[a, b] if before else D[i, j] <= D[a, b]
            out[i, j] = ok
    return out


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 7), st.integers(1, 7), st.data())
def test_local_minima_definition(n, m, data):
    # few distinct values: plateaus and ties are common
    D = np.array(data.draw(st.lists(st.integers(0, 3), min_size=n * m, max_size=n * m)), float).reshape(n, m)
    mask = G.local_minima(D)
    assert np.array_equal(mask, brute_minima(D))
    first = np.unravel_index(np.argmin(D), D.shape)      # the first global minimum is always kept
    assert mask[first]


def closure_labels_agree(n, src, dst, label):
    reach = np.eye(n, dtype=bool)
    reach[src, dst] = True
    for k in range(n):                      # Floyd-Warshall transitive closure
        reach |= reach[:, k:k + 1] & reach[k:k + 1, :]
    mutual = reach & reach.T
    return np.array_equal(mutual, label[:, None] == label[None, :])


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 12), st.data())
def test_strongly_connected_components_match_reachability(n, data):
    edges = data.draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=30))
    src = np.array([e[0] for e in edges], dtype=np.int64)
    dst = np.array([e[1] for e in edges], dtype=np.int64)
    label = G.strongly_connected_components(n, src, dst)
    assert label.min() >= 0
    assert closure_labels_agree(n, src, dst, label)


def turned(P, angle, tx, tz):
    """Positions (..., 3) turned by ``angle`` about +Y, then shifted horizontally."""
    c, s = np.cos(angle), np.sin(angle)
    out = P.copy()
    out[..., 0] = c * P[..., 0] + s * P[..., 2] + tx
    out[..., 2] = -s * P[..., 0] + c * P[..., 2] + tz
    return out


def random_joints(seed, n=10):
    rng = np.random.default_rng(seed)
    base = rng.normal(scale=50.0, size=(1, 44, 3))
    drift = np.cumsum(rng.normal(scale=3.0, size=(n, 44, 3)), axis=0)
    return base + drift


@settings(max_examples=40, deadline=None)
@given(st.floats(-np.pi, np.pi), st.floats(-300, 300), st.floats(-300, 300), st.integers(0, 10**6))
def test_pose_distance_of_a_turned_copy_is_zero(angle, tx, tz, seed):
    P = random_joints(seed)
    Q = turned(P, angle, tx, tz)
    D, rot, shift = G.pose_distance_grid(P, Q, 7, 7, 4, height=170.0)
    # exact superposition exists: only float rounding of coordinates ~ 500 is left
    assert np.abs(np.diag(D)).max() < 1e-9
    assert np.allclose(np.diag(rot), np.exp(-1j * angle), atol=1e-9)     # unit numbers, float rounding
    moved = turned(Q, -angle, 0.0, 0.0)
    # shifts up to 300 + coordinates ~ 500: 1e-7 is ~1e4 ulps of slack for the sums
    assert np.allclose(np.diag(shift), (P - moved)[:7, 0, 2] + 1j * (P - moved)[:7, 0, 0], atol=1e-7)
    assert (D >= 0).all()


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10**6), st.integers(0, 10**6))
def test_pose_distance_is_symmetric(seed_p, seed_q):
    P, Q = random_joints(seed_p, 9), random_joints(seed_q, 8)
    Dpq = G.pose_distance_grid(P, Q, 6, 5, 4, height=100.0)[0]
    Dqp = G.pose_distance_grid(Q, P, 5, 6, 4, height=100.0)[0]
    # the inverse of the best alignment is the best one back, and rigid maps keep distances
    assert np.allclose(Dpq, Dqp.T, rtol=1e-9, atol=1e-12)


def test_pose_distance_against_a_direct_computation():
    P, Q = random_joints(1, 12), random_joints(2, 12)
    w, height = 5, 150.0
    D, rot, shift = G.pose_distance_grid(P, Q, 8, 8, w, height)
    roots = [0, 14, 18]                               # pelvis, l_hip, r_hip
    pts = roots + [22 + r for r in roots]
    angles = np.linspace(-np.pi, np.pi, 20001)
    for i, j in [(0, 0), (3, 5), (7, 2)]:
        x = P[i:i + w][:, pts].reshape(-1, 3)
        y = Q[j:j + w][:, pts].reshape(-1, 3)

        def residual(a):
            a = np.asarray(a, dtype=float)[..., None, None]
            yt = turned(np.broadcast_to(y, a.shape[:-2] + y.shape), a[..., 0], 0.0, 0.0)
            d = (x - x.mean(0)) - (yt - yt.mean(-2, keepdims=True))
            return (d[..., 0] ** 2 + d[..., 2] ** 2).sum(axis=-1)

        grid = residual(angles)
        best = angles[np.argmin(grid)]
        a = np.angle(rot[i, j])
        # the closed form is at least as good as the best of 20001 angles (step 3e-4 rad)
        assert residual(a) <= grid.min() + 1e-9
        assert abs(np.angle(np.exp(1j * (a - best)))) < 1e-3
        moved = turned(Q[j:j + w], a, shift[i, j].imag, shift[i, j].real)
        direct = np.linalg.norm(P[i:i + w] - moved, axis=-1).mean() / height
        assert D[i, j] == pytest.approx(direct, rel=1e-12)      # same sums in another order


def test_mass_bound_is_an_upper_bound(sample_graph, found):
    g, _, index = sample_graph
    _, clips = found
    by_name = {c.record.name: c for c in clips}
    w = 4
    for a, b in [("headlock", "headlock_b"), ("headlock", "walk_assist"), ("piggyback", "piggyback")]:
        p, q = by_name[a], by_name[b]
        n_i, n_j = len(p.rows) - w + 1, len(q.rows) - w + 1
        for measure in ("paper", "graded"):
            table = index.table if measure == "paper" else graded_table(index.table)
            total = total_from_elements(table.offsets, table.gli)
            ub = G.mass_bound_grid(table.mass[p.rows], total[p.rows], table.mass[q.rows], total[q.rows],
                                   n_i, n_j, w, *measure_constants(measure))
            exact = np.stack([similarities(index.table.take([int(r)]), index.table, rows=q.rows,
                                           similarity=measure)[0] for r in p.rows])
            windowed = np.min([exact[m:m + n_i, m:m + n_j] for m in range(w)], axis=0)
            assert (ub >= windowed - 1e-12).all()      # a bound, up to the rounding of the exact s
            assert (ub <= 1.0).all()


# ------------------------------------------------------------------------------ the samples' graph

def test_headlock_clips_that_share_the_hold_are_joined(sample_graph, found):
    g, _, index = sample_graph
    transitions, _ = found
    pairs = names_of(index, transitions)
    assert ("headlock", "headlock_b") in pairs and ("headlock_b", "headlock") in pairs
    kept = {(g.nodes[e["source"]]["clip"], g.nodes[e["target"]]["clip"])
            for e in g.edges if e["kind"] == "transition"}
    assert ("headlock", "headlock_b") in kept and ("headlock_b", "headlock") in kept
    # in the hold: both frames of every headlock <-> headlock_b transition are tangled
    for t, (a, b) in zip(transitions, pairs):
        if {a, b} == {"headlock", "headlock_b"}:
            rows = [index.row_of(a, t.src_frame), index.row_of(b, t.dst_frame)]
            assert (index.total_mass[rows] > 0).all()


def test_no_transition_joins_a_tangled_and_an_untangled_frame(sample_graph, found):
    g, _, index = sample_graph
    transitions, _ = found
    assert len(transitions) > 0
    for t, (a, b) in zip(transitions, names_of(index, transitions)):
        ms = index.total_mass[index.row_of(a, t.src_frame)]
        md = index.total_mass[index.row_of(b, t.dst_frame)]
        assert (ms > 0) == (md > 0), (a, t.src_frame, b, t.dst_frame)
        if a.startswith("headlock") and ms > 0:
            assert b != "apart"
    assert ("headlock", "apart") not in names_of(index, transitions)


def test_roles_must_match(sample_graph, found):
    """headlock_swapped holds the same neck with the roles exchanged: never blended into headlock."""
    _, _, index = sample_graph
    transitions, _ = found
    for t, (a, b) in zip(transitions, names_of(index, transitions)):
        if {a, b} == {"headlock", "headlock_swapped"}:
            assert index.total_mass[index.row_of(a, t.src_frame)] == 0


@pytest.fixture(scope="module")
def holds_both_ways(tmp_path_factory):
    """An index of headlock and headlock_swapped alone (A holds B's neck; B holds A's), and its clip data."""
    from tangleidx.build import ClipSource, build_index
    from tangleidx.index import open_index

    path = tmp_path_factory.mktemp("roles") / "roles.h5"
    build_index([ClipSource(n, REPO / "sample_bvh" / f"{n}_A.bvh", REPO / "sample_bvh" / f"{n}_B.bvh")
                 for n in ("headlock", "headlock_swapped")], path, progress=False)
    index = open_index(path).load()
    yield index, [G.load_clip_data(index, k) for k in range(index.n_clips)]
    index.close()


def test_roles_must_match_where_the_poses_would_allow_a_blend(holds_both_ways, monkeypatch):
    """At the default pose distance the samples never offer a headlock <-> headlock_swapped
    transition, so test_roles_must_match has nothing to check there. Let the pose distance up
    to a body height and the two clips' held frames become candidates: the roles, and only
    they, keep them apart (the same call with the roles ignored joins them)."""
    index, clips = holds_both_ways
    params = G.GraphParams(max_pose_distance=1.0)

    def held_joins(transitions):
        return [t for t in transitions if t.src != t.dst
                and index.total_mass[index.row_of(index.clips[t.src].name, t.src_frame)] > 0]

    assert held_joins(G.find_transitions(index, clips, params)) == []
    # Roles ignored: the similarity told to allow swapping A and B, and the two mass bounds
    # (which compare path pairs with roles kept) replaced by the trivial bound 1.
    real = G.similarities
    monkeypatch.setattr(G, "similarities", lambda q, t, rows=None, **kw: real(q, t, rows=rows, swap=True))
    monkeypatch.setattr(G, "pair_bound", lambda mass, total, a, b, *measure: np.ones(len(a)))
    monkeypatch.setattr(G, "mass_bound_grid", lambda mp, tp, mq, tq, n_i, n_j, w, *measure: np.ones((n_i, n_j)))
    joined = held_joins(G.find_transitions(index, clips, params))
    assert len(joined) >= 4                # measured 8, both directions, held frames 40-81
    for t in joined:                       # ... and they are held frames on both sides
        assert index.total_mass[index.row_of(index.clips[t.dst].name, t.dst_frame)] > 0


def test_every_transition_meets_the_thresholds(sample_graph, found):
    g, _, index = sample_graph
    transitions, clips = found
    p = g.params
    L = G.window_frames(p, index.clips[0].frame_time)
    for t in transitions:
        src, dst = index.clips[t.src], index.clips[t.dst]
        assert t.src_frame >= 1 and t.src_frame + L - 1 < src.n_frames and t.dst_frame + L - 1 < dst.n_frames
        if t.src == t.dst:
            assert abs(t.src_frame - t.dst_frame) >= p.min_clip_gap
        assert t.pose_distance <= p.max_pose_distance
        rows = ([index.row_of(src.name, t.src_frame + m) for m in range(L)]
                + [index.row_of(dst.name, t.dst_frame + m) for m in range(L)])
        # a stable window: every pair of its 2L frames (both clips) is similar enough
        s = np.array([similarities(index.table.take([a]), index.table, rows=rows)[0] for a in rows])
        assert s.min() >= p.min_similarity
        # the same similarities() values, computed in other batches
        assert t.window_similarity == pytest.approx(s.min(), abs=1e-12)
        assert t.similarity == pytest.approx(s[0, L], abs=1e-12)


def test_transitions_are_local_minima_of_the_pose_distance(sample_graph, found):
    g, _, index = sample_graph
    transitions, clips = found
    L = G.window_frames(g.params, index.clips[0].frame_time)
    for t in transitions[:12]:
        p, q = clips[t.src], clips[t.dst]
        n_i, n_j = G._valid_starts(p, L), G._valid_starts(q, L)
        height = float(np.mean(np.concatenate([p.height, q.height])))
        D = G.pose_distance_grid(p.joints, q.joints, n_i, n_j, L, height)[0]
        i, j = t.src_frame, t.dst_frame
        assert D[i, j] == pytest.approx(t.pose_distance, rel=1e-9)   # reverse-direction grids: symmetric to rounding
        around = D[max(i - 1, 0):i + 2, max(j - 1, 0):j + 2]
        assert D[i, j] <= around.min()


def test_skeleton_groups_keep_hug_apart(sample_graph, found):
    g, _, index = sample_graph
    transitions, _ = found
    groups = sorted(sorted(x) for x in g.stats["groups"])
    assert ["hug"] in groups and len(groups) == 2      # Mixamo hug; every other clip is CMU
    for a, b in names_of(index, transitions):
        assert (a == "hug") == (b == "hug")


def test_kept_component_is_strongly_connected(sample_graph):
    g, _, _ = sample_graph
    n = len(g.nodes)
    assert n >= 2 and g.stats["component"]["nodes"] == n
    out = g.out_edges()
    assert all(len(o) > 0 for o in out)

    def reach(adj):
        seen, todo = {0}, [0]
        while todo:
            v = todo.pop()
            for u in adj[v]:
                if u not in seen:
                    seen.add(u)
                    todo.append(u)
        return seen

    fwd = [[e["target"] for e in o] for o in out]
    back = [[] for _ in range(n)]
    for e in g.edges:
        back[e["target"]].append(e["source"])
    assert reach(fwd) == set(range(n)) and reach(back) == set(range(n))


def test_nodes_cut_the_clips_consistently(sample_graph):
    g, _, index = sample_graph
    for clip in {n["clip"] for n in g.nodes}:
        ranges = sorted((n["start"], n["end"]) for n in g.nodes if n["clip"] == clip)
        for (s0, e0), (s1, e1) in zip(ranges, ranges[1:]):
            assert e0 < s1                                  # disjoint
        assert ranges[-1][1] <= index.clip(clip).n_frames - 1
    for e in g.edges:
        a, b = g.nodes[e["source"]], g.nodes[e["target"]]
        if e["kind"] == "continuation":
            assert a["clip"] == b["clip"] and b["start"] == a["end"] + 1
        else:
            assert e["src_frame"] == a["end"] + 1 and e["dst_frame"] == b["start"]


def test_statistics(sample_graph, found):
    g, _, index = sample_graph
    transitions, _ = found
    st_ = g.stats
    assert st_["clips"] == index.n_clips == N_SAMPLE_CLIPS
    assert st_["frames"] == sum(c.n_frames for c in index.clips)
    assert st_["transitions"] == len(transitions)
    assert sum(x["found"] for x in st_["transitions_by_clip_pair"]) == len(transitions)
    c = st_["component"]
    assert c["transitions"] == sum(x["kept"] for x in st_["transitions_by_clip_pair"])
    assert c["transitions"] + c["continuations"] == c["edges"] == len(g.edges)
    assert c["frames"] == sum(n["frames"] for n in g.nodes)
    k = st_["candidates"]
    # each stage keeps a subset; the mass bound prunes most window pairs on the samples
    assert k["grid"] >= k["bound"] >= k["minima"] >= k["pose"] >= k["exact"] == len(transitions)
    assert k["exact_pairs"] <= k["window_pairs"]
    assert k["bound"] < 0.5 * k["grid"]


# ------------------------------------------------------------------------------ files

def test_json_round_trip(sample_graph):
    g, path, _ = sample_graph
    back = G.read_graph(path)
    assert back.nodes == g.nodes and back.edges == g.edges and back.params == g.params
    data = json.loads(path.read_text())
    assert data["directed"] is True and data["multigraph"] is False
    assert data["graph"]["stats"] == json.loads(json.dumps(g.stats))


def test_networkx_reads_both_files(sample_graph):
    nx = pytest.importorskip("networkx", reason="networkx (the optional 'graph' extra) is not installed")
    g, path, _ = sample_graph
    H = nx.node_link_graph(json.loads(path.read_text()))
    assert isinstance(H, nx.DiGraph) and not H.is_multigraph()
    assert H.number_of_nodes() == len(g.nodes) and H.number_of_edges() == len(g.edges)
    assert nx.is_strongly_connected(H)
    assert H.nodes[0]["clip"] == g.nodes[0]["clip"]
    X = nx.read_graphml(G.graphml_path_for(path))
    assert X.number_of_nodes() == len(g.nodes) and X.number_of_edges() == len(g.edges)
    tr = [d for _, _, d in X.edges(data=True) if d["kind"] == "transition"]
    assert tr and all(isinstance(d["pose_distance"], float) and isinstance(d["src_frame"], int) for d in tr)


def test_graphml_with_the_standard_library(sample_graph):
    g, path, _ = sample_graph
    ns = {"g": "http://graphml.graphdrawing.org/xmlns"}
    root = ET.parse(G.graphml_path_for(path)).getroot()
    graph = root.find("g:graph", ns)
    assert graph.get("edgedefault") == "directed"
    assert len(graph.findall("g:node", ns)) == len(g.nodes)
    assert len(graph.findall("g:edge", ns)) == len(g.edges)


# ------------------------------------------------------------------------------ CLI

def test_cli_graph(sample_index, sample_graph, tmp_path):
    g, _, _ = sample_graph
    out = tmp_path / "g.json"
    result = run(["graph", sample_index, "-o", out])
    assert result.exit_code == 0, result.stderr
    data = json.loads(out.read_text())
    assert data["graph"]["stats"] == json.loads(json.dumps(g.stats))   # same index, same graph
    assert (tmp_path / "g.graphml").is_file()
    c = g.stats["component"]
    assert f"kept component  {c['nodes']} nodes, {c['edges']} edges" in result.stdout
    # (the column is as wide as its longest clip name: which clips have transitions depends on the measure)
    assert re.search(r"^headlock +headlock_b ", result.stdout, re.M)
    js = run(["graph", sample_index, "-o", tmp_path / "h.json", "--format", "json", "--min-similarity", "0.9"])
    assert js.exit_code == 0
    rec = json.loads(js.stdout)
    assert rec["params"]["min_similarity"] == 0.9
    assert rec["transitions"] <= g.stats["transitions"]     # a stricter S keeps a subset


@pytest.mark.parametrize("args", [["--min-similarity", "1.5"], ["--max-pose-distance", "-1"],
                                  ["--min-clip-gap", "0"], ["--blend", "0"]])
def test_cli_graph_bad_options(sample_index, tmp_path, args):
    result = run(["graph", sample_index, "-o", tmp_path / "g.json", *args])
    assert result.exit_code == 2
    assert not (tmp_path / "g.json").exists()


def test_cli_graph_without_a_cycle(sample_index, tmp_path):
    # Ran and found nothing: exit 1, the statistics on stdout, one line saying why on stderr.
    result = run(["graph", sample_index, "-o", tmp_path / "g.json", "--max-pose-distance", "0"])
    assert result.exit_code == 1
    assert result.stdout.startswith("motion graph    none written\n")
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "no transition makes a cycle" in lines[0]
    assert "raise --max-pose-distance (now 0)" in lines[0]
    assert not (tmp_path / "g.json").exists()


def test_cli_graph_bad_index_and_folder(tmp_path, sample_index):
    bad = tmp_path / "x.h5"
    bad.write_text("not an index")
    assert "not an HDF5 file" in one_line_error(run(["graph", bad, "-o", tmp_path / "g.json"]))
    assert "does not exist" in one_line_error(run(["graph", sample_index, "-o", tmp_path / "no" / "g.json"]))


def test_cli_graph_moved_or_changed_source(samples_dir, tmp_path):
    cap = tmp_path / "cap"
    cap.mkdir()
    for clip in ("headlock", "headlock_b"):
        for r in "AB":
            shutil.copy(samples_dir / f"{clip}_{r}.bvh", cap)
    idx = tmp_path / "i.h5"
    assert run(["build", cap, "-o", idx, "-q"]).exit_code == 0
    (cap / "headlock_b_A.bvh").rename(tmp_path / "elsewhere.bvh")
    line = one_line_error(run(["graph", idx, "-o", tmp_path / "g.json"]))
    assert "headlock_b_A.bvh" in line and "missing" in line
    shutil.copy(tmp_path / "elsewhere.bvh", cap / "headlock_b_A.bvh")
    with open(cap / "headlock_b_A.bvh", "a") as fh:
        fh.write("\n")
    line = one_line_error(run(["graph", idx, "-o", tmp_path / "g.json"]))
    assert "headlock_b_A.bvh" in line and "changed" in line


def bad_graphs(good: dict) -> dict[str, str]:
    def edited(fn):
        d = json.loads(json.dumps(good))
        fn(d)
        return json.dumps(d)

    return {
        "not JSON": "{nope",
        "no 'graph' object": "[]",
        "'tangleidx_motion_graph' is 7": edited(lambda d: d["graph"].update(tangleidx_motion_graph=7)),
        "names a node that does not exist": edited(lambda d: d["edges"][0].update(target=10**6)),
        "no out-edge": edited(lambda d: d.update(edges=[e for e in d["edges"] if e["source"] != 0],
                                                 links=[e for e in d["links"] if e["source"] != 0])),
        "does not join its nodes' frame ranges": edited(lambda d: d["edges"][0].update(
            target=d["edges"][0]["source"])),
        "bad 'params'": edited(lambda d: d["graph"]["params"].update(min_similarity=3)),
        "missing or malformed field": edited(lambda d: d["graph"]["clips"][0].pop("file_a")),
    }


def test_read_graph_rejects_bad_files(sample_graph, tmp_path):
    _, path, _ = sample_graph
    good = json.loads(path.read_text())
    for what, text in bad_graphs(good).items():
        f = tmp_path / "bad.json"
        f.write_text(text)
        with pytest.raises(InputError) as err:
            G.read_graph(f)
        msg = str(err.value)
        assert what in msg and str(f) in msg and "\n" not in msg


def test_cli_synth_bad_graph_file(sample_index, sample_graph, tmp_path):
    _, path, _ = sample_graph
    for what, text in bad_graphs(json.loads(path.read_text())).items():
        f = tmp_path / "bad.json"
        f.write_text(text)
        line = one_line_error(run(["synth", sample_index, f, "--seconds", "2", "-o", tmp_path / "out"]))
        assert what in line and "bad.json" in line
    line = one_line_error(run(["synth", sample_index, tmp_path / "none.json", "--seconds", "2", "-o", tmp_path / "o"]))
    assert "no such graph file" in line


def test_graph_paths_are_checked_before_any_work(tmp_path):
    assert G.graph_paths(tmp_path / "g.json") == (tmp_path / "g.json", tmp_path / "g.graphml")
    assert G.graph_paths(tmp_path / "g", tmp_path / "x.xml") == (tmp_path / "g", tmp_path / "x.xml")
    with pytest.raises(InputError, match="the GraphML would overwrite the JSON graph"):
        G.graph_paths(tmp_path / "g.graphml")
    with pytest.raises(InputError, match="the GraphML would overwrite the JSON graph"):
        G.graph_paths(tmp_path / "g.json", tmp_path / "." / "g.json")
    with pytest.raises(InputError, match="folder .* does not exist"):
        G.graph_paths(tmp_path / "no" / "g.json")


def test_cli_graph_refuses_to_overwrite_the_json_with_the_graphml(sample_index, tmp_path):
    line = one_line_error(run(["graph", sample_index, "-o", tmp_path / "g.json", "--graphml", tmp_path / "g.json"]))
    assert "the GraphML would overwrite the JSON graph" in line
    assert not (tmp_path / "g.json").exists()
