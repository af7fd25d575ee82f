"""Canonical body graph: joints, segments, end effectors and the 10 end-effector paths.

In: nothing (constants). Out: the fixed tree every skeleton is mapped onto, as index
arrays that the later stages use to gather segments and paths.

Every character is reduced to the same 22-joint tree (Fig. 5 of the paper). A *segment*
is the straight bone from a joint's parent to the joint, oriented parent -> child; there
are 21. The five end effectors are ``head``, ``l_hand``, ``r_hand``, ``l_foot`` and
``r_foot`` (the joints ``head_end``, ``l_hand_end``, ...). A *path* joins two end effectors
through the tree and is oriented from the first to the second in that order, so path
``l_hand-r_foot`` starts at the left hand. A *path pair* is (path of character A, path of
character B); its index is ``10 * a + b``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

JOINTS: tuple[str, ...] = (
    "pelvis", "spine", "chest", "neck", "head", "head_end",
    "l_shoulder", "l_elbow", "l_wrist", "l_hand_end",
    "r_shoulder", "r_elbow", "r_wrist", "r_hand_end",
    "l_hip", "l_knee", "l_ankle", "l_foot_end",
    "r_hip", "r_knee", "r_ankle", "r_foot_end",
)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINTS)}

PARENT: dict[str, str] = {
    "spine": "pelvis", "chest": "spine", "neck": "chest", "head": "neck", "head_end": "head",
    "l_shoulder": "chest", "l_elbow": "l_shoulder", "l_wrist": "l_elbow", "l_hand_end": "l_wrist",
    "r_shoulder": "chest", "r_elbow": "r_shoulder", "r_wrist": "r_elbow", "r_hand_end": "r_wrist",
    "l_hip": "pelvis", "l_knee": "l_hip", "l_ankle": "l_knee", "l_foot_end": "l_ankle",
    "r_hip": "pelvis", "r_knee": "r_hip", "r_ankle": "r_knee", "r_foot_end": "r_ankle",
}

# One segment per non-root joint, named anatomically; oriented parent -> child.
SEGMENTS: tuple[tuple[str, str, str], ...] = (
    ("lumbar", "pelvis", "spine"), ("thorax", "spine", "chest"),
    ("lower_neck", "chest", "neck"), ("neck", "neck", "head"), ("head", "head", "head_end"),
    ("l_clavicle", "chest", "l_shoulder"), ("l_upper_arm", "l_shoulder", "l_elbow"),
    ("l_forearm", "l_elbow", "l_wrist"), ("l_hand", "l_wrist", "l_hand_end"),
    ("r_clavicle", "chest", "r_shoulder"), ("r_upper_arm", "r_shoulder", "r_elbow"),
    ("r_forearm", "r_elbow", "r_wrist"), ("r_hand", "r_wrist", "r_hand_end"),
    ("l_pelvis", "pelvis", "l_hip"), ("l_thigh", "l_hip", "l_knee"),
    ("l_shin", "l_knee", "l_ankle"), ("l_foot", "l_ankle", "l_foot_end"),
    ("r_pelvis", "pelvis", "r_hip"), ("r_thigh", "r_hip", "r_knee"),
    ("r_shin", "r_knee", "r_ankle"), ("r_foot", "r_ankle", "r_foot_end"),
)
SEGMENT_NAMES: tuple[str, ...] = tuple(s[0] for s in SEGMENTS)
SEGMENT_START = np.array([JOINT_INDEX[s[1]] for s in SEGMENTS], dtype=np.intp)
SEGMENT_END = np.array([JOINT_INDEX[s[2]] for s in SEGMENTS], dtype=np.intp)
N_JOINTS = len(JOINTS)
N_SEGMENTS = len(SEGMENTS)

END_EFFECTORS: tuple[str, ...] = ("head", "l_hand", "r_hand", "l_foot", "r_foot")
END_EFFECTOR_JOINT: dict[str, str] = {
    "head": "head_end", "l_hand": "l_hand_end", "r_hand": "r_hand_end",
    "l_foot": "l_foot_end", "r_foot": "r_foot_end",
}


def _joint_chain_to_root(joint: str) -> list[str]:
    chain = [joint]
    while chain[-1] in PARENT:
        chain.append(PARENT[chain[-1]])
    return chain


def _joint_path(start: str, end: str) -> list[str]:
    """Joints from ``start`` to ``end`` through the tree (both included)."""
    up = _joint_chain_to_root(start)
    down = _joint_chain_to_root(end)
    common = next(j for j in up if j in down)
    return up[: up.index(common) + 1] + list(reversed(down[: down.index(common)]))


def _build_paths():
    names, joints, segments, signs = [], [], [], []
    by_child = {s[2]: k for k, s in enumerate(SEGMENTS)}
    for i, first in enumerate(END_EFFECTORS):
        for second in END_EFFECTORS[i + 1:]:
            path = _joint_path(END_EFFECTOR_JOINT[first], END_EFFECTOR_JOINT[second])
            segs, sgn = [], []
            for u, v in zip(path[:-1], path[1:]):
                if PARENT.get(v) == u:      # walking parent -> child: along the segment
                    segs.append(by_child[v]); sgn.append(1)
                else:                        # child -> parent: against it
                    segs.append(by_child[u]); sgn.append(-1)
            names.append(f"{first}-{second}")
            joints.append([JOINT_INDEX[j] for j in path])
            segments.append(segs)
            signs.append(sgn)
    return tuple(names), joints, segments, signs


PATH_NAMES, _PATH_JOINTS, _PATH_SEGMENTS, _PATH_SIGNS = _build_paths()
N_PATHS = len(PATH_NAMES)            # 10
N_PATH_PAIRS = N_PATHS * N_PATHS     # 100
MAX_PATH_LENGTH = max(len(s) for s in _PATH_SEGMENTS)  # segments in the longest path (10)

# Padded index arrays, shape (N_PATHS, MAX_PATH_LENGTH); padding has sign 0.
PATH_LENGTH = np.array([len(s) for s in _PATH_SEGMENTS], dtype=np.intp)
PATH_SEGMENT = np.zeros((N_PATHS, MAX_PATH_LENGTH), dtype=np.intp)
PATH_SIGN = np.zeros((N_PATHS, MAX_PATH_LENGTH), dtype=np.float64)
# Joints along each path, shape (N_PATHS, MAX_PATH_LENGTH + 1); padding repeats the last joint.
PATH_JOINT = np.zeros((N_PATHS, MAX_PATH_LENGTH + 1), dtype=np.intp)
for _p in range(N_PATHS):
    _n = PATH_LENGTH[_p]
    PATH_SEGMENT[_p, :_n] = _PATH_SEGMENTS[_p]
    PATH_SIGN[_p, :_n] = _PATH_SIGNS[_p]
    PATH_JOINT[_p, : _n + 1] = _PATH_JOINTS[_p]
    PATH_JOINT[_p, _n + 1:] = _PATH_JOINTS[_p][-1]


class PathTables(NamedTuple):
    """The padded path index arrays as one record, for compiled kernels (numba reads it).

    Attributes
    ----------
    segment : numpy.ndarray
        intp (N_PATHS, MAX_PATH_LENGTH): segments along each path (:data:`PATH_SEGMENT`).
    sign : numpy.ndarray
        float64, same shape: +1/-1 where the path runs along/against a segment, 0 in padding.
    joint : numpy.ndarray
        intp (N_PATHS, MAX_PATH_LENGTH + 1): joints along each path (:data:`PATH_JOINT`).
    length : numpy.ndarray
        intp (N_PATHS,): segments in each path (:data:`PATH_LENGTH`).
    """

    segment: np.ndarray
    sign: np.ndarray
    joint: np.ndarray
    length: np.ndarray


PATH_TABLES = PathTables(PATH_SEGMENT, PATH_SIGN, PATH_JOINT, PATH_LENGTH)

PATH_PAIR_NAMES: tuple[str, ...] = tuple(f"{a}/{b}" for a in PATH_NAMES for b in PATH_NAMES)


def path_pair_index(path_a: str, path_b: str) -> int:
    """Index (0..99) of the pair (path ``path_a`` of A, path ``path_b`` of B)."""
    return PATH_NAMES.index(path_a) * N_PATHS + PATH_NAMES.index(path_b)


def _mirror_tables():
    swap_lr = {n: (n.replace("l_", "#").replace("r_", "l_").replace("#", "r_")) for n in END_EFFECTORS}
    path_map, reversed_ = [], []
    for name in PATH_NAMES:
        first, second = (swap_lr[e] for e in name.split("-"))
        if f"{first}-{second}" in PATH_NAMES:
            path_map.append(PATH_NAMES.index(f"{first}-{second}")); reversed_.append(False)
        else:
            path_map.append(PATH_NAMES.index(f"{second}-{first}")); reversed_.append(True)
    return np.array(path_map, dtype=np.intp), np.array(reversed_, dtype=bool)


# Left/right exchange: path p of a posture is path MIRROR_PATH[p] of its mirror image, walked
# backwards where MIRROR_REVERSED[p] (l_hand-r_hand and l_foot-r_foot).
MIRROR_PATH, MIRROR_REVERSED = _mirror_tables()
MIRROR_JOINT = np.array(
    [JOINT_INDEX[j.replace("l_", "#").replace("r_", "l_").replace("#", "r_")] for j in JOINTS],
    dtype=np.intp,
)
