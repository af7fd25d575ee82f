"""Builds and queries on a Dask cluster (the optional extra ``dask``: ``pip install 'tangleidx[dask]'``).

In: a scheduler address, ``tcp://HOST:PORT`` (a running ``dask scheduler`` and its ``dask
worker`` processes) or ``local:N`` (a ``LocalCluster`` of N worker processes started here and
stopped after), and the work: the clips of a build, or the members of an
:class:`~tangleidx.archive.Archive` and the queries. Out: the same index file as
``build_index(..., jobs=1)`` (:func:`build_on_cluster`), the same hits as
:meth:`Archive.search <tangleidx.archive.Archive.search>` (:func:`search_archive`).

Build. :class:`DaskExecutor` stands in for the build's process pool (the ``executor`` of
:func:`tangleidx.build.build_index`): each clip is loaded (and a small one described) by a
task on a worker, reading its files by path (``upload=True``: the client sends the files'
bytes with the task, for workers that do not see the capture folder); a big clip's chunks go
out as tasks of their own. Everything else stays with the client: hashing, re-use, staging of
finished clips, progress, writing the index. A task's failure comes back as the one-line error
the local build gives (a bad file's BVHError is re-raised as is, never with the worker's
traceback); a worker that dies has its tasks run again elsewhere by the scheduler, and only a
task whose workers died ``distributed.scheduler.allowed-failures`` times (3) fails its clip.

Query. :func:`search_archive` runs each member's search as one task on the worker assigned to
that member (round robin): the worker opens the index once and keeps it loaded between tasks
(a cache in the worker process, keyed by path, size and modification time), searches it for
every query of the batch and sends back only the top k of each. See docs/CLUSTER.md.
"""

from __future__ import annotations

import concurrent.futures
import logging
import os
import re
import socket
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .errors import TangleIdxError

DASK_MISSING = "the Dask cluster support is not installed: pip install 'tangleidx[dask]'"
CONNECT_TIMEOUT = 10.0        # seconds to reach a scheduler before giving up
_LOCAL = re.compile(r"^local:(\d+)$")


class ClusterError(TangleIdxError):
    """The cluster cannot be used (dask missing, scheduler unreachable, bad address) or a task
    failed there for a reason other than its input."""


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ClusterError(DASK_MISSING) from None
    return distributed


def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported."""
    try:
        _distributed()
    except ClusterError:
        return False
    return True


@contextmanager
def connect(scheduler: str, timeout: float = CONNECT_TIMEOUT) -> Iterator[Any]:
    """A ``distributed.Client`` of ``scheduler`` (``tcp://HOST:PORT``, ``HOST:PORT`` or
    ``local:N``), closed on exit (with the LocalCluster it started). ClusterError, one line,
    when dask is missing, the address is malformed or the scheduler cannot be reached."""
    distributed = _distributed()
    scheduler = str(scheduler).strip()
    local = _LOCAL.match(scheduler)
    cluster = None
    try:
        if local:
            n = int(local.group(1))
            if n < 1:
                raise ClusterError(f"{scheduler}: a local cluster needs at least one worker (local:N, N >= 1)")
            # One thread per worker process: the kernels use the cores through processes, as --jobs does.
            cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                               dashboard_address=None, silence_logs=logging.CRITICAL)
            client = distributed.Client(cluster, timeout=timeout)
        else:
            if scheduler.startswith("local"):
                raise ClusterError(f"{scheduler}: expected local:N (N worker processes on this machine)")
            client = _remote_client(distributed, scheduler, timeout)
    except ClusterError:
        if cluster is not None:
            cluster.close()
        raise
    except (OSError, TimeoutError, ValueError, RuntimeError) as exc:
        if cluster is not None:
            cluster.close()
        reason = " ".join(str(exc).split()) or type(exc).__name__
        what = "cannot start a local Dask cluster" if local else "cannot reach the Dask scheduler"
        raise ClusterError(f"{what}: {reason}", scheduler) from None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _remote_client(distributed, address: str, timeout: float):
    """A client of a running scheduler; the address checked first, so that a typo is named
    as such rather than waited for."""
    if "://" not in address:
        address = "tcp://" + address
    protocol, _, rest = address.partition("://")
    if protocol not in ("tcp", "tls", "ws", "wss", "inproc", "ucx") or not rest:
        raise ClusterError("not a scheduler address (expected tcp://HOST:PORT or local:N)", address)
    if protocol == "tcp":
        # A refused or unresolvable address fails at once here; the client would retry it
        # until its timeout before saying so.
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit():
            raise ClusterError("not a scheduler address (expected tcp://HOST:PORT or local:N)", address)
        try:
            socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
        except OSError as exc:
            raise ClusterError(f"cannot reach the Dask scheduler: {exc.strerror or exc}", address) from None
    # distributed's own logging of a failed connection is kept quiet (the one-line error says it all).
    logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    return distributed.Client(address, timeout=timeout, set_as_default=False)


def workers(client) -> list[str]:
    """Addresses of the workers now connected, sorted."""
    return sorted(client.scheduler_info().get("workers", {}))


# ----------------------------------------------------------------------------------------- build

def _one_line(exc: BaseException, what: str) -> BaseException:
    """The exception a task's failure becomes on the client: a TangleIdxError as it is (its
    message is already the one line the local build gives; the worker's traceback is
    dropped), anything else a ClusterError naming the task."""
    if isinstance(exc, TangleIdxError):
        return exc.with_traceback(None)
    if type(exc).__name__ == "KilledWorker":
        return ClusterError(f"{what}: the Dask workers running it died each time it was tried "
                            f"(out of memory?)")
    if isinstance(exc, concurrent.futures.CancelledError) or type(exc).__name__ == "CancelledError":
        return ClusterError(f"{what}: the task was cancelled on the cluster")
    text = " ".join(str(exc).split())
    return ClusterError(f"{what}: a Dask worker failed: {type(exc).__name__}" + (f": {text}" if text else ""))


def _describe_task(fn: Callable, args: tuple) -> str:
    source = next((a for a in args if hasattr(a, "file_a") and hasattr(a, "name")), None)
    if source is not None:
        return f"{source.file_a}: clip {source.name!r}"
    return f"task {getattr(fn, '__name__', fn)}"


def _load_uploaded(name: str, file_a: str, file_b: str, data_a: bytes, data_b: bytes, task: Callable,
                   *args: Any):
    """On a worker: ``task(source, *args)`` for a clip whose files came as bytes. They are
    written to a temporary folder under their own names and read from there; an error's
    message names the original paths, as it would have on the client."""
    from .sources import ClipSource

    with tempfile.TemporaryDirectory(prefix="tangleidx-upload-") as tmp:
        path_a = Path(tmp, "a", Path(file_a).name)
        path_b = Path(tmp, "b", Path(file_b).name)
        for path, data in ((path_a, data_a), (path_b, data_b)):
            path.parent.mkdir()
            path.write_bytes(data)
        try:
            return task(ClipSource(name, path_a, path_b), *args)
        except TangleIdxError as exc:
            text = str(exc).replace(str(path_a), file_a).replace(str(path_b), file_b)
            raise type(exc)(text) from None


class DaskExecutor:
    """The build's per-clip tasks on a Dask cluster, behind the process pool's ``submit``.

    ``submit(fn, *args)`` returns a ``concurrent.futures.Future`` completed when the task is
    (so the build's own loop waits on it as on the pool's); a failed task's exception is
    :func:`_one_line`. ``slots``: the cluster's worker threads (tasks in flight at a time).
    ``upload``: tasks whose first argument is a clip (a ClipSource) get its files' bytes.
    """

    def __init__(self, client, upload: bool = False):
        self.client = client
        self.upload = upload
        threads = client.nthreads()
        self.slots = max(1, sum(threads.values()))
        self._running: dict[Any, concurrent.futures.Future] = {}
        self._lock = threading.Lock()

    def submit(self, fn: Callable, *args: Any) -> concurrent.futures.Future:
        what = _describe_task(fn, args)
        if self.upload and args and hasattr(args[0], "file_a"):
            src = args[0]
            task_args = (src.name, str(src.file_a), str(src.file_b), Path(src.file_a).read_bytes(),
                         Path(src.file_b).read_bytes(), fn, *args[1:])
            remote = self.client.submit(_load_uploaded, *task_args, pure=False)
        else:
            remote = self.client.submit(fn, *args, pure=False)
        local: concurrent.futures.Future = concurrent.futures.Future()
        with self._lock:
            self._running[remote.key] = remote

        def done(f) -> None:
            with self._lock:
                self._running.pop(f.key, None)
            try:
                if f.status == "finished":
                    local.set_result(f.result())
                    return
                exc = f.exception() if f.status == "error" else concurrent.futures.CancelledError()
            except BaseException as raised:      # the result could not be fetched (lost worker, ...)
                exc = raised
            local.set_exception(_one_line(exc, what))

        remote.add_done_callback(done)
        return local

    def stop(self, finished: bool) -> None:
        """After a finished run nothing is left; otherwise (Ctrl-C, a strict failure) the tasks
        still queued or running are cancelled on the cluster."""
        with self._lock:
            remote = list(self._running.values())
            self._running.clear()
        if remote:
            try:
                self.client.cancel(remote)
            except Exception:       # the cluster may be gone already: nothing left to cancel
                pass


def build_on_cluster(sources: Sequence, index_path: str | os.PathLike, *, scheduler: str,
                     upload: bool = False, **build_args: Any):
    """:func:`tangleidx.build.build_index` with the per-clip work on the Dask cluster
    ``scheduler`` (see :func:`connect`); ``build_args`` as for build_index (``jobs`` is
    ignored: the cluster's workers do the work). Returns the BuildReport."""
    from .build import build_index

    from .build import load_kernels

    build_args.pop("jobs", None)
    with connect(scheduler) as client:
        executor = DaskExecutor(client, upload=upload)
        # Each worker loads the compiled kernels while the client hashes the files (the
        # futures are kept: a released one would be cancelled).
        executor.warming = [client.submit(load_kernels, workers=[w], pure=False) for w in workers(client)]
        return build_index(sources, index_path, executor=executor, **build_args)


# ----------------------------------------------------------------------------------------- query

_OPEN_INDEXES: dict[str, tuple[tuple[int, int], Any]] = {}     # in a worker: path -> (stamp, Index)
_OPEN_LOCK = threading.Lock()


def _worker_index(path: str):
    """The index at ``path`` loaded in this (worker) process, kept between tasks; reloaded
    when the file changed (size or modification time)."""
    from .index import open_index

    st = os.stat(path)
    stamp = (st.st_size, st.st_mtime_ns)
    with _OPEN_LOCK:
        cached = _OPEN_INDEXES.get(path)
        if cached is not None and cached[0] == stamp:
            return cached[1]
        index = open_index(path).load()
        index.close()          # every array is read: the file handle is not needed
        _OPEN_INDEXES[path] = (stamp, index)
        return index


def _search_members(members: list[tuple[str, list]], search_args: dict) -> list[list]:
    """A worker's task: for each (index path, jobs) of ``members``, for each (query id, query
    table, clip to exclude or None, min_similarity or None) of the jobs, the top k in that
    index, as plain Hits. The members are searched one after the other, and a query's floor
    rises to the k-th best similarity this task has found for it (k frames at or above it are
    known, so nothing below it can enter the top k; equal ones are kept for the merge)."""
    import heapq

    from .search import search

    k = int(search_args["k"])
    best: dict[int, list[float]] = {}        # query id -> the k best similarities found (a min-heap)
    out = []
    for path, jobs in members:
        index = _worker_index(path)
        lists = []
        for qid, table, exclude, floor in jobs:
            seen = best.setdefault(qid, [])
            if len(seen) == k:
                floor = seen[0] if floor is None else max(floor, seen[0])
            hits = search(index, table, exclude_clip=exclude, min_similarity=floor, **search_args)
            for h in hits:
                (heapq.heappush if len(seen) < k else heapq.heappushpop)(seen, h.similarity)
            lists.append(hits)
        out.append(lists)
    return out


def _resolve_member(path: str, texts: list[str]) -> list:
    """A worker's task: :func:`tangleidx.refs.resolve_ref` of each REF (naming clips of the
    index at ``path``, kept loaded as for the searches): the Query, or the TangleIdxError."""
    from .refs import resolve_ref

    index = _worker_index(path)
    out = []
    for text in texts:
        try:
            out.append(resolve_ref(index, text))
        except TangleIdxError as exc:
            out.append(exc)
    return out


def _member_worker(addresses: list[str], member: int) -> str:
    return addresses[member % len(addresses)]


def _run(future, what: str):
    try:
        return future.result()
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        raise _one_line(exc, what) from None


def resolve_on_cluster(archive, client, texts: dict[int, list[str]]) -> dict[int, list]:
    """For each member m of ``texts``, the Query (or TangleIdxError) of each of its REFs,
    resolved on the worker that holds m; all members at once."""
    addresses = workers(client)
    if not addresses:
        raise ClusterError("the Dask cluster has no workers")
    futures = {m: client.submit(_resolve_member, str(Path(archive.members[m].path).resolve()), list(refs),
                                workers=[_member_worker(addresses, m)], allow_other_workers=True, pure=False)
               for m, refs in texts.items()}
    return {m: _run(f, str(archive.members[m].path)) for m, f in futures.items()}


def search_archive(archive, client, jobs: dict[int, list], search_args: dict) -> dict[int, list]:
    """For each member m of ``archive`` in ``jobs``, the hits of each of its ``jobs[m]``
    (query id, query table, clip to exclude, min_similarity): one task per worker, searching
    the members assigned to it (see the module docstring); all workers at once."""
    addresses = workers(client)
    if not addresses:
        raise ClusterError("the Dask cluster has no workers")
    per_worker: dict[str, list[int]] = {}
    for m in jobs:
        per_worker.setdefault(_member_worker(addresses, m), []).append(m)
    futures = {}
    for where, members in per_worker.items():
        work = [(str(Path(archive.members[m].path).resolve()), jobs[m]) for m in members]
        futures[where] = client.submit(_search_members, work, dict(search_args), workers=[where],
                                       allow_other_workers=True, pure=False)
    out: dict[int, list] = {}
    for where, members in per_worker.items():
        what = ", ".join(str(archive.members[m].path) for m in members)
        for m, lists in zip(members, _run(futures[where], what)):
            out[m] = lists
    return out
