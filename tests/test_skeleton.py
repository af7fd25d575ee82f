"""Tests for tangleidx.skeleton: mapping detection across naming schemes, map files,
canonical positions and the real CMU capture."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tangleidx import body
from tangleidx.bvh_io import Motion, Skeleton, read_bvh, write_bvh
from tangleidx.errors import SkeletonError
from tangleidx.kinematics import forward_kinematics
from tangleidx.skeleton import (Character, canonical_positions, detect_mapping, load_character,
                                load_mapping, normalise_name, unit_hint, validate_mapping)

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
CMU_A = SHARED / "data" / "cmu" / "18_02.bvh"
CMU_B = SHARED / "data" / "cmu" / "19_02.bvh"

CMU_MAPPING = {
    "pelvis": "Hips", "spine": "Spine", "chest": "Spine1", "neck": "Neck1", "head": "Head",
    "head_end": "Head_End",
    "l_shoulder": "LeftArm", "l_elbow": "LeftForeArm", "l_wrist": "LeftHand",
    "l_hand_end": "LeftHandIndex1_End",
    "r_shoulder": "RightArm", "r_elbow": "RightForeArm", "r_wrist": "RightHand",
    "r_hand_end": "RightHandIndex1_End",
    "l_hip": "LeftUpLeg", "l_knee": "LeftLeg", "l_ankle": "LeftFoot", "l_foot_end": "LeftToeBase_End",
    "r_hip": "RightUpLeg", "r_knee": "RightLeg", "r_ankle": "RightFoot",
    "r_foot_end": "RightToeBase_End",
}


# ---------------------------------------------------------------------------------------
# Building synthetic skeletons: a nested spec (name, offset, children); "End Site" entries
# are written as (None, offset, []) and become f"{parent}_End".

def build(spec, scale: float = 1.0) -> Skeleton:
    names, parents, offsets, channels, starts, ends = [], [], [], [], [], []
    col = 0

    def visit(node, parent, parent_name):
        nonlocal col
        name, off, kids = node
        end = name is None
        j = len(names)
        names.append(f"{parent_name}_End" if end else name)
        parents.append(parent)
        offsets.append(np.array(off, float) * scale)
        ch = () if end else ((("Xposition", "Yposition", "Zposition") if parent < 0 else ())
                             + ("Zrotation", "Xrotation", "Yrotation"))
        channels.append(ch); starts.append(col); ends.append(end)
        col += len(ch)
        for k in kids:
            visit(k, j, names[j])

    visit(spec, -1, "")
    return Skeleton(names, np.array(parents), np.array(offsets), channels, np.array(starts),
                    np.array(ends))


def chain(*items):
    """chain(("A", off), ("B", off), ...) -> nested spec A -> B -> ... (last may carry kids)."""
    node = None
    for item in reversed(items):
        name, off = item[0], item[1]
        kids = list(item[2]) if len(item) > 2 else []
        node = (name, off, kids + ([node] if node is not None else []))
    return node


def end(off):
    return (None, off, [])


def arm(side, names, sign, fingers=None):
    """Clavicle (or None) -> upper arm -> forearm -> hand (-> fingers or an End Site)."""
    clav, upper, fore, hand = names
    hand_kids = fingers if fingers is not None else [end((sign * 8, 0, 0))]
    limb = chain((upper, (sign * 4, 0, 0)), (fore, (sign * 28, 0, 0)),
                 (hand, (sign * 25, 0, 0), hand_kids))
    return (clav, (sign * 3, 2, 0), [limb]) if clav else limb


def leg(names, sign, toe=True):
    """upleg -> knee -> ankle (-> toe (-> toe-end joint) -> End Site); without a toe the
    ankle carries the End Site."""
    upleg, knee, ankle = names[:3]
    items = [(upleg, (sign * 9, -6, 0)), (knee, (0, -42, 0))]
    if not toe:
        items.append((ankle, (0, -40, 0), [end((0, -6, 14))]))
    elif len(names) > 4:   # an explicit toe-end joint (Mixamo LeftToe_End)
        items += [(ankle, (0, -40, 0)), (names[3], (0, -6, 12), [(names[4], (0, 0, 6), [end((0, 0, 2))])])]
    else:
        items += [(ankle, (0, -40, 0)), (names[3], (0, -6, 12), [end((0, 0, 6))])]
    return chain(*items)


def mixamo(ns="mixamorig:"):
    def n(x):
        return ns + x

    def fingers(side, sign):
        out = []
        for finger, length in (("Thumb", 3), ("Index", 4), ("Middle", 4.5), ("Ring", 4.2)):
            out.append(chain(*[(n(f"{side}Hand{finger}{k}"), (sign * (2 if k == 1 else length), 0, 0))
                               for k in range(1, 4)],
                             (n(f"{side}Hand{finger}4"), (sign * length, 0, 0), [end((0, 0, 0))])))
        return out

    spine = chain((n("Spine"), (0, 10, 0)), (n("Spine1"), (0, 12, 0)),
                  (n("Spine2"), (0, 13, 0), [
                      chain((n("Neck"), (0, 15, 0)), (n("Head"), (0, 10, 0)),
                            (n("HeadTop_End"), (0, 18, 0), [end((0, 0, 0))])),
                      arm("l", [n("LeftShoulder"), n("LeftArm"), n("LeftForeArm"), n("LeftHand")],
                          1, fingers("Left", 1)),
                      arm("r", [n("RightShoulder"), n("RightArm"), n("RightForeArm"), n("RightHand")],
                          -1, fingers("Right", -1)),
                  ]))
    return (n("Hips"), (0, 95, 0), [
        leg([n("LeftUpLeg"), n("LeftLeg"), n("LeftFoot"), n("LeftToeBase"), n("LeftToe_End")], 1),
        leg([n("RightUpLeg"), n("RightLeg"), n("RightFoot"), n("RightToeBase"), n("RightToe_End")], -1),
        spine])


MIXAMO_MAPPING = {
    "pelvis": "Hips", "spine": "Spine", "chest": "Spine2", "neck": "Neck", "head": "Head",
    "head_end": "HeadTop_End",
    "l_shoulder": "LeftArm", "l_elbow": "LeftForeArm", "l_wrist": "LeftHand",
    "l_hand_end": "LeftHandMiddle4",   # farthest from the wrist; its End Site ties and comes later
    "r_shoulder": "RightArm", "r_elbow": "RightForeArm", "r_wrist": "RightHand",
    "r_hand_end": "RightHandMiddle4",
    "l_hip": "LeftUpLeg", "l_knee": "LeftLeg", "l_ankle": "LeftFoot", "l_foot_end": "LeftToe_End",
    "r_hip": "RightUpLeg", "r_knee": "RightLeg", "r_ankle": "RightFoot", "r_foot_end": "RightToe_End",
}


def plain():
    """Lower-case canonical-ish names, shoulders without clavicles, no toe joints."""
    return ("hips", (0, 100, 0), [
        leg(["l_hip", "l_knee", "l_ankle", None], 1, toe=False),
        leg(["r_hip", "r_knee", "r_ankle", None], -1, toe=False),
        chain(("spine", (0, 10, 0)), ("chest", (0, 20, 0), [
            chain(("neck", (0, 15, 0)), ("head", (0, 10, 0), [end((0, 20, 0))])),
            arm("l", [None, "left_shoulder", "left_elbow", "left_wrist"], 1),
            arm("r", [None, "right_shoulder", "right_elbow", "right_wrist"], -1),
        ])),
    ])


PLAIN_MAPPING = {
    "pelvis": "hips", "spine": "spine", "chest": "chest", "neck": "neck", "head": "head",
    "head_end": "head_End",
    "l_shoulder": "left_shoulder", "l_elbow": "left_elbow", "l_wrist": "left_wrist",
    "l_hand_end": "left_wrist_End",
    "r_shoulder": "right_shoulder", "r_elbow": "right_elbow", "r_wrist": "right_wrist",
    "r_hand_end": "right_wrist_End",
    "l_hip": "l_hip", "l_knee": "l_knee", "l_ankle": "l_ankle", "l_foot_end": "l_ankle_End",
    "r_hip": "r_hip", "r_knee": "r_knee", "r_ankle": "r_ankle", "r_foot_end": "r_ankle_End",
}


def biped():
    """3ds Max Biped names: a 'Bip01' root, clavicles hanging from the neck."""
    b = "Bip01 "
    return ("Bip01", (0, 0, 0), [
        (b + "Pelvis", (0, 95, 0), [
            leg([b + "L Thigh", b + "L Calf", b + "L Foot", b + "L Toe0"], 1),
            leg([b + "R Thigh", b + "R Calf", b + "R Foot", b + "R Toe0"], -1),
            chain((b + "Spine", (0, 10, 0)), (b + "Spine1", (0, 12, 0)), (b + "Spine2", (0, 13, 0)),
                  (b + "Neck", (0, 14, 0), [
                      (b + "Head", (0, 10, 0), [end((0, 18, 0))]),
                      arm("l", [b + "L Clavicle", b + "L UpperArm", b + "L Forearm", b + "L Hand"], 1),
                      arm("r", [b + "R Clavicle", b + "R UpperArm", b + "R Forearm", b + "R Hand"], -1),
                  ])),
        ])])


BIPED_MAPPING = {
    "pelvis": "Bip01 Pelvis", "spine": "Bip01 Spine", "chest": "Bip01 Spine2", "neck": "Bip01 Neck",
    "head": "Bip01 Head", "head_end": "Bip01 Head_End",
    "l_shoulder": "Bip01 L UpperArm", "l_elbow": "Bip01 L Forearm", "l_wrist": "Bip01 L Hand",
    "l_hand_end": "Bip01 L Hand_End",
    "r_shoulder": "Bip01 R UpperArm", "r_elbow": "Bip01 R Forearm", "r_wrist": "Bip01 R Hand",
    "r_hand_end": "Bip01 R Hand_End",
    "l_hip": "Bip01 L Thigh", "l_knee": "Bip01 L Calf", "l_ankle": "Bip01 L Foot",
    "l_foot_end": "Bip01 L Toe0_End",
    "r_hip": "Bip01 R Thigh", "r_knee": "Bip01 R Calf", "r_ankle": "Bip01 R Foot",
    "r_foot_end": "Bip01 R Toe0_End",
}


def ue4():
    """Unreal names with suffixed sides, a root bone on the floor, and an upper chest."""
    return ("root", (0, 0, 0), [("pelvis", (0, 95, 0), [
        leg(["thigh_l", "calf_l", "foot_l", "ball_l"], 1),
        leg(["thigh_r", "calf_r", "foot_r", "ball_r"], -1),
        chain(("spine_01", (0, 10, 0)), ("spine_02", (0, 12, 0)), ("spine_03", (0, 13, 0), [
            chain(("neck_01", (0, 15, 0)), ("head", (0, 10, 0), [end((0, 18, 0))])),
            arm("l", ["clavicle_l", "upperarm_l", "lowerarm_l", "hand_l"], 1),
            arm("r", ["clavicle_r", "upperarm_r", "lowerarm_r", "hand_r"], -1),
        ])),
    ])])


UE4_MAPPING = {
    "pelvis": "pelvis", "spine": "spine_01", "chest": "spine_03", "neck": "neck_01", "head": "head",
    "head_end": "head_End",
    "l_shoulder": "upperarm_l", "l_elbow": "lowerarm_l", "l_wrist": "hand_l",
    "l_hand_end": "hand_l_End",
    "r_shoulder": "upperarm_r", "r_elbow": "lowerarm_r", "r_wrist": "hand_r",
    "r_hand_end": "hand_r_End",
    "l_hip": "thigh_l", "l_knee": "calf_l", "l_ankle": "foot_l", "l_foot_end": "ball_l_End",
    "r_hip": "thigh_r", "r_knee": "calf_r", "r_ankle": "foot_r", "r_foot_end": "ball_r_End",
}


@pytest.mark.parametrize("spec, expected", [
    (mixamo(), {k: "mixamorig:" + v for k, v in MIXAMO_MAPPING.items()}),
    (mixamo(ns="Character1:"), {k: "Character1:" + v for k, v in MIXAMO_MAPPING.items()}),
    (mixamo(ns="mixamorig_"), {k: "mixamorig_" + v for k, v in MIXAMO_MAPPING.items()}),
    (plain(), PLAIN_MAPPING),
    (biped(), BIPED_MAPPING),
    (ue4(), UE4_MAPPING),
], ids=["mixamo", "namespace", "mixamo-underscore", "plain", "biped", "ue4"])
def test_detect_mapping_on_naming_schemes(spec, expected):
    sk = build(spec)
    mapping = detect_mapping(sk)
    assert mapping == expected
    assert list(mapping) == list(body.JOINTS)


def test_common_prefix_is_ignored():
    sk = build(plain())
    sk2 = Skeleton(["Rig_" + n for n in sk.names], sk.parents, sk.offsets, sk.channels,
                   sk.channel_start, sk.end_site)
    assert detect_mapping(sk2) == {k: "Rig_" + v for k, v in PLAIN_MAPPING.items()}


def test_normalise_name():
    assert normalise_name("mixamorig:Left_Fore-Arm") == "leftforearm"
    assert normalise_name("Bip01 L UpperArm") == "lupperarm"
    assert normalise_name("  upperarm.L ") == "upperarml"
    assert normalise_name("LeftHandIndex1_End") == "lefthandindex1end"


def test_unit_hint_follows_the_scale():
    # the Mixamo spec's hips stand 6 + 42 + 40 + 6 = 94 units above its toe tips
    for scale, unit in ((1.0, "cm"), (0.01, "m"), (10.0, "mm"), (0.19, "CMU (~5.6 cm)"),
                        (0.3, "unknown"), (100.0, "unknown")):
        sk = build(mixamo(), scale=scale)
        assert unit_hint(sk, detect_mapping(sk)) == unit, scale


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(["mixamo", "plain", "biped", "ue4"]), st.floats(1e-3, 1e3),
       st.sampled_from(["", "ns:", "a:b:"]))
def test_detection_is_scale_and_namespace_invariant(kind, scale, ns):
    spec = {"mixamo": mixamo, "plain": plain, "biped": biped, "ue4": ue4}[kind]()
    sk = build(spec)
    base = detect_mapping(sk)
    sk2 = build(spec, scale=scale)
    sk2 = Skeleton([ns + n for n in sk2.names], sk2.parents, sk2.offsets, sk2.channels,
                   sk2.channel_start, sk2.end_site)
    assert detect_mapping(sk2) == {k: ns + v for k, v in base.items()}


# ---------------------------------------------------------------------------------------
# Failures of detection

def _drop(spec, name):
    """The spec without the joint ``name`` (and its subtree)."""
    n, off, kids = spec
    return (n, off, [_drop(k, name) for k in kids if k[0] != name])


def test_missing_joints_are_all_listed():
    sk = build(_drop(_drop(mixamo(), "mixamorig:LeftUpLeg"), "mixamorig:Head"))
    with pytest.raises(SkeletonError) as info:
        detect_mapping(sk, "x.bvh")
    msg = str(info.value)
    assert msg.startswith("x.bvh: ") and "\n" not in msg
    assert "not found: head, head_end, l_hip, l_knee, l_ankle, l_foot_end;" in msg
    assert "--skeleton-map" in msg


def test_without_a_head_the_trunk_is_still_found():
    sk = build(_drop(mixamo(), "mixamorig:Head"))
    # only the head and its end are reported: spine, chest and neck come from the arms' branch
    with pytest.raises(SkeletonError, match=r"not found: head, head_end;"):
        detect_mapping(sk)


def test_ambiguous_names_are_refused():
    spec = plain()
    # a second joint normalising to "leftwrist" below the elbow
    spec = _replace(spec, "left_wrist", lambda node: (node[0], node[1],
                                                      node[2] + [("Left_Wrist", (0.01, 0, 0), [])]))
    with pytest.raises(SkeletonError, match="ambiguous skeleton: l_wrist could be any of left_wrist, Left_Wrist"):
        detect_mapping(build(spec))


def _replace(spec, name, fn):
    n, off, kids = spec
    node = (n, off, [_replace(k, name, fn) for k in kids])
    return fn(node) if n == name else node


def test_alias_priority_resolves_same_group_duplicates():
    # "Hips" and "Pelvis" both name the pelvis: the earlier alias (pelvis) wins
    spec = ("Hips", (0, 0, 0), [("Pelvis", (0, 95, 0), plain()[2])])
    mapping = detect_mapping(build(spec))
    assert mapping["pelvis"] == "Pelvis"


# ---------------------------------------------------------------------------------------
# Explicit maps

def test_load_mapping_toml_and_json(tmp_path):
    sk = build(plain())
    toml_file = tmp_path / "map.toml"
    toml_file.write_text("".join(f'{k} = "{v}"\n' for k, v in PLAIN_MAPPING.items()))
    json_file = tmp_path / "map.json"
    json_file.write_text(json.dumps({"mapping": PLAIN_MAPPING}))
    other = tmp_path / "map.txt"
    other.write_text(json.dumps(PLAIN_MAPPING))
    for f in (toml_file, json_file, other):
        assert load_mapping(f, sk) == PLAIN_MAPPING
    nested = tmp_path / "nested.toml"
    nested.write_text("[mapping]\n" + "".join(f'{k} = "{v}"\n' for k, v in PLAIN_MAPPING.items()))
    assert load_mapping(nested) == PLAIN_MAPPING


@pytest.mark.parametrize("content, fragments", [
    ('pelvis = "hips"\nbelly = "x"\nfoo = "y"\n', ["unknown canonical joints in the map: belly, foo"]),
    ('pelvis = "Hipz"\nhead = "Haed"\n', ["not in the skeleton: Hipz, Haed"]),
    ('pelvis = "hips"\nspine = "hips"\n', ["same source joint 'hips' to pelvis and spine"]),
    ('pelvis = 3\n', ["must be joint names", "pelvis"]),
    ('pelvis = ["hips"]\n', ["not tables", "pelvis"]),
    ('pelvis = "hips\n', ["not valid TOML"]),
    ('pelvis hips\n', ["not valid TOML"]),
    ('[pelvis]\nx = "hips"\n', ["not tables", "pelvis"]),
])
def test_load_mapping_errors(tmp_path, content, fragments):
    f = tmp_path / "bad.toml"
    f.write_text(content)
    with pytest.raises(SkeletonError) as info:
        load_mapping(f, build(plain()))
    msg = str(info.value)
    assert msg.startswith(f"{f}: ") and "\n" not in msg
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_load_mapping_missing_file(tmp_path):
    with pytest.raises(SkeletonError, match="skeleton map not found"):
        load_mapping(tmp_path / "none.toml")
    j = tmp_path / "list.json"
    j.write_text("[1, 2]")
    with pytest.raises(SkeletonError, match="must be a table"):
        load_mapping(j)


def test_validate_mapping_catches_broken_bodies():
    sk = build(plain())
    swapped = dict(PLAIN_MAPPING, l_elbow="left_wrist", l_wrist="left_elbow")
    with pytest.raises(SkeletonError, match=r"do not follow the body tree: l_wrist \(left_elbow is not below left_wrist\)"):
        validate_mapping(sk, swapped)
    mx = build(mixamo(ns=""))
    crossed = dict(MIXAMO_MAPPING, l_hand_end="RightHandIndex4")
    with pytest.raises(SkeletonError, match=r"l_hand_end \(RightHandIndex4 is not below LeftHand\)"):
        validate_mapping(mx, crossed)
    with pytest.raises(SkeletonError, match="missing canonical joints: neck"):
        validate_mapping(sk, {k: v for k, v in PLAIN_MAPPING.items() if k != "neck"})


def _write(tmp_path, spec, name="c.bvh", n_frames=4):
    sk = build(spec)
    rng = np.random.default_rng(5)
    frames = rng.uniform(-30, 30, (n_frames, sk.n_channels))
    return write_bvh(tmp_path / name, Motion(sk, frames, 1 / 60))


def test_load_character_with_partial_and_full_maps(tmp_path):
    p = _write(tmp_path, mixamo())
    auto = load_character(p)
    assert isinstance(auto, Character) and auto.n_frames == 4
    assert auto.mapping["l_hand_end"] == "mixamorig:LeftHandMiddle4"
    assert auto.unit_hint == "cm"
    assert abs(auto.frame_time - 1 / 60) < 1e-9           # '%.9g' in the file
    # a partial map fixes one joint, the rest is detected around it
    part = tmp_path / "part.json"
    part.write_text(json.dumps({"l_hand_end": "mixamorig:LeftHandIndex4"}))
    c = load_character(p, part)
    assert c.mapping == dict(auto.mapping, l_hand_end="mixamorig:LeftHandIndex4")
    J = body.JOINT_INDEX["l_hand_end"]
    sk = c.motion.skeleton
    fk = forward_kinematics(sk, c.motion.frames)
    np.testing.assert_array_equal(c.positions[:, J], fk[:, sk.index("mixamorig:LeftHandIndex4")])
    # a full map given as a dict is used as is
    full = load_character(p, dict(auto.mapping))
    np.testing.assert_array_equal(full.positions, auto.positions)
    with pytest.raises(SkeletonError, match="not in the skeleton: Nope"):
        load_character(p, {"head": "Nope"})


def test_canonical_positions_gather_fk(tmp_path):
    p = _write(tmp_path, ue4())
    mo = read_bvh(p)
    mapping = detect_mapping(mo.skeleton, p)
    pos = canonical_positions(mo, mapping)
    fk = forward_kinematics(mo.skeleton, mo.frames)
    assert pos.shape == (4, 22, 3)
    for c in body.JOINTS:
        np.testing.assert_array_equal(pos[:, body.JOINT_INDEX[c]], fk[:, mo.skeleton.index(mapping[c])])
    with pytest.raises(SkeletonError, match="missing canonical joints: pelvis"):
        canonical_positions(mo, {k: v for k, v in mapping.items() if k != "pelvis"})


# ---------------------------------------------------------------------------------------
# The real capture

@pytest.fixture(scope="module")
def cmu_pair():
    if not (CMU_A.exists() and CMU_B.exists()):
        pytest.skip(f"shared CMU capture not found under {CMU_A.parent}")
    return load_character(CMU_A), load_character(CMU_B)


def test_cmu_mapping_and_positions(cmu_pair):
    a, b = cmu_pair
    for c in (a, b):
        assert c.mapping == CMU_MAPPING
        assert c.positions.shape == (76, 22, 3) and np.isfinite(c.positions).all()
        assert c.motion.skeleton.n_joints == 38          # 31 joints + 7 End Sites
        assert c.unit_hint == "CMU (~5.6 cm)"
        assert abs(c.frame_time - 0.0333333) < 1e-12
    # README: the hips stand about 18 units high (Y up); frame 0 is the calibration pose
    assert 17.0 < a.positions[0, body.JOINT_INDEX["pelvis"], 1] < 19.0
    assert 17.0 < b.positions[0, body.JOINT_INDEX["pelvis"], 1] < 19.0


def test_cmu_right_hands_meet(cmu_pair):
    a, b = cmu_pair
    J = body.JOINT_INDEX
    d = {(x, y): np.linalg.norm(a.positions[:, J[x]] - b.positions[:, J[y]], axis=1)
         for x in ("l_hand_end", "r_hand_end") for y in ("l_hand_end", "r_hand_end")}
    closest = d[("r_hand_end", "r_hand_end")]
    # README: fingertips about 4 units apart at the closest (a handshake)
    assert 3.0 < closest.min() < 5.0
    assert 20 < int(closest.argmin()) < 60                # mid-capture, not the T-pose
    assert closest.min() < min(v.min() for k, v in d.items() if k != ("r_hand_end", "r_hand_end"))
    assert closest[0] > 20.0                             # apart at the start


def test_cmu_partial_map_override(cmu_pair, tmp_path):
    m = tmp_path / "thumb.toml"
    m.write_text('l_hand_end = "LThumb_End"\n')
    c = load_character(CMU_A, m)
    assert c.mapping == dict(CMU_MAPPING, l_hand_end="LThumb_End")
    bad = tmp_path / "neck.toml"
    bad.write_text('neck = "Neck"\n')   # cgspeed Neck sits on Spine1: zero-length lower neck
    with pytest.raises(SkeletonError, match=r"zero length in the rest pose: lower_neck \(Spine1->Neck\)"):
        load_character(CMU_A, bad)


def test_canonical_names_map_to_themselves():
    """A skeleton named with the canonical names (End Sites named <parent>_End)."""
    kids = {}
    for c, p in body.PARENT.items():
        kids.setdefault(p, []).append(c)
    offsets = {"spine": (0, 10, 0), "chest": (0, 12, 0), "neck": (0, 14, 0), "head": (0, 10, 0),
               "head_end": (0, 18, 0), "l_shoulder": (15, 0, 0), "l_elbow": (28, 0, 0),
               "l_wrist": (25, 0, 0), "l_hand_end": (8, 0, 0), "l_hip": (9, -6, 0),
               "l_knee": (0, -42, 0), "l_ankle": (0, -40, 0), "l_foot_end": (0, -6, 14)}
    offsets.update({"r" + k[1:]: (-x, y, z) for k, (x, y, z) in offsets.items() if k[:2] == "l_"})

    def node(c):
        return (c, offsets.get(c, (0, 95, 0)), [node(k) for k in kids.get(c, [])])

    mapping = detect_mapping(build(node("pelvis")))
    assert mapping == {c: c for c in body.JOINTS}


def test_the_examples_in_the_docs_parse(tmp_path):
    doc = Path(__file__).resolve().parents[1] / "docs" / "SKELETONS.md"
    text = doc.read_text()
    blocks = {}
    for lang in ("toml", "json"):
        start = text.index(f"```{lang}\n") + len(lang) + 4
        blocks[lang] = text[start:text.index("```", start)]
    t = tmp_path / "m.toml"
    t.write_text(blocks["toml"])
    assert load_mapping(t) == {"neck": "Neck1", "l_hand_end": "LThumb_End"}
    j = tmp_path / "m.json"
    j.write_text(blocks["json"])
    full = load_mapping(j)
    assert list(full) == list(body.JOINTS)
    assert full["l_hand_end"] == "MiddleFinger3_L_End"


def test_names_with_spaces_survive_a_file_round_trip(tmp_path):
    p = _write(tmp_path, biped(), "biped.bvh")
    c = load_character(p)
    assert c.mapping == BIPED_MAPPING
    assert c.unit_hint == "cm"        # hips 6 + 42 + 40 + 6 = 94 units above the toe tips
