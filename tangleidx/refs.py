"""Frame references (REF) for queries: parse the text, find the frame, describe it.

In: a REF string and an opened :class:`~tangleidx.index.Index`. Out: a :class:`Query` holding
the query TangleTable (1 frame), a label (the REF as given) and where the frame comes from.

REF forms (the text is split at its LAST ``:`` or ``@``, whichever comes later, so clip names
may contain ``:``, ``@`` and ``/``; frame numbers and seconds never do):

* ``CLIP:FRAME``: frame ``FRAME`` (0-based, numbered as in the clip's BVH files) of the indexed
  clip ``CLIP``; it must be an indexed frame (with ``--stride K`` those are 0, K, 2K, ...): the
  error lists the nearest indexed frames.
* ``CLIP@SECONDS``: the indexed frame of ``CLIP`` nearest to that time (ties: the earlier).
* ``A.bvh,B.bvh:FRAME`` (or ``A.bvh,B.bvh@SECONDS``): a pair of files that need not be in the
  index; both are loaded by :func:`tangleidx.sources.load_pair` (mapped onto the canonical
  body automatically or with a skeleton map; frame times must agree as for a build) and that
  frame is described with the index's threshold. The text before the separator
  is read as a pair when it is not the name of an indexed clip and it splits at a ``,`` into
  two paths ending in ``.bvh`` (any case); paths are relative to the current directory.

Every problem is a :class:`~tangleidx.errors.RefError` with one line that quotes the
REF: malformed (shows the expected forms), unknown clip (nearest names and a few known ones),
frame or time out of range (gives the range), not an indexed frame (the nearest ones).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import RefError
from .sources import file_sha256, load_pair
from .tanglelist import TangleTable

FORMS = "expected CLIP:FRAME, CLIP@SECONDS or A.bvh,B.bvh:FRAME (e.g. hug:12, hug@0.4)"
_WHOLE = re.compile(r"^[+-]?\d+$")


@dataclass(frozen=True)
class ParsedRef:
    """The syntax of a REF: ``target`` (clip name or ``(file_a, file_b)``), then ``frame`` or ``seconds``."""

    text: str
    target: str | tuple[str, str]
    frame: int | None = None
    seconds: float | None = None


@dataclass(frozen=True)
class Query:
    """A resolved REF.

    ``table``: TangleTable of 1 frame; ``label``: the REF text; ``clip``: the indexed clip's
    name, or None for a pair of files; ``frame``: frame number in the files (0-based);
    ``time``: seconds (``frame * frame_time``); ``row``: the index row, or None for a pair of
    files; ``frame_time``: seconds per frame of the clip or files; ``own_clip``: the
    clip the frame belongs to: ``clip``, or for a pair of files the indexed clip whose two files
    have the same contents (sha256, in either order), else None.
    """

    table: TangleTable
    label: str
    clip: str | None
    frame: int
    time: float
    row: int | None
    own_clip: str | None = None
    frame_time: float | None = None


def _bad(text: str, what: str) -> RefError:
    return RefError(f"REF {text!r}: {what}")


def _split_pair(target: str) -> tuple[str, str] | None:
    """``A.bvh,B.bvh`` -> (A.bvh, B.bvh) at the first comma that leaves two .bvh paths."""
    for m in re.finditer(",", target):
        a, b = target[: m.start()].strip(), target[m.end():].strip()
        if a.lower().endswith(".bvh") and b.lower().endswith(".bvh") and len(a) > 4 and len(b) > 4:
            return a, b
    return None


def pair_of_files(target: str) -> tuple[str, str] | None:
    """``A.bvh,B.bvh`` -> (A.bvh, B.bvh); None when ``target`` is not written as two .bvh paths
    (the test a REF's or a SPAN's text before its separator goes through)."""
    return _split_pair(target)


def parse_ref(text: str, clip_names=()) -> ParsedRef:
    """Parse REF syntax. ``clip_names``: known clips, which win over the pair form."""
    text = str(text).strip()
    cut = max(text.rfind(":"), text.rfind("@"))
    if not text or cut < 0:
        raise _bad(text, FORMS)
    target, sep, value = text[:cut].strip(), text[cut], text[cut + 1:].strip()
    if not target:
        raise _bad(text, f"no clip name before {sep!r}; {FORMS}")
    if not value:
        raise _bad(text, f"no {'frame number' if sep == ':' else 'time'} after {sep!r}; {FORMS}")
    parsed_target: str | tuple[str, str] = target
    if target not in set(clip_names):
        pair = _split_pair(target)
        if pair is not None:
            parsed_target = pair
    if sep == ":":
        if not _WHOLE.match(value):
            raise _bad(text, f"frame {value!r} is not a whole number (for a time in seconds write "
                             f"{target}@SECONDS); {FORMS}")
        return ParsedRef(text, parsed_target, frame=int(value))
    try:
        seconds = float(value)
    except ValueError:
        seconds = math.nan
    if not math.isfinite(seconds):
        raise _bad(text, f"time {value!r} is not a number of seconds; {FORMS}")
    return ParsedRef(text, parsed_target, seconds=seconds)


def _unknown_clip(text: str, clip: str, index) -> RefError:
    if clip.lower().endswith(".bvh"):      # one file where a pair is needed
        from .pairing import partner_name
        partner = partner_name(Path(clip))       # shake_A.bvh -> shake_B.bvh, by the suffix convention
        if partner is None:
            a, b = clip, "B.bvh"
        else:
            partner = str(Path(clip).with_name(partner))
            a, b = (partner, clip) if Path(clip).stem[-1] in "Bb2" else (clip, partner)
        sep = text[max(text.rfind(":"), text.rfind("@")):]       # ':3' or '@1.5', as given
        return _bad(text, f"a file is not a REF on its own: give both characters' files, "
                          f"A.bvh,B.bvh:FRAME (here {a},{b}{sep})")
    from .index import clip_choices
    return _bad(text, f"no clip {clip!r} in {index.path} ({clip_choices(clip, index.clips)})")


def _nearby(frames: np.ndarray, frame: int) -> str:
    k = int(np.searchsorted(frames, frame))
    near = sorted({int(frames[i]) for i in (k - 1, k) if 0 <= i < len(frames)})
    return ", ".join(str(f) for f in near)


def _indexed_query(index, parsed: ParsedRef) -> Query:
    text, clip = parsed.text, parsed.target
    try:
        c = index.clip(clip)
    except RefError:
        raise _unknown_clip(text, clip, index) from None
    frames = index.frame_number[c.first_row:c.first_row + c.n_indexed]
    if c.n_indexed == 0:
        raise _bad(text, f"clip {clip!r} has no indexed frames")
    if parsed.frame is not None:
        f = parsed.frame
        if not 0 <= f < c.n_frames:
            raise _bad(text, f"frame {f} is out of range: clip {clip!r} has frames 0..{c.n_frames - 1}")
        try:
            row = index.row_of(clip, f)
        except RefError:
            raise _bad(text, f"frame {f} of clip {clip!r} is not indexed (stride {index.params.stride}); "
                             f"nearest indexed frames: {_nearby(frames, f)}") from None
    else:
        s = parsed.seconds
        half = 0.5 * c.frame_time
        if s < -half or s > c.last_frame_time + half:
            raise _bad(text, f"{s:g} s is out of range: clip {clip!r} has frames at 0..{c.last_frame_time:.6g} s")
        row = index.row_at_seconds(clip, s)
    return Query(table=index.table.take([row]), label=text, clip=c.name,
                 frame=int(index.frame_number[row]), time=float(index.frame_time(row)), row=row,
                 own_clip=c.name, frame_time=float(c.frame_time))


def _files_query(index, parsed: ParsedRef, skeleton_map) -> Query:
    text = parsed.text
    paths = [Path(p).expanduser() for p in parsed.target]
    for p in paths:
        if not p.is_file():
            raise _bad(text, f"file {str(p)!r} not found")
    from .descriptor import describe

    pair = load_pair(paths[0], paths[1], skeleton_map)
    n, frame_time = pair.n_frames, pair.frame_time
    if parsed.frame is not None:
        f = parsed.frame
        if not 0 <= f < n:
            raise _bad(text, f"frame {f} is out of range: the pair has frames 0..{n - 1}")
    else:
        s = parsed.seconds
        last = (n - 1) * frame_time
        if s < -0.5 * frame_time or s > last + 0.5 * frame_time:
            raise _bad(text, f"{s:g} s is out of range: the pair has frames at 0..{last:.6g} s")
        f = int(min(max(math.floor(s / frame_time + 0.5 - 1e-9), 0), n - 1))
    table = describe(pair.pos_a[f:f + 1], pair.pos_b[f:f + 1], threshold=index.params.threshold)
    return Query(table=table, label=text, clip=None, frame=f, time=f * frame_time, row=None,
                 own_clip=_clip_with_files(index, paths), frame_time=float(frame_time))


def _clip_with_files(index, paths) -> str | None:
    """The indexed clip whose two files have the contents of ``paths`` (in either order), or None."""
    shas = {file_sha256(p) for p in paths}
    for c in index.clips:
        if {c.sha256_a, c.sha256_b} == shas:
            return c.name
    return None


def resolve_ref(index, text: str, skeleton_map: dict[str, str] | str | Path | None = None) -> Query:
    """The :class:`Query` for REF ``text`` against ``index`` (see the module docstring).

    ``skeleton_map``: canonical -> file joint names, or a TOML/JSON map file (as for
    :func:`tangleidx.skeleton.load_character`); used for ``A.bvh,B.bvh`` refs only.
    Raises RefError (bad REF), or BVHError / SkeletonError / PairingError for the files.
    """
    parsed = parse_ref(text, clip_names=[c.name for c in index.clips])
    if isinstance(parsed.target, tuple):
        return _files_query(index, parsed, skeleton_map)
    return _indexed_query(index, parsed)


# --------------------------------------------------------------------------------- spans

SPAN_FORMS = "expected CLIP:START-END (frames) or CLIP@T0-T1 (seconds), e.g. hug:10-70, hug@0.5-2"
_NUMBER = r"(\d+(?:\.\d*)?|\.\d+)"     # no sign, no exponent: the '-' between them stays unambiguous
_SPAN_TAIL = re.compile(rf"^\s*{_NUMBER}\s*-\s*{_NUMBER}\s*$")


@dataclass(frozen=True)
class ParsedSpan:
    """The syntax of a SPAN: ``clip``, then frames ``start``..``end`` (both included, 0-based) for
    ``CLIP:START-END``, or ``t0``..``t1`` seconds for ``CLIP@T0-T1`` (the other pair is None)."""

    text: str
    clip: str
    start: int | None = None
    end: int | None = None
    t0: float | None = None
    t1: float | None = None


def parse_span(text: str) -> ParsedSpan:
    """Parse a SPAN, ``CLIP:START-END`` or ``CLIP@T0-T1`` (split at the last ``:`` or ``@``, so
    clip names may hold both; the range is two numbers joined by ``-``).

    Only the syntax: START <= END, both whole (frames), or T0 <= T1 (seconds); numbers carry no
    sign or exponent. Whether the clip exists and the range lies in it is for the caller, who
    knows the index. Raises :class:`~tangleidx.errors.RefError` with one line that quotes
    the text and shows the forms.
    """
    text = str(text).strip()
    cut = max(text.rfind(":"), text.rfind("@"))
    if not text or cut < 0:
        raise RefError(f"SPAN {text!r}: {SPAN_FORMS}")
    clip, sep, tail = text[:cut].strip(), text[cut], text[cut + 1:]
    if not clip:
        raise RefError(f"SPAN {text!r}: no clip name before {sep!r}; {SPAN_FORMS}")
    m = _SPAN_TAIL.match(tail)
    if m is None:
        raise RefError(f"SPAN {text!r}: {tail.strip()!r} is not a range FIRST-LAST; {SPAN_FORMS}")
    lo, hi = m.group(1), m.group(2)
    if sep == ":":
        if not (_WHOLE.match(lo) and _WHOLE.match(hi)):
            raise RefError(f"SPAN {text!r}: frames {lo!r} and {hi!r} must be whole numbers "
                                  f"(for seconds write {clip}@T0-T1); {SPAN_FORMS}")
        start, end = int(lo), int(hi)
        if start > end:
            raise RefError(f"SPAN {text!r}: the first frame {start} comes after the last {end}")
        return ParsedSpan(text, clip, start=start, end=end)
    t0, t1 = float(lo), float(hi)
    if t0 > t1:
        raise RefError(f"SPAN {text!r}: the start {t0:g} s comes after the end {t1:g} s")
    return ParsedSpan(text, clip, t0=t0, t1=t1)


def is_span(text: str) -> bool:
    """Whether ``text`` is written as a SPAN (a range after its last ``:`` or ``@``), not a REF."""
    text = str(text)
    cut = max(text.rfind(":"), text.rfind("@"))
    return cut > 0 and _SPAN_TAIL.match(text[cut + 1:]) is not None
