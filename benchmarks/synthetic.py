"""Synthetic archives for the build and query benchmarks, made from the real samples.

* :func:`source_tables` -- the real TangleTables of the sample clips (and the CMU capture
  when present), one per clip.
* :func:`synthetic_table` -- N frames of TangleLists in clips of 120 fps-like sequences:
  each clip walks through one source clip at a random speed (~4 rows per source frame,
  ping-pong), and may take a block of path pairs from a second source clip (mixing); every
  element's GLI is jittered (x exp(N(0, 0.08)), sign kept), 4 % of elements are dropped and 3 %
  duplicated. Vectorised over elements; no loop over frames.
* :func:`write_synthetic_index` -- that table in the real index format
  (:func:`tangleidx.index.write_index`), with clip records.
* :func:`write_capture` -- a folder of BVH pairs (``<clip>_A.bvh`` / ``<clip>_B.bvh``) at
  120 fps written with :func:`tangleidx.bvh_io.write_bvh` from the sample clips, time-stretched
  (random factor 3.2-4.8 output frames per 30 fps source frame, ping-pong) and perturbed
  (smooth random offsets on every channel: up to 1.5 degrees, 1 cm on positions), so no two
  clips are alike.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from common import ALL_CLIPS, CMU, SAMPLES

CLIP_ROWS = 7_200          # one minute at 120 fps per synthetic clip


def source_tables() -> list[tuple[str, object]]:
    import tangleidx
    from tangleidx.skeleton import load_character

    out = []
    for name in ALL_CLIPS:
        a = load_character(SAMPLES / f"{name}_A.bvh")
        b = load_character(SAMPLES / f"{name}_B.bvh")
        out.append((name, tangleidx.describe(a.positions, b.positions)))
    if (CMU / "18_02.bvh").is_file() and (CMU / "19_02.bvh").is_file():
        a, b = load_character(CMU / "18_02.bvh"), load_character(CMU / "19_02.bvh")
        n = min(len(a.positions), len(b.positions))
        out.append(("cmu", tangleidx.describe(a.positions[:n], b.positions[:n])))
    return out


def _ping_pong(t: np.ndarray, n: int) -> np.ndarray:
    """Map positions t >= 0 onto 0..n-1 back and forth."""
    period = 2 * np.maximum(np.asarray(n) - 1, 1)
    t = np.mod(t, period)
    return np.where(t > n - 1, period - t, t)


def synthetic_table(n: int, seed: int, sources=None):
    """(TangleTable of n frames, clip lengths) as described in the module docstring."""
    from tangleidx import TangleTable

    rng = np.random.default_rng(seed)
    sources = sources or source_tables()
    tables = [t for _, t in sources]
    big = TangleTable.concatenate(tables)
    start = np.cumsum([0] + [t.n_frames for t in tables])
    lengths = np.array([t.n_frames for t in tables])
    n_clips = -(-n // CLIP_ROWS)
    clip_len = np.full(n_clips, CLIP_ROWS)
    clip_len[-1] = n - CLIP_ROWS * (n_clips - 1)
    clip_of_row = np.repeat(np.arange(n_clips), clip_len)
    t_in_clip = np.arange(n) - np.repeat(np.cumsum(clip_len) - clip_len, clip_len)
    # Two source clips per synthetic clip; the second gives path pairs >= cut (cut = 100: none).
    src1, src2 = rng.integers(0, len(tables), n_clips), rng.integers(0, len(tables), n_clips)
    cut = np.where(rng.random(n_clips) < 0.3, rng.integers(10, 90, n_clips), 100)
    speed = rng.uniform(1 / 4.8, 1 / 3.2, n_clips)
    phase1, phase2 = rng.uniform(0, 200, n_clips), rng.uniform(0, 200, n_clips)
    rows1 = start[src1[clip_of_row]] + np.round(_ping_pong(phase1[clip_of_row] + speed[clip_of_row] * t_in_clip,
                                                           lengths[src1[clip_of_row]])).astype(np.int64)
    rows2 = start[src2[clip_of_row]] + np.round(_ping_pong(phase2[clip_of_row] + speed[clip_of_row] * t_in_clip,
                                                           lengths[src2[clip_of_row]])).astype(np.int64)
    parts = []
    for rows, keep_low in ((rows1, True), (rows2, False)):
        t = big.take(rows)
        frame = t.element_frame()
        c = cut[clip_of_row][frame]
        sel = (t.path_pair < c) if keep_low else (t.path_pair >= c)
        parts.append((frame[sel], t.path_pair[sel], t.kind[sel], t.twist[sel], t.gli[sel], t.weight[sel]))
    frame, pp, kind, twist, gli, weight = (np.concatenate(x) for x in zip(*parts))
    # Part 1 holds path pairs < cut, part 2 those >= cut: a stable sort by frame keeps each
    # frame's elements sorted by path pair and in TangleList order.
    order = np.argsort(frame, kind="stable")
    frame, pp, kind, twist, gli, weight = (x[order] for x in (frame, pp, kind, twist, gli, weight))
    reps = np.ones(len(gli), np.int64)
    u = rng.random(len(gli))
    reps[u < 0.04] = 0
    reps[u > 0.97] = 2
    frame, pp, kind, twist, gli, weight = (np.repeat(x, reps) for x in (frame, pp, kind, twist, gli, weight))
    gli = gli * np.exp(rng.normal(0, 0.08, len(gli)))
    # The weights and the relative poses (graded similarity) come with the source rows: the
    # poses of the first source, whose rows give most of a frame's elements.
    return TangleTable.from_elements(n, frame, pp, kind, twist, gli, weight=weight, pose=big.pose[rows1]), clip_len


def write_synthetic_index(path: Path, n: int, seed: int, sources=None) -> tuple[dict, object]:
    """Write an n-frame synthetic index at ``path``; returns (facts about it, its table)."""
    from tangleidx import __version__
    from tangleidx.index import ClipRecord, IndexParams, write_index

    table, clip_len = synthetic_table(n, seed, sources)
    clips = []
    for i, m in enumerate(clip_len):
        h = hashlib.sha256(f"synthetic {seed} {i}".encode()).hexdigest()
        clips.append(ClipRecord(name=f"synth_{i:04d}", file_a=f"synth_{i:04d}_A.bvh", file_b=f"synth_{i:04d}_B.bvh",
                                sha256_a=h, sha256_b=hashlib.sha256(h.encode()).hexdigest(),
                                frame_time=1 / 120, n_frames_a=int(m), n_frames_b=int(m), n_frames=int(m),
                                n_indexed=int(m), length_unit="cm"))
    params = IndexParams(threshold=0.5, stride=1, tangleidx_version=__version__)
    write_index(path, clips, table, params)
    counts = np.diff(table.offsets)
    return {"frames": n, "clips": len(clips), "elements": int(table.n_elements),
            "elements_per_frame": float(counts.mean()), "tangled_share": float((counts > 0).mean()),
            "bytes": path.stat().st_size}, table


def write_capture(folder: Path, n_frames: int, clip_frames: int, seed: int) -> list[str]:
    """BVH pairs totalling n_frames frames (clips of clip_frames) in ``folder``; clip names."""
    from tangleidx.bvh_io import read_bvh, write_bvh

    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    motions = {name: (read_bvh(SAMPLES / f"{name}_A.bvh"), read_bvh(SAMPLES / f"{name}_B.bvh"))
               for name in ALL_CLIPS}
    names = []
    n_clips = -(-n_frames // clip_frames)
    for k in range(n_clips):
        frames_here = min(clip_frames, n_frames - k * clip_frames)
        src = ALL_CLIPS[k % len(ALL_CLIPS)]
        ma, mb = motions[src]
        n_src = min(len(ma.frames), len(mb.frames))
        t = _ping_pong(rng.uniform(0, n_src) + np.arange(frames_here) / rng.uniform(3.2, 4.8), n_src)
        i0 = np.minimum(np.floor(t).astype(np.int64), n_src - 2)
        w = (t - i0)[:, None]
        name = f"{src}_{k:03d}"
        seconds = np.arange(frames_here)[:, None] / 120.0
        for side, m in (("A", ma), ("B", mb)):
            fr = m.frames[i0] * (1 - w) + m.frames[i0 + 1] * w
            c = fr.shape[1]
            is_pos = np.zeros(c, bool)
            for j, chans in enumerate(m.skeleton.channels):
                for q, ch in enumerate(chans):
                    is_pos[m.skeleton.channel_start[j] + q] = ch.endswith("position")
            amp = np.where(is_pos, 1.0, 1.5) * rng.uniform(0.3, 1.0, c)
            freq = rng.uniform(0.1, 0.6, c)
            phase = rng.uniform(0, 2 * np.pi, c)
            fr = fr + amp * np.sin(2 * np.pi * freq * seconds + phase)
            write_bvh(folder / f"{name}_{side}.bvh", (m.skeleton, fr, 1 / 120))
        names.append(name)
    return names
