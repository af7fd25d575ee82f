"""Killing a build midway (a real subprocess, SIGKILL, SIGINT and SIGTERM) leaves the old index intact,
and running the build again ends with the same content as one uninterrupted build.

The capture folder holds several copies of the sample clips, each copy moved by a different
rigid offset (so every file has its own content hash, but the same tangles), enough frames that
the build runs for a few seconds. The build is killed as soon as its first finished clip shows
up in the staging folder ``<index>.partial/`` (tangleidx.build.staging_dir).
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from tangleidx.build import staging_dir
from tangleidx.bvh_io import Motion, read_bvh, write_bvh
from tangleidx.index import open_index
from tangleidx.verify import verify
from tangleidx_cli.main import main

from clitools import tangleidx_executable

REPO = Path(__file__).resolve().parents[1]
COPIES = 6                 # 6 x the sample clips: about 4000 frames, a few seconds of work
FIRST = ("headlock", "hug")  # the clips of the index that exists before the interrupted build


def run(args):
    result = CliRunner().invoke(main, [str(a) for a in args])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def _shifted(motion: Motion, dx: float) -> Motion:
    """The motion moved by dx along the root's X position channel (a rigid move of the whole body)."""
    sk = motion.skeleton
    frames = motion.frames.copy()
    col = sk.channel_start[0] + list(sk.channels[0]).index("Xposition")
    frames[:, col] += dx
    return Motion(sk, frames, motion.frame_time)


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict[str, list[tuple[Path, Motion]]]:
    """clip name -> [(file name, motion)] for the two files; COPIES shifted copies of each sample."""
    src = REPO / "sample_bvh"
    if len(list(src.glob("*_A.bvh"))) < 6:
        from tangleidx.samples import generate
        src = tmp_path_factory.mktemp("generated")
        generate(src)
    out: dict[str, list] = {}
    for a in sorted(src.glob("*_A.bvh")):
        base = a.name[: -len("_A.bvh")]
        ma, mb = read_bvh(a), read_bvh(a.with_name(base + "_B.bvh"))
        for c in range(COPIES):
            name = base if c == 0 else f"{base}_copy{c}"
            dx = 37.0 * c   # both characters move together: same tangles, different bytes
            out[name] = [(Path(f"{name}_A.bvh"), _shifted(ma, dx)), (Path(f"{name}_B.bvh"), _shifted(mb, dx))]
    return out


def _write(folder: Path, sources, names) -> None:
    folder.mkdir(exist_ok=True)
    for name in names:
        for file_name, motion in sources[name]:
            write_bvh(folder / file_name, motion)


@pytest.fixture(scope="module")
def reference(sources, tmp_path_factory) -> Path:
    """An uninterrupted build of the full folder into a fresh file."""
    folder = tmp_path_factory.mktemp("ref") / "capture"
    _write(folder, sources, sources)
    index = folder.parent / "ref.h5"
    result = run(["build", folder, "-o", index, "--quiet"])
    assert result.exit_code == 0, result.stderr
    return index


def _same_content(a: Path, b: Path) -> None:
    with open_index(a) as x, open_index(b) as y:
        assert [c.name for c in x.clips] == [c.name for c in y.clips]
        for cx, cy in zip(x.clips, y.clips):
            assert (cx.sha256_a, cx.sha256_b, cx.n_frames, cx.n_indexed, cx.first_row, cx.frame_time) == \
                   (cy.sha256_a, cy.sha256_b, cy.n_frames, cy.n_indexed, cy.first_row, cy.frame_time)
        np.testing.assert_array_equal(x.frame_clip, y.frame_clip)
        np.testing.assert_array_equal(x.frame_number, y.frame_number)
        tx, ty = x.table, y.table
        for field in ("offsets", "path_pair", "kind", "twist", "gli", "mass"):
            np.testing.assert_array_equal(getattr(tx, field), getattr(ty, field), err_msg=field)
        assert x.params == y.params


@pytest.mark.parametrize("sig, jobs", [(signal.SIGKILL, 2), (signal.SIGINT, 1), (signal.SIGTERM, 2)],
                         ids=["SIGKILL", "SIGINT", "SIGTERM"])
def test_interrupted_build(sources, reference, tmp_path, sig, jobs):
    folder = tmp_path / "capture"
    index = tmp_path / "idx.h5"
    # 1. A first index, of two clips.
    _write(folder, sources, FIRST)
    assert run(["build", folder, "-o", index, "--quiet"]).exit_code == 0
    before = index.read_bytes()
    # 2. More captures arrive; a real build process starts on them and is killed midway.
    _write(folder, sources, [n for n in sources if n not in FIRST])
    proc = subprocess.Popen([tangleidx_executable(), "build", str(folder), "-o", str(index), "--jobs", str(jobs)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    staging = staging_dir(index)
    deadline = time.monotonic() + 300     # generous: the first run may compile the numba kernels
    try:
        while not any(staging.glob("*.npz")):
            assert proc.poll() is None, f"the build ended before it could be interrupted: {proc.communicate()}"
            assert time.monotonic() < deadline, "the build never staged a clip"
            time.sleep(0.02)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:     # SIGTERM as Ctrl-C: the message, 128 + the signal, no traceback (nor a worker's)
        said = "tangleidx: interrupted" if sig == signal.SIGINT else "tangleidx: terminated (SIGTERM)"
        assert proc.returncode == 128 + sig, err
        assert err.strip().splitlines()[-1].startswith(said + " (the index is as it was"), err
        assert "Traceback" not in err
    # 3. The old index is untouched, opens and verifies; the work done so far is staged.
    assert index.read_bytes() == before
    with open_index(index) as idx:
        assert sorted(c.name for c in idx.clips) == sorted(FIRST)
    assert verify(index) == []
    staged = len(list(staging.glob("*.npz")))
    assert 1 <= staged < len(sources)
    # 4. Running the build again finishes it: same content as the uninterrupted build.
    result = run(["build", folder, "-o", index])
    assert result.exit_code == 0, result.stderr
    assert f"{len(FIRST)} reused" in result.stdout
    assert "resumed" in result.stdout
    assert not staging.exists()
    assert verify(index) == []
    _same_content(index, reference)
