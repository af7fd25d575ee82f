"""Tests for the retrieval evaluation: the labelled set generator (tangleidx.evalset), the
joint-position baseline (tangleidx.posedistance) and the scores (tangleidx.evaluate,
`tangleidx evaluate`), on a tiny generated set."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from clitools import one_line_error, run
from tangleidx import body, evalset
from tangleidx.evaluate import (UNLABELLED, labels_from_rows, precision_and_ap, read_labels,
                                score_rankings)
from tangleidx.index import open_index
from tangleidx.posedistance import joint_search, load_pose_table, pose_distances

CLIPS, FRAMES = 4, 6        # the tiny set: 11 kinds x 4 clips x 6 frames = 264 frames


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory):
    folder = tmp_path_factory.mktemp("evalset")
    evalset.generate(folder, clips=CLIPS, n_frames=FRAMES)
    index_path = folder / "eval.h5"
    result = run(["build", folder, "-o", index_path, "-q", "-j", "1"])
    assert result.exit_code == 0, result.stderr
    return folder, index_path


@pytest.fixture(scope="module")
def tiny_index(tiny_set):
    return open_index(tiny_set[1]).load()


@pytest.fixture(scope="module")
def tiny_poses(tiny_index):
    return load_pose_table(tiny_index)


# ------------------------------------------------------------------------------ generator

def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.suffix in (".bvh", ".csv")}


def test_generator_same_seed_same_bytes(tmp_path):
    kinds = ["side_headlock", "hug"]       # one own kind (with a loose clip) and one windowed sample
    evalset.generate(tmp_path / "a", clips=2, n_frames=4, kinds=kinds)
    evalset.generate(tmp_path / "b", clips=2, n_frames=4, kinds=kinds)
    evalset.generate(tmp_path / "c", clips=2, n_frames=4, kinds=kinds, seed=evalset.DEFAULT_SEED + 1)
    a, b, c = (_files(tmp_path / x) for x in "abc")
    assert len(a) == 2 * 2 * 2 + 1 and a == b
    assert set(a) == set(c) and all(a[n] != c[n] for n in a if n.endswith(".bvh"))


def test_set_has_ten_kinds_of_four_clips_and_two_body_sizes(tiny_set, tiny_index):
    folder, _ = tiny_set
    lines = (folder / "labels.csv").read_text().splitlines()
    assert lines[0] == "clip,label"
    kinds = {}
    for line in lines[1:]:
        clip, label = line.split(",")
        kinds.setdefault(label, []).append(clip)
    assert len(kinds) >= 10 and all(len(v) >= 4 for v in kinds.values())
    for a, b in evalset.HARD_NEGATIVES:
        assert a in kinds and b in kinds
    assert any("loose" in c for c in kinds["side_headlock"])
    heights = load_pose_table(tiny_index).height
    # Body proportions are drawn per clip (scale 0.88-1.08): well over two distinct sizes.
    assert heights.max() / heights.min() > 1.08


def test_joint_noise_is_the_asked_rms(tmp_path):
    from tangleidx.evalset import _noisy, _side, _rig
    from tangleidx.kinematics import forward_kinematics

    rng = np.random.default_rng(0)
    a, _ = _side("side_headlock", rng, _rig(rng, "cmu"), _rig(rng, "cmu"), 8)
    clean = a.motion()
    cols = [a.rig.joint(a.rig.canon[j]) for j in body.JOINTS]
    for rms in (1.0, 3.0):
        noisy = _noisy(a, np.random.default_rng(1), rms)
        d = forward_kinematics(clean.skeleton, noisy.frames)[:, cols] - forward_kinematics(
            clean.skeleton, clean.frames)[:, cols]
        got = float(np.sqrt(np.mean(np.sum(d ** 2, axis=-1))))
        # The scale is set from one trial at half the size; angles of a few degrees keep the
        # displacement nearly linear in the noise, within 10 %.
        assert got == pytest.approx(rms, rel=0.1)


# ------------------------------------------------------------------------------ joints baseline

def _turned(joints: np.ndarray, yaw_deg: float, shift) -> np.ndarray:
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])     # about +Y, the BVH up axis
    return joints @ R.T + np.array([shift[0], 0.0, shift[1]])


def _oracle_distance(q: np.ndarray, c: np.ndarray) -> float:
    """The pose distance by brute force over the turn (0.005 degree steps): for each turn the
    best shift superimposes the centroids of the six root joints; the least mean 3-D joint
    distance after the least-squares fit of those six joints."""
    J = body.JOINT_INDEX
    roots = [J["pelvis"], J["l_hip"], J["r_hip"]]
    roots = roots + [body.N_JOINTS + r for r in roots]
    angles = np.radians(np.arange(0.0, 360.0, 0.005))
    cq, cc = q[roots][:, [0, 2]], c[roots][:, [0, 2]]
    mq, mc = cq.mean(0), cc.mean(0)
    cos, sin = np.cos(angles)[:, None], np.sin(angles)[:, None]
    x = cos * (cc[:, 0] - mc[0]) + sin * (cc[:, 1] - mc[1])
    z = -sin * (cc[:, 0] - mc[0]) + cos * (cc[:, 1] - mc[1])
    fit = ((cq[:, 0] - mq[0] - x) ** 2 + (cq[:, 1] - mq[1] - z) ** 2).sum(axis=1)
    a = angles[np.argmin(fit)]
    moved = _turned(c - np.array([mc[0], 0.0, mc[1]]), np.degrees(a), mq)
    return float(np.linalg.norm(moved - q, axis=1).mean())


def test_joint_distance_matches_a_brute_force_fit(tiny_poses):
    P = tiny_poses.joints
    rows = np.random.default_rng(3).choice(len(P), 12, replace=False)
    d = pose_distances(P[rows[0]], P[rows])[0]
    want = [_oracle_distance(P[rows[0]], P[r]) for r in rows]
    # A turn off by at most 0.0025 degrees moves joints ~1 body height away by < 1e-4.
    np.testing.assert_allclose(d, want, atol=1e-4)


def test_joint_search_is_the_exact_top_k(tiny_index, tiny_poses):
    P = tiny_poses.joints
    for row in (5, 100, 201):
        clip = tiny_index.clip_of_row(row)
        hits = joint_search(tiny_index, tiny_poses, P[row], k=7, exclude_clip=clip.name)
        full = pose_distances(P[row], P)[0]
        mask = np.ones(len(P), bool)
        mask[clip.first_row:clip.first_row + clip.n_indexed] = False
        cand = np.flatnonzero(mask)
        order = cand[np.lexsort((cand, full[cand]))][:7]
        assert [h.row for h in hits] == order.tolist()
        assert all(h.clip != clip.name for h in hits)
        np.testing.assert_allclose([h.distance for h in hits], full[order], rtol=0, atol=0)


@settings(max_examples=25, deadline=None)
@given(yaw=st.floats(0.0, 360.0), dx=st.floats(-300.0, 300.0), dz=st.floats(-300.0, 300.0),
       row=st.integers(0, 263))
def test_joint_distance_ignores_a_rigid_motion_of_the_pair(tiny_poses, yaw, dx, dz, row):
    P = tiny_poses.joints
    others = P[::17]
    before = pose_distances(P[row], others)[0]
    after = pose_distances(_turned(P[row], yaw, (dx, dz)), others)[0]
    # The closed-form fit finds the same turn: equal up to float rounding of ~3 m coordinates.
    np.testing.assert_allclose(after, before, atol=1e-9)


def _swapped(p: np.ndarray) -> np.ndarray:
    return np.concatenate([p[body.N_JOINTS:], p[:body.N_JOINTS]])


def _mirrored(p: np.ndarray) -> np.ndarray:
    """Reflected in the plane z = 0 (another vertical plane than the code's x = 0), left and
    right joints exchanged in each character."""
    m = np.concatenate([body.MIRROR_JOINT, body.N_JOINTS + body.MIRROR_JOINT])
    out = p[m].copy()
    out[:, 2] *= -1.0
    return out


def test_joint_swap_and_mirror_find_the_exchanged_pair(tiny_poses):
    P = tiny_poses.joints
    row = 42
    for make, flag in ((_swapped, dict(swap=True)), (_mirrored, dict(mirror=True))):
        q = make(P[row])
        assert pose_distances(q, P[row:row + 1])[0, 0] > 0.01     # a different pose as it is
        assert pose_distances(q, P[row:row + 1], **flag)[0, 0] < 1e-9


# ------------------------------------------------------------------------------ scores

def test_precision_and_ap_by_hand():
    # Relevant at ranks 1 and 3 of 4, 3 relevant frames in all: P@4 = 2/4;
    # AP@4 = (P@1 + P@3) / min(4, 3) = (1 + 2/3) / 3.
    p, ap = precision_and_ap(np.array([True, False, True, False]), 4, 3)
    assert p == pytest.approx(0.5) and ap == pytest.approx((1 + 2 / 3) / 3)
    p, ap = precision_and_ap(np.array([False, True]), 2, 10)
    assert p == pytest.approx(0.5) and ap == pytest.approx(0.5 / 2)
    # Fewer results than k (a small index): the missing ranks count as not relevant.
    p, ap = precision_and_ap(np.array([True]), 4, 3)
    assert p == pytest.approx(0.25) and ap == pytest.approx(1 / 3)


def test_scores_of_hand_made_rankings(tiny_index):
    idx = tiny_index
    # Three labels: clips 0-1 "x", clips 2-3 "y", clip 4 unlabelled, the rest "z".
    code = np.full(idx.n_frames, 2)
    for c, lab in ((0, 0), (1, 0), (2, 1), (3, 1), (4, -1)):
        rec = idx.clips[c]
        code[rec.first_row:rec.first_row + rec.n_indexed] = lab
    labels = labels_from_rows(code, ("x", "y", "z"))
    c0, c1, c2, c4 = (idx.clips[c] for c in (0, 1, 2, 4))
    q_x, q_y = c0.first_row, c2.first_row
    rankings = [np.array([c1.first_row, c2.first_row, c1.first_row + 1, c4.first_row]),   # x: T F T F
                np.array([c0.first_row, c4.first_row, c4.first_row + 1, c0.first_row + 1])]  # y: F F F F
    s = score_rankings("hand", idx, labels, np.array([q_x, q_y]), rankings, 4)
    by = {x.label: x for x in s.labels}
    # x: R = 6 frames of clip 1 (clip 0 is the query's own); P@4 = 2/4, AP = (1 + 2/3) / 4.
    assert by["x"].precision == pytest.approx(0.5)
    assert by["x"].average_precision == pytest.approx((1 + 2 / 3) / 4)
    assert by["y"].precision == 0 and by["y"].average_precision == 0
    assert s.precision == pytest.approx(0.25) and s.mean_average_precision == pytest.approx((1 + 2 / 3) / 8)
    conf = {(c.query_label, c.result_label): (c.count, c.share) for c in s.confusions}
    assert conf == {("y", UNLABELLED): (2, 0.5), ("y", "x"): (2, 0.5), ("x", "y"): (1, 0.25),
                    ("x", UNLABELLED): (1, 0.25)}


def test_span_labels_pick_the_frames(tmp_path, tiny_index):
    name = tiny_index.clips[3].name
    path = tmp_path / "spans.csv"
    path.write_text(f"clip,start,end,label\n# a comment\n{name},1,3,a\n{name},4,4,b\n")
    labels = read_labels(path, tiny_index)
    rec = tiny_index.clips[3]
    got = labels.code[rec.first_row:rec.first_row + rec.n_indexed]
    assert got.tolist() == [-1, 0, 0, 0, 1, -1] and labels.names == ("a", "b")
    assert (labels.code >= 0).sum() == 4


def test_cli_evaluate_scores_every_query(tiny_set):
    folder, index_path = tiny_set
    result = run(["evaluate", index_path, folder / "labels.csv", "-k", "5", "--every", "2",
                  "--method", "topology", "--method", "joints", "--format", "json", "-q"])
    assert result.exit_code == 0, result.stderr
    rec = json.loads(result.stdout)
    assert rec["queries"] == len(evalset.KINDS) * CLIPS * FRAMES // 2 and rec["k"] == 5
    for m in rec["methods"]:
        assert sum(x["queries"] for x in m["labels"]) == rec["queries"]
        weighted = sum(x["queries"] * x["precision"] for x in m["labels"]) / rec["queries"]
        assert m["precision"] == pytest.approx(weighted)
        assert 0.0 <= m["mean_average_precision"] <= 1.0
    joints = {x["label"]: x["precision"] for x in rec["methods"][1]["labels"]}
    # Clips of one kind but other bodies, turns and noise: joints still find piggyback and hug
    # postures (nearly constant choreography), and every label is above chance (1/10).
    assert joints["piggyback"] > 0.9 and min(joints.values()) > 0.1
    table = run(["evaluate", index_path, folder / "labels.csv", "-k", "5", "--every", "3", "-q"])
    assert table.exit_code == 0 and "method topology:" in table.stdout and "overall" in table.stdout


@pytest.mark.parametrize("text,fragment", [
    ("clip,label\nno_such_clip,x\n", "line 2: clip 'no_such_clip' is not in the index"),
    ("side_by_side_00,x,y\n", "line 1: expected clip,label or clip,start,end,label, got 3 fields"),
    ("side_by_side_00,a,3,x\n", "line 1: start 'a' is not a whole frame number"),
    ("side_by_side_00,4,2,x\n", "line 1: end 2 is before start 4"),
    ("side_by_side_00,100,200,x\n", "hold no indexed frame"),
    ("side_by_side_00,x\nside_by_side_00,0,1,y\n", "line 2: frame 0 of clip 'side_by_side_00' already has label 'x'"),
    ("# nothing\n", "no label in the file"),
])
def test_cli_evaluate_refuses_bad_label_files(tiny_set, tmp_path, text, fragment):
    _, index_path = tiny_set
    path = tmp_path / "labels.csv"
    path.write_text(text)
    one_line_error(run(["evaluate", index_path, path]), str(path), fragment)


def test_cli_query_method_joints(tiny_set, tiny_index, tiny_poses):
    folder, index_path = tiny_set
    rec = tiny_index.clips[7]
    row = rec.first_row + 2
    result = run(["query", index_path, f"{rec.name}:2", "-k", "4", "--method", "joints",
                  "--exclude-clip", "--format", "json"])
    assert result.exit_code == 0, result.stderr
    got = [json.loads(line) for line in result.stdout.splitlines()]
    want = joint_search(tiny_index, tiny_poses, tiny_poses.joints[row], k=4, exclude_clip=rec.name)
    assert [g["row"] for g in got] == [h.row for h in want]
    assert [g["distance"] for g in got] == pytest.approx([h.distance for h in want], abs=1e-12)
    # The same frame named by its files: read and scaled the same way, so it finds itself first.
    files = f"{folder / (rec.name + '_A.bvh')},{folder / (rec.name + '_B.bvh')}:2"
    result = run(["query", index_path, files, "-k", "1", "--method", "joints", "--format", "json"])
    hit = json.loads(result.stdout)
    assert hit["row"] == row and hit["distance"] < 1e-9
