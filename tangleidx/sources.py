"""A clip's files on disk: naming the pair, hashing it, loading it, reading an indexed one back.

In: a :class:`ClipSource` (clip name, BVH file of character A, of character B), or the
:class:`~tangleidx.index.ClipRecord` of an indexed clip. Out: the sha256 of a file
(:func:`file_sha256`, :func:`hash_and_peek`); a :class:`LoadedClip` (both characters' canonical
joint positions at every ``stride``-th frame of the pair's common prefix, with the frame time,
the joint mappings and the frame counts) from :func:`load_pair`; the two
:class:`~tangleidx.skeleton.Character` of an indexed clip, after checking that its files are
the ones indexed (:func:`check_unchanged`, :func:`read_clip`); positions of frames of indexed
clips or of REFs, cached per clip (:class:`PositionSource`).

One clock: two files are a pair only when their frame times agree within
:data:`FRAME_TIME_RTOL` (relative), the same test for a build and for an ``A.bvh,B.bvh`` REF.
Loading goes through :func:`tangleidx.skeleton.load_character` (mapping detected, or from a
skeleton map). Errors are one-line :class:`~tangleidx.errors.TangleIdxError` naming the file.
"""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Union

import numpy as np

from .errors import InputError, PairingError

__all__ = ["ClipSource", "LoadedClip", "PositionSource", "FRAME_TIME_RTOL", "file_sha256",
           "hash_and_peek", "same_clock", "load_pair", "check_unchanged", "load_indexed", "read_clip"]

FRAME_TIME_RTOL = 1e-4   # frame times closer than this (relative) are the same clock
_HASH_BLOCK = 1 << 20
_PEEK_BLOCKS = 4         # the Frames: line is looked for in the first few MB only
_FRAMES_LINE = re.compile(rb"Frames:[ \t]*(\d+)\s")

SkeletonMap = Union[Mapping[str, str], str, os.PathLike, None]


@dataclass(frozen=True)
class ClipSource:
    """One two-character clip: its name and the BVH files of character A and character B."""

    name: str
    file_a: Path
    file_b: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "file_a", Path(self.file_a))
        object.__setattr__(self, "file_b", Path(self.file_b))


# ---------------------------------------------------------------------------------- hashing

def hash_and_peek(path: str | os.PathLike) -> tuple[str, int | None]:
    """(sha256 hex, the ``Frames:`` count of a BVH file or None), reading the file once.

    The count is only a size hint (a build's progress total), so it is looked for in the
    first few MB only. Raises OSError when the file cannot be read.
    """
    h = hashlib.sha256()
    frames = None
    tail = b""
    searched = 0
    with open(path, "rb") as fh:
        while True:
            block = fh.read(_HASH_BLOCK)
            if not block:
                break
            h.update(block)
            if frames is None and searched < _PEEK_BLOCKS:
                found = _FRAMES_LINE.search(tail + block)
                if found:
                    frames = int(found.group(1))
                tail = block[-64:]
                searched += 1
    return h.hexdigest(), frames


def file_sha256(path: str | os.PathLike) -> str:
    """The sha256 (hex) of a file's bytes. Raises OSError when it cannot be read."""
    return hash_and_peek(path)[0]


def check_unchanged(path: str | os.PathLike, sha256: str, clip: str, role: str) -> Path:
    """``path`` as a Path, after checking it exists and still has the indexed content.

    ``clip`` and ``role`` ("A" or "B") name the file in the message. Raises InputError (one
    line) when the file is missing or its sha256 differs from ``sha256``.
    """
    path = Path(path)
    what = f"BVH file of character {role} of clip {clip!r}"
    if not path.is_file():
        raise InputError(f"{what} is missing: file not found (moved or deleted since the index was "
                         f"built?); rebuild the index where the files are now", path)
    if file_sha256(path) != sha256:
        raise InputError(f"{what}: contents changed since the index was built (sha256 differs); "
                         f"rebuild the index", path)
    return path


# ---------------------------------------------------------------------------------- loading

@dataclass
class LoadedClip:
    """Both characters of a pair of files, mapped onto the canonical body.

    ``pos_a`` / ``pos_b``: (n_rows, 22, 3) float64 positions of frames 0, stride, 2 stride, ...
    of the common prefix (None once a consumer has dropped them); ``n_rows`` =
    ceil(n_frames / stride); ``n_frames_a`` / ``n_frames_b`` the files' frame counts,
    ``n_frames`` the common prefix; ``frame_time`` seconds (A's); ``mapping_a`` / ``mapping_b``
    canonical -> file joint names; ``length_unit`` the unit hint (both files' if they differ);
    ``parse`` / ``kinematics`` seconds spent reading the files and mapping them.
    """

    pos_a: np.ndarray | None
    pos_b: np.ndarray | None
    n_rows: int
    frame_time: float
    mapping_a: dict[str, str]
    mapping_b: dict[str, str]
    length_unit: str
    n_frames_a: int
    n_frames_b: int
    n_frames: int
    parse: float = 0.0
    kinematics: float = 0.0


def same_clock(frame_time_a: float, frame_time_b: float) -> bool:
    """Whether two frame times are one clock (within :data:`FRAME_TIME_RTOL`, relative)."""
    return abs(frame_time_a - frame_time_b) <= FRAME_TIME_RTOL * max(abs(frame_time_a), abs(frame_time_b))


def load_pair(file_a: str | os.PathLike, file_b: str | os.PathLike, mapping: SkeletonMap = None,
              stride: int = 1, name: str | None = None) -> LoadedClip:
    """Read both files of a pair and map them onto the canonical body (see :class:`LoadedClip`).

    ``mapping``: None (detect per file), a canonical -> file joint dict or a TOML/JSON map
    file, for both files (see :func:`tangleidx.skeleton.load_character`). ``name`` names the
    clip in messages. Raises BVHError / SkeletonError for a bad file, PairingError when the
    frame times differ, InputError when the pair has no frame.
    """
    from .skeleton import load_character

    file_a, file_b = Path(file_a), Path(file_b)
    seconds = {"parse": 0.0, "kinematics": 0.0}
    a = load_character(file_a, mapping, stride=stride, timings=seconds)
    b = load_character(file_b, mapping, stride=stride, timings=seconds)
    of_clip = f" of clip {name!r}" if name is not None else ""
    if not same_clock(a.frame_time, b.frame_time):
        raise PairingError(f"frame time {a.frame_time:g} s, but {b.frame_time:g} s in {file_b}: "
                           f"the two files{of_clip} do not share a clock", file_a)
    n_a, n_b = a.motion.n_frames, b.motion.n_frames
    n = min(n_a, n_b)
    if n == 0:
        where = f" (clip {name!r})" if name is not None else ""
        raise InputError(f"no frames{where}", file_a if n_a == 0 else file_b)
    rows = -(-n // stride)
    unit = a.unit_hint if a.unit_hint == b.unit_hint else f"{a.unit_hint} / {b.unit_hint}"
    return LoadedClip(pos_a=a.positions[:rows], pos_b=b.positions[:rows], n_rows=rows,
                      frame_time=a.frame_time, mapping_a=a.mapping, mapping_b=b.mapping, length_unit=unit,
                      n_frames_a=n_a, n_frames_b=n_b, n_frames=n, parse=seconds["parse"],
                      kinematics=seconds["kinematics"])


# ------------------------------------------------------------------ reading an indexed clip

def load_indexed(record, role: str):
    """The :class:`~tangleidx.skeleton.Character` of character ``role`` ("A" or "B") of an
    indexed clip (``record``: its :class:`~tangleidx.index.ClipRecord`), every frame, mapped
    with the stored joint map, after :func:`check_unchanged`. Raises InputError (one line)
    when the file is gone, changed, or shorter than what was indexed."""
    from .skeleton import load_character

    side = role.lower()
    path = check_unchanged(getattr(record, f"file_{side}"), getattr(record, f"sha256_{side}"),
                           record.name, role.upper())
    character = load_character(path, getattr(record, f"mapping_{side}") or None)
    if character.n_frames < record.n_frames:
        raise InputError(f"has {character.n_frames} frames but the index of clip {record.name!r} used "
                         f"{record.n_frames}; rebuild the index", path)
    return character


def read_clip(record):
    """(character A, character B) of an indexed clip: :func:`load_indexed` of both files."""
    return load_indexed(record, "A"), load_indexed(record, "B")


class PositionSource:
    """Joint positions of frames of an index's clips or of REFs to pairs of BVH files.

    An indexed clip's files are read back with :func:`read_clip` (checked unchanged, mapped
    with the stored maps), once per clip (cached); a file pair with :func:`load_pair` and
    ``skeleton_map``.
    """

    def __init__(self, index, skeleton_map: SkeletonMap = None):
        self.index = index
        self.skeleton_map = skeleton_map
        self._clips: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def clip_frame(self, clip: str, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """(22, 3) positions of A and B at frame ``frame`` (0-based, as in the files) of ``clip``."""
        if clip not in self._clips:
            a, b = read_clip(self.index.clip(clip))
            self._clips[clip] = (a.positions, b.positions)
        pa, pb = self._clips[clip]
        if not 0 <= frame < min(len(pa), len(pb)):
            raise InputError(f"frame {frame} is outside clip {clip!r} (0..{min(len(pa), len(pb)) - 1})")
        return pa[frame], pb[frame]

    def query_frame(self, query) -> tuple[np.ndarray, np.ndarray]:
        """Positions of a resolved REF (:class:`tangleidx.refs.Query`)."""
        if query.clip is not None:
            return self.clip_frame(query.clip, query.frame)
        from .refs import parse_ref

        parsed = parse_ref(query.label, clip_names=[c.name for c in self.index.clips])
        file_a, file_b = (Path(p).expanduser() for p in parsed.target)
        pair = load_pair(file_a, file_b, self.skeleton_map)
        return pair.pos_a[query.frame], pair.pos_b[query.frame]
