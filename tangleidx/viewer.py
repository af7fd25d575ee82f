"""A query and its results as one self-contained HTML page: 3-D skeletons to rotate, zoom, play
and scrub, the bones that carry the tangle marked, the result table beside them.

In: an opened :class:`~tangleidx.index.Index`, a resolved query (:class:`tangleidx.refs.Query`)
and its hits (:class:`tangleidx.search.Hit`). Out: :func:`viewer_data`, a JSON-able dict (for
each panel the clip around the match, joint positions of both characters per frame, each
bone's grade and share of the tangle per frame, a per-frame summary), and :func:`viewer_html`,
the page: that data and a small canvas viewer (written for tangleidx, no library) inline, so
the file opens anywhere with no network.

The panels compare like the contact sheet's (:func:`tangleidx.render.contact_sheet`): every
result's clip is turned and shifted, as a whole, by the placement that puts its matching frame
onto the query's frame (:func:`tangleidx.render.aligned_pairs`; scaled to the query's size when
it is in another length unit), and one camera, starting at the
query's automatic view, shows all panels; dragging in any panel turns them all. Time runs from
``seconds`` before each match to ``seconds`` after (cut at the clip's ends), all panels in step
by time from their match. docs/VIZ.md describes the page and its URL parameters (``#elev=..
&azim=..&zoom=..&t=..&drag=dx,dy``, used by the browser test).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import body, render
from .errors import InputError

AROUND_SECONDS = 1.0         # seconds of clip either side of each match


def _positions(index, query, skeleton_map) -> tuple[np.ndarray, np.ndarray, float]:
    """All frames (F, 22, 3) of A and B behind ``query`` and seconds per frame."""
    if query.clip is not None:
        c = index.clip(query.clip)
        from .animation import clip_positions
        pa, pb = clip_positions(index, c.name, np.arange(c.n_frames))
        return pa, pb, float(c.frame_time)
    from .refs import parse_ref
    from .sources import load_pair

    parsed = parse_ref(query.label, clip_names=[c.name for c in index.clips])
    file_a, file_b = (Path(p).expanduser() for p in parsed.target)
    pair = load_pair(file_a, file_b, skeleton_map)
    return pair.pos_a, pair.pos_b, float(pair.frame_time)


def _decimals(height: float) -> int:
    """Decimals that keep positions to about 1/2000 of a body height."""
    return max(0, int(math.ceil(-math.log10(max(height, 1e-12) / 2000.0))))


def _panel(label: str, pa: np.ndarray, pb: np.ndarray, frames: np.ndarray, match: int, frame_time: float,
           threshold: float, info: dict[str, Any], decimals: int) -> dict[str, Any]:
    from .descriptor import describe, tangled_segments

    table = describe(pa, pb, threshold=threshold)
    mass = table.mass
    grades, shares = [], []
    for a, b in zip(pa, pb):
        sa, sb = render.bone_shares(a, b, tangled_segments(a, b, threshold=threshold))
        grades.append(np.concatenate([render.bone_grades(sa), render.bone_grades(sb)]))
        shares.append(np.concatenate([sa, sb]))
    n_pairs = (mass > 0).sum(axis=1)
    return {
        "label": label, **info,
        "frame_time": frame_time, "frames": [int(f) for f in frames], "match": int(match),
        "a": np.round(pa, decimals).reshape(len(pa), -1).tolist(),
        "b": np.round(pb, decimals).reshape(len(pb), -1).tolist(),
        "head_radius": [render.head_of(pa[match])[1], render.head_of(pb[match])[1]],
        "grades": np.asarray(grades, dtype=int).tolist(),
        "shares": np.round(np.asarray(shares), 3).tolist(),
        "summary": [f"{int(n)} tangled path pair{'s' if n != 1 else ''}, |GLI| mass {float(m):.2f}"
                    if n else "no tangles" for n, m in zip(n_pairs, mass.sum(axis=1))],
    }


def viewer_data(index, query, hits: Sequence, seconds: float = AROUND_SECONDS, skeleton_map=None,
                view: str = "auto") -> dict[str, Any]:
    """The page's data: the query and each hit as a panel (see the module docstring).

    Positions are plot coordinates (Z up) in the query's frame, every result clip placed as a
    whole onto the query by its matching frame. ``camera`` is the query frame's ``view``.
    """
    if not (math.isfinite(seconds) and seconds >= 0):
        raise InputError(f"seconds around the match must be >= 0, got {seconds}")
    threshold = index.params.threshold
    qa_all, qb_all, q_dt = _positions(index, query, skeleton_map)
    sources = [(qa_all, qb_all, q_dt, query.frame)]
    for h in hits:
        c = index.clip(h.clip)
        from .animation import clip_positions
        k = int(round(seconds / c.frame_time))
        lo, hi = max(0, h.frame - k), min(c.n_frames - 1, h.frame + k)
        pa, pb = clip_positions(index, h.clip, np.arange(lo, hi + 1))
        sources.append((pa, pb, float(c.frame_time), h.frame - lo))
    # query: its own window; placements from each match frame onto the query frame
    k = int(round(seconds / q_dt))
    q_lo, q_hi = max(0, query.frame - k), min(len(qa_all) - 1, query.frame + k)
    sources[0] = (qa_all[q_lo:q_hi + 1], qb_all[q_lo:q_hi + 1], q_dt, query.frame - q_lo)
    matches = [(pa[m], pb[m]) for pa, pb, _, m in sources]
    placed_matches = render.aligned_pairs(matches)
    from .placement import apply_placement, fit_placement

    yup = render.Y_UP_FROM_PLOT
    query_match = np.concatenate(placed_matches[0])
    ref = query_match @ yup.T
    panels = []
    for i, ((pa, pb, dt, m), (ma, mb)) in enumerate(zip(sources, matches)):
        rot = render.up_rotation(ma, mb)
        joints = np.concatenate([pa, pb], axis=1) @ rot.T          # (F, 44, 3) plot coordinates
        if i:
            joints = joints * render.unit_scale(query_match, joints[m])   # another length unit
            y = joints @ yup.T
            placement = fit_placement(ref, y[m])
            joints = apply_placement(y, placement) @ yup
        panels.append((joints[:, :body.N_JOINTS], joints[:, body.N_JOINTS:], dt, m))
    height = render.standing_height(panels[0][0][panels[0][3]])
    decimals = _decimals(height)
    qa, qb = panels[0][0][panels[0][3]], panels[0][1][panels[0][3]]
    from .descriptor import tangled_segments
    camera = render.choose_view(qa, qb, tangled_segments(qa, qb, threshold=threshold), view, rotation=np.eye(3))
    out_panels = []
    q_info = {"rank": 0, "clip": query.clip, "frame": int(query.frame), "time": float(query.time),
              "similarity": None, "distance": None}
    frames0 = np.arange(q_lo, q_hi + 1)
    out_panels.append(_panel(f"query {query.label}", panels[0][0], panels[0][1], frames0, panels[0][3], q_dt,
                             threshold, q_info, decimals))
    for rank, (h, (pa, pb, dt, m)) in enumerate(zip(hits, panels[1:]), start=1):
        frames = np.arange(h.frame - m, h.frame - m + len(pa))
        info = {"rank": rank, "clip": h.clip, "frame": int(h.frame), "time": float(h.time),
                "similarity": float(h.similarity), "distance": float(h.distance)}
        out_panels.append(_panel(f"#{rank} {h.clip}:{h.frame}", pa, pb, frames, m, dt, threshold, info, decimals))
    allpts = np.concatenate([np.concatenate([pa.reshape(-1, 3), pb.reshape(-1, 3)]) for pa, pb, _, _ in panels])
    lo, hi = allpts.min(0), allpts.max(0)
    return {
        "format": 1,
        "title": f"query {query.label}: {len(hits)} result{'s' if len(hits) != 1 else ''}",
        "query": query.label,
        "bones": [[int(s), int(e)] for s, e in zip(body.SEGMENT_START, body.SEGMENT_END)],
        "bone_names": list(body.SEGMENT_NAMES),
        "head": [body.JOINT_INDEX["head"], body.JOINT_INDEX["head_end"]],
        "head_radius": float(render.HEAD_RADIUS),
        "grades": [{"least": g[0], "width": g[1], "alpha": g[2], "label": g[3]} for g in render.GRADES][::-1],
        "mark_share": render.MARK_SHARE,
        "colors": {"A": render.COLOR_A, "B": render.COLOR_B, "tangle": render.COLOR_TANGLE,
                   "headA": render.COLOR_HEAD["A"], "headB": render.COLOR_HEAD["B"]},
        "camera": {"elev": float(camera.elev), "azim": float(camera.azim)},
        "box": {"lo": lo.tolist(), "hi": hi.tolist()},
        "height": float(height),
        "seconds": float(seconds),
        "panels": out_panels,
    }


def viewer_html(data: dict[str, Any]) -> str:
    """The self-contained page for :func:`viewer_data` output."""
    from .viewer_page import PAGE

    # "</" would end the inline <script>; JSON allows the escaped form
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    title = data.get("title", "tangleidx")
    import html
    return PAGE.replace("__TITLE__", html.escape(title)).replace("__DATA__", payload)


def write_viewer(index, query, hits: Sequence, out: str | Path, seconds: float = AROUND_SECONDS,
                 skeleton_map=None, view: str = "auto") -> Path:
    """Write the page for ``query`` and ``hits`` to ``out`` (an .html file; the folder must exist)."""
    out = Path(out)
    if out.suffix.lower() not in (".html", ".htm"):
        raise InputError(f"the viewer is an HTML page: name it .html, not {out.suffix or 'no extension'!r}", out)
    if not out.parent.is_dir():
        raise InputError(f"cannot write the page: folder {out.parent} does not exist", out)
    text = viewer_html(viewer_data(index, query, hits, seconds=seconds, skeleton_map=skeleton_map, view=view))
    out.write_text(text, encoding="utf-8")
    return out
