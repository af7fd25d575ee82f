"""New two-character motion from a motion graph: a seeded random walk, blended at transitions.

In: an opened :class:`~tangleidx.index.Index`, a :class:`~tangleidx.graph.MotionGraph` built
from it, a duration, a seed and a blend time. Out: a :class:`Synthesis` (one BVH
:class:`~tangleidx.bvh_io.Motion` per character in the source skeleton, the world positions
of its joints, the walk, and the output frames of every blend window), written by
:func:`write_synthesis` as ``<name>_A.bvh``, ``<name>_B.bvh`` and ``<name>.walk.json``.
Same graph, index, seed and options: same bytes. The walk, placement, blend and output:
docs/MOTION_GRAPH.md ("Synthesis").
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bvh_io import Motion, Skeleton, read_bvh, write_bvh
from .errors import InputError, RefError
from .graph import MotionGraph, hierarchy_key, window_frames
from .index import Index
from .kinematics import (forward_kinematics, frames_from_local, local_rotations, local_translations,
                         matrices_from_quaternions, quaternions_from_matrices, slerp)
from .sources import check_unchanged

__all__ = ["Synthesis", "synthesize", "write_synthesis", "walk_graph", "blend_weights"]

DECIMALS = 6       # what write_bvh keeps


@dataclass
class Synthesis:
    """A synthesized two-character motion.

    ``motion_a`` / ``motion_b``: the BVH motions (frames (F, C), rounded to 6 decimals);
    ``positions_a`` / ``positions_b``: (F, J, 3) world positions of every joint of each
    skeleton (file units), their forward kinematics; ``walk``: node ids in walk order;
    ``runs``: per run {clip, start, end (source frames played), out_start (output frame),
    rotation (radians), tx, tz (placement)}; ``windows``: per blend {start, end (output
    frames, inclusive), src_clip, src_frame, dst_clip, dst_frame}; ``frame_time`` seconds.
    """

    motion_a: Motion
    motion_b: Motion
    positions_a: np.ndarray
    positions_b: np.ndarray
    walk: list[int]
    runs: list[dict[str, Any]]
    windows: list[dict[str, Any]]
    frame_time: float
    seed: int
    blend: float
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return self.motion_a.n_frames


def blend_weights(n: int) -> np.ndarray:
    """Weights on the new segment over an n-frame window.

    Parameters
    ----------
    n : int
        Frames in the window.

    Returns
    -------
    numpy.ndarray
        float64 (n,): smoothstep((m + 1) / (n + 1)) for m = 0 .. n - 1, rising strictly
        inside (0, 1).
    """
    x = (np.arange(n) + 1.0) / (n + 1.0)
    return x * x * (3.0 - 2.0 * x)


# ----------------------------------------------------------------------------------------
# Walk
# ----------------------------------------------------------------------------------------

def walk_graph(graph: MotionGraph, n_frames: int, seed: int) -> tuple[list[int], list[dict[str, Any]]]:
    """The seeded random walk of a motion graph.

    Parameters
    ----------
    graph : MotionGraph
        The graph walked.
    n_frames : int
        The walk goes on until its nodes cover at least this many frames.
    seed : int
        Seed of ``numpy.random.default_rng``: the first node uniformly among all, then at the
        end of each node one of its out-edges uniformly.

    Returns
    -------
    walk : list of int
        Node ids in walk order.
    taken : list of dict
        The edges taken, one fewer than the nodes.
    """
    rng = np.random.default_rng(seed)
    out = graph.out_edges()
    v = int(rng.integers(len(graph.nodes)))
    walk, taken = [v], []
    total = graph.nodes[v]["frames"]
    while total < n_frames:
        edges = out[v]
        e = edges[int(rng.integers(len(edges)))]
        v = int(e["target"])
        walk.append(v)
        taken.append(e)
        total += graph.nodes[v]["frames"]
    return walk, taken


def _compose(outer: tuple[complex, complex], inner: tuple[complex, complex]) -> tuple[complex, complex]:
    """outer o inner for placements (rot, shift): w -> rot w + shift, w = z + i x."""
    return outer[0] * inner[0], outer[0] * inner[1] + outer[1]


@dataclass
class _Run:
    """Nodes of one clip played back to back: its frames ``start..end`` (inclusive), moved by
    ``place`` (rot, shift: w -> rot w + shift, w = z + i x), entered by the transition edge
    ``via`` (None for the first run)."""

    clip: str
    start: int
    end: int
    place: tuple[complex, complex]
    via: dict[str, Any] | None


def _runs(graph: MotionGraph, walk: list[int], taken: list[dict[str, Any]]) -> list[_Run]:
    nodes = graph.nodes
    first = nodes[walk[0]]
    runs = [_Run(first["clip"], first["start"], first["end"], (1 + 0j, 0j), None)]
    for e, v in zip(taken, walk[1:]):
        n = nodes[v]
        cur = runs[-1]
        if e["kind"] == "continuation":
            if n["clip"] != cur.clip or n["start"] != cur.end + 1:
                raise InputError(f"graph edge {e['source']} -> {e['target']} is marked continuation but "
                                 f"does not continue the clip")
            cur.end = n["end"]
            continue
        if int(e["src_frame"]) != cur.end + 1 or int(e["dst_frame"]) != n["start"]:
            raise InputError(f"graph transition {e['source']} -> {e['target']} does not match its nodes' frames")
        align = (complex(np.cos(e["rotation"]), np.sin(e["rotation"])), complex(e["tz"], e["tx"]))
        runs.append(_Run(n["clip"], n["start"], n["end"], _compose(cur.place, align), e))
    return runs


# ----------------------------------------------------------------------------------------
# Rendering
# ----------------------------------------------------------------------------------------

class _Source:
    """One character of one clip: local rotations and translations of every frame."""

    def __init__(self, path: Path, sha256: str, clip: str, role: str):
        self.motion = read_bvh(check_unchanged(path, sha256, clip, role))
        self.key = hierarchy_key(self.motion.skeleton)
        self.rot = local_rotations(self.motion.skeleton, self.motion.frames)
        self.trans = local_translations(self.motion.skeleton, self.motion.frames)


def _place(rot: np.ndarray, trans: np.ndarray, place: tuple[complex, complex]) -> tuple[np.ndarray, np.ndarray]:
    """Apply a placement to the root (joint 0) of rotations (F, J, 3, 3) / translations (F, J, 3)."""
    r, t = place
    a = float(np.angle(r))
    c, s = np.cos(a), np.sin(a)
    Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    rot = rot.copy()
    trans = trans.copy()
    rot[:, 0] = Ry @ rot[:, 0]
    x, z = trans[:, 0, 0].copy(), trans[:, 0, 2].copy()
    trans[:, 0, 0] = c * x + s * z + t.imag
    trans[:, 0, 2] = -s * x + c * z + t.real
    return rot, trans


def _out_starts(runs: list[_Run]) -> list[int]:
    """Output frame where each run starts (runs play back to back)."""
    starts, out = [], 0
    for run in runs:
        starts.append(out)
        out += run.end - run.start + 1
    return starts


def _render(runs: list[_Run], sources: dict[str, "_Source"], n_out: int, L: int,
            skeleton: Skeleton) -> np.ndarray:
    """Channel frames (n_out, C) of one character along the runs.

    Run r covers output frames [o_r, o_(r+1) + L): its own frames, then L frames of its clip's
    continuation (frames end_r + 1 .. end_r + L, which the graph guarantees exist) that fade
    out under run r+1's window. Processing the runs in order, out = slerp(out, run r, w) over
    the L frames from o_r, so a window that starts before the previous one has finished (a run
    shorter than L) blends from the previous blend: every window is a full L frames.
    """
    starts = _out_starts(runs)
    n_joints = skeleton.n_joints
    Q = np.zeros((n_out, n_joints, 4))
    T = np.zeros((n_out, n_joints, 3))
    ramp = blend_weights(L)
    for r, run in enumerate(runs):
        o = starts[r]
        if o >= n_out:
            break
        stop = n_out if r + 1 == len(runs) else min(n_out, starts[r + 1] + L)
        src = sources[run.clip]
        frames = np.minimum(run.start + np.arange(stop - o), src.motion.n_frames - 1)
        rot, trans = _place(src.rot[frames], src.trans[frames], run.place)
        q = quaternions_from_matrices(rot)
        m = 0 if r == 0 else min(L, stop - o)
        if m:
            w = ramp[:m]
            Q[o:o + m] = slerp(Q[o:o + m], q[:m], np.broadcast_to(w[:, None], (m, n_joints)))
            T[o:o + m] = (1.0 - w)[:, None, None] * T[o:o + m] + w[:, None, None] * trans[:m]
        Q[o + m:stop] = q[m:]
        T[o + m:stop] = trans[m:]
    frames = frames_from_local(skeleton, matrices_from_quaternions(Q), T)
    rot_cols = [skeleton.channel_start[j] + c for j, ch in enumerate(skeleton.channels)
                for c, name in enumerate(ch) if name.endswith("rotation")]
    if rot_cols:
        frames[:, rot_cols] = np.unwrap(frames[:, rot_cols], period=360.0, axis=0)
    return np.round(frames, DECIMALS) + 0.0


def _check_graph_against_index(index: Index, graph: MotionGraph) -> None:
    for c in graph.clips:
        try:
            rec = index.clip(c["name"])
        except RefError:
            raise InputError(f"the graph's clip {c['name']!r} is not in this index: build the graph from "
                             f"this index", index.path) from None
        if rec.sha256_a != c["sha256_a"] or rec.sha256_b != c["sha256_b"] or rec.n_frames != c["n_frames"]:
            raise InputError(f"clip {c['name']!r} differs from the one the graph was built on (other files): "
                             f"rebuild the graph", index.path)


def synthesize(index: Index, graph: MotionGraph, seconds: float, seed: int = 0,
               blend: float | None = None) -> Synthesis:
    """Walk ``graph`` for ``seconds`` from ``seed`` and render both characters (see the module
    docstring). ``blend`` (seconds) defaults to the graph's window and may not exceed it."""
    if not (np.isfinite(seconds) and seconds > 0):
        raise InputError(f"seconds must be a positive number, got {seconds}")
    if int(seed) != seed or seed < 0:
        raise InputError(f"seed must be an integer >= 0, got {seed}")
    _check_graph_against_index(index, graph)
    ft = float(graph.clips[0]["frame_time"])
    L_graph = window_frames(graph.params, ft)
    blend = graph.params.window if blend is None else float(blend)
    if not (np.isfinite(blend) and blend > 0):
        raise InputError(f"blend must be a positive number of seconds, got {blend}")
    L = max(1, int(round(blend / ft)))
    if L > L_graph:
        raise InputError(f"blend {blend:g} s ({L} frames) is longer than the {graph.params.window:g} s "
                         f"({L_graph} frames) the graph's transitions were checked over; rebuild the graph "
                         f"with that --blend")
    n_out = max(1, int(round(seconds / ft)))
    walk, taken = walk_graph(graph, n_out, int(seed))
    runs = _runs(graph, walk, taken)

    used = sorted({r.clip for r in runs}, key=[c["name"] for c in graph.clips].index)
    motions, positions = [], []
    for role in ("a", "b"):
        sources = {}
        for name in used:
            c = graph.clip(name)
            sources[name] = _Source(Path(c[f"file_{role}"]), c[f"sha256_{role}"], name, role.upper())
        first = graph.clips[0]
        base = sources.get(first["name"]) or _Source(Path(first[f"file_{role}"]), first[f"sha256_{role}"],
                                                     first["name"], role.upper())
        for name, s in sources.items():
            if s.key != base.key:
                raise InputError(f"clip {name!r} has another skeleton hierarchy for character "
                                 f"{role.upper()} than clip {first['name']!r}; the graph mixes hierarchies")
        skeleton = base.motion.skeleton
        frames = _render(runs, sources, n_out, L, skeleton)
        motions.append(Motion(skeleton=skeleton, frames=frames, frame_time=ft))
        positions.append(forward_kinematics(skeleton, frames))

    out_runs, windows = [], []
    for k, (run, o) in enumerate(zip(runs, _out_starts(runs))):
        if o >= n_out:
            break
        r, t = run.place
        last = min(run.end, run.start + n_out - o - 1)
        out_runs.append({"clip": run.clip, "start": run.start, "end": last,
                         "out_start": o, "rotation": float(np.angle(r)), "tx": float(t.imag), "tz": float(t.real)})
        if k:
            e = run.via
            windows.append({"start": o, "end": min(o + L, n_out) - 1, "src_clip": runs[k - 1].clip,
                            "src_frame": int(e["src_frame"]), "dst_clip": run.clip,
                            "dst_frame": int(e["dst_frame"])})
    return Synthesis(motions[0], motions[1], positions[0], positions[1], walk, out_runs, windows, ft,
                     int(seed), blend, {"seconds": float(seconds), "blend_frames": L})


def write_synthesis(synthesis: Synthesis, out_dir: str | os.PathLike, name: str = "synth",
                    extra: dict[str, Any] | None = None) -> tuple[Path, Path, Path]:
    """Write ``<name>_A.bvh``, ``<name>_B.bvh`` and ``<name>.walk.json`` into ``out_dir``
    (created if needed); returns the three paths."""
    if not name or any(ch in name for ch in "/\\") or name.startswith("."):
        raise InputError(f"bad output name {name!r}: a plain file name stem is needed")
    folder = Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    pa = write_bvh(folder / f"{name}_A.bvh", synthesis.motion_a)
    pb = write_bvh(folder / f"{name}_B.bvh", synthesis.motion_b)
    record = {"seed": synthesis.seed, "seconds": synthesis.info.get("seconds"), "blend": synthesis.blend,
              "blend_frames": synthesis.info.get("blend_frames"), "frames": synthesis.n_frames,
              "frame_time": synthesis.frame_time, **(extra or {}), "walk": synthesis.walk,
              "runs": synthesis.runs, "windows": synthesis.windows}
    pj = folder / f"{name}.walk.json"
    with open(pj, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(json.dumps(record, indent=1) + "\n")
    return pa, pb, pj
