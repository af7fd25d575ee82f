"""Builds and queries on a real Dask cluster (a LocalCluster of two worker processes, shared by
the module): the index equals the one of --jobs 1, array for array; bad files are reported as
locally; a worker killed mid-build and a killed client change nothing in the end; the archive's
query on the workers equals the one in this process; one-line errors without dask or a
scheduler.

Skipped when dask.distributed is not installed (pip install 'tangleidx[dask]')."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from clitools import one_line_error, run, tangleidx_executable
from tangleidx.build import CHUNK, SMALL_CLIP_CHUNKS, build_index, staging_dir
from tangleidx.bvh_io import Motion, read_bvh, write_bvh
from tangleidx.pairing import find_pairs

REPO = Path(__file__).resolve().parents[1]
BIG = SMALL_CLIP_CHUNKS * CHUNK + 400      # frames: a clip whose chunks are tasks of their own
SMALL = ("apart", "handshake", "headlock_b", "hug", "piggyback", "walk_assist")


def content(path: Path) -> dict[str, np.ndarray]:
    """Every dataset of an index file (the arrays), by name."""
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def assert_same_arrays(a: Path, b: Path) -> None:
    ca, cb = content(a), content(b)
    assert ca.keys() == cb.keys()
    for name in ca:
        assert np.array_equal(ca[name], cb[name]), name      # bit for bit: the same computation


def _tiled(motion: Motion, n: int) -> Motion:
    reps = -(-n // len(motion.frames))
    return Motion(motion.skeleton, np.concatenate([motion.frames] * reps)[:n], motion.frame_time)


@pytest.fixture(scope="module")
def client():
    pytest.importorskip("distributed", reason="dask is not installed (pip install 'tangleidx[dask]')")
    from tangleidx.cluster import connect

    with connect("local:2") as c:
        yield c


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> Path:
    """A clip of BIG frames (tiled sample) and six sample clips as they are."""
    folder = tmp_path_factory.mktemp("capture")
    for name in ("headlock",):
        for role in "AB":
            write_bvh(folder / f"big_{name}_{role}.bvh", _tiled(read_bvh(REPO / "sample_bvh" / f"{name}_{role}.bvh"), BIG))
    for name in SMALL:
        for role in "AB":
            (folder / f"{name}_{role}.bvh").write_bytes((REPO / "sample_bvh" / f"{name}_{role}.bvh").read_bytes())
    return folder


@pytest.fixture(scope="module")
def reference(capture, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ref") / "jobs1.h5"
    build_index(find_pairs(capture), path, jobs=1, progress=False)
    return path


def test_cluster_build_equals_jobs_1(client, capture, reference, tmp_path):
    from tangleidx.cluster import DaskExecutor

    path = tmp_path / "cluster.h5"
    seen: list[tuple[int, int]] = []
    report = build_index(find_pairs(capture), path, executor=DaskExecutor(client),
                         progress=lambda done, total: seen.append((done, total)))
    assert report.indexed == 1 + len(SMALL) and report.frames == BIG + sum(
        read_bvh(capture / f"{n}_A.bvh").frames.shape[0] for n in SMALL)
    assert_same_arrays(path, reference)
    # progress over frames as the results come back: rising to all of them, in several steps
    done = [d for d, _ in seen]
    assert done == sorted(done) and seen[-1] == (report.frames, report.frames)
    assert len(set(done)) > 1 + len(SMALL)          # the big clip's chunks count one by one
    # The command re-uses every clip (by content hash) and leaves the index as it is. (The
    # command's own cluster build is in test_killed_client_then_rerun, --upload in the bad-file test.)
    again = run(["build", capture, "-o", path, "--scheduler", client.scheduler.address])
    assert again.exit_code == 0 and "(0 indexed, 7 reused;" in again.stdout, again.stdout
    assert "index unchanged" in again.stdout


def _bad_capture(folder: Path) -> Path:
    folder.mkdir()
    for name in ("hug", "apart"):
        for role in "AB":
            (folder / f"{name}_{role}.bvh").write_bytes((REPO / "sample_bvh" / f"{name}_{role}.bvh").read_bytes())
    text = (REPO / "sample_bvh" / "headlock_A.bvh").read_text()
    head, motion = text.split("MOTION", 1)
    lines = motion.splitlines()
    lines[5] = lines[5].replace(lines[5].split()[3], "oops", 1)        # a value that is not a number
    (folder / "broken_A.bvh").write_text(head + "MOTION" + "\n".join(lines) + "\n")
    (folder / "broken_B.bvh").write_bytes((REPO / "sample_bvh" / "headlock_B.bvh").read_bytes())
    m = read_bvh(REPO / "sample_bvh" / "handshake_B.bvh")
    (folder / "clock_A.bvh").write_bytes((REPO / "sample_bvh" / "handshake_A.bvh").read_bytes())
    write_bvh(folder / "clock_B.bvh", Motion(m.skeleton, m.frames, m.frame_time * 2))   # another clock
    return folder


def test_bad_files_reported_as_locally(client, tmp_path):
    from tangleidx.cluster import DaskExecutor
    from tangleidx.errors import TangleIdxError

    folder = _bad_capture(tmp_path / "bad")
    sources = find_pairs(folder)
    local, remote, uploaded = [], [], []
    build_index(sources, tmp_path / "l.h5", jobs=1, progress=False, warn=local.append)
    build_index(sources, tmp_path / "r.h5", executor=DaskExecutor(client), progress=False, warn=remote.append)
    build_index(sources, tmp_path / "u.h5", executor=DaskExecutor(client, upload=True), progress=False,
                warn=uploaded.append)
    assert len(local) == 2 and any("broken_A.bvh" in m for m in local) and any("clock" in m for m in local)
    # the same lines, naming the same files (in the order the clips came back)
    assert sorted(remote) == sorted(local) and sorted(uploaded) == sorted(local)
    assert_same_arrays(tmp_path / "r.h5", tmp_path / "l.h5")
    with pytest.raises(TangleIdxError) as here:
        build_index(sources, tmp_path / "s1.h5", jobs=1, strict=True, progress=False)
    with pytest.raises(TangleIdxError) as there:
        build_index(sources, tmp_path / "s2.h5", executor=DaskExecutor(client, upload=True), strict=True,
                    progress=False)
    # strict: the first failure to come back, the same exception as the local build's for that clip
    assert str(here.value) == local[0] and str(there.value) in local
    assert type(there.value).__name__ in ("BVHError", "PairingError")
    # The command: one warning line per bad clip, no traceback; --strict: one error line, exit 2.
    result = run(["build", folder, "-o", tmp_path / "c.h5", "-q", "--scheduler", client.scheduler.address])
    assert result.exit_code == 0
    assert result.stderr.count("tangleidx: warning: ") == 2 and "Traceback" not in result.stderr
    strict = run(["build", folder, "-o", tmp_path / "c2.h5", "-q", "--strict", "--scheduler",
                  client.scheduler.address])
    line = one_line_error(strict)
    assert line.removeprefix("tangleidx: error: ") in local


def test_killed_client_then_rerun(client, capture, reference, tmp_path):
    from tangleidx.verify import verify

    exe = tangleidx_executable()
    path = tmp_path / "i.h5"
    staging = staging_dir(path)
    proc = subprocess.Popen([exe, "build", str(capture), "-o", str(path), "-q", "--scheduler",
                             client.scheduler.address], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (staging.is_dir() and any(staging.glob("*.npz"))):
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    proc.kill()
    proc.wait()
    assert not path.exists()          # no index yet: the killed client wrote none
    again = run(["build", capture, "-o", path, "--scheduler", client.scheduler.address])
    assert again.exit_code == 0, again.stderr
    assert " resumed" in again.stdout                 # the clips staged before the kill were kept
    assert verify(path) == []
    assert_same_arrays(path, reference)
    assert not staging.exists()


def _worker_pids(client) -> dict[str, int]:
    return client.run(os.getpid)


def test_killed_worker_changes_nothing(client, capture, reference, tmp_path):
    from tangleidx.cluster import DaskExecutor

    path = tmp_path / "k.h5"
    staging = staging_dir(path)
    pids = _worker_pids(client)
    killed: list[tuple[str, int]] = []
    building = threading.Event()
    building.set()

    def killer() -> None:
        # As soon as one clip is done and a worker holds a task, kill that worker's process.
        while building.is_set() and not killed:
            if staging.is_dir() and any(staging.glob("*.npz")):
                busy = [w for w, tasks in client.processing().items() if tasks and w in pids]
                if busy:
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    killed.append((busy[0], len(list(staging.glob("*.npz")))))
                    return
            time.sleep(0.01)

    thread = threading.Thread(target=killer)
    thread.start()
    try:
        report = build_index(find_pairs(capture), path, executor=DaskExecutor(client), progress=False)
    finally:
        building.clear()
        thread.join()
    assert killed, "the build ended before a worker could be killed"
    assert killed[0][1] < report.indexed          # it died with clips still to do
    assert report.indexed == 1 + len(SMALL) and report.skipped == 0
    assert_same_arrays(path, reference)
    client.wait_for_workers(2, timeout=60)       # the nanny starts a new worker for the next tests


# ------------------------------------------------------------------------------------ query

@pytest.fixture(scope="module")
def parts(samples_dir, sample_index, tmp_path_factory):
    from test_archive import split_index

    sources = find_pairs(samples_dir)
    names = sorted(s.name for s in sources)
    return split_index(sample_index, tmp_path_factory.mktemp("parts"), [names[0::2], names[1::2]], sources)


def test_archive_query_on_workers_equals_local(client, parts, sample_index):
    from tangleidx.archive import Archive
    from tangleidx.index import open_index
    from tangleidx.search import search

    refs = ["headlock:40", "apart:3", "hug:30", "piggyback:11"]
    here = Archive(parts)
    want = here.search(here.resolve_many(refs), k=15, swap=True, exclude_own_clip=True)
    there = Archive(parts, client=client)
    got = there.search(there.resolve_many(refs), k=15, swap=True, exclude_own_clip=True)
    assert got == want
    with open_index(sample_index) as whole:          # and both equal the one index of all the clips
        for ref, hits in zip(refs, got):
            q = here.resolve(ref).query
            one = search(whole, q.table, k=15, swap=True, exclude_clip=q.clip)
            assert [(h.clip, h.frame, h.similarity) for h in hits] == [(h.clip, h.frame, h.similarity) for h in one]
    # each worker keeps the indexes it searched loaded
    held = client.run(lambda: sorted(__import__("tangleidx.cluster").cluster._OPEN_INDEXES))
    assert sorted(p for ps in held.values() for p in ps) == sorted(str(p.resolve()) for p in parts)
    # the command
    args = ["query", "--index", parts[0], "--index", parts[1], "-", "-k", "5", "--format", "json"]
    refs = "headlock:40\nhug:999\nhug:30\n"          # line 2: a frame out of range, found by a worker
    local = run(args, input=refs)
    remote = run([*args, "--scheduler", client.scheduler.address], input=refs)
    assert remote.exit_code == local.exit_code == 2, remote.stderr
    assert [json.loads(x) for x in remote.stdout.splitlines()] == [json.loads(x) for x in local.stdout.splitlines()]
    assert remote.stderr == local.stderr and "stdin line 2: REF 'hug:999': frame 999 is out of range" in local.stderr


# ----------------------------------------------------------------------------------- errors

def test_unreachable_scheduler(tmp_path, samples_dir):
    pytest.importorskip("distributed", reason="dask is not installed (pip install 'tangleidx[dask]')")
    with socket.socket() as s:          # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    result = run(["build", samples_dir, "-o", tmp_path / "x.h5", "--scheduler", f"tcp://127.0.0.1:{port}"])
    one_line_error(result, f"tcp://127.0.0.1:{port}", "cannot reach the Dask scheduler")
    assert not (tmp_path / "x.h5").exists()
    result = run(["build", samples_dir, "-o", tmp_path / "x.h5", "--scheduler", "local:two"])
    one_line_error(result, "local:two", "expected local:N")


def test_without_dask(monkeypatch, tmp_path, samples_dir, sample_index):
    monkeypatch.setitem(sys.modules, "distributed", None)      # `import distributed` fails
    result = run(["build", samples_dir, "-o", tmp_path / "x.h5", "--scheduler", "local:2"])
    one_line_error(result, "pip install 'tangleidx[dask]'")
    result = run(["query", sample_index, "hug:3", "--scheduler", "local:2"])
    one_line_error(result, "pip install 'tangleidx[dask]'")
    assert not (tmp_path / "x.h5").exists()
