"""Map BVH skeletons onto the canonical 22-joint body and compute its joint positions.

In: a :class:`~tangleidx.bvh_io.Motion` (or a BVH path) and optionally a mapping
(canonical joint -> source joint name, from a dict or a TOML/JSON ``--skeleton-map`` file).
Out: ``(F, 22, 3)`` float64 positions in :data:`tangleidx.body.JOINTS` order, file units,
wrapped with the mapping and metadata in a :class:`Character`.

Detection (:func:`detect_mapping`) works on *normalised* names: namespace (``mixamorig:``,
``Character1:``), known rig prefixes (``mixamorig``, ``Bip01``) and any prefix shared by
every joint are dropped, the rest is lower-cased and separators (``_ - . space``) removed,
so ``mixamorig:LeftForeArm``, ``Left_ForeArm`` and ``leftforearm`` all read
``leftforearm``. Limbs are found by alias tables searched in structural scopes (the
shoulder among the elbow's ancestors, the wrist among its descendants, ...); the trunk by
the chain from the pelvis to the head: ``chest`` is the highest spine-like joint (spine*,
chest, thorax, ...) below the neck, ``spine`` the lowest spine-like joint away from the
pelvis, ``neck`` the lowest joint above the chest away from it (cgspeed's ``Neck`` sits on
``Spine1``, so ``Neck1`` is taken). End effectors (``head_end``, ``*_hand_end``,
``*_foot_end``) are an explicitly named end if there is one, else the descendant farthest
from the head / wrist / ankle in the rest pose. docs/SKELETONS.md lists every name.
"""

from __future__ import annotations

import json
import re
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Union

import numpy as np

from . import body
from .bvh_io import Motion, Skeleton, read_bvh
from .errors import SkeletonError
from .kinematics import forward_kinematics

__all__ = ["Character", "detect_mapping", "load_mapping", "validate_mapping",
           "canonical_positions", "load_character", "normalise_name", "unit_hint", "ALIASES"]

PathLike = Union[str, Path]

# ---------------------------------------------------------------------------------------
# Name tables (normalised spellings)

_SIDES = {"l": ("left", "l"), "r": ("right", "r")}


def _sided(side: str, *bases: str) -> tuple[str, ...]:
    """``leftX, lX, Xleft, Xl`` for each base X, in that priority."""
    out = []
    for b in bases:
        for s in _SIDES[side]:
            out += [s + b, b + s]
    return tuple(dict.fromkeys(out))


def _limb_aliases(side: str) -> dict[str, tuple[tuple[str, ...], ...]]:
    """Alias groups per canonical limb joint; earlier groups win over later ones."""
    s = side
    return {
        f"{s}_hip": (_sided(s, "hip", "upleg", "upperleg", "thigh"),),
        f"{s}_knee": (_sided(s, "knee", "lowerleg", "lowleg", "shin", "calf", "leg"),),
        f"{s}_ankle": (_sided(s, "ankle", "foot"),),
        f"{s}_foot_end": (_sided(s, "footend", "toeend", "toebaseend", "toesend", "toetip",
                                 "foottip"),),
        f"{s}_elbow": (_sided(s, "elbow", "forearm", "lowerarm", "lowarm"),),
        # upper-arm names beat shoulder names: where both exist, "shoulder" is the clavicle
        f"{s}_shoulder": (_sided(s, "arm", "upperarm", "uparm", "shldr", "humerus"),
                          _sided(s, "shoulder")),
        f"{s}_wrist": (_sided(s, "wrist", "hand"),),
        f"{s}_hand_end": (_sided(s, "handend", "handtip", "handsite", "fingertip"),),
    }


ALIASES: dict[str, tuple[tuple[str, ...], ...]] = {
    "pelvis": (("pelvis", "hips", "hip", "pelvisroot"),),
    "head": (("head",),),
    "head_end": (("headend", "headtopend", "headtop", "headtip", "headsite", "headendsite"),),
    **_limb_aliases("l"),
    **_limb_aliases("r"),
}
"""Canonical joint -> groups of normalised source names tried in order (the trunk joints
spine, chest and neck are found structurally, see the module docstring)."""

_SPINE_LIKE = re.compile(r"^(spine\d*|chest\d*|upperchest|lowerchest|thorax|torso\d*|abdomen\d*|"
                         r"lowerback|upperback|back\d*|waist|spinelower|spinemid|spineupper|"
                         r"lowerspine|midspine|upperspine)$")
_NECK_LIKE = re.compile(r"^(neck\d*|lowerneck|upperneck|neckbase|necklower|neckupper)$")
_KNOWN_PREFIX = re.compile(r"^(mixamorig\d*|bip0*1|biped\d*|character\d*|ccbase)")
_SEPARATORS = re.compile(r"[\s_\-.|]+")


def normalise_name(name: str) -> str:
    """Normalised form of a joint name (see the module docstring): ``'mixamorig:Left_Arm'`` ->
    ``'leftarm'``."""
    s = str(name).strip()
    if ":" in s:
        s = s.rsplit(":", 1)[1]
    s = _SEPARATORS.sub("", s.lower())
    return _KNOWN_PREFIX.sub("", s)


def _normalised_names(skeleton: Skeleton) -> list[str]:
    raw = []
    for n in skeleton.names:
        s = str(n).strip()
        if ":" in s:
            s = s.rsplit(":", 1)[1]
        raw.append(s.lower())
    # a prefix every joint shares (ending at a separator), e.g. "char_"; End Sites follow it too
    if len(raw) > 1:
        common = raw[0]
        for r in raw[1:]:
            while not r.startswith(common):
                common = common[:-1]
        cut = max(common.rfind(c) for c in " _-.|")
        if cut > 0:
            raw = [r[cut + 1:] for r in raw]
    return [_KNOWN_PREFIX.sub("", _SEPARATORS.sub("", r)) for r in raw]


# ---------------------------------------------------------------------------------------
# Detection

class _Resolver:
    def __init__(self, skeleton: Skeleton, path):
        self.sk = skeleton
        self.path = path
        self.norm = _normalised_names(skeleton)
        self.rest = skeleton.rest_positions()
        extent = float(np.ptp(self.rest, axis=0).max()) if skeleton.n_joints > 1 else 0.0
        self.eps = 1e-9 * max(extent, 1e-300)
        self.found: dict[str, int] = {}

    def dist(self, a: int, b: int) -> float:
        return float(np.linalg.norm(self.rest[a] - self.rest[b]))

    def find(self, canonical: str, scope) -> int | None:
        scope = list(scope)
        for group in ALIASES[canonical]:
            hits = [j for j in scope if self.norm[j] in group]
            if len(hits) > 1:
                # several joints of one group: the earliest alias wins if it is unique
                best = min(group.index(self.norm[j]) for j in hits)
                hits = [j for j in hits if group.index(self.norm[j]) == best]
            if len(hits) > 1:
                names = ", ".join(self.sk.names[j] for j in hits)
                raise SkeletonError(f"ambiguous skeleton: {canonical} could be any of {names}; "
                                    "pass a --skeleton-map (see docs/SKELETONS.md)", self.path)
            if hits:
                return hits[0]
        return None

    def farthest(self, joint: int) -> int | None:
        below = self.sk.descendants(joint)
        if not below:
            return None
        d = np.linalg.norm(self.rest[below] - self.rest[joint], axis=1)
        k = int(np.argmax(d))
        return below[k] if d[k] > self.eps else None

    def lca(self, a: int, b: int) -> int:
        up = [a] + self.sk.ancestors(a)
        bs = set([b] + self.sk.ancestors(b))
        return next(j for j in up if j in bs)

    def is_ancestor(self, a: int, b: int) -> bool:
        """True if joint a is a strict ancestor of joint b."""
        return a in self.sk.ancestors(b)


def detect_mapping(skeleton: Skeleton, path: PathLike | None = None,
                   partial: Mapping[str, str] | None = None) -> dict[str, str]:
    """Find the source joint of every canonical joint.

    Parameters
    ----------
    skeleton
        the BVH skeleton.
    path
        the file it came from (only used in error messages).
    partial
        canonical -> source names already fixed (e.g. from a ``--skeleton-map``);
        the rest is detected around them.

    Returns
    -------
    dict[str, str]
        ``{canonical: source name}`` for all 22 :data:`tangleidx.body.JOINTS`, in that order.

    Raises
    ------
    SkeletonError
        some canonical joints are not found (all are listed), a name is
        ambiguous, or the result is not a valid body (see :func:`validate_mapping`).
    """
    r = _Resolver(skeleton, path)
    sk = skeleton
    if partial:
        _check_keys_and_sources(partial, skeleton, path)
        r.found.update({c: sk.index(s) for c, s in partial.items()})
    f = r.found
    everything = range(sk.n_joints)

    def need(canonical, scope_fn, fallback=None):
        if canonical in f:
            return
        j = r.find(canonical, scope_fn())
        if j is None and fallback is not None:
            j = fallback()
        if j is not None:
            f[canonical] = j

    # Each limb from its middle joint (knee, elbow): the upper joint among its ancestors, the
    # lower one among its descendants, the end beyond the lower one (or its farthest point).
    limbs = (("knee", "hip", "ankle", "foot_end"), ("elbow", "shoulder", "wrist", "hand_end"))
    for side in ("l", "r"):
        for middle, upper, lower, end in ((f"{side}_{j}" for j in limb) for limb in limbs):
            need(middle, lambda: everything)
            if middle in f:
                need(upper, lambda: sk.ancestors(f[middle]))
                need(lower, lambda: sk.descendants(f[middle]))
            elif lower not in f:
                need(lower, lambda: everything)
            if lower in f:
                need(end, lambda: sk.descendants(f[lower]), lambda: r.farthest(f[lower]))

    hips = [f[k] for k in ("l_hip", "r_hip") if k in f]
    need("pelvis", lambda: [j for j in everything if all(r.is_ancestor(j, h) for h in hips)],
         (lambda: r.lca(*hips)) if len(hips) == 2 else None)
    need("head", lambda: everything)
    if "head" in f:
        need("head_end", lambda: sk.descendants(f["head"]), lambda: r.farthest(f["head"]))
    _detect_trunk(r)

    missing = [c for c in body.JOINTS if c not in f]
    if missing:
        raise SkeletonError(f"cannot map the skeleton onto the canonical body: not found: "
                            f"{', '.join(missing)}; pass a --skeleton-map (see docs/SKELETONS.md)",
                            path)
    mapping = {c: sk.names[f[c]] for c in body.JOINTS}
    validate_mapping(skeleton, mapping, path)
    return mapping


def _detect_trunk(r: _Resolver) -> None:
    """spine, chest and neck from the chain pelvis -> head (or -> the shoulders' branch point)."""
    f, sk, norm = r.found, r.sk, r.norm
    if "pelvis" not in f:
        return
    pelvis = f["pelvis"]
    shoulders = [f[k] for k in ("l_shoulder", "r_shoulder") if k in f]
    if "head" in f:
        top, top_inclusive = f["head"], False
    elif len(shoulders) == 2:
        top, top_inclusive = r.lca(*shoulders), True
    else:
        return
    up = ([top] if top_inclusive else []) + sk.ancestors(top)
    if pelvis not in up:
        return
    chain = list(reversed(up[: up.index(pelvis)]))   # just above the pelvis ... top

    if "chest" not in f:
        spiny = [j for j in chain if _SPINE_LIKE.match(norm[j]) and not _NECK_LIKE.match(norm[j])]
        if spiny:
            f["chest"] = spiny[-1]
        elif len(shoulders) == 2:
            branch = r.lca(*shoulders)
            if branch in chain and not _NECK_LIKE.match(norm[branch]) and branch != f.get("head"):
                f["chest"] = branch
    if "chest" not in f:
        return
    chest = f["chest"]
    if "spine" not in f and chest in chain:
        below = chain[: chain.index(chest)]
        away = [j for j in below if r.dist(j, pelvis) > r.eps and r.dist(j, chest) > r.eps]
        spiny = [j for j in away if _SPINE_LIKE.match(norm[j])]
        if spiny or away:
            f["spine"] = (spiny or away)[0]
    if "neck" not in f:
        if "head" in f and chest in chain:
            above = [j for j in chain[chain.index(chest) + 1:] if r.dist(j, chest) > r.eps]
        else:  # no head: neck-like joints below the chest, outside the arms
            arms = set()
            for s in shoulders:
                arms.update([s] + sk.descendants(s))
            above = [j for j in sk.descendants(chest)
                     if j not in arms and _NECK_LIKE.match(norm[j]) and r.dist(j, chest) > r.eps]
            above.sort(key=lambda j: len(sk.ancestors(j)))
        necky = [j for j in above if _NECK_LIKE.match(norm[j])]
        if necky or above:
            f["neck"] = (necky or above)[0]


# ---------------------------------------------------------------------------------------
# Validation and explicit maps

def _check_keys_and_sources(mapping: Mapping[str, str], skeleton: Skeleton | None, path) -> None:
    unknown = [k for k in mapping if k not in body.JOINT_INDEX]
    if unknown:
        raise SkeletonError(f"unknown canonical joints in the map: {', '.join(map(str, unknown))} "
                            f"(valid: {', '.join(body.JOINTS)})", path)
    bad = [k for k, v in mapping.items() if not isinstance(v, str) or not v]
    if bad:
        raise SkeletonError(f"map values must be joint names (strings): {', '.join(bad)}", path)
    seen: dict[str, str] = {}
    for k, v in mapping.items():
        if v in seen:
            raise SkeletonError(f"map gives the same source joint {v!r} to {seen[v]} and {k}", path)
        seen[v] = k
    if skeleton is not None:
        absent = [v for v in mapping.values() if v not in skeleton.names]
        if absent:
            raise SkeletonError(f"map names source joints that are not in the skeleton: "
                                f"{', '.join(absent)}", path)


def validate_mapping(skeleton: Skeleton, mapping: Mapping[str, str],
                     path: PathLike | None = None) -> None:
    """Check that ``mapping`` (canonical -> source, complete) forms a usable body.

    Every canonical joint is present, sources exist and are distinct, each canonical
    joint's source lies below its canonical parent's source in the BVH tree, and no
    canonical segment has zero length in the rest pose. Raises SkeletonError naming the
    offending joints.
    """
    _check_keys_and_sources(mapping, skeleton, path)
    missing = [c for c in body.JOINTS if c not in mapping]
    if missing:
        raise SkeletonError(f"map is missing canonical joints: {', '.join(missing)}", path)
    idx = {c: skeleton.index(mapping[c]) for c in body.JOINTS}
    wrong = [f"{c} ({mapping[c]} is not below {mapping[p]})" for c, p in body.PARENT.items()
             if idx[p] not in skeleton.ancestors(idx[c])]
    if wrong:
        raise SkeletonError(f"mapped joints do not follow the body tree: {'; '.join(wrong)}", path)
    rest = skeleton.rest_positions()
    extent = float(np.ptp(rest, axis=0).max())
    zero = [f"{name} ({mapping[a]}->{mapping[b]})" for name, a, b in body.SEGMENTS
            if np.linalg.norm(rest[idx[a]] - rest[idx[b]]) <= 1e-9 * extent]
    if zero:
        raise SkeletonError(f"canonical segments of zero length in the rest pose: {', '.join(zero)}",
                            path)


def load_mapping(path: PathLike, skeleton: Skeleton | None = None) -> dict[str, str]:
    """Read a ``--skeleton-map`` file (TOML or JSON; see docs/SKELETONS.md).

    The file is a table ``canonical joint = "source joint"`` (at the top level or under a
    ``mapping`` key). It may be partial; :func:`load_character` detects the rest.

    Parameters
    ----------
    path
        ``.toml`` or ``.json`` file (other suffixes: JSON is tried, then TOML).
    skeleton
        if given, the source names are checked against it.

    Returns
    -------
    dict[str, str]
        ``{canonical: source}`` as in the file.

    Raises
    ------
    SkeletonError
        unreadable or malformed file, unknown canonical names, non-string or
        repeated sources, or (with ``skeleton``) source joints the skeleton lacks.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SkeletonError("skeleton map not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SkeletonError(f"cannot read the skeleton map: {exc}", path) from None
    suffix = path.suffix.lower()
    parsers = {".toml": ("TOML",), ".json": ("JSON",)}.get(suffix, ("JSON", "TOML"))
    data, errors = None, []
    for kind in parsers:
        try:
            data = tomllib.loads(text) if kind == "TOML" else json.loads(text)
            break
        except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
            errors.append(f"{kind}: {exc}")
    if data is None:
        raise SkeletonError(f"skeleton map is not valid {' or '.join(parsers)}: {'; '.join(errors)}",
                            path)
    if isinstance(data, dict) and set(data) == {"mapping"} and isinstance(data["mapping"], dict):
        data = data["mapping"]
    if not isinstance(data, dict):
        raise SkeletonError("skeleton map must be a table of canonical joint = source joint", path)
    nested = [k for k, v in data.items() if isinstance(v, (dict, list))]
    if nested:
        raise SkeletonError(f"skeleton map values must be joint names, not tables: "
                            f"{', '.join(nested)}", path)
    mapping = dict(data)
    _check_keys_and_sources(mapping, skeleton, path)
    return {c: mapping[c] for c in body.JOINTS if c in mapping}


# ---------------------------------------------------------------------------------------
# Positions and characters

def canonical_positions(motion: Motion, mapping: Mapping[str, str]) -> np.ndarray:
    """World positions of the canonical joints.

    Parameters
    ----------
    motion
        the BVH motion.
    mapping
        complete canonical -> source map (e.g. from :func:`detect_mapping`).

    Returns
    -------
    numpy.ndarray
        ``(F, 22, 3)`` float64 in :data:`tangleidx.body.JOINTS` order, file units.

    Raises
    ------
    SkeletonError
        the map is incomplete or names joints the skeleton lacks.
    """
    sk = motion.skeleton
    missing = [c for c in body.JOINTS if c not in mapping]
    if missing:
        raise SkeletonError(f"map is missing canonical joints: {', '.join(missing)}", motion.path)
    absent = [mapping[c] for c in body.JOINTS if mapping[c] not in sk.names]
    if absent:
        raise SkeletonError(f"map names source joints that are not in the skeleton: "
                            f"{', '.join(absent)}", motion.path)
    idx = np.array([sk.index(mapping[c]) for c in body.JOINTS], dtype=np.intp)
    return np.take(forward_kinematics(sk, motion.frames), idx, axis=1)   # (3x a fancy index here)


def unit_hint(skeleton: Skeleton, mapping: Mapping[str, str]) -> str:
    """A guess of the length unit from the rest-pose hips height.

    The height is the pelvis's distance above the lowest foot point (ankles and foot ends)
    along the pelvis -> head direction. Adult hips stand ~0.8-1.0 m high, so the guess is
    ``"m"`` (0.4-1.5), ``"CMU (~5.6 cm)"`` (10-25), ``"cm"`` (40-150), ``"mm"`` (400-1500),
    else ``"unknown"``. Metadata only: nothing in tangleidx depends on the unit.
    """
    rest = skeleton.rest_positions()
    p = rest[skeleton.index(mapping["pelvis"])]
    up = rest[skeleton.index(mapping["head"])] - p
    n = np.linalg.norm(up)
    if n == 0:
        return "unknown"
    up = up / n
    feet = [rest[skeleton.index(mapping[c])] for c in
            ("l_ankle", "l_foot_end", "r_ankle", "r_foot_end")]
    height = float(max(np.dot(p - q, up) for q in feet))
    for unit, lo, hi in (("m", 0.4, 1.5), ("CMU (~5.6 cm)", 10, 25), ("cm", 40, 150),
                         ("mm", 400, 1500)):
        if lo <= height <= hi:
            return unit
    return "unknown"


@dataclass
class Character:
    """One character's motion reduced to the canonical body.

    Attributes:
        positions: ``(F, 22, 3)`` float64 canonical joint positions, file units.
        frame_time: seconds per frame.
        mapping: canonical joint -> source joint name.
        motion: the BVH motion it came from.
        path: the BVH file, if any.
        unit_hint: a guess of the length unit (see :func:`unit_hint`), metadata only.
    """

    positions: np.ndarray
    frame_time: float
    mapping: dict[str, str]
    motion: Motion
    path: Path | None = None
    unit_hint: str = "unknown"

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return int(self.positions.shape[0])


def load_character(path: PathLike, mapping: Union[Mapping[str, str], PathLike, None] = None,
                   stride: int = 1, timings: dict[str, float] | None = None) -> Character:
    """Read a BVH file and reduce it to the canonical body.

    Parameters
    ----------
    path
        the ``.bvh`` file.
    mapping
        ``None`` (detect), a canonical -> source dict, or a TOML/JSON map file;
        a partial map fixes those joints and the rest is detected.
    stride
        positions of every ``stride``-th frame only (0, stride, ...); ``motion``
        keeps every frame.
    timings
        if given, ``timings["parse"]`` and ``timings["kinematics"]`` grow by the
        seconds spent reading the file and mapping it (detection, forward kinematics).

    Returns
    -------
    Character
        a :class:`Character`.

    Raises
    ------
    BVHError
        the file is bad.
    SkeletonError
        the skeleton cannot be mapped.
    """
    path = Path(path)
    t0 = time.perf_counter()
    motion = read_bvh(path)
    t1 = time.perf_counter()
    sk = motion.skeleton
    if mapping is None:
        full = detect_mapping(sk, path)
    else:
        if isinstance(mapping, (str, Path)):
            partial = load_mapping(mapping, sk)
        else:
            partial = dict(mapping)
            _check_keys_and_sources(partial, sk, path)
        if all(c in partial for c in body.JOINTS):
            validate_mapping(sk, partial, path)
            full = {c: partial[c] for c in body.JOINTS}
        else:
            full = detect_mapping(sk, path, partial=partial)
    sampled = motion if stride == 1 else Motion(skeleton=sk, frames=motion.frames[::stride],
                                                frame_time=motion.frame_time, path=motion.path)
    positions = canonical_positions(sampled, full)
    if timings is not None:
        timings["parse"] = timings.get("parse", 0.0) + (t1 - t0)
        timings["kinematics"] = timings.get("kinematics", 0.0) + (time.perf_counter() - t1)
    return Character(positions=positions, frame_time=motion.frame_time, mapping=full, motion=motion,
                     path=path, unit_hint=unit_hint(sk, full))
