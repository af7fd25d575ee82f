"""Measured what-ifs for the descriptor's profile: changes the core could make, tried here.

In: joint positions (F, 22, 3) of A and B. Out: numbers that say how much a change would
save, each checked to give the same answer as the library. Only what a benchmark runs stays
here (bench_descriptor's what-if table); what was tried and settled is in
docs/PERFORMANCE_HISTORY.md ("Exploration code").

* :func:`subtangle_redundancy` -- how often the same minimal subtangle (the same sub-chain of
  A's segments against the same sub-chain of B's) is found again in another path pair of the
  same frame: whether a block is a minimal subtangle depends only on the two sub-chains, not
  on the path pair they are read from, so a per-frame cache would do that work once.
"""

from __future__ import annotations

import numpy as np

from tangleidx import body


def subtangle_redundancy(pos_a: np.ndarray, pos_b: np.ndarray) -> dict:
    """Minimal subtangles found over all path pairs per frame, and how many are distinct
    (sub-chain of A's segments, sub-chain of B's segments) pairs."""
    from reference import library_subtangles

    total = distinct = 0
    for f in range(len(pos_a)):
        seen = set()
        for pp, subs in library_subtangles(pos_a[f], pos_b[f]).items():
            a, b = divmod(pp, body.N_PATHS)
            for i0, i1, j0, j1, _ in subs:
                seen.add((frozenset(body.PATH_SEGMENT[a, int(i0):int(i1) + 1].tolist()),
                          frozenset(body.PATH_SEGMENT[b, int(j0):int(j1) + 1].tolist())))
                total += 1
        distinct += len(seen)
    return {"frames": len(pos_a), "per_frame": total / len(pos_a), "distinct_per_frame": distinct / len(pos_a),
            "redundancy": total / max(distinct, 1)}
