"""Retrieval quality of an index against frame labels: precision@k, AP@k, confusions.

In: an opened :class:`~tangleidx.index.Index` and a label file (CSV lines ``clip,label`` or
``clip,start,end,label``, file frames, both ends included). Out: an :class:`Evaluation`
record (per method: per label and overall precision@k and mean AP@k, the most frequent
confusions), made by :func:`evaluate` from the exact top k of each method (``topology``: the
search with the graded similarity; ``paper``: with the paper's measure; ``joints``:
:mod:`tangleidx.posedistance`) for every ``every``-th labelled frame of each clip,
its own clip excluded. The measures defined: docs/RETRIEVAL.md ("The measures").
"""

from __future__ import annotations

import csv
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .errors import InputError
from .index import Index

__all__ = ["METHODS", "UNLABELLED", "Labels", "LabelScore", "Confusion", "MethodScore", "Evaluation",
           "read_labels", "labels_from_rows", "evaluate", "precision_and_ap", "score_rankings", "query_rows"]

METHODS = ("topology", "paper", "joints")
UNLABELLED = "UNLABELLED"
CONFUSIONS = 10            # most frequent confusions kept per method


@dataclass(frozen=True)
class Labels:
    """Row labels of an index: ``code`` (N,) int, -1 for an unlabelled row, else a position in
    ``names`` (sorted label names); ``source`` the label file (or a description)."""

    code: np.ndarray
    names: tuple[str, ...]
    source: str

    @property
    def labelled_rows(self) -> np.ndarray:
        return np.flatnonzero(self.code >= 0)


@dataclass(frozen=True)
class LabelScore:
    label: str
    queries: int
    precision: float
    average_precision: float


@dataclass(frozen=True)
class Confusion:
    query_label: str
    result_label: str
    count: int
    share: float


@dataclass
class MethodScore:
    """One method's scores: ``labels`` per label (sorted by name), ``precision`` and
    ``mean_average_precision`` over all queries, the most frequent ``confusions``."""

    method: str
    precision: float
    mean_average_precision: float
    labels: list[LabelScore]
    confusions: list[Confusion]


@dataclass
class Evaluation:
    index: str
    labels: str
    k: int
    every: int
    queries: int
    methods: list[MethodScore] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def _bad(path, line: int, what: str) -> InputError:
    return InputError(f"line {line}: {what}", path)


def _int_field(path, line: int, text: str, what: str) -> int:
    try:
        value = int(text.strip())
    except ValueError:
        raise _bad(path, line, f"{what} {text.strip()!r} is not a whole frame number") from None
    if value < 0:
        raise _bad(path, line, f"{what} {value} is negative")
    return value


def read_labels(path: str | Path, index: Index) -> Labels:
    """Labels of ``index``'s rows from a label file (see the module docstring).

    Raises InputError (one line, naming the file and line) on a malformed line, a clip the
    index does not have, a span that holds no indexed frame, or a frame given two labels.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("label file not found", path) from None
    except UnicodeDecodeError:
        raise InputError("label file is not UTF-8 text", path) from None
    clip_names = {c.name for c in index.clips}
    rows: list[tuple[int, int, str]] = []       # (first row, end row, label) per line
    line_of: list[int] = []
    for line_no, fields in enumerate(csv.reader(text.splitlines()), start=1):
        fields = [f.strip() for f in fields]
        if not fields or not any(fields) or fields[0].startswith("#"):
            continue
        if line_no == 1 and fields[0].lower() == "clip" and fields[-1].lower() == "label":
            continue                              # the header
        if len(fields) not in (2, 4):
            raise _bad(path, line_no, f"expected clip,label or clip,start,end,label, got {len(fields)} fields")
        clip, label = fields[0], fields[-1]
        if not clip or not label:
            raise _bad(path, line_no, "empty clip name or label")
        if clip not in clip_names:
            raise _bad(path, line_no, f"clip {clip!r} is not in the index {index.path}")
        rec = index.clip(clip)
        r0, r1 = rec.first_row, rec.first_row + rec.n_indexed
        if len(fields) == 4:
            start = _int_field(path, line_no, fields[1], "start")
            end = _int_field(path, line_no, fields[2], "end")
            if end < start:
                raise _bad(path, line_no, f"end {end} is before start {start}")
            frames = index.frame_number[r0:r1]
            a = r0 + int(np.searchsorted(frames, start, side="left"))
            b = r0 + int(np.searchsorted(frames, end, side="right"))
            if a >= b:
                raise _bad(path, line_no, f"frames {start}..{end} of clip {clip!r} hold no indexed frame "
                                          f"(it has frames 0..{rec.n_frames - 1}, every {index.params.stride})")
            r0, r1 = a, b
        rows.append((r0, r1, label))
        line_of.append(line_no)
    if not rows:
        raise InputError("no label in the file (expected lines clip,label or clip,start,end,label)", path)
    names = tuple(sorted({lab for _, _, lab in rows}))
    code_of = {n: i for i, n in enumerate(names)}
    code = np.full(index.n_frames, -1, dtype=np.int64)
    for (r0, r1, label), line_no in zip(rows, line_of):
        c = code_of[label]
        clash = (code[r0:r1] >= 0) & (code[r0:r1] != c)
        if clash.any():
            r = r0 + int(np.argmax(clash))
            raise _bad(path, line_no, f"frame {int(index.frame_number[r])} of clip "
                                      f"{index.clips[int(index.frame_clip[r])].name!r} already has "
                                      f"label {names[code[r]]!r}")
        code[r0:r1] = c
    return Labels(code=code, names=names, source=str(path))


def labels_from_rows(code: Sequence[int], names: Sequence[str], source: str = "labels") -> Labels:
    """Labels from a code per row (-1 = unlabelled) and the label names."""
    return Labels(code=np.asarray(code, dtype=np.int64), names=tuple(names), source=source)


def query_rows(index: Index, labels: Labels, every: int) -> np.ndarray:
    """Every ``every``-th labelled row of each clip, starting with its first labelled row."""
    out = []
    for rec in index.clips:
        rows = rec.first_row + np.flatnonzero(labels.code[rec.first_row:rec.first_row + rec.n_indexed] >= 0)
        out.append(rows[::every])
    return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)


def precision_and_ap(relevant: np.ndarray, k: int, n_relevant: int) -> tuple[float, float]:
    """precision@k and AP@k of one ranking: ``relevant`` (<= k,) bool, best first; ``n_relevant``
    the relevant frames the ranking could have found (R)."""
    rel = np.asarray(relevant, dtype=bool)[:k]
    precision = float(rel.sum()) / k
    if n_relevant == 0:
        return precision, 0.0
    at = np.cumsum(rel) / np.arange(1, len(rel) + 1)
    return precision, float(at[rel].sum()) / min(k, n_relevant)


def _topology_rankings(index: Index, rows: np.ndarray, k: int, similarity: str, swap: bool,
                       mirror: bool, tick: Callable[[], None]) -> list[np.ndarray]:
    from .search import query_from_row, search

    out = []
    for r in rows:
        hits = search(index, query_from_row(index, int(r)), k=k, swap=swap, mirror=mirror,
                      exclude_clip=int(index.frame_clip[r]), similarity=similarity)
        out.append(np.array([h.row for h in hits], dtype=np.int64))
        tick()
    return out


def _joint_rankings(index: Index, rows: np.ndarray, k: int, swap: bool, mirror: bool,
                    tick: Callable[[], None]) -> list[np.ndarray]:
    from .posedistance import QUERY_BATCH, load_pose_table, pose_distances, ranked

    poses = load_pose_table(index)
    out = []
    for q0 in range(0, len(rows), QUERY_BATCH):
        block = rows[q0:q0 + QUERY_BATCH]
        d = pose_distances(poses.joints[block], poses.joints, swap, mirror)
        for r, dr in zip(block, d):
            rec = index.clips[int(index.frame_clip[r])]
            allowed = np.ones(len(dr), dtype=bool)
            allowed[rec.first_row:rec.first_row + rec.n_indexed] = False
            out.append(ranked(dr, k, allowed))
            tick()
    return out


def score_rankings(method: str, index: Index, labels: Labels, rows: np.ndarray, rankings: list[np.ndarray],
                   k: int) -> MethodScore:
    """Scores of the rankings (rows of results, best first, at most k each) of the query ``rows``."""
    names = labels.names
    code = labels.code
    # Relevant frames a query could find: its label's frames outside its own clip.
    per_clip = np.zeros((len(index.clips), len(names)), dtype=np.int64)
    lab = code >= 0
    np.add.at(per_clip, (index.frame_clip[lab], code[lab]), 1)
    total = per_clip.sum(axis=0)
    prec = np.empty(len(rows))
    ap = np.empty(len(rows))
    confusions: Counter = Counter()
    for i, (r, got) in enumerate(zip(rows, rankings)):
        c = int(code[r])
        got_code = code[got]
        rel = got_code == c
        prec[i], ap[i] = precision_and_ap(rel, k, int(total[c] - per_clip[index.frame_clip[r], c]))
        for g in got_code[~rel]:
            confusions[(c, int(g))] += 1
    q_code = code[rows]
    per_label = []
    for c, name in enumerate(names):
        m = q_code == c
        if m.any():
            per_label.append(LabelScore(name, int(m.sum()), float(prec[m].mean()), float(ap[m].mean())))
    n_q = Counter(q_code.tolist())
    conf = [Confusion(names[a], UNLABELLED if b < 0 else names[b], int(n), float(n) / (k * n_q[a]))
            for (a, b), n in sorted(confusions.items(), key=lambda kv: (-kv[1], kv[0]))[:CONFUSIONS]]
    return MethodScore(method=method, precision=float(prec.mean()) if len(rows) else 0.0,
                       mean_average_precision=float(ap.mean()) if len(rows) else 0.0,
                       labels=per_label, confusions=conf)


def evaluate(index: Index, labels: Labels, k: int = 10, methods: Sequence[str] = ("topology",),
             every: int = 1, swap: bool = False, mirror: bool = False,
             progress: Callable[[int, int], None] | None = None) -> Evaluation:
    """Query every ``every``-th labelled frame with each method and score the rankings.

    ``progress(done, total)`` is called after each query (over all methods). Raises InputError
    on an unknown method, k < 1, every < 1, or labels of another index's size.
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InputError(f"unknown method {unknown[0]!r}; known: {', '.join(METHODS)}")
    if int(k) != k or k < 1:
        raise InputError(f"k must be an integer >= 1, got {k}")
    if int(every) != every or every < 1:
        raise InputError(f"every must be an integer >= 1, got {every}")
    if len(labels.code) != index.n_frames:
        raise InputError(f"labels are for {len(labels.code)} rows but the index has {index.n_frames}")
    k, every = int(k), int(every)
    rows = query_rows(index, labels, every)
    result = Evaluation(index=str(index.path), labels=labels.source, k=k, every=every, queries=len(rows))
    done = [0]
    total = len(rows) * len(methods)

    def tick() -> None:
        done[0] += 1
        if progress is not None:
            progress(done[0], total)

    for method in dict.fromkeys(methods):
        if method == "joints":
            rankings = _joint_rankings(index, rows, k, swap, mirror, tick)
        else:
            rankings = _topology_rankings(index, rows, k, "paper" if method == "paper" else "graded",
                                          swap, mirror, tick)
        result.methods.append(score_rankings(method, index, labels, rows, rankings, k))
    return result
