"""Child process of the query benchmark: cold and warm top-k latency in a fresh interpreter.

Usage: ``python benchmarks/query_child.py INDEX ROWS K SYM REPEATS`` (ROWS comma-separated
row numbers, SYM 0 or 1 for --swap --mirror).

In: an index and the rows to use as queries. Out (JSON on stdout): seconds for the imports,
``open_index``, the first search (cold: reads the elements, recomputes the masses, loads the
compiled kernels from numba's cache, then searches), the best of REPEATS warm searches of
each query, the hits (rows, similarities, distances) of each query, and this process's
peak RSS (VmHWM, see :func:`cli_child.peak_rss_mb`).
"""

import json
import sys
import time

from cli_child import peak_rss_mb

T0 = time.perf_counter()


def main() -> None:
    path, rows, k, sym, repeats = sys.argv[1], [int(r) for r in sys.argv[2].split(",")], int(sys.argv[3]), \
        sys.argv[4] == "1", int(sys.argv[5])
    from tangleidx.index import open_index
    from tangleidx.search import query_from_row, search

    t_import = time.perf_counter() - T0
    t0 = time.perf_counter()
    index = open_index(path)
    t_open = time.perf_counter() - t0
    t0 = time.perf_counter()
    first = search(index, query_from_row(index, rows[0]), k=k, swap=sym, mirror=sym)
    t_first = time.perf_counter() - t0
    del first
    out = {"import": t_import, "open": t_open, "first_search": t_first, "warm": [], "hits": []}
    for r in rows:
        q = query_from_row(index, r)
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            hits = search(index, q, k=k, swap=sym, mirror=sym)
            best = min(best, time.perf_counter() - t0)
        out["warm"].append(best)
        out["hits"].append([[h.row, h.similarity, h.distance] for h in hits])
    out["maxrss_mb"] = peak_rss_mb()
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
