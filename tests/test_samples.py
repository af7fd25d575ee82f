"""Tests for tangleidx.samples, the generator of sample_bvh/: reproducibility, file format,
skeleton naming, that the clips move, and that each clip is tangled the way its name says."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from tangleidx import body, describe, samples
from tangleidx.bvh_io import read_bvh
from tangleidx.skeleton import detect_mapping, load_character

REPO = Path(__file__).resolve().parents[1]
COMMITTED = REPO / "sample_bvh"
SHARED = REPO.parent / "shared"
CMU_A = SHARED / "data" / "cmu" / "18_02.bvh"

NAMES = ("apart", "handshake", "headlock", "headlock_b", "front_headlock", "headlock_swapped", "piggyback",
         "walk_assist", "hug")

# The 31 joints of the cgspeed CMU conversion, in its file order (End Sites not listed).
CGSPEED_JOINTS = [
    "Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
    "RHipJoint", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
    "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftFingerBase", "LeftHandIndex1",
    "LThumb",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightFingerBase",
    "RightHandIndex1", "RThumb",
]
MIXAMO_REQUIRED = [
    "Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "HeadTop_End",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftUpLeg", "LeftLeg", "LeftFoot",
    "LeftToeBase", "LeftToe_End",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightUpLeg", "RightLeg",
    "RightFoot", "RightToeBase", "RightToe_End",
]


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("samples")
    samples.generate(out)
    return out


@pytest.fixture(scope="module")
def positions(generated) -> dict:
    """name -> (A positions, B positions), (F, 22, 3) cm, through the public loading path."""
    out = {}
    for name in NAMES:
        a = load_character(generated / f"{name}_A.bvh")
        b = load_character(generated / f"{name}_B.bvh")
        out[name] = (a.positions, b.positions)
    return out


@pytest.fixture(scope="module")
def tables(positions) -> dict:
    return {name: describe(pa, pb) for name, (pa, pb) in positions.items()}


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.bvh"))}


# ---------------------------------------------------------------------------------------
# Reproducibility

def test_generator_writes_every_pair(generated):
    assert sorted(_files(generated)) == sorted(f"{n}_{t}.bvh" for n in NAMES for t in "AB")
    assert tuple(samples.SCENES) == NAMES


def test_generator_is_deterministic(generated, tmp_path):
    samples.generate(tmp_path)
    first, second = _files(generated), _files(tmp_path)
    assert first.keys() == second.keys()
    for name in first:
        assert first[name] == second[name], f"{name} differs between two runs"


def test_committed_samples_are_what_the_generator_makes(generated):
    committed = _files(COMMITTED)
    assert committed, f"no BVH files in {COMMITTED}; run python -m tangleidx.samples sample_bvh"
    fresh = _files(generated)
    assert sorted(committed) == sorted(fresh)
    for name, data in committed.items():
        if data == fresh[name]:
            continue
        # Not byte-identical: allow only last-digit noise (another CPU's libm can round a
        # value the other way); the text around the numbers must be the same.
        old, new = data.decode(), fresh[name].decode()
        number = r"-?\d+\.\d+"
        assert re.sub(number, "#", old) == re.sub(number, "#", new), f"{name}: structure changed"
        a = np.array(re.findall(number, old), float)
        b = np.array(re.findall(number, new), float)
        # 2e-6: two units of the 6th decimal that write_bvh keeps.
        assert np.abs(a - b).max() <= 2e-6, f"{name} differs from the generator's output"


def test_command_line_writes_the_samples(tmp_path, capsys):
    from tangleidx.samples.__main__ import main

    assert main([str(tmp_path), "hug", "apart"]) == 0
    assert sorted(p.name for p in tmp_path.glob("*.bvh")) == [
        "apart_A.bvh", "apart_B.bvh", "hug_A.bvh", "hug_B.bvh"]
    assert "hug_A.bvh" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main([str(tmp_path), "no_such_scene"])


def test_samples_folder_is_small():
    total = sum(p.stat().st_size for p in COMMITTED.glob("*.bvh"))
    assert 0 < total < 1.6e6  # bytes; the brief asks for well under 2 MB


# ---------------------------------------------------------------------------------------
# File format and skeletons

@pytest.mark.parametrize("name", NAMES)
def test_clips_are_30fps_and_60_to_90_frames(generated, name):
    a, b = (read_bvh(generated / f"{name}_{t}.bvh") for t in "AB")
    assert a.n_frames == b.n_frames
    assert 60 <= a.n_frames <= 90
    for m in (a, b):
        assert m.frame_time == pytest.approx(1 / 30, abs=1e-9)  # written with 9 digits


@pytest.mark.parametrize("name", NAMES)
def test_files_load_with_the_bvh_package(generated, name):
    bvh = pytest.importorskip("bvh")
    for tag in "AB":
        path = generated / f"{name}_{tag}.bvh"
        mocap = bvh.Bvh(path.read_text())
        ours = read_bvh(path)
        joints = [n for n, e in zip(ours.skeleton.names, ours.skeleton.end_site) if not e]
        assert mocap.nframes == ours.n_frames
        assert mocap.get_joints_names() == joints
        root = joints[0]
        assert mocap.joint_channels(root)[:3] == ["Xposition", "Yposition", "Zposition"]
        # The package's first frame equals ours (its values are the file's text).
        row = np.array(mocap.frames[0], float)
        assert np.allclose(row, ours.frames[0], atol=5e-7)  # %.6f rounding


def _structure(skeleton):
    return ([(n, skeleton.names[p] if p >= 0 else None, ch)
             for n, p, ch in zip(skeleton.names, skeleton.parents, skeleton.channels)])


@pytest.mark.parametrize("name", [n for n in NAMES if n != "hug"])
def test_cmu_clips_use_the_cgspeed_hierarchy(generated, name):
    for tag in "AB":
        sk = read_bvh(generated / f"{name}_{tag}.bvh").skeleton
        assert [n for n, e in zip(sk.names, sk.end_site) if not e] == CGSPEED_JOINTS
        assert sk.n_channels == 96
        assert sk.channels[0] == ("Xposition", "Yposition", "Zposition",
                                  "Zrotation", "Yrotation", "Xrotation")
        assert all(ch == ("Zrotation", "Yrotation", "Xrotation")
                   for ch, e in zip(sk.channels[1:], sk.end_site[1:]) if not e)
        if CMU_A.exists():  # the real capture's tree: same names, parents and channels
            assert _structure(sk) == _structure(read_bvh(CMU_A).skeleton)


def test_hug_uses_mixamo_names(generated):
    for tag in "AB":
        sk = read_bvh(generated / f"hug_{tag}.bvh").skeleton
        assert all(n.startswith("mixamorig:") for n in sk.names)
        assert set("mixamorig:" + n for n in MIXAMO_REQUIRED) <= set(sk.names)
        mapping = detect_mapping(sk)
        assert mapping["chest"] == "mixamorig:Spine2"
        assert mapping["head_end"] == "mixamorig:HeadTop_End"
        assert mapping["l_shoulder"] == "mixamorig:LeftArm"
        assert mapping["r_foot_end"] == "mixamorig:RightToe_End"


def _stature(path: Path) -> float:
    sk = read_bvh(path).skeleton
    rest = sk.rest_positions()
    return float(rest[:, 1].max() - rest[:, 1].min())


@pytest.mark.parametrize("name", ["headlock", "hug"])
def test_characters_are_person_sized_and_differ(generated, name):
    a, b = (_stature(generated / f"{name}_{t}.bvh") for t in "AB")
    assert a == pytest.approx(175.0, abs=2.5)  # cm, head top to toe tip in the T-pose
    assert 0.90 < b / a < 0.97


@pytest.mark.parametrize("name", NAMES)
def test_generator_pose_is_what_the_file_reproduces(generated, positions, name):
    """The scene's own joint positions equal those read back through detect_mapping + FK."""
    a, b = samples.make_scene(name)
    for posed, read in zip((a, b), positions[name]):
        # 1e-3 cm: the file keeps angles to 1e-6 degrees over chains of ~1 m.
        assert np.abs(posed.canonical() - read).max() < 1e-3


# ---------------------------------------------------------------------------------------
# Motion: moving bodies, feet on the floor

@pytest.mark.parametrize("name", NAMES)
def test_clips_move_all_the_time(positions, name):
    for pos in positions[name]:
        # Mean joint displacement over a third of a second, per frame.
        step = np.linalg.norm(pos[10:] - pos[:-10], axis=-1).mean(axis=1)
        assert np.mean(step > 1.0) >= 0.9, "the body is nearly frozen in too many frames"
        travel = np.linalg.norm(pos - pos[:1], axis=-1).max(axis=0)
        assert np.mean(travel > 3.0) >= 0.75  # most joints move more than 3 cm


@pytest.mark.parametrize("name", NAMES)
def test_feet_stay_on_the_floor(positions, name):
    for tag, pos in zip("AB", positions[name]):
        if name == "piggyback" and tag == "A":  # the rider's feet are off the ground
            assert pos[:, [17, 21], 1].min() > 30.0
            continue
        low = pos[:, :, 1].min(axis=1)
        assert low.min() > -0.5  # cm: nothing below the floor
        # The lower toe tip touches the floor (IK reached the planted foot).
        on_floor = np.abs(pos[:, [17, 21], 1].min(axis=1)) < 1.0
        assert on_floor.mean() >= 0.95, f"{tag}: feet off the floor in frames {np.flatnonzero(~on_floor)}"


@pytest.mark.parametrize("name", NAMES)
def test_motion_is_smooth(generated, positions, name):
    from tangleidx.kinematics import local_rotations
    for tag, pos in zip("AB", positions[name]):
        # No joint jumps: 25 cm per frame is 7.5 m/s, faster than any hand here.
        assert np.linalg.norm(np.diff(pos, axis=0), axis=-1).max() < 25.0
        m = read_bvh(generated / f"{name}_{tag}.bvh")
        L = local_rotations(m.skeleton, m.frames)
        step = np.einsum("fjba,fjbc->fjac", L[:-1], L[1:])
        cos = np.clip((np.trace(step, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
        # No flipping joint frames (a flip turns by ~180 degrees within a frame).
        assert np.degrees(np.arccos(cos)).max() < 90.0, tag


def test_bones_keep_their_lengths(positions):
    for name, pair in positions.items():
        for pos in pair:
            seg = np.linalg.norm(pos[:, body.SEGMENT_END] - pos[:, body.SEGMENT_START], axis=-1)
            change = np.ptp(seg, axis=0) / seg.mean(axis=0)
            if name == "hug":
                # Mixamo's thorax spans two bones (Spine -> Spine1 -> Spine2) that bend.
                assert change.max() < 0.01, name
            else:
                assert change.max() < 1e-5, name  # one rigid BVH bone per segment


# ---------------------------------------------------------------------------------------
# Topology: what each clip is about

def _paths_with(effector: str) -> list[int]:
    return [p for p, n in enumerate(body.PATH_NAMES) if effector in n.split("-")]


def _pairs(paths_a, paths_b) -> np.ndarray:
    return np.array([a * body.N_PATHS + b for a in paths_a for b in paths_b])


def _strong_on(table, pairs) -> np.ndarray:
    """(F,) bool: the frame has an element with |gli| > 0.5 on one of the path pairs."""
    hit = np.isin(table.path_pair, pairs) & (np.abs(table.gli) > 0.5)
    counts = np.add.reduceat(np.append(hit, False).astype(int), table.offsets[:-1])
    return (counts > 0) & (np.diff(table.offsets) > 0)


LEGS = body.path_pair_index("l_foot-r_foot", "l_foot-r_foot")
HOLDS = {  # name -> (holder, first frame of the held phase)
    "headlock": ("A", 42), "headlock_b": ("A", 42), "front_headlock": ("A", 30),
    "headlock_swapped": ("B", 42)}


def test_apart_has_no_tangle(tables, positions):
    pa, pb = positions["apart"]
    gap = np.linalg.norm(pa[:, :, None] - pb[:, None], axis=-1).min()
    assert gap > 200.0  # cm: the two never come within 2 m
    t = tables["apart"]
    assert t.offsets[-1] == 0
    assert np.all(t.mass == 0)


def test_handshake_has_few_or_no_tangles(tables):
    t = tables["handshake"]
    assert np.count_nonzero(np.diff(t.offsets)) <= 0.1 * t.n_frames


@pytest.mark.parametrize("name", sorted(HOLDS))
def test_headlocks_tangle_the_holding_arm_with_the_neck(tables, name):
    holder, start = HOLDS[name]
    t = tables[name]
    arm, neck = _paths_with("r_hand"), _paths_with("head")
    hold = _pairs(arm, neck) if holder == "A" else _pairs(neck, arm)
    # Reversed roles: the held person's arm (paths without the head) round the holder's
    # neck (paths without the holding arm).
    arm_only = [p for p in arm if p not in neck]
    neck_only = [p for p in neck if p not in arm]
    other = _pairs(neck_only, arm_only) if holder == "A" else _pairs(arm_only, neck_only)
    strong = _strong_on(t, hold)
    assert strong[start:].mean() >= 0.9  # held: the arm is round the neck in (almost) every frame
    assert not strong[:5].any()  # the clip starts untangled
    # The legs of the two never tangle, and the roles are not reversed.
    assert not np.isin(t.path_pair, [LEGS]).any()
    assert _strong_on(t, other)[start:].mean() < 0.2


@pytest.mark.parametrize("name", ["piggyback", "walk_assist", "hug"])
def test_carry_assist_and_hug_are_tangled(tables, name):
    t = tables[name]
    start = {"piggyback": 0, "walk_assist": 0, "hug": 40}[name]
    tangled = np.diff(t.offsets) > 0
    assert tangled[start:].mean() >= 0.9
    assert np.abs(t.gli).max() > 0.5


def test_piggyback_and_assist_hang_on_the_carriers_neck(tables):
    """The rider's / the helped person's arm paths wrap the other's head paths."""
    hands = _paths_with("l_hand") + _paths_with("r_hand")
    for name in ("piggyback", "walk_assist"):
        strong = _strong_on(tables[name], _pairs(sorted(set(hands)), _paths_with("head")))
        assert strong.mean() >= 0.9, name


# ---------------------------------------------------------------------------------------
# The wrap, measured without tangleidx's GLI: numeric quadrature of Eq. 1 of the paper

def _quadrature_gli(path_a: np.ndarray, path_b: np.ndarray, n: int = 48) -> np.ndarray:
    """Gauss linking integral of two polylines (F, Ka, 3), (F, Kb, 3) by the midpoint rule
    with n samples per segment."""
    def samples_of(poly):
        s = (np.arange(n) + 0.5) / n
        d = poly[:, 1:] - poly[:, :-1]
        pts = poly[:, :-1, None] + d[:, :, None] * s[:, None]
        return pts.reshape(len(poly), -1, 3), np.repeat(d / n, n, axis=1)
    pa, da = samples_of(path_a)
    pb, db = samples_of(path_b)
    r = pa[:, :, None] - pb[:, None]
    num = np.einsum("fijk,fijk->fij", np.cross(da[:, :, None], db[:, None]), r)
    return (num / np.linalg.norm(r, axis=-1) ** 3).sum(axis=(1, 2)) / (4 * np.pi)


def _path(pos: np.ndarray, name: str) -> np.ndarray:
    p = body.PATH_NAMES.index(name)
    return pos[:, body.PATH_JOINT[p, : body.PATH_LENGTH[p] + 1]]


@pytest.mark.parametrize("name", sorted(HOLDS))
def test_headlock_arm_wraps_the_neck_once(positions, name):
    holder, start = HOLDS[name]
    pa, pb = positions[name]
    hold_pos, held_pos = (pa, pb) if holder == "A" else (pb, pa)
    frames = np.arange(start, len(pa), 4)
    arm = _path(hold_pos[frames], "r_hand-l_foot")
    neck = _path(held_pos[frames], "head-l_foot")
    gli = np.abs(_quadrature_gli(arm, neck))
    # A full wrap of an arm (closed by the holder's trunk) round a long line is about 1.
    assert np.median(gli) == pytest.approx(1.0, abs=0.25)
    assert gli.min() > 0.6
    # The holder's legs are not round the neck.
    legs = _path(hold_pos[frames], "l_foot-r_foot")
    assert np.abs(_quadrature_gli(legs, neck)).max() < 0.3


def test_quadrature_reference_values():
    """The quadrature itself: a unit circle about a long straight line links it once, and
    a far-away segment pair does not."""
    th = np.linspace(0, 2 * np.pi, 65)
    circle = np.stack([np.cos(th), np.sin(th), 0 * th], -1)[None]
    z = np.linspace(-200.0, 200.0, 801)
    line = np.stack([0 * z, 0 * z, z], -1)[None]
    # 0.01: the line's finite length (about 1e-5) and the quadrature's error.
    assert abs(_quadrature_gli(circle, line, n=8)) == pytest.approx(1.0, abs=0.01)
    far = np.array([[[100.0, 0, 0], [101.0, 0, 0]]])
    assert abs(_quadrature_gli(far, line)) < 1e-3


# ---------------------------------------------------------------------------------------
# The posing helpers the clips are built with

from hypothesis import given, settings, strategies as st  # noqa: E402

_vec = st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=3, max_size=3).filter(
    lambda v: np.linalg.norm(v) > 0.1)


@settings(max_examples=60, deadline=None)
@given(_vec, _vec)
def test_swing_turns_one_direction_onto_the_other(u, w):
    R = samples._swing(np.array([u]), np.array([w]))[0]
    u, w = np.array(u) / np.linalg.norm(u), np.array(w) / np.linalg.norm(w)
    assert np.allclose(R @ u, w, atol=1e-9)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
    # Minimal: the axis of rotation is perpendicular to both directions.
    if abs(u @ w) < 0.999:
        axis = np.cross(u, w)
        assert np.allclose(R @ axis, axis, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(_vec, _vec, st.floats(5.0, 40.0), st.floats(5.0, 40.0), st.floats(0.05, 1.5))
def test_two_bone_ik_keeps_lengths_and_reaches(target_dir, pole, l1, l2, frac):
    root = np.zeros((1, 3))
    d = np.array([target_dir]) / np.linalg.norm(target_dir)
    target = d * (abs(l1 - l2) + frac * (l1 + l2 - abs(l1 - l2)))
    mid, end, bend = samples._two_bone(root, target, l1, l2, np.array([pole], float))
    assert abs(np.linalg.norm(bend) - 1.0) < 1e-9 and abs(bend[0] @ (end[0] - root[0])) < 1e-6 * (l1 + l2)
    assert np.linalg.norm(mid - root) == pytest.approx(l1, rel=1e-9)
    assert np.linalg.norm(end - mid) == pytest.approx(l2, rel=1e-9)
    if frac < 0.99:  # in reach: the end lands on the target
        assert np.allclose(end, target, atol=1e-6 * (l1 + l2))
    else:  # out of reach: the end lies on the line towards the target
        assert np.allclose(np.cross(end[0], d[0]), 0.0, atol=1e-6 * (l1 + l2))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-100.0, 100.0, allow_nan=False), min_size=2, max_size=7))
def test_keys_pass_through_the_keys_without_overshoot(values):
    times = np.arange(len(values), dtype=float)
    t = np.linspace(-1.0, len(values), 400)
    y = samples._keys(t, times, values)
    assert np.allclose(samples._keys(times, times, values), values, atol=1e-9)
    # Between two keys the curve stays within them (monotone cubic).
    for i in range(len(values) - 1):
        inside = (t >= times[i]) & (t <= times[i + 1])
        lo, hi = sorted(values[i:i + 2])
        assert np.all(y[inside] >= lo - 1e-9) and np.all(y[inside] <= hi + 1e-9)
