"""Benchmark 2: build throughput end to end, BVH files on disk -> finished index, via the CLI.

In: a capture folder written by :func:`synthetic.write_capture` (BVH pairs at 120 fps made
from the eight sample clips, time-stretched and perturbed) of 10^4 and 10^5 frames (quick:
10^4). Out: wall time and frames/s of ``tangleidx build CAPTURE -o INDEX -q --jobs J`` for
J = 1, 2 in a child process (through :mod:`cli_child`, which records the BuildReport and the peak RSS),
the speed-up of --jobs 2 over --jobs 1 (the baseline), the ratio to real time (frames at
120 fps), the time per stage (hash, parse, kinematics, describe, write), index bytes per
frame and the peak memory of the build.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

from common import ROOT, Table, log, percent, python_env, run_measured, verdict
from synthetic import write_capture

TARGET_FPS = 10_000
STAGES = ("hash", "parse", "kinematics", "describe", "write")
DESCRIBE_PARTS = ("gli", "untangle")   # describe = GLI matrices and bound + subtangles and untangling


def _build(capture: Path, index: Path, jobs: int, report: Path, plain: bool = False):
    for p in (index, index.with_name(index.name + ".partial")):
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()
    args = ["build", str(capture), "-o", str(index), "-q", "--jobs", str(jobs)]
    if plain:
        exe = shutil.which("tangleidx")
        cmd = [exe] + args
    else:
        cmd = [sys.executable, str(ROOT / "benchmarks" / "cli_child.py"), str(report)] + args
    res = run_measured(cmd, cwd=ROOT, env=python_env())
    if res.returncode != 0:
        raise RuntimeError(f"build failed ({res.returncode}): {res.stderr[-2000:]}")
    rep = json.loads(report.read_text()) if not plain else None
    return res, rep


def run(quick: bool, results: dict) -> list[Table]:
    import numpy as np

    from tangleidx.index import open_index
    from common import close_contact_pool
    import tangleidx

    pool = close_contact_pool()       # also compiles describe's kernels into the cache
    tangleidx.describe(pool.pos_a[:8], pool.pos_b[:8])
    sizes = [10_000] if quick else [10_000, 100_000]
    clip_frames = {10_000: 1_250, 100_000: 2_500}
    repeats = {10_000: 1 if quick else 2, 100_000: 2}
    res_all = results.setdefault("build", {})
    thr = Table("Build throughput: BVH folder -> index, `tangleidx build -q --jobs J` in a child process",
                ["frames", "clips", "jobs", "repeats", "wall s", "slowest s", "frames/s", "slowest frames/s",
                 "x real time (120 fps)", "vs --jobs 1", "CPU s (best / slowest)", "host steal (best / slowest)",
                 "target 10,000/s (slowest)"])
    stg = Table("Build: where the time goes (BuildReport timings; parse/kinematics/describe are CPU "
                "seconds summed over workers)",
                ["frames", "jobs", "hash s", "parse s", "kinematics s", "describe s", "of which GLI s",
                 "of which untangling s", "write s", "startup+other s", "describe share", "worker CPU / wall"])
    foot = Table("Build footprint", ["frames", "jobs", "index bytes/frame", "elements/frame", "tangled share",
                                     "peak RSS main MB", "peak RSS all processes MB"],
                 note="Peak RSS main: VmHWM of the CLI process. All processes: the largest sum of the RSS of "
                      "the CLI and its workers, sampled every 50 ms.")
    with tempfile.TemporaryDirectory(prefix="tangleidx-bench-build-") as tmp:
        tmp = Path(tmp)
        for n in sizes:
            capture = tmp / f"capture_{n}"
            log(f"build: writing a capture of {n} frames")
            names = write_capture(capture, n, clip_frames[n], seed=n)
            index = tmp / f"index_{n}.h5"
            report_path = tmp / "report.json"
            base_wall = None
            for jobs in (1, 2):
                best, runs = None, []
                for _ in range(repeats[n]):
                    log(f"build: {n} frames, --jobs {jobs}")
                    r, rep = _build(capture, index, jobs, report_path)
                    runs.append(r)
                    if best is None or r.seconds < best[0].seconds:
                        best = (r, rep)
                r, rep = best
                worst = max(runs, key=lambda x: x.seconds)
                walls = [x.seconds for x in runs]
                wall, slowest = r.seconds, worst.seconds
                base_wall = wall if jobs == 1 else base_wall
                fps = n / wall
                thr.add(n, len(names), jobs, repeats[n], wall, slowest, fps, n / slowest, (n / 120) / wall,
                        f"{base_wall / wall:.2f}x", f"{r.cpu_seconds:.1f} / {worst.cpu_seconds:.1f}",
                        f"{percent(r.steal)} / {percent(worst.steal)}",
                        verdict(n / slowest, TARGET_FPS) if jobs == 2 else "")
                t = rep["timings"]
                staged = sum(t[s] for s in STAGES)
                cpu = t["parse"] + t["kinematics"] + t["describe"]
                other = wall - (t["hash"] + t["write"]) - (cpu if jobs == 1 else 0.0)
                stg.add(n, jobs, t["hash"], t["parse"], t["kinematics"], t["describe"],
                        *[t.get(s) for s in DESCRIBE_PARTS], t["write"], other if jobs == 1 else None,
                        f"{t['describe'] / staged:.0%}", f"{cpu / wall:.2f}" if jobs > 1 else "")
                with open_index(index) as idx:
                    counts = np.diff(idx.table.offsets)
                    epf, tang = float(counts.mean()), float((counts > 0).mean())
                size = index.stat().st_size
                foot.add(n, jobs, size / n, epf, tang, rep["vmhwm_mb"], r.tree_peak_mb)
                res_all[f"{n}_j{jobs}"] = {"wall": wall, "walls": walls, "cpu_seconds": [x.cpu_seconds for x in runs],
                                           "steal": [x.steal for x in runs], "fps": fps, "realtime_x": (n / 120) / wall,
                                           "timings": t, "bytes_per_frame": size / n, "peak_main_mb": rep["vmhwm_mb"],
                                           "tree_peak_mb": r.tree_peak_mb, "elements_per_frame": epf,
                                           "tangled_share": tang, "process_start_to_build": rep["process_start_to_build"]}
            if not quick and n == sizes[0] and shutil.which("tangleidx"):
                log(f"build: {n} frames, --jobs 2, plain `tangleidx` executable (check)")
                r, _ = _build(capture, index, 2, report_path, plain=True)
                thr.note = (f"Check: the plain `tangleidx build` executable (no report wrapper) took "
                            f"{r.seconds:.2f} s for {n} frames with --jobs 2.")
                res_all[f"{n}_j2_plain"] = {"wall": r.seconds}
            shutil.rmtree(capture)
    thr.note = ("Baseline: --jobs 1 in the same run. Wall time includes interpreter start, imports, "
                "pairing, hashing (with the kernels loading alongside), worker start-up (fork on Linux) and "
                "the final write. Repeats: wall s and frames/s are the best of the count shown, slowest the "
                "worst; the verdict is on the slowest. CPU s: user + system time of the build and its "
                "workers (rusage). Host steal: the share of the time the vCPUs wanted to run but the "
                "hypervisor ran something else (/proc/stat), which wall time loses and CPU time does not "
                "count.\n" + thr.note)
    stg.note = ("describe = GLI (the segment GLI matrices and the path-pair bound) + untangling (minimal "
                "subtangles, twist regions, untangling into TangleLists). startup+other (--jobs 1) = wall - "
                "all stages: interpreter start and imports, pairing, staging each clip (.npz), concatenation. "
                "With --jobs 2, worker CPU / wall near 2 means both cores were busy.")
    return [thr, stg, foot]
