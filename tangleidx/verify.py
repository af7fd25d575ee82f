"""Checking an index file's content.

In: the path of an index file. Out: the faults of its content, one line each ([] = sound):
counts, parameters, the clip table, the elements (and their weights). docs/INDEX_FORMAT.md
describes what a sound file holds.
"""

from __future__ import annotations

import os
import re

import numpy as np

from . import body
from .errors import IndexFileError
from .index import Index, offsets_fault, open_index, read_raw_elements
from .tanglelist import KIND_NAMES, TWIST_NAMES

_HEX64 = re.compile(r"^[0-9a-f]{64}$")


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def verify(path: str | os.PathLike) -> list[str]:
    """Check an index's content.

    Parameters
    ----------
    path : str or os.PathLike
        The index file.

    Returns
    -------
    list of str
        Its faults, one line each ([] = sound). Checked: root counts; params; clip table
        (hashes, frame times, frame counts, contiguous and covering row ranges, frame numbers
        increasing and in range); elements (offsets monotone and in range, path_pair < 100,
        kind < 4, twist < 3, finite GLI, sorted by path pair within a frame).

    Raises
    ------
    tangleidx.errors.IndexFileError
        Only when the file cannot be opened as an index at all (missing, not HDF5, foreign,
        other format version, datasets missing or of inconsistent shapes).
    """
    with open_index(path) as idx:
        f = idx.h5file
        try:
            raw = read_raw_elements(f, idx.path)
        except IndexFileError as exc:
            return [str(exc).split(": ", 1)[-1]]
        faults = _verify_counts(idx, f, len(raw[4]))
        faults += _verify_clips(idx)
        faults += _verify_elements(idx, f, *raw)
        return faults


def _verify_counts(idx: Index, f, n_elements: int) -> list[str]:
    out = []
    for attr, actual in (("n_clips", idx.n_clips), ("n_frames", idx.n_frames),
                         ("n_elements", n_elements)):
        stored = f.attrs.get(attr)
        if stored is None:
            out.append(f"root attribute {attr} is missing")
        elif int(stored) != actual:
            out.append(f"root attribute {attr} = {int(stored)} but the datasets hold {actual}")
    p = idx.params
    if not (np.isfinite(p.threshold) and p.threshold > 0):
        out.append(f"/params threshold {p.threshold} is not a positive number")
    if p.stride < 1:
        out.append(f"/params stride {p.stride} is < 1")
    return out


def _verify_clips(idx: Index) -> list[str]:
    out = []
    names = [c.name for c in idx.clips]
    if len(set(names)) != len(names):
        out.append(f"duplicate clip names: {sorted({n for n in names if names.count(n) > 1})}")
    row = 0
    stride = max(idx.params.stride, 1)
    for i, c in enumerate(idx.clips):
        where = f"clip {i} ({c.name!r})"
        for key in ("sha256_a", "sha256_b"):
            if not _HEX64.match(getattr(c, key)):
                out.append(f"{where}: {key} is not a sha256 hex digest")
        if not (np.isfinite(c.frame_time) and c.frame_time > 0):
            out.append(f"{where}: frame_time {c.frame_time} is not a positive number")
        if c.n_frames != min(c.n_frames_a, c.n_frames_b):
            out.append(f"{where}: n_frames {c.n_frames} != min(n_frames_a, n_frames_b) = "
                       f"{min(c.n_frames_a, c.n_frames_b)}")
        expect_indexed = -(-c.n_frames // stride)
        if c.n_indexed != expect_indexed:
            out.append(f"{where}: n_indexed {c.n_indexed} but {c.n_frames} frames at stride {stride} "
                       f"give {expect_indexed}")
        if c.first_row != row:
            out.append(f"{where}: first_row {c.first_row}, expected {row} (rows must be contiguous)")
        lo, hi = max(c.first_row, 0), max(c.first_row, 0) + max(c.n_indexed, 0)
        if hi > idx.n_frames:
            out.append(f"{where}: rows {lo}..{hi - 1} run past the {idx.n_frames} frames")
        else:
            ids = idx.frame_clip[lo:hi]
            if np.any(ids != i):
                out.append(f"{where}: row {lo + _first(ids != i)} belongs to clip {int(ids[ids != i][0])}")
            fr = idx.frame_number[lo:hi]
            if len(fr):
                if np.any(np.diff(fr) <= 0):
                    out.append(f"{where}: frame numbers not increasing at row {lo + 1 + _first(np.diff(fr) <= 0)}")
                if fr[0] < 0 or fr[-1] >= c.n_frames:
                    out.append(f"{where}: frame numbers {int(fr.min())}..{int(fr.max())} outside 0..{c.n_frames - 1}")
        row += max(c.n_indexed, 0)
    if row != idx.n_frames:
        out.append(f"clips cover {row} rows but the index has {idx.n_frames} frames")
    bad = (idx.frame_clip < 0) | (idx.frame_clip >= max(idx.n_clips, 1)) if idx.n_frames else np.zeros(0, bool)
    if bad.any():
        out.append(f"/frames/clip[{_first(bad)}] = {int(idx.frame_clip[bad][0])} is not a clip id")
    return out


def _verify_elements(idx: Index, f, offsets, path_pair, kind, twist, gli) -> list[str]:
    out = []
    n, e = idx.n_frames, len(gli)
    fault = offsets_fault(offsets, e)
    offsets_ok = fault is None
    if fault:
        out.append(fault)
    for name, arr, limit in (("path_pair", path_pair, body.N_PATH_PAIRS), ("kind", kind, len(KIND_NAMES)),
                             ("twist", twist, len(TWIST_NAMES))):
        bad = arr >= limit
        if bad.any():
            out.append(f"/elements/{name}[{_first(bad)}] = {int(arr[bad][0])} (must be < {limit}); "
                       f"{int(bad.sum())} such elements")
    if not np.all(np.isfinite(gli)):
        out.append(f"/elements/gli[{_first(~np.isfinite(gli))}] is not finite; "
                   f"{int((~np.isfinite(gli)).sum())} such elements")
    if not offsets_ok:
        return out
    frame = np.repeat(np.arange(n, dtype=np.int64), np.diff(offsets))
    key = frame * body.N_PATH_PAIRS + path_pair.astype(np.int64)
    unsorted = np.diff(key) < 0
    if unsorted.any():
        out.append(f"elements not sorted by path pair within frame {int(frame[1 + _first(unsorted)])}")
    return out
