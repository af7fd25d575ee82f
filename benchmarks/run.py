"""Run the tangleidx benchmarks and print their tables (issue 4).

Usage::

    python benchmarks/run.py            # full run (~15 min on 2 cores)
    python benchmarks/run.py --quick    # smaller sizes, the same tables (~1 min)
    python benchmarks/run.py --only descriptor,query

In: the repository (sample_bvh/, and ../shared/data/cmu/ when present). Out: on stdout the
machine, date and commit and one table per benchmark with its same-run baseline and ratio;
the same as Markdown and JSON in ``out/bench/`` (``results-quick.*`` / ``results-full.*``),
which docs/PERFORMANCE.md is written from. Progress goes to stderr.

Benchmarks: ``descriptor`` (frames/s of tangleidx.describe vs a Python reference and
Topoly), ``build`` (BVH folder -> index through the CLI, --jobs 1 and 2, stage timings),
``query`` (top-10 latency cold and warm, with and without --swap --mirror, vs a brute-force
scan, checked equal; index footprint and peak memory), ``cluster`` (build on a Dask
LocalCluster vs --jobs 2; a query over ten index files vs one index of their frames; needs the
``dask`` extra). Every time is the best of several
repeats where repeats are affordable (the count is in the tables): the machine is shared,
so the run starts and ends with the same fixed workload (:mod:`calibrate`), whose figures
say how fast the machine was meanwhile.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from pathlib import Path


def _numba_cache_dir() -> Path:
    """A numba cache folder of the benchmarks' own, one per version of tangleidx's sources.

    numba's on-disk cache of a kernel does not notice edits to the kernels it calls in other
    modules, so a cache shared with the working tree may run stale code. Keyed by a hash of
    the tangleidx modules' sources, this one is always current, and is kept between runs of the same
    sources (so "cold" queries load compiled kernels from disk, as a user's second run does).
    Only the modules with compiled kernels enter the hash.
    """
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for f in sorted((root / "tangleidx").glob("*.py")):
        text = f.read_bytes()
        if b"njit" in text:
            h.update(f.name.encode() + b"\0" + text)
    return root / "out" / "bench" / "numba-cache" / h.hexdigest()[:16]


# Before anything imports numba: this process and every child use the benchmarks' cache.
os.environ.setdefault("NUMBA_CACHE_DIR", str(_numba_cache_dir()))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import ROOT, Table, log, machine_info  # noqa: E402

BENCHMARKS = ("descriptor", "build", "query", "cluster", "segments")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (about a minute)")
    ap.add_argument("--only", default=",".join(BENCHMARKS),
                    help=f"comma-separated subset of {', '.join(BENCHMARKS)}")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench",
                    help="folder for the Markdown and JSON results (default out/bench)")
    args = ap.parse_args(argv)
    chosen = [b.strip() for b in args.only.split(",") if b.strip()]
    unknown = sorted(set(chosen) - set(BENCHMARKS))
    if unknown:
        ap.error(f"unknown benchmark(s): {', '.join(unknown)}")

    info = machine_info()
    info["numba cache"] = os.environ["NUMBA_CACHE_DIR"]
    mode = "quick" if args.quick else "full"
    header = [f"tangleidx benchmarks ({mode} run)"] + [f"  {k}: {v}" for k, v in info.items()]
    print("\n".join(header), flush=True)
    results: dict = {"mode": mode, "machine": info}
    tables: list[Table] = []
    t_start = time.perf_counter()
    import calibrate

    log("calibrating: describe on fixed frames, one process and two at once")
    speed_start = calibrate.measure()
    for name in chosen:
        t0 = time.perf_counter()
        module = __import__(f"bench_{name}")
        new = module.run(args.quick, results)
        for t in new:
            print("\n" + t.text(), flush=True)
        tables += new
        results.setdefault("seconds", {})[name] = time.perf_counter() - t0
        log(f"{name}: done in {time.perf_counter() - t0:.0f} s")
    log("calibrating again")
    speed_end = calibrate.measure()
    speed = calibrate.table(speed_start, speed_end)
    print("\n" + speed.text(), flush=True)
    tables.insert(0, speed)
    results["machine_speed"] = {"start": speed_start, "end": speed_end}
    total = time.perf_counter() - t_start
    results["seconds"]["total"] = total
    print(f"\ntotal benchmark time: {total:.0f} s", flush=True)

    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.out / f"results-{mode}"
    md = [f"# tangleidx benchmarks ({mode} run)", ""] + [f"- {k}: {v}" for k, v in info.items()]
    md += [f"- total time: {total:.0f} s", ""]
    for t in tables:
        md += [t.markdown(), ""]
    stem.with_suffix(".md").write_text("\n".join(md))
    stem.with_suffix(".json").write_text(json.dumps(results, indent=1, default=float))
    log(f"results in {stem}.md and {stem}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
