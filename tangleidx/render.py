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
blue ``#0072B2``, character B bluish green ``#009E73``; the bones that carry the tangle (the
fewest holding ``MARK_SHARE`` of the |GLI| in the twist regions, :func:`bone_shares`) vermilion
``#D55E00``, graded by their share. A contact sheet places every panel onto the first
(:func:`aligned_pairs`, the motion graph's placement) and shows all with one camera. docs/VIZ.md
explains the choices.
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
COLOR_HEAD = {"A": "#cfe3f1", "B": "#cdeee3"}   # light tints of A's and B's colours
WIDTH_PLAIN = 2.0            # points: a bone that carries little or none of the tangle
WIDTH_CORE = 1.2             # points: the character-coloured line along a marked bone
# A bone is marked when it is among the heaviest bones of its character that together carry
# MARK_SHARE of the |GLI| inside the frame's twist regions; it is graded by its own share.
MARK_SHARE = 0.7
GRADES = ((0.15, 9.0, 1.0, ">= 15 %"),    # (least share, width in points, opacity, legend)
          (0.08, 6.0, 0.8, "8-15 %"),
          (0.00, 3.5, 0.55, "< 8 %"))
WIDTH_TANGLE_MAX = GRADES[0][1]
WIDTH_TANGLE_MIN = GRADES[-1][1]
HEAD_RADIUS = 0.045          # head disc radius, as a share of the character's standing height
SHADOW_ALPHA = 0.35          # opacity of the shadow of a bone that touches the ground ...
SHADOW_REACH = 0.35          # ... fading to none at this height (share of the standing height)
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
AUTO_ELEVATIONS = (10.0, 20.0, 30.0, 45.0)  # from a little above (the floor shows) to 45 (steeper
                                            # views make bodies hard to read)
AUTO_SAMPLES = 12            # points sampled along each tangled segment
AUTO_RADIUS = 0.03           # overlap radius, as a share of the scene's bounding-box diagonal
AUTO_TIE_WEIGHT = 0.01       # overlap share traded for one radian away from the front view
AUTO_HEAD_WEIGHT = 0.3       # overlap share traded for two heads in one place (see head_overlap)
MISSING_MESSAGE = ("matplotlib is not installed; drawing needs it: in a checkout pip install -e '.[viz]', "
                   "else pip install 'tangleidx[viz]'")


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

def bone_shares(position_a, position_b, tangles: Tangles | None) -> tuple[np.ndarray, np.ndarray]:
    """Each bone's share of the tangle's |GLI|, for A and for B, each (21,), summing to 1.

    The segment pairs (i of A, j of B) that lie in some twist region (the union of the frame's
    region boxes, each pair counted once however many path pairs share it) carry |g_ij|, their
    segment-pair GLI (:func:`tangleidx.gli.segment_matrix`); bone i of A carries the sum over j,
    bone j of B the sum over i, divided by the total. All zeros when the frame has no tangle.
    The same numbers for any turn or shift of the pair (the GLI is invariant under them).
    """
    from .gli import segment_matrix

    regions = _check_tangles(tangles)
    if not regions:
        return np.zeros(body.N_SEGMENTS), np.zeros(body.N_SEGMENTS)
    a, b = _one_frame(position_a, "position_a"), _one_frame(position_b, "position_b")
    inside = np.zeros((body.N_SEGMENTS, body.N_SEGMENTS), dtype=bool)
    for _, sa, sb, _ in regions:
        inside[np.ix_(sa, sb)] = True
    w = np.where(inside, np.abs(segment_matrix(a[None], b[None])[0]), 0.0)
    total = float(w.sum())
    if total <= 0:
        return np.zeros(body.N_SEGMENTS), np.zeros(body.N_SEGMENTS)
    return w.sum(axis=1) / total, w.sum(axis=0) / total


def bone_grades(share: np.ndarray, mark_share: float = MARK_SHARE) -> np.ndarray:
    """Grade of each bone (21,) from its share (normalised to sum 1 first): 0 = not marked,
    else 1 + index into ``GRADES`` reversed (3 = the heaviest grade). Marked are the fewest bones, heaviest first, whose
    shares add up to ``mark_share`` (ties broken by segment order)."""
    share = np.asarray(share, dtype=np.float64).reshape(-1)
    grades = np.zeros(len(share), dtype=np.int64)
    if share.sum() <= 0:
        return grades
    share = share / share.sum()
    order = np.argsort(-share, kind="stable")
    cum = np.cumsum(share[order])
    n = int(np.searchsorted(cum, mark_share * cum[-1] - 1e-12)) + 1     # reach the share
    chosen = order[:n]
    chosen = chosen[share[chosen] > 0]
    for g, (least, *_rest) in enumerate(GRADES):
        sel = chosen[share[chosen] >= least]
        grades[sel] = np.where(grades[sel] == 0, len(GRADES) - g, grades[sel])
    return grades


def _grade_style(grade: int) -> tuple[float, float]:
    """(width, opacity) of a bone of ``grade`` (0: plain)."""
    if grade <= 0:
        return WIDTH_PLAIN, 1.0
    _, width, alpha, _ = GRADES[len(GRADES) - grade]
    return width, alpha


@dataclass(frozen=True)
class DrawnSegment:
    """One bone as drawn: ``character`` "A" or "B", ``segment`` index into ``body.SEGMENTS``,
    its ``name``, end points ``start``/``end`` in plot coordinates, ``color`` (hex), ``width``
    (points), ``alpha`` (opacity), whether it is marked as carrying the tangle (``tangled``),
    its ``share`` of the tangle's |GLI| (:func:`bone_shares`) and its ``grade``
    (:func:`bone_grades`)."""

    character: str
    segment: int
    name: str
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    color: str
    width: float
    tangled: bool
    alpha: float = 1.0
    share: float = 0.0
    grade: int = 0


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
    heads: float = 0.0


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


def choose_view(position_a, position_b, tangles: Tangles | None = None, view: "str | ViewChoice" = "auto",
                rotation: np.ndarray | None = None) -> ViewChoice:
    """The camera for ``view`` ("front", "side", "top" or "auto") of one frame.

    ``position_a``/``position_b`` (22, 3) in file coordinates; ``rotation`` the file -> plot
    rotation (default :func:`up_rotation`). ``auto`` evaluates the front and side views and a
    grid of directions (azimuth every 15 degrees, elevation 0, 15, 30 and 45 degrees: steeper
    views make bodies hard to read), projects the marked bones of A and B (those that carry
    the tangle, :func:`bone_grades`; all bones when nothing is tangled) along each, and keeps
    the one whose projections overlap least (:func:`view_overlap`, weighted by each bone's
    share of the tangle's |GLI|, radius 3 % of the scene's diagonal), ties going to the
    direction nearest the front view (a penalty of ``AUTO_TIE_WEIGHT`` overlap per radian away
    from it). A :class:`ViewChoice` given as ``view`` is returned as it is (a shared camera).
    """
    if isinstance(view, ViewChoice):
        return view
    if view not in VIEWS:
        raise InputError(f"view {view!r} is not one of {', '.join(VIEWS)}")
    a, b = _one_frame(position_a, "position_a"), _one_frame(position_b, "position_b")
    rot = up_rotation(a, b) if rotation is None else np.asarray(rotation, dtype=np.float64)
    pa, pb = a @ rot.T, b @ rot.T
    wa, wb = bone_shares(a, b, tangles)
    wa, wb = np.where(bone_grades(wa) > 0, wa, 0.0), np.where(bone_grades(wb) > 0, wb, 0.0)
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
        d = camera_direction(elev, azim)[None]
        ov = view_overlap(seg_a, seg_b, d, radius, w_a, w_b)[0]
        return ViewChoice(view, elev, azim, float(ov), float(head_overlap(pa, pb, d)[0]))
    cands = [named["front"], named["side"]] + [(e, float(az)) for e in AUTO_ELEVATIONS for az in AUTO_AZIMUTHS]
    dirs = np.array([camera_direction(e, az) for e, az in cands])
    ov = view_overlap(seg_a, seg_b, dirs, radius, w_a, w_b)
    hd = head_overlap(pa, pb, dirs)
    front = camera_direction(*named["front"])
    away = np.arccos(np.clip(dirs @ front, -1.0, 1.0))
    k = int(np.argmin(ov + AUTO_HEAD_WEIGHT * hd + AUTO_TIE_WEIGHT * away))
    return ViewChoice("auto", float(cands[k][0]), float(cands[k][1]), float(ov[k]), float(hd[k]))


def head_of(pos: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of a character's head marker (plot or file coordinates): the middle of
    the head bone, ``HEAD_RADIUS`` of the standing height (at least covering the head bone)."""
    J = body.JOINT_INDEX
    centre = 0.5 * (pos[J["head"]] + pos[J["head_end"]])
    r = max(HEAD_RADIUS * standing_height(pos), 0.55 * float(np.linalg.norm(pos[J["head_end"]] - pos[J["head"]])))
    return centre, r


def head_overlap(pos_a: np.ndarray, pos_b: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """(K,) how much the two head discs cover each other seen along each direction: 1 - d / (r_a +
    r_b) for projected centres d apart, 0 when the discs are apart (1: concentric)."""
    (ca, ra), (cb, rb) = head_of(pos_a), head_of(pos_b)
    basis = _screen_basis(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
    d = np.linalg.norm(np.einsum("kcj,j->kc", basis, ca - cb), axis=1)
    return np.clip(1.0 - d / (ra + rb), 0.0, 1.0)


# ----------------------------------------------------------------------------------- drawing

def scene_limits(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of a box around ``points`` (N, 3), plot coordinates: every side at least a
    quarter of the longest, 8 % margin. Pass it to :func:`draw_pair` to give panels one scale."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = pts.min(0), pts.max(0)
    centre = 0.5 * (lo + hi)
    span = np.maximum(hi - lo, 0.25 * float(max(hi - lo)) + 1e-9) * 1.08
    return centre - span / 2, centre + span / 2


def _set_limits(ax, lo: np.ndarray, hi: np.ndarray) -> None:
    """Equal scale on the three axes, the box shaped like the scene (so little is empty)."""
    span = hi - lo
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(span / span.max()), zoom=1.1)


def _nice_step(length: float) -> float:
    """1, 2 or 5 times a power of ten, near ``length``."""
    if not length > 0:
        return 1.0
    e = math.floor(math.log10(length))
    m = length / 10 ** e
    return (1.0 if m < 1.5 else 2.0 if m < 3.5 else 5.0 if m < 7.5 else 10.0) * 10 ** e


def standing_height(pos: np.ndarray) -> float:
    """A character's size from its bone lengths (head end to left foot end along the body):
    the same in every pose, so head markers and grids keep their size while a body bends."""
    path = body.PATH_NAMES.index("head-l_foot")
    segs = body.PATH_SEGMENT[path, :body.PATH_LENGTH[path]]
    return float(np.linalg.norm(pos[body.SEGMENT_END[segs]] - pos[body.SEGMENT_START[segs]], axis=1).sum())


def _floor_rect(pa: np.ndarray, pb: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """(x0, y0, x1, y1, z, grid step) of the floor: under both characters' footprint with a
    margin of an eighth of a body, at their lowest joint."""
    both = np.concatenate([pa, pb])
    size = max(standing_height(pa), standing_height(pb))
    pad = 0.08 * size
    (x0, y0), (x1, y1) = both[:, :2].min(0) - pad, both[:, :2].max(0) + pad
    return float(x0), float(y0), float(x1), float(y1), float(both[:, 2].min()), _nice_step(size / 4)


def scene_points(position_a: np.ndarray, position_b: np.ndarray) -> np.ndarray:
    """What a picture of the pair (plot coordinates) must hold: both bodies and the floor's corners."""
    x0, y0, x1, y1, z0, _ = _floor_rect(position_a, position_b)
    floor = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0]])
    return np.concatenate([position_a, position_b, floor])


def _ground(ax, pa: np.ndarray, pb: np.ndarray, zorder: float) -> float:
    """A faint floor with a grid under both characters at their lowest joint, and the bones'
    shadows on it (straight down): where a body touches the ground, and where the two stand."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    x0, y0, x1, y1, z0, step = _floor_rect(pa, pb)
    quad = [[(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0)]]
    ax.add_collection3d(Poly3DCollection(quad, facecolor="0.93", edgecolor="0.85", linewidths=0.5,
                                         zorder=zorder))
    xs = np.arange(math.ceil(x0 / step), math.floor(x1 / step) + 1) * step
    ys = np.arange(math.ceil(y0 / step), math.floor(y1 / step) + 1) * step
    grid = [[(x, y0, z0), (x, y1, z0)] for x in xs] + [[(x0, y, z0), (x1, y, z0)] for y in ys]
    if grid:
        ax.add_collection3d(Line3DCollection(grid, colors="0.82", linewidths=0.6, zorder=zorder + 0.01))
    # contact shadow: each bone straight down onto the floor, darker the nearer the floor it is
    # (a foot on the ground casts a dark patch, a raised arm almost none)
    bones = np.concatenate([np.stack([p[body.SEGMENT_START], p[body.SEGMENT_END]], axis=1) for p in (pa, pb)])
    size = max(standing_height(pa), standing_height(pb))
    height = (bones[..., 2].min(axis=1) - z0) / size
    alpha = SHADOW_ALPHA * np.clip(1.0 - height / SHADOW_REACH, 0.0, 1.0)
    keep = alpha > 0.005
    shadow = bones[keep].copy()
    shadow[..., 2] = z0
    if len(shadow):
        colours = np.zeros((len(shadow), 4))
        colours[:, 3] = alpha[keep]
        ax.add_collection3d(Line3DCollection(shadow, colors=colours, linewidths=6.0, capstyle="round",
                                             zorder=zorder + 0.02))
    return z0


def _head_disc(ax, pos: np.ndarray, basis: np.ndarray, face: str, edge: str, width: float, zorder: float):
    """The head as a disc facing the camera (a sphere's outline) round the head bone's middle."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    centre, r = head_of(pos)
    t = np.linspace(0.0, 2.0 * np.pi, 33)[:-1]
    ring = centre + r * (np.cos(t)[:, None] * basis[0] + np.sin(t)[:, None] * basis[1])
    disc = Poly3DCollection([ring], facecolor=face, edgecolor=edge, linewidths=width, alpha=0.9,
                            zorder=zorder)
    ax.add_collection3d(disc)
    return disc, centre, r


def _overlap_area(a, b) -> float:
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return max(w, 0.0) * max(h, 0.0)


def _place_labels(ax, heads: dict, basis: np.ndarray, avoid: Sequence) -> dict:
    """The ``A`` and ``B`` labels next to the heads, in figure space, kept clear of each other,
    of the boxes in ``avoid`` (titles, legend; display pixels) and of the figure's edge.

    Each label tries, in order: above its head, above-outward, outward, higher outward, below,
    inward; the first place that overlaps nothing is kept, else the one that overlaps least.
    The label of the head further left goes out to the left, the other to the right.
    """
    from matplotlib import patheffects
    from mpl_toolkits.mplot3d import proj3d

    fig = ax.figure
    renderer = fig.canvas.get_renderer()
    ax.apply_aspect()
    M = ax.get_proj()

    def to_screen(p):
        x, y, _ = proj3d.proj_transform(*p, M)
        return np.asarray(ax.transData.transform((x, y)))

    screen = {}
    for c, (_, centre, r) in heads.items():
        mid = to_screen(centre)
        screen[c] = (mid, float(np.linalg.norm(to_screen(centre + r * basis[1]) - mid)))
    order = sorted(screen, key=lambda c: screen[c][0][0])
    out = {c: (-1.0 if i == 0 and len(order) > 1 else 1.0) for i, c in enumerate(order)}
    placed = [b for b in avoid if b is not None]
    from matplotlib.transforms import Bbox
    for (mid, rp) in screen.values():          # neither label covers a head
        placed.append(Bbox.from_extents(mid[0] - rp, mid[1] - rp, mid[0] + rp, mid[1] + rp))
    fw, fh = fig.bbox.width, fig.bbox.height
    inv = fig.transFigure.inverted()
    labels = {}
    for c in order:
        (px, py), rp = screen[c]
        s = out[c]
        side, back = ("left", "right") if s > 0 else ("right", "left")
        cands = [(0.0, rp + 4, "center", "bottom"), (s * (rp + 2), rp + 2, side, "bottom"),
                 (s * (rp + 5), 0.0, side, "center"), (s * (rp + 5), rp + 18, side, "bottom"),
                 (0.0, -(rp + 4), "center", "top"), (-s * (rp + 5), 0.0, back, "center"),
                 (0.0, rp + 22, "center", "bottom"), (s * (rp + 24), 0.0, side, "center"),
                 (-s * (rp + 24), 0.0, back, "center"), (0.0, -(rp + 22), "center", "top")]
        text = fig.text(0, 0, c, color=COLOR_A if c == "A" else COLOR_B, fontsize=12,
                        fontweight="bold", zorder=5,
                        path_effects=[patheffects.withStroke(linewidth=3, foreground="white")])
        best = None
        for dx, dy, ha, va in cands:
            text.set_position(inv.transform((px + dx, py + dy)))
            text.set_ha(ha)
            text.set_va(va)
            box = text.get_window_extent(renderer)
            cost = sum(_overlap_area(box, b) for b in placed)
            cost += max(0.0, -box.x0) + max(0.0, box.x1 - fw) + max(0.0, -box.y0) + max(0.0, box.y1 - fh)
            if best is None or cost < best[0]:
                best = (cost, dx, dy, ha, va, box)
            if cost == 0:
                break
        _, dx, dy, ha, va, box = best
        text.set_position(inv.transform((px + dx, py + dy)))
        text.set_ha(ha)
        text.set_va(va)
        placed.append(box.padded(3))
        labels[c] = text
    return labels


def _legend(ax, drawn: Sequence[DrawnSegment]):
    """A, B, and the grades of the marked bones present (share of the tangle's |GLI|)."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=COLOR_A, lw=WIDTH_PLAIN * 1.5, label="A"),
               Line2D([], [], color=COLOR_B, lw=WIDTH_PLAIN * 1.5, label="B")]
    present = {d.grade for d in drawn if d.grade}
    for g, (_, width, alpha, text) in enumerate(GRADES):
        if len(GRADES) - g in present:
            handles.append(Line2D([], [], color=COLOR_TANGLE, lw=width, alpha=alpha, label=text))
    title = f"bones with {MARK_SHARE:.0%} of the\ntangle's |GLI|, by share" if present else None
    # anchored at the top left of the panel's rectangle (not of the 3-D box, which the box
    # aspect shrinks towards the middle): the corner bodies leave free
    x0, y0, _, h = getattr(ax, "tangleidx_rect", (0.0, 0.0, 1.0, 1.0))
    fig = ax.figure
    leg = fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(x0 + 4.0 / fig.bbox.width, y0 + h),
                     fontsize=7, frameon=False, title=title, title_fontsize=7, alignment="left")
    return leg


def draw_pair(ax, position_a, position_b, tangles: Tangles | None = None, view: "str | ViewChoice" = "auto",
              legend: bool = True, label_heads: bool = True, rotation: np.ndarray | None = None,
              limits: tuple[np.ndarray, np.ndarray] | None = None, avoid: Sequence = ()) -> list[DrawnSegment]:
    """Draw both skeletons of one frame on a 3-D matplotlib axes; return what was drawn.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.Axes3D
        An empty 3-D axes (:func:`_add_3d`: depth order is set here, bone by bone).
    position_a, position_b : (22, 3)
        Canonical joint positions of A and B (file coordinates, any unit).
    tangles : list of (path_pair, segments_a, segments_b, gli), optional
        The frame's twist regions (:func:`tangleidx.descriptor.tangled_segments`). The bones
        that carry the tangle (:func:`bone_grades` of :func:`bone_shares`: the fewest that hold
        ``MARK_SHARE`` of the |GLI| inside the regions) are drawn in ``COLOR_TANGLE``, their
        width and opacity graded by their share (``GRADES``), with a thin line of the
        character's colour along the middle so it stays clear whose bone it is; the others in
        the character's colour, ``WIDTH_PLAIN`` wide.
    view : "front", "side", "top", "auto" (see :func:`choose_view`) or a :class:`ViewChoice`
        (one camera for several panels).
    rotation : (3, 3), optional
        File -> plot rotation (default :func:`up_rotation` of this frame).
    limits : (lo, hi), optional
        The plot box (:func:`scene_limits`); default: around this frame.
    avoid : bounding boxes (display pixels) the A/B labels must not cover (a title).

    Each head is a disc facing the camera; a floor with a grid lies under the lowest joint,
    with the bones' shadows on it. The labels ``A`` and ``B`` stand next to the heads in
    figure space (:func:`_place_labels`), clear of each other, of ``avoid`` and of the legend.

    Returns
    -------
    list of DrawnSegment
        42 entries (21 segments of A, then 21 of B). ``ax.tangleidx_artists`` pairs each with
        its Line3D artists ``(segment, line, core_line_or_None)``; ``ax.tangleidx_view`` is the
        camera (a :class:`ViewChoice`), ``ax.tangleidx_labels`` the label Text artists by
        character, ``ax.tangleidx_heads`` the head discs ``(artist, centre, radius)``.
    """
    from mpl_toolkits.mplot3d.art3d import Line3D

    a, b = _one_frame(position_a, "position_a"), _one_frame(position_b, "position_b")
    tangles = _check_tangles(tangles)
    rot = up_rotation(a, b) if rotation is None else np.asarray(rotation, dtype=np.float64)
    choice = choose_view(a, b, tangles, view, rotation=rot)
    pa, pb = a @ rot.T, b @ rot.T
    lo, hi = scene_limits(scene_points(pa, pb)) if limits is None else (np.asarray(limits[0]), np.asarray(limits[1]))
    shares = bone_shares(a, b, tangles)
    cam = camera_direction(choice.elev, choice.azim)
    basis = _screen_basis(cam[None])[0]
    _ground(ax, pa, pb, zorder=0.5)
    # depth order by hand (computed_zorder is off): far bones first, every bone above the floor
    mids = {c: 0.5 * (p[body.SEGMENT_START] + p[body.SEGMENT_END]) @ cam for c, p in (("A", pa), ("B", pb))}
    depths = np.concatenate([mids["A"], mids["B"]])
    rank = np.empty(len(depths))
    rank[np.argsort(depths, kind="stable")] = np.arange(len(depths))
    zorder = {("A", s): 2.0 + 0.01 * rank[s] for s in range(body.N_SEGMENTS)}
    zorder.update({("B", s): 2.0 + 0.01 * rank[body.N_SEGMENTS + s] for s in range(body.N_SEGMENTS)})
    drawn: list[DrawnSegment] = []
    artists = []
    heads = {}
    head_seg = body.SEGMENT_NAMES.index("head")
    for char, pos, share, base in (("A", pa, shares[0], COLOR_A), ("B", pb, shares[1], COLOR_B)):
        grades = bone_grades(share)
        for s in range(body.N_SEGMENTS):
            p0, p1 = pos[body.SEGMENT_START[s]], pos[body.SEGMENT_END[s]]
            grade = int(grades[s])
            width, alpha = _grade_style(grade)
            seg = DrawnSegment(char, s, body.SEGMENT_NAMES[s], tuple(map(float, p0)), tuple(map(float, p1)),
                               COLOR_TANGLE if grade else base, width, grade > 0, alpha, float(share[s]), grade)
            xyz = ([p0[0], p1[0]], [p0[1], p1[1]], [p0[2], p1[2]])
            z = zorder[(char, s)]
            # Line3D added directly: ax.plot would re-fit the limits 42+ times (most of a frame's time)
            line = ax.add_line(Line3D(*xyz, color=seg.color, linewidth=seg.width, alpha=seg.alpha,
                                      solid_capstyle="round", zorder=z))
            core = None
            if grade:
                core = ax.add_line(Line3D(*xyz, color=base, linewidth=WIDTH_CORE, solid_capstyle="round",
                                          zorder=z + 0.001))
            drawn.append(seg)
            artists.append((seg, line, core))
        hw, _ = _grade_style(int(grades[head_seg]))
        heads[char] = _head_disc(ax, pos, basis, COLOR_HEAD[char], COLOR_TANGLE if grades[head_seg] else base,
                                 max(1.5, 0.6 * hw), zorder[(char, head_seg)] + 0.005)
    _set_limits(ax, lo, hi)
    ax.set_proj_type("ortho")
    ax.view_init(elev=choice.elev, azim=choice.azim)
    ax.set_axis_off()
    boxes = list(avoid)
    if legend:
        leg = _legend(ax, drawn)
        ax.tangleidx_legend = leg
        boxes.append(leg.get_window_extent(ax.figure.canvas.get_renderer()))
    labels = _place_labels(ax, heads, basis, boxes) if label_heads else {}
    ax.tangleidx_view = choice
    ax.tangleidx_artists = artists
    ax.tangleidx_labels = labels
    ax.tangleidx_heads = heads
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
    ax = fig.add_axes(rect, projection="3d", computed_zorder=False)
    ax.tangleidx_rect = tuple(rect)
    return ax


def _fit_width(text, width: float, smallest: float = 7.0) -> None:
    """Shrink a one-line Text to ``width`` pixels: smaller type down to ``smallest`` points, then
    an ellipsis in the middle (long file-pair REFs keep both ends readable)."""
    renderer = text.figure.canvas.get_renderer()
    while text.get_window_extent(renderer).width > width and text.get_fontsize() > smallest:
        text.set_fontsize(max(smallest, text.get_fontsize() - 1))
    full = text.get_text()
    keep = len(full)
    while text.get_window_extent(renderer).width > width and keep > 8:
        keep -= max(1, keep // 10)
        text.set_text(full[:keep // 2] + "..." + full[len(full) - keep // 2:])


def posture_figure(position_a, position_b, table: TangleTable | None = None, tangles: Tangles | None = None,
                   title: str = "", view: "str | ViewChoice" = "auto",
                   size: tuple[int, int] = DEFAULT_POSTURE_SIZE, rotation: np.ndarray | None = None,
                   limits: tuple[np.ndarray, np.ndarray] | None = None, max_lines: int = CAPTION_LINES):
    """A figure of one frame: both skeletons in 3-D with the bones that carry the tangle
    marked, a title, and the frame's TangleLists (``table``, 1 frame) as a caption below.

    ``rotation`` and ``limits`` as for :func:`draw_pair` (frames of an animation share them);
    ``max_lines`` path pairs are listed in the caption.

    Returns ``(figure, drawn)`` with ``drawn`` the :func:`draw_pair` list; ``figure.tangleidx_title``
    is the title's Text (None without a title) and ``figure.tangleidx_axes`` the 3-D axes.
    """
    if table is not None and table.n_frames != 1:
        raise InputError(f"table must hold the one frame drawn, got {table.n_frames} frames")
    fig = _figure(size)
    lines = caption_lines(table, 0, max_lines=max_lines) if table is not None else []
    w, h = _check_size(size)
    line_px = 13.0
    cap = min(0.45, (len(lines) * line_px + 16) / h) if lines else 0.0
    top = 1.0 - (40.0 / h if title else 8.0 / h)
    ax = _add_3d(fig, [0.0, cap, 1.0, max(top - cap, 0.2)])
    title_text = fig.text(0.5, 1.0 - 10.0 / h, title, ha="center", va="top", fontsize=12) if title else None
    if title_text is not None:
        _fit_width(title_text, w - 16)
    avoid = [title_text.get_window_extent(fig.canvas.get_renderer()).padded(2)] if title_text else []
    drawn = draw_pair(ax, position_a, position_b, tangles, view=view, avoid=avoid, rotation=rotation,
                      limits=limits)
    choice = ax.tangleidx_view
    fig.text(0.99, cap + 4.0 / h, f"view {choice.name}: elev {choice.elev:.0f}, azim {choice.azim:.0f}",
             ha="right", va="bottom", fontsize=7, color="0.4")
    if lines:
        fig.text(0.02, cap - 6.0 / h, "\n".join(lines), ha="left", va="top", fontsize=8,
                 family="monospace", linespacing=1.25)
    fig.tangleidx_title = title_text
    fig.tangleidx_axes = ax
    return fig, drawn


# plot coordinates (Z up) -> the Y-up frame tangleidx.placement works in (a proper rotation)
Y_UP_FROM_PLOT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def aligned_pairs(pairs: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every pair turned about the vertical and shifted onto the first, in the first's plot
    coordinates (Z up).

    ``pairs``: (position_a, position_b) of each frame, (22, 3) file coordinates (each pair
    may have its own up axis). Each is brought to plot coordinates with its own
    :func:`up_rotation`, then placed onto the first pair by the heading and horizontal
    least-squares fit of both characters' pelvis and hips that the motion graph uses
    (:func:`tangleidx.placement.fit_placement`); heights are kept. A pair in another length
    unit is first scaled to the first pair's size (:func:`unit_scale`). Draw the result with
    ``rotation=np.eye(3)``.
    """
    plot = []
    for a, b in pairs:
        a, b = _one_frame(a, "position_a"), _one_frame(b, "position_b")
        rot = up_rotation(a, b)
        plot.append(np.concatenate([a, b]) @ rot.T)
    if not plot:
        return []
    from .placement import apply_placement, fit_placement

    ref = plot[0] @ Y_UP_FROM_PLOT.T
    out = []
    for k, joints in enumerate(plot):
        if k:
            y = (joints * unit_scale(plot[0], joints)) @ Y_UP_FROM_PLOT.T
            joints = apply_placement(y, fit_placement(ref, y)) @ Y_UP_FROM_PLOT
        out.append((joints[:body.N_JOINTS], joints[body.N_JOINTS:]))
    return out


UNIT_RATIO = 2.0       # body sizes further apart than this are another length unit, not another person


def unit_scale(joints_ref: np.ndarray, joints: np.ndarray) -> float:
    """Factor that brings ``joints`` (44, 3: A's then B's) to the length unit of ``joints_ref``:
    1 when the two pairs' mean standing heights are within ``UNIT_RATIO`` of each other (people
    differ in size; that stays visible), else the ratio of those heights (an index may mix
    captures in centimetres and metres; the tangle does not depend on the unit)."""
    def size(j):
        return 0.5 * (standing_height(j[:body.N_JOINTS]) + standing_height(j[body.N_JOINTS:]))

    ratio = size(joints_ref) / max(size(joints), 1e-12)
    return float(ratio) if not 1.0 / UNIT_RATIO <= ratio <= UNIT_RATIO else 1.0


@dataclass(frozen=True)
class Panel:
    """One contact-sheet panel: a frame's positions (22, 3) each, its twist regions, a title."""

    position_a: np.ndarray
    position_b: np.ndarray
    title: str
    tangles: Tangles = field(default_factory=list)
    subtitle: str = ""


def contact_sheet(panels: Sequence[Panel], title: str = "", columns: int | None = None,
                  panel_size: tuple[int, int] = PANEL_SIZE, view: "str | ViewChoice" = "auto",
                  shared: bool = True, align: bool = True):
    """Panels in a grid (``columns`` per row; default: rows of at most 4, as evenly filled as
    possible), each drawn like a posture figure without caption, ``panel_size`` pixels each.

    With ``shared`` (the default) every panel is turned and shifted onto the first
    (:func:`aligned_pairs`) and all are seen by one camera, the first panel's ``view``, in
    one box at one scale, so that they compare at a glance; otherwise each panel chooses its
    own. With ``shared`` but not ``align`` (frames of one clip: a strip in time) the panels
    keep their places in the first panel's plot coordinates and share its camera and one box.
    Returns ``(figure, [drawn list per panel])``; ``figure.tangleidx_axes`` lists the panels' axes.
    """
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
    renderer = fig.canvas.get_renderer()
    if title:
        fig.text(0.5, 1.0 - 10.0 / H, title, ha="center", va="top", fontsize=12)
    if shared:
        if align:
            placed = aligned_pairs([(p.position_a, p.position_b) for p in panels])
        else:
            first = up_rotation(_one_frame(panels[0].position_a, "position_a"),
                                _one_frame(panels[0].position_b, "position_b"))
            placed = [(_one_frame(p.position_a, "position_a") @ first.T,
                       _one_frame(p.position_b, "position_b") @ first.T) for p in panels]
        rotation = np.eye(3)
        camera = choose_view(*placed[0], panels[0].tangles, view, rotation=rotation)
        limits = scene_limits(np.concatenate([scene_points(*pair) for pair in placed]))
    else:
        placed = [(p.position_a, p.position_b) for p in panels]
        rotation, camera, limits = None, view, None
    out, axes = [], []
    for i, (p, (pa, pb)) in enumerate(zip(panels, placed)):
        r, c = divmod(i, cols)
        x0, y_top = c * pw / W, 1.0 - (head + r * ph) / H
        text_h = 44.0 / H
        texts = [fig.text(x0 + 0.5 * pw / W, y_top - 6.0 / H, p.title, ha="center", va="top", fontsize=10,
                          fontweight="bold" if i == 0 else "normal")]
        if p.subtitle:
            texts.append(fig.text(x0 + 0.5 * pw / W, y_top - 24.0 / H, p.subtitle, ha="center", va="top",
                                  fontsize=8, color="0.3"))
        for t in texts:
            _fit_width(t, pw - 8)          # long file-pair REFs stay inside their panel
        ax = _add_3d(fig, [x0, y_top - ph / H, pw / W, ph / H - text_h])
        out.append(draw_pair(ax, pa, pb, p.tangles, view=camera, legend=(i == 0), label_heads=True,
                             rotation=rotation, limits=limits,
                             avoid=[t.get_window_extent(renderer).padded(2) for t in texts]))
        axes.append(ax)
    fig.tangleidx_axes = axes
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
                         view: str = "auto", animate: bool = False) -> list[Path]:
    """Pictures of a query and its results in ``folder`` (created if missing, not its parents).

    Writes the contact sheet ``query-<ref>.png`` (the query, then each hit: clip, frame,
    similarity; every result turned and shifted onto the query and all seen by the query's
    camera, :func:`contact_sheet`) and one posture picture per hit, ``query-<ref>-<rank>.png``
    (rank 01, 02, ...; placed and seen the same way); with ``animate`` also ``query-<ref>-<rank>.gif``, the result's clip
    within ``tangleidx.animation.ANIMATE_AROUND`` seconds of the match.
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
    for rank, h in enumerate(hits, start=1):
        ha, hb = source.clip_frame(h.clip, h.frame)
        panels.append(Panel(ha, hb, f"#{rank} {h.clip}:{h.frame}", _tangles(ha, hb, threshold),
                            subtitle=f"clip {h.clip}, frame {h.frame}, similarity {h.similarity:.3f}"))
    # each result's own picture too: placed onto the query and seen by the query's camera
    placed = aligned_pairs([(p.position_a, p.position_b) for p in panels])
    camera = choose_view(*placed[0], panels[0].tangles, view, rotation=np.eye(3))
    written = []
    width = max(2, len(str(len(hits))))
    for rank, (h, p, (ha, hb)) in enumerate(zip(hits, panels[1:], placed[1:]), start=1):
        fig, _ = posture_figure(ha, hb, index.table.take([h.row]), p.tangles, view=camera, rotation=np.eye(3),
                                title=f"#{rank} for {query.label}: {h.clip}:{h.frame} ({h.time:.3f} s), "
                                      f"similarity {h.similarity:.3f}")
        written.append(save_figure(fig, folder / f"{stem}-{rank:0{width}d}.png"))
        if animate:
            from . import animation
            written.append(animation.animate_span(index, animation.span_around(index, h.clip, h.frame,
                                                                            animation.ANIMATE_AROUND),
                                                  folder / f"{stem}-{rank:0{width}d}.gif", view=view,
                                                  size=animation.ANIMATE_SIZE).path)
    sheet, _ = contact_sheet(panels, title=f"query {query.label}: {len(hits)} result"
                                           f"{'s' if len(hits) != 1 else ''}", view=view)
    return [save_figure(sheet, folder / f"{stem}.png")] + written
