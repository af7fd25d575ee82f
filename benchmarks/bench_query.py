"""Benchmarks 3 and 4: top-10 query latency, and the footprint of the index and the query.

In: synthetic indexes of 10^4, 10^5, 10^6 frames (quick: 10^4, 10^5) made from the real
descriptors of the samples by perturbation (:func:`synthetic.write_synthetic_index`: clips of
120 fps-like sequences, GLIs jittered, elements dropped and duplicated, clips mixed), in the
real index format. Out: per size and mode (plain; --swap --mirror):

* warm latency: the best of several repeated searches in one process, per query, median and
  worst over the queries (tangled rows chosen at random);
* cold latency: a new process answering its first query -- the real CLI
  (``tangleidx query INDEX CLIP:FRAME -k 10 --format json``) end to end, and, inside
  :mod:`query_child`, imports / open / first search (which loads the elements);
* the baseline: a brute-force exact scan in this process
  (``tangleidx.distance.similarities`` over every frame, then the top 10 by similarity
  descending, row ascending), and the check that search returned the same rows with
  similarities within 1e-9;
* the growth exponent of warm latency in N (least-squares log-log slope);
* bytes per frame on disk and peak memory (ru_maxrss) of the query processes.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import ROOT, Table, log, loglog_slope, python_env, run_measured, verdict
from synthetic import source_tables, write_synthetic_index

K = 10
TARGET_MS = 100.0
TARGET_BYTES = 256
TARGET_PEAK_MB = 1536
SIM_TOL = 1e-9


def brute_top(index, query, swap: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The baseline, :func:`tangleidx.search.brute_force` (exact similarity of every frame, then
    the top K, s desc, row asc), as (rows, similarities, distances) arrays."""
    from tangleidx.search import brute_force

    hits = brute_force(index, query, k=K, swap=swap, mirror=swap)
    return (np.array([h.row for h in hits], dtype=np.int64), np.array([h.similarity for h in hits]),
            np.array([h.distance for h in hits]))


def storage(path: Path) -> dict[str, int]:
    """Bytes each dataset of an index takes in the file (after compression)."""
    import h5py

    out: dict[str, int] = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj.id.get_storage_size())
                     if isinstance(obj, h5py.Dataset) else None)
    return out


def _storage_cells(path: Path, n: int) -> list[float]:
    st = storage(path)
    gli = st.get("elements/gli", 0)
    extra = st.get("frames/mass", 0) + st.get("elements/weight", 0) + st.get("frames/pose", 0)
    return [gli / n, extra / n, (sum(st.values()) - gli - extra) / n]


def close_contact_index(path: Path, n: int) -> dict:
    """An index of n close-contact frames (the descriptor benchmark's perturbed tangled
    sample frames, described by tangleidx.describe): the densest realistic case."""
    import hashlib

    import tangleidx
    from common import close_contact_pool, perturbed_frames
    from tangleidx.index import ClipRecord, IndexParams, write_index

    pa, pb = perturbed_frames(close_contact_pool(), n, seed=n + 3)
    table = tangleidx.describe(pa, pb)
    h = hashlib.sha256(b"close contact").hexdigest()
    clip = ClipRecord(name="close_contact", file_a="a.bvh", file_b="b.bvh", sha256_a=h, sha256_b=h,
                      frame_time=1 / 120, n_frames_a=n, n_frames_b=n, n_frames=n, n_indexed=n, length_unit="cm")
    write_index(path, [clip], table, IndexParams(threshold=0.5, stride=1, tangleidx_version=tangleidx.__version__))
    counts = np.diff(table.offsets)
    return {"elements_per_frame": float(counts.mean()), "tangled_share": float((counts > 0).mean())}


def run(quick: bool, results: dict) -> list[Table]:
    from tangleidx.index import open_index
    from tangleidx.search import query_from_row, search

    sizes = [10_000, 100_000] if quick else [10_000, 100_000, 1_000_000]
    n_queries = 2 if quick else 3
    warm_repeats = {10_000: 5, 100_000: 5, 1_000_000: 3}
    res_all = results.setdefault("query", {})
    log("query: describing the sample clips (source descriptors)")
    sources = source_tables()
    lat = Table("Query latency, top-10 by example (exact): search vs brute-force scan, same run",
                ["frames", "mode", "warm ms (median)", "warm ms (worst)", "brute-force ms", "speed-up",
                 "cold CLI ms", "cold first search ms", "same as brute force", "target <100 ms warm"])
    foot = Table("Footprint: index on disk and peak memory of a query process",
                 ["index", "frames", "elements/frame", "tangled share", "index MB", "bytes/frame",
                  "of which gli", "of which mass summary / weights + poses", "of which rest", "target <=256",
                  "peak RSS query (in-process) MB", "peak RSS CLI query MB", "target <=1536 MB"],
                 note="Bytes per dataset from HDF5's storage size (after gzip + shuffle). Format 1 "
                      "held a mass summary /frames/mass (float16, (N, 100)); format 2 holds instead "
                      "/elements/weight (uint8) and /frames/pose (uint8, (N, 36)) for the graded "
                      "similarity.")
    growth: dict[str, list[float]] = {"plain": [], "swap+mirror": [], "brute plain": [], "brute swap+mirror": []}
    cli = shutil.which("tangleidx")
    plain_note = ""
    with tempfile.TemporaryDirectory(prefix="tangleidx-bench-query-") as tmp:
        tmp = Path(tmp)
        for n in sizes:
            path = tmp / f"synthetic_{n}.h5"
            log(f"query: writing a synthetic index of {n} frames")
            t0 = time.perf_counter()
            facts, table = write_synthetic_index(path, n, seed=n, sources=sources)
            t_write = time.perf_counter() - t0
            counts = np.diff(table.offsets)
            rng = np.random.default_rng(n + 1)
            rows = rng.choice(np.flatnonzero(counts > 0), n_queries, replace=False)
            del table
            index = open_index(path)
            index.load()                               # read the elements before any timing
            if n == sizes[0]:     # compile the search kernels into the cache before any cold run
                for sym in (False, True):
                    search(index, query_from_row(index, int(rows[0])), k=K, swap=sym, mirror=sym)
            peaks, cli_peaks = [], []
            for mode, sym in (("plain", False), ("swap+mirror", True)):
                log(f"query: {n} frames, {mode}: brute force")
                brute, brute_t = [], []
                for r in rows:
                    q = query_from_row(index, int(r))
                    t0 = time.perf_counter()
                    brute.append(brute_top(index, q, sym))
                    brute_t.append(time.perf_counter() - t0)
                log(f"query: {n} frames, {mode}: child process (cold, then warm)")
                child = run_measured([sys.executable, str(ROOT / "benchmarks" / "query_child.py"), str(path),
                                      ",".join(str(int(r)) for r in rows), str(K), "1" if sym else "0",
                                      str(warm_repeats[n])], cwd=ROOT, env=python_env())
                if child.returncode != 0:
                    raise RuntimeError(f"query child failed: {child.stderr[-2000:]}")
                out = json.loads(child.stdout)
                same = True
                worst_dev = 0.0
                for (b_rows, b_s, _), hits in zip(brute, out["hits"]):
                    h = np.array(hits)
                    if len(h) != len(b_rows) or not np.array_equal(h[:, 0].astype(np.int64), b_rows):
                        same = False
                        continue
                    dev = float(np.abs(h[:, 1] - b_s).max())
                    worst_dev = max(worst_dev, dev)
                    same &= dev <= SIM_TOL
                c = index.clip_of_row(int(rows[0]))
                ref = f"{c.name}:{int(index.frame_number[int(rows[0])])}"
                report = tmp / "cli_report.json"
                r = run_measured([sys.executable, str(ROOT / "benchmarks" / "cli_child.py"), str(report), "query",
                                  str(path), ref, "-k", str(K), "--format", "json"]
                                 + (["--swap", "--mirror"] if sym else []), cwd=ROOT, env=python_env())
                if r.returncode != 0:
                    raise RuntimeError(f"tangleidx query failed: {r.stderr[-2000:]}")
                cli_hits = [json.loads(line) for line in r.stdout.splitlines() if line.strip()]
                if ([h["row"] for h in cli_hits] != brute[0][0].tolist()
                        or any(abs(h["similarity"] - s) > SIM_TOL for h, s in zip(cli_hits, brute[0][1]))):
                    same = False      # the CLI's JSON carries the row and the full similarity
                cold_cli = r.seconds
                cli_peaks.append(json.loads(report.read_text())["vmhwm_mb"])
                if cli and not quick and n == sizes[-1] and not sym:
                    plain = run_measured([cli, "query", str(path), ref, "-k", str(K), "--format", "json"],
                                         cwd=ROOT, env=python_env())
                    plain_note = (f"Check: the plain `tangleidx query` executable took {plain.seconds * 1e3:.0f} ms "
                                  f"cold on {n:,} frames ({ref}).")
                warm = np.array(out["warm"])
                med = float(np.median(warm))
                bt = float(np.median(brute_t))
                cold_first = out["open"] + out["first_search"]
                lat.add(n, mode, med * 1e3, warm.max() * 1e3, bt * 1e3, f"{bt / med:.0f}x",
                        cold_cli * 1e3 if cold_cli is not None else None, cold_first * 1e3,
                        "yes" if same else "NO", verdict(med * 1e3, TARGET_MS, higher_is_better=False))
                growth[mode].append(med)
                growth["brute " + mode].append(bt)
                peaks.append(out["maxrss_mb"])
                res_all[f"{n}_{mode}"] = {"warm_median": med, "warm_worst": float(warm.max()), "warm": out["warm"],
                                          "brute_median": bt, "cold_cli": cold_cli, "import": out["import"],
                                          "open": out["open"], "first_search": out["first_search"],
                                          "same": bool(same), "max_sim_dev": worst_dev, "rows": rows.tolist(),
                                          "maxrss_mb": out["maxrss_mb"]}
            index.close()
            size = path.stat().st_size
            foot.add("synthetic", n, facts["elements_per_frame"], facts["tangled_share"], size / 2**20, size / n,
                     *_storage_cells(path, n), verdict(size / n, TARGET_BYTES, higher_is_better=False), max(peaks),
                     max(cli_peaks) if cli_peaks else None,
                     verdict(max(peaks + cli_peaks), TARGET_PEAK_MB, higher_is_better=False))
            res_all[f"{n}_footprint"] = {**facts, "bytes_per_frame": size / n, "write_seconds": t_write,
                                         "peak_query_mb": max(peaks), "peak_cli_mb": max(cli_peaks or [0])}
            path.unlink()
        n_cc = 10_000
        log(f"query: footprint of an index of {n_cc} close-contact frames")
        path = tmp / "close_contact.h5"
        cc = close_contact_index(path, n_cc)
        size = path.stat().st_size
        foot.add("close contact", n_cc, cc["elements_per_frame"], cc["tangled_share"], size / 2**20, size / n_cc,
                 *_storage_cells(path, n_cc), verdict(size / n_cc, TARGET_BYTES, higher_is_better=False),
                 None, None, "")
        res_all["close_contact_footprint"] = {**cc, "bytes_per_frame": size / n_cc}
    slope = Table("Query growth: log-log slope of latency against index size (1 = linear)",
                  ["series", "sizes", "slope", "target <= 1 (warm search)"])
    for name, ts in growth.items():
        s = loglog_slope(sizes, ts)
        slope.add(name, ", ".join(f"{n:.0e}" for n in sizes), f"{s:.2f}",
                  ("met" if s <= 1.0 else "missed") if not name.startswith("brute") else "")
        res_all[f"slope_{name}"] = s
    lat.note = (f"{n_queries} queries per size: random tangled rows of the index. Warm: best of "
                f"{'/'.join(str(warm_repeats[n]) for n in sizes)} repeats per query in one process, then the "
                "median (and worst) over the queries. Cold CLI: `tangleidx query` end to end in a new "
                "process for the first query (interpreter start, imports, open, load, search, print). Cold "
                "first search: open_index + the first search in a new process (includes reading the "
                "elements and recomputing the masses). Brute force: one run per query, median. Numba kernels "
                "come from the on-disk cache in every new process. " + plain_note)
    return [lat, slope, foot]
