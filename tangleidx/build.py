"""Build (or update) an index from pairs of BVH files.

In: a list of :class:`ClipSource` (clip name, BVH file of character A, of character B), the
index path and the build parameters. Out: the index file (:mod:`tangleidx.index`) and a
:class:`BuildReport` (what was indexed, reused, skipped, dropped; frames; time per stage).
How clips are loaded (:func:`tangleidx.sources.load_pair`), reused on an update, reported
(``progress(done, total)`` and ``warn(line)`` callbacks: the library prints nothing), spread
over processes and staged so that an interrupted build resumes: docs/MODULES.md ("build");
:func:`build_params` holds the rule for a rebuild's parameters; the command: docs/CLI.md.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import contextmanager
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from . import body
from .errors import BVHError, IndexFileError, InputError, PairingError, TangleIdxError
from .fsutil import replaced_atomically
from .sources import ClipSource, LoadedClip, hash_and_peek, load_pair

__all__ = ["ClipSource", "BuildReport", "build_index", "build_params", "staging_dir", "CHUNK"]

CHUNK = 2048                  # frames per describe call (fixed: results do not depend on jobs)
SMALL_CLIP_CHUNKS = 2         # clips of at most this many chunks are described by the worker that loads them
STAGE_FORMAT = 2              # bump when the staged .npz layout changes (2: weight, pose)


@dataclass
class BuildReport:
    """What a build did.

    Clip counts: ``indexed`` (described in this run), ``resumed`` (taken from the staging
    folder of an interrupted build), ``reused`` (unchanged, taken from the old index),
    ``kept`` (old clips not among the sources, kept), ``skipped`` (bad sources),
    ``dropped`` (old clips removed: pruned, or their source failed). ``clips`` / ``frames``:
    what the index now holds; ``frames_indexed``: frames described in this run.
    ``timings`` (seconds): ``hash``, ``parse`` (BVH reading), ``kinematics`` (mapping and
    forward kinematics), ``describe`` = ``gli`` (segment GLI matrices and the path-pair
    bound) + ``untangle`` (minimal subtangles, twist regions, untangling), ``write``;
    parse/kinematics/describe are summed over workers (each worker's own clock), so with
    jobs > 1 they may exceed the wall time ``seconds``.
    ``written`` is False when nothing changed and the old index was left as it was.
    """

    index_path: Path
    clips: int = 0
    frames: int = 0
    indexed: int = 0
    resumed: int = 0
    reused: int = 0
    kept: int = 0
    skipped: int = 0
    dropped: int = 0
    frames_indexed: int = 0
    seconds: float = 0.0
    timings: dict[str, float] = field(default_factory=lambda: {
        "hash": 0.0, "parse": 0.0, "kinematics": 0.0, "describe": 0.0, "gli": 0.0, "untangle": 0.0,
        "write": 0.0})
    warnings: list[str] = field(default_factory=list)
    written: bool = False

    @property
    def frames_per_second(self) -> float:
        return self.frames_indexed / self.seconds if self.seconds > 0 else 0.0


# ---------------------------------------------------------------------------------------
# Per-clip work (module level: picklable for the spawn start method)
# ---------------------------------------------------------------------------------------

def _hash_sources(sources: Sequence[ClipSource]) -> list[tuple[Any, Any]]:
    """:func:`tangleidx.sources.hash_and_peek` of both files of every source, on two threads
    (hashlib releases the GIL); each result is the pair or the OSError reading the file raised."""
    def one(path: Path):
        try:
            return hash_and_peek(path)
        except OSError as exc:
            return exc

    files = [f for src in sources for f in (src.file_a, src.file_b)]
    with ThreadPoolExecutor(max_workers=2, thread_name_prefix="tangleidx-hash") as pool:
        found = list(pool.map(one, files))
    return list(zip(found[0::2], found[1::2]))


def _describe_chunk(pos_a: np.ndarray, pos_b: np.ndarray, threshold: float):
    """The TangleTable of one chunk and the seconds it took: ``{"gli": ..., "untangle": ...}``
    (see :func:`tangleidx.descriptor.describe`)."""
    from .descriptor import describe

    seconds = {"gli": 0.0, "untangle": 0.0}
    table = describe(pos_a, pos_b, threshold=threshold, batch_frames=CHUNK, timings=seconds)
    return table, seconds


def _add_describe_time(timings: dict[str, float], seconds: dict[str, float]) -> None:
    for key in ("gli", "untangle"):
        timings[key] += seconds[key]
    timings["describe"] += seconds["gli"] + seconds["untangle"]


def _load(source: ClipSource, mapping, stride: int) -> LoadedClip:
    return load_pair(source.file_a, source.file_b, mapping, stride=stride, name=source.name)


def _load_and_describe(source: ClipSource, mapping, stride: int, threshold: float, max_chunks: int):
    """A worker's task for one clip: (the loaded clip, its (table, seconds) or None). A clip of
    at most ``max_chunks`` chunks is described here too (describe batches by CHUNK frames, the
    same chunk boundaries as everywhere) and its positions dropped, so small clips never travel
    back and forth; a bigger one's positions go back for the main process to fan out.
    """
    clip = _load(source, mapping, stride)
    if -(-clip.n_rows // CHUNK) > max_chunks:
        return clip, None
    described = _describe_chunk(clip.pos_a, clip.pos_b, threshold)
    clip.pos_a = clip.pos_b = None
    return clip, described


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(1)


def _worker_init(parent: int) -> None:
    """Pool workers: leave Ctrl-C to the main process; exit if the main process dies; die at
    once on SIGTERM (the main process's terminate), whatever handler it inherited by fork."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


# A two-joint capture of two frames: enough to load the BVH and kinematics kernels.
_WARM_UP_BVH = (b"HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
                b"Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 2\n"
                b"Frame Time: 0.01\n0 0 0 0 0 0\n1 2 3 10 20 30\n")


def _warm_up() -> None:
    """Load the compiled kernels a clip needs (numba's first call in a process costs about
    half a second). Run in a thread while the sources are hashed; forked workers inherit
    the loaded kernels. Any failure is left for the real work to report."""
    try:
        from .bvh_io import parse_bvh
        from .descriptor import describe
        from .kinematics import forward_kinematics

        motion = parse_bvh(_WARM_UP_BVH)
        forward_kinematics(motion.skeleton, motion.frames)
        pos_a = np.linspace(0.0, 1.0, 2 * body.N_JOINTS * 3).reshape(2, body.N_JOINTS, 3)
        describe(pos_a, pos_a[:, ::-1] + 0.05)
    except Exception:
        pass


def _ready() -> int:
    return os.getpid()


def _start_pool(jobs: int) -> ProcessPoolExecutor:
    """The worker pool, its processes started now. On Linux they are forked, so they inherit
    this process's imports and loaded kernels (a spawned worker spends about a second on
    them); elsewhere they are spawned."""
    method = "fork" if sys.platform.startswith("linux") else "spawn"
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context(method),
                               initializer=_worker_init, initargs=(os.getpid(),))
    for _ in range(jobs):    # start the workers now, before any other thread (the bar's) exists
        pool.submit(_ready)
    return pool


def _stop_pool(pool: ProcessPoolExecutor, finished: bool) -> None:
    """After a finished run, let the idle workers exit while the index is written. Otherwise
    (Ctrl-C, or a failure with strict) what the workers are doing is lost anyway (only whole
    clips are staged): cancel what is queued, terminate them and wait."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    if not finished:
        for proc in processes:
            proc.terminate()
    pool.shutdown(wait=not finished, cancel_futures=True)


# ---------------------------------------------------------------------------------------
# Staging
# ---------------------------------------------------------------------------------------

def staging_dir(index_path: str | os.PathLike) -> Path:
    """The sibling folder where finished clips wait for the final write."""
    index_path = Path(index_path)
    return index_path.with_name(index_path.name + ".partial")


def _stage_key(sha_a: str, sha_b: str, params) -> str:
    text = json.dumps({"stage": STAGE_FORMAT, "sha256_a": sha_a, "sha256_b": sha_b, **params.as_dict()},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


@contextmanager
def _ctrl_c_held():
    """Hold a Ctrl-C (SIGINT) or SIGTERM that arrives inside the block until the block is done,
    then deliver it as it would have been. In the main thread only (signal handlers can be set
    only there, and only the main thread receives KeyboardInterrupt); elsewhere a no-op.

    Why: a KeyboardInterrupt raised inside numpy's zip writer, while it closes an entry,
    leaves the entry open; the writer's own clean-up then raises ValueError instead, and the
    ZipFile's finaliser later prints a traceback, so the command died with exit 1 and a
    traceback instead of its one-line message and 130. The writes held are a few ms long.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    fallback = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}
    previous = {}
    for signum in fallback:
        before = signal.signal(signum, lambda signum, frame: received.append((signum, frame)))
        previous[signum] = fallback[signum] if before is None else before  # None: set outside Python
    try:
        yield
    finally:
        for signum, before in previous.items():
            signal.signal(signum, before)
        if received:
            signum, frame = received[0]
            before = previous[signum]
            if callable(before):
                before(signum, frame)
            elif before == signal.SIG_DFL:
                signal.raise_signal(signum)
            # SIG_IGN: ignored, as it would have been


def _write_stage(folder: Path, key: str, table, meta: dict[str, Any]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    with _ctrl_c_held(), replaced_atomically(folder / f"{key}.npz") as tmp, open(tmp, "wb") as fh:
        np.savez(fh, offsets=table.offsets, path_pair=table.path_pair, kind=table.kind,
                 twist=table.twist, gli=table.gli, weight=table.weight, pose=table.pose,
                 meta=np.array(json.dumps(meta, sort_keys=True)))


def _read_stage(folder: Path, key: str):
    """(table, meta) of a staged clip, or None when absent or unreadable."""
    from .tanglelist import TangleTable

    path = folder / f"{key}.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            table = TangleTable(offsets=z["offsets"].astype(np.int64), path_pair=z["path_pair"].astype(np.uint8),
                                kind=z["kind"].astype(np.uint8), twist=z["twist"].astype(np.uint8),
                                gli=z["gli"].astype(np.float64), weight=z["weight"].astype(np.float64),
                                pose=z["pose"].astype(np.uint8))
            meta = json.loads(str(z["meta"]))
        if table.offsets[-1] != len(table.gli):
            return None
        return table, meta
    except Exception:    # a damaged staged file is only a lost cache entry
        return None


# ---------------------------------------------------------------------------------------
# The build
# ---------------------------------------------------------------------------------------

def _skeleton_map(skeleton_map) -> tuple[dict[str, str] | None, str]:
    """(mapping dict or None, its canonical JSON for the build parameters)."""
    if skeleton_map is None:
        return None, ""
    if isinstance(skeleton_map, Mapping):
        mapping = {str(k): v for k, v in skeleton_map.items()}
    else:
        from .skeleton import load_mapping
        mapping = load_mapping(Path(skeleton_map))
    return mapping, json.dumps(mapping, sort_keys=True, separators=(",", ":"))


def _check_args(sources, jobs, stride, threshold) -> None:
    if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
        raise InputError(f"stride must be a positive integer, got {stride!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise InputError(f"jobs must be a positive integer, got {jobs!r}")
    if not (isinstance(threshold, (int, float, np.floating)) and np.isfinite(threshold) and threshold > 0):
        raise InputError(f"threshold must be a positive number, got {threshold!r}")
    names = [s.name for s in sources]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise PairingError(f"duplicate clip names: {', '.join(dup)}")


class _Entry(NamedTuple):
    """A clip of the index to write: its ClipRecord fields, TangleTable and file frame numbers."""

    fields: dict[str, Any]
    table: Any
    frames: np.ndarray


class _Job:
    """One clip to compute: its source, hashes, staging key, expected frames, results."""

    def __init__(self, source: ClipSource, sha_a: str, sha_b: str, key: str, expected: int):
        self.source, self.sha_a, self.sha_b, self.key, self.expected = source, sha_a, sha_b, key, expected
        self.loaded: LoadedClip | None = None
        self.parts: dict[int, Any] = {}
        self.n_chunks = 0

    def chunks(self) -> list[tuple[int, int]]:
        n = self.loaded.n_rows
        return [(c0, min(n, c0 + CHUNK)) for c0 in range(0, n, CHUNK)]


def build_params(index_path: str | os.PathLike, stride: int | None = None,
                 threshold: float | None = None,
                 notice: Callable[[str], None] | None = None) -> tuple[int, float]:
    """(stride, threshold) for a build into ``index_path``: those given; for one left None,
    the existing index's (a rebuild keeps its parameters, so its clips stay reusable), or 1 /
    :data:`tangleidx.subtangles.DEFAULT_THRESHOLD` for a new index. A file there that is not a
    usable index counts as none (:func:`build_index` refuses to overwrite it, with the reason).
    ``notice`` receives one line naming the parameters kept from the existing index where they
    differ from a new index's (a rebuild would otherwise keep them silently)."""
    from .index import read_params
    from .subtangles import DEFAULT_THRESHOLD

    previous = None
    if (stride is None or threshold is None) and Path(index_path).exists():
        try:
            previous = read_params(index_path)
        except IndexFileError:
            previous = None
    kept = []
    if previous is not None and stride is None and previous.stride != 1:
        kept.append(f"stride {previous.stride}")
    if previous is not None and threshold is None and previous.threshold != DEFAULT_THRESHOLD:
        kept.append(f"threshold {previous.threshold:g}")
    if kept and notice is not None:
        notice(f"{index_path}: keeping the existing index's {' and '.join(kept)} (not given)")
    if stride is None:
        stride = previous.stride if previous is not None else 1
    if threshold is None:
        threshold = previous.threshold if previous is not None else DEFAULT_THRESHOLD
    return stride, threshold


def _params_change(old, new) -> str:
    """What differs between two IndexParams, for a notice: ``stride 1 -> 2, threshold ...``."""
    changes = []
    for field, label in (("stride", "stride"), ("threshold", "threshold"),
                         ("skeleton_map", "skeleton map"), ("tangleidx_version", "tangleidx version")):
        a, b = getattr(old, field), getattr(new, field)
        if a != b:
            if field == "skeleton_map":
                a, b = ("given" if a else "auto-detected"), ("given" if b else "auto-detected")
                if a == b:
                    a, b = "one", "another"
            changes.append(f"{label} {a:g} -> {b:g}" if field == "threshold" else f"{label} {a} -> {b}")
    return ", ".join(changes)


ProgressCallback = Callable[[int, int], None]


def build_index(sources: Sequence[ClipSource], index_path: str | os.PathLike, *, jobs: int = 1,
                stride: int = 1, skeleton_map: str | os.PathLike | Mapping[str, str] | None = None,
                strict: bool = False, prune: bool = False, threshold: float = 0.5,
                progress: ProgressCallback | None = None,
                warn: Callable[[str], None] | None = None,
                notice: Callable[[str], None] | None = None) -> BuildReport:
    """Index ``sources`` into ``index_path`` (created or updated); see the module docstring.

    Parameters
    ----------
    sources : the clips (unique names).
    index_path : the HDF5 index file.
    jobs : worker processes (1 = in this process).
    stride : index every ``stride``-th frame of each clip.
    skeleton_map : TOML/JSON map file or dict (canonical -> source joint), for both files of
        every clip; None detects the mapping per file.
    strict : raise the first bad clip's error instead of skipping it.
    prune : drop old clips whose names are not among ``sources``.
    threshold : |GLI| threshold of a subtangle.
    progress : called as ``progress(frames done, frames in total)`` while clips are described
        (the total is corrected as files are parsed); None (or False) for none.
    warn : receives one line per problem (they are in ``BuildReport.warnings`` too).
    notice : receives one line when a parameter differs from the existing index's, so that
        its clips are all indexed again.
    """
    from . import __version__
    from .fsutil import stale_temp_files
    from .index import ClipRecord, IndexParams, open_index, write_index

    t_start = time.perf_counter()
    sources = list(sources)
    _check_args(sources, jobs, stride, threshold)
    progress = progress if callable(progress) else None
    index_path = Path(index_path)
    report = BuildReport(index_path=index_path)

    def note(message: str) -> None:
        report.warnings.append(message)
        if warn is not None:
            warn(message)

    def problem(exc: TangleIdxError) -> None:
        if strict:
            raise exc
        note(str(exc))

    mapping, map_json = _skeleton_map(skeleton_map)
    params = IndexParams(threshold=float(threshold), stride=int(stride), tangleidx_version=__version__,
                         skeleton_map=map_json)
    staging = staging_dir(index_path)
    for leftover in stale_temp_files(index_path):
        try:
            leftover.unlink()
        except OSError:
            pass

    # The old index, if any: its clips and their descriptors.
    old = None
    if index_path.exists():
        try:
            old = open_index(index_path)
            old.load()
        except IndexFileError as exc:
            if old is not None:
                old.close()
            raise IndexFileError(f"{str(exc).split(': ', 1)[-1]}; not overwriting it", index_path) from None
        old.close()
    old_by_name = {c.name: c for c in old.clips} if old is not None else {}
    old_usable = old is not None and old.params == params
    if old is not None and not old_usable and old.clips and notice is not None:
        n = len(old.clips)
        notice(f"{index_path}: {_params_change(old.params, params)}: the {n} clip{'s' if n != 1 else ''} "
               f"of the existing index {'are' if n != 1 else 'is'} indexed again")

    # The kernels load in a thread while the sources are hashed on two more (hashlib releases the GIL).
    warm_up = threading.Thread(target=_warm_up, name="tangleidx-warm-up", daemon=True)
    warm_up.start()

    # Hash every source and decide: reuse, resume from staging, or compute.
    entries: dict[str, _Entry] = {}
    jobs_todo: list[_Job] = []
    source_names = {s.name for s in sources}
    t0 = time.perf_counter()
    hashed = _hash_sources(sources)
    report.timings["hash"] += time.perf_counter() - t0
    for src, (found_a, found_b) in zip(sources, hashed):
        bad = next((x for x in (found_a, found_b) if isinstance(x, OSError)), None)
        if bad is not None:
            problem(BVHError(f"cannot read the file: {bad.strerror or bad}", bad.filename or src.file_a))
            report.skipped += 1
            continue
        (sha_a, peek_a), (sha_b, peek_b) = found_a, found_b
        base = {"name": src.name, "file_a": str(src.file_a), "file_b": str(src.file_b),
                "sha256_a": sha_a, "sha256_b": sha_b}
        oc = old_by_name.get(src.name)
        if old_usable and oc is not None and (oc.sha256_a, oc.sha256_b) == (sha_a, sha_b):
            rows = np.arange(oc.first_row, oc.first_row + oc.n_indexed)
            rec = {**asdict(oc), **base}
            entries[src.name] = _Entry(rec, old.table.take(rows), old.frame_number[rows])
            report.reused += 1
            continue
        key = _stage_key(sha_a, sha_b, params)
        staged = _read_stage(staging, key)
        if staged is not None:
            table, meta = staged
            entries[src.name] = _Entry({**meta, **base}, table, np.arange(table.n_frames, dtype=np.int64) * stride)
            report.resumed += 1
            continue
        expected = -(-min(peek_a or 0, peek_b or 0) // stride)
        jobs_todo.append(_Job(src, sha_a, sha_b, key, expected))

    # Compute what is left, staging each finished clip.
    if jobs_todo:
        warm_up.join()      # loaded before the work starts, and before workers are forked
        _compute(jobs_todo, mapping, params, staging, jobs, progress, report, problem, note, entries)

    # Old clips not among the sources: kept unless pruned; failed sources drop their entry.
    for name, oc in old_by_name.items():
        if name in entries:
            continue
        if name in source_names or prune:
            report.dropped += 1
            continue
        if not old_usable:
            note(f"{index_path}: clip {name!r} was built with other parameters and its files are not among "
                 f"this build's sources: dropping it (pass its files to re-index it)")
            report.dropped += 1
            continue
        rows = np.arange(oc.first_row, oc.first_row + oc.n_indexed)
        entries[name] = _Entry(asdict(oc), old.table.take(rows), old.frame_number[rows])
        report.kept += 1

    if not entries:
        raise InputError(f"nothing to index: {report.skipped} clip(s) skipped, none left", index_path)

    names = sorted(entries)
    records = [ClipRecord(**{**entries[n].fields, "first_row": 0}) for n in names]
    report.clips = len(records)
    report.frames = int(sum(r.n_indexed for r in records))
    unchanged = (old_usable and report.indexed == 0 and report.resumed == 0 and report.dropped == 0
                 and [c.name for c in old.clips] == names
                 and all(r == ClipRecord(**{**asdict(oc), "first_row": 0})
                         for r, oc in zip(records, old.clips)))
    old = None                # the old index's arrays: what is kept of them is in ``entries``
    if not unchanged:
        t0 = time.perf_counter()
        table, frame_number = _join_clips(entries, names)
        write_index(index_path, records, table, params, frame_number=frame_number)
        report.timings["write"] = time.perf_counter() - t0
        report.written = True
    if staging.exists():
        shutil.rmtree(staging, ignore_errors=True)
    report.seconds = time.perf_counter() - t_start
    return report


def _join_clips(entries: dict[str, _Entry], names: list[str]):
    """(TangleTable, frame numbers) of the clips ``entries[name]`` in ``names`` order, taking
    each clip out of ``entries`` as it is copied: the clips and the whole are never all held at
    once (the output's pages fill as the clips' are freed)."""
    from .tanglelist import TangleTable

    n_frames = sum(entries[n].table.n_frames for n in names)
    n_elements = sum(entries[n].table.n_elements for n in names)
    offsets = np.empty(n_frames + 1, dtype=np.int64)
    offsets[0] = 0
    columns = {"path_pair": np.uint8, "kind": np.uint8, "twist": np.uint8, "gli": np.float64, "weight": np.float64}
    out = {name: np.empty(n_elements, dtype=dtype) for name, dtype in columns.items()}
    frame_number = np.empty(n_frames, dtype=np.int64)
    pose = np.empty((n_frames,) + entries[names[0]].table.pose.shape[1:] if names else (0, 0), dtype=np.uint8)
    f = e = 0
    for name in names:
        _, clip, numbers = entries.pop(name)
        nf, ne = clip.n_frames, clip.n_elements
        offsets[f + 1:f + nf + 1] = clip.offsets[1:] + e
        for column, array in out.items():
            array[e:e + ne] = getattr(clip, column)
        frame_number[f:f + nf] = numbers
        pose[f:f + nf] = clip.pose
        f, e = f + nf, e + ne
        del clip, numbers
    return (TangleTable(offsets, out["path_pair"], out["kind"], out["twist"], out["gli"], weight=out["weight"],
                        pose=pose if names else None), frame_number)


def _record_meta(job: _Job) -> dict[str, Any]:
    d = job.loaded
    return {"frame_time": float(d.frame_time), "n_frames_a": int(d.n_frames_a), "n_frames_b": int(d.n_frames_b),
            "n_frames": int(d.n_frames), "n_indexed": int(d.n_rows), "mapping_a": d.mapping_a,
            "mapping_b": d.mapping_b, "length_unit": d.length_unit}


class _Progress:
    """Frames done / in total, passed on to the caller's ``progress(done, total)``."""

    def __init__(self, callback: ProgressCallback | None, total: int):
        self.callback, self.done, self.total = callback, 0, total
        self._tell()

    def _tell(self) -> None:
        if self.callback is not None:
            self.callback(self.done, self.total)

    def update(self, frames: int) -> None:
        self.done += frames
        self._tell()

    def resize(self, change: int) -> None:
        self.total = max(0, self.total + change)
        self._tell()


def _compute(todo: list[_Job], mapping, params, staging: Path, jobs: int, progress: ProgressCallback | None,
             report: BuildReport, problem, note, entries: dict[str, _Entry]) -> None:
    """Load and describe the clips of ``todo``; stage and record each finished one."""
    from .tanglelist import TangleTable

    n_chunks = sum(max(1, -(-j.expected // CHUNK)) for j in todo)
    jobs = min(jobs, n_chunks)      # a worker without a chunk would only cost its start
    pool = _start_pool(jobs) if jobs > 1 else None
    pool_done = False
    bar = _Progress(progress, sum(j.expected for j in todo))

    def loaded(job: _Job, clip: LoadedClip) -> None:
        job.loaded = clip
        report.timings["parse"] += clip.parse
        report.timings["kinematics"] += clip.kinematics
        if clip.n_rows != job.expected:   # the Frames: peek was off (or the pair is shorter): fix the total
            bar.resize(clip.n_rows - job.expected)
            job.expected = clip.n_rows
        if clip.n_frames_a != clip.n_frames_b:
            note(f"{job.source.file_a}: {clip.n_frames_a} frames, but {clip.n_frames_b} in "
                 f"{job.source.file_b}: indexing the first {clip.n_frames} of clip {job.source.name!r}")

    def failed(job: _Job, exc: TangleIdxError) -> None:
        bar.resize(-job.expected)
        report.skipped += 1
        problem(exc)

    def finished(job: _Job) -> None:
        table = TangleTable.concatenate([job.parts[i] for i in range(len(job.parts))])
        job.parts = {}        # the chunks' tables: the clip's is all that is kept
        meta = _record_meta(job)
        _write_stage(staging, job.key, table, meta)
        base = {"name": job.source.name, "file_a": str(job.source.file_a), "file_b": str(job.source.file_b),
                "sha256_a": job.sha_a, "sha256_b": job.sha_b}
        entries[job.source.name] = _Entry({**meta, **base}, table,
                                    np.arange(table.n_frames, dtype=np.int64) * params.stride)
        report.indexed += 1
        report.frames_indexed += table.n_frames
        job.loaded = None     # free the positions

    try:
        if pool is None:
            for job in todo:
                try:
                    clip = _load(job.source, mapping, params.stride)
                except TangleIdxError as exc:
                    failed(job, exc)
                    continue
                loaded(job, clip)
                for i, (c0, c1) in enumerate(job.chunks()):
                    table, sec = _describe_chunk(clip.pos_a[c0:c1], clip.pos_b[c0:c1], params.threshold)
                    job.parts[i] = table
                    _add_describe_time(report.timings, sec)
                    bar.update(c1 - c0)
                finished(job)
        else:
            _compute_pool(pool, jobs, todo, mapping, params, report, bar, loaded, failed, finished)
            pool_done = True
    finally:
        if pool is not None:
            _stop_pool(pool, pool_done)


def _compute_pool(pool, jobs, todo, mapping, params, report, bar, loaded, failed, finished) -> None:
    """Fan ``todo`` out over ``pool``'s workers; on any exception the caller's
    :func:`_stop_pool` terminates them."""
    pending_loads = list(todo)
    running: dict[Future, tuple[str, _Job, int]] = {}
    in_memory = 0            # clips loaded whose chunks are not all done (bounds memory)

    def top_up() -> None:
        loads_running = sum(1 for kind, _, _ in running.values() if kind == "load")
        while pending_loads and in_memory + loads_running < jobs + 1:
            job = pending_loads.pop(0)
            f = pool.submit(_load_and_describe, job.source, mapping, params.stride, params.threshold,
                            SMALL_CLIP_CHUNKS)
            running[f] = ("load", job, -1)
            loads_running += 1

    top_up()
    while running:
        done, _ = wait(list(running), return_when=FIRST_COMPLETED)
        for fut in done:
            kind, job, i = running.pop(fut)
            if kind == "load":
                try:
                    clip, described = fut.result()
                except TangleIdxError as exc:
                    failed(job, exc)
                    continue
                loaded(job, clip)
                if described is not None:        # a small clip, described by the worker
                    table, sec = described
                    job.parts = {0: table}
                    _add_describe_time(report.timings, sec)
                    bar.update(clip.n_rows)
                    finished(job)
                    continue
                in_memory += 1
                chunks = job.chunks()
                job.n_chunks = len(chunks)
                for ci, (c0, c1) in enumerate(chunks):
                    f = pool.submit(_describe_chunk, clip.pos_a[c0:c1], clip.pos_b[c0:c1],
                                    params.threshold)
                    running[f] = ("chunk", job, ci)
            else:
                table, sec = fut.result()
                job.parts[i] = table
                _add_describe_time(report.timings, sec)
                bar.update(table.n_frames)
                if len(job.parts) == job.n_chunks:
                    finished(job)
                    in_memory -= 1
        top_up()
