"""The catalogue's time and memory: `build_catalog` on synthetic indexes.

In: synthetic indexes (:func:`synthetic.write_synthetic_index`) of the sizes given on the
command line (default 10^4 and 10^5 frames). Out: per size, one JSON line: frames, topology
signatures, categories, seconds for the elements' read and for :func:`build_catalog` (each
stage), and the process's peak memory (ru_maxrss) after it. The baseline for the time is the
read of the index's elements in the same run (every catalogue must read them once).

Run: ``.venv/bin/python benchmarks/bench_catalog.py 10000 100000``.
"""

from __future__ import annotations

import json
import resource
import sys
import tempfile
import time
from pathlib import Path

from synthetic import source_tables, write_synthetic_index


def main(sizes: list[int]) -> None:
    from tangleidx.catalog import build_catalog
    from tangleidx.index import open_index

    sources = source_tables()
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            path = Path(tmp) / f"synthetic_{n}.h5"
            write_synthetic_index(path, n, seed=7, sources=sources)
            with open_index(path) as index:
                t0 = time.perf_counter()
                index.load()
                t1 = time.perf_counter()
                catalog = build_catalog(index)
                t2 = time.perf_counter()
            print(json.dumps({"frames": n, "signatures": catalog.signatures,
                              "categories": len(catalog.categories), "read_s": round(t1 - t0, 3),
                              "catalog_s": round(t2 - t1, 3),
                              "peak_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)}),
                  flush=True)


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [10_000, 100_000])
