"""Shared pieces of the benchmarks: machine facts, timing, close-contact data, tables, memory.

In: nothing but the repository (sample_bvh/) and, when present, the real capture in
../shared/data/cmu/. Out: helpers the benchmark modules call:

* :func:`machine_info` -- nproc, CPU model, Python/numpy/numba/h5py versions, date, commit.
* :func:`best_of` -- best (minimum) wall time of several repeats: the machine is shared with
  other work, so the minimum is the figure least disturbed by it.
* :func:`close_contact_pool` -- real interaction postures: the tangled frames of the sample
  clips (and the CMU capture's frames, kept apart because none of them is tangled).
* :func:`perturbed_frames` -- many distinct frames from a pool: a random rigid motion (the
  same for both characters) and independent joint noise of about 2 cm, vectorised.
* :class:`Table` -- a fixed-width text table that also renders as Markdown.
* :func:`run_measured` -- run a child process, return wall time, exit status, output and
  peak memory (the child's own ru_maxrss from wait4, and the peak of the summed RSS of its
  whole process tree sampled with psutil, which counts build workers too).
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_bvh"
CMU = ROOT.parent / "shared" / "data" / "cmu"
# Sample clips whose tangled frames make the close-contact pool (docs/SAMPLES.md).
CONTACT_CLIPS = ("headlock", "headlock_b", "headlock_swapped", "hug", "piggyback", "walk_assist")
ALL_CLIPS = CONTACT_CLIPS + ("handshake", "apart")
NOISE_STATURE_SHARE = 0.012     # joint noise sigma as a share of the head-to-foot path (~2 cm)


# ---------------------------------------------------------------------------------------
# Machine and timing
# ---------------------------------------------------------------------------------------

def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10)
        commit = out.stdout.strip() or "unknown"
        return commit + (" (+ uncommitted changes)" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine_info() -> dict[str, str]:
    import h5py
    import numba

    try:
        load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "unknown"
    mem = "unknown"
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = f"{int(line.split()[1]) / 2**20:.1f} GiB"
    except OSError:
        pass
    return {
        "date": _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
        "commit": _git_commit(),
        "nproc": str(os.cpu_count()),
        "cpu": _cpu_model(),
        "memory": mem,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "h5py": h5py.__version__,
        "load average at start": load,
    }


# ---------------------------------------------------------------------------------------
# The host's share of our CPUs
# ---------------------------------------------------------------------------------------

def cpu_ticks() -> list[int] | None:
    """The machine's cumulative CPU time by kind, in clock ticks (the ``cpu`` line of
    /proc/stat: user nice system idle iowait irq softirq steal); None off Linux."""
    try:
        with open("/proc/stat") as f:
            return [int(x) for x in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return None


def steal_share(before: list[int] | None, after: list[int] | None) -> float | None:
    """The share of the time our vCPUs wanted to run but the hypervisor ran something else
    ("steal"), between two :func:`cpu_ticks` readings: steal / (busy + steal). Wall-time
    figures lose that share; CPU-time figures (process_time, rusage) do not see it."""
    if before is None or after is None:
        return None
    d = [b - a for a, b in zip(before, after)]
    user, nice, system, _idle, _iowait, irq, softirq, steal = d
    wanted = user + nice + system + irq + softirq + steal
    return steal / wanted if wanted > 0 else None


def percent(share: float | None) -> str:
    return "-" if share is None else f"{share:.0%}"


def best_of(fn, repeats: int) -> tuple[float, object]:
    """(minimum wall seconds over ``repeats`` calls of ``fn()``, the last return value)."""
    best, _, _, out = best_of_clocks(fn, repeats)
    return best, out


def best_of_clocks(fn, repeats: int) -> tuple[float, float, float | None, object]:
    """:func:`best_of` with the CPU-time view beside it: (minimum wall seconds, minimum CPU
    seconds of this process, the host's steal share over all the calls, the last return value)."""
    best, best_cpu, out = float("inf"), float("inf"), None
    ticks = cpu_ticks()
    for _ in range(max(1, repeats)):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best, best_cpu, steal_share(ticks, cpu_ticks()), out


def loglog_slope(sizes, times) -> float:
    """Least-squares slope of log(time) against log(size): the growth exponent."""
    x, y = np.log(np.asarray(sizes, float)), np.log(np.asarray(times, float))
    if len(x) < 2:
        return float("nan")
    return float(np.polyfit(x, y, 1)[0])


# ---------------------------------------------------------------------------------------
# Close-contact postures
# ---------------------------------------------------------------------------------------

@dataclass
class PosePool:
    """Real postures of two characters: positions (P, 22, 3) each, the clip of each, the
    length scale (head-to-foot path length) of each frame's character A."""

    pos_a: np.ndarray
    pos_b: np.ndarray
    clip: np.ndarray
    scale: np.ndarray
    note: str = ""
    counts: dict[str, int] = field(default_factory=dict)


def stature(positions: np.ndarray) -> np.ndarray:
    """(F,) length of the path head_end -> l_foot_end through the canonical tree."""
    from tangleidx import body

    p = body.PATH_NAMES.index("head-l_foot")
    n = body.PATH_LENGTH[p]
    joints = positions[:, body.PATH_JOINT[p, : n + 1]]
    return np.linalg.norm(np.diff(joints, axis=1), axis=-1).sum(axis=1)


def close_contact_pool(tangled_only: bool = True) -> PosePool:
    """The tangled frames (at least one TangleList element) of the contact sample clips."""
    import tangleidx
    from tangleidx.skeleton import load_character

    pa, pb, clip, counts = [], [], [], {}
    for name in CONTACT_CLIPS:
        a = load_character(SAMPLES / f"{name}_A.bvh")
        b = load_character(SAMPLES / f"{name}_B.bvh")
        keep = np.ones(len(a.positions), bool)
        if tangled_only:
            keep = np.diff(tangleidx.describe(a.positions, b.positions).offsets) > 0
        pa.append(a.positions[keep])
        pb.append(b.positions[keep])
        clip += [name] * int(keep.sum())
        counts[name] = int(keep.sum())
    pos_a, pos_b = np.concatenate(pa), np.concatenate(pb)
    return PosePool(pos_a, pos_b, np.array(clip), stature(pos_a), counts=counts)


def cmu_pool() -> PosePool | None:
    """The real two-person CMU capture (18_02 / 19_02), or None when it is absent."""
    from tangleidx.skeleton import load_character

    fa, fb = CMU / "18_02.bvh", CMU / "19_02.bvh"
    if not (fa.is_file() and fb.is_file()):
        return None
    a, b = load_character(fa), load_character(fb)
    n = min(len(a.positions), len(b.positions))
    pos_a, pos_b = a.positions[:n], b.positions[:n]
    return PosePool(pos_a, pos_b, np.array(["cmu_18_19_02"] * n), stature(pos_a), counts={"cmu": n})


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3, 3) uniformly random rotations (normalised Gaussian quaternions)."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def perturbed_frames(pool: PosePool, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n distinct frames (pos_a, pos_b), each (n, 22, 3): a random pool frame, moved rigidly
    (random rotation, translation up to 2 statures; the same for both characters, which
    leaves every GLI unchanged) and jittered joint by joint (Gaussian, sigma =
    NOISE_STATURE_SHARE x stature, about 2 cm, independently for A and B)."""
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(pool.pos_a), n)
    scale = pool.scale[pick][:, None, None]
    rot = random_rotations(rng, n)
    shift = rng.uniform(-2, 2, size=(n, 1, 3)) * scale
    centre = pool.pos_a[pick].mean(axis=1, keepdims=True)
    out = []
    for pos in (pool.pos_a, pool.pos_b):
        p = pos[pick] - centre
        p = np.einsum("nij,nkj->nki", rot, p) + centre + shift
        out.append(p + rng.normal(size=p.shape) * NOISE_STATURE_SHARE * scale)
    return out[0], out[1]


# ---------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------

class Table:
    """Rows of cells printed as aligned text, or as Markdown for docs/PERFORMANCE.md."""

    def __init__(self, title: str, columns: list[str], note: str = ""):
        self.title, self.columns, self.rows, self.note = title, columns, [], note

    def add(self, *cells) -> None:
        self.rows.append([fmt(c) for c in cells])

    def text(self) -> str:
        w = [max(len(str(c)) for c in col) for col in zip(self.columns, *self.rows)]
        line = lambda cells: "  ".join(str(c).rjust(k) if i else str(c).ljust(k)
                                       for i, (c, k) in enumerate(zip(cells, w)))
        out = [f"== {self.title}", line(self.columns), line(["-" * k for k in w])]
        out += [line(r) for r in self.rows]
        if self.note:
            out += ["   " + s for s in self.note.splitlines()]
        return "\n".join(out)

    def markdown(self) -> str:
        out = [f"**{self.title}**", "", "| " + " | ".join(self.columns) + " |",
               "|" + "|".join("---" if i == 0 else "---:" for i in range(len(self.columns))) + "|"]
        out += ["| " + " | ".join(r) + " |" for r in self.rows]
        if self.note:
            out += ["", self.note]
        return "\n".join(out)


def fmt(x) -> str:
    if isinstance(x, str):
        return x
    if x is None:
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return f"{int(x):,}"
    x = float(x)
    if not np.isfinite(x):
        return "-"
    if x == 0:
        return "0"
    a = abs(x)
    if a >= 1000:
        return f"{x:,.0f}"
    if a >= 100:
        return f"{x:.0f}"
    if a >= 10:
        return f"{x:.1f}"
    if a >= 0.1:
        return f"{x:.2f}"
    return f"{x:.3g}"


def verdict(value: float, target: float, higher_is_better: bool = True) -> str:
    """'met' or 'missed (N.Nx short)' / 'missed (N.Nx over)' against a target."""
    if higher_is_better:
        return "met" if value >= target else f"missed ({target / value:.1f}x short)"
    return "met" if value <= target else f"missed ({value / target:.1f}x over)"


# ---------------------------------------------------------------------------------------
# Child processes with peak memory
# ---------------------------------------------------------------------------------------

@dataclass
class ChildResult:
    seconds: float
    returncode: int
    stdout: str
    stderr: str
    maxrss_mb: float          # the child's own peak RSS (wait4 ru_maxrss)
    tree_peak_mb: float       # peak of the summed RSS of the child and its descendants (sampled)
    cpu_seconds: float = float("nan")   # user + system CPU of the child and the children it waited for
    steal: float | None = None          # the host's steal share during the run (steal_share)


def run_measured(cmd: list[str], cwd: Path | None = None, env: dict | None = None,
                 sample_every: float = 0.05) -> ChildResult:
    """Run ``cmd``; wall time, output and peak memory (see the module docstring)."""
    try:
        import psutil
    except ImportError:
        psutil = None
    out_f = open(_tmpfile("stdout"), "w+")
    err_f = open(_tmpfile("stderr"), "w+")
    ticks = cpu_ticks()
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=out_f, stderr=err_f, stdin=subprocess.DEVNULL)
    peak = [0.0]
    stop = threading.Event()

    def sample() -> None:
        if psutil is None:
            return
        try:
            p = psutil.Process(proc.pid)
        except psutil.Error:
            return
        while not stop.is_set():
            total = 0
            try:
                procs = [p] + p.children(recursive=True)
            except psutil.Error:
                break
            for q in procs:
                try:
                    total += q.memory_info().rss
                except psutil.Error:
                    pass
            peak[0] = max(peak[0], total / 2**20)
            stop.wait(sample_every)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - t0
    steal = steal_share(ticks, cpu_ticks())
    stop.set()
    th.join()
    proc.returncode = os.waitstatus_to_exitcode(status)
    out_f.seek(0)
    err_f.seek(0)
    res = ChildResult(seconds, proc.returncode, out_f.read(), err_f.read(), usage.ru_maxrss / 1024.0,
                      peak[0] if psutil is not None else float("nan"), usage.ru_utime + usage.ru_stime, steal)
    for f in (out_f, err_f):
        f.close()
        os.unlink(f.name)
    return res


def _tmpfile(tag: str) -> str:
    import tempfile

    fd, name = tempfile.mkstemp(prefix=f"tangleidx-bench-{tag}-")
    os.close(fd)
    return name


def python_env() -> dict:
    """Environment for child Pythons: the repository and benchmarks/ importable."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "benchmarks")] +
                                        ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


def log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)
