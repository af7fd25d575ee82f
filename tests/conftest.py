"""Fixtures shared by the test modules: the committed samples and one index built from them."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session", autouse=True)
def ctrl_c_raises_keyboard_interrupt():
    """Ctrl-C as an interactive user has it, however the suite was started.

    A shell without job control starts a background command (``make test &``, a CI runner's
    ``cmd &``) with SIGINT ignored, and Python then keeps it ignored: the interrupt tests' own
    ``os.kill(SIGINT)`` would do nothing and the CLI processes they start would inherit the
    ignore. Python's own handler is installed for the session (children started by exec then
    get the default action, and their interpreter its KeyboardInterrupt), and the original
    disposition is put back afterwards.
    """
    import signal

    before = signal.getsignal(signal.SIGINT)
    if before == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    if before == signal.SIG_IGN:
        signal.signal(signal.SIGINT, before)


@pytest.fixture(scope="session")
def samples_dir() -> Path:
    """The committed sample_bvh/ (test_samples.py checks it equals the generator's output)."""
    return REPO / "sample_bvh"


@pytest.fixture(scope="session")
def sample_index(samples_dir, tmp_path_factory) -> Path:
    """sample_bvh/ indexed once per test session through the real CLI."""
    from clitools import run

    path = tmp_path_factory.mktemp("index") / "samples.h5"
    result = run(["build", samples_dir, "-o", path, "-q"])
    assert result.exit_code == 0, result.stderr
    return path


@pytest.fixture(scope="session")
def sample_graph(sample_index, tmp_path_factory):
    """(MotionGraph with default parameters, its JSON path, the open index) of the samples."""
    from tangleidx import graph
    from tangleidx.index import open_index

    index = open_index(sample_index).load()
    g = graph.build_graph(index)
    path = tmp_path_factory.mktemp("graph") / "samples_graph.json"
    graph.write_graph(g, path)
    return g, path, index
