"""Motion you can watch: a span of a clip as an animated GIF or as a strip of frames.

In: an opened :class:`~tangleidx.index.Index` and a SPAN (``CLIP:START-END`` frames or
``CLIP@T0-T1`` seconds, :func:`tangleidx.refs.parse_span`), or the joint positions of the span's
frames (F, 22, 3) for A and B. Out: a GIF (every frame of the span, at the clip's frame rate) or a
PNG/SVG/PDF strip (up to ``STRIP_FRAMES`` frames evenly spread over the span), each frame drawn
as :func:`tangleidx.render.posture_figure` draws one frame: the bones that carry the tangle
marked, the time, and the summary of the frame's TangleLists.

One camera serves the whole span: the view (``auto`` by default) is chosen on the span's most
tangled frame (largest |GLI| mass), the file -> plot rotation is that frame's, and one box holds
every frame, so the picture never jumps. GIF frame times are whole centiseconds (the format's
unit), rounded so that the running total stays within 5 ms of the clip's time. The TangleLists
are described from the positions with the index's threshold (the index holds only the indexed
frames; with ``--stride 1`` the two are the same). Pillow, which matplotlib brings, writes GIFs.
docs/VIZ.md shows examples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .errors import InputError, RefError
from . import render

ANIMATION_SIZE = (560, 640)      # pixels of a GIF frame
STRIP_FRAMES = 8                 # frames in a PNG/SVG/PDF strip at most
STRIP_PANEL = (320, 380)         # pixels per strip panel
ANIMATE_AROUND = 0.5             # seconds either side of a match for `query --animate` ...
ANIMATE_SIZE = (420, 480)        # ... in frames this size (one GIF per result)
CAPTION_PAIRS = 3                # path pairs listed under each frame of an animation
ANIMATION_FORMATS = {".gif": "gif"}
GIF_MAGIC = (b"GIF87a", b"GIF89a")
GIF_COLOURS = 96                 # palette size: the drawing's few colours and their anti-aliasing


@dataclass(frozen=True)
class Span:
    """Frames ``frames`` (file frame numbers, increasing) of indexed clip ``clip``; ``label``
    the SPAN as written; ``frame_time`` seconds per frame."""

    clip: str
    frames: np.ndarray
    frame_time: float
    label: str

    @property
    def times(self) -> np.ndarray:
        return self.frames * self.frame_time


@dataclass(frozen=True)
class Animation:
    """What was written: ``path``, the ``frames`` drawn (file frame numbers), the GIF's per-frame
    ``durations`` in ms (empty for a strip) and the ``view`` used for every frame."""

    path: Path
    frames: np.ndarray
    durations: list[int]
    view: "render.ViewChoice"


def animation_format(path: str | Path) -> str:
    """``"gif"`` for a .gif file, else the still format of :func:`tangleidx.render.output_format`
    (a strip); InputError naming the file for any other extension."""
    suffix = Path(path).suffix.lower()
    if suffix in ANIMATION_FORMATS:
        return ANIMATION_FORMATS[suffix]
    try:
        return render.output_format(path)
    except InputError:
        raise InputError(f"unsupported format {suffix!r} for a SPAN; use .gif (an animation) or "
                         f".png, .svg, .pdf (a strip of frames)", path) from None


def check_animation_output(path: str | Path) -> Path:
    """``path`` as a Path, if a SPAN can be drawn there: .gif (an animation) or .png/.svg/.pdf
    (a strip) in a folder that exists, matplotlib installed; one-line errors, before any work."""
    render.require_matplotlib()
    path = Path(path)
    animation_format(path)
    if not path.parent.is_dir():
        raise InputError(f"cannot write the picture: folder {path.parent} does not exist", path)
    return path


def resolve_span(index, text: str) -> Span:
    """The :class:`Span` of SPAN ``text`` in ``index``: every file frame from START to END (both
    included), or from the frame nearest T0 to the frame nearest T1. One-line RefError
    for an unknown clip or a range outside the clip."""
    from .refs import parse_span

    parsed = parse_span(text)
    names = [c.name for c in index.clips]
    if parsed.clip not in names:
        import difflib
        close = difflib.get_close_matches(parsed.clip, names, n=3, cutoff=0.6)
        hint = f"did you mean {', '.join(close)}? " if close else ""
        raise RefError(f"SPAN {text!r}: no clip {parsed.clip!r} in {index.path} ({hint}"
                              f"a SPAN names an indexed clip)")
    c = index.clip(parsed.clip)
    last = c.n_frames - 1
    if parsed.start is not None:
        start, end = parsed.start, parsed.end
        if end > last:
            raise RefError(f"SPAN {text!r}: frame {end} is out of range: clip {c.name!r} has "
                                  f"frames 0..{last}")
    else:
        dt = c.frame_time
        if parsed.t1 > last * dt + 0.5 * dt:
            raise RefError(f"SPAN {text!r}: {parsed.t1:g} s is out of range: clip {c.name!r} "
                                  f"lasts 0..{last * dt:.6g} s")
        start = int(min(math.floor(parsed.t0 / dt + 0.5 - 1e-9), last))
        end = int(min(math.floor(parsed.t1 / dt + 0.5 - 1e-9), last))
    return Span(c.name, np.arange(start, end + 1), float(c.frame_time), text)


def span_around(index, clip: str, frame: int, seconds: float = ANIMATE_AROUND) -> Span:
    """The frames of ``clip`` within ``seconds`` of ``frame`` (cut at the clip's ends)."""
    c = index.clip(clip)
    k = max(1, int(round(seconds / c.frame_time)))
    start, end = max(0, frame - k), min(c.n_frames - 1, frame + k)
    return Span(c.name, np.arange(start, end + 1), float(c.frame_time), f"{clip}:{start}-{end}")


def gif_durations(n: int, frame_time: float) -> list[int]:
    """Per-frame display times in ms for ``n`` frames ``frame_time`` s apart: whole centiseconds
    (GIF's unit), each the step of the rounded running total, so frame k starts within 5 ms of
    k * frame_time and the whole lasts n * frame_time to within 5 ms."""
    edges = np.round(np.arange(n + 1) * frame_time * 100.0).astype(np.int64)
    return [int(10 * d) for d in np.diff(edges)]


def clip_positions(index, clip: str, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, 22, 3) positions of A and B at ``frames`` of ``clip``, read back from the clip's BVH
    files (:func:`tangleidx.sources.read_clip`: checked unchanged since the build)."""
    from .sources import read_clip

    a, b = read_clip(index.clip(clip))
    frames = np.asarray(frames, dtype=np.intp)
    n = min(len(a.positions), len(b.positions))
    if len(frames) and (frames.min() < 0 or frames.max() >= n):
        raise InputError(f"frames {frames.min()}..{frames.max()} are outside clip {clip!r} (0..{n - 1})")
    return a.positions[frames], b.positions[frames]


def _span_camera(pos_a: np.ndarray, pos_b: np.ndarray, tangles: Sequence, mass: np.ndarray, view):
    """(rotation, camera, limits) for every frame: chosen on the most tangled frame."""
    k = int(np.argmax(mass)) if len(mass) else 0
    rot = render.up_rotation(pos_a[k], pos_b[k])
    camera = render.choose_view(pos_a[k], pos_b[k], tangles[k], view, rotation=rot)
    pts = np.concatenate([render.scene_points(a @ rot.T, b @ rot.T) for a, b in zip(pos_a, pos_b)])
    return rot, camera, render.scene_limits(pts)


def _describe_span(pos_a: np.ndarray, pos_b: np.ndarray, threshold: float):
    from .descriptor import describe, tangled_segments

    table = describe(pos_a, pos_b, threshold=threshold)
    tangles = [tangled_segments(a, b, threshold=threshold) for a, b in zip(pos_a, pos_b)]
    return table, tangles


def _summary(table, k: int) -> str:
    """``18 tangled path pairs, |GLI| mass 9.38`` of frame k (``no tangles``)."""
    return render.caption_lines(table.take([k]), 0)[0].replace(" (heaviest first)", "")


def _frame_title(name: str, frame: int, time: float, first: int, last: int) -> str:
    return f"{name}  t = {time:.3f} s  (frame {frame}, span {first}-{last})"


def draw_animation(pos_a, pos_b, frames: np.ndarray, frame_time: float, out: str | Path, name: str = "",
                   threshold: float = 0.5, view="auto", size: tuple[int, int] = ANIMATION_SIZE,
                   progress: Callable[[int, int], None] | None = None) -> Animation:
    """Write the frames of a span to ``out``: a GIF (.gif) of every frame, or a strip.

    Parameters
    ----------
    pos_a, pos_b : (F, 22, 3)
        Joint positions of the span's frames (file coordinates).
    frames : (F,) file frame numbers (for the titles); ``frame_time`` seconds per frame.
    name : what the titles call the clip.
    view : as for :func:`tangleidx.render.choose_view`, chosen once for the whole span.
    progress : called with (frames drawn, frames to draw) after each frame.
    """
    out = check_animation_output(out)
    fmt = animation_format(out)
    pa = np.asarray(pos_a, dtype=np.float64)
    pb = np.asarray(pos_b, dtype=np.float64)
    frames = np.asarray(frames).reshape(-1)
    if pa.shape != pb.shape or pa.ndim != 3 or len(pa) != len(frames) or len(pa) == 0:
        raise InputError(f"positions {pa.shape} and {pb.shape} do not match {len(frames)} frames")
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise InputError(f"frame time must be a positive number of seconds, got {frame_time}")
    table, tangles = _describe_span(pa, pb, threshold)
    rot, camera, limits = _span_camera(pa, pb, tangles, table.mass.sum(axis=1), view)
    first, last = int(frames[0]), int(frames[-1])
    if fmt != "gif":
        pick = np.unique(np.round(np.linspace(0, len(frames) - 1, min(STRIP_FRAMES, len(frames)))).astype(int))
        panels = [render.Panel(pa[k], pb[k], f"t = {frames[k] * frame_time:.3f} s (frame {frames[k]})", tangles[k],
                               subtitle=_summary(table, k)) for k in pick]
        fig, _ = render.contact_sheet(panels, title=f"{name}: frames {first}-{last}",
                                      panel_size=STRIP_PANEL, view=camera, shared=True, align=False)
        render.save_figure(fig, out)
        return Animation(out, frames[pick], [], camera)
    from PIL import Image

    def picture(k: int):
        fig, _ = render.posture_figure(pa[k], pb[k], table.take([k]), tangles[k],
                                       title=_frame_title(name, int(frames[k]), float(frames[k] * frame_time),
                                                          first, last),
                                       view=camera, size=size, rotation=rot, limits=limits,
                                       max_lines=CAPTION_PAIRS)
        fig.canvas.draw()
        return Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])

    # one palette for all frames, from the most tangled frame (it has every colour the drawing
    # uses), so that the GIF stores each frame as its change from the last: far fewer bytes
    palette = picture(int(np.argmax(table.mass.sum(axis=1)))).quantize(
        colors=GIF_COLOURS, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    entries = np.asarray(palette.getpalette()[:3 * GIF_COLOURS], dtype=np.int64).reshape(-1, 3)
    # the background stays pure white: Pillow maps colours to the palette through a coarse
    # cache, so near-white entries would take white pixels; make them all white
    entries[entries.min(axis=1) >= 240] = 255
    palette.putpalette(entries.reshape(-1).tolist())
    images = []
    for k in range(len(frames)):
        images.append(picture(k).quantize(palette=palette, dither=Image.Dither.NONE))
        if progress is not None:
            progress(k + 1, len(frames))
    durations = gif_durations(len(images), frame_time)
    images[0].save(out, format="GIF", save_all=True, append_images=images[1:], duration=durations,
                   loop=0, optimize=False, disposal=1)
    return Animation(out, frames, durations, camera)


def render_span(index, text: str, out: str | Path, view="auto", size: tuple[int, int] | None = None,
                progress: Callable[[int, int], None] | None = None) -> Animation:
    """Draw SPAN ``text`` of ``index`` to ``out`` (a GIF, or a strip for .png/.svg/.pdf)."""
    span = resolve_span(index, text)
    return animate_span(index, span, out, view=view, size=size, progress=progress)


def animate_span(index, span: Span, out: str | Path, view="auto", size: tuple[int, int] | None = None,
                 progress: Callable[[int, int], None] | None = None) -> Animation:
    """Draw a resolved :class:`Span` of ``index`` to ``out``."""
    pa, pb = clip_positions(index, span.clip, span.frames)
    return draw_animation(pa, pb, span.frames, span.frame_time, out, name=f"clip {span.clip}",
                          threshold=index.params.threshold, view=view, size=size or ANIMATION_SIZE,
                          progress=progress)


def segment_strip_frames(start: int, end: int) -> np.ndarray:
    """The start, middle and end frame of a segment (fewer when it is shorter than three)."""
    return np.unique(np.array([start, (start + end) // 2, end], dtype=np.int64))


def render_segments(index, label: str, segments: Sequence, folder: str | Path, view="auto") -> list[Path]:
    """One strip per result segment of SPAN query ``label``: its start, middle and end frames
    (:func:`segment_strip_frames`), ``folder/query-<label>-<rank>.png`` (``<label>`` made a safe
    file name, rank 01, 02, ...; ``folder`` created if missing). Returns the paths written."""
    render.require_matplotlib()
    folder = render.picture_folder(folder)
    stem = f"query-{render.safe_name(label)}"
    width = max(2, len(str(len(segments))))
    written = []
    for rank, s in enumerate(segments, start=1):
        c = index.clip(s.clip)
        span = Span(c.name, segment_strip_frames(s.start, s.end), float(c.frame_time), f"{s.clip}:{s.start}-{s.end}")
        written.append(animate_span(index, span, folder / f"{stem}-{rank:0{width}d}.png", view=view).path)
    return written
