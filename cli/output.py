"""Rendering of command results as text: aligned tables, JSON lines, TSV.

In: plain Python values (hits, clip rows, frame elements). Out: strings for stdout. No I/O here.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence

HIT_FIELDS = ("query", "rank", "clip", "frame", "time", "similarity", "distance")
TIME_DECIMALS = 9      # without a frame time: 1 ns hides the float noise (0.9999999989999999)


def round_time(seconds: float, frame_time: float | None = None) -> float:
    """A frame's time (frame * frame_time) rounded to the frame time's precision: a thousandth
    of a frame (5 decimals at 30 fps, 6 at 120 fps), so the noise of a frame time written with
    few digits (60 * 0.0333333333 = 1.999999998) does not show, and frames stay apart."""
    if frame_time is None or not frame_time > 0:
        return round(seconds, TIME_DECIMALS)
    return round(seconds, max(0, math.ceil(-math.log10(frame_time))) + 3)


def _json_number(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def hit_record(label: str, rank: int, hit, frame_time: float | None = None) -> dict:
    """One search hit as a JSON-ready dict with the fields ``HIT_FIELDS`` (plus ``row``);
    ``frame_time``: its clip's, to round the time (:func:`round_time`)."""
    return {
        "query": label,
        "rank": rank,
        "clip": hit.clip,
        "frame": int(hit.frame),
        "time": _json_number(round_time(hit.time, frame_time)),
        "similarity": _json_number(hit.similarity),
        "distance": _json_number(hit.distance),
        "row": int(hit.row),
    }


def json_line(record: dict) -> str:
    return json.dumps(record, ensure_ascii=False, separators=(", ", ": "))


def tsv_escape(value) -> str:
    return str(value).replace("\\", "\\\\").replace("\t", "\\t").replace("\n", "\\n")


def tsv_header() -> str:
    return "\t".join(HIT_FIELDS)


def tsv_row(record: dict) -> str:
    cells = []
    for f in HIT_FIELDS:
        v = record[f]
        if isinstance(v, float):
            v = repr(v)
        cells.append(tsv_escape(v))
    return "\t".join(cells)


def aligned(headers: Sequence[str], rows: Iterable[Sequence], right: Sequence[bool] | None = None,
            indent: str = "") -> str:
    """A plain-text table: a header line, a rule, the rows; numeric columns right-aligned."""
    rows = [[str(c) for c in r] for r in rows]
    headers = [str(h) for h in headers]
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(headers)]
    right = right or [False] * len(headers)

    def line(cells):
        parts = [c.rjust(w) if r else c.ljust(w) for c, w, r in zip(cells, widths, right)]
        return (indent + "  ".join(parts)).rstrip()

    out = [line(headers), indent + "  ".join("-" * w for w in widths)]
    out += [line(r) for r in rows]
    return "\n".join(out)


def hits_table(label: str, records: list[dict]) -> str:
    """Human table of one query's hits."""
    rows = [(r["rank"], r["clip"], r["frame"], f"{r['time']:.3f}", f"{r['similarity']:.4f}",
             f"{r['distance']:.4f}") for r in records]
    title = f"query {label}: {len(records)} result{'s' if len(records) != 1 else ''}"
    return title + "\n" + aligned(("rank", "clip", "frame", "time_s", "similarity", "distance"), rows,
                                  right=(True, False, True, True, True, True))


def plural(n: int, word: str, many: str | None = None) -> str:
    """``1 clip``, ``2 clips`` (``many``: the plural when it is not ``word + 's'``)."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


def untangled_note(labels: Sequence[str]) -> str:
    """The one note for the REFs whose frame has no tangles (first few named)."""
    if len(labels) == 1:
        return (f"{labels[0]}: the frame has no tangles, so every untangled frame matches it at "
                "similarity 1 (in index order)")
    shown = ", ".join(labels[:3]) + (f" and {len(labels) - 3} more" if len(labels) > 3 else "")
    return (f"{len(labels)} REFs have no tangles ({shown}): every untangled frame matches them at "
            "similarity 1 (in index order)")


SEGMENT_FIELDS = ("query", "rank", "clip", "start", "end", "start_time", "end_time", "score", "length",
                  "frame", "time", "similarity", "distance")


def segment_record(label: str, rank: int, seg) -> dict:
    """One segment result as a JSON-ready dict: ``SEGMENT_FIELDS`` (the frame fields are its
    first frame's: ``frame`` = start, ``time`` = start_time, ``similarity`` = score) plus rows."""
    start_time = _json_number(round(seg.start_time, TIME_DECIMALS))
    return {
        "query": label, "rank": rank, "clip": seg.clip, "start": int(seg.start), "end": int(seg.end),
        "start_time": start_time, "end_time": _json_number(round(seg.end_time, TIME_DECIMALS)),
        "score": _json_number(seg.score), "length": int(seg.length), "frame": int(seg.start), "time": start_time,
        "similarity": _json_number(seg.score), "distance": _json_number(seg.distance),
        "start_row": int(seg.start_row), "end_row": int(seg.end_row),
    }


def segment_tsv_header() -> str:
    return "\t".join(SEGMENT_FIELDS)


def segment_tsv_row(record: dict) -> str:
    return "\t".join(tsv_escape(repr(record[f]) if isinstance(record[f], float) else record[f])
                     for f in SEGMENT_FIELDS)


def segments_table(label: str, records: list[dict]) -> str:
    """Human table of one span query's segments."""
    rows = [(r["rank"], r["clip"], r["start"], r["end"], f"{r['start_time']:.3f}", f"{r['end_time']:.3f}",
             f"{r['score']:.4f}", r["length"]) for r in records]
    title = f"query {label}: {len(records)} segment{'s' if len(records) != 1 else ''}"
    return title + "\n" + aligned(("rank", "clip", "start", "end", "start_s", "end_s", "score", "length"), rows,
                                  right=(True, False, True, True, True, True, True, True))


# ------------------------------------------------------------------------------------ build

def build_summary(report) -> str:
    """One line saying what a build did (tangleidx.build.BuildReport)."""
    parts = [f"{report.indexed} indexed"]
    for name in ("resumed", "reused", "kept", "skipped", "dropped"):
        n = getattr(report, name)
        if n:
            parts.append(f"{n} {name}")
    state = "written" if report.written else "unchanged"
    return (f"{report.index_path}: {plural(report.clips, 'clip')}, {plural(report.frames, 'frame')} "
            f"({', '.join(parts)}; {plural(report.frames_indexed, 'frame')} described in {report.seconds:.1f} s); "
            f"index {state}")


# ------------------------------------------------------------------------------------ show

def frame_title(q) -> str:
    """First line of `show`: where the frame comes from."""
    where = f"clip {q.clip}" if q.clip is not None else "files " + q.label.rsplit(":", 1)[0].rsplit("@", 1)[0]
    row = f", row {q.row}" if q.row is not None else ""
    return f"{q.label}: {where}, frame {q.frame} ({q.time:.3f} s{row})"


def frame_record(q) -> dict:
    """The frame's TangleLists as a JSON-ready dict, grouped by path pair (by name)."""
    from tangleidx import body

    t = q.table
    elements = t.frame_elements(0)
    groups: dict[str, list] = {}
    for pp, kind, gli, twist in elements:
        groups.setdefault(pp, []).append({"type": kind, "gli": gli, "twist": twist})
    mass = t.mass[0]
    path_pairs = []
    for name, items in groups.items():
        a, b = name.split("/")
        path_pairs.append({"path_pair": name, "path_a": a, "path_b": b,
                           "mass": float(mass[body.PATH_PAIR_NAMES.index(name)]), "elements": items})
    return {"query": q.label, "clip": q.clip, "frame": q.frame, "time": round_time(q.time, q.frame_time), "row": q.row,
            "tangled": bool(elements), "mass": float(mass.sum()), "path_pairs": path_pairs}


# ------------------------------------------------------------------------------------ info

def index_summary_text(s: dict) -> str:
    """The human form of :meth:`tangleidx.index.Index.summary`."""
    p = s["params"]
    lines = [
        f"index           {s['index']}",
        f"format version  {s['format_version']} (written by {s['written_by']})",
        f"clips           {s['n_clips']}",
        f"indexed frames  {s['indexed_frames']}",
        f"tangled frames  {s['tangled_frames']} ({100 * s['tangled_share']:.1f}%)",
        f"elements        {s['elements']}",
        f"threshold       {p['threshold']:g}",
        f"stride          {p['stride']}",
        f"skeleton map    {p['skeleton_map'] or '(auto-detected)'}",
        "",
    ]
    rows = [(c["name"], c["frames"], c["indexed_frames"], f"{100 * c['tangled_frames'] / max(c['indexed_frames'], 1):.1f}%",
             f"{1 / c['frame_time']:.4g}" if c["frame_time"] > 0 else "?", f"{c['duration']:.2f}", c["length_unit"])
            for c in s["clips"]]
    lines.append(aligned(("clip", "frames", "indexed", "tangled", "fps", "seconds", "unit"), rows,
                         right=(False, True, True, True, True, True, False)))
    return "\n".join(lines)


def archive_summary(summaries: list[dict]) -> dict:
    """`info` of several indexes: their summaries (``Index.summary``) and the totals."""
    frames = sum(s["indexed_frames"] for s in summaries)
    tangled = sum(s["tangled_frames"] for s in summaries)
    return {"indexes": summaries, "n_indexes": len(summaries), "n_clips": sum(s["n_clips"] for s in summaries),
            "indexed_frames": frames, "tangled_frames": tangled,
            "tangled_share": tangled / frames if frames else 0.0,
            "elements": sum(s["elements"] for s in summaries)}


def archive_summary_text(s: dict) -> str:
    return (f"total           {s['n_indexes']} indexes, {s['n_clips']} clips, {s['indexed_frames']} indexed "
            f"frames, {s['tangled_frames']} tangled ({100 * s['tangled_share']:.1f}%), {s['elements']} elements")
