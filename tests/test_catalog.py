"""The relationship catalogue (tangleidx.catalog, `tangleidx catalog`) on the samples."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest

from clitools import run
from tangleidx.catalog import UNTANGLED, build_catalog
from tangleidx.index import open_index
from tangleidx.refs import resolve_ref

HOLD = range(45, 66)   # frames inside every headlock's held phase (tests/test_samples.py HOLDS: from 42 or 30)


@pytest.fixture(scope="module")
def index(sample_index):
    with open_index(sample_index) as ix:
        yield ix.load()


@pytest.fixture(scope="module")
def catalog(index):
    return build_catalog(index)


def _category_of_frames(catalog, clip: str, frames) -> list[int]:
    out = []
    for k, start, end, _ in catalog.timelines[clip]:
        out += [k] * sum(start <= f <= end for f in frames)
    return out


def _hold_category(catalog, clip: str) -> tuple[int, float]:
    """The majority category of the clip's held frames and the share of them it holds."""
    (k, n), = Counter(_category_of_frames(catalog, clip, HOLD)).most_common(1)
    return k, n / len(HOLD)


def test_both_headlocks_share_a_category_the_swapped_and_front_holds_do_not(catalog):
    k, share = _hold_category(catalog, "headlock")
    k_b, share_b = _hold_category(catalog, "headlock_b")
    assert k == k_b
    # at least 0.8 of the held frames: the hold's category, not a passing one
    assert share >= 0.8 and share_b >= 0.8
    for other in ("headlock_swapped", "front_headlock"):
        k_o, share_o = _hold_category(catalog, other)
        assert k_o != k and share_o >= 0.8, other
        assert set(catalog.categories[k_o].clips) == {other}   # a category of its own kind
    assert catalog.categories[k].name != UNTANGLED


def test_untangled_frames_form_one_category(catalog, index):
    untangled = [c for c in catalog.categories if c.name == UNTANGLED]
    assert len(untangled) == 1
    for clip in ("apart", "handshake"):
        assert [k for k, *_ in catalog.timelines[clip]] == [untangled[0].id]
    # untangled for the graded measure: no element of weight > 0
    t = index.table
    weighted = np.bincount(t.element_frame(), weights=t.weight, minlength=t.n_frames)
    assert untangled[0].frames == int((weighted == 0).sum())


def test_every_frame_in_exactly_one_category_and_largest_first(catalog, index):
    sizes = [c.frames for c in catalog.categories]
    assert sum(sizes) == index.n_frames == catalog.n_frames
    assert sizes == sorted(sizes, reverse=True)
    assert [c.id for c in catalog.categories] == list(range(len(sizes)))
    runs = sum((r for r in catalog.timelines.values()), [])
    assert sum(n for *_, n in runs) == index.n_frames
    for c in catalog.categories:
        assert sum(c.clips.values()) == c.frames
        assert all(s.frames >= catalog.min_frames for s in c.spans)


def test_merging_at_a_lower_similarity_gives_no_more_categories(index, catalog):
    assert len(build_catalog(index, min_similarity=0.5).categories) <= len(catalog.categories) \
        <= len(build_catalog(index, min_similarity=0.95).categories) <= catalog.signatures


def test_medoid_refs_resolve_to_a_frame_of_their_category(catalog, index):
    for c in catalog.categories:
        q = resolve_ref(index, c.medoid)
        clip, frame = c.medoid.rsplit(":", 1)
        assert clip in c.clips
        assert _category_of_frames(catalog, clip, [int(frame)]) == [c.id]
        assert q is not None


def test_command_is_deterministic_and_writes_the_json(sample_index, tmp_path):
    first = run(["catalog", sample_index, "--format", "json", "-o", tmp_path / "c.json"])
    second = run(["catalog", sample_index, "--format", "json"])
    assert first.exit_code == second.exit_code == 0, first.stderr
    assert first.stdout == second.stdout
    data = json.loads((tmp_path / "c.json").read_text())
    assert data == json.loads(first.stdout)
    assert data["categories"][0]["medoid"] and data["timelines"]["headlock"][0]["frames"] > 0
    table = run(["catalog", sample_index, "--min-frames", "5"])
    assert table.exit_code == 0 and "untangled" in table.stdout and "headlock_b:" in table.stdout


def test_bad_similarity_is_a_usage_error(sample_index):
    result = run(["catalog", sample_index, "--min-similarity", "1.5"])
    assert result.exit_code == 2


def test_row_categories_agree_with_the_category_sizes(catalog):
    rows = catalog.row_categories()
    assert np.bincount(rows).tolist() == [c.frames for c in catalog.categories]


@pytest.fixture(scope="module")
def eval_index(tmp_path_factory):
    from tangleidx import evalset

    folder = tmp_path_factory.mktemp("catalog_evalset")
    evalset.generate(folder, clips=4, n_frames=8)
    result = run(["build", folder, "-o", folder / "eval.h5", "-q", "-j", "1"])
    assert result.exit_code == 0, result.stderr
    with open_index(folder / "eval.h5") as ix:
        yield ix.load(), folder / "labels.csv"


def test_tangled_categories_are_pure_on_the_labelled_set(eval_index):
    from tangleidx.evaluate import read_labels

    index, labels_path = eval_index
    labels = read_labels(labels_path, index)
    catalog = build_catalog(index)
    rows = catalog.row_categories()
    majority = total = 0
    for c in catalog.categories:
        if c.name == UNTANGLED:    # several kinds (handshake, hand on shoulder) have no tangle at all
            continue
        codes = labels.code[rows == c.id]
        codes = codes[codes >= 0]
        majority += int(np.bincount(codes).max()) if len(codes) else 0
        total += len(codes)
    purity = majority / total
    # the bar: at least 0.9 of a category's frames from its majority label (measured
    # 0.988 here, 57 categories for 11 labels; at S = 0.3 it falls to 0.76: the test can fail)
    assert purity >= 0.9, (purity, len(catalog.categories), len(labels.names))
    assert len(catalog.categories) >= len(labels.names) - 3   # the 4 untangled labels share one
