"""The graded similarity's criteria (issue 18), measured on the samples and the real captures.

Prints, for ``--similarity graded`` and ``paper``: consecutive-frame similarity on the bundled
samples (1st percentile, minimum, share below 0.8), each frame against its copy with every
joint coordinate jittered by a Gaussian of 2 and 3 cm (seed 0), the discrimination pairs, and
on the real captures in ../shared/data the share of queried frames (every other frame) whose
best other frame is within 3 frames in time. docs/ALGORITHM.md §6-8 records its output.

Run: ``python benchmarks/graded_similarity.py [--similarity graded|paper]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import tangleidx
from tangleidx.skeleton import load_character

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_bvh"
SHARED = ROOT.parent / "shared" / "data"
if not SHARED.exists():
    SHARED = Path("/work/shared/data")
CAPTURES = {"cmu": ("18_02.bvh", "19_02.bvh"), "cmu-salsa": ("60_02.bvh", "61_02.bvh")}


def load_pair(a: Path, b: Path):
    pa, pb = load_character(a).positions, load_character(b).positions
    n = min(len(pa), len(pb))
    return pa[:n], pb[:n]


def samples():
    out = {}
    for f in sorted(SAMPLES.glob("*_A.bvh")):
        name = f.name[:-6]
        out[name] = load_pair(f, SAMPLES / f"{name}_B.bvh")
    return out


def consecutive(tables, similarity):
    vals = []
    for t in tables.values():
        for f in range(t.n_frames - 1):
            vals.append(tangleidx.similarities(t.take([f]), t, rows=[f + 1], similarity=similarity)[0][0])
    return np.array(vals)


def jittered(clips, tables, sigma, similarity, seed=0):
    rng = np.random.default_rng(seed)
    vals = []
    for name, (pa, pb) in clips.items():
        ja = pa + rng.normal(0.0, sigma, pa.shape)
        jb = pb + rng.normal(0.0, sigma, pb.shape)
        noisy = tangleidx.describe(ja, jb)
        clean = tables[name]
        for f in range(clean.n_frames):
            vals.append(tangleidx.similarities(clean.take([f]), noisy, rows=[f], similarity=similarity)[0][0])
    return np.array(vals)


HELD_FROM = {"headlock": 42, "headlock_b": 42, "front_headlock": 30, "headlock_swapped": 42}  # docs/SAMPLES.md


def cross(tables, a, b, similarity, swap=False):
    """Largest similarity of any held frame of clip a to any held frame of clip b."""
    ta, tb = tables[a], tables[b]
    rows_b = np.arange(HELD_FROM[b], tb.n_frames)
    best = 0.0
    for f in range(HELD_FROM[a], ta.n_frames):
        s = tangleidx.similarities(ta.take([f]), tb, rows=rows_b, swap=swap, similarity=similarity)[0]
        best = max(best, float(s.max(initial=0.0)))
    return best


def temporal(table, similarity, every=2, window=3):
    hits = 0
    queries = range(0, table.n_frames, every)
    for f in queries:
        s = tangleidx.similarities(table.take([f]), table, similarity=similarity)[0]
        s[f] = -np.inf
        rows = np.arange(table.n_frames)
        best = rows[np.lexsort((rows, -s))][0]
        hits += abs(int(best) - f) <= window
    return hits / len(queries)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--similarity", default="graded", choices=("graded", "paper"))
    args = ap.parse_args()
    sim = args.similarity
    clips = samples()
    tables = {n: tangleidx.describe(*p) for n, p in clips.items()}
    c = consecutive(tables, sim)
    print(f"[{sim}] consecutive: n={len(c)} p1={np.percentile(c, 1):.3f} min={c.min():.3f} "
          f"below0.8={np.mean(c < 0.8):.3%}")
    for sigma, level in ((2.0, 0.9), (3.0, 0.85)):
        j = jittered(clips, tables, sigma, sim)
        print(f"[{sim}] jitter {sigma:g} cm: at>={level}: {np.mean(j >= level):.3%} min={j.min():.3f} "
              f"p1={np.percentile(j, 1):.3f} below0.6={np.sum(j < 0.6)}")
    print(f"[{sim}] headlock_swapped vs headlock (no swap): {cross(tables, 'headlock_swapped', 'headlock', sim):.3f}"
          f"  vs headlock_b: {cross(tables, 'headlock_swapped', 'headlock_b', sim):.3f}")
    print(f"[{sim}] front_headlock vs headlock: {cross(tables, 'front_headlock', 'headlock', sim):.3f}"
          f"  vs headlock_b: {cross(tables, 'front_headlock', 'headlock_b', sim):.3f}")
    for name, (fa, fb) in CAPTURES.items():
        folder = SHARED / name
        if not folder.exists():
            print(f"[{sim}] {name}: skipped ({folder} absent)")
            continue
        t = tangleidx.describe(*load_pair(folder / fa, folder / fb))
        print(f"[{sim}] {name}: best other frame within 3 frames for {temporal(t, sim):.1%} of every other frame")


if __name__ == "__main__":
    main()
