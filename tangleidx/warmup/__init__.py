"""First run: whether tangleidx's compiled kernels are cached yet, a hook for the moment one is
compiled, and a warm-up that compiles them all ahead.

In: nothing (the package's own modules and numba's on-disk cache). Out: :func:`kernel_cache_is_cold`
(cheap: looks for numba's cache index files, no import of numba), :func:`on_compile` (calls a
function once, when numba starts compiling a tangleidx kernel because its cache entry is missing
or stale), and :func:`warm_up`, which runs the pipeline once on a small generated clip (write BVH,
read it, forward kinematics, describe, build an index, read it back, search with swap and mirror,
the tangled segments of a frame) so that every cached kernel is compiled and stored.

Without a cache the first command compiles the kernels, about 20 s on a laptop; ``make install``
runs ``python -m tangleidx.warmup`` so that no command has to. The CLI prints a line when a
compile starts (:func:`on_compile`), so a cold first run does not look hung. docs/PERFORMANCE.md
has the numbers.
"""

from __future__ import annotations

import os
import re
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable

PACKAGE = Path(__file__).resolve().parent.parent
_CACHED = re.compile(r"@njit\([^)]*cache=True")


def kernel_modules() -> list[str]:
    """The package's modules that hold numba kernels cached on disk (``@njit(cache=True...)``)."""
    out = []
    for path in sorted(PACKAGE.glob("*.py")):
        if path.stem == "warmup":                  # this file names the pattern, holds no kernel
            continue
        try:
            if _CACHED.search(path.read_text(encoding="utf-8")):
                out.append(path.stem)
        except OSError:
            continue
    return out


def _cache_dirs() -> list[Path]:
    """Where numba keeps this package's cache: NUMBA_CACHE_DIR when set, else next to the
    sources, else (a read-only install) the user-wide cache."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return [Path(os.environ["NUMBA_CACHE_DIR"])]
    dirs = [PACKAGE / "__pycache__"]
    if not os.access(PACKAGE, os.W_OK):
        dirs.append(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba")
    return dirs


def kernel_cache_is_cold() -> bool:
    """True when some kernel module has no cache index file (``<module>.*.nbi``) newer than its
    source: its kernels will be compiled on first use. numba keeps the index next to the module
    (``tangleidx/__pycache__``), under ``NUMBA_CACHE_DIR`` or, for a read-only install, in the
    user-wide cache; a stale index (the source changed)
    counts as missing, as numba itself then recompiles."""
    for module in kernel_modules():
        source = PACKAGE / f"{module}.py"
        try:
            mtime = source.stat().st_mtime
        except OSError:
            continue
        fresh = False
        for d in _cache_dirs():
            if not d.is_dir():
                continue
            pattern = f"{module}.*.nbi"
            found = d.glob(pattern) if d.name == "__pycache__" else d.rglob(pattern)
            if any(p.stat().st_mtime >= mtime for p in found):
                fresh = True
                break
        if not fresh:
            return True
    return False


def on_compile(callback: Callable[[], None]):
    """Call ``callback()`` once, the first time numba starts compiling a tangleidx kernel in this
    process (a cache miss: loading a cached kernel is not a compile). Uses numba's event API;
    returns the listener, which :func:`stop_listening` takes away again."""
    from numba.core import event

    done = threading.Event()

    class _Listener(event.Listener):
        def on_start(self, ev):
            if done.is_set():
                return
            dispatcher = (ev.data or {}).get("dispatcher")
            module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
            if module.startswith("tangleidx"):
                done.set()
                callback()

        def on_end(self, ev):
            pass

    listener = _Listener()
    event.register("numba:compile", listener)
    return listener


def stop_listening(listener) -> None:
    """Remove a listener that :func:`on_compile` installed."""
    from numba.core import event

    event.unregister("numba:compile", listener)


def warm_up() -> float:
    """Compile (or load) every cached kernel by running the pipeline once on a small generated
    clip in a temporary folder; returns the seconds it took."""
    import numpy as np

    from ..build import build_index
    from ..descriptor import tangled_segments
    from ..index import open_index
    from ..pairing import find_pairs
    from ..refs import resolve_ref
    from ..samples import generate
    from ..search import search
    from ..skeleton import load_character

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tangleidx-warmup-") as tmp:
        folder = Path(tmp) / "clips"
        generate(folder, ["headlock"])
        build_index(find_pairs(folder), Path(tmp) / "warm.h5", warn=lambda _m: None)
        index = open_index(Path(tmp) / "warm.h5")
        try:
            q = resolve_ref(index, "headlock:40")
            search(index, q.table, k=3, swap=True, mirror=True)
            search(index, q.table, k=3)
            index.load()
        finally:
            index.close()
        a = load_character(folder / "headlock_A.bvh").positions
        b = load_character(folder / "headlock_B.bvh").positions
        tangled_segments(a[40], b[40])
        np.asarray(a).sum()
    return time.perf_counter() - t0
