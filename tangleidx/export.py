"""Cutting a span of an indexed clip out of its BVH files, for an animator.

In: an :class:`~tangleidx.index.Index`, a SPAN (``CLIP:START-END`` frames or ``CLIP@T0-T1``
seconds, :func:`tangleidx.segments.resolve_span`) or a
:class:`~tangleidx.segments.Segment`, and a folder. Out: two BVH files in the folder,
``<clip>_<start>-<end>_A.bvh`` and ``..._B.bvh`` (the clip name made a safe file name, so that
``tangleidx build FOLDER`` pairs them), each the source file's bytes with the hierarchy and the
``Frame Time:`` line verbatim, the ``Frames:`` count rewritten and only the motion lines of
frames START..END (file frame numbers, inclusive, whatever the index's stride). The text is cut,
not re-serialised, so every number is the source's. See docs/CLI.md, ``tangleidx export``.

The sources are checked against the sha256 stored in the index first
(:func:`tangleidx.sources.check_unchanged`). Errors are one-line
:class:`~tangleidx.errors.InputError` / :class:`~tangleidx.errors.RefError`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from .errors import InputError, RefError
from .fsutil import replaced_atomically

__all__ = ["Exported", "cut_bvh", "export_name", "span_frames", "export_frames", "export_span",
           "export_segment"]

_MOTION = re.compile(rb"^[ \t]*MOTION[ \t]*\r?$", re.MULTILINE)
_FRAMES = re.compile(rb"^([ \t]*Frames:[ \t]*)(\d+)", re.MULTILINE)
_FRAME_TIME = re.compile(rb"^[ \t]*Frame Time:[^\n]*\n?", re.MULTILINE)


@dataclass(frozen=True)
class Exported:
    """What was written: the clip, frames ``start``..``end`` (inclusive, file frame numbers)
    and the two files ``file_a``, ``file_b``."""

    clip: str
    start: int
    end: int
    file_a: Path
    file_b: Path


def cut_bvh(raw: bytes, start: int, end: int, path: str | Path | None = None) -> bytes:
    """The BVH file ``raw`` with only frames ``start``..``end`` (0-based, inclusive).

    Everything up to the motion data is kept byte for byte except the number on the
    ``Frames:`` line; each kept motion line keeps its own bytes and line ending. The motion
    data must be one frame per line (as BVH writers put it); InputError naming ``path``
    otherwise, or when the range is outside the file's frames.
    """
    m = _MOTION.search(raw)
    if m is None:
        raise InputError("no MOTION section: cannot cut frames", path)
    frames = _FRAMES.search(raw, m.end())
    if frames is None:
        raise InputError("no 'Frames:' line after MOTION: cannot cut frames", path)
    ft = _FRAME_TIME.search(raw, frames.end())
    if ft is None:
        raise InputError("no 'Frame Time:' line after 'Frames:': cannot cut frames", path)
    lines = [ln for ln in raw[ft.end():].splitlines(keepends=True) if ln.strip()]
    declared = int(frames.group(2))
    if len(lines) != declared:
        raise InputError(f"{len(lines)} motion lines for 'Frames: {declared}': export needs one frame "
                         f"per line", path)
    if not 0 <= start <= end < declared:
        raise InputError(f"frames {start}..{end} are outside the file's frames 0..{declared - 1}", path)
    chosen = lines[start:end + 1]
    if not chosen[-1].endswith(b"\n"):       # the source's last line had no line ending
        chosen[-1] += b"\r\n" if lines[0].endswith(b"\r\n") else b"\n"
    header = raw[:frames.start(2)] + str(end - start + 1).encode() + raw[frames.end(2):ft.end()]
    if not header.endswith(b"\n"):
        header += b"\n"
    return header + b"".join(chosen)


def export_name(clip: str, start: int, end: int) -> str:
    """``<clip>_<start>-<end>``, a safe file-name stem (``day2/lift`` -> ``day2_lift``): the
    characters other than letters, digits and ``. _ @ -`` become ``_``
    (:func:`tangleidx.render.safe_name`)."""
    from .render import safe_name     # matplotlib is imported only to draw

    return f"{safe_name(clip)}_{start}-{end}"


def span_frames(index, text: str) -> tuple[str, int, int]:
    """(clip, start, end) of SPAN ``text``: for ``CLIP:START-END`` the frames as written (file
    frame numbers, also between the indexed frames of a strided index); for ``CLIP@T0-T1`` the
    indexed frames nearest T0 and T1 (:func:`tangleidx.segments.resolve_span`). RefError for
    a bad SPAN or a pair of files outside the index (nothing indexed to cut)."""
    from .refs import parse_span
    from .segments import resolve_span

    parsed = parse_span(text)
    sq = resolve_span(index, text)
    if sq.clip is None:
        raise RefError(f"SPAN {text!r}: export cuts a clip of the index; {parsed.clip!r} is a pair of files "
                       f"(cut them with any text tool)")
    if parsed.start is not None:
        return sq.clip, parsed.start, parsed.end
    return sq.clip, sq.start, sq.end


def export_frames(index, clip: str, start: int, end: int, folder: str | Path, force: bool = False) -> Exported:
    """Write frames ``start``..``end`` of indexed ``clip`` as two BVH files into ``folder``.

    ``folder`` is created if missing (like ``mkdir -p``). Both sources are checked unchanged
    first; an existing output file is refused unless ``force``. Each file is written
    atomically (a reader never sees half of it).
    """
    from .sources import check_unchanged

    record = index.clip(clip)
    if not 0 <= start <= end < record.n_frames:
        raise RefError(f"frames {start}..{end} are outside clip {clip!r} (0..{record.n_frames - 1})")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError("cannot export here: not a folder", folder)
    stem = export_name(clip, start, end)
    targets = {role: folder / f"{stem}_{role}.bvh" for role in "AB"}
    if not force:
        for target in targets.values():
            if target.exists():
                raise InputError("exists already; pass --force to overwrite it", target)
    sources = {role: check_unchanged(getattr(record, f"file_{role.lower()}"),
                                     getattr(record, f"sha256_{role.lower()}"), clip, role) for role in "AB"}
    cut = {role: cut_bvh(sources[role].read_bytes(), start, end, sources[role]) for role in "AB"}
    folder.mkdir(parents=True, exist_ok=True)
    for role, target in targets.items():
        with replaced_atomically(target) as tmp:
            tmp.write_bytes(cut[role])
    return Exported(clip, start, end, targets["A"], targets["B"])


def export_span(index, text: str, folder: str | Path, force: bool = False) -> Exported:
    """:func:`export_frames` of SPAN ``text`` (:func:`span_frames`)."""
    clip, start, end = span_frames(index, text)
    return export_frames(index, clip, start, end, folder, force=force)


def export_segment(index, segment, folder: str | Path, force: bool = False) -> Exported:
    """:func:`export_frames` of a :class:`~tangleidx.segments.Segment` (a segment query's result)."""
    return export_frames(index, segment.clip, segment.start, segment.end, folder, force=force)
