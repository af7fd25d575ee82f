"""Read and write Biovision Hierarchy (BVH) motion files.

In: a ``.bvh`` file (or its bytes). Out: a :class:`Motion` — the :class:`Skeleton` (joint
names in file order with End Sites as joints named ``f"{parent}_End"``, parent indices,
rest offsets in file units, per-joint channel lists and the first frame column of each
joint) and the frame matrix ``(F, C)`` float64 (degrees for rotation channels, file units
for position channels) with the frame time in seconds. :func:`write_bvh` is the inverse and
writes deterministic text. Every problem raises :class:`~tangleidx.errors.BVHError` with a
one-line message ``path: what is wrong`` naming the offending line where there is one. How
the hierarchy and the MOTION block are parsed and validated: docs/MODULES.md ("bvh_io").
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Union

import bvh as _bvh_pkg
import numpy as np
from numba import njit

from .errors import BVHError, InputError

__all__ = ["Skeleton", "Motion", "read_bvh", "parse_bvh", "write_bvh", "format_bvh",
           "CHANNEL_NAMES", "END_SITE_SUFFIX"]

#: The six BVH channel names, in their canonical spelling.
CHANNEL_NAMES: tuple[str, ...] = ("Xposition", "Yposition", "Zposition",
                                  "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_LOOKUP = {c.lower(): c for c in CHANNEL_NAMES}
#: End Sites become joints named ``parent + END_SITE_SUFFIX``.
END_SITE_SUFFIX = "_End"


@dataclass
class Skeleton:
    """A BVH joint tree.

    Attributes:
        names: joint names in file order; End Sites included, named ``f"{parent}_End"``.
        parents: ``(J,)`` int, index of each joint's parent, -1 for the root; every parent
            precedes its children.
        offsets: ``(J, 3)`` float64 rest offset from the parent, file units.
        channels: per joint, the channel names in file order (e.g.
            ``("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")``);
            empty for End Sites.
        channel_start: ``(J,)`` int, column of the joint's first channel in a frame row
            (for a joint without channels, the column where its channels would start).
        end_site: ``(J,)`` bool, True for End Sites. Optional at construction: when omitted,
            a joint is taken for an End Site if it has no channels, no children and a name
            ending in ``_End``.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    channel_start: np.ndarray
    end_site: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        self.names = [str(n) for n in self.names]
        self.parents = np.asarray(self.parents, dtype=np.intp).reshape(-1)
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        self.channels = [tuple(_canonical_channel(c) for c in ch) for ch in self.channels]
        self.channel_start = np.asarray(self.channel_start, dtype=np.intp).reshape(-1)
        n = len(self.names)
        if n == 0:
            raise InputError("a skeleton needs at least one joint")
        for what, arr in (("parents", self.parents), ("offsets", self.offsets),
                          ("channels", self.channels), ("channel_start", self.channel_start)):
            if len(arr) != n:
                raise InputError(f"skeleton has {n} names but {len(arr)} {what}")
        if self.parents[0] != -1 or np.any(self.parents[1:] < 0) or np.any(
                self.parents[1:] >= np.arange(1, n)):
            raise InputError("skeleton parents must be -1 for joint 0 and precede each child")
        if len(set(self.names)) != n:
            raise InputError("skeleton joint names must be unique")
        if not np.all(np.isfinite(self.offsets)):
            raise InputError("skeleton offsets must be finite")
        if self.end_site is None:
            has_child = np.zeros(n, dtype=bool)
            has_child[self.parents[1:]] = True
            self.end_site = np.array(
                [not ch and not has_child[j] and j > 0 and nm.endswith(END_SITE_SUFFIX)
                 for j, (nm, ch) in enumerate(zip(self.names, self.channels))], dtype=bool)
        else:
            self.end_site = np.asarray(self.end_site, dtype=bool).reshape(-1)
            if len(self.end_site) != n:
                raise InputError(f"skeleton has {n} names but {len(self.end_site)} end_site flags")
        cols = [self.channel_start[j] + k for j, ch in enumerate(self.channels) for k in range(len(ch))]
        if sorted(cols) != list(range(len(cols))):
            raise InputError("skeleton channel columns must cover 0..C-1 exactly once")
        self._index = {nm: j for j, nm in enumerate(self.names)}

    def copy(self) -> "Skeleton":
        """An independent copy (no re-validation: this one is valid)."""
        other = object.__new__(Skeleton)
        other.__dict__.update(names=list(self.names), parents=self.parents.copy(),
                              offsets=self.offsets.copy(), channels=list(self.channels),
                              channel_start=self.channel_start.copy(), end_site=self.end_site.copy(),
                              _index=dict(self._index))
        return other

    @property
    def n_joints(self) -> int:
        """Number of joints J (End Sites included)."""
        return len(self.names)

    @property
    def n_channels(self) -> int:
        """Number of channels C, the length of one frame row."""
        return sum(len(ch) for ch in self.channels)

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (KeyError if there is none)."""
        return self._index[name]

    def children(self, joint: int) -> list[int]:
        """Indices of the direct children of joint ``joint``."""
        return [int(j) for j in np.flatnonzero(self.parents == joint)]

    def descendants(self, joint: int) -> list[int]:
        """Indices of all joints below ``joint`` (not including it), in file order."""
        inside = np.zeros(self.n_joints, dtype=bool)
        inside[joint] = True
        for j in range(joint + 1, self.n_joints):
            inside[j] = inside[self.parents[j]]
        inside[joint] = False
        return [int(j) for j in np.flatnonzero(inside)]

    def ancestors(self, joint: int) -> list[int]:
        """Indices from ``joint``'s parent up to the root."""
        out = []
        p = int(self.parents[joint])
        while p >= 0:
            out.append(p)
            p = int(self.parents[p])
        return out

    def rest_positions(self) -> np.ndarray:
        """``(J, 3)`` joint positions with every channel at zero and the root at its OFFSET."""
        pos = np.zeros((self.n_joints, 3))
        pos[0] = self.offsets[0]
        for j in range(1, self.n_joints):
            pos[j] = pos[self.parents[j]] + self.offsets[j]
        return pos


@dataclass
class Motion:
    """A skeleton with its frames.

    Attributes:
        skeleton: the joint tree.
        frames: ``(F, C)`` float64 channel values; degrees for rotations, file units for
            positions; columns as given by ``skeleton.channel_start``.
        frame_time: seconds per frame (> 0).
        path: the file it was read from, if any.
    """

    skeleton: Skeleton
    frames: np.ndarray
    frame_time: float
    path: Path | None = None

    def __post_init__(self) -> None:
        self.frames = np.asarray(self.frames, dtype=np.float64)
        if self.frames.ndim != 2 or self.frames.shape[1] != self.skeleton.n_channels:
            raise InputError(f"frames must have shape (F, {self.skeleton.n_channels}), "
                             f"got {self.frames.shape}")
        self.frame_time = float(self.frame_time)
        if self.path is not None:
            self.path = Path(self.path)

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return int(self.frames.shape[0])


def _canonical_channel(name: str) -> str:
    try:
        return _CHANNEL_LOOKUP[str(name).lower()]
    except KeyError:
        raise InputError(f"unknown channel {name!r}; expected one of {', '.join(CHANNEL_NAMES)}") from None


# ---------------------------------------------------------------------------------------
# Reading

_TOKEN = re.compile(r"[{}]|[^\s{}]+")
_KEYWORDS = {"ROOT", "JOINT", "End", "OFFSET", "CHANNELS", "{", "}", "MOTION", "HIERARCHY"}
_FRAMES = re.compile(rb"\s*Frames[ \t]*:[ \t]*(\S*)[ \t]*\r?(?:\n|$)", re.IGNORECASE)
_FRAME_TIME = re.compile(rb"\s*Frame[ \t]+Time[ \t]*:[ \t]*(\S*)[ \t]*\r?(?:\n|$)", re.IGNORECASE)
_MOTION = re.compile(rb"^[ \t]*MOTION(?=[ \t]*\r?$)", re.MULTILINE)

_NUMERIC = np.zeros(256, dtype=bool)
_NUMERIC[np.frombuffer(b"0123456789+-.eE \t\r\n", dtype=np.uint8)] = True
_SPACE = np.zeros(256, dtype=bool)
_SPACE[np.frombuffer(b" \t\r\n", dtype=np.uint8)] = True


def read_bvh(path: Union[str, Path]) -> Motion:
    """Read a BVH file.

    Parameters
    ----------
    path
        the ``.bvh`` file.

    Returns
    -------
    Motion
        a :class:`Motion` with ``frames`` of shape ``(F, C)``.

    Raises
    ------
    BVHError
        the file cannot be read, is truncated, has a malformed or empty
        hierarchy, lacks MOTION / Frames: / Frame Time:, has a frame time that is not
        positive, a line with the wrong number of values (the line is named), a
        non-numeric or non-finite value, or a Frames: count that disagrees with the rows.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise BVHError("no such file", path) from None
    except IsADirectoryError:
        raise BVHError("is a directory, not a BVH file", path) from None
    except OSError as exc:
        raise BVHError(f"cannot read: {exc.strerror or exc}", path) from None
    return parse_bvh(data, path)


def parse_bvh(data: Union[bytes, str], path: Union[str, Path, None] = None) -> Motion:
    """Parse the text of a BVH file (``bytes`` or ``str``); ``path`` is only used in messages.

    Returns a :class:`Motion`; raises :class:`BVHError` as :func:`read_bvh` does.
    """
    if isinstance(data, str):
        data = data.encode("utf-8")
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    if not data or data.isspace():     # (not data.strip(): that copies the whole file)
        raise BVHError("empty file", path)
    m = _MOTION.search(data)
    head = data if m is None else data[: m.start()]
    skeleton = _cached_hierarchy(head, path) if m is not None else _parse_hierarchy(head, path, False)
    motion_line = head.count(b"\n") + 1
    frames, frame_time = _parse_motion(data, m.end(), motion_line, skeleton.n_channels, path)
    return Motion(skeleton=skeleton, frames=frames, frame_time=frame_time,
                  path=None if path is None else Path(path))


def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _tokens(text: str):
    for lineno, line in enumerate(text.splitlines(), 1):
        for tok in _TOKEN.findall(line):
            yield tok, lineno


class _Block:
    """An open ``{`` block during validation: what it is, for messages, and what it holds."""

    __slots__ = ("name", "what", "line", "end_site", "has_offset", "has_channels")

    def __init__(self, name: str, line: int, parent: "_Block | None" = None):
        self.name, self.line, self.end_site = name, line, parent is not None
        self.what = f"End Site of {parent.name!r}" if parent is not None else f"joint {name!r}"
        self.has_offset = self.has_channels = False


def _check_hierarchy(raw: bytes, path, has_motion: bool) -> str:
    """Validate the HIERARCHY block; return its statements one per line for the ``bvh`` package.

    Tokens are read with their line numbers so each problem is reported on its line. The
    returned text holds one statement per line (``ROOT name``, ``JOINT name``, ``End Site``,
    ``{``, ``}``, ``OFFSET x y z``, ``CHANNELS n c1 .. cn``), the line-oriented layout the
    package expects, whatever the layout of the file (brace on the name line, ``} }``, ...).
    """
    toks = list(_tokens(_decode(raw)))
    n_tok = len(toks)

    def err(msg):
        return BVHError(msg, path)

    def eof_error():
        if stack:
            b = stack[-1]
            what = "End Site" if b.end_site else b.what
            return err(f"truncated: file ends inside the HIERARCHY ({what} opened on line "
                       f"{b.line} is not closed)")
        return err("truncated: file ends inside the HIERARCHY")

    if n_tok == 0 or toks[0][0] != "HIERARCHY":
        found = f"{toks[0][0]!r} on line {toks[0][1]}" if toks else "nothing"
        raise err(f"not a BVH file: expected HIERARCHY, found {found}")
    if n_tok == 1:
        if has_motion:
            raise err("empty hierarchy: no ROOT joint before MOTION")
        raise err("truncated: file ends after HIERARCHY (no ROOT joint, no MOTION)")
    if toks[1][0] != "ROOT":
        raise err(f"empty hierarchy: expected ROOT on line {toks[1][1]}, found {toks[1][0]!r}")

    stack: list[_Block] = []
    out: list[str] = []
    joint_lines: list[tuple[str, int]] = []   # real joints (name, line), for the duplicate check

    def open_joint(keyword: str, pos: int, line: int) -> int:
        parts = []
        while pos < n_tok and toks[pos][0] != "{":
            if toks[pos][0] in _KEYWORDS or toks[pos][1] != line:
                break
            parts.append(toks[pos][0])
            pos += 1
        if pos >= n_tok:
            raise eof_error()
        if toks[pos][0] != "{":
            raise err(f"line {toks[pos][1]}: expected '{{' after the joint name, "
                      f"found {toks[pos][0]!r}")
        if not parts:
            raise err(f"line {line}: joint without a name")
        name = " ".join(parts)
        joint_lines.append((name, line))
        stack.append(_Block(name, line))
        out.extend((f"{keyword} {name}", "{"))
        return pos + 1

    pos = open_joint("ROOT", 2, toks[1][1])
    while stack:
        if pos >= n_tok:
            raise eof_error()
        tok, line = toks[pos]
        block = stack[-1]
        if tok == "OFFSET":
            if block.has_offset:
                raise err(f"line {line}: second OFFSET in {block.what}")
            for k in range(pos + 1, pos + 4):
                if k >= n_tok:
                    raise eof_error()
                vtok, vline = toks[k]
                try:
                    v = float(vtok)
                except ValueError:
                    raise err(f"line {vline}: OFFSET needs 3 numbers, found {vtok!r}") from None
                if not np.isfinite(v):
                    raise err(f"line {vline}: OFFSET value {vtok!r} is not finite")
            out.append(" ".join(t for t, _ in toks[pos:pos + 4]))
            block.has_offset = True
            pos += 4
        elif tok == "CHANNELS":
            if block.has_channels:
                raise err(f"line {line}: second CHANNELS in {block.what}")
            if pos + 1 >= n_tok:
                raise eof_error()
            count_tok = toks[pos + 1][0]
            if not count_tok.isdigit():
                raise err(f"line {line}: CHANNELS needs a channel count, found {count_tok!r}")
            count = int(count_tok)
            if count > 6:
                raise err(f"line {line}: CHANNELS {count}: a joint has at most 6 channels")
            if block.end_site and count:
                raise err(f"line {line}: an End Site cannot have channels")
            seen = set()
            for k in range(count):
                if pos + 2 + k >= n_tok:
                    raise eof_error()
                ctok, cline = toks[pos + 2 + k]
                canon = _CHANNEL_LOOKUP.get(ctok.lower())
                if canon is None:
                    if ctok in _KEYWORDS:
                        raise err(f"line {line}: CHANNELS {count} lists only {k} channel names")
                    raise err(f"line {cline}: unknown channel {ctok!r} (expected one of "
                              f"{', '.join(CHANNEL_NAMES)})")
                if canon in seen:
                    raise err(f"line {cline}: channel {canon} listed twice for {block.what}")
                seen.add(canon)
            out.append(" ".join(t for t, _ in toks[pos:pos + 2 + count]))
            block.has_channels = True
            pos += 2 + count
        elif tok == "JOINT":
            if block.end_site:
                raise err(f"line {line}: JOINT inside an End Site")
            pos = open_joint("JOINT", pos + 1, line)
        elif tok == "End":
            if pos + 2 >= n_tok:
                raise eof_error()
            if toks[pos + 1][0].lower() != "site" or toks[pos + 2][0] != "{":
                raise err(f"line {line}: expected 'End Site {{', found "
                          f"{' '.join(t for t, _ in toks[pos:pos + 3])!r}")
            if block.end_site:
                raise err(f"line {line}: End Site inside an End Site")
            stack.append(_Block("End Site", line, parent=block))
            out.extend(("End Site", "{"))
            pos += 3
        elif tok == "}":
            if not block.has_offset:
                raise err(f"line {line}: {block.what} (line {block.line}) has no OFFSET")
            stack.pop()
            out.append("}")
            pos += 1
        elif tok == "ROOT":
            raise err(f"line {line}: ROOT inside a joint (unclosed '{{'?)")
        else:
            raise err(f"line {line}: unexpected {tok!r} in {block.what}")
    if pos < n_tok:
        tok, line = toks[pos]
        if tok == "ROOT":
            raise err(f"line {line}: more than one ROOT joint is not supported")
        raise err(f"line {line}: unexpected {tok!r} after the hierarchy")
    if not has_motion:
        raise err("truncated: no MOTION section after the HIERARCHY")
    seen_names: set[str] = set()
    for name, line in joint_lines:
        if name in seen_names:
            raise err(f"line {line}: joint name {name!r} is used twice")
        seen_names.add(name)
    return "\n".join(out) + "\n"


_SKELETONS: dict[bytes, Skeleton] = {}   # HIERARCHY text -> its parsed Skeleton
_SKELETON_CACHE_SIZE = 64


def _cached_hierarchy(raw: bytes, path) -> Skeleton:
    """:func:`_parse_hierarchy` of a file with a MOTION block, remembered by the HIERARCHY's
    bytes: a capture folder's files mostly share one skeleton, and its validation and tree
    (several ms) then cost one dict look-up and a copy. Only valid hierarchies are kept."""
    skeleton = _SKELETONS.get(raw)
    if skeleton is None:
        skeleton = _parse_hierarchy(raw, path, has_motion=True)
        if len(_SKELETONS) >= _SKELETON_CACHE_SIZE:
            _SKELETONS.clear()
        _SKELETONS[raw] = skeleton
    return skeleton.copy()             # callers own their Skeleton


def _parse_hierarchy(raw: bytes, path, has_motion: bool) -> Skeleton:
    """The :class:`Skeleton` of a HIERARCHY block: validated here, tree built by ``bvh.Bvh``."""
    tree = _bvh_pkg.Bvh(_check_hierarchy(raw, path, has_motion))
    root = next(tree.root.filter("ROOT"))
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...] | None] = []
    starts: list[int] = []
    end_site: list[bool] = []
    column = 0

    def add(node, parent: int) -> int:
        is_end = node.value[0] == "End"
        # End Sites are named after their parent; made unique below
        names.append(names[parent] + END_SITE_SUFFIX if is_end else " ".join(node.value[1:]))
        parents.append(parent)
        offsets.append([float(v) for v in node["OFFSET"]])
        channels.append(None)
        starts.append(0)
        end_site.append(is_end)
        return len(names) - 1

    # Walk the package's tree depth first, children in file order, so joints get file order
    # and CHANNELS get their frame columns in the order they appear in the file.
    stack = [(add(root, -1), iter(root))]
    while stack:
        j, children = stack[-1]
        child = next(children, None)
        if child is None:                  # block closed; a joint without CHANNELS has none
            if channels[j] is None:
                channels[j], starts[j] = (), column
            stack.pop()
        elif child.value[0] == "CHANNELS":
            channels[j], starts[j] = tuple(child.value[2:]), column
            column += len(channels[j])
        elif child.value[0] in ("JOINT", "End"):
            k = add(child, j)
            stack.append((k, iter(child)))

    # Unique names: an End Site's name may collide with a real joint or another End Site.
    taken = {nm for nm, e in zip(names, end_site) if not e}
    for j in np.flatnonzero(end_site):
        base, name, suffix = names[j], names[j], 2
        while name in taken:
            name = f"{base}{suffix}"
            suffix += 1
        taken.add(name)
        names[j] = name
    return Skeleton(names=names, parents=np.array(parents, dtype=np.intp),
                    offsets=np.array(offsets, dtype=np.float64), channels=channels,
                    channel_start=np.array(starts, dtype=np.intp),
                    end_site=np.array(end_site, dtype=bool))


def _parse_motion(data: bytes, start: int, motion_line: int, n_channels: int, path):
    """The frames and frame time of ``data[start:]``, which follows the word MOTION (read in
    place: slicing a capture's bytes would copy megabytes, twice)."""
    def err(msg):
        return BVHError(msg, path)

    # line numbers count from the MOTION line
    def line_at(offset: int) -> int:
        return motion_line + data.count(b"\n", start, offset)

    m = _FRAMES.match(data, start)
    if m is None:
        rest = data[start:]
        if not rest.strip():
            raise err("truncated: file ends after MOTION (no 'Frames:' line)")
        raise err(f"line {line_at(len(data) - len(rest.lstrip()))}: expected 'Frames: N' after MOTION")
    line = line_at(m.start(1))
    frames_tok = m.group(1).decode("latin-1")
    if not frames_tok.isdigit():
        raise err(f"line {line}: 'Frames:' needs a whole number, found {frames_tok!r}")
    n_header = int(frames_tok)
    end = m.end()
    m = _FRAME_TIME.match(data, end)
    if m is None:
        if not data[end:].strip():
            raise err("truncated: file ends after 'Frames:' (no 'Frame Time:' line)")
        raise err(f"line {line + 1}: expected 'Frame Time: seconds' after 'Frames:'")
    line = line_at(m.start(1))
    ft_tok = m.group(1).decode("latin-1")
    try:
        frame_time = float(ft_tok)
    except ValueError:
        raise err(f"line {line}: 'Frame Time:' needs a number, found {ft_tok!r}") from None
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise err(f"line {line}: frame time must be a positive number of seconds, found {ft_tok!r}")
    if n_channels == 0:
        raise err("the hierarchy declares no channels")
    status, values = _motion_fast(data, n_channels, n_header, m.end())
    if status != _FAST_OK:
        first = line_at(m.end())  # file line number of data line 0
        values = _motion_numpy(data[m.end():], first, n_channels, n_header, path)
    return values, frame_time


# The frame rows: a compiled fast path for the common case, numpy for everything else.
#
# The fast path exists because the numpy passes (byte classes, token starts, values per line,
# np.loadtxt, isfinite) are a large share of a build, and one compiled pass over the bytes that
# validates and converts at once is several times cheaper (docs/PERFORMANCE.md). It accepts only
# the plain case and gives up (a status other than _FAST_OK) on anything else; then the numpy
# path runs on the same bytes, so every error message (with its line number) and
# every rare-but-valid number keeps its old handling. When it accepts, each numpy check would
# have passed too (only number bytes and whitespace, every value line holds n_channels values,
# at least one row, finite values, as many rows as Frames: says), so it never hides an error.
#
# It is exact: a token [+-]digits[.digits][(e|E)[+-]digits] (at least one mantissa digit) is
# the integer M of its mantissa digits times 10^E (E = the exponent minus the digits after the
# point). When M < 2^53 and |E| <= 22, M and 10^|E| are both exact doubles, so M * 10^E or
# M / 10^-E is one IEEE operation on exact operands: the correctly rounded value of the decimal
# (Clinger's fast path). np.loadtxt gives that same double, since its parser
# (PyOS_string_to_double) rounds correctly and reads every such token; rounding to nearest is
# symmetric, so the sign is applied after and "-0.0" stays -0.0. Tokens outside those bounds
# (more digits, exponents out of range) give up, and so does a \r not followed by \n
# (the numpy value count takes it for a space, np.loadtxt rejects it inside a line).

_FAST_OK = 0
_FAST_BYTE = 1       # a byte other than digits, + - . e E, space, tab, \n, or \r before \n
_FAST_SYNTAX = 2     # a token that is not a plain decimal number ("1.2.3", "1e", "-", "0x10")
_FAST_RANGE = 3      # a plain number outside Clinger's fast path (M >= 2^53 or |E| > 22)
_FAST_COUNT = 4      # a line whose number of values is not n_channels
_FAST_ROWS = 5       # more or fewer values than the Frames: header asks for (or none)

_TWO53 = 1 << 53
# 10^0 .. 10^22 are exact doubles; float(int) rounds correctly, so these are the exact values.
_POW10 = np.array([float(10 ** k) for k in range(23)], dtype=np.float64)


@njit(cache=True, nogil=True)
def _motion_kernel(buf, n_channels, out):
    """Validate and convert the frame rows in ``buf`` (uint8) into ``out``; return a status.

    ``out`` has room for exactly the values the header asks for. _FAST_OK means: only plain
    decimal tokens separated by spaces, tabs and line ends (\\n or \\r\\n), every non-blank line
    holds ``n_channels`` of them, there are exactly ``out.size`` (> 0) and ``out`` holds them,
    each converted exactly (see the comment above). Anything else returns another status at
    once (``out`` is then partly written).
    """
    n = buf.size
    cap = out.size
    i = 0
    k = 0            # values written
    on_line = 0      # values on the current line
    while i < n:
        c = np.int64(buf[i])
        if c == 32 or c == 9:                       # space, tab
            i += 1
            continue
        if c == 10 or c == 13:                      # \n, or \r that must be followed by \n
            if c == 13:
                if i + 1 >= n or buf[i + 1] != 10:
                    return _FAST_BYTE
                i += 1
            if on_line != 0 and on_line != n_channels:
                return _FAST_COUNT
            on_line = 0
            i += 1
            continue
        # a token: [+-] digits [. digits] [(e|E) [+-] digits], at least one mantissa digit
        neg = False
        if c == 45 or c == 43:                      # - +
            neg = c == 45
            i += 1
        mant = 0                                    # all mantissa digits as one integer
        begin = i
        while i < n:
            d = np.int64(buf[i]) - 48
            if d < 0 or d > 9:
                break
            mant = mant * 10 + d
            if mant >= _TWO53:                      # (so mant never overflows)
                return _FAST_RANGE
            i += 1
        n_digits = i - begin
        point = i
        if i < n and buf[i] == 46:                  # .
            i += 1
            point = i
            while i < n:
                d = np.int64(buf[i]) - 48
                if d < 0 or d > 9:
                    break
                mant = mant * 10 + d
                if mant >= _TWO53:
                    return _FAST_RANGE
                i += 1
        scale = i - point                           # digits after the point
        if n_digits + scale == 0:
            return _FAST_SYNTAX
        exp = 0
        if i < n and (buf[i] == 101 or buf[i] == 69):   # e E
            i += 1
            exp_neg = False
            if i < n and (buf[i] == 45 or buf[i] == 43):
                exp_neg = buf[i] == 45
                i += 1
            exp_digits = 0
            while i < n:
                d = np.int64(buf[i]) - 48
                if d < 0 or d > 9:
                    break
                if exp < 100000:                    # bounded; far outside the range anyway
                    exp = exp * 10 + d
                exp_digits += 1
                i += 1
            if exp_digits == 0:
                return _FAST_SYNTAX
            if exp_neg:
                exp = -exp
        if i < n:                                   # the token must end at a separator
            c = np.int64(buf[i])
            if not (c == 32 or c == 9 or c == 10 or c == 13):
                b = c - 48
                if (0 <= b <= 9) or c == 43 or c == 45 or c == 46 or c == 101 or c == 69:
                    return _FAST_SYNTAX
                return _FAST_BYTE
        exp -= scale
        if exp < -22 or exp > 22:
            return _FAST_RANGE
        if k >= cap:
            return _FAST_ROWS
        if exp >= 0:
            v = np.float64(mant) * _POW10[exp]
        else:
            v = np.float64(mant) / _POW10[-exp]
        out[k] = -v if neg else v
        k += 1
        on_line += 1
    if on_line != 0 and on_line != n_channels:      # last line without a line end
        return _FAST_COUNT
    if k != cap or cap == 0:
        return _FAST_ROWS
    return _FAST_OK


def _motion_fast(data: bytes, n_channels: int, n_header: int, start: int = 0):
    """``(status, values)``: the ``(n_header, n_channels)`` frames in ``data[start:]`` if status
    is _FAST_OK."""
    # a value takes at least 2 bytes with its separator: a bigger header cannot be met
    if n_header == 0 or n_header * n_channels > (len(data) - start + 1) // 2:
        return _FAST_ROWS, None
    out = np.empty(n_header * n_channels, dtype=np.float64)
    status = _motion_kernel(np.frombuffer(data, dtype=np.uint8, offset=start), n_channels, out)
    if status != _FAST_OK:
        return status, None
    return status, out.reshape(n_header, n_channels)


def _motion_numpy(data: bytes, first: int, n_channels: int, n_header: int, path) -> np.ndarray:
    """The frame rows by numpy passes; raises the one-line BVHError for every problem.

    ``first`` is the file line number of the first line of ``data``.
    """
    def err(msg):
        return BVHError(msg, path)

    buf = np.frombuffer(data, dtype=np.uint8)
    if buf.size == 0:
        if n_header:
            raise err(f"truncated: 'Frames: {n_header}' but no frame rows follow")
        raise err("no frames ('Frames: 0')")
    # 1. only digits, signs, points, exponents and whitespace
    bad = ~_NUMERIC[buf]
    if bad.any():
        at = int(np.argmax(bad))
        tok = _token_at(data, at)
        where = "line %d" % (first + data.count(b"\n", 0, at))
        if tok.lower().lstrip("+-") in ("nan", "inf", "infinity"):
            raise err(f"{where}: non-finite value {tok!r}")
        raise err(f"{where}: non-numeric value {tok!r}")
    del bad
    # 2. values per line, from token starts (a non-space byte after a space or at the start)
    space = _SPACE[buf]
    start = ~space
    start[1:] &= space[:-1]
    del space
    tok_pos = np.flatnonzero(start)
    del start
    nl_pos = np.flatnonzero(buf == 10)
    counts = np.diff(np.concatenate(([0], np.searchsorted(tok_pos, nl_pos), [tok_pos.size])))
    rows = np.flatnonzero(counts)           # data lines that hold values (blank lines skipped)
    n_rows = rows.size
    wrong = rows[counts[rows] != n_channels]
    if wrong.size:
        k = int(wrong[0])
        have = int(counts[k])
        if k == rows[-1] and have < n_channels and n_rows <= max(n_header, 1):
            raise err(f"truncated: line {first + k} (frame {n_rows} of {n_header}) has "
                      f"{have} of {n_channels} values")
        raise err(f"line {first + k}: expected {n_channels} values, found {have}")
    if n_rows == 0:
        if n_header:
            raise err(f"truncated: 'Frames: {n_header}' but no frame rows follow")
        raise err("no frames ('Frames: 0')")
    # 3. conversion: numpy's C parser; a malformed number ("1.2.3", "1e") is then located
    try:
        values = np.loadtxt(io.BytesIO(data), dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        values = None
    if values is None or values.shape != (n_rows, n_channels):
        for i, tok in enumerate(data.split()):
            try:
                float(tok)
            except ValueError:
                raise err(f"line {first + int(rows[i // n_channels])}: malformed number "
                          f"{tok.decode('latin-1')!r}") from None
        raise err("cannot read the frame values")  # pragma: no cover - parsers agree
    # 4. finite ("1e999" overflows to inf)
    finite = np.isfinite(values)
    if not finite.all():
        i = int(np.argmin(finite.ravel()))
        raise err(f"line {first + int(rows[i // n_channels])}: value "
                  f"{_token_at(data, int(tok_pos[i]))!r} is not finite")
    # 5. the header
    if n_rows != n_header:
        if n_rows < n_header:
            raise err(f"truncated: 'Frames: {n_header}' but only {n_rows} frame rows follow")
        raise err(f"'Frames: {n_header}' but {n_rows} frame rows follow")
    return values


def _token_at(data: bytes, at: int) -> str:
    lo = at
    while lo > 0 and data[lo - 1] not in b" \t\r\n":
        lo -= 1
    hi = at
    while hi < len(data) and data[hi] not in b" \t\r\n":
        hi += 1
    return data[lo:hi].decode("utf-8", errors="replace")


# ---------------------------------------------------------------------------------------
# Writing

def _unpack(data) -> Motion:
    if isinstance(data, Motion):
        return data
    try:
        skeleton, frames, frame_time = data
    except (TypeError, ValueError):
        raise InputError("write_bvh needs a Motion or a (skeleton, frames, frame_time) tuple") from None
    return Motion(skeleton=skeleton, frames=frames, frame_time=frame_time)


_WRITE_BLOCK = 4096


def _num(x: float) -> str:
    s = "%.6f" % (float(x) + 0.0)
    return "0.000000" if s == "-0.000000" else s


def format_bvh(data) -> str:
    """BVH text for a :class:`Motion` or a ``(skeleton, frames (F, C), frame_time)`` tuple.

    Offsets and channel values are written with ``%.6f`` (so values round-trip to within
    5e-7), the frame time with ``%.9g``; tabs indent, ``\\n`` ends lines; the same input
    always gives the same text. Frame columns are written in joint order.
    """
    motion = _unpack(data)
    sk = motion.skeleton
    if motion.n_frames == 0:
        raise InputError("cannot write a BVH file with no frames")
    if not np.all(np.isfinite(motion.frames)):
        raise InputError("frames must be finite")
    if not (np.isfinite(motion.frame_time) and motion.frame_time > 0):
        raise InputError("frame_time must be a positive number of seconds")
    children = [[] for _ in range(sk.n_joints)]
    for j in range(1, sk.n_joints):
        children[sk.parents[j]].append(j)
    out = ["HIERARCHY"]
    order: list[int] = []  # columns in the order they are written

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        if sk.end_site[j]:
            out.append(f"{ind}End Site")
        elif j == 0:
            out.append(f"ROOT {sk.names[j]}")
        else:
            out.append(f"{ind}JOINT {sk.names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET " + " ".join(_num(v) for v in sk.offsets[j]))
        if not sk.end_site[j]:
            ch = sk.channels[j]
            out.append(f"{ind}\tCHANNELS {len(ch)}" + "".join(" " + c for c in ch))
            order.extend(range(sk.channel_start[j], sk.channel_start[j] + len(ch)))
        for c in children[j]:
            emit(c, depth + 1)
        out.append(f"{ind}}}")

    for j in range(sk.n_joints):
        if sk.end_site[j] and (j == 0 or children[j] or sk.channels[j]):
            raise InputError(f"End Site {sk.names[j]!r} must be a leaf without channels")
    emit(0, 0)
    out.append("MOTION")
    out.append(f"Frames: {motion.n_frames}")
    out.append("Frame Time: %.9g" % motion.frame_time)
    row = " ".join(["%.6f"] * len(order)) + "\n"
    body = []
    for lo in range(0, motion.n_frames, _WRITE_BLOCK):  # blocks of rows bound the memory
        vals = np.round(motion.frames[lo:lo + _WRITE_BLOCK, order], 6) + 0.0  # -0.0 -> 0.0
        body.append((row * vals.shape[0]) % tuple(vals.ravel().tolist()))
    return "\n".join(out) + "\n" + "".join(body)


def write_bvh(path: Union[str, Path], data) -> Path:
    """Write a :class:`Motion` (or ``(skeleton, frames, frame_time)``) to ``path``.

    The text is :func:`format_bvh`'s; it loads with :func:`read_bvh` and with the ``bvh``
    PyPI package. Returns the path written.
    """
    path = Path(path)
    text = format_bvh(data)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    return path
