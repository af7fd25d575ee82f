"""Benchmark 4: builds on a Dask cluster and queries over many index files (docs/CLUSTER.md).

In: a capture folder from :func:`synthetic.write_capture` of 10^5 frames (quick: 10^4), and a
synthetic index of 10^6 frames (quick: 10^5) with the same frames split into ten index files
by clip (clips in name order, so the split holds contiguous ranges of rows). Out:

* build: wall time of ``tangleidx build -q`` with ``--scheduler local:2`` (a LocalCluster
  started and stopped by the command) and with ``--scheduler tcp://...`` of a LocalCluster of
  two worker processes already running, against ``--jobs 2`` (the baseline) in the same run;
  target: within 1.25x of it. The three indexes are checked equal, array for array.
* query: a batch of 20 top-10 queries (with --swap) over the ten files, in this process (each
  file loaded once for the batch, then released) and on the running cluster (each file kept
  loaded by its worker; first and second batch), against the same batch on the one big index
  (loaded once); target: within 2x, and the same hits (checked).

Needs the ``dask`` extra; without it the benchmark says so and gives no table.
"""

from __future__ import annotations

import logging
import shutil
import sys
import tempfile
import time
from pathlib import Path

from common import ROOT, Table, log, python_env, run_measured, verdict
from synthetic import write_capture, write_synthetic_index

BUILD_TARGET = 1.25
QUERY_TARGET = 2.0
MEMBERS = 10
QUERIES = 20
K = 10


def _clean(index: Path) -> None:
    for p in (index, index.with_name(index.name + ".partial")):
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()


def _build(capture: Path, index: Path, extra: list[str]) -> float:
    _clean(index)
    cmd = [sys.executable, "-m", "tangleidx_cli.main", "build", str(capture), "-o", str(index), "-q", *extra]
    res = run_measured(cmd, cwd=ROOT, env=python_env())
    if res.returncode != 0:
        raise RuntimeError(f"build {' '.join(extra)} failed ({res.returncode}): {res.stderr[-2000:]}")
    return res.seconds


def _same_arrays(a: Path, b: Path) -> bool:
    import h5py
    import numpy as np

    def arrays(path):
        out = {}
        with h5py.File(path, "r") as f:
            f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
        return out

    x, y = arrays(a), arrays(b)
    return x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)


def _split(whole: Path, folder: Path, parts: int) -> list[Path]:
    """``parts`` index files holding consecutive clips of ``whole`` (same params and arrays)."""
    import dataclasses

    import numpy as np

    from tangleidx.index import open_index, write_index

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    with open_index(whole) as idx:
        idx.load()
        bounds = np.linspace(0, idx.n_clips, parts + 1).astype(int)
        for i, (c0, c1) in enumerate(zip(bounds[:-1], bounds[1:])):
            clips = idx.clips[c0:c1]
            rows = np.arange(clips[0].first_row, clips[-1].first_row + clips[-1].n_indexed)
            first = clips[0].first_row
            records = [dataclasses.replace(c, first_row=c.first_row - first) for c in clips]
            path = folder / f"part{i:02d}.h5"
            write_index(path, records, idx.table.take(rows), idx.params, frame_number=idx.frame_number[rows])
            out.append(path)
    return out


def run(quick: bool, results: dict) -> list[Table]:
    try:
        import distributed
    except ImportError:
        log("cluster: dask is not installed (pip install 'tangleidx[dask]'): skipped")
        return []
    import numpy as np

    from tangleidx.archive import Archive
    from tangleidx.cluster import connect

    n_build = 10_000 if quick else 100_000
    n_query = 100_000 if quick else 1_000_000
    res = results.setdefault("cluster", {})
    build = Table("Build on a Dask cluster: `tangleidx build -q` in a child process",
                  ["frames", "how", "wall s", "vs --jobs 2", "same index", f"target {BUILD_TARGET}x"])
    query = Table(f"Query over {MEMBERS} index files: a batch of {QUERIES} REFs (CLIP:FRAME), top-{K} with --swap",
                  ["frames", "how", "seconds", "ms / query", "vs one index", "same hits", f"target {QUERY_TARGET}x"])
    with tempfile.TemporaryDirectory(prefix="tangleidx-bench-cluster-") as tmp, \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                     silence_logs=logging.CRITICAL) as running:
        tmp = Path(tmp)
        address = running.scheduler_address
        # Every kernel the builds and queries use compiled into the benchmarks' cache first, so
        # that no row pays for compiling them.
        log("cluster: warm-up build and query of the samples")
        _build(ROOT / "sample_bvh", tmp / "warm.h5", ["--jobs", "1"])
        with Archive([tmp / "warm.h5"]) as warm:
            warm.search([warm.index(0).table.take([0])], k=K, swap=True)
        capture = tmp / "capture"
        log(f"cluster: writing a capture of {n_build} frames")
        write_capture(capture, n_build, 1_250 if quick else 2_500, seed=n_build)
        runs = {}
        for how, extra in (("--jobs 2", ["--jobs", "2"]), ("--scheduler local:2", ["--scheduler", "local:2"]),
                           ("--scheduler tcp:// (running, 2 workers)", ["--scheduler", address])):
            log(f"cluster: build of {n_build} frames, {how}")
            index = tmp / f"build_{len(runs)}.h5"
            runs[how] = (_build(capture, index, extra), index)
        base, base_index = runs["--jobs 2"]
        for how, (seconds, index) in runs.items():
            same = _same_arrays(index, base_index)
            ratio = seconds / base
            build.add(n_build, how, seconds, f"{ratio:.2f}x", "yes" if same else "NO",
                      "" if how == "--jobs 2" else verdict(ratio, BUILD_TARGET, higher_is_better=False))
            res[f"build_{how}"] = {"seconds": seconds, "ratio": ratio, "same": same}
        shutil.rmtree(capture)

        log(f"cluster: a synthetic index of {n_query} frames, split into {MEMBERS}")
        whole = tmp / "whole.h5"
        write_synthetic_index(whole, n_query, seed=7)
        parts = _split(whole, tmp / "parts", MEMBERS)
        rows = np.linspace(0, n_query - 1, QUERIES).astype(int)
        with Archive([whole]) as one:
            idx = one.index(0)
            refs = [f"{idx.clips[int(idx.frame_clip[r])].name}:{int(idx.frame_number[r])}" for r in rows]

        def timed(archive):
            t0 = time.perf_counter()          # REFs resolved (their index read) and searched, as `query` does
            answered = archive.query(refs, k=K, swap=True)
            return time.perf_counter() - t0, [[(h.clip, h.frame, h.similarity) for h in hs] for _, hs in answered]

        base_s, want = timed(Archive([whole]))       # loads the index, searches the batch
        rows_out = [("one index (loaded once)", base_s, want)]
        rows_out.append((f"{MEMBERS} files, in this process", *timed(Archive(parts))))
        with connect(address) as client:
            on_cluster = Archive(parts, client=client)
            rows_out.append((f"{MEMBERS} files on the cluster, first batch", *timed(on_cluster)))
            rows_out.append((f"{MEMBERS} files on the cluster, next batch", *timed(on_cluster)))
        for how, seconds, got in rows_out:
            ratio = seconds / base_s
            query.add(n_query, how, seconds, 1000 * seconds / QUERIES, f"{ratio:.2f}x",
                      "yes" if got == want else "NO",
                      "" if how.startswith("one") else verdict(ratio, QUERY_TARGET, higher_is_better=False))
            res[f"query_{how}"] = {"seconds": seconds, "ratio": ratio, "same": got == want}
    build.note = ("Baseline: --jobs 2 in the same run. local:2 includes starting and stopping the LocalCluster "
                  "(worker processes importing tangleidx and loading its kernels); the running cluster's "
                  "workers were started before and had loaded nothing.")
    query.note = ("Each row opens its own Archive and resolves the REFs itself: 'one index' and 'in this "
                  "process' read the files for the batch (one member in memory at a time, each read at most "
                  "twice: the REFs' own files first, then the others with the k-th best so far as a floor); "
                  "on the cluster the first batch has each worker read its five files, the next reuses them.")
    return [build, query]
