"""Tests of tangleidx.warmup (first-run feedback) and the CLI's note when kernels compile.

The cold/warm check is exercised on a private NUMBA_CACHE_DIR with made-up index files (fresh,
stale, missing); the compile hook on small kernels compiled here, named as tangleidx modules.
The warm-up itself (the whole pipeline once, ~20 s cold) runs in `make install`, not here.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from numba import njit

from tangleidx import warmup


def test_kernel_modules_are_those_with_cached_kernels():
    mods = warmup.kernel_modules()
    for m in ("gli", "subtangles", "tanglelist", "descriptor", "search", "bvh_io", "kinematics"):
        assert m in mods
    for m in ("render", "viewer", "warmup", "refs"):
        assert m not in mods


def test_cold_cache_is_told_by_the_index_files(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert warmup.kernel_cache_is_cold()                          # empty: cold
    sub = tmp_path / "tangleidx_0123"                              # numba's layout under the dir
    sub.mkdir()
    files = []
    for m in warmup.kernel_modules():
        f = sub / f"{m}.kernel-10.py311.nbi"
        f.write_bytes(b"")
        files.append(f)
    assert not warmup.kernel_cache_is_cold()                      # every module has a fresh index
    old = (warmup.PACKAGE / "gli.py").stat().st_mtime - 3600
    os.utime(sub / "gli.kernel-10.py311.nbi", (old, old))          # older than its source: stale
    assert warmup.kernel_cache_is_cold()
    os.utime(sub / "gli.kernel-10.py311.nbi", (time.time(), time.time()))
    (sub / "search.kernel-10.py311.nbi").unlink()                  # one module missing
    assert warmup.kernel_cache_is_cold()


def _kernel(module: str):
    def add_one(x):
        return x + 1
    add_one.__module__ = module
    return njit(add_one)


def test_on_compile_calls_once_for_tangleidx_kernels_only():
    calls = []
    listener = warmup.on_compile(lambda: calls.append(1))
    try:
        _kernel("someone_else")(np.int64(1))                       # not ours: no call
        assert calls == []
        k = _kernel("tangleidx.fake_kernels")
        assert k(np.int64(1)) == 2                                 # compiles: one call
        assert calls == [1]
        k(np.float64(1.0))                                         # another compile: still one
        assert calls == [1]
    finally:
        warmup.stop_listening(listener)
    _kernel("tangleidx.fake_kernels")(np.int64(1))                 # removed: no call
    assert calls == [1]


def test_cli_says_so_when_kernels_compile(monkeypatch, capsys):
    from tangleidx_cli import main

    monkeypatch.setattr(main, "_stderr_is_terminal", lambda: False)
    assert main._announce_compiles() is None                       # not at a terminal: silent
    monkeypatch.setattr(main, "_stderr_is_terminal", lambda: True)
    remove = main._announce_compiles()
    try:
        _kernel("tangleidx.fake_cli")(np.int64(3))
    finally:
        remove()
    err = capsys.readouterr().err
    assert err == f"tangleidx: {main.COMPILE_NOTE}\n"
    assert "compiling tangleidx's kernels, once, about 20 s" in err
