"""Fixtures shared by the test modules: the committed samples and one index built from them."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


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
