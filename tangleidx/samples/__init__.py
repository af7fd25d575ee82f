"""Synthetic two-person sample clips: choreography -> joint rotations -> BVH files.

In: nothing but the choreography written in this module (no randomness, no outside data).
Out: pairs of BVH files ``<name>_A.bvh`` / ``<name>_B.bvh`` sharing one world frame and one
clock (30 fps, centimetres, Y up), written by :func:`generate` or by
``python -m tangleidx.samples OUT_DIR`` (its ``__main__``); the clips are :data:`SCENES`. The
same code gives the same bytes on every run. How a clip is made (rigs, IK, Euler channels):
docs/MODULES.md ("samples"); the clips: docs/SAMPLES.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .. import body as _body
from ..bvh_io import Motion, Skeleton, write_bvh
from ..kinematics import axis_rotation, frames_from_local, slerp_rotations

__all__ = ["FPS", "SCENES", "Rig", "Body", "cmu_rig", "mixamo_rig", "make_scene", "generate"]

#: Frames per second of every clip.
FPS = 30
FRAME_TIME = 1.0 / FPS
_UP = np.array([0.0, 1.0, 0.0])


# ---------------------------------------------------------------------------------------
# Small vectorised geometry helpers (angles in degrees, lengths in cm)

def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _rx(a) -> np.ndarray:
    return axis_rotation("X", a)


def _ry(a) -> np.ndarray:
    return axis_rotation("Y", a)


def _rz(a) -> np.ndarray:
    return axis_rotation("Z", a)


def _apply(R: np.ndarray, v) -> np.ndarray:
    """``R @ v`` for stacks: R (..., 3, 3), v (..., 3), (3,) or three components that
    may each be a scalar or an array over the stack."""
    if isinstance(v, (list, tuple)):
        v = np.stack([np.broadcast_to(np.asarray(c, float), R.shape[:-2]) for c in v], axis=-1)
    return np.einsum("...ab,...b->...a", R, np.broadcast_to(v, R.shape[:-1]))


def _perpendicular(u: np.ndarray) -> np.ndarray:
    """Unit vectors (..., 3) perpendicular to the unit vectors u."""
    helper = np.where(np.abs(u[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    return _unit(np.cross(u, helper))


def _swing(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Minimal rotations (..., 3, 3) taking the directions u onto the directions w.

    Axis-angle form (axis u x w, angle atan2(|u x w|, u . w)), accurate also near the
    parallel and antiparallel cases; antiparallel directions get a half turn about an axis
    perpendicular to u.
    """
    u, w = np.broadcast_arrays(_unit(u), _unit(w))
    k = np.cross(u, w)
    sin = np.linalg.norm(k, axis=-1)
    cos = np.sum(u * w, axis=-1)
    axis = np.where((sin > 1e-12)[..., None], k / np.maximum(sin, 1e-300)[..., None],
                    _perpendicular(u))
    angle = np.arctan2(sin, cos)
    K = np.zeros(axis.shape + (3,))
    K[..., 0, 1], K[..., 0, 2] = -axis[..., 2], axis[..., 1]
    K[..., 1, 0], K[..., 1, 2] = axis[..., 2], -axis[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -axis[..., 1], axis[..., 0]
    return (np.eye(3) + np.sin(angle)[..., None, None] * K
            + (1.0 - np.cos(angle))[..., None, None] * (K @ K))


def _frame(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """Orthonormal frames (..., 3, 3) with columns (p, s orthogonalised to p, p x s)."""
    p = _unit(primary)
    s = np.asarray(secondary, dtype=np.float64)
    s = s - np.sum(s * p, axis=-1, keepdims=True) * p
    s = _unit(s)
    return np.stack([p, s, np.cross(p, s)], axis=-1)


def _two_bone(root: np.ndarray, target: np.ndarray, l1: float, l2: float,
              pole: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two-bone IK: middle joint (F, 3), end (F, 3) and bend direction (F, 3) from root,
    end target and pole.

    The end lands on the target when it is in reach, else on the line towards it; the
    middle joint bends towards ``pole`` (a direction): it lies off the root-end line in the
    unit direction ``bend``, the pole's part perpendicular to that line.
    """
    d = target - root
    dist = np.linalg.norm(d, axis=-1)
    reach = np.clip(dist, abs(l1 - l2) + 1e-3, (l1 + l2) * (1.0 - 1e-4))
    axis = _unit(d)
    cos_a = (l1 * l1 + reach * reach - l2 * l2) / (2.0 * l1 * reach)
    sin_a = np.sqrt(np.clip(1.0 - cos_a * cos_a, 0.0, 1.0))
    bend = pole - np.sum(pole * axis, axis=-1, keepdims=True) * axis
    # A pole along the limb says nothing: bend towards any perpendicular direction.
    weak = np.linalg.norm(bend, axis=-1) < 1e-6 * np.maximum(np.linalg.norm(pole, axis=-1), 1e-300)
    bend = np.where(weak[:, None], _perpendicular(axis), _unit(bend))
    mid = root + l1 * (cos_a[:, None] * axis + sin_a[:, None] * bend)
    return mid, root + reach[:, None] * axis, bend


def _smooth(x) -> np.ndarray:
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def _ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """0 before t0, 1 after t1, C2-smooth in between."""
    return _smooth((t - t0) / (t1 - t0))


def _keys(t: np.ndarray, times: Sequence[float], values) -> np.ndarray:
    """Monotone cubic (PCHIP) interpolation of ``values`` (K, ...) at ``times``, flat at the
    ends and held constant outside: no overshoot between keys."""
    times = np.asarray(times, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    shape = (-1,) + (1,) * (v.ndim - 1)
    h = np.diff(times).reshape(shape)
    d = np.diff(v, axis=0) / h
    m = np.zeros_like(v)
    if len(times) > 2:
        h0, h1, d0, d1 = h[:-1], h[1:], d[:-1], d[1:]
        w1, w2 = 2.0 * h1 + h0, h1 + 2.0 * h0
        same = d0 * d1 > 0
        safe0, safe1 = np.where(same, d0, 1.0), np.where(same, d1, 1.0)
        m[1:-1] = np.where(same, (w1 + w2) / (w1 / safe0 + w2 / safe1), 0.0)
    tc = np.clip(t, times[0], times[-1])
    i = np.clip(np.searchsorted(times, tc, side="right") - 1, 0, len(times) - 2)
    hi = (times[i + 1] - times[i]).reshape(shape)
    s = ((tc - times[i]) / (times[i + 1] - times[i])).reshape(shape)
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * v[i] + h10 * hi * m[i] + h01 * v[i + 1] + h11 * hi * m[i + 1]


def _wave(t: np.ndarray, amp: float, freq: float, phase: float = 0.0) -> np.ndarray:
    return amp * np.sin(2.0 * np.pi * (freq * t + phase))


def _xz(x, z, y=0.0) -> np.ndarray:
    x, y, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(z, float))
    return np.stack([x, y, z], axis=-1)


# ---------------------------------------------------------------------------------------
# Rigs

@dataclass(frozen=True)
class Rig:
    """A character's BVH skeleton (T-pose, cm) and the roles of its joints.

    Attributes:
        skeleton: the joint tree; rotation channels on every joint, positions on the root.
        canon: canonical joint (``body.JOINTS``) -> rig joint at that place.
        spine: (joint, weight) pairs that share the spine bend, root side first.
        neck: (joint, weight) pairs that share the neck bend.
        head: the joint that turns the head.
        chest: the joint whose world rotation is the chest frame (parent of the clavicles).
        limbs: per limb ``"l_arm"``, ``"r_arm"``, ``"l_leg"``, ``"r_leg"``: the joints
            ``(upper, lower, end, tip)`` - e.g. shoulder, elbow, wrist joints and the hand's
            tip descendant that the wrist joint aims at.
    """

    skeleton: Skeleton
    canon: dict
    spine: tuple
    neck: tuple
    head: str
    chest: str
    limbs: dict

    def joint(self, name: str) -> int:
        return self.skeleton.index(name)

    def rest_vector(self, joint: str, descendant: str) -> np.ndarray:
        """Rest-pose vector (3,) from ``joint`` to ``descendant`` (cm)."""
        sk = self.skeleton
        j, d = sk.index(joint), sk.index(descendant)
        v = np.zeros(3)
        while d != j:
            if d < 0:
                raise ValueError(f"{descendant} is not below {joint}")
            v += sk.offsets[d]
            d = int(sk.parents[d])
        return v

    def length(self, joint: str, descendant: str) -> float:
        return float(np.linalg.norm(self.rest_vector(joint, descendant)))

    @property
    def standing_height(self) -> float:
        """Height of the root above the floor in the rest pose (toe tips at y = 0)."""
        up, _, _, tip = self.limbs["l_leg"]
        return -float(self.rest_vector(self.skeleton.names[0], tip)[1])


def _build_skeleton(spec: list, order: str) -> Skeleton:
    """Skeleton from (name, parent, offset, kind) rows; kind 'root', 'joint' or 'end'."""
    names, parents, offsets, channels, starts, ends = [], [], [], [], [], []
    rot = tuple(f"{a}rotation" for a in order)
    col = 0
    for name, parent, offset, kind in spec:
        names.append(name)
        parents.append(-1 if parent is None else names.index(parent))
        offsets.append(offset)
        ch = (("Xposition", "Yposition", "Zposition") + rot if kind == "root"
              else () if kind == "end" else rot)
        channels.append(ch)
        starts.append(col)
        col += len(ch)
        ends.append(kind == "end")
    return Skeleton(names=names, parents=np.array(parents), offsets=np.array(offsets, float),
                    channels=channels, channel_start=np.array(starts), end_site=np.array(ends))


def cmu_rig(scale: float = 1.0, hips: float = 1.0, arms: float = 1.0) -> Rig:
    """A cgspeed-structured CMU skeleton (31 joints, 96 channels, Z Y X rotations).

    ``scale`` 1 is a 175 cm person; ``hips`` and ``arms`` scale hip width and arm length on
    top of that. The hierarchy copies the cgspeed conversion's (zero-length LHipJoint,
    LowerBack, Neck, LeftShoulder, LeftFingerBase, LThumb joints included).
    """
    s, h, a = scale, scale * hips, scale * arms
    spec = [("Hips", None, (0, 0, 0), "root")]
    for side, sx, name in ((+1, "Left", "L"), (-1, "Right", "R")):
        spec += [
            (f"{name}HipJoint", "Hips", (0, 0, 0), "joint"),
            (f"{sx}UpLeg", f"{name}HipJoint", (side * 8.5 * h, -6.0 * s, 2.0 * s), "joint"),
            (f"{sx}Leg", f"{sx}UpLeg", (0, -43.0 * s, 0), "joint"),
            (f"{sx}Foot", f"{sx}Leg", (0, -41.0 * s, 0), "joint"),
            (f"{sx}ToeBase", f"{sx}Foot", (0, -7.0 * s, 12.0 * s), "joint"),
            (f"{sx}ToeBase_End", f"{sx}ToeBase", (0, 0, 5.0 * s), "end"),
        ]
    spec += [
        ("LowerBack", "Hips", (0, 0, 0), "joint"),
        ("Spine", "LowerBack", (0, 13.0 * s, -1.5 * s), "joint"),
        ("Spine1", "Spine", (0, 25.0 * s, 0.5 * s), "joint"),
        ("Neck", "Spine1", (0, 0, 0), "joint"),
        ("Neck1", "Neck", (0, 10.0 * s, 1.5 * s), "joint"),
        ("Head", "Neck1", (0, 10.0 * s, 1.0 * s), "joint"),
        ("Head_End", "Head", (0, 20.0 * s, 0.5 * s), "end"),
    ]
    for side, sx, t in ((+1, "Left", "L"), (-1, "Right", "R")):
        spec += [
            (f"{sx}Shoulder", "Spine1", (0, 0, 0), "joint"),
            (f"{sx}Arm", f"{sx}Shoulder", (side * 17.0 * s, 8.0 * s, -2.0 * s), "joint"),
            (f"{sx}ForeArm", f"{sx}Arm", (side * 29.0 * a, 0, 0), "joint"),
            (f"{sx}Hand", f"{sx}ForeArm", (side * 26.0 * a, 0, 0), "joint"),
            (f"{sx}FingerBase", f"{sx}Hand", (0, 0, 0), "joint"),
            (f"{sx}HandIndex1", f"{sx}FingerBase", (side * 9.0 * a, 0, 0), "joint"),
            (f"{sx}HandIndex1_End", f"{sx}HandIndex1", (side * 8.0 * a, 0, 0), "end"),
            (f"{t}Thumb", f"{sx}Hand", (0, 0, 0), "joint"),
            (f"{t}Thumb_End", f"{t}Thumb", (side * 4.0 * a, 0, 4.0 * a), "end"),
        ]
    # cgspeed file order: legs, then the spine with the neck before the arms.
    skeleton = _build_skeleton(_order_like_parents(spec), "ZYX")
    canon = {"pelvis": "Hips", "spine": "Spine", "chest": "Spine1", "neck": "Neck1",
             "head": "Head", "head_end": "Head_End"}
    limbs = {}
    for side, sx, t in (("l", "Left", "L"), ("r", "Right", "R")):
        canon.update({f"{side}_shoulder": f"{sx}Arm", f"{side}_elbow": f"{sx}ForeArm",
                      f"{side}_wrist": f"{sx}Hand", f"{side}_hand_end": f"{sx}HandIndex1_End",
                      f"{side}_hip": f"{sx}UpLeg", f"{side}_knee": f"{sx}Leg",
                      f"{side}_ankle": f"{sx}Foot", f"{side}_foot_end": f"{sx}ToeBase_End"})
        limbs[f"{side}_arm"] = (f"{sx}Arm", f"{sx}ForeArm", f"{sx}Hand", f"{sx}HandIndex1_End")
        limbs[f"{side}_leg"] = (f"{sx}UpLeg", f"{sx}Leg", f"{sx}Foot", f"{sx}ToeBase_End")
    return Rig(skeleton=skeleton, canon=canon,
               spine=(("LowerBack", 0.4), ("Spine", 0.4), ("Spine1", 0.2)),
               neck=(("Neck", 0.5), ("Neck1", 0.5)), head="Head", chest="Spine1", limbs=limbs)


def mixamo_rig(scale: float = 1.0, hips: float = 1.0, arms: float = 1.0) -> Rig:
    """A Mixamo-named skeleton (``mixamorig:`` prefix, index and thumb finger chains, Z X Y
    rotations). ``scale`` 1 is a 175 cm person."""
    s, h, a = scale, scale * hips, scale * arms
    m = "mixamorig:"
    spec = [
        (m + "Hips", None, (0, 0, 0), "root"),
        (m + "Spine", m + "Hips", (0, 10.0 * s, 0.5 * s), "joint"),
        (m + "Spine1", m + "Spine", (0, 12.0 * s, 0), "joint"),
        (m + "Spine2", m + "Spine1", (0, 13.5 * s, 0), "joint"),
        (m + "Neck", m + "Spine2", (0, 14.0 * s, 1.0 * s), "joint"),
        (m + "Head", m + "Neck", (0, 9.0 * s, 1.5 * s), "joint"),
        (m + "HeadTop_End", m + "Head", (0, 19.5 * s, 1.0 * s), "joint"),
        (m + "HeadTop_End_End", m + "HeadTop_End", (0, 1.0 * s, 0), "end"),
    ]
    for side, sx in ((+1, "Left"), (-1, "Right")):
        hand = f"{m}{sx}Hand"
        spec += [
            (f"{m}{sx}Shoulder", m + "Spine2", (side * 6.0 * s, 10.0 * s, -1.0 * s), "joint"),
            (f"{m}{sx}Arm", f"{m}{sx}Shoulder", (side * 11.0 * s, 0, -1.0 * s), "joint"),
            (f"{m}{sx}ForeArm", f"{m}{sx}Arm", (side * 28.5 * a, 0, 0), "joint"),
            (hand, f"{m}{sx}ForeArm", (side * 26.0 * a, 0, 0), "joint"),
        ]
        prev = hand
        for k, length in enumerate((9.0, 3.5, 2.5, 2.0), 1):
            spec.append((f"{m}{sx}HandIndex{k}", prev, (side * length * a, 0, 0), "joint"))
            prev = f"{m}{sx}HandIndex{k}"
        spec.append((prev + "_End", prev, (side * 1.0 * a, 0, 0), "end"))
        prev = hand
        for k, off in enumerate(((2.5, -1.0, 2.5), (2.0, 0, 2.0), (1.8, 0, 1.8), (1.5, 0, 1.5)), 1):
            spec.append((f"{m}{sx}HandThumb{k}", prev,
                         (side * off[0] * a, off[1] * a, off[2] * a), "joint"))
            prev = f"{m}{sx}HandThumb{k}"
        spec.append((prev + "_End", prev, (side * 0.8 * a, 0, 0.8 * a), "end"))
    for side, sx in ((+1, "Left"), (-1, "Right")):
        spec += [
            (f"{m}{sx}UpLeg", m + "Hips", (side * 9.0 * h, -6.0 * s, 0.5 * s), "joint"),
            (f"{m}{sx}Leg", f"{m}{sx}UpLeg", (0, -43.0 * s, 0), "joint"),
            (f"{m}{sx}Foot", f"{m}{sx}Leg", (0, -41.0 * s, 0), "joint"),
            (f"{m}{sx}ToeBase", f"{m}{sx}Foot", (0, -7.0 * s, 12.0 * s), "joint"),
            (f"{m}{sx}Toe_End", f"{m}{sx}ToeBase", (0, 0, 5.0 * s), "joint"),
            (f"{m}{sx}Toe_End_End", f"{m}{sx}Toe_End", (0, 0, 1.0 * s), "end"),
        ]
    skeleton = _build_skeleton(_order_like_parents(spec), "ZXY")
    canon = {"pelvis": m + "Hips", "spine": m + "Spine", "chest": m + "Spine2",
             "neck": m + "Neck", "head": m + "Head", "head_end": m + "HeadTop_End"}
    limbs = {}
    for side, sx in (("l", "Left"), ("r", "Right")):
        canon.update({f"{side}_shoulder": f"{m}{sx}Arm", f"{side}_elbow": f"{m}{sx}ForeArm",
                      f"{side}_wrist": f"{m}{sx}Hand", f"{side}_hand_end": f"{m}{sx}HandIndex4_End",
                      f"{side}_hip": f"{m}{sx}UpLeg", f"{side}_knee": f"{m}{sx}Leg",
                      f"{side}_ankle": f"{m}{sx}Foot", f"{side}_foot_end": f"{m}{sx}Toe_End"})
        limbs[f"{side}_arm"] = (f"{m}{sx}Arm", f"{m}{sx}ForeArm", f"{m}{sx}Hand",
                                f"{m}{sx}HandIndex4_End")
        limbs[f"{side}_leg"] = (f"{m}{sx}UpLeg", f"{m}{sx}Leg", f"{m}{sx}Foot",
                                f"{m}{sx}Toe_End")
    return Rig(skeleton=skeleton, canon=canon,
               spine=((m + "Spine", 0.35), (m + "Spine1", 0.35), (m + "Spine2", 0.3)),
               neck=((m + "Neck", 1.0),), head=m + "Head", chest=m + "Spine2", limbs=limbs)


def _order_like_parents(spec: list) -> list:
    """Depth-first order (children in the order listed), as a BVH file writes joints."""
    children: dict = {}
    for row in spec:
        children.setdefault(row[1], []).append(row)
    out = []

    def visit(row):
        out.append(row)
        for child in children.get(row[0], []):
            visit(child)

    for root in children[None]:
        visit(root)
    return out


# ---------------------------------------------------------------------------------------
# Posing one character over F frames

def _continuous_euler(angles: np.ndarray) -> np.ndarray:
    """Pick, frame by frame, between the two Euler triples of each rotation so the curves
    jump least (F, 3) degrees.

    Three distinct axes give every rotation two triples, (a, b, c) and
    (a + 180, 180 - b, c + 180). The change from one frame to the next is the same within a
    branch whichever branch it is, so "switch here" is decided per frame (switch where the
    other branch is nearer the previous frame) and the branch is the parity of the switches
    so far: no loop over frames.
    """
    alt = np.stack([angles[:, 0] + 180.0, 180.0 - angles[:, 1], angles[:, 2] + 180.0], axis=-1)

    def gap(x, y):
        return np.abs((x - y + 180.0) % 360.0 - 180.0).sum(axis=-1)

    switch = np.zeros(len(angles), dtype=bool)
    switch[1:] = gap(alt[1:], angles[:-1]) < gap(angles[1:], angles[:-1]) - 1e-9
    branch = (np.cumsum(switch) % 2).astype(bool)
    return np.where(branch[:, None], alt, angles)


class Body:
    """World-space posing of one rig over ``n_frames`` frames.

    World rotations are set joint by joint (torso first, then limbs); a joint that is never
    set keeps its parent's orientation (identity local rotation). Positions are forward
    kinematics of what is set so far, so a limb can be placed after its shoulder is known.
    """

    def __init__(self, rig: Rig, n_frames: int):
        self.rig = rig
        self.n = int(n_frames)
        self._world: dict[int, np.ndarray] = {}
        self._root = np.zeros((self.n, 3))
        self.yaw = np.zeros(self.n)
        #: limb -> (F,) distance (cm) by which its IK target was out of reach, 0 if reached.
        self.reach_error: dict[str, np.ndarray] = {}

    @property
    def root(self) -> np.ndarray:
        """Root (pelvis) position (F, 3), cm."""
        return self._root

    # -- low level ---------------------------------------------------------------------
    def world(self, joint) -> np.ndarray:
        """World rotation (F, 3, 3) of a joint (name or index)."""
        j = joint if isinstance(joint, (int, np.integer)) else self.rig.joint(joint)
        while j not in self._world:
            j = int(self.rig.skeleton.parents[j])
            if j < 0:
                return np.broadcast_to(np.eye(3), (self.n, 3, 3))
        return self._world[j]

    def position(self, joint) -> np.ndarray:
        """World position (F, 3) of a joint (name or index), cm."""
        sk = self.rig.skeleton
        j = joint if isinstance(joint, (int, np.integer)) else sk.index(joint)
        chain = []
        while j > 0:
            chain.append(j)
            j = int(sk.parents[j])
        p = self._root.copy()
        for k in reversed(chain):
            p = p + _apply(self.world(int(sk.parents[k])), sk.offsets[k])
        return p

    def canon(self, name: str) -> np.ndarray:
        """World position (F, 3) of a canonical joint (``body.JOINTS`` name)."""
        return self.position(self.rig.canon[name])

    def canonical(self) -> np.ndarray:
        """All canonical joint positions, (F, 22, 3) in ``body.JOINTS`` order."""
        return np.stack([self.canon(n) for n in _body.JOINTS], axis=1)

    def set_world(self, joint: str, R: np.ndarray) -> None:
        self._world[self.rig.joint(joint)] = np.broadcast_to(R, (self.n, 3, 3)).copy()

    def aim(self, joint: str, tip: str, target: np.ndarray) -> None:
        """Swing ``joint`` so that its descendant ``tip`` lies towards ``target`` (F, 3)."""
        j = self.rig.joint(joint)
        parent_R = self.world(int(self.rig.skeleton.parents[j]))
        rest = _apply(parent_R, _unit(self.rig.rest_vector(joint, tip)))
        want = _unit(target - self.position(j))
        self.set_world(joint, _swing(rest, want) @ parent_R)

    def orient(self, joint: str, tip: str, direction: np.ndarray, rest_secondary,
               secondary: np.ndarray) -> None:
        """World rotation of ``joint`` taking its rest vector to ``tip`` onto ``direction``
        and the rest vector ``rest_secondary`` as near ``secondary`` as it allows."""
        rest = _frame(self.rig.rest_vector(joint, tip), np.asarray(rest_secondary, float))
        self.set_world(joint, _frame(direction, secondary) @ rest.T)

    # -- torso -------------------------------------------------------------------------
    def torso(self, root: np.ndarray, yaw, pitch=0.0, roll=0.0, spine=(0.0, 0.0, 0.0),
              neck=(0.0, 0.0, 0.0), head=(0.0, 0.0, 0.0)) -> None:
        """Root position (F, 3) and torso angles (degrees, scalars or (F,) arrays).

        ``yaw`` turns about +Y (0 faces +Z); ``pitch`` > 0 tips the pelvis forward, ``roll``
        > 0 tips it towards the character's right. ``spine``, ``neck`` and ``head`` are
        (flex forward, bend to the right, twist to the left) shared out over the rig's
        joints of that part.
        """
        n = self.n
        self._root = np.broadcast_to(np.asarray(root, float), (n, 3)).copy()
        f = lambda a: np.broadcast_to(np.asarray(a, float), (n,))  # noqa: E731
        self.yaw = f(yaw).copy()
        self.set_world(self.rig.skeleton.names[0], _ry(f(yaw)) @ _rx(f(pitch)) @ _rz(f(roll)))
        for part, angles in ((self.rig.spine, spine), (self.rig.neck, neck),
                             (((self.rig.head, 1.0),), head)):
            flex, side, twist = (f(a) for a in angles)
            for joint, w in part:
                j = self.rig.joint(joint)
                local = _ry(w * twist) @ _rz(w * side) @ _rx(w * flex)
                self._world[j] = self.world(int(self.rig.skeleton.parents[j])) @ local

    def frame(self, joint: str | None = None) -> np.ndarray:
        """World rotation of a joint, by default the chest."""
        return self.world(self.rig.chest if joint is None else joint)

    # -- limbs -------------------------------------------------------------------------
    def limb_lengths(self, limb: str) -> tuple[float, float, float]:
        up, low, end, tip = self.rig.limbs[limb]
        return self.rig.length(up, low), self.rig.length(low, end), self.rig.length(end, tip)

    def limb_points(self, limb: str, mid: np.ndarray, end: np.ndarray, end_R: np.ndarray,
                    bend: np.ndarray | None = None) -> None:
        """Point the limb's two bones at ``mid`` then ``end`` (F, 3) and give its hand or
        foot the world rotation ``end_R`` (F, 3, 3) relative to its rest pose.

        With ``bend`` (F, 3), the direction the elbow or knee points, both bones get full
        frames (direction + bend) like a hinge: the elbow points -Z and the knee +Z in the
        rest pose (a pole that crosses the limb's line would flip its twist, so the scenes
        keep poles off the limbs). Without it each bone takes the minimal swing from its
        parent.
        """
        up, low, endj, tip = self.rig.limbs[limb]
        if bend is None:
            self.aim(up, low, mid)
            self.aim(low, endj, end)
        else:
            rest_bend = [0.0, 0.0, -1.0] if limb.endswith("arm") else [0.0, 0.0, 1.0]
            for joint, child, target in ((up, low, mid), (low, endj, end)):
                rest = _frame(self.rig.rest_vector(joint, child), rest_bend)
                self.set_world(joint, _frame(target - self.position(joint), bend) @ rest.T)
        self.set_world(endj, end_R)

    def arm(self, side: str, wrist: np.ndarray, pole: np.ndarray, hand_dir: np.ndarray,
            palm: np.ndarray) -> None:
        """Arm by IK: wrist target (F, 3), elbow pole direction, hand direction and the
        direction the palm faces (all (F, 3) world)."""
        limb = f"{side}_arm"
        up, low, endj, tip = self.rig.limbs[limb]
        l1, l2, _ = self.limb_lengths(limb)
        elbow, wrist_at, bend = _two_bone(self.position(up), wrist, l1, l2, pole)
        self.reach_error[limb] = np.linalg.norm(wrist_at - wrist, axis=-1)
        rest = _frame(self.rig.rest_vector(endj, tip), [0.0, -1.0, 0.0])
        self.limb_points(limb, elbow, wrist_at, _frame(hand_dir, palm) @ rest.T, bend)

    def leg(self, side: str, ankle: np.ndarray, pole: np.ndarray, foot_R: np.ndarray) -> None:
        """Leg by IK: ankle target (F, 3), knee pole direction, foot world rotation
        (identity = flat, toes +Z)."""
        limb = f"{side}_leg"
        up, low, _, _ = self.rig.limbs[limb]
        l1, l2, _ = self.limb_lengths(limb)
        knee, ankle_at, bend = _two_bone(self.position(up), ankle, l1, l2, pole)
        self.reach_error[limb] = np.linalg.norm(ankle_at - ankle, axis=-1)
        self.limb_points(limb, knee, ankle_at, foot_R, bend)

    @property
    def ankle_height(self) -> float:
        """Ankle height above the floor with the foot flat (toe tip on the floor)."""
        _, _, endj, tip = self.rig.limbs["l_leg"]
        return -float(self.rig.rest_vector(endj, tip)[1])

    def hand_tip(self, side: str) -> np.ndarray:
        return self.position(self.rig.limbs[f"{side}_arm"][3])

    # -- output ------------------------------------------------------------------------
    def frames(self) -> np.ndarray:
        """BVH channel values (F, C): local rotations as Euler angles unwrapped over time."""
        sk = self.rig.skeleton
        J = sk.n_joints
        world = np.empty((self.n, J, 3, 3))
        for j in range(J):
            world[:, j] = self.world(j)
        local = world.copy()
        for j in range(1, J):
            local[:, j] = np.swapaxes(world[:, sk.parents[j]], -1, -2) @ world[:, j]
        trans = np.broadcast_to(sk.offsets, (self.n, J, 3)).copy()
        trans[:, 0] = self._root
        out = frames_from_local(sk, local, trans)
        for j, ch in enumerate(sk.channels):
            cols = [sk.channel_start[j] + c for c, name in enumerate(ch) if name.endswith("rotation")]
            if len(cols) == 3:
                out[:, cols] = _continuous_euler(out[:, cols])
        rot = np.array([sk.channel_start[j] + c for j, ch in enumerate(sk.channels)
                        for c, name in enumerate(ch) if name.endswith("rotation")])
        out[:, rot] = np.unwrap(out[:, rot], axis=0, period=360.0)
        # Hold each curve near zero on average: shift by whole turns only.
        out[:, rot] -= 360.0 * np.round(out[:, rot].mean(axis=0) / 360.0)
        return out

    def motion(self) -> Motion:
        return Motion(skeleton=self.rig.skeleton, frames=self.frames(), frame_time=FRAME_TIME)


# ---------------------------------------------------------------------------------------
# Reusable movement pieces

def _interp(tq: np.ndarray, t: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Linear interpolation of s(t) at tq, extrapolated linearly past both ends."""
    out = np.interp(tq, t, s)
    lo, hi = tq < t[0], tq > t[-1]
    v0 = (s[1] - s[0]) / (t[1] - t[0])
    v1 = (s[-1] - s[-2]) / (t[-1] - t[-2])
    out = np.where(lo, s[0] + (tq - t[0]) * v0, out)
    return np.where(hi, s[-1] + (tq - t[-1]) * v1, out)


@dataclass
class _Gait:
    s: np.ndarray        # (F,) foot distance along the path, cm
    lift: np.ndarray     # (F,) foot height above its flat position, cm
    swing: np.ndarray    # (F,) 0 in stance, 0..1 through the swing
    stance: np.ndarray   # (F,) 0..1 through the stance, 1 in the swing
    step: np.ndarray     # (F,) this cycle's step length as a fraction of a full step


def _gait(t: np.ndarray, progress: np.ndarray, period: float, phase: float,
          stance: float = 0.62, lift: float = 9.0, full_step: float = 30.0) -> _Gait:
    """One foot's walk along a path whose body progress is ``progress`` (F,) cm.

    The foot is planted at the body's progress at mid-stance of each cycle and swings to the
    next plant; the swing height scales with the step length up to ``full_step`` cm, so a
    body that stands still keeps its feet down.
    """
    u = t / period + phase
    k = np.floor(u)
    ph = u - k
    t_plant = (k + stance / 2.0 - phase) * period
    s0 = _interp(t_plant, t, progress)
    s1 = _interp(t_plant + period, t, progress)
    w = np.clip((ph - stance) / (1.0 - stance), 0.0, 1.0)
    swinging = ph >= stance
    s = np.where(swinging, s0 + _smooth(w) * (s1 - s0), s0)
    step = np.clip(np.abs(s1 - s0) / full_step, 0.0, 1.0)
    return _Gait(s=s, lift=np.where(swinging, lift * step * np.sin(np.pi * w), 0.0),
                 swing=np.where(swinging, w, 0.0), stance=np.where(swinging, 1.0, ph / stance),
                 step=step)


def _walk_legs(b: Body, t: np.ndarray, origin: np.ndarray, heading: float,
               progress: np.ndarray, period: float, phase: float, width: float,
               lateral: np.ndarray | float = 0.0, lift: float = 9.0,
               stance: float = 0.62) -> None:
    """Plant the feet of a walk along a straight line (heading in degrees)."""
    fwd = np.array([np.sin(np.radians(heading)), 0.0, np.cos(np.radians(heading))])
    left = np.array([fwd[2], 0.0, -fwd[0]])
    for side, sgn, ph in (("l", 1.0, phase), ("r", -1.0, phase + 0.5)):
        g = _gait(t, progress, period, ph, stance=stance, lift=lift)
        off = np.broadcast_to(np.asarray(sgn * width + lateral, float), (b.n,))
        ground = origin + g.s[:, None] * fwd + off[:, None] * left
        # Heel-off: late in the stance the foot rolls onto the toe tip (toe fixed on the
        # floor), and it comes off the toe into the swing, toes up just before landing.
        heel_max = 28.0 * g.step
        heel = np.where(g.swing > 0,
                        heel_max * (1.0 - _smooth(g.swing / 0.45))
                        - 8.0 * g.step * np.sin(np.pi * np.clip((g.swing - 0.45) / 0.55, 0, 1)),
                        heel_max * _smooth((g.stance - 0.55) / 0.45))
        yaw_R = _ry(np.full(b.n, heading + sgn * 6.0))
        foot_R = yaw_R @ _rx(heel)
        flat = ground + b.ankle_height * _UP
        v = b.rig.rest_vector(*b.rig.limbs[f"{side}_leg"][2:])
        toe = flat + _apply(yaw_R, v)
        rolled = toe - _apply(foot_R, v)          # ankle with the toe tip kept in place
        off_toe = toe - _apply(yaw_R @ _rx(heel_max), v) - flat
        ankle = np.where((g.swing > 0)[:, None],
                         flat + g.lift[:, None] * _UP
                         + (1.0 - _smooth(g.swing / 0.45))[:, None] * off_toe, rolled)
        b.leg(side, ankle, np.broadcast_to(fwd + 0.15 * sgn * left, (b.n, 3)), foot_R)


def _plant_legs(b: Body, feet: dict, yaw, knee_out: float = 0.15) -> None:
    """Feet on given floor points ``{"l": (F, 3), "r": (F, 3)}`` (y = lift), toes towards
    ``yaw`` (degrees; one value or array for both feet, or a dict per foot)."""
    for side, sgn in (("l", 1.0), ("r", -1.0)):
        y = yaw[side] if isinstance(yaw, dict) else yaw
        y = np.broadcast_to(np.asarray(y, float), (b.n,))
        fwd = np.stack([np.sin(np.radians(y)), np.zeros(b.n), np.cos(np.radians(y))], -1)
        left = np.stack([fwd[:, 2], np.zeros(b.n), -fwd[:, 0]], -1)
        p = np.broadcast_to(feet[side], (b.n, 3))
        ankle = p + b.ankle_height * _UP
        b.leg(side, ankle, fwd + knee_out * sgn * left, _ry(y + sgn * 8.0))


def _follow_feet(b: Body, t: np.ndarray, landings: dict, width: float, forward: float = 0.0,
                 duration: float = 0.35, lift: float = 8.0, knee_out: float = 0.15,
                 lead: float = 0.15) -> None:
    """Step the feet after the body: at each landing time of ``landings`` (``{"l": [...],
    "r": [...]}``, seconds) a foot lands beside where the pelvis will be ``lead`` seconds
    later (``width`` cm to its side, ``forward`` cm ahead, turned with the pelvis); in
    between it stays planted."""
    feet, yaws = {}, {}
    for side, sgn in (("l", 1.0), ("r", -1.0)):
        def plant(time):
            f = int(np.clip(round(time * FPS), 0, b.n - 1))
            yaw = float(b.yaw[f])
            off = _apply(_ry(yaw), [sgn * width, 0.0, forward])
            return (b.root[f, 0] + off[0], b.root[f, 2] + off[2]), yaw
        start, yaw0 = plant(0.0)
        moves, yaw = [], np.full(b.n, yaw0)
        prev = yaw0
        for tk in landings[side]:
            dest, yk = plant(tk + lead)
            moves.append((tk - duration, tk, dest))
            yaw = yaw + _ramp(t, tk - duration, tk) * (yk - prev)
            prev = yk
        feet[side] = _steps(t, start, moves, lift=lift)
        yaws[side] = yaw
    _plant_legs(b, feet, yaws, knee_out=knee_out)


def _steps(t: np.ndarray, start: Sequence[float], moves: Sequence[tuple],
           lift: float = 8.0) -> np.ndarray:
    """A foot's floor point (F, 3): starts at ``start`` (x, z); each move
    ``(t0, t1, (x, z))`` steps it there, lifted ``lift`` cm at mid-step."""
    xz = np.broadcast_to(np.asarray(start, float), (len(t), 2)).copy()
    y = np.zeros(len(t))
    prev = np.asarray(start, float)
    for t0, t1, dest in moves:
        dest = np.asarray(dest, float)
        w = _ramp(t, t0, t1)
        xz = xz + w[:, None] * (dest - prev)
        inside = (t > t0) & (t < t1)
        y = y + np.where(inside, lift * np.sin(np.pi * np.clip((t - t0) / (t1 - t0), 0, 1)), 0.0)
        prev = dest
    return np.stack([xz[:, 0], y, xz[:, 1]], axis=-1)


def _free_arm(b: Body, side: str, swing, abduct=8.0, bend=15.0, twist=0.0) -> tuple:
    """A hanging arm from angles in the chest frame: ``swing`` forward (degrees), ``abduct``
    outwards, ``bend`` at the elbow; returns (wrist (F, 3), pole, hand_dir, palm)."""
    sgn = 1.0 if side == "l" else -1.0
    n = b.n
    f = lambda a: np.broadcast_to(np.asarray(a, float), (n,))  # noqa: E731
    # Hanging arms follow gravity: the frame is the chest's heading, kept upright.
    ahead = _apply(b.frame(), [0.0, 0.0, 1.0])
    C = _ry(np.degrees(np.arctan2(ahead[:, 0], ahead[:, 2])))
    l1, l2, _ = b.limb_lengths(f"{side}_arm")
    up_R = _rx(-f(swing)) @ _rz(sgn * f(abduct))
    upper = _apply(up_R, [0.0, -1.0, 0.0])
    fore = _apply(up_R @ _rx(-f(bend)) @ _ry(sgn * f(twist)), [0.0, -1.0, 0.0])
    shoulder = b.position(b.rig.limbs[f"{side}_arm"][0])
    elbow = shoulder + l1 * _apply(C, upper)
    wrist = elbow + l2 * _apply(C, fore)
    pole = _apply(C, _apply(up_R, [sgn * 0.3, 0.0, -1.0]))
    hand = _apply(C, fore + np.array([0.0, 0.0, 0.15]))
    palm = _apply(C, np.broadcast_to([-sgn, 0.0, 0.0], (n, 3)))
    return wrist, pole, hand, palm


def _hang(b: Body, side: str, swing=0.0, abduct=8.0, bend=15.0, twist=0.0) -> None:
    b.arm(side, *_free_arm(b, side, swing, abduct, bend, twist))


@dataclass(frozen=True)
class _Ring:
    """Cylinder coordinates about a partner's neck: centre c, axis n (towards the head),
    near side e1 (theta 0), nape side e2 (theta 90); all (F, 3)."""
    c: np.ndarray
    n: np.ndarray
    e1: np.ndarray
    e2: np.ndarray

    def at(self, theta, r, a) -> np.ndarray:
        th = np.radians(np.broadcast_to(np.asarray(theta, float), (len(self.c),)))
        r = np.broadcast_to(np.asarray(r, float), th.shape)[:, None]
        a = np.broadcast_to(np.asarray(a, float), th.shape)[:, None]
        return self.c + r * (np.cos(th)[:, None] * self.e1 + np.sin(th)[:, None] * self.e2) + a * self.n

    def direction(self, theta) -> np.ndarray:
        th = np.radians(np.broadcast_to(np.asarray(theta, float), (len(self.c),)))
        return np.cos(th)[:, None] * self.e1 + np.sin(th)[:, None] * self.e2


def _neck_ring(held: Body, near: np.ndarray, along: float = 0.45) -> _Ring:
    """Ring frame about ``held``'s neck segment, ``along`` of the way from neck to head,
    with theta 0 towards the world direction ``near`` and theta 90 on the nape."""
    neck, head = held.canon("neck"), held.canon("head")
    n = _unit(head - neck)
    e1 = _unit(near - np.sum(near * n, axis=-1, keepdims=True) * n)
    nape = _apply(held.frame(held.rig.head), [0.0, 0.0, -1.0])
    e2 = _unit(nape - np.sum(nape * n, -1, keepdims=True) * n - np.sum(nape * e1, -1, keepdims=True) * e1)
    return _Ring(c=neck + along * (head - neck), n=n, e1=e1, e2=e2)


def _mix(w: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per-frame blend (F, 3) from x (w = 0) to y (w = 1)."""
    w = np.asarray(w, float).reshape(-1, 1)
    return (1.0 - w) * x + w * y


def _slerp_dir(w: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-frame spherical blend of directions (F, 3): turns a towards b by the fraction w."""
    a, b = np.broadcast_arrays(_unit(a), _unit(b))
    w = np.asarray(w, float).reshape(-1)
    k = np.cross(a, b)
    sin = np.linalg.norm(k, axis=-1)
    axis = np.where((sin > 1e-9)[:, None], k / np.maximum(sin, 1e-300)[:, None], _perpendicular(a))
    angle = w * np.arctan2(sin, np.sum(a * b, axis=-1))
    c, s_ = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return a * c + np.cross(axis, a) * s_ + axis * np.sum(axis * a, -1, keepdims=True) * (1 - c)


def _mix_arm(w: np.ndarray, free: tuple, wrist, pole, hand, palm, bulge=None) -> tuple:
    """Blend a free arm (wrist, pole, hand_dir, palm) into a placed one; directions and the
    hand's orientation turn spherically (no flips), and the wrist's way bows out by
    ``bulge`` (F, 3) at mid-blend, so it can go round a partner's body."""
    n = len(free[0])
    w = np.broadcast_to(np.asarray(w, float).reshape(-1), (n,))
    out = 0.0 if bulge is None else 4.0 * (w * (1.0 - w))[:, None] * bulge
    full = lambda v: np.broadcast_to(np.asarray(v, float), (n, 3))  # noqa: E731
    frame = slerp_rotations(_frame(full(free[2]), full(free[3])), _frame(full(hand), full(palm)), w)
    return (_mix(w, free[0], wrist) + out, _slerp_dir(w, full(free[1]), full(pole)),
            frame[..., 0], frame[..., 1])


# ---------------------------------------------------------------------------------------
# Scenes. Each returns (A, B) Bodies over the same frames.

def _time(n_frames: int) -> np.ndarray:
    return np.arange(n_frames) / FPS


# The posing helpers another generator reuses (tangleidx.evalset), by public names.
unit, rotate, yaw_matrix, wave, floor_xz = _unit, _apply, _ry, _wave, _xz
free_arm, hang, plant_legs, neck_ring = _free_arm, _hang, _plant_legs, _neck_ring


def scene_apart(rig_a: Rig, rig_b: Rig) -> tuple[Body, Body]:
    """A walks across the room along +X; B stands 2.6 m away, sways, looks and waves."""
    F = 72
    t = _time(F)
    a, b = Body(rig_a, F), Body(rig_b, F)
    # A: a straight walk at about 1.1 m/s.
    prog = 110.0 * t + _wave(t, 2.0, 0.9)
    u = t / 1.05
    origin = np.array([-130.0, 0.0, 0.0])
    root = origin + prog[:, None] * np.array([1.0, 0, 0])
    root[:, 1] = rig_a.standing_height - 5.0 - 1.5 * np.cos(4 * np.pi * u)
    root[:, 2] = 1.8 * np.sin(2 * np.pi * u)
    a.torso(root, yaw=90.0 + _wave(t, 5.0, 1 / 1.05), pitch=4.0,
            spine=(3.0, _wave(t, 2.0, 1 / 1.05), _wave(t, -7.0, 1 / 1.05)),
            neck=(-2.0, 0.0, _wave(t, 3.0, 1 / 1.05)), head=(-2.0, 0.0, 10.0 * _ramp(t, 0.5, 1.5)))
    _walk_legs(a, t, origin, 90.0, prog, period=1.05, phase=0.0, width=9.0)
    _hang(a, "l", swing=_wave(t, 18.0, 1 / 1.05, 0.25), bend=20.0)
    _hang(a, "r", swing=_wave(t, -18.0, 1 / 1.05, 0.25), bend=20.0)
    # B: standing, facing A's line, weight shifting, waving the right hand.
    sway = _wave(t, 3.5, 0.45)
    root_b = _xz(10.0 + sway - 4.0 * _ramp(t, 0.9, 1.9), 280.0 + _wave(t, 1.5, 0.3) - 6.0 * _ramp(t, 0.9, 1.9),
                 rig_b.standing_height - 2.0)
    b.torso(root_b, yaw=180.0 + _wave(t, 6.0, 0.35), roll=-sway * 0.8,
            spine=(2.0, sway * 1.2, _wave(t, 5.0, 0.35, 0.2)), neck=(0.0, 0.0, 0.0),
            head=(_wave(t, 4.0, 0.5), 0.0, -np.degrees(np.arctan2(root[:, 0] - 10.0, 280.0))))
    # B shifts its feet once: the left steps out and forward, the right follows.
    _plant_legs(b, {"l": _steps(t, (-1.0, 277.0), [(0.9, 1.25, (-7.0, 270.0))]),
                    "r": _steps(t, (21.0, 284.0), [(1.5, 1.85, (17.0, 279.0))])}, 180.0)
    _hang(b, "l", swing=_wave(t, 6.0, 0.45), abduct=10.0, bend=20.0)
    wave = _ramp(t, 0.3, 0.9) * (1.0 - _ramp(t, 1.9, 2.3))
    _hang(b, "r", swing=20.0 + 50.0 * wave, abduct=10.0 + 95.0 * wave,
          bend=20.0 + wave * (70.0 + _wave(t, 35.0, 1.6)), twist=-80.0 * wave)
    return a, b


def scene_handshake(rig_a: Rig, rig_b: Rig) -> tuple[Body, Body]:
    """A and B walk up to each other, join right hands, shake, let go and lean back."""
    F = 84
    t = _time(F)
    a, b = Body(rig_a, F), Body(rig_b, F)
    pump = _wave(t, 3.5, 2.4) * _ramp(t, 1.3, 1.5) * (1.0 - _ramp(t, 2.0, 2.2))
    meet = _xz(0.0, 0.0, 100.0) + pump[:, None] * _UP
    for body, sgn, x0, period, ph in ((a, 1.0, 14.0, 1.1, 0.0), (b, -1.0, -14.0, 1.0, 0.3)):
        rig = body.rig
        start, stop = 150.0, 47.0
        prog = (start - stop) * _keys(t, [0.0, 0.5, 1.25, 2.3, 2.8], [0.0, 0.35, 1.0, 1.0, 0.93])
        origin = np.array([x0, 0.0, -sgn * start])
        fwd = np.array([0.0, 0.0, sgn])
        yaw = 0.0 if sgn > 0 else 180.0
        speed = np.gradient(prog, t)
        u = t / period + ph
        root = origin + prog[:, None] * fwd
        gait = np.clip(speed / 90.0, 0.0, 1.0)
        root[:, 1] = rig.standing_height - 2.5 - (3.0 + 1.5 * np.cos(4 * np.pi * u)) * gait
        root[:, 0] += 1.5 * np.sin(2 * np.pi * u) * gait
        shake = _ramp(t, 1.0, 1.35) * (1.0 - _ramp(t, 2.1, 2.5))
        # While the hands pump: weight shifts, the trunk turns and the head nods.
        shift = shake * _wave(t, 1.0, 0.8, ph)
        root = root + (2.5 * shift)[:, None] * np.array([1.0, 0.0, 0.0])
        body.torso(root, yaw=yaw + _wave(t, 4.0, 1 / period, ph) * gait + 4.0 * shift,
                   pitch=3.0 + 4.0 * shake, roll=2.0 * shift,
                   spine=(2.0 + 4.0 * shake + 3.0 * shake * _wave(t, 1.0, 1.2, ph), _wave(t, 1.5, 0.4),
                          10.0 * shake + _wave(t, 2.0, 0.5)),
                   neck=(-3.0 * shake, 0.0, 0.0),
                   head=(5.0 * shake + _wave(t, 2.0, 0.7) + 6.0 * shake * _wave(t, 1.0, 1.2, ph), 0.0,
                         8.0 * shift))
        _walk_legs(body, t, origin, yaw, prog, period=period, phase=ph, width=9.0)
        _hang(body, "l", swing=_wave(t, 14.0, 1 / period, ph + 0.25) * gait,
              bend=18.0)
        free = _free_arm(body, "r", _wave(t, -14.0, 1 / period, ph + 0.25) * gait, 8.0, 18.0)
        # Joined hands: wrists either side of the meeting point, hands side by side.
        body.arm("r", *_mix_arm(shake, free, meet + np.array([-2.5 * sgn, 0.0, -8.0 * sgn]),
                                np.array([-0.4 * sgn, -1.0, -0.3 * sgn]), _unit([0.08 * sgn, -0.12, sgn]),
                                np.array([sgn, 0.0, 0.0])))
    return a, b


def _side_headlock(holder_rig: Rig, held_rig: Rig, n_frames: int, variant: float) -> tuple[Body, Body]:
    """Holder's right arm wraps round the held person's neck from the side.

    The held person (facing +Z) is pulled into a forward bend; the holder walks in from the
    held person's left, puts the right armpit over the nape and wraps the arm over the far
    side of the neck, under the throat and up on the near side. ``variant`` shifts phases
    and amplitudes so two clips of the same hold differ.
    """
    F = n_frames
    t = _time(F)
    h, k = Body(holder_rig, F), Body(held_rig, F)
    v = variant
    # Held: bends forward while being pulled, then struggles (side to side, up and down).
    bend = _ramp(t, 0.1, 0.9)
    hold = _ramp(t, 0.9, 1.3)
    struggle = hold * _wave(t, 1.0, 0.7 + 0.1 * v, 0.1 * v)
    heave = hold * _wave(t, 1.0, 0.45, 0.3 + 0.2 * v)
    root_k = _xz(4.0 * struggle - 3.0 * bend, -6.0 * bend + 3.0 * heave,
                 held_rig.standing_height - 2.0 - 9.0 * bend + 2.0 * heave)
    k.torso(root_k, yaw=8.0 * bend + 5.0 * struggle, pitch=28.0 * bend + 4.0 * heave,
            roll=-3.0 * struggle,
            spine=(30.0 * bend + 5.0 * heave, 6.0 * struggle, -6.0 * struggle + 4.0 * bend),
            neck=(8.0 * bend, 4.0 * struggle, 5.0 * struggle),
            head=(-10.0 * bend - 6.0 * heave, 3.0 * struggle, 8.0 * struggle))
    feet_k = {"l": _steps(t, (11.0, 2.0), [(0.25, 0.55, (16.0, 6.0))]),
              "r": _steps(t, (-11.0, -2.0), [(0.6, 0.9, (-13.0, -18.0)),
                                            (1.9 + 0.3 * v, 2.3 + 0.3 * v, (-16.0, -12.0))])}
    _plant_legs(k, feet_k, 8.0 * bend)
    ring = _neck_ring(k, np.broadcast_to([1.0, 0.0, 0.0], (F, 3)))

    # Holder: right shoulder over the nape, a little towards the near side.
    squeeze = hold * _wave(t, 1.0, 0.8 + 0.15 * v, 0.4 * v)
    shoulder_ring = ring.at(85.0 + 6.0 * squeeze, 16.0 + 1.5 * squeeze, -1.0 + 2.0 * heave)
    come = _ramp(t, 0.05, 1.0)
    yaw_h = -70.0 * (1.0 - come) - 8.0 * hold + 4.0 * _wave(t, 1.0, 0.5, v)
    lean = 12.0 + 6.0 * _ramp(t, 0.4, 1.2)
    torso_args = dict(yaw=yaw_h, pitch=8.0 + 4.0 * hold + 3.0 * squeeze, roll=lean * 0.5,
                      spine=(10.0 + 6.0 * hold + 2.0 * squeeze, lean * 0.6 + 3.0 * squeeze,
                             -8.0 * hold),
                      neck=(5.0, -4.0, 10.0 * hold),
                      head=(8.0 * hold, -5.0, 8.0 * _wave(t, 1.0, 0.4)))
    h.torso(np.zeros((F, 3)), **torso_args)
    start = _xz(100.0, 35.0, holder_rig.standing_height - 2.0)
    root_h = _mix(come, np.broadcast_to(start, (F, 3)), shoulder_ring - h.canon("r_shoulder"))
    root_h[:, 1] = np.minimum(root_h[:, 1], holder_rig.standing_height - 4.0)
    h.torso(root_h, **torso_args)
    _follow_feet(h, t, {"r": [0.35, 0.95], "l": [0.65, 1.25, 2.1 + 0.3 * v]}, width=15.0,
                 forward=10.0, duration=0.3, knee_out=0.3)

    # The wrapping arm: wrist over the head, down the far side, under the throat, up the near side.
    wrap = _ramp(t, 0.15, 0.45)
    key_t = [0.3, 0.6, 0.85, 1.05, 1.25]
    theta = _keys(t, key_t, [60.0, 140.0, 215.0, 265.0, 292.0]) + 8.0 * squeeze * hold
    radius = _keys(t, key_t, [25.0, 28.0, 22.0, 15.0, 11.5]) - 1.5 * squeeze * hold
    axial = _keys(t, key_t, [42.0 - 18.0 * v, 28.0 - 10.0 * v, 8.0, 3.0, 2.0])
    wrist_ring = ring.at(theta, radius, axial)
    tip_to = ring.at(theta + 90.0, radius - 0.5, axial + 2.0)
    lift = _ramp(t, 0.0, 0.4)
    # The elbow leads the wrist round the ring; while the arm is up it points outwards.
    # The elbow leads the wrist round the ring; while the arm goes up and over it points
    # out to the holder's right, off the arm's line.
    outside = _apply(h.frame(), [-1.0, 0.3, -0.3])
    elbow_way = _unit(ring.direction(theta - 105.0)
                      + (2.0 * (1.0 - _ramp(t, 0.5, 0.9)))[:, None] * outside)
    free = list(_free_arm(h, "r", 10.0 + 80.0 * lift, 12.0 + 40.0 * lift, 25.0))
    free[1] = outside
    h.arm("r", *_mix_arm(wrap, tuple(free), wrist_ring, elbow_way, tip_to - wrist_ring,
                         ring.c - wrist_ring))
    # Holder's left hand presses on the held person's upper back.
    Ck = k.frame()
    back = k.canon("chest") + _apply(Ck, [5.0, 2.0, -16.0]) + (hold * _wave(t, 2.0, 1.1, v))[:, None] * _UP
    h.arm("l", *_mix_arm(_ramp(t, 0.8, 1.3), _free_arm(h, "l", 5.0, 15.0, 30.0), back,
                         np.broadcast_to([1.0, 0.3, 0.0], (F, 3)), _apply(Ck, [-0.3, 1.0, 0.0]),
                         _apply(Ck, [0.0, 0.0, 1.0])))

    # Held person's hands: the left pulls at the holder's forearm, the right braces on the knee.
    fore = 0.6 * h.canon("r_wrist") + 0.4 * h.canon("r_elbow")
    along = _unit(h.canon("r_wrist") - h.canon("r_elbow"))
    out = ring.direction(theta - 40.0)
    target_l = fore + 6.0 * out - 6.0 * along + (hold * _wave(t, 2.5, 1.3, v))[:, None] * along
    k.arm("l", *_mix_arm(_ramp(t, 0.9, 1.4), _free_arm(k, "l", 30.0 * bend, 10.0, 30.0), target_l,
                         np.broadcast_to([1.0, -0.5, 0.0], (F, 3)), along + 0.2 * out, -out))
    target_r = 0.65 * k.canon("r_hip") + 0.35 * k.canon("r_knee") + _apply(
        k.frame(held_rig.skeleton.names[0]), [-7.0, 6.0, 2.0])
    k.arm("r", *_mix_arm(_ramp(t, 0.7, 1.2), _free_arm(k, "r", 35.0 * bend, 10.0, 20.0), target_r,
                         np.broadcast_to([-1.0, 0.2, -0.3], (F, 3)),
                         np.broadcast_to([0.1, -0.8, 0.6], (F, 3)),
                         np.broadcast_to([0.2, -0.2, -1.0], (F, 3))))
    return h, k


def scene_headlock(rig_a: Rig, rig_b: Rig) -> tuple[Body, Body]:
    """A's right arm wraps round B's neck from B's left side (side headlock), held."""
    return _side_headlock(rig_a, rig_b, 90, 0.0)


def scene_headlock_swapped(rig_a: Rig, rig_b: Rig) -> tuple[Body, Body]:
    """The side headlock with the roles exchanged: B holds A's neck."""
    holder, held = _side_headlock(rig_b, rig_a, 84, 1.0)
    return held, holder


def scene_headlock_b(rig_a: Rig, rig_b: Rig) -> tuple[Body, Body]:
    """A second side headlock, the same hold as ``headlock`` with other timing and sway."""
    return _side_headlock(rig_a, rig_b, 75, 2.0)


def scene_front_headlock(rig_a: Rig, rig_b: Rig) -> tuple[Body, Body]:
    """Front headlock: B ducks in head first, A wraps the right arm round B's neck from above,
    clasps the right wrist with the left hand, and backs off two steps dragging B."""
    F = 75
    t = _time(F)
    a, b = Body(rig_a, F), Body(rig_b, F)
    hold = _ramp(t, 0.55, 0.9)
    crank = hold * _wave(t, 1.0, 0.55, 0.15)
    bob = hold * _wave(t, 1.0, 1.1, 0.4)
    # B: charges forward head down (facing +Z), ends bent ~70 degrees, pushed and cranked.
    duck = _ramp(t, 0.0, 0.7)
    prog_b = _keys(t, [0.0, 0.6, 1.2, 2.5], [-70.0, -12.0, 0.0, 32.0])
    root_b = _xz(14.0 + 3.0 * crank, prog_b, rig_b.standing_height - 3.0 - 12.0 * duck + 2.0 * bob)
    b.torso(root_b, yaw=-6.0 * duck + 8.0 * crank, pitch=35.0 * duck + 3.0 * bob, roll=5.0 * crank,
            spine=(33.0 * duck - 4.0 * bob, -8.0 * crank, 10.0 * crank),
            neck=(6.0 * duck, -6.0 * crank, 6.0 * crank), head=(-15.0 * duck, -5.0 * crank, 10.0 * crank))
    _walk_legs(b, t, np.array([14.0, 0.0, 0.0]), 0.0, prog_b, period=0.9, phase=0.2, width=12.0,
               stance=0.66, lift=8.0)
    # A: faces -Z, right armpit over B's nape, torso leaning over B's back.
    ring = _neck_ring(b, np.broadcast_to([-1.0, 0.0, 0.0], (F, 3)), along=0.5)
    torso_args = dict(yaw=180.0 + 10.0 * hold + 5.0 * crank, pitch=12.0 * hold + 3.0 * bob,
                      roll=6.0 * hold, spine=(22.0 * hold + 3.0 * bob, 8.0 * hold + 3.0 * crank, 6.0 * crank),
                      neck=(10.0 * hold, 0.0, -10.0 * hold), head=(10.0, 0.0, 5.0 * crank))
    a.torso(np.zeros((F, 3)), **torso_args)
    offset = a.canon("r_shoulder")
    start = _xz(0.0, 95.0, rig_a.standing_height - 2.0)
    target = ring.at(95.0 + 5.0 * crank, 14.0 + 1.0 * bob, 6.0)
    come = _ramp(t, 0.2, 0.8)[:, None]
    root_a = (1 - come) * start + come * (target - offset)
    a.torso(root_a, **torso_args)
    prog_a = root_a[:, 2] - root_a[0, 2]
    # A steps back as B drives in, then walks backwards (its heading is -Z, so progress < 0 is backwards).
    _walk_legs(a, t, np.array([root_a[0, 0], 0.0, root_a[0, 2]]), 180.0, -prog_a, period=1.0,
               phase=0.6, width=14.0, stance=0.66, lift=7.0)
    # Right arm: over the nape, down the far side, under the throat, up to A's chest.
    wrap = _ramp(t, 0.15, 0.6)
    theta = _keys(t, [0.3, 0.6, 0.8, 1.0], [120.0, 200.0, 265.0, 300.0]) + 6.0 * crank
    radius = _keys(t, [0.3, 0.65, 1.0], [36.0, 20.0, 9.5]) - 1.0 * bob
    wrist_ring = ring.at(theta, radius, 4.0)
    tip_to = ring.at(theta + 95.0, 10.0, 6.0)
    outside = _apply(a.frame(), [-1.0, 0.3, -0.3])
    elbow_way = _unit(ring.direction(theta - 110.0)
                      + (2.0 * (1.0 - _ramp(t, 0.5, 0.8)))[:, None] * outside)
    free = list(_free_arm(a, "r", 30.0, 15.0, 50.0))
    free[1] = outside
    a.arm("r", *_mix_arm(wrap, tuple(free), wrist_ring, elbow_way, tip_to - wrist_ring,
                         ring.c - wrist_ring))
    # Left hand clasps the right wrist (gable grip) once the wrap is in.
    rw, rh = a.canon("r_wrist"), a.canon("r_hand_end")
    grip = rw + 0.3 * (rh - rw) + 9.0 * _unit(a.canon("l_shoulder") - rw) - 3.0 * ring.direction(theta)
    a.arm("l", *_mix_arm(_ramp(t, 0.7, 1.0), _free_arm(a, "l", 30.0, 15.0, 50.0), grip,
                         np.array([-0.5, -1.0, 0.3]), rw - grip, np.cross(ring.n, rw - grip)))
    # B's left hand pulls at A's wrapping forearm; the right braces on B's own knee.
    fore = 0.6 * a.canon("r_wrist") + 0.4 * a.canon("r_elbow")
    along = _unit(a.canon("r_wrist") - a.canon("r_elbow"))
    out = ring.direction(theta - 40.0)
    grab = fore + 6.0 * out - 7.0 * along + (hold * _wave(t, 3.0, 1.4, 0.2))[:, None] * along
    b.arm("l", *_mix_arm(_ramp(t, 0.6, 1.0), _free_arm(b, "l", 40.0 * duck, 15.0, 30.0), grab,
                         np.broadcast_to([1.0, -0.5, -0.3], (F, 3)), along + 0.2 * out, -out))
    brace = 0.4 * b.canon("r_hip") + 0.6 * b.canon("r_knee") + _apply(
        b.frame(rig_b.skeleton.names[0]), [-7.0, 6.0, 2.0]) + (crank * 2.0)[:, None] * _UP
    b.arm("r", *_mix_arm(_ramp(t, 0.4, 0.9), _free_arm(b, "r", 40.0 * duck, 15.0, 30.0), brace,
                         np.broadcast_to([-1.0, 0.2, -0.3], (F, 3)),
                         np.broadcast_to([0.1, -0.8, 0.6], (F, 3)),
                         np.broadcast_to([0.2, -0.2, -1.0], (F, 3))))
    return a, b


def scene_piggyback(rig_a: Rig, rig_b: Rig) -> tuple[Body, Body]:
    """B carries A on the back and walks: A's arms round B's neck, legs round B's waist."""
    F = 84
    t = _time(F)
    a, b = Body(rig_a, F), Body(rig_b, F)
    period = 1.15
    u = t / period
    prog = _keys(t, [0.0, 0.5, 2.8], [0.0, 20.0, 175.0])
    origin = np.array([0.0, 0.0, -80.0])
    root_b = origin + prog[:, None] * np.array([0.0, 0.0, 1.0])
    root_b[:, 1] = rig_b.standing_height - 5.0 - 1.8 * np.cos(4 * np.pi * (u + 0.1))
    root_b[:, 0] = 2.0 * np.sin(2 * np.pi * (u + 0.1))
    b.torso(root_b, yaw=_wave(t, 4.0, 1 / period, 0.1), pitch=14.0 + _wave(t, 1.5, 2 / period),
            roll=_wave(t, 2.0, 1 / period), spine=(12.0, _wave(t, 2.0, 1 / period), _wave(t, -5.0, 1 / period, 0.1)),
            neck=(-8.0, 0.0, 0.0), head=(-6.0 + _wave(t, 3.0, 0.6), 0.0, _wave(t, 8.0, 0.4)))
    _walk_legs(b, t, origin, 0.0, prog, period=period, phase=0.1, width=10.0, stance=0.64, lift=7.0)
    # A rides: pelvis behind and above B's pelvis, lagging the bob a little.
    Rb = b.frame(rig_b.skeleton.names[0])
    lag = _wave(t, 1.5, 2 / period, 0.2)
    root_a = root_b + _apply(Rb, [0.0, 10.0, -24.0]) + lag[:, None] * _UP
    a.torso(root_a, yaw=_wave(t, 4.0, 1 / period, 0.05), pitch=16.0 + _wave(t, 2.0, 2 / period, 0.3),
            roll=_wave(t, 2.0, 1 / period, 0.05), spine=(10.0, 0.0, _wave(t, 4.0, 0.5)),
            neck=(6.0, 18.0, -10.0), head=(-6.0, 8.0, -15.0 + _wave(t, 10.0, 0.35)))
    # A's legs round B's waist, ankles crossed in front of B's belly.
    for side, sgn in (("l", 1.0), ("r", -1.0)):
        swing = _wave(t, 2.0, 1 / period, 0.3 if side == "l" else 0.8)
        ankle = root_b + _apply(Rb, [-sgn * 7.0, -14.0 + swing, 28.0 + sgn * 2.0])
        pole = _apply(Rb, [sgn * 1.0, 0.3, 0.4])
        foot = Rb @ _ry(np.full(F, -sgn * 60.0)) @ _rx(np.full(F, -20.0))
        a.leg(side, ankle, pole, foot)
    # A's arms over B's shoulders, forearms crossing on B's upper chest.
    Cb = b.frame()
    for side, sgn in (("l", 1.0), ("r", -1.0)):
        drift = _wave(t, 1.5, 0.5, 0.25 * sgn)
        wrist = b.canon("chest") + _apply(Cb, [-sgn * 7.0 + drift, 2.0, 15.0])
        pole = _apply(Cb, [sgn * 1.0, 0.6, 0.1])
        hand = _apply(Cb, [-sgn * 1.0, -0.35, 0.15])
        palm = _apply(Cb, [0.0, 0.0, -1.0])
        a.arm(side, wrist, pole, hand, palm)
    # B's hands hook under A's knees.
    for side, sgn in (("l", 1.0), ("r", -1.0)):
        knee = a.canon(f"{side}_knee")
        wrist = knee + _apply(Rb, [sgn * 1.0, -7.0, -13.0])
        b.arm(side, wrist, _apply(Rb, [sgn * 1.0, -0.2, -0.6]), _apply(Rb, [-sgn * 0.8, 0.2, 0.5]),
              _apply(Rb, [0.0, 1.0, 0.0]))
    return a, b


def scene_walk_assist(rig_a: Rig, rig_b: Rig) -> tuple[Body, Body]:
    """B helps A walk: A's right arm over B's shoulders, B's left arm round A's waist; A limps
    on the left leg."""
    F = 90
    t = _time(F)
    a, b = Body(rig_a, F), Body(rig_b, F)
    period = 1.3
    prog = _keys(t, [0.0, 0.6, 3.0], [0.0, 18.0, 160.0])
    u = t / period
    origin_b = np.array([0.0, 0.0, -80.0])
    origin_a = np.array([40.0, 0.0, -80.0])
    fwd = np.array([0.0, 0.0, 1.0])
    root_b = origin_b + prog[:, None] * fwd
    root_b[:, 1] = rig_b.standing_height - 6.0 - 1.2 * np.cos(4 * np.pi * u)
    root_b[:, 0] += 1.5 * np.sin(2 * np.pi * u)
    b.torso(root_b, yaw=_wave(t, 3.0, 1 / period) + 4.0, pitch=5.0, roll=-3.0,
            spine=(4.0, -4.0 + _wave(t, 1.5, 1 / period), _wave(t, -4.0, 1 / period)),
            neck=(0.0, 0.0, 8.0), head=(3.0, 0.0, 10.0 + _wave(t, 6.0, 0.4)))
    _walk_legs(b, t, origin_b, 0.0, prog, period=period, phase=0.5, width=10.0)
    # A limps: a dip and a lean on the helper when the bad (left) leg takes weight.
    limp = np.maximum(0.0, np.sin(2 * np.pi * (u + 0.1)))
    root_a = origin_a + prog[:, None] * fwd
    root_a[:, 1] = rig_a.standing_height - 5.0 - 3.5 * limp
    root_a[:, 0] -= 2.0 * limp
    a.torso(root_a, yaw=-4.0 + _wave(t, 3.0, 1 / period, 0.1), pitch=10.0 + 3.0 * limp,
            roll=5.0 + 4.0 * limp, spine=(8.0, 6.0 + 3.0 * limp, _wave(t, 4.0, 1 / period)),
            neck=(5.0, -4.0, 0.0), head=(10.0 * limp, -4.0, _wave(t, 5.0, 0.3)))
    _walk_legs(a, t, origin_a, 0.0, prog, period=period, phase=0.0, width=10.0, lift=6.0, stance=0.6)
    # A's right arm behind B's neck, wrist on B's right shoulder, hand down B's chest.
    Cb = b.frame()
    wrist = b.canon("r_shoulder") + _apply(Cb, [4.0, 9.0, 1.0]) + _wave(t, 1.5, 1 / period)[:, None] * _UP
    a.arm("r", wrist, _apply(Cb, [0.0, 0.3, -1.0]), _apply(Cb, [0.5, -0.5, 0.7]),
          _apply(Cb, [0.0, -0.2, -1.0]))
    _hang(a, "l", swing=_wave(t, 10.0, 1 / period, 0.3), abduct=12.0, bend=25.0)
    # B's left arm behind A's back, hand on A's left hip; B's right hand holds A's right hand.
    Pa = a.frame(rig_a.skeleton.names[0])
    waist = a.canon("spine") + _apply(Pa, [13.0, -4.0, -6.0]) + _wave(t, 1.0, 1 / period, 0.2)[:, None] * _UP
    b.arm("l", waist, _apply(Pa, [0.0, -0.5, -1.0]), _apply(Pa, [-0.2, -0.2, 1.0]), _apply(Pa, [-1.0, 0.0, 0.0]))
    grip = a.hand_tip("r") + _apply(Cb, [-5.0, -4.0, 8.0])
    b.arm("r", grip, _apply(Cb, [-1.0, -1.0, -0.2]), _apply(Cb, [0.6, 0.3, -0.5]), _apply(Cb, [0.0, 0.0, -1.0]))
    return a, b


def scene_hug(rig_a: Rig, rig_b: Rig) -> tuple[Body, Body]:
    """Face to face: A and B step in and hug (the taller A's arms over B's shoulders, B's
    arms round A's waist), rock side to side, and A pats B's back."""
    F = 80
    t = _time(F)
    a, b = Body(rig_a, F), Body(rig_b, F)
    close = _ramp(t, 0.45, 1.2)
    rock = close * (_wave(t, 1.0, 0.55, 0.1) + _wave(t, 0.45, 1.4, 0.3))
    for body, sgn, period in ((a, 1.0, 1.0), (b, -1.0, 1.05)):
        rig = body.rig
        start, stop = 95.0, 19.0
        prog = (start - stop) * _keys(t, [0.0, 0.4, 1.0, 2.67], [0.0, 0.45, 1.0, 1.0])
        # Each stands a little to its own left so the heads pass and the feet interleave.
        origin = np.array([6.0 * sgn, 0.0, -sgn * start])
        yaw0 = 0.0 if sgn > 0 else 180.0
        root = origin + prog[:, None] * np.array([0.0, 0.0, sgn])
        root[:, 1] = rig.standing_height - 2.5 - 2.0 * close
        root[:, 0] += 2.5 * rock
        body.torso(root, yaw=yaw0 + 7.0 * rock, pitch=4.0 * close, roll=-3.0 * rock * sgn,
                   spine=(6.0 * close, 3.0 * rock, 4.0 * rock),
                   neck=(4.0 * close, 0.0, 0.0),
                   head=(5.0 * close + 6.0 * close * _wave(t, 1.0, 0.9, 0.3 * sgn), -10.0 * close,
                         25.0 * close + 8.0 * close * _wave(t, 1.0, 0.6, 0.2 * sgn)))
        _walk_legs(body, t, origin, yaw0, prog, period=period, phase=0.1 * sgn, width=10.0)
    # A (the taller) puts both arms over B's shoulders round B's upper back; B hugs A's
    # waist under A's arms. In the partner's frame +X is the partner's left, -Z the back.
    Ca, Cb = a.frame(), b.frame()
    pat = _ramp(t, 1.6, 1.8) * _wave(t, 1.0, 2.2) * (1 - _ramp(t, 2.3, 2.5))
    for side, sgn in (("l", 1.0), ("r", -1.0)):
        # A's left hand reaches B's right side of the back (B-local -X), and so on.
        wrist = b.canon("chest") + _apply(Cb, [-sgn * 6.0, 6.0, -15.0])
        if side == "l":
            wrist = wrist + (3.0 * pat)[:, None] * _apply(Cb, [0.0, 0.0, -1.0])
        a.arm(side, *_mix_arm(close, _free_arm(a, side, 0.0, 8.0, 18.0), wrist,
                              _apply(Ca, [sgn * 1.0, 0.7, -0.2]), _apply(Cb, [sgn * 1.0, -0.3, -0.3]),
                              _apply(Cb, [0.0, 0.0, 1.0]), bulge=_apply(Cb, [-sgn * 25.0, 12.0, 0.0])))
        waist = 0.6 * a.canon("spine") + 0.4 * a.canon("chest") + _apply(
            Ca, [-sgn * 8.0, 3.0 * _wave(t, 1.0, 1.1, 0.5 * sgn), -10.0])
        b.arm(side, *_mix_arm(_ramp(t, 0.55, 1.3), _free_arm(b, side, 0.0, 8.0, 18.0), waist,
                              _apply(Cb, [sgn * 1.0, -0.6, -0.2]), _apply(Ca, [sgn * 1.0, 0.0, -0.3]),
                              _apply(Ca, [0.0, 0.0, 1.0]), bulge=_apply(Ca, [-sgn * 25.0, 0.0, 0.0])))
    return a, b


#: name -> (scene function, rig family "cmu" or "mixamo").
SCENES: dict[str, tuple[Callable, str]] = {
    "apart": (scene_apart, "cmu"),
    "handshake": (scene_handshake, "cmu"),
    "headlock": (scene_headlock, "cmu"),
    "headlock_b": (scene_headlock_b, "cmu"),
    "front_headlock": (scene_front_headlock, "cmu"),
    "headlock_swapped": (scene_headlock_swapped, "cmu"),
    "piggyback": (scene_piggyback, "cmu"),
    "walk_assist": (scene_walk_assist, "cmu"),
    "hug": (scene_hug, "mixamo"),
}

# Character A is a 175 cm person; B is 6 % smaller, with a little wider hips and shorter arms.
_RIGS = {
    "cmu": (lambda: cmu_rig(1.0), lambda: cmu_rig(0.94, hips=1.06, arms=0.97)),
    "mixamo": (lambda: mixamo_rig(1.0), lambda: mixamo_rig(0.94, hips=1.06, arms=0.97)),
}


def make_scene(name: str) -> tuple[Body, Body]:
    """Build scene ``name`` (a key of :data:`SCENES`): the posed Bodies of A and B."""
    try:
        fn, family = SCENES[name]
    except KeyError:
        raise KeyError(f"unknown scene {name!r}; known: {', '.join(SCENES)}") from None
    make_a, make_b = _RIGS[family]
    return fn(make_a(), make_b())


def generate(out_dir, names: Sequence[str] | None = None) -> list[Path]:
    """Write ``<name>_A.bvh`` and ``<name>_B.bvh`` for each scene into ``out_dir``.

    Returns the written paths (A then B for each scene, in :data:`SCENES` order).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in (names or list(SCENES)):
        a, b = make_scene(name)
        for tag, body in (("A", a), ("B", b)):
            written.append(write_bvh(out / f"{name}_{tag}.bvh", body.motion()))
    return written
