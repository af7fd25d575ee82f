"""The on-disk index: one HDF5 file holding the TangleLists of every indexed frame.

In: clip records (:class:`ClipRecord`), the TangleTable of all indexed frames in clip order,
the build parameters (:class:`IndexParams`). Out: the HDF5 file, written atomically
(:mod:`tangleidx.fsutil`, chunks by :mod:`tangleidx.chunks`), and back from it an
:class:`Index` (:func:`open_index`: validated, one-line :class:`~tangleidx.errors.IndexFileError`
otherwise; the big arrays read on first use). :mod:`tangleidx.verify` checks a file's content.
Layout and format version: docs/INDEX_FORMAT.md. Frame numbers are 0-based rows of the clip's
MOTION block; the time of frame ``f`` is ``f * frame_time`` seconds.
"""

from __future__ import annotations

import json
import os
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import body
from .chunks import chunked_dataset, inflate_chunks, shuffle_deflate, write_dataset
from .errors import IndexError_, InputError, ReferenceError_
from .fsutil import replaced_atomically
from .parallel import threads
from .tanglelist import KIND_NAMES, N_POSE, TWIST_NAMES, WEIGHT_LEVELS, TangleTable, total_from_elements

FORMAT_VERSION = 2          # 2: /elements/weight and /frames/pose (the graded similarity)
FORMAT_ATTR = "tangleidx_format"
VERSION_ATTR = "tangleidx_version"

# Dtypes on disk (format 2 dropped format 1's float16 /frames/mass summary: tangleidx
# recomputed the masses from the elements anyway, and it was a third of the file).
GLI_DTYPE = np.float32
FRAME_CHUNK = 16384          # rows per chunk of the per-frame arrays
ELEMENT_CHUNK = 1 << 17       # elements per chunk of the element arrays

CLIP_STRING_FIELDS = ("name", "file_a", "file_b", "mapping_a", "mapping_b", "length_unit")
CLIP_HASH_FIELDS = ("sha256_a", "sha256_b")
CLIP_INT_FIELDS = ("n_frames_a", "n_frames_b", "n_frames", "n_indexed", "first_row")
CLIP_FLOAT_FIELDS = ("frame_time",)
REQUIRED_DATASETS = (
    tuple(f"clips/{n}" for n in CLIP_STRING_FIELDS + CLIP_HASH_FIELDS + CLIP_INT_FIELDS + CLIP_FLOAT_FIELDS)
    + ("frames/clip", "frames/frame", "frames/pose",
       "elements/offsets", "elements/path_pair", "elements/kind", "elements/twist", "elements/gli",
       "elements/weight")
)
PARAM_ATTRS = ("threshold", "stride", "tangleidx_version", "skeleton_map")
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


@dataclass(frozen=True)
class IndexParams:
    """Build parameters stored in ``/params``; an index is stale when any of them changes.

    threshold : float, the |GLI| above which a subtangle counts (paper: 0.5).
    stride : int, every ``stride``-th frame of each clip is indexed (frames 0, stride, ...).
    tangleidx_version : str, the package version that computed the descriptors.
    skeleton_map : str, the user's skeleton mapping as canonical JSON ("" = auto-detected).
    """

    threshold: float
    stride: int
    tangleidx_version: str
    skeleton_map: str = ""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class ClipRecord:
    """One row of the clips table.

    ``n_frames_a`` / ``n_frames_b`` are the frame counts of the two files, ``n_frames`` the
    common prefix that was used, ``n_indexed`` how many of those frames are in the index
    (``ceil(n_frames / stride)``), ``first_row`` the row of its first frame in the per-frame
    arrays. ``frame_time`` is in seconds; ``length_unit`` is a guess of the files' length unit
    (:func:`tangleidx.skeleton.unit_hint`), a hint only: the descriptors are scale-free.
    ``mapping_a`` / ``mapping_b`` map canonical joint names (body.JOINTS) to the files' joint
    names.
    """

    name: str
    file_a: str
    file_b: str
    sha256_a: str
    sha256_b: str
    frame_time: float
    n_frames_a: int
    n_frames_b: int
    n_frames: int
    n_indexed: int
    mapping_a: dict[str, str] = field(default_factory=dict)
    mapping_b: dict[str, str] = field(default_factory=dict)
    length_unit: str = "unknown"
    first_row: int = 0

    @property
    def rows(self) -> range:
        """Rows of this clip in the per-frame arrays."""
        return range(self.first_row, self.first_row + self.n_indexed)

    @property
    def duration(self) -> float:
        """Seconds the clip plays: n_frames * frame_time (each frame lasts one frame time; as
        synth's ``--seconds`` and the motion graph's seconds). Its last frame is at
        :attr:`last_frame_time`."""
        return self.n_frames * self.frame_time

    @property
    def last_frame_time(self) -> float:
        """The time of the last frame of the common prefix, (n_frames - 1) * frame_time."""
        return max(self.n_frames - 1, 0) * self.frame_time


# ----------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------

def _canonical_json(mapping: dict[str, str]) -> str:
    return json.dumps(dict(mapping), sort_keys=True, separators=(",", ":"))


def _check_write_input(clips: Sequence[ClipRecord], table: TangleTable,
                       frame_number: np.ndarray | None, params: IndexParams) -> tuple[list[ClipRecord], np.ndarray]:
    names = [c.name for c in clips]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"duplicate clip names: {', '.join(dup)}")
    if int(params.stride) < 1:
        raise InputError(f"stride must be >= 1, got {params.stride}")
    n = int(sum(c.n_indexed for c in clips))
    if table.n_frames != n:
        raise InputError(f"table has {table.n_frames} frames but the clips index {n}")
    e = len(table.gli)
    if not (len(table.path_pair) == len(table.kind) == len(table.twist) == e) or len(table.offsets) != n + 1:
        raise InputError("table element arrays have inconsistent lengths")
    fault = offsets_fault(np.asarray(table.offsets), e)
    if fault:
        raise InputError(f"bad table: {fault}")
    for name, arr, limit in (("path_pair", table.path_pair, body.N_PATH_PAIRS), ("kind", table.kind, len(KIND_NAMES)),
                             ("twist", table.twist, len(TWIST_NAMES))):
        if e and int(np.max(arr)) >= limit:
            raise InputError(f"bad table: {name} values must be < {limit}")
    if not np.all(np.isfinite(table.gli)):
        raise InputError("bad table: gli has non-finite values")
    fixed, row = [], 0
    for c in clips:   # first_row follows from the order
        fixed.append(ClipRecord(**{**asdict(c), "first_row": row}))
        row += c.n_indexed
    if frame_number is None:
        stride = int(params.stride)
        frame_number = (np.concatenate([np.arange(c.n_indexed, dtype=np.int64) * stride for c in clips])
                        if clips else np.zeros(0, np.int64))
    frame_number = np.asarray(frame_number, dtype=np.int64)
    if frame_number.shape != (n,):
        raise InputError(f"frame_number has shape {frame_number.shape}, expected ({n},)")
    return fixed, frame_number




def _write_contents(f, clips: list[ClipRecord], table: TangleTable, frame_number: np.ndarray,
                    params: IndexParams, tangleidx_version: str) -> None:
    """Fill an open, empty h5py.File with the index (see docs/INDEX_FORMAT.md)."""
    import h5py

    n, e = table.n_frames, len(table.gli)
    f.attrs[FORMAT_ATTR] = np.int64(FORMAT_VERSION)
    f.attrs[VERSION_ATTR] = tangleidx_version
    f.attrs["n_clips"] = np.int64(len(clips))
    f.attrs["n_frames"] = np.int64(n)
    f.attrs["n_elements"] = np.int64(e)
    f.attrs["path_pair_names"] = json.dumps(list(body.PATH_PAIR_NAMES))
    f.attrs["kind_names"] = json.dumps(list(KIND_NAMES))
    f.attrs["twist_names"] = json.dumps(list(TWIST_NAMES))

    p = f.create_group("params")
    p.attrs["threshold"] = np.float64(params.threshold)
    p.attrs["stride"] = np.int64(params.stride)
    p.attrs["tangleidx_version"] = str(params.tangleidx_version)
    p.attrs["skeleton_map"] = str(params.skeleton_map)

    g = f.create_group("clips")
    sdt = h5py.string_dtype("utf-8")
    for name in CLIP_STRING_FIELDS:
        values = [getattr(c, name) for c in clips]
        if name.startswith("mapping"):
            values = [_canonical_json(v) for v in values]
        g.create_dataset(name, data=np.array(values, dtype=object), dtype=sdt, track_times=False)
    for name in CLIP_HASH_FIELDS:
        g.create_dataset(name, data=np.array([getattr(c, name) for c in clips], dtype="S64"),
                         track_times=False)
    for name in CLIP_INT_FIELDS:
        g.create_dataset(name, data=np.array([getattr(c, name) for c in clips], dtype=np.int64),
                         track_times=False)
    for name in CLIP_FLOAT_FIELDS:
        g.create_dataset(name, data=np.array([getattr(c, name) for c in clips], dtype=np.float64),
                         track_times=False)

    fr = f.create_group("frames")
    clip_id = (np.repeat(np.arange(len(clips), dtype=np.int32), [c.n_indexed for c in clips])
               if clips else np.zeros(0, np.int32))
    write_dataset(fr, "clip", clip_id, FRAME_CHUNK)
    write_dataset(fr, "frame", frame_number.astype(np.int64), FRAME_CHUNK)
    offsets = np.asarray(table.offsets, dtype=np.int64)
    path_pair = np.asarray(table.path_pair, dtype=np.uint8)
    gli32 = np.asarray(table.gli, dtype=GLI_DTYPE)
    write_dataset(fr, "pose", np.asarray(table.pose, dtype=np.uint8).reshape(n, N_POSE), FRAME_CHUNK)

    el = f.create_group("elements")
    write_dataset(el, "offsets", offsets, FRAME_CHUNK)
    write_dataset(el, "path_pair", path_pair, ELEMENT_CHUNK)
    write_dataset(el, "kind", np.asarray(table.kind, dtype=np.uint8), ELEMENT_CHUNK)
    write_dataset(el, "twist", np.asarray(table.twist, dtype=np.uint8), ELEMENT_CHUNK)
    write_dataset(el, "gli", gli32, ELEMENT_CHUNK)
    write_dataset(el, "weight", np.round(np.asarray(table.weight, dtype=np.float64) * WEIGHT_LEVELS).astype(np.uint8),
                  ELEMENT_CHUNK)


def write_index(path: str | os.PathLike, clips: Sequence[ClipRecord], table: TangleTable,
                params: IndexParams, frame_number: np.ndarray | None = None,
                tangleidx_version: str | None = None) -> Path:
    """Write the index atomically and return its path.

    ``clips`` in row order (``first_row`` is recomputed from that order), ``table`` the
    TangleTable of all their indexed frames (``n_frames = sum(n_indexed)``; GLI is stored as
    float32, the weights as multiples of 1/255, ``table.mass`` is not used),
    ``frame_number``
    (N,) the frame of each row in its file (default ``arange(n_indexed) * stride`` per clip).
    The file appears at ``path`` complete or not at all; on any error the previous file at
    ``path`` is untouched and the temporary file removed.
    """
    import h5py

    from . import __version__

    path = Path(path)
    clips, frame_number = _check_write_input(list(clips), table, frame_number, params)
    with replaced_atomically(path) as tmp, h5py.File(tmp, "w") as f:
        _write_contents(f, clips, table, frame_number, params, tangleidx_version or __version__)
    return path


# ----------------------------------------------------------------------------------------
# Reading
# ----------------------------------------------------------------------------------------

def _has_hdf5_signature(path: Path) -> bool:
    """HDF5's signature sits at byte 0, 512, 1024, 2048, ... (after an optional user block)."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        offset = 0
        while offset + 8 <= size:
            fh.seek(offset)
            if fh.read(8) == _HDF5_SIGNATURE:
                return True
            offset = 512 if offset == 0 else offset * 2
    return False


def _open_h5(path: Path):
    import h5py

    if not path.exists():
        raise IndexError_("no such index file", path)
    if not path.is_file():
        raise IndexError_("not a file", path)
    try:
        signed = _has_hdf5_signature(path)
    except OSError as exc:
        raise IndexError_(f"cannot read: {exc.strerror or exc}", path) from None
    if not signed:
        raise IndexError_("not an HDF5 file", path)
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        reason = str(exc).split("(", 1)[-1].rstrip(")") if "(" in str(exc) else str(exc)
        raise IndexError_(f"damaged HDF5 file (truncated or corrupt): {reason}", path) from None


def _check_structure(f, path: Path) -> None:
    """Root attribute, version, datasets present, shapes consistent; IndexError_ otherwise."""
    import h5py

    if FORMAT_ATTR not in f.attrs:
        raise IndexError_("not a tangleidx index (foreign HDF5 file)", path)
    try:
        version = int(f.attrs[FORMAT_ATTR])
    except (TypeError, ValueError):
        raise IndexError_(f"bad {FORMAT_ATTR} attribute {f.attrs[FORMAT_ATTR]!r}", path) from None
    if version < FORMAT_VERSION:
        raise IndexError_(f"index format {version} is older than this tangleidx ({FORMAT_VERSION}): "
                          f"rebuild it with tangleidx build", path)
    if version != FORMAT_VERSION:
        writer = f.attrs.get(VERSION_ATTR, "unknown")
        raise IndexError_(
            f"index format version {version} (written by tangleidx {writer}); this tangleidx reads "
            f"format version {FORMAT_VERSION}: rebuild the index", path)
    missing = []
    for name in REQUIRED_DATASETS:
        try:
            ok = isinstance(f.get(name), h5py.Dataset)
        except (KeyError, OSError, RuntimeError):
            ok = False
        if not ok:
            missing.append("/" + name)
    if "params" not in f:
        missing.insert(0, "/params")
    if missing:
        raise IndexError_(f"damaged index: missing datasets {', '.join(missing)}", path)
    absent = [a for a in PARAM_ATTRS if a not in f["params"].attrs]
    if absent:
        raise IndexError_(f"damaged index: /params lacks attributes {', '.join(absent)}", path)
    n_clips = f["clips/name"].shape[0]
    for name in REQUIRED_DATASETS:
        if name.startswith("clips/") and f[name].shape != (n_clips,):
            raise IndexError_(f"damaged index: /{name} has shape {f[name].shape}, expected ({n_clips},)", path)
    n = f["frames/clip"].shape[0]
    e = f["elements/gli"].shape[0]
    expect = {"frames/frame": (n,), "frames/pose": (n, N_POSE),
              "elements/offsets": (n + 1,), "elements/path_pair": (e,), "elements/kind": (e,),
              "elements/twist": (e,), "elements/weight": (e,)}
    for name, shape in expect.items():
        if f[name].shape != shape:
            raise IndexError_(f"damaged index: /{name} has shape {f[name].shape}, expected {shape}", path)


def _read(f, name: str, path: Path, sel=()) -> np.ndarray:
    try:
        return f[name][sel]
    except (OSError, RuntimeError, ValueError) as exc:
        raise IndexError_(f"damaged index: cannot read /{name} ({' '.join(str(exc).split())})", path) from None


def _strings(f, name: str, path: Path) -> list[str]:
    try:
        return [s for s in f[name].asstr()[()]]
    except (OSError, RuntimeError, ValueError, UnicodeDecodeError) as exc:
        raise IndexError_(f"damaged index: cannot read /{name} ({' '.join(str(exc).split())})", path) from None


def _read_clips(f, path: Path) -> list[ClipRecord]:
    cols: dict[str, list] = {}
    for name in CLIP_STRING_FIELDS:
        cols[name] = _strings(f, f"clips/{name}", path)
    for name in CLIP_HASH_FIELDS:
        cols[name] = [bytes(b).decode("ascii", "replace") for b in _read(f, f"clips/{name}", path)]
    for name in CLIP_INT_FIELDS:
        cols[name] = [int(v) for v in _read(f, f"clips/{name}", path)]
    for name in CLIP_FLOAT_FIELDS:
        cols[name] = [float(v) for v in _read(f, f"clips/{name}", path)]
    clips = []
    for i in range(len(cols["name"])):
        row = {k: v[i] for k, v in cols.items()}
        for key in ("mapping_a", "mapping_b"):
            try:
                row[key] = json.loads(row[key]) if row[key] else {}
            except json.JSONDecodeError:
                raise IndexError_(f"damaged index: /clips/{key}[{i}] is not JSON", path) from None
        clips.append(ClipRecord(**row))
    return clips


def _read_whole(f, name: str, path: Path, dtype) -> np.ndarray:
    """All of the 1-D dataset /name as ``dtype``: :func:`tangleidx.chunks.inflate_chunks`, else h5py."""
    try:
        ds = f[name]
        out = inflate_chunks(ds, dtype)
        if out is None:
            out = np.empty(ds.shape, dtype=dtype)
            if out.size:
                ds.read_direct(out)        # converted to ``dtype`` while reading
        return out
    except (OSError, RuntimeError, ValueError, TypeError, zlib.error) as exc:
        raise IndexError_(f"damaged index: cannot read /{name} ({' '.join(str(exc).split())})", path) from None


def read_raw_elements(f, path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The element arrays of an open index file, as stored.

    Parameters
    ----------
    f : h5py.File
        The open index file.
    path : pathlib.Path
        Its path, for error messages.

    Returns
    -------
    tuple of numpy.ndarray
        (offsets int64 (N + 1,), path_pair uint8, kind uint8, twist uint8, gli float64 (E,)).

    Raises
    ------
    tangleidx.errors.IndexFileError
        A dataset cannot be read.
    """
    return (_read_whole(f, "elements/offsets", path, np.int64), _read_whole(f, "elements/path_pair", path, np.uint8),
            _read_whole(f, "elements/kind", path, np.uint8), _read_whole(f, "elements/twist", path, np.uint8),
            _read_whole(f, "elements/gli", path, np.float64))   # float32 on disk


def offsets_fault(offsets: np.ndarray, n_elements: int) -> str | None:
    """What is wrong with the element offsets of a table, or None.

    Parameters
    ----------
    offsets : numpy.ndarray
        int (N + 1,): frame f's elements are ``offsets[f]:offsets[f + 1]``.
    n_elements : int
        How many elements there are.

    Returns
    -------
    str or None
        One line naming the first fault (empty, not starting at 0, not ending at
        ``n_elements``, decreasing), None when the offsets are sound.
    """
    if len(offsets) == 0:
        return "/elements/offsets is empty"
    if offsets[0] != 0:
        return f"/elements/offsets[0] = {int(offsets[0])}, expected 0"
    if offsets[-1] != n_elements:
        return f"/elements/offsets[-1] = {int(offsets[-1])} but there are {n_elements} elements"
    d = np.diff(offsets)
    if np.any(d < 0):
        return f"/elements/offsets decrease at frame {int(np.flatnonzero(d < 0)[0])}"
    return None


def clip_choices(name: str, clips) -> str:
    """What to say after an unknown clip ``name``: the nearest clip names (difflib) and the first
    few of ``clips`` (ClipRecords), e.g. ``did you mean hug? clips: apart, hug, ... (9 clips)``."""
    import difflib

    names = [c.name for c in clips]
    close = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
    hint = f"did you mean {', '.join(close)}? " if close else ""
    shown = ", ".join(names[:6]) + (f", ... ({len(names)} clips)" if len(names) > 6 else "")
    return f"{hint}clips: {shown or 'none'}"


class Index:
    """An opened index file (use :func:`open_index`).

    Attributes: ``path``; ``format_version``; ``writer_version`` (tangleidx that wrote it);
    ``params`` (:class:`IndexParams`); ``clips`` (list of :class:`ClipRecord`, row order);
    ``frame_clip`` int32 (N,) clip id per row; ``frame_number`` int64 (N,) frame in the file.
    Read on first use: ``table`` (TangleTable, float64 gli) and ``total_mass`` float64 (N,).
    Computed from the elements on the first use of either: ``table.mass`` float32 (N, 100)
    and ``mass_columns``, its transpose, (100, N) C-contiguous (the same memory), 400 bytes a
    row that the search never needs (the file holds no masses: they are recomputed from the
    elements, exact in float32).
    Close with :meth:`close` or use as a context manager.
    """

    def __init__(self, path: Path, f):
        self.path = path
        self._file = f
        self.format_version = int(f.attrs[FORMAT_ATTR])
        self.writer_version = str(f.attrs.get(VERSION_ATTR, "unknown"))
        pa = f["params"].attrs
        try:
            self.params = IndexParams(threshold=float(pa["threshold"]), stride=int(pa["stride"]),
                                      tangleidx_version=str(pa["tangleidx_version"]),
                                      skeleton_map=str(pa["skeleton_map"]))
        except (TypeError, ValueError) as exc:
            raise IndexError_(f"damaged index: bad /params attribute ({exc})", path) from None
        self.clips = _read_clips(f, path)
        self.frame_clip = _read(f, "frames/clip", path).astype(np.int32, copy=False)
        self.frame_number = _read(f, "frames/frame", path).astype(np.int64, copy=False)
        self._by_name = {c.name: i for i, c in enumerate(self.clips)}
        self._table: TangleTable | None = None
        self._total_mass: np.ndarray | None = None
        self._frame_seconds: np.ndarray | None = None

    # -- life cycle ---------------------------------------------------------------------
    def close(self) -> None:
        """Close the file; arrays already read stay usable."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> "Index":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _need_file(self):
        if self._file is None:
            raise IndexError_("index was closed before its arrays were read", self.path)
        return self._file

    @property
    def h5file(self):
        """The open h5py.File (IndexFileError after :meth:`close`)."""
        return self._need_file()

    def load(self) -> "Index":
        """Read every array now (after this the file may be closed)."""
        _ = self.table, self.total_mass
        return self

    # -- sizes ----------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return int(self.frame_clip.shape[0])

    @property
    def n_clips(self) -> int:
        return len(self.clips)

    def __len__(self) -> int:
        return self.n_frames

    # -- lazily read arrays --------------------------------------------------------------------
    def _read_elements(self) -> None:
        offsets, path_pair, kind, twist, gli = read_raw_elements(self._need_file(), self.path)
        fault = offsets_fault(offsets, len(gli))
        if fault:
            raise IndexError_(f"damaged index: {fault}", self.path)
        self._total_mass = total_from_elements(offsets, gli)
        f = self._need_file()
        weight = _read_whole(f, "elements/weight", self.path, np.uint8) / float(WEIGHT_LEVELS)
        pose = _read_whole(f, "frames/pose", self.path, np.uint8)
        self._table = TangleTable(offsets=offsets, path_pair=path_pair, kind=kind, twist=twist, gli=gli,
                                  weight=weight, pose=pose)

    @property
    def table(self) -> TangleTable:
        """The TangleTable of all N rows: gli float64 (of the stored float32); its mass
        (float32, ``mass_columns.T``) is computed from the elements on first use."""
        if self._table is None:
            self._read_elements()
        return self._table

    @property
    def mass_columns(self) -> np.ndarray:
        """float32 (100, N), C-contiguous: column ``p`` is every frame's mass on path pair ``p``
        (``table.mass.T``, computed on first use)."""
        return self.table.mass.T

    @property
    def total_mass(self) -> np.ndarray:
        """float64 (N,): M = sum of |gli| over each frame's elements."""
        if self._total_mass is None:
            self._read_elements()
        return self._total_mass

    # -- lookup ----------------------------------------------------------------------------
    def clip_id(self, name: str) -> int:
        """Position of clip ``name`` in :attr:`clips` (ReferenceError_ if unknown)."""
        try:
            return self._by_name[name]
        except KeyError:
            raise ReferenceError_(f"no clip named {name!r} in the index ({clip_choices(name, self.clips)})",
                                  self.path) from None

    def clip(self, name: str) -> ClipRecord:
        return self.clips[self.clip_id(name)]

    def clip_of_row(self, row: int) -> ClipRecord:
        return self.clips[int(self.frame_clip[self._check_row(row)])]

    def _check_row(self, row: int) -> int:
        row = int(row)
        if not 0 <= row < self.n_frames:
            raise ReferenceError_(f"row {row} out of range 0..{self.n_frames - 1}", self.path)
        return row

    @property
    def frame_seconds(self) -> np.ndarray:
        """float64 (N,): time of every row in its clip, seconds."""
        if self._frame_seconds is None:
            ft = np.array([c.frame_time for c in self.clips], dtype=np.float64)
            self._frame_seconds = self.frame_number * ft[self.frame_clip] if self.n_frames else np.zeros(0)
        return self._frame_seconds

    def frame_time(self, row: int) -> float:
        """Time of row ``row`` in its clip, seconds (frame number * frame time)."""
        row = self._check_row(row)
        return float(self.frame_number[row] * self.clips[int(self.frame_clip[row])].frame_time)

    def row_of(self, clip: str, frame: int) -> int:
        """Row of frame ``frame`` (0-based, as in the file) of clip ``clip``; it must be indexed."""
        c = self.clip(clip)
        frames = self.frame_number[c.first_row:c.first_row + c.n_indexed]
        k = int(np.searchsorted(frames, frame))
        if k < len(frames) and frames[k] == frame:
            return c.first_row + k
        stride = self.params.stride
        last = int(frames[-1]) if len(frames) else -1
        steps = "" if stride == 1 else f" in steps of {stride}"
        raise ReferenceError_(f"frame {frame} of clip {clip!r} is not indexed (indexed: frames 0..{last}{steps})",
                              self.path)

    def row_at_seconds(self, clip: str, seconds: float) -> int:
        """Row of the indexed frame of ``clip`` nearest to ``seconds`` (ties: the earlier)."""
        c = self.clip(clip)
        seconds = float(seconds)
        half = 0.5 * c.frame_time
        if not np.isfinite(seconds) or seconds < -half or seconds > c.last_frame_time + half:
            raise ReferenceError_(f"{seconds:g} s is outside clip {clip!r} (frames at 0..{c.last_frame_time:.6g} s)",
                                  self.path)
        if c.n_indexed == 0:
            raise ReferenceError_(f"clip {clip!r} has no indexed frames", self.path)
        times = self.frame_number[c.first_row:c.first_row + c.n_indexed] * c.frame_time
        k = int(np.searchsorted(times, seconds))
        if k == len(times) or (k > 0 and seconds - times[k - 1] <= times[k] - seconds):
            k -= 1
        return c.first_row + k

    # -- summary ----------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """What the index holds, as a JSON-ready dict (what ``tangleidx info`` shows): its path,
        format and writer, per clip (name, files, frames, indexed and tangled frames, frame time,
        duration, length unit), the totals (frames, tangled frames and share, elements) and the
        build parameters."""
        offsets = self.table.offsets
        tangled = np.diff(offsets) > 0
        per_clip = np.bincount(self.frame_clip[tangled], minlength=self.n_clips) if self.n_clips else []
        clips = [{"name": c.name, "file_a": c.file_a, "file_b": c.file_b, "frames": c.n_frames,
                  "indexed_frames": c.n_indexed, "tangled_frames": int(per_clip[i]),
                  "frame_time": c.frame_time, "duration": c.duration, "length_unit": c.length_unit}
                 for i, c in enumerate(self.clips)]
        n = self.n_frames
        return {
            "index": str(self.path),
            "format_version": self.format_version,
            "written_by": f"tangleidx {self.writer_version}",
            "clips": clips,
            "n_clips": self.n_clips,
            "indexed_frames": n,
            "tangled_frames": int(tangled.sum()),
            "tangled_share": float(tangled.mean()) if n else 0.0,
            "elements": int(offsets[-1]) if len(offsets) else 0,
            "params": self.params.as_dict(),
        }


def open_index(path: str | os.PathLike) -> Index:
    """Open and validate an index file.

    Parameters
    ----------
    path : str or os.PathLike
        The index file.

    Returns
    -------
    Index
        The opened index (its big arrays are read on first use).

    Raises
    ------
    tangleidx.errors.IndexFileError
        One line, when the file is not a usable index.
    """
    path = Path(path)
    f = _open_h5(path)
    try:
        _check_structure(f, path)
        return Index(path, f)
    except BaseException:
        f.close()
        raise


def read_params(path: str | os.PathLike) -> IndexParams:
    """Just the build parameters of an index.

    Parameters
    ----------
    path : str or os.PathLike
        The index file.

    Returns
    -------
    IndexParams
    """
    with open_index(path) as idx:
        return idx.params
