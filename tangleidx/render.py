"""Pictures of tangles: postures of the two characters, contact sheets of query results, and
timelines of which path pairs are tangled when.

In: canonical joint positions of one frame of A and B (each (22, 3), any length unit,
``body.JOINTS`` order), the frame's twist regions (:func:`tangleidx.descriptor.tangled_segments`)
and TangleLists (a 1-frame :class:`~tangleidx.tanglelist.TangleTable`); or, for a timeline, a
clip's path-pair masses (F, 100) and frame times (F,) in seconds. Out: matplotlib
``Figure`` objects (no pyplot, no global backend: each figure carries its own Agg canvas, so
everything works headless) and, from :func:`save_figure`, PNG/SVG/PDF files.

The drawing functions are pure: they validate their input and draw; nothing is read from disk.
The functions at the end (:func:`render_ref`, :func:`render_timeline`,
:func:`render_query_results`) are the I/O edge used by the CLI: they reload a clip's BVH files
(:class:`tangleidx.sources.PositionSource`: paths from the index's clips table, checked
unchanged), and write the pictures (:func:`check_output` checks where, before any work).

matplotlib is an optional dependency (``pip install 'tangleidx[viz]'``); importing this module
does not need it, drawing does (:func:`require_matplotlib` raises :class:`VizUnavailable`).

Colours (Okabe-Ito, distinguishable with the common colour-vision deficiencies): character A
blue ``#0072B2``, character B bluish green ``#009E73``, segments that take part in a tangle
vermilion ``#D55E00``, drawn thicker (more so the more twist regions, weighted by |GLI|, they
take part in).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import body
from .errors import InputError, TangleIdxError
from .sources import PositionSource  # noqa: F401  (the positions of what is drawn; re-exported)
from .tanglelist import KIND_NAMES, TWIST_NAMES, TangleTable

# ---------------------------------------------------------------------------------- constants

COLOR_A = "#0072B2"
COLOR_B = "#009E73"
COLOR_TANGLE = "#D55E00"
WIDTH_PLAIN = 2.0            # points: a segment that takes part in no tangle
WIDTH_TANGLE_MIN = 3.5       # points: a tangled segment in the fewest / weakest regions ...
WIDTH_TANGLE_MAX = 9.0       # ... and in the most (by summed |GLI|)
WIDTH_CORE = 1.2             # points: the character-coloured line along a tangled segment
ALPHA_TANGLE_MIN = 0.35      # opacity of the weakest tangled segment (the heaviest: 1)
DPI = 100
FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "svg": b"<?xml", "pdf": b"%PDF-"}
VIEWS = ("front", "side", "top", "auto")
DEFAULT_POSTURE_SIZE = (1000, 1000)    # pixels (width, height)
PANEL_SIZE = (420, 470)                # pixels per contact-sheet panel
CAPTION_LINES = 12                     # path pairs listed in a posture caption
CAPTION_ITEMS = 4                      # TangleList elements shown per path pair
VIEW_ELEVATION = 12.0                  # degrees above the horizon for front and side
# auto view: candidate camera directions and the overlap measure (docs/VIZ.md)
AUTO_AZIMUTHS = np.arange(0.0, 360.0, 15.0)
AUTO_ELEVATIONS = (0.0, 15.0, 30.0, 45.0)   # steeper views make bodies hard to read
AUTO_SAMPLES = 12            # points sampled along each tangled segment
AUTO_RADIUS = 0.03           # overlap radius, as a share of the scene's bounding-box diagonal
AUTO_TIE_WEIGHT = 0.01       # overlap share traded for one radian away from the front view
MISSING_MESSAGE = "matplotlib is not installed; drawing needs it: pip install 'tangleidx[viz]'"


class VizUnavailable(TangleIdxError):
    """matplotlib (the optional ``viz`` extra) is not installed."""


def require_matplotlib() -> None:
    """Raise :class:`VizUnavailable` (one line, with the install command) if matplotlib is missing."""
    try:
        import matplotlib  # noqa: F401
        import mpl_toolkits.mplot3d  # noqa: F401
    except ImportError:
        raise VizUnavailable(MISSING_MESSAGE) from None


def output_format(path: str | Path) -> str:
    """``"png"``, ``"svg"`` or ``"pdf"`` from the file name's extension (none: PNG).

    Raises InputError naming the file for any other extension.
    """
    suffix = Path(path).suffix.lower()
    if suffix == "":
        return "png"
    if suffix not in FORMATS:
        raise InputError(f"unsupported picture format {suffix!r}; use .png, .svg or .pdf", path)
    return FORMATS[suffix]


def parse_size(text: str) -> tuple[int, int]:
    """``"WIDTHxHEIGHT"`` in pixels -> (width, height); InputError when malformed or out of 64..10000."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not m:
        raise InputError(f"size {text!r} is not WIDTHxHEIGHT in pixels (e.g. 1000x800)")
    w, h = int(m.group(1)), int(m.group(2))
    if not (64 <= w <= 10000 and 64 <= h <= 10000):
        raise InputError(f"size {text!r}: width and height must be 64..10000 pixels")
    return w, h


# ------------------------------------------------------------------------------ validation

def _one_frame(positions, name: str) -> np.ndarray:
    arr = np.asarray(positions, dtype=np.float64)
    if arr.shape != (body.N_JOINTS, 3):
        raise InputError(f"{name} must have shape ({body.N_JOINTS}, 3), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{name} holds NaN or infinite values")
    return arr


def _check_size(size) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise InputError(f"size must be (width, height) in pixels, got {size!r}") from None
    if w < 64 or h < 64:
        raise InputError(f"size must be at least 64x64 pixels, got {w}x{h}")
    return w, h


Tangles = Sequence[tuple[int, np.ndarray, np.ndarray, float]]


def _check_tangles(tangles: Tangles | None) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    out = []
    for t in tangles or ():
        try:
            pp, sa, sb, g = t
        except (TypeError, ValueError):
            raise InputError("each tangle must be (path_pair, segments_a, segments_b, gli)") from None
        sa = np.asarray(sa, dtype=np.intp).reshape(-1)
        sb = np.asarray(sb, dtype=np.intp).reshape(-1)
        for s in (sa, sb):
            if s.size and (s.min() < 0 or s.max() >= body.N_SEGMENTS):
                raise InputError(f"tangle segment indices must be 0..{body.N_SEGMENTS - 1}")
        if not 0 <= int(pp) < body.N_PATH_PAIRS or not math.isfinite(float(g)):
            raise InputError(f"bad tangle entry: path pair {pp}, gli {g}")
        out.append((int(pp), sa, sb, float(g)))
    return out


# --------------------------------------------------------------------------- tangled segments

def segment_weights(tangles: Tangles | None) -> tuple[np.ndarray, np.ndarray]:
    """Summed |GLI| of the twist regions each segment is in, for A and for B, each (21,).

    A segment with weight > 0 takes part in a tangle (the union over the frame's regions).
    """
    wa = np.zeros(body.N_SEGMENTS)
    wb = np.zeros(body.N_SEGMENTS)
    for _, sa, sb, g in _check_tangles(tangles):
        wa[np.unique(sa)] += abs(g)
        wb[np.unique(sb)] += abs(g)
    return wa, wb


@dataclass(frozen=True)
class DrawnSegment:
    """One bone as drawn: ``character`` "A" or "B", ``segment`` index into ``body.SEGMENTS``,
    its ``name``, end points ``start``/``end`` in plot coordinates, ``color`` (hex), ``width``
    (points), ``alpha`` (opacity) and whether it is ``tangled``."""

    character: str
    segment: int
    name: str
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    color: str
    width: float
    tangled: bool
    alpha: float = 1.0


# ------------------------------------------------------------------------------ coordinates

def up_rotation(pos_a: np.ndarray, pos_b: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) taking file coordinates to plot coordinates with the bodies' up as +Z.

    Up is the file axis (with sign) nearest to the summed head-above-feet vectors of both
    characters: +Y for ordinary BVH files, +Z for Z-up exports. Plot X is the first other file
    axis (file X for Y-up files), plot Y completes a right-handed frame, so nothing is mirrored.
    """
    feet = [body.JOINT_INDEX["l_foot_end"], body.JOINT_INDEX["r_foot_end"]]
    head = body.JOINT_INDEX["head_end"]
    v = sum(p[head] - p[feet].mean(axis=0) for p in (pos_a, pos_b))
    k = int(np.argmax(np.abs(v)))
    z = np.zeros(3)
    z[k] = 1.0 if v[k] >= 0 else -1.0
    x = np.zeros(3)
    x[0 if k != 0 else 1] = 1.0
    y = np.cross(z, x)
    return np.stack([x, y, z])


def camera_direction(elev: float, azim: float) -> np.ndarray:
    """Unit vector from the scene towards the camera for matplotlib's (elev, azim), degrees."""
    e, a = np.radians(elev), np.radians(azim)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def _screen_basis(directions: np.ndarray) -> np.ndarray:
    """(K, 2, 3): screen right and screen up for camera directions (K, 3) (unit)."""
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    azim = np.arctan2(d[:, 1], d[:, 0])
    horizontal = np.hypot(d[:, 0], d[:, 1]) < 1e-9
    azim = np.where(horizontal, 0.0, azim)      # straight up or down: any azimuth will do
    right = np.stack([-np.sin(azim), np.cos(azim), np.zeros_like(azim)], axis=1)
    up = np.cross(d, right)
    return np.stack([right, up], axis=1)


def _point_segment_distance(p: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> np.ndarray:
    """2-D distances (..., N, M) from points p (..., N, 2) to segments s0-s1 (..., M, 2)."""
    d = s1 - s0                                           # (..., M, 2)
    len2 = np.maximum((d * d).sum(-1), 1e-300)            # (..., M)
    rel = p[..., :, None, :] - s0[..., None, :, :]        # (..., N, M, 2)
    t = np.clip((rel * d[..., None, :, :]).sum(-1) / len2[..., None, :], 0.0, 1.0)
    closest = s0[..., None, :, :] + t[..., None] * d[..., None, :, :]
    return np.linalg.norm(p[..., :, None, :] - closest, axis=-1)


def view_overlap(segments_a: np.ndarray, segments_b: np.ndarray, directions: np.ndarray,
                 radius: float, weights_a=None, weights_b=None,
                 samples: int = AUTO_SAMPLES) -> np.ndarray:
    """Projected overlap of two sets of 3-D segments seen along each camera direction.

    Parameters
    ----------
    segments_a, segments_b : (Na, 2, 3), (Nb, 2, 3)
        Start and end points (plot coordinates).
    directions : (K, 3)
        Camera directions (any length, not zero); orthographic projection along each.
    radius : float
        Two projected curves closer than this count as overlapping (same length unit).
    weights_a, weights_b : (Na,), (Nb,), optional
        Weight of each segment (default 1): the share below is weighted by them.

    Returns
    -------
    (K,) float in [0, 1]
        Weighted share of the points sampled along both sets (``samples`` per segment) that
        lie within ``radius`` of the other set after projection: 0 = apart on screen.
    """
    sa = np.asarray(segments_a, dtype=np.float64).reshape(-1, 2, 3)
    sb = np.asarray(segments_b, dtype=np.float64).reshape(-1, 2, 3)
    dirs = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    if len(sa) == 0 or len(sb) == 0:
        return np.zeros(len(dirs))
    wa = np.ones(len(sa)) if weights_a is None else np.asarray(weights_a, dtype=np.float64).reshape(-1)
    wb = np.ones(len(sb)) if weights_b is None else np.asarray(weights_b, dtype=np.float64).reshape(-1)
    if wa.shape != (len(sa),) or wb.shape != (len(sb),) or (wa < 0).any() or (wb < 0).any():
        raise InputError("weights must be one non-negative number per segment")
    basis = _screen_basis(dirs)                           # (K, 2, 3)
    t = np.linspace(0.0, 1.0, samples)[:, None]

    def points(s):                                        # (N * samples, 3)
        return (s[:, None, 0] + t[None] * (s[:, None, 1] - s[:, None, 0])).reshape(-1, 3)

    def project(x):                                       # (..., 3) -> (K, ..., 2)
        return np.einsum("kcj,...j->k...c", basis, x)

    pa, pb = project(points(sa)), project(points(sb))     # (K, N*samples, 2)
    qa, qb = project(sa), project(sb)                     # (K, N, 2, 2)
    near_a = _point_segment_distance(pa, qb[:, :, 0], qb[:, :, 1]).min(-1) < radius
    near_b = _point_segment_distance(pb, qa[:, :, 0], qa[:, :, 1]).min(-1) < radius
    pw_a, pw_b = np.repeat(wa, samples), np.repeat(wb, samples)
    total = pw_a.sum() + pw_b.sum()
    if total <= 0:
        return np.zeros(len(dirs))
    return (near_a @ pw_a + near_b @ pw_b) / total


@dataclass(frozen=True)
class ViewChoice:
    """A camera: ``elev``/``azim`` in degrees (matplotlib's convention, plot coordinates),
    the ``name`` it was asked for, and the projected ``overlap`` of the segments it was judged on."""

    name: str
    elev: float
    azim: float
    overlap: float


def _named_views(pos_a: np.ndarray, pos_b: np.ndarray) -> dict[str, tuple[float, float]]:
    """front / side / top as (elev, azim), from the pair's layout (plot coordinates, Z up).

    front: horizontal, perpendicular to the line between the two pelvises (both characters
    side by side), from the side A faces; when the pelvises are nearly above each other
    (a carry), straight at A's front. side: front turned 90 degrees about the vertical, so
    the camera looks along the pelvis line. top: from straight above, front's azimuth.
    """
    pel, lh, rh, head = (body.JOINT_INDEX[j] for j in ("pelvis", "l_hip", "r_hip", "head_end"))
    left = pos_a[lh] - pos_a[rh]
    forward = np.cross(left, [0.0, 0.0, 1.0])[:2]
    line = (pos_b[pel] - pos_a[pel])[:2]
    height = max(abs(pos_a[head, 2] - pos_a[:, 2].min()), 1e-9)
    if np.linalg.norm(line) > 0.15 * height:
        cam = np.array([-line[1], line[0]])
        if np.dot(cam, forward) < 0:
            cam = -cam
    else:
        cam = forward if np.linalg.norm(forward) > 1e-12 else np.array([1.0, 0.0])
    azim = float(np.degrees(np.arctan2(cam[1], cam[0])) % 360.0)
    return {"front": (VIEW_ELEVATION, azim), "side": (VIEW_ELEVATION, (azim + 90.0) % 360.0),
            "top": (90.0, azim)}


def _scene_segments(pos: np.ndarray, which: np.ndarray) -> np.ndarray:
    return np.stack([pos[body.SEGMENT_START[which]], pos[body.SEGMENT_END[which]]], axis=1)


def choose_view(position_a, position_b, tangles: Tangles | None = None, view: str = "auto",
                rotation: np.ndarray | None = None) -> ViewChoice:
    """The camera for ``view`` ("front", "side", "top" or "auto") of one frame.

    ``position_a``/``position_b`` (22, 3) in file coordinates; ``rotation`` the file -> plot
    rotation (default :func:`up_rotation`). ``auto`` evaluates the front and side views and a
    grid of directions (azimuth every 15 degrees, elevation 0, 15, 30 and 45 degrees: steeper
    views make bodies hard to read), projects the tangled segments of A and B (all segments
    when nothing is tangled) along each, and keeps the one whose projections overlap least
    (:func:`view_overlap`, weighted by each segment's summed |GLI|, radius 3 % of the scene's
    diagonal), ties going to the direction nearest the front view (a penalty of
    ``AUTO_TIE_WEIGHT`` overlap per radian away from it).
    """
    if view not in VIEWS:
        raise InputError(f"view {view!r} is not one of {', '.join(VIEWS)}")
    a, b = _one_frame(position_a, "position_a"), _one_frame(position_b, "position_b")
    rot = up_rotation(a, b) if rotation is None else np.asarray(rotation, dtype=np.float64)
    pa, pb = a @ rot.T, b @ rot.T
    wa, wb = segment_weights(tangles)
    ia, ib = np.flatnonzero(wa > 0), np.flatnonzero(wb > 0)
    if len(ia) == 0 or len(ib) == 0:
        ia = ib = np.arange(body.N_SEGMENTS)
        wa = wb = np.ones(body.N_SEGMENTS)
    seg_a, seg_b = _scene_segments(pa, ia), _scene_segments(pb, ib)
    w_a, w_b = wa[ia], wb[ib]
    both = np.concatenate([pa, pb])
    radius = AUTO_RADIUS * float(np.linalg.norm(both.max(0) - both.min(0)))
    named = _named_views(pa, pb)
    if view != "auto":
        elev, azim = named[view]
        ov = view_overlap(seg_a, seg_b, camera_direction(elev, azim)[None], radius, w_a, w_b)[0]
        return ViewChoice(view, elev, azim, float(ov))
    cands = [named["front"], named["side"]] + [(e, float(az)) for e in AUTO_ELEVATIONS for az in AUTO_AZIMUTHS]
    dirs = np.array([camera_direction(e, az) for e, az in cands])
    ov = view_overlap(seg_a, seg_b, dirs, radius, w_a, w_b)
    front = camera_direction(*named["front"])
    away = np.arccos(np.clip(dirs @ front, -1.0, 1.0))
    k = int(np.argmin(ov + AUTO_TIE_WEIGHT * away))
    return ViewChoice("auto", float(cands[k][0]), float(cands[k][1]), float(ov[k]))


# ----------------------------------------------------------------------------------- drawing

def _width_alpha(weight: float, max_weight: float) -> tuple[float, float]:
    if weight <= 0:
        return WIDTH_PLAIN, 1.0
    share = weight / max_weight if max_weight > 0 else 1.0
    return (WIDTH_TANGLE_MIN + (WIDTH_TANGLE_MAX - WIDTH_TANGLE_MIN) * share,
            ALPHA_TANGLE_MIN + (1.0 - ALPHA_TANGLE_MIN) * share)


def _set_limits(ax, points: np.ndarray) -> None:
    """Equal scale on the three axes, the box shaped like the scene (so little is empty)."""
    lo, hi = points.min(0), points.max(0)
    centre = 0.5 * (lo + hi)
    span = np.maximum(hi - lo, 0.25 * float(max(hi - lo)) + 1e-9) * 1.08
    ax.set_xlim(centre[0] - span[0] / 2, centre[0] + span[0] / 2)
    ax.set_ylim(centre[1] - span[1] / 2, centre[1] + span[1] / 2)
    ax.set_zlim(centre[2] - span[2] / 2, centre[2] + span[2] / 2)
    ax.set_box_aspect(tuple(span / span.max()), zoom=1.1)


def _floor(ax, points: np.ndarray) -> None:
    """A faint square under both characters at the lowest joint (a Poly3DCollection, not a line)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    lo, hi = points.min(0), points.max(0)
    pad = 0.15 * float(max(hi[:2] - lo[:2]))
    x0, y0, x1, y1 = lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad
    quad = [[(x0, y0, lo[2]), (x1, y0, lo[2]), (x1, y1, lo[2]), (x0, y1, lo[2])]]
    ax.add_collection3d(Poly3DCollection(quad, facecolor="0.85", edgecolor="0.75", alpha=0.5,
                                         linewidth=0.5))


def draw_pair(ax, position_a, position_b, tangles: Tangles | None = None, view: str = "auto",
              legend: bool = True, label_heads: bool = True) -> list[DrawnSegment]:
    """Draw both skeletons of one frame on a 3-D matplotlib axes; return what was drawn.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.Axes3D
        An empty 3-D axes (``fig.add_subplot(projection="3d")``).
    position_a, position_b : (22, 3)
        Canonical joint positions of A and B (file coordinates, any unit).
    tangles : list of (path_pair, segments_a, segments_b, gli), optional
        The frame's twist regions (:func:`tangleidx.descriptor.tangled_segments`). A segment in
        any of them (the union over the frame) is drawn in ``COLOR_TANGLE``, its width growing
        from ``WIDTH_TANGLE_MIN`` to ``WIDTH_TANGLE_MAX`` and its opacity from
        ``ALPHA_TANGLE_MIN`` to 1 with the summed |GLI| of its regions (relative to the
        character's heaviest segment), with a thin line of the character's
        colour along its middle so that it stays clear whose bone it is; the other segments
        are drawn in the character's colour, ``WIDTH_PLAIN`` wide.
    view : "front", "side", "top" or "auto" (see :func:`choose_view`).

    Returns
    -------
    list of DrawnSegment
        42 entries (21 segments of A, then 21 of B) in drawing order. ``ax.tangleidx_artists``
        pairs each with its Line3D artists ``(segment, line, core_line_or_None)``;
        ``ax.tangleidx_view`` is the camera (a :class:`ViewChoice`).
    """
    a, b = _one_frame(position_a, "position_a"), _one_frame(position_b, "position_b")
    tangles = _check_tangles(tangles)
    rot = up_rotation(a, b)
    choice = choose_view(a, b, tangles, view, rotation=rot)
    pa, pb = a @ rot.T, b @ rot.T
    both = np.concatenate([pa, pb])
    wa, wb = segment_weights(tangles)
    drawn: list[DrawnSegment] = []
    artists = []
    for char, pos, w, base in (("A", pa, wa, COLOR_A), ("B", pb, wb, COLOR_B)):
        wmax = float(w.max())
        for s in range(body.N_SEGMENTS):
            p0, p1 = pos[body.SEGMENT_START[s]], pos[body.SEGMENT_END[s]]
            tangled = bool(w[s] > 0)
            width, alpha = _width_alpha(float(w[s]), wmax)
            seg = DrawnSegment(char, s, body.SEGMENT_NAMES[s], tuple(map(float, p0)), tuple(map(float, p1)),
                               COLOR_TANGLE if tangled else base, width, tangled, alpha)
            xyz = ([p0[0], p1[0]], [p0[1], p1[1]], [p0[2], p1[2]])
            (line,) = ax.plot(*xyz, color=seg.color, linewidth=seg.width, alpha=seg.alpha,
                              solid_capstyle="round")
            core = None
            if tangled:
                (core,) = ax.plot(*xyz, color=base, linewidth=WIDTH_CORE, solid_capstyle="round")
            drawn.append(seg)
            artists.append((seg, line, core))
    for char, pos, base in (("A", pa, COLOR_A), ("B", pb, COLOR_B)):
        # joints as small dots in the character's colour: which body a tangled bone belongs to
        ax.scatter(pos[:, 0], pos[:, 1], pos[:, 2], s=7, color=base, depthshade=False)
        if label_heads:
            top = pos[body.JOINT_INDEX["head_end"]]
            lift = 0.03 * float(both[:, 2].max() - both[:, 2].min())
            ax.text(top[0], top[1], top[2] + lift, char, color=base, fontsize=11, fontweight="bold",
                    ha="center", va="bottom")
    _set_limits(ax, both)
    ax.set_proj_type("ortho")
    ax.view_init(elev=choice.elev, azim=choice.azim)
    ax.set_axis_off()
    if legend:
        from matplotlib.lines import Line2D
        handles = [Line2D([], [], color=COLOR_A, lw=WIDTH_PLAIN * 1.5, label="A"),
                   Line2D([], [], color=COLOR_B, lw=WIDTH_PLAIN * 1.5, label="B")]
        if any(d.tangled for d in drawn):
            handles.append(Line2D([], [], color=COLOR_TANGLE, lw=WIDTH_TANGLE_MAX, label="in a tangle"))
        ax.legend(handles=handles, loc="upper left", fontsize=8, frameon=False)
    ax.tangleidx_view = choice
    ax.tangleidx_artists = artists
    return drawn


# ----------------------------------------------------------------------------------- captions

def caption_lines(table: TangleTable, frame: int = 0, max_lines: int = CAPTION_LINES,
                  max_items: int = CAPTION_ITEMS) -> list[str]:
    """A frame's TangleLists as caption text, heaviest path pairs first.

    First a summary line (``N tangled path pairs, |GLI| mass M``), then one line per path pair
    ``A:<path> x B:<path>  AB +1.05 H, BA -0.61 V`` with at most ``max_items`` elements
    (``+k more``), at most ``max_lines`` path pairs, then ``... and n more path pairs``.
    ``["no tangles"]`` for an untangled frame.
    """
    if not 0 <= frame < table.n_frames:
        raise InputError(f"frame {frame} is out of range 0..{table.n_frames - 1}")
    sl = slice(int(table.offsets[frame]), int(table.offsets[frame + 1]))
    if sl.start == sl.stop:
        return ["no tangles"]
    pp = np.asarray(table.path_pair[sl], dtype=np.intp)
    kind, twist, gli = table.kind[sl], table.twist[sl], table.gli[sl]
    pairs = np.unique(pp)
    mass = np.array([np.abs(gli[pp == p]).sum() for p in pairs])
    order = pairs[np.argsort(-mass, kind="stable")]
    lines = [f"{len(pairs)} tangled path pair{'s' if len(pairs) != 1 else ''}, |GLI| mass "
             f"{np.abs(gli).sum():.2f} (heaviest first)"]
    width = max(len(n) for n in body.PATH_NAMES)
    for p in order[:max_lines]:
        sel = np.flatnonzero(pp == p)
        a, b = body.PATH_NAMES[p // body.N_PATHS], body.PATH_NAMES[p % body.N_PATHS]
        items = ", ".join(f"{KIND_NAMES[kind[e]]} {gli[e]:+.2f} {TWIST_NAMES[twist[e]]}" for e in sel[:max_items])
        if len(sel) > max_items:
            items += f", +{len(sel) - max_items} more"
        lines.append(f"A:{a:<{width}} x B:{b:<{width}}  {items}")
    if len(order) > max_lines:
        lines.append(f"... and {len(order) - max_lines} more path pairs")
    return lines


# ------------------------------------------------------------------------------------ figures

def _figure(size: tuple[int, int]):
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w, h = _check_size(size)
    fig = Figure(figsize=(w / DPI, h / DPI), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _add_3d(fig, rect):
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3d projection)
    return fig.add_axes(rect, projection="3d", computed_zorder=True)


def posture_figure(position_a, position_b, table: TangleTable | None = None, tangles: Tangles | None = None,
                   title: str = "", view: str = "auto", size: tuple[int, int] = DEFAULT_POSTURE_SIZE):
    """A figure of one frame: both skeletons in 3-D with the tangled segments marked, a
    title, and the frame's TangleLists (``table``, 1 frame) as a caption below.

    Returns ``(figure, drawn)`` with ``drawn`` the :func:`draw_pair` list.
    """
    if table is not None and table.n_frames != 1:
        raise InputError(f"table must hold the one frame drawn, got {table.n_frames} frames")
    fig = _figure(size)
    lines = caption_lines(table, 0) if table is not None else []
    w, h = _check_size(size)
    line_px = 13.0
    cap = min(0.45, (len(lines) * line_px + 16) / h) if lines else 0.0
    top = 1.0 - (40.0 / h if title else 8.0 / h)
    ax = _add_3d(fig, [0.0, cap, 1.0, max(top - cap, 0.2)])
    drawn = draw_pair(ax, position_a, position_b, tangles, view=view)
    choice = ax.tangleidx_view
    if title:
        fig.text(0.5, 1.0 - 10.0 / h, title, ha="center", va="top", fontsize=12)
    fig.text(0.99, cap + 4.0 / h, f"view {choice.name}: elev {choice.elev:.0f}, azim {choice.azim:.0f}",
             ha="right", va="bottom", fontsize=7, color="0.4")
    if lines:
        fig.text(0.02, cap - 6.0 / h, "\n".join(lines), ha="left", va="top", fontsize=8,
                 family="monospace", linespacing=1.25)
    return fig, drawn


@dataclass(frozen=True)
class Panel:
    """One contact-sheet panel: a frame's positions (22, 3) each, its twist regions, a title."""

    position_a: np.ndarray
    position_b: np.ndarray
    title: str
    tangles: Tangles = field(default_factory=list)
    subtitle: str = ""


def contact_sheet(panels: Sequence[Panel], title: str = "", columns: int | None = None,
                  panel_size: tuple[int, int] = PANEL_SIZE, view: str = "auto"):
    """Panels in a grid (``columns`` per row; default: rows of at most 4, as evenly filled as
    possible), each drawn like a posture figure without caption, ``panel_size`` pixels each;
    returns ``(figure, [drawn list per panel])``."""
    if not panels:
        raise InputError("a contact sheet needs at least one panel")
    n = len(panels)
    if columns is not None and int(columns) < 1:
        raise InputError(f"columns must be >= 1, got {columns}")
    cols = int(columns) if columns else -(-n // -(-n // 4))     # rows of at most 4, evenly filled
    rows = -(-n // cols)
    pw, ph = _check_size(panel_size)
    head = 40 if title else 0
    W, H = pw * cols, ph * rows + head
    fig = _figure((W, H))
    if title:
        fig.text(0.5, 1.0 - 10.0 / H, title, ha="center", va="top", fontsize=12)
    out = []
    for i, p in enumerate(panels):
        r, c = divmod(i, cols)
        x0, y_top = c * pw / W, 1.0 - (head + r * ph) / H
        text_h = 44.0 / H
        ax = _add_3d(fig, [x0, y_top - ph / H, pw / W, ph / H - text_h])
        out.append(draw_pair(ax, p.position_a, p.position_b, p.tangles, view=view, legend=(i == 0),
                             label_heads=True))
        fig.text(x0 + 0.5 * pw / W, y_top - 6.0 / H, p.title, ha="center", va="top", fontsize=10,
                 fontweight="bold" if i == 0 else "normal")
        if p.subtitle:
            fig.text(x0 + 0.5 * pw / W, y_top - 24.0 / H, p.subtitle, ha="center", va="top", fontsize=8,
                     color="0.3")
    return fig, out


def timeline_colormap(threshold: float, vmax: float):
    """(colormap, norm) for path-pair masses: greys from light (just above 0) to dark at the
    threshold, then yellow -> red above it, the break exactly at ``threshold``; masked cells
    (mass exactly 0: no element on that path pair) are white."""
    require_matplotlib()
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap, TwoSlopeNorm

    below = np.linspace([0.90, 0.90, 0.92, 1.0], [0.45, 0.48, 0.53, 1.0], 128)
    above = colormaps["YlOrRd"](np.linspace(0.2, 1.0, 128))
    cmap = ListedColormap(np.concatenate([below, above]), name="tangleidx_mass").with_extremes(bad="white")
    return cmap, TwoSlopeNorm(vmin=0.0, vcenter=float(threshold), vmax=float(vmax))


def _row_label(p: int) -> str:
    a, b = body.PATH_NAMES[p // body.N_PATHS], body.PATH_NAMES[p % body.N_PATHS]
    return f"A:{a} x B:{b}"


def timeline_figure(mass, times, threshold: float = 0.5, title: str = "",
                    size: tuple[int, int] | None = None):
    """Heat map of the path-pair masses of a clip's frames.

    Parameters
    ----------
    mass : (F, 100)
        |GLI| mass per frame and path pair (``TangleTable.mass`` rows of the clip).
    times : (F,)
        Time of each frame, seconds, increasing.
    threshold : float
        The subtangle threshold; the colour scale breaks there (grey below, yellow-red above)
        and the colour bar marks it.
    size : (width, height) pixels; default 1200 wide and 22 px per row (at least 360).

    Returns
    -------
    (figure, rows)
        ``rows``: the path-pair indices shown (those with mass > 0 in some frame), top to
        bottom in path-pair order; when none is, the picture says so.
    """
    m = np.asarray(mass, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if m.ndim != 2 or m.shape[1] != body.N_PATH_PAIRS:
        raise InputError(f"mass must have shape (frames, {body.N_PATH_PAIRS}), got {m.shape}")
    if len(t) != len(m):
        raise InputError(f"times has {len(t)} entries for {len(m)} frames")
    if len(t) == 0:
        raise InputError("a timeline needs at least one frame")
    if not (np.isfinite(m).all() and np.isfinite(t).all()):
        raise InputError("mass and times must be finite")
    if np.any(np.diff(t) <= 0):
        raise InputError("times must increase")
    if not (math.isfinite(threshold) and threshold > 0):
        raise InputError(f"threshold must be a positive number, got {threshold}")
    rows = np.flatnonzero((m > 0).any(axis=0))
    if size is None:
        size = (1200, max(360, 22 * len(rows) + 150))
    W, H = _check_size(size)
    fig = _figure((W, H))
    label_px = 230.0
    ax = fig.add_axes([label_px / W, 60.0 / H, 1.0 - (label_px + 130.0) / W, 1.0 - 110.0 / H])
    # cell edges half-way between frame times (handles any stride), half a step beyond the ends
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    edges = np.concatenate([[t[0] - step / 2], (t[1:] + t[:-1]) / 2, [t[-1] + step / 2]])
    vmax = max(2.0 * threshold, math.ceil(float(m.max()) * 100.0) / 100.0)   # a tick at the top
    cmap, norm = timeline_colormap(threshold, vmax)
    if len(rows):
        cells = np.ma.masked_equal(m[:, rows].T, 0.0)
        mesh = ax.pcolormesh(edges, np.arange(len(rows) + 1), cells, cmap=cmap, norm=norm,
                             shading="flat", rasterized=True)
        ax.set_yticks(np.arange(len(rows)) + 0.5)
        ax.set_yticklabels([_row_label(int(p)) for p in rows], fontsize=7, family="monospace")
        ax.set_ylim(len(rows), 0)
        ax.tick_params(axis="y", length=0)
        cax = fig.add_axes([1.0 - 100.0 / W, 60.0 / H, 14.0 / W, 1.0 - 110.0 / H])
        bar = fig.colorbar(mesh, cax=cax)
        bar.set_ticks(sorted({0.0, float(threshold), vmax}))   # ticks beyond vmax break the bar
        bar.add_lines([float(threshold)], colors=["black"], linewidths=[1.5])
        bar.ax.text(-0.3, threshold, "threshold", rotation=90, ha="right", va="center", fontsize=7,
                    transform=bar.ax.get_yaxis_transform())
        bar.set_label("path-pair |GLI| mass (white: no element)", fontsize=8)
        bar.ax.tick_params(labelsize=7)
    else:
        ax.set_yticks([])
        ax.text(0.5, 0.5, "no path pair is tangled in any frame", transform=ax.transAxes,
                ha="center", va="center", fontsize=11, color="0.3")
    ax.set_xlim(edges[0], edges[-1])
    ax.set_xlabel("time (s)")
    if title:
        fig.text(0.5, 1.0 - 12.0 / H, title, ha="center", va="top", fontsize=12)
    return fig, rows


def check_output(path: str | Path, viz: bool = True) -> Path:
    """``path`` as a Path, if a picture can be written there: a .png/.svg/.pdf name (or none)
    in a folder that exists, and (``viz``) matplotlib installed. Checked once, here, before
    any work; raises InputError / VizUnavailable (one line)."""
    path = Path(path)
    if viz:
        require_matplotlib()
    output_format(path)
    if not path.parent.is_dir():
        raise InputError(f"cannot write the picture: folder {path.parent} does not exist", path)
    return path


def save_figure(fig, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` as PNG, SVG or PDF (by extension) at its own pixel size.

    Raises InputError for another extension or a missing folder. SVG and PDF carry no
    date, so the same picture gives the same bytes.
    """
    path = Path(path)
    fmt = output_format(path)
    check_output(path, viz=False)
    metadata: dict[str, Any] = {"png": {"Software": "tangleidx"}, "svg": {"Date": None},
                                "pdf": {"CreationDate": None, "ModDate": None}}[fmt]
    import matplotlib
    with matplotlib.rc_context({"svg.hashsalt": "tangleidx"}):
        fig.savefig(path, format=fmt, dpi=DPI, metadata=metadata)
    return path


# ---------------------------------------------------------------------- I/O edge: positions

def _tangles(pos_a: np.ndarray, pos_b: np.ndarray, threshold: float):
    from .descriptor import tangled_segments
    return tangled_segments(pos_a, pos_b, threshold=threshold)


def query_title(query) -> str:
    """``headlock:40 (clip headlock, frame 40, 1.333 s)``."""
    where = f"clip {query.clip}, " if query.clip is not None else ""
    return f"{query.label} ({where}frame {query.frame}, {query.time:.3f} s)"


def render_ref(index, ref: str, out: str | Path, view: str = "auto",
               size: tuple[int, int] = DEFAULT_POSTURE_SIZE, skeleton_map=None) -> list[DrawnSegment]:
    """Draw the frame REF of ``index`` (CLIP:FRAME, CLIP@SECONDS, A.bvh,B.bvh:FRAME) to ``out``.

    The caption is the frame's TangleList as the index holds it (for a file pair, as
    described now with the index's threshold); the tangled segments come from the reloaded
    positions. Returns the drawn segments.
    """
    from .refs import resolve_ref

    out = check_output(out)
    q = resolve_ref(index, ref, skeleton_map=skeleton_map)
    pa, pb = PositionSource(index, skeleton_map).query_frame(q)
    fig, drawn = posture_figure(pa, pb, q.table, _tangles(pa, pb, index.params.threshold),
                                title=query_title(q), view=view, size=size)
    save_figure(fig, out)
    return drawn


def render_timeline(index, clip: str, out: str | Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """Draw the timeline of ``clip`` (indexed frames only) to ``out``; return the path pairs shown."""
    out = check_output(out)
    c = index.clip(clip)
    rows = slice(c.first_row, c.first_row + c.n_indexed)
    if c.n_indexed == 0:
        raise InputError(f"clip {clip!r} has no indexed frames", index.path)
    mass = index.table.take(np.arange(rows.start, rows.stop)).mass     # this clip's rows only
    times = index.frame_number[rows] * c.frame_time
    stride = f", every {index.params.stride}th frame" if index.params.stride > 1 else ""
    fig, shown = timeline_figure(mass, times, index.params.threshold,
                                 title=f"clip {c.name}: tangled path pairs over {c.n_frames} frames "
                                       f"({c.duration:.2f} s{stride})", size=size)
    save_figure(fig, out)
    return shown


def safe_name(text: str, limit: int = 120) -> str:
    """``text`` as a file-name part: characters other than letters, digits and ``. _ @ -``
    become ``_`` (so ``headlock:40`` -> ``headlock_40``), no leading dot, at most ``limit``."""
    name = re.sub(r"[^A-Za-z0-9._@-]+", "_", str(text)).lstrip(".")
    return (name or "ref")[:limit]


def picture_folder(folder: str | Path) -> Path:
    """``folder``, created if missing (its parent must exist); InputError otherwise."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError("cannot write pictures here: not a folder", folder)
    if not folder.is_dir():
        if not folder.parent.is_dir():
            raise InputError(f"cannot create the picture folder: {folder.parent} does not exist", folder)
        folder.mkdir(exist_ok=True)
    return folder


def render_query_results(index, query, hits: Sequence, folder: str | Path, skeleton_map=None,
                         view: str = "auto") -> list[Path]:
    """Pictures of a query and its results in ``folder`` (created if missing, not its parents).

    Writes the contact sheet ``query-<ref>.png`` (the query, then each hit: clip, frame,
    similarity) and one posture picture per hit, ``query-<ref>-<rank>.png`` (rank 01, 02, ...).
    ``query`` is a :class:`tangleidx.refs.Query`, ``hits`` the :class:`tangleidx.search.Hit`
    list. Returns the paths written, the sheet first.
    """
    require_matplotlib()
    folder = picture_folder(folder)
    source = PositionSource(index, skeleton_map)
    threshold = index.params.threshold
    stem = f"query-{safe_name(query.label)}"
    qa, qb = source.query_frame(query)
    panels = [Panel(qa, qb, f"query {query.label}", _tangles(qa, qb, threshold),
                    subtitle=(f"clip {query.clip}, " if query.clip else "") + f"frame {query.frame}")]
    written = []
    width = max(2, len(str(len(hits))))
    for rank, h in enumerate(hits, start=1):
        ha, hb = source.clip_frame(h.clip, h.frame)
        tangles = _tangles(ha, hb, threshold)
        panels.append(Panel(ha, hb, f"#{rank} {h.clip}:{h.frame}", tangles,
                            subtitle=f"clip {h.clip}, frame {h.frame}, similarity {h.similarity:.3f}"))
        fig, _ = posture_figure(ha, hb, index.table.take([h.row]), tangles, view=view,
                                title=f"#{rank} for {query.label}: {h.clip}:{h.frame} ({h.time:.3f} s), "
                                      f"similarity {h.similarity:.3f}")
        written.append(save_figure(fig, folder / f"{stem}-{rank:0{width}d}.png"))
    sheet, _ = contact_sheet(panels, title=f"query {query.label}: {len(hits)} result"
                                           f"{'s' if len(hits) != 1 else ''}", view=view)
    return [save_figure(sheet, folder / f"{stem}.png")] + written
